#!/bin/sh
# Regenerates the measurement table of docs/RESULTS.md: every method on every test mesh,
# with the project's own diagnostics. usage: scripts/results.sh [BUILD] > table.md
set -eu
BUILD=${1:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
methods=${METHODS:-sdf}
res=${RESOLUTION:-128}
printf '| mesh | method | N | layers | tets | points | fill %% | overlap %% | inverted | min dihedral | mean extrusion / diag | shortened | seconds |\n'
printf '|---|---|---|---|---|---|---|---|---|---|---|---|---|\n'
for m in box cylinder pointy tube sphere torus bunny; do
    for method in $methods; do
        for layers in ${LAYERS:-1}; do
            j="$tmp/$m-$method-$layers.json"
            start=$(date +%s.%N)
            if ! "$BUILD/shellmesh" "tests/data/$m.obj" -o "$tmp/out.vtu" --method "$method" \
                    --resolution "$res" --layers "$layers" --diagnostics "$j" --quiet; then
                printf '| %s | %s | %s | %s | failed | | | | | | | | |\n' "$m" "$method" "$res" "$layers"
                continue
            fi
            end=$(date +%s.%N)
            jq -r --arg m "$m" --arg method "$method" --arg n "$res" --arg l "$layers" \
               --arg t "$(awk "BEGIN{print $end - $start}")" '
              def r(x; d): (x * pow(10; d) | round) / pow(10; d);
              "| \($m) | \($method) | \($n) | \($l) | \(.tets) | \(.points) | \(r(.fill*100;1)) | \(r(.overlap*100;2)) | \(.inverted_tets) | \(r(.min_dihedral_deg;2)) | \(r(.extrusion.mean_relative // 0;4)) | \(.extrusion.shortened // 0) | \(r($t|tonumber;2)) |"' "$j"
        done
    done
done
