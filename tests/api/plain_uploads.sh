#!/bin/sh
# Plain mesh uploads: the box as OBJ, OFF, PLY (ASCII, binary) and STL (ASCII, binary), raw
# with each documented Content-Type, as the multipart 'mesh' part (format from the file name)
# and as application/octet-stream (sniffed): every result is byte for byte the CLI's on the
# same file. Then bad plain inputs: each a precise problem+json with the right status,
# parsing in the sandboxed child under --decode-memory; other jobs unharmed.
. "$(dirname "$0")/lib/common.sh"
CLI="$ROOT/$BUILD/shellmesh"
CONV="$ROOT/tests/api/lib/convert_mesh.py"
BOX="$ROOT/tests/data/box.obj"
cp "$BOX" "$TMP/box.obj"
$PY "$CONV" "$BOX" "$TMP/box.off" || fail "convert off"
$PY "$CONV" "$BOX" "$TMP/box.ply" || fail "convert ply"
$PY "$CONV" "$BOX" "$TMP/boxb.ply" --binary || fail "convert binary ply"
$PY "$CONV" "$BOX" "$TMP/box.stl" || fail "convert stl"
$PY "$CONV" "$BOX" "$TMP/boxb.stl" --binary || fail "convert binary stl"
start_shelld --workers 2 --max-upload 32M --max-vertices 4000000 --decode-memory 64M --decode-cpu 5

Q="wait=true&resolution=32"
for f in box.obj box.off box.ply boxb.ply box.stl boxb.stl; do
    "$CLI" -q "$TMP/$f" -o "$TMP/$f.local.msh" -r 32 || fail "CLI on $f"
    case "$f" in
    *.obj) ct=model/obj ;; *.off) ct=model/x-off ;; *.ply) ct=model/x-ply ;; *.stl) ct=model/stl ;;
    esac
    code=$(req "$TMP/raw" -H "Content-Type: $ct" --data-binary "@$TMP/$f" "$URL/shell?$Q")
    [ "$code" = 200 ] || fail "raw $f ($ct): $code $(head -c 300 "$TMP/raw.body")"
    cmp -s "$TMP/raw.body" "$TMP/$f.local.msh" || fail "raw $f: result differs from the CLI's"
    code=$(req "$TMP/mp" -F "mesh=@$TMP/$f" "$URL/shell?$Q")
    [ "$code" = 200 ] || fail "multipart $f: $code $(head -c 300 "$TMP/mp.body")"
    cmp -s "$TMP/mp.body" "$TMP/$f.local.msh" || fail "multipart $f: result differs"
    code=$(req "$TMP/oc" -H "Content-Type: application/octet-stream" --data-binary "@$TMP/$f" "$URL/shell?$Q")
    [ "$code" = 200 ] || fail "octet-stream $f: $code $(head -c 300 "$TMP/oc.body")"
    cmp -s "$TMP/oc.body" "$TMP/$f.local.msh" || fail "octet-stream $f: result differs"
    note "$f: raw $ct, multipart and octet-stream give the CLI's mesh byte for byte"
done
# the model/ply and model/off aliases; a part's own media type wins over its file name
code=$(req "$TMP/a" -H "Content-Type: model/ply" --data-binary "@$TMP/box.ply" "$URL/shell?$Q")
[ "$code" = 200 ] || fail "model/ply: $code"
code=$(req "$TMP/a" -H "Content-Type: model/off; charset=us-ascii" --data-binary "@$TMP/box.off" "$URL/shell?$Q")
[ "$code" = 200 ] || fail "model/off with a parameter: $code"
cp "$TMP/box.off" "$TMP/box_off.dat"
code=$(req "$TMP/a" -F "mesh=@$TMP/box_off.dat;type=model/x-off" "$URL/shell?$Q")
[ "$code" = 200 ] || fail "multipart part typed model/x-off: $code $(head -c 300 "$TMP/a.body")"
# async: 202, then the job's diagnostics count the box's vertices
code=$(req "$TMP/as" -H "Content-Type: model/obj" --data-binary "@$TMP/box.obj" "$URL/shell?resolution=32")
[ "$code" = 202 ] || fail "async OBJ: $code"
ID=$(jq -r .id "$TMP/as.body")
wait_state "$ID" succeeded 60
curl -s "$URL/jobs/$ID" | jq -e '.diagnostics.surface_vertices == 386' >/dev/null ||
    fail "async OBJ diagnostics"
note "aliases, typed parts and asynchronous OBJ jobs"

