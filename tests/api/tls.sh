#!/bin/sh
# shelld over HTTPS (libmicrohttpd with GnuTLS): --tls-cert/--tls-key serve TLS with a
# self-signed certificate made here; a job runs end to end over HTTPS with the bearer token;
# plain HTTP on the TLS port gets no answer; a key that does not match the certificate, or
# only one of the two flags, stops the daemon at start-up with a message.
. "$(dirname "$0")/lib/common.sh"
command -v openssl >/dev/null || fail "openssl is needed to make a test certificate"
openssl req -x509 -newkey rsa:2048 -nodes -subj /CN=127.0.0.1 -addext subjectAltName=IP:127.0.0.1 \
    -days 2 -keyout "$TMP/key.pem" -out "$TMP/cert.pem" >/dev/null 2>&1 || fail "openssl req"
openssl req -x509 -newkey rsa:2048 -nodes -subj /CN=other -days 2 -keyout "$TMP/key2.pem" \
    -out "$TMP/cert2.pem" >/dev/null 2>&1 || fail "openssl req 2"
start_shelld --workers 1 --tls-cert "$TMP/cert.pem" --tls-key "$TMP/key.pem" --token t0k
case "$URL" in https://*) ;; *) fail "not https: $URL" ;; esac
C="--cacert $TMP/cert.pem"
# shellcheck disable=SC2086
[ "$(req "$TMP/h" $C "$URL/healthz")" = 200 ] || fail "healthz over TLS"
# shellcheck disable=SC2086
code=$(req "$TMP/a" $C "$URL/readyz")
expect_problem "$TMP/a" 401 "$code"
# shellcheck disable=SC2086
code=$(req "$TMP/j" $C -H 'Authorization: Bearer t0k' -F "mesh=@$ROOT/tests/data/cube_uv.drc" \
    "$URL/shell?wait=true&resolution=16")
[ "$code" = 200 ] || fail "job over TLS: $code"
head -c 11 "$TMP/j.body" | grep -q '^\$MeshFormat' || fail "not a mesh"
[ "$(req "$TMP/v" "$URL/healthz")" = 000 ] || fail "the certificate must be verified by clients"
plain="http://${URL#https://}"
code=$(curl -s -m 5 -o /dev/null -w '%{http_code}' "$plain/healthz")
[ "$code" = 000 ] || fail "plain HTTP on the TLS port answered $code"
note "HTTPS: healthz, 401 without the token, a job end to end; plain HTTP refused"
# the clients: shellmesh --server and the Python client trust the certificate with --cacert
"$ROOT/$BUILD/shellmesh" -q --server "$URL" --cacert "$TMP/cert.pem" --token t0k \
    "$ROOT/tests/data/cube_uv.drc" -o "$TMP/c.vtu" -r 16 || fail "shellmesh --server over TLS"
grep -q '<VTKFile' "$TMP/c.vtu" || fail "shellmesh --server over TLS: no mesh"
"$ROOT/$BUILD/shellmesh" -q --server "$URL" --token t0k "$ROOT/tests/data/cube_uv.drc" \
    -o "$TMP/c2.vtu" -r 16 2>"$TMP/c2.err"
[ $? = 6 ] && grep -qi "certificate" "$TMP/c2.err" || fail "an unknown certificate must fail: $(cat "$TMP/c2.err")"
$PY "$ROOT/clients/python/shellmesh_client.py" -q --server "$URL" --cacert "$TMP/cert.pem" \
    --token t0k "$ROOT/tests/data/cube_uv.drc" -o "$TMP/p.msh" --param resolution=16 ||
    fail "Python client over TLS"
head -c 11 "$TMP/p.msh" | grep -q '^\$MeshFormat' || fail "Python client over TLS: not a mesh"
note "clients over HTTPS with --cacert; an untrusted certificate fails (exit 6)"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
"$SHELLD" --port 0 --tls-cert "$TMP/cert.pem" --tls-key "$TMP/key2.pem" 2>"$TMP/bad.log" &
bp=$!
i=0
while kill -0 "$bp" 2>/dev/null && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
kill -0 "$bp" 2>/dev/null && { kill -9 "$bp"; fail "started with a key of another certificate"; }
wait "$bp"
[ $? != 0 ] || fail "exit status 0 with a mismatched key"
grep -q "certificate and key do not load or do not match" "$TMP/bad.log" || fail "message: $(cat "$TMP/bad.log")"
"$SHELLD" --port 0 --tls-cert "$TMP/cert.pem" 2>"$TMP/one.log" && fail "started with --tls-cert alone"
grep -q -- "--tls-cert and --tls-key go together" "$TMP/one.log" || fail "message: $(cat "$TMP/one.log")"
grep -q "PRIVATE KEY" "$TMP/bad.log" "$TMP/one.log" "$LOG" && fail "key material in a log"
note "mismatched key and a lone --tls-cert refused at start-up"
echo PASS
