#!/bin/sh
# The CLI's --preview: a PNG of the requested size for single and xyz cuts, and its errors.
set -u
BUILD=${BUILD:-build}
SM="$BUILD/shellmesh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail=0
# width and height from the IHDR chunk (bytes 16..23, big-endian)
png_size() { od -An -tu1 -j16 -N8 "$1" | awk '{print $1*16777216+$2*65536+$3*256+$4, $5*16777216+$6*65536+$7*256+$8}'; }
is_png() { [ "$(od -An -tx1 -N8 "$1" | tr -d ' \n')" = "89504e470d0a1a0a" ]; }

for cut in z:0.5 x:0.3 xyz; do
    out="$tmp/p_$cut.png"
    if ! "$SM" tests/data/torus.obj -o "$tmp/t.vtu" --layers 2 --preview "$out" --cut "$cut" -q \
        2>"$tmp/err"; then
        echo "ERROR: --cut $cut failed:"; cat "$tmp/err"; fail=1; continue
    fi
    if ! is_png "$out"; then echo "ERROR: --cut $cut: not a PNG"; fail=1; continue; fi
    set -- $(png_size "$out")
    if [ "$1" -ne 800 ] && [ "$2" -ne 800 ]; then
        echo "ERROR: --cut $cut: $1 x $2, want 800 on the long side"; fail=1
    fi
done
"$SM" tests/data/bunny.obj -o "$tmp/b.vtu" --preview "$tmp/b.png" --preview-size 300 -q || fail=1
set -- $(png_size "$tmp/b.png")
[ "$1" -eq 300 ] || [ "$2" -eq 300 ] || { echo "ERROR: --preview-size 300 gave $1 x $2"; fail=1; }

expect() { # expect CODE PATTERN -- command...
    code=$1; pat=$2; shift 3
    "$@" >"$tmp/out" 2>"$tmp/err"; rc=$?
    if [ "$rc" -ne "$code" ] || ! grep -q -- "$pat" "$tmp/err"; then
        echo "ERROR: '$*' gave $rc (want $code), stderr:"; cat "$tmp/err"; fail=1
    fi
}
expect 2 "cut" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --preview "$tmp/x.png" --cut w:0.5
expect 2 "cut" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --preview "$tmp/x.png" --cut z:1.5
expect 2 "preview-size" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --preview-size 10
expect 5 "" -- "$SM" tests/data/box.obj -o "$tmp/x.vtu" --preview /nonexistent-dir/x.png -q
exit $fail
