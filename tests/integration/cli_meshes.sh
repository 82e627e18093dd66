#!/bin/sh
# The CLI on every test mesh: a valid shell (positive tets, surface kept, <= 3 tets per
# triangle per layer) whose reported fill/overlap agree with an independent Monte Carlo
# measurement (tests/integration/check_shell.py), and the known enclosed volumes.
set -eu
BUILD=${BUILD:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
for spec in box:2.8000 cylinder:2.2555 pointy:3.5484 sphere:4.1527 torus:2.3837 \
            tube:2.3025 bunny:194.288; do
    name=${spec%%:*}
    vol=${spec#*:}
    if ! "$BUILD/shellmesh" "tests/data/$name.obj" -o "$tmp/$name.vtu" \
            --diagnostics "$tmp/$name.json" --quiet; then
        echo "ERROR: shellmesh failed on $name"; fail=1; continue
    fi
    /usr/bin/python3 tests/integration/check_shell.py "tests/data/$name.obj" \
        "$tmp/$name.vtu" "$tmp/$name.json" 1 "$vol" || fail=1
done
# several layers, geometric spacing
"$BUILD/shellmesh" tests/data/bunny.obj -o "$tmp/b3.vtu" --layers 3 --spacing geometric \
    --ratio 1.5 --diagnostics "$tmp/b3.json" --quiet
/usr/bin/python3 tests/integration/check_shell.py tests/data/bunny.obj "$tmp/b3.vtu" \
    "$tmp/b3.json" 3 194.288 || fail=1
jq -e '.tets_per_layer | length == 3' "$tmp/b3.json" >/dev/null || { echo "ERROR: tets_per_layer"; fail=1; }
exit $fail
