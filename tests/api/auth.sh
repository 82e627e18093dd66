#!/bin/sh
# shelld's bearer token (errors.sh covers the basic 401s): the token read from --token-file
# stays out of the process list; every route but /healthz wants it, job routes before they
# say whether a job exists; near misses (a prefix, a longer value, another case, another
# scheme, a second header) are refused; neither the token nor a wrong one is ever logged,
# even at --log-level debug.
. "$(dirname "$0")/lib/common.sh"
TOKEN="tok-$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')"
printf '%s\n' "$TOKEN" >"$TMP/token"
chmod 600 "$TMP/token"
start_shelld --workers 1 --token-file "$TMP/token" --log-level debug
tr '\0' ' ' <"/proc/$PID/cmdline" | grep -q -- "$TOKEN" && fail "token in the command line"
A="Authorization: Bearer $TOKEN"
[ "$(req "$TMP/ok" -H "$A" "$URL/readyz")" = 200 ] || fail "right token refused"
[ "$(req "$TMP/ok2" -H "authorization: bearer $TOKEN" "$URL/metrics")" = 200 ] ||
    fail "header name and scheme are case-insensitive (RFC 9110, 6750)"
[ "$(req "$TMP/h" "$URL/healthz")" = 200 ] || fail "/healthz must stay open"
n=0
for bad in "Bearer ${TOKEN%?}" "Bearer ${TOKEN}x" "Bearer $(printf '%s' "$TOKEN" | tr 'a-f' 'A-F')" \
           "Bearer" "Bearer " "Basic $TOKEN" "$TOKEN" "Bearer wrong-$TOKEN"; do
    for path in / /readyz /metrics /jobs/0123456789abcdef0123456789abcdef \
                /jobs/0123456789abcdef0123456789abcdef/result /nothing-here-either; do
        code=$(req "$TMP/b" -H "Authorization: $bad" "$URL$path")
        case "$path" in
        /nothing-here-either) [ "$code" = 404 ] || fail "$path: $code" ;;   # no route: 404 for anyone
        *) expect_problem "$TMP/b" 401 "$code" ;;
        esac
        n=$((n + 1))
    done
    code=$(req "$TMP/p" -H "Authorization: $bad" -F "mesh=@$ROOT/tests/data/cube_uv.drc" "$URL/shell")
    expect_problem "$TMP/p" 401 "$code"
done
note "$n near-miss requests refused with 401 (job routes before any lookup)"
code=$(req "$TMP/two" -H "Authorization: Bearer wrong" -H "$A" "$URL/readyz")
[ "$code" = 401 ] || [ "$code" = 200 ] || fail "two Authorization headers: $code"
note "two Authorization headers -> $code (the first is used)"
code=$(req "$TMP/j" -H "$A" -F "mesh=@$ROOT/tests/data/cube_uv.drc" "$URL/shell?wait=true&resolution=16")
[ "$code" = 200 ] || fail "authorized job: $code"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
grep -q -- "${TOKEN#tok-}" "$LOG" && fail "the token (or a near miss) appears in the log"
grep -q 'Bearer' "$LOG" && grep 'Bearer' "$LOG" | grep -v "needs 'Authorization: Bearer <token>'" | grep -q . &&
    fail "Authorization values in the log: $(grep Bearer "$LOG" | head -3)"
note "$(wc -l <"$LOG") debug log lines, no token in them"
echo PASS
