#!/bin/sh
# shelld GET /jobs/{id}/preview.png: 409 while queued/running and after a cancel, 200 chunked
# image/png for a succeeded job that decodes (chunk CRCs, IHDR, inflated rows, colours) with
# the requested size on its long side for each cut, the same bytes each time and in parallel
# (previews take turns on --workers 1), 404 unknown job, 405, 422 for bad cut/size/unknown
# names (detail naming the parameter and range), 401 without or with a wrong token.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 1

# png FILE: prints "WIDTH HEIGHT COLOURS" of an 8-bit RGB PNG, checking every chunk's CRC,
# IEND, the inflated size and each row's filter (python3 with zlib and struct only).
png() {
    $PY - "$1" <<'PYEOF'
import struct, sys, zlib
d = open(sys.argv[1], "rb").read()
assert d[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG signature"
pos, chunks = 8, []
while pos < len(d):
    n, kind = struct.unpack(">I4s", d[pos:pos + 8])
    body = d[pos + 8:pos + 8 + n]
    crc, = struct.unpack(">I", d[pos + 8 + n:pos + 12 + n])
    assert zlib.crc32(kind + body) == crc, "bad CRC in " + kind.decode()
    chunks.append((kind, body))
    pos += 12 + n
assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND", [c[0] for c in chunks]
w, h, depth, ctype, comp, filt, inter = struct.unpack(">IIBBBBB", chunks[0][1])
assert (depth, ctype, comp, filt, inter) == (8, 2, 0, 0, 0), (depth, ctype, inter)
raw = zlib.decompress(b"".join(b for k, b in chunks if k == b"IDAT"))
stride = 3 * w
assert len(raw) == h * (stride + 1), (len(raw), w, h)
prev, colours = bytearray(stride), set()
for y in range(h):
    f, row = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
    assert f <= 4, "bad filter %d" % f
    for i in range(stride):
        a = row[i - 3] if i >= 3 else 0
        b = prev[i]
        c = prev[i - 3] if i >= 3 else 0
        if f == 1: row[i] = (row[i] + a) & 255
        elif f == 2: row[i] = (row[i] + b) & 255
        elif f == 3: row[i] = (row[i] + (a + b) // 2) & 255
        elif f == 4:
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            row[i] = (row[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
    if y % 4 == 0:
        colours.update(bytes(row[i:i + 3]) for i in range(0, stride, 12))
    prev = row
print(w, h, len(colours))
PYEOF
}

# A job that runs long on the only worker: 409 while running, and after the cancel.
code=$(req "$TMP/l" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell")
[ "$code" = 202 ] || fail "POST long job: $code"
L=$(jq -r .id "$TMP/l.body")
jq -e '.links.preview == "/jobs/'"$L"'/preview.png"' "$TMP/l.body" >/dev/null ||
    fail "no preview link: $(jq -c .links "$TMP/l.body")"
code=$(req "$TMP/p" "$URL/jobs/$L/preview.png")
expect_problem "$TMP/p" 409 "$code"
jq -e '.type == "urn:shellmesh:problem:not-finished" and (.detail | test("is (queued|running)"))' \
    "$TMP/p.body" >/dev/null || fail "409 detail: $(cat "$TMP/p.body")"
# a bad query is refused before the state (as for /result)
code=$(req "$TMP/p" "$URL/jobs/$L/preview.png?size=10")
expect_problem "$TMP/p" 422 "$code"
curl -s -m 5 -X DELETE "$URL/jobs/$L" >/dev/null
wait_state "$L" canceled 30
code=$(req "$TMP/p" "$URL/jobs/$L/preview.png")
expect_problem "$TMP/p" 409 "$code"
jq -e '.detail | test("canceled")' "$TMP/p.body" >/dev/null || fail "409 after cancel: $(cat "$TMP/p.body")"
note "preview of a running, then canceled job -> 409"

code=$(req "$TMP/j" -F "mesh=@$DRC" -F 'params={"resolution":64,"layers":2}' "$URL/shell")
[ "$code" = 202 ] || fail "POST: $code"
ID=$(jq -r .id "$TMP/j.body")
wait_state "$ID" succeeded 60

# Default: cut z:0.5, 800 px on the long side.
code=$(req "$TMP/d" "$URL/jobs/$ID/preview.png")
[ "$code" = 200 ] || fail "preview: $code $(cat "$TMP/d.body")"
[ "$(header Content-Type "$TMP/d.headers")" = image/png ] || fail "preview content type"
header Transfer-Encoding "$TMP/d.headers" | grep -qi chunked || fail "preview not chunked"
[ "$(header X-Job-Id "$TMP/d.headers")" = "$ID" ] || fail "preview X-Job-Id"
header Content-Disposition "$TMP/d.headers" | grep -q "^inline; filename=\"$ID.png\"$" ||
    fail "Content-Disposition: $(header Content-Disposition "$TMP/d.headers")"
dims=$(png "$TMP/d.body") || fail "default preview does not decode"
set -- $dims
[ "$1" = 800 ] || [ "$2" = 800 ] || fail "default preview is $1 x $2, not 800 on the long side"
[ "$1" -le 800 ] && [ "$2" -le 800 ] || fail "default preview is $1 x $2"
[ "$3" -ge 4 ] || fail "default preview has only $3 colours"
file "$TMP/d.body" | grep -q "PNG image data, $1 x $2, 8-bit/color RGB" ||
    fail "file(1): $(file "$TMP/d.body")"
note "default preview: $1 x $2, $3 colours, $(wc -c <"$TMP/d.body") bytes"

# Each cut and size: the long side is the size; xyz puts three panels side by side.
for spec in "z:0.5 300" "x 64" "y:0.3 512" "xyz 2048" "xyz:0.4 1000" "z:0 128"; do
    cut=${spec% *}; size=${spec#* }
    code=$(req "$TMP/c" "$URL/jobs/$ID/preview.png?cut=$cut&size=$size")
    [ "$code" = 200 ] || fail "cut=$cut size=$size: $code $(cat "$TMP/c.body")"
    dims=$(png "$TMP/c.body") || fail "cut=$cut size=$size does not decode"
    set -- $dims
    long=$1; [ "$2" -gt "$long" ] && long=$2
    [ "$long" = "$size" ] || fail "cut=$cut size=$size gave $1 x $2"
    case $cut in xyz*) [ "$1" -gt "$2" ] || fail "xyz preview is $1 x $2 (panels not side by side)";; esac
    cp "$TMP/c.body" "$TMP/cut_$cut.png"
done
cmp -s "$TMP/cut_xyz.png" "$TMP/cut_xyz:0.4.png" && fail "xyz and xyz:0.4 previews are identical"
note "cuts z:0.5/x/y:0.3/xyz/xyz:0.4/z:0 at 300/64/512/2048/1000/128 px"

# The same bytes every time, also four at once (they render in turn on --workers 1).
req "$TMP/again" "$URL/jobs/$ID/preview.png?cut=z:0.5&size=300" >/dev/null
cmp -s "$TMP/again.body" "$TMP/cut_z:0.5.png" || fail "the same preview differs between requests"
pids=""
for i in 1 2 3 4; do
    curl -s -m 30 -o "$TMP/par$i.png" "$URL/jobs/$ID/preview.png?cut=xyz&size=2048" &
    pids="$pids $!"
done
for p in $pids; do wait "$p" || fail "parallel preview: curl exit status $?"; done
for i in 1 2 3 4; do
    cmp -s "$TMP/par$i.png" "$TMP/cut_xyz.png" || fail "parallel preview $i differs"
done
note "repeatable, and 4 parallel previews identical"

# Errors.
bad() {   # query expected-detail-substring
    code=$(req "$TMP/e" "$URL/jobs/$ID/preview.png?$1")
    expect_problem "$TMP/e" 422 "$code"
    jq -e --arg s "$2" '.type == "urn:shellmesh:problem:invalid-parameters" and
        (.detail | contains($s))' "$TMP/e.body" >/dev/null ||
        fail "?$1: detail $(jq .detail "$TMP/e.body"), expected to contain '$2'"
}
for v in 63 2049 0 abc 800px -1 ""; do
    bad "size=$v" "parameter 'size' must be an integer in 64..2048"
done
for v in w z:1.5 z:-0.1 z: xy ""; do
    bad "cut=$v" "parameter 'cut' must be x, y, z or xyz"
done
bad "cut=z:2" "fraction in [0, 1]"
bad "format=vtu" "unknown query parameter 'format'"
bad "size=300&layers=2" "unknown query parameter 'layers'"
note "422 for bad size, cut and unknown parameters"
code=$(req "$TMP/e" "$URL/jobs/0123456789abcdef0123456789abcdef/preview.png")
expect_problem "$TMP/e" 404 "$code"
code=$(req "$TMP/e" "$URL/jobs/nope/preview.png?size=5")
expect_problem "$TMP/e" 404 "$code"
code=$(req "$TMP/e" -X POST "$URL/jobs/$ID/preview.png")
expect_problem "$TMP/e" 405 "$code"
[ "$(header Allow "$TMP/e.headers")" = "GET, HEAD" ] || fail "405 Allow header"
note "404 unknown job, 405 POST"
[ "$(req "$TMP/i" "$URL/")" = 200 ] &&
    jq -e '.routes.preview == "GET /jobs/{id}/preview.png"' "$TMP/i.body" >/dev/null ||
    fail "GET / has no preview route"
healthy
stop_shelld
[ "$RC" = 0 ] || fail "shelld exit status $RC"
grep -q "job=$ID preview sent" "$LOG" || fail "log has no 'preview sent' line"

# Authentication, as the other job routes.
start_shelld --workers 1 --token s3cr3t
AUTH="Authorization: Bearer s3cr3t"
code=$(req "$TMP/w" -H "$AUTH" -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")
[ "$code" = 200 ] || fail "wait=true with token: $code"
ID=$(header X-Job-Id "$TMP/w.headers")
code=$(req "$TMP/a" "$URL/jobs/$ID/preview.png")
expect_problem "$TMP/a" 401 "$code"
code=$(req "$TMP/a" -H 'Authorization: Bearer wrong' "$URL/jobs/$ID/preview.png?size=100")
expect_problem "$TMP/a" 401 "$code"
code=$(req "$TMP/a" -H "$AUTH" "$URL/jobs/$ID/preview.png?size=100")
[ "$code" = 200 ] || fail "preview with token: $code"
dims=$(png "$TMP/a.body") || fail "token preview does not decode"
set -- $dims
[ "$1" = 100 ] || [ "$2" = 100 ] || fail "token preview is $1 x $2"
note "401 without or with a wrong token, 200 with it"
stop_shelld
[ "$RC" = 0 ] || fail "shelld exit status $RC"
echo PASS
