#!/bin/sh
# shelld and untrusted Draco: random bytes, every kind of truncation, a corrupted body, a
# header claiming huge counts and a stream that makes the decoder allocate without bound all
# give 422 with a reason, and the daemon stays healthy and still meshes a good file after.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 2 --decode-memory 64M --decode-cpu 5
size=$(wc -c <"$DRC")

post_raw() {   # file -> status (waits for the job, so decoding failures are 422 too)
    req "$TMP/h" -H 'Content-Type: application/x-draco' --data-binary "@$1" "$URL/shell?wait=true&resolution=32"
}

i=0
for seed in 1 2 3 4 5; do
    head -c $((seed * 997)) /dev/urandom >"$TMP/rand.drc"
    code=$(post_raw "$TMP/rand.drc")
    expect_problem "$TMP/h" 422 "$code"
    i=$((i + 1))
done
note "$i random-bytes bodies -> 422 ($(jq -r .detail "$TMP/h.body" | cut -c1-100))"

for cut in 4 8 11 15 20 40 100 500 $((size / 3)) $((size / 2)) $((size - 200)) $((size - 20)) $((size - 1)); do
    head -c "$cut" "$DRC" >"$TMP/trunc.drc"
    code=$(post_raw "$TMP/trunc.drc")
    expect_problem "$TMP/h" 422 "$code"
done
note "truncated at 13 lengths -> 422 ($(jq -r .detail "$TMP/h.body" | cut -c1-100))"

# Flip bytes in the middle of a valid file: either refused with 422 or meshed (never a crash).
$PY - "$DRC" "$TMP/flip.drc" <<'PYEOF'
import sys
b = bytearray(open(sys.argv[1], "rb").read())
for k in range(40, len(b), 97):
    b[k] ^= 0x5a
open(sys.argv[2], "wb").write(b)
PYEOF
code=$(post_raw "$TMP/flip.drc")
[ "$code" = 422 ] || [ "$code" = 200 ] || fail "corrupted Draco: $code $(head -c 300 "$TMP/h.body")"
note "corrupted Draco -> $code"

# A valid header that claims far more vertices than the limit allows: refused up front.
$PY - "$TMP/huge.drc" <<'PYEOF'
import sys
# "DRACO", version 2.2, encoder type 1 (triangular mesh), method 1 (edgebreaker), flags 0,
# then the edgebreaker header: traversal 0, vertices, faces, 1 attribute, symbols, split
# vertices; counts far beyond what 64 bytes can encode.
hdr = b"DRACO" + bytes([2, 2, 1, 1, 0, 0, 0])
def varint(n):
    out = bytearray()
    while True:
        b = n & 0x7F; n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n: return bytes(out)
n = 3_000_000_000
open(sys.argv[1], "wb").write(hdr + varint(n) + varint(n) + bytes([1]) + varint(n) + varint(0)
                              + b"\0" * 64)
PYEOF
code=$(post_raw "$TMP/huge.drc")
expect_problem "$TMP/h" 422 "$code"
note "header claiming huge counts -> 422 ($(jq -r .detail "$TMP/h.body" | cut -c1-100))"

# tests/data/hostile_alloc.drc passes the header checks but makes Draco allocate ~260 MB:
# the decoding child hits its address-space limit, the job fails with 422.
if [ -f "$ROOT/tests/data/hostile_alloc.drc" ]; then
    code=$(post_raw "$ROOT/tests/data/hostile_alloc.drc")
    expect_problem "$TMP/h" 422 "$code"
    note "hostile_alloc.drc -> 422 ($(jq -r .detail "$TMP/h.body" | cut -c1-120))"
fi

# Not even Draco: an OBJ file sent as x-draco, and an empty multipart mesh part.
code=$(req "$TMP/obj" -H 'Content-Type: application/x-draco' --data-binary "@$ROOT/tests/data/box.obj" "$URL/shell")
expect_problem "$TMP/obj" 422 "$code"
: >"$TMP/empty.drc"
code=$(req "$TMP/empty" -F "mesh=@$TMP/empty.drc" "$URL/shell")
expect_problem "$TMP/empty" 422 "$code"
note "OBJ bytes and an empty mesh part -> 422"

healthy
code=$(req "$TMP/good" -F "mesh=@$DRC" -F 'params={"resolution":48}' "$URL/shell?wait=true")
[ "$code" = 200 ] || fail "good mesh after the hostile ones: $code"
head -c 11 "$TMP/good.body" | grep -q '^\$MeshFormat' || fail "not a .msh answer"
kill -0 "$PID" || fail "daemon died"
# (a sanitizer build's decoding child may print its own out-of-memory report: that is the
# child dying as designed; only a report from the daemon's pid is a failure)
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon itself"
note "daemon healthy, good mesh still served"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo PASS
