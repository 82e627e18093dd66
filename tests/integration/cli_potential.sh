#!/bin/sh
# The potential field method (report 5.1, 5.2) through the CLI: a valid shell on every test
# mesh (checked independently by check_shell.py), its statistics in the diagnostics, the
# report's own variants (first junction, fixed step, no post-processing), traces, open input
# (a bunny with holes: accepted without a flag, with a warning, a valid shell measured against
# the generalized winding number; an open disc that encloses nothing: refused, exit 4, with
# the reason; a method other than potential still refuses holes) and bad parameter values.
set -eu
BUILD=${BUILD:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
run() { # name volume tag args...
    name=$1 vol=$2 tag=$3; shift 3
    if ! "$BUILD/shellmesh" "tests/data/$name.obj" -o "$tmp/$tag.vtu" \
            --diagnostics "$tmp/$tag.json" --quiet --method potential "$@"; then
        echo "ERROR: shellmesh --method potential $* failed on $name"; fail=1; return 1
    fi
    /usr/bin/python3 tests/integration/check_shell.py "tests/data/$name.obj" \
        "$tmp/$tag.vtu" "$tmp/$tag.json" 1 $vol || { echo "  ($name $*)"; fail=1; }
    jq -e '.method == "potential" and .params.method == "potential" and .inverted_tets == 0
           and .overlap == 0 and .validation.crossings_final == 0
           and (.method_stats | .rays > .evaluations and .evaluations >= .steps
                and .steps > 0 and .rays_per_second > 0)' "$tmp/$tag.json" >/dev/null ||
        { echo "ERROR: $name $*: diagnostics"; jq -c '[.validation, .method_stats]' "$tmp/$tag.json"; fail=1; }
}
for spec in box:2.8000 cylinder:2.2555 pointy:3.5484 sphere:4.1527 torus:2.3837 \
            tube:2.3025 bunny:194.288; do
    name=${spec%%:*}
    run "$name" "${spec#*:}" "$name" || continue
    # closed meshes: every ray hits, nothing refused outside; traces meet
    jq -e '.method_stats | .missed_rays == 0 and .outside == 0 and .junctions > 0
           and .junction_vertices > 0' "$tmp/$name.json" >/dev/null ||
        { echo "ERROR: $name: closed-mesh statistics"; jq -c .method_stats "$tmp/$name.json"; fail=1; }
done
# the report's own variants
run box 2.8000 box_junction --trace-end junction
run box 2.8000 box_fixed --fixed-step --sphere-level 2 --step 1
run bunny 194.288 bunny_junction --trace-end junction --no-postprocess --exponent 2
jq -e '.params.trace_end == "junction" and .params.postprocess == false and .params.exponent == 2
       and .method_stats.post_shortened == 0' "$tmp/bunny_junction.json" >/dev/null ||
    { echo "ERROR: params not recorded"; fail=1; }
jq -e '.params.adaptive == false and .params.sphere_level == 2 and .params.step == 1' \
    "$tmp/box_fixed.json" >/dev/null || { echo "ERROR: box: fixed-step params"; fail=1; }
# traces: one polyline per surface vertex, starting at the vertex
"$BUILD/shellmesh" tests/data/pointy.obj -o "$tmp/t.vtu" --method potential \
    --traces "$tmp/t.obj" --quiet
nl=$(grep -c '^l ' "$tmp/t.obj")
nv=$(grep -c '^v ' tests/data/pointy.obj)
[ "$nl" -eq "$nv" ] || { echo "ERROR: $nl trace polylines for $nv vertices"; fail=1; }
# open input: potential accepts it without a flag (warning); other methods refuse it (exit 4)
rc=0
"$BUILD/shellmesh" tests/data/bunny_holes.obj -o "$tmp/h.vtu" --method sdf --quiet \
    2>"$tmp/h.err" || rc=$?
[ "$rc" -eq 4 ] && grep -q "open" "$tmp/h.err" ||
    { echo "ERROR: open mesh with sdf: exit $rc"; fail=1; }
# an open skin (a flat disc) encloses nothing: refused with the reason
awk 'BEGIN { n = 16; print "v 0 0 0";
             for (i = 0; i < n; i++) printf "v %f %f 0\n", cos(6.2831853 * i / n), sin(6.2831853 * i / n);
             for (i = 0; i < n; i++) printf "f 1 %d %d\n", 2 + i, 2 + (i + 1) % n }' > "$tmp/disc.obj"
rc=0
"$BUILD/shellmesh" "$tmp/disc.obj" -o "$tmp/d.vtu" --method potential --quiet 2>"$tmp/d.err" || rc=$?
[ "$rc" -eq 4 ] && grep -q "encloses no inside" "$tmp/d.err" && [ ! -e "$tmp/d.vtu" ] ||
    { echo "ERROR: open disc: exit $rc: $(cat "$tmp/d.err")"; fail=1; }
run bunny_holes "" holes
jq -e '.sampling.inside == "winding_number" and .sampling.boundary_edges == 32
       and .method_stats.missed_rays > 0 and .fill > 0.6
       and ([.warnings[].code] | index("open_input") != null)' "$tmp/holes.json" >/dev/null ||
    { echo "ERROR: holed bunny diagnostics"; jq -c '[.fill, .sampling, .method_stats]' "$tmp/holes.json"; fail=1; }
# bad values: exit 2 with the parameter named
for bad in "--step 0" "--step 9" "--sphere-level 6" "--exponent 0" "--junction-tol -1" \
           "--trace-end end"; do
    rc=0
    # shellcheck disable=SC2086
    "$BUILD/shellmesh" tests/data/box.obj -o "$tmp/x.vtu" --method potential $bad --quiet \
        2>"$tmp/bad.err" || rc=$?
    opt=$(echo "${bad%% *}" | sed 's/^--//; s/-/_/g')
    [ "$rc" -eq 2 ] && grep -q -- "'$opt'" "$tmp/bad.err" ||
        { echo "ERROR: $bad: exit $rc: $(cat "$tmp/bad.err")"; fail=1; }
done
exit $fail
