#!/bin/sh
# The CLI's exit codes and messages on bad arguments and bad input files.
set -u
BUILD=${BUILD:-build}
SM="$BUILD/shellmesh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
expect() { # expect CODE PATTERN -- command...
    code=$1; pat=$2; shift 3
    "$@" >"$tmp/out" 2>"$tmp/err"; rc=$?
    if [ "$rc" -ne "$code" ] || { [ -n "$pat" ] && ! grep -q -- "$pat" "$tmp/err"; }; then
        echo "ERROR: '$*' gave $rc (want $code), stderr:"; cat "$tmp/err"; fail=1
    fi
}
expect 0 "" -- "$SM" --help
expect 2 "missing" -- "$SM" tests/data/box.obj
expect 2 "unknown output format" -- "$SM" tests/data/box.obj -o "$tmp/x.xyz"
expect 2 "resolution" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --resolution 4
expect 2 "layers" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --layers 0
expect 2 "rho" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --rho 2
expect 3 "" -- "$SM" "$tmp/nonexistent.obj" -o "$tmp/x.vtu"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n' > "$tmp/tri.obj"
expect 4 "" -- "$SM" "$tmp/tri.obj" -o "$tmp/x.vtu"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 9\n' > "$tmp/idx.obj"
expect 4 "vertex" -- "$SM" "$tmp/idx.obj" -o "$tmp/x.vtu"
printf 'v 0 0 nan\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n' > "$tmp/nan.obj"
expect 4 "" -- "$SM" "$tmp/nan.obj" -o "$tmp/x.vtu"
: > "$tmp/empty.obj"
expect 4 "" -- "$SM" "$tmp/empty.obj" -o "$tmp/x.vtu"
# an unwritable output
expect 5 "" -- "$SM" tests/data/box.obj -o /nonexistent-dir/x.vtu --quiet
exit $fail
