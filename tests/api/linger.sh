#!/bin/sh
# Lingering close: a refused upload sent without Expect: 100-continue (the client is already
# sending) has its body read and discarded before the answer, so the client gets its 413
# instead of a reset. 10 uploads of 20 MB against --max-upload 1M from a client that sends
# its whole request before reading (lib/naive_upload.py; with --linger-bytes 0 it gets a
# reset each time) each read the 413, and so does curl; with
# Expect: 100-continue the 413 comes before any body byte; a chunked body past
# --linger-bytes is cut (closed) and counted; the daemon stays healthy.
. "$(dirname "$0")/lib/common.sh"
start_shelld --max-upload 1M --linger-bytes 32M --linger-seconds 20
head -c $((20 * 1024 * 1024)) /dev/zero >"$TMP/big"
port=${URL##*:}
i=0
while [ $i -lt 10 ]; do
    got=$($PY "$ROOT/tests/api/lib/naive_upload.py" "$port" /shell $((20 * 1024 * 1024)) \
        application/x-draco)
    [ "$got" = 413 ] || fail "naive upload $i of 20 MB: '$got', expected 413"
    i=$((i + 1))
done
note "10 x 20 MB sent whole before reading, without Expect: 413 each time"
i=0
while [ $i -lt 3 ]; do
    got=$(curl -s -m 30 -o "$TMP/r.body" -D "$TMP/r.headers" -w '%{http_code} %{size_upload}' \
        -H 'Expect:' -H 'Content-Type: application/x-draco' --data-binary "@$TMP/big" \
        "$URL/shell")
    code=${got% *}
    up=${got#* }
    expect_problem "$TMP/r" 413 "$code"
    [ "$(header Connection "$TMP/r.headers" | tr 'A-Z' 'a-z')" = close ] ||
        fail "413 after lingering without Connection: close"
    [ "${up%.*}" -ge $((20 * 1024 * 1024)) ] || fail "upload $i: only $up bytes sent"
    i=$((i + 1))
done
note "3 x 20 MB by curl without Expect: 413, body discarded, Connection: close"

# with Expect: 100-continue nothing is sent: the answer comes first
got=$(curl -s -m 30 -o "$TMP/e.body" -D "$TMP/e.headers" -w '%{http_code} %{size_upload}' \
    -H 'Expect: 100-continue' -H 'Content-Type: application/x-draco' \
    --data-binary "@$TMP/big" "$URL/shell")
expect_problem "$TMP/e" 413 "${got% *}"
[ "${got#* }" -lt $((1024 * 1024)) ] || fail "Expect: 100-continue: ${got#* } bytes uploaded"
note "Expect: 100-continue: 413 before the upload (${got#* } bytes sent)"

# other early refusals linger too: 415 for a bad content type
head -c $((512 * 1024)) /dev/zero >"$TMP/half"
got=$(curl -s -m 30 -o "$TMP/m.body" -D "$TMP/m.headers" -w '%{http_code}' -H 'Expect:' \
    -H 'Content-Type: text/plain' --data-binary "@$TMP/half" "$URL/shell")
expect_problem "$TMP/m" 415 "$got"
note "415 after reading a 512 KB body"

# a chunked body (411: no length) is read up to --linger-bytes: 20 MB then 411
got=$(curl -s -m 30 -o "$TMP/c.body" -D "$TMP/c.headers" -w '%{http_code}' -H 'Expect:' \
    -H 'Transfer-Encoding: chunked' -H 'Content-Type: application/x-draco' \
    --data-binary "@$TMP/big" "$URL/shell")
expect_problem "$TMP/c" 411 "$got"
req "$TMP/met" "$URL/metrics" >/dev/null
grep -q '^shelld_lingering_total{outcome="answered"} 15$' "$TMP/met.body" ||
    fail "metrics: $(grep lingering_total "$TMP/met.body")"
stop_shelld 30
start_shelld --max-upload 1M --linger-bytes 4M
curl -s -m 30 -o /dev/null -H 'Expect:' -H 'Transfer-Encoding: chunked' \
    -H 'Content-Type: application/x-draco' --data-binary "@$TMP/big" "$URL/shell" \
    >/dev/null 2>&1
req "$TMP/met" "$URL/metrics" >/dev/null
grep -q '^shelld_lingering_total{outcome="cut"} 1$' "$TMP/met.body" ||
    fail "metrics (cut): $(grep lingering_total "$TMP/met.body")"
grep -q "closed while reading the body" "$LOG" || fail "cut not logged"
healthy
note "chunked 20 MB past --linger-bytes 4M: cut and counted; daemon healthy"
echo PASS
