#!/bin/sh
# Regenerates the measurement table of docs/RESULTS.md: every method on every test mesh,
# measured by the project's own diagnostics, once raw (--no-repair --allow-invalid: the raw
# extrusion is usually invalid) and once repaired.
# usage: scripts/results.sh [BUILD] > table.md
#   env: METHODS (sdf aof junctions force), RESOLUTIONS (128), LAYERS (1), ARGS (extra
#        shellmesh options), MESHES (the test meshes plus lbox and dumbbell, meshed by gmsh
#        from scripts/geo/; bunny_holes is run with --allow-open, for methods that accept
#        open input: potential)
set -eu
BUILD=${1:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
methods=${METHODS:-sdf aof junctions force}
resolutions=${RESOLUTIONS:-${RESOLUTION:-128}}
meshes=${MESHES:-box cylinder pointy tube sphere torus bunny lbox dumbbell}
here=$(cd "$(dirname "$0")" && pwd)
mesh_file() {
    if [ -f "tests/data/$1.obj" ]; then
        echo "tests/data/$1.obj"
    elif [ -f "$here/geo/$1.geo" ]; then
        [ -f "$tmp/$1.stl" ] || gmsh -2 "$here/geo/$1.geo" -format stl -o "$tmp/$1.stl" >/dev/null 2>&1
        echo "$tmp/$1.stl"
    else
        echo "results.sh: no mesh $1" >&2
        exit 2
    fi
}
printf '| mesh | method | N | L | tets | fill raw %% | overlap raw %% | defects raw | fill %% | overlap %% | inverted | surface kept | min dihedral | mean extrusion | shortened | seconds |\n'
printf '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n'
for res in $resolutions; do
for m in $meshes; do
    f=$(mesh_file "$m")
    open=""
    [ "$m" = bunny_holes ] && open=--allow-open
    for method in $methods; do
        for layers in ${LAYERS:-1}; do
            raw="$tmp/raw.json"; fix="$tmp/fix.json"
            # shellcheck disable=SC2086
            if ! "$BUILD/shellmesh" "$f" -o "$tmp/out.vtu" --method "$method" \
                    --resolution "$res" --layers "$layers" --diagnostics "$raw" --quiet --no-repair --allow-invalid \
                    $open ${ARGS:-} ||
               ! "$BUILD/shellmesh" "$f" -o "$tmp/out.vtu" --method "$method" \
                    --resolution "$res" --layers "$layers" --diagnostics "$fix" --quiet \
                    $open ${ARGS:-}; then
                printf '| %s | %s | %s | %s | failed |||||||||||\n' "$m" "$method" "$res" "$layers"
                continue
            fi
            jq -r -n --slurpfile a "$raw" --slurpfile b "$fix" --arg m "$m" --arg method "$method" \
               --arg n "$res" --arg l "$layers" '
              def r(x; d): (x * pow(10; d) | round) / pow(10; d);
              $a[0] as $r | $b[0] as $f |
              "| \($m) | \($method) | \($n) | \($l) | \($f.tets) | \(r($r.fill*100;1)) | \(r($r.overlap*100;2)) | \($r.validation.crossings_initial) | \(r($f.fill*100;1)) | \(r($f.overlap*100;2)) | \($f.inverted_tets) | \(if $f.boundary_faces_missing == 0 then "yes" else "no (\($f.boundary_faces_missing))" end) | \(r($f.min_dihedral_deg;2)) | \(r($f.extrusion.mean;3)) | \($f.extrusion.shortened + $f.validation.shortened_vertices) | \(r($f.seconds.total;2)) |"'
        done
    done
done
done
