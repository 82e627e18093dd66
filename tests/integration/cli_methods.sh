#!/bin/sh
# Every extrusion method other than the default on every test mesh, through the CLI: a valid
# shell (checked independently by tests/integration/check_shell.py: positive tets, surface
# kept, fill/overlap agree with a Monte Carlo estimate, known volumes) and the method's own
# statistics in the diagnostics. Then the AOF method's medial modes and corrections.
set -eu
BUILD=${BUILD:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
check() { # name method-args...
    name=$1; shift
    tag=$(echo "$name $*" | tr -c 'a-z0-9\n' '_')
    if ! "$BUILD/shellmesh" "tests/data/$name.obj" -o "$tmp/$tag.vtu" \
            --diagnostics "$tmp/$tag.json" --quiet "$@"; then
        echo "ERROR: shellmesh $* failed on $name"; fail=1; return
    fi
    /usr/bin/python3 tests/integration/check_shell.py "tests/data/$name.obj" \
        "$tmp/$tag.vtu" "$tmp/$tag.json" 1 "$vol" || { echo "  ($name $*)"; fail=1; }
}
for spec in box:2.8000 cylinder:2.2555 pointy:3.5484 sphere:4.1527 torus:2.3837 \
            tube:2.3025 bunny:194.288; do
    name=${spec%%:*}
    vol=${spec#*:}
    for method in ${METHODS:-sdf aof junctions}; do
        check "$name" --method "$method"
        j="$tmp/$(echo "$name --method $method" | tr -c 'a-z0-9\n' '_').json"
        [ -f "$j" ] || continue
        jq -e --arg m "$method" '.method == $m and .params.method == $m' "$j" >/dev/null ||
            { echo "ERROR: $name: method not recorded"; fail=1; }
        [ "$method" = sdf ] && continue
        # every trace either hit the medial surface or is accounted for
        jq -e '.method_stats | .hit_medial + .medial_vertices > 0' "$j" >/dev/null ||
            { echo "ERROR: $name $method: no method statistics"; fail=1; }
        # (zero lengths only where the repair's thin ends went onto the surface)
        jq -e '.extrusion.zero <= .validation.flattened_vertices or .method_stats.ignored > 0' \
            "$j" >/dev/null || { echo "ERROR: $name $method: zero-length extrusions"; fail=1; }
        if [ "$method" = junctions ]; then
            jq -e '.method_stats | .junctions > 0 and .snapped <= .medial_vertices' "$j" \
                >/dev/null || { echo "ERROR: $name: no junctions"; fail=1; }
        fi
    done
done
# force (the default method, also checked on every mesh by cli_meshes.sh): its statistics,
# no zero-length extrusion (but thin ends flattened after the repair), and the fill it is the default for (measured at N = 128: box
# 99.4 %, bunny 96.9 %; floors a point below); then the trace-end variant and no smoothing
for spec in box:2.8000:0.98 bunny:194.288:0.955; do
    name=${spec%%:*}
    rest=${spec#*:}
    vol=${rest%%:*}
    floor=${rest#*:}
    check "$name" --method force
    j="$tmp/$(echo "$name --method force" | tr -c 'a-z0-9\n' '_').json"
    jq -e --argjson f "$floor" '.method == "force" and .extrusion.zero <= .validation.flattened_vertices and .fill >= $f
           and (.method_stats | .merged > 0 and .junctions > 0 and .junctions <= .merged
                and .reversed + .stalled <= $ARGS.named.nv)' --argjson nv 1000000 "$j" \
        >/dev/null || { echo "ERROR: $name force"; jq -c '[.fill, .extrusion, .method_stats]' "$j"; fail=1; }
    check "$name" --method force --no-junction-stop
    check "$name" --method force --smooth 0
done
# medial modes and slip-off searches on the shapes with convex edges
for spec in box:2.8000 cylinder:2.2555; do
    name=${spec%%:*}
    vol=${spec#*:}
    check "$name" --method aof --medial trace --correction linear
    check "$name" --method aof --medial trace --correction none
    check "$name" --method aof --no-unfold
done
# report 3.2, ignoring medial vertices: every edge and corner vertex of the box stays at length
# 0, so the 12 corner triangles (three medial vertices each) get no prism at all; the
# diagnostics say so
"$BUILD/shellmesh" tests/data/box.obj -o "$tmp/ign.vtu" --diagnostics "$tmp/ign.json" \
    --quiet --method aof --medial ignore --no-repair --allow-invalid
jq -e '.method_stats.ignored == .method_stats.medial_vertices and .method_stats.ignored == 92
       and .extrusion.zero == 92 and .boundary_faces_missing == 12' "$tmp/ign.json" \
    >/dev/null || { echo "ERROR: box: ignore mode"; jq -c '[.method_stats, .extrusion, .boundary_faces_missing]' "$tmp/ign.json"; fail=1; }
# pre-processing (report 2.1): the shell is built on the pre-processed surface, written with
# --surface; the check runs against that surface (same volume, more triangles)
for spec in box:2.8000 cylinder:2.2555 tube:2.3025; do
    name=${spec%%:*}
    vol=${spec#*:}
    for method in sdf aof; do
        if ! "$BUILD/shellmesh" "tests/data/$name.obj" -o "$tmp/pp.vtu" --method "$method" \
                --preprocess --surface "$tmp/pp.obj" --diagnostics "$tmp/pp.json" --quiet; then
            echo "ERROR: --preprocess failed on $name"; fail=1; continue
        fi
        /usr/bin/python3 tests/integration/check_shell.py "$tmp/pp.obj" "$tmp/pp.vtu" \
            "$tmp/pp.json" 1 "$vol" || { echo "  ($name --preprocess $method)"; fail=1; }
        jq -e '.preprocess.enabled and .preprocess.splits > 0 and .params.preprocess' \
            "$tmp/pp.json" >/dev/null || { echo "ERROR: $name: preprocess diagnostics"; fail=1; }
    done
done
exit $fail