# expect NAME STATUS FRAGMENT curl-args...: problem+json with that status and detail fragment
expect() {
    name=$1 status=$2 frag=$3
    shift 3
    code=$(req "$TMP/$name" "$@")
    expect_problem "$TMP/$name" "$status" "$code"
    jq -r .detail "$TMP/$name.body" | grep -qF -- "$frag" ||
        fail "$name: '$frag' not in: $(jq -r .detail "$TMP/$name.body")"
    note "$name -> $status: $(jq -r .detail "$TMP/$name.body" | cut -c1-120)"
}
printf 'v 0 0 0\nv 1 0 x\nf 1 2 3\n' >"$TMP/bad_coord.obj"
printf 'v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n' >"$TMP/bad_index.obj"
printf 'v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n' >"$TMP/nan.obj"
printf 'OFF\n4 4 0\n0 0 0\n1 0 0\n' >"$TMP/short.off"
printf 'format ascii 1.0\nelement vertex 3\nend_header\n' >"$TMP/nomagic.ply"
printf 'ply\nformat ascii 1.0\nelement vertex 99999999999\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n' >"$TMP/huge.ply"
printf 'v 0 0 0\n' >"$TMP/novert.obj"
$PY - "$TMP" <<'PYEOF'
import struct, sys
d = sys.argv[1]
# binary STL claiming 2^31 triangles in 134 bytes
open(d + "/huge.stl", "wb").write(b"x" * 80 + struct.pack("<I", 2**31) + b"\0" * 50)
# binary STL cut short: 10 triangles claimed, 2 present, not text
open(d + "/cut.stl", "wb").write(b"\0" * 80 + struct.pack("<I", 10) + b"\0" * 100)
# 3 million vertices: 72 MB of doubles, more than the child's 64 MiB
with open(d + "/many.obj", "w") as f:
    f.write("v 0 0 0\n" * 3000000 + "f 1 2 3\n")
PYEOF
expect wrong_ct 415 "Content-Type 'text/plain' is not accepted" -H "Content-Type: text/plain" --data-binary "@$TMP/box.obj" "$URL/shell"
expect wrong_ct_model 415 "model/gltf-binary" -H "Content-Type: model/gltf-binary" --data-binary "@$TMP/box.obj" "$URL/shell"
expect part_ct 415 "form field 'mesh' has Content-Type 'image/png'" -F "mesh=@$TMP/box.obj;type=image/png" "$URL/shell"
expect bad_coord 422 "OBJ line 2: bad vertex coordinate 'x'" -H "Content-Type: model/obj" --data-binary "@$TMP/bad_coord.obj" "$URL/shell?wait=true"
expect bad_index 422 "triangle 0 references vertex 8 but the mesh has 3 vertices" -H "Content-Type: model/obj" --data-binary "@$TMP/bad_index.obj" "$URL/shell?wait=true"
expect nan 422 "non-finite" -F "mesh=@$TMP/nan.obj" "$URL/shell?wait=true"
expect short_off 422 "OFF line 2: header claims 4 vertices and 4 faces" -H "Content-Type: model/x-off" --data-binary "@$TMP/short.off" "$URL/shell?wait=true"
expect no_ply_line 422 "PLY byte 0: no 'ply' line" -H "Content-Type: model/x-ply" --data-binary "@$TMP/nomagic.ply" "$URL/shell"
expect huge_ply 422 "PLY line 3: 99999999999 vertices exceed the max_vertices limit of 4000000" -H "Content-Type: model/x-ply" --data-binary "@$TMP/huge.ply" "$URL/shell?wait=true"
expect huge_stl 422 "triangles exceed the max_triangles limit" -H "Content-Type: model/stl" --data-binary "@$TMP/huge.stl" "$URL/shell"
expect cut_stl 422 "header claims 10 triangles (584 bytes), but the input has 184 bytes" -H "Content-Type: model/stl" --data-binary "@$TMP/cut.stl" "$URL/shell?wait=true"
expect no_triangles 422 "the mesh is empty: 1 vertices and 0 triangles" -H "Content-Type: model/obj" --data-binary "@$TMP/novert.obj" "$URL/shell?wait=true"
expect draco_as_stl 422 "the body is a Draco file, not STL" -H "Content-Type: model/stl" --data-binary "@$ROOT/tests/data/bunny.drc" "$URL/shell"
expect ply_as_obj 422 "the body is a PLY file, not OBJ" -H "Content-Type: model/obj" --data-binary "@$TMP/box.ply" "$URL/shell"
expect unknown_bytes 422 "is not recognised" -H "Content-Type: application/octet-stream" --data-binary "garbage bytes" "$URL/shell"
expect empty_obj 400 "the request body is empty" -H "Content-Type: model/obj" --data-binary "" "$URL/shell"
expect sandbox_memory 422 "memory limit of 64 MiB (SM_ELIMIT)" -H "Content-Type: model/obj" --data-binary "@$TMP/many.obj" "$URL/shell?wait=true"
head -c 40000000 /dev/zero >"$TMP/big.stl"
expect too_large 413 "exceeds the limit" -H "Content-Type: model/stl" -H 'Expect: 100-continue' --data-binary "@$TMP/big.stl" "$URL/shell"

# other jobs unharmed: the daemon is healthy and still meshes
healthy
code=$(req "$TMP/after" -H "Content-Type: model/obj" --data-binary "@$TMP/box.obj" "$URL/shell?$Q")
[ "$code" = 200 ] && cmp -s "$TMP/after.body" "$TMP/box.obj.local.msh" || fail "good OBJ after the bad ones: $code"
kill -0 "$PID" || fail "daemon died"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS"
