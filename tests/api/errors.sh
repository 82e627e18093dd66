#!/bin/sh
# shelld error answers, each provoked: 400 (framing, JSON, multipart), 401, 404, 405, 409,
# 411, 413 (before the upload), 415, 422 (parameters naming field and range, unknown keys),
# all as application/problem+json; the daemon stays healthy.
. "$(dirname "$0")/lib/common.sh"
bunny_drc
start_shelld --workers 1 --max-upload 200K

# raw HTTP for framing that curl will not produce: prints the status code
raw() {
    $PY - "$URL" "$1" <<'PYEOF'
import socket, sys, urllib.parse
u = urllib.parse.urlparse(sys.argv[1])
s = socket.create_connection((u.hostname, u.port), timeout=10)
s.sendall(sys.argv[2].encode().replace(b"\\r\\n", b"\r\n"))
data = b""
try:
    while b"\r\n\r\n" not in data:
        chunk = s.recv(4096)
        if not chunk:
            break
        data += chunk
except socket.timeout:
    pass
line = data.split(b"\r\n", 1)[0].decode(errors="replace")
print(line.split(" ")[1] if line.startswith("HTTP/") else "none:" + line)
PYEOF
}

c=$(raw 'POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\nContent-Length: 5\r\nContent-Length: 5\r\n\r\nhello')
[ "$c" = 400 ] || fail "duplicate Content-Length: $c"
c=$(raw 'POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\nContent-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n')
[ "$c" = 400 ] || fail "Content-Length with chunked: $c"
c=$(raw 'POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\nTransfer-Encoding: gzip\r\n\r\nhello')
[ "$c" = 400 ] || fail "Transfer-Encoding gzip: $c"
c=$(raw 'GET /healthz HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\nab')
[ "$c" = 400 ] || fail "duplicate Content-Length on GET: $c"
note "400 for ambiguous framing (duplicate Content-Length, CL + chunked, TE gzip)"

c=$(raw 'POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n')
[ "$c" = 411 ] || fail "chunked upload: $c"
c=$(raw 'POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\n\r\n')
[ "$c" = 411 ] || fail "no Content-Length: $c"
note "411 without a Content-Length"

# 413 before the body: curl must not upload (it waits for 100-continue and gets 413).
head -c 300000 /dev/urandom >"$TMP/big.bin"
code=$(curl -s -m 30 -o "$TMP/big.body" -D "$TMP/big.headers" -w '%{http_code} %{size_upload}' \
    -H 'Content-Type: application/x-draco' -H 'Expect: 100-continue' \
    --data-binary "@$TMP/big.bin" "$URL/shell")
set -- $code
expect_problem "$TMP/big" 413 "$1"
[ "$2" -lt 300000 ] || fail "413: curl uploaded $2 bytes"
jq -e '.detail | test("204800")' "$TMP/big.body" >/dev/null || fail "413 detail: $(cat "$TMP/big.body")"
note "413 before the upload ($2 of 300000 bytes sent)"

code=$(req "$TMP/m" -H 'Content-Type: text/plain' --data-binary "@$DRC" "$URL/shell")
expect_problem "$TMP/m" 415 "$code"
code=$(req "$TMP/m2" --data-binary "@$DRC" "$URL/shell")
expect_problem "$TMP/m2" 415 "$code"
note "415 for text/plain and form-urlencoded"

code=$(req "$TMP/j" -F "mesh=@$DRC" -F 'params={"resolution": 96,' "$URL/shell")
expect_problem "$TMP/j" 400 "$code"
jq -e '.type == "urn:shellmesh:problem:malformed-json"' "$TMP/j.body" >/dev/null || fail "malformed JSON type"
code=$(req "$TMP/mp" -H 'Content-Type: multipart/form-data; boundary=XyZ' --data-binary 'garbage without boundary' "$URL/shell")
expect_problem "$TMP/mp" 400 "$code"
code=$(req "$TMP/mp2" -H 'Content-Type: multipart/form-data' --data-binary 'x' "$URL/shell")
expect_problem "$TMP/mp2" 400 "$code"
note "400 for malformed JSON and multipart"

check422() {   # name, curl args...; detail must match $REGEX
    n=$1; shift
    code=$(req "$TMP/$n" "$@")
    expect_problem "$TMP/$n" 422 "$code"
    jq -e --arg re "$REGEX" '.detail | test($re)' "$TMP/$n.body" >/dev/null ||
        fail "$n: detail $(jq .detail "$TMP/$n.body") does not match /$REGEX/"
}
REGEX="'resolution'.*8\\.\\.512.*4"
check422 res -F "mesh=@$DRC" -F 'params={"resolution":4}' "$URL/shell"
REGEX="'layers'.*1\\.\\.64"
check422 layers -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?layers=65"
REGEX="'rho'.*\\(-1, 1\\)"
check422 rho -F "mesh=@$DRC" -F 'params={"rho":"high"}' "$URL/shell"
REGEX="unknown parameter 'colour'"
check422 unknown -F "mesh=@$DRC" -F 'params={"colour":"red"}' "$URL/shell"
REGEX="'format'.*msh"
check422 fmt -F "mesh=@$DRC" -F 'params={"format":"stl"}' "$URL/shell"
REGEX="unknown query parameter 'threads'"
check422 threads -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?threads=8"
REGEX="'spacing'"
check422 spacing -H 'Content-Type: application/x-draco' --data-binary "@$DRC" "$URL/shell?spacing=log"
REGEX="'mesh'.*missing"
check422 nomesh -F 'params={"layers":2}' "$URL/shell"
REGEX="unknown form field 'extra'"
check422 extra -F "mesh=@$DRC" -F 'extra=1' "$URL/shell"
REGEX="given twice"
check422 twice -F "mesh=@$DRC" -F 'params={"layers":2,"layers":3}' "$URL/shell"
note "422 naming the field and its allowed range; unknown keys and fields refused"

code=$(req "$TMP/nf" "$URL/jobs/0123456789abcdef0123456789abcdef")
expect_problem "$TMP/nf" 404 "$code"
code=$(req "$TMP/nf2" "$URL/jobs/../../etc/passwd")
expect_problem "$TMP/nf2" 404 "$code"
code=$(req "$TMP/nf3" "$URL/nothing-here")
expect_problem "$TMP/nf3" 404 "$code"
code=$(req "$TMP/nf4" -X DELETE "$URL/jobs/0123456789abcdef0123456789abcdef")
expect_problem "$TMP/nf4" 404 "$code"
code=$(req "$TMP/nf5" "$URL/jobs/0123456789abcdef0123456789abcdef/events")
expect_problem "$TMP/nf5" 404 "$code"
note "404 for unknown jobs and routes"

code=$(req "$TMP/me" -X PUT "$URL/shell")
expect_problem "$TMP/me" 405 "$code"
[ "$(header Allow "$TMP/me.headers")" = POST ] || fail "405 Allow header"
code=$(req "$TMP/me2" -X POST "$URL/healthz")
expect_problem "$TMP/me2" 405 "$code"
note "405 with Allow"

# 409: result of a job that has not finished (a long job on the only worker).
code=$(req "$TMP/long" -F "mesh=@$DRC" -F 'params={"resolution":512,"layers":3}' "$URL/shell")
[ "$code" = 202 ] || fail "long job: $code"
LID=$(jq -r .id "$TMP/long.body")
code=$(req "$TMP/early" "$URL/jobs/$LID/result")
expect_problem "$TMP/early" 409 "$code"
[ "$(req "$TMP/del" -X DELETE "$URL/jobs/$LID")" = 202 ] || [ "$(jq -r .status "$TMP/del.body")" = canceled ] ||
    fail "DELETE long job: $(cat "$TMP/del.body")"
wait_state "$LID" canceled 10
code=$(req "$TMP/late" "$URL/jobs/$LID/result")
expect_problem "$TMP/late" 409 "$code"
code=$(req "$TMP/badfmt" "$URL/jobs/$LID/result?format=obj")
expect_problem "$TMP/badfmt" 422 "$code"
note "409 for the result of an unfinished job"

healthy
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# 401: with a token every route but /healthz needs it.
start_shelld --workers 1 --token s3cret-token
code=$(req "$TMP/a1" "$URL/readyz")
expect_problem "$TMP/a1" 401 "$code"
header WWW-Authenticate "$TMP/a1.headers" | grep -q '^Bearer' || fail "401 without WWW-Authenticate"
code=$(req "$TMP/a2" -H 'Authorization: Bearer wrong' -F "mesh=@$DRC" "$URL/shell")
expect_problem "$TMP/a2" 401 "$code"
code=$(req "$TMP/a3" -H 'Authorization: Bearer s3cret-token-and-more' "$URL/metrics")
expect_problem "$TMP/a3" 401 "$code"
code=$(req "$TMP/a4" -H 'Authorization: Basic czNjcmV0LXRva2Vu' "$URL/metrics")
expect_problem "$TMP/a4" 401 "$code"
[ "$(req "$TMP/a5" "$URL/healthz")" = 200 ] || fail "healthz must not need the token"
[ "$(req "$TMP/a6" -H 'Authorization: Bearer s3cret-token' "$URL/readyz")" = 200 ] || fail "token refused"
code=$(req "$TMP/a7" -H 'Authorization: Bearer s3cret-token' -F "mesh=@$DRC" -F 'params={"resolution":32}' "$URL/shell?wait=true")
[ "$code" = 200 ] || fail "authorized wait=true: $code"
note "401 without or with a wrong token; /healthz open"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo PASS
