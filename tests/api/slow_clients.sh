#!/bin/sh
# Slow and greedy clients cannot starve the others. 1,500 connections from one address
# (127.0.0.2) that send half a request header and wait: all but --max-conns-per-ip are
# closed at accept, /healthz and a small job from 127.0.0.1 are answered within a second
# meanwhile, and --header-timeout closes the held ones, after which that address is
# served again. Then the reserve: with the daemon nearly full of connections from
# addresses that already hold some, a new address still gets in; and a body trickling
# below --min-upload-rate is closed. Prints the figures of docs/RELIABILITY.md (held
# connections, /healthz time, the daemon's resident memory with them open).
. "$(dirname "$0")/lib/common.sh"
N=1500
# the holder needs an open file per connection: raise the soft limit if it is lower
if [ "$(ulimit -n)" != unlimited ] && [ "$(ulimit -n)" -lt $((N + 200)) ]; then
    ulimit -n $((N + 200)) 2>/dev/null || ulimit -n "$(ulimit -H -n)" 2>/dev/null ||
        note "cannot raise the open-file limit ($(ulimit -n)): fewer connections"
fi
lim=1
case "$BUILD" in *sanitize*|*tsan*) lim=3;; esac
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$TMP/in" >/dev/null || fail "inputs"
start_shelld --workers 2 --header-timeout 4 --max-conns-per-ip 64
port=${URL##*:}
S="$TMP/hold.status"
$PY "$ROOT/tests/api/lib/slow_clients.py" hold "$port" $N 127.0.0.2 40 "$S" &
HOLDER=$!
i=0
until grep -q '^opened' "$S" 2>/dev/null || [ $i -ge 200 ]; do sleep 0.1; i=$((i + 1)); done
opened=$(sed -n 's/^opened //p' "$S")
[ -n "$opened" ] || fail "the holder did not connect"
[ "$opened" -ge 1000 ] || fail "only $opened connections could be opened (open-file limit?)"
sleep 0.5
t=$(curl -s -m 10 -o "$TMP/h.body" -w '%{http_code} %{time_total}' "$URL/healthz")
[ "${t% *}" = 200 ] || fail "/healthz with $opened half-open connections: ${t% *}"
awk -v t="${t#* }" -v l=$lim 'BEGIN { exit !(t < l) }' || fail "/healthz took ${t#* } s"
j=$(curl -s -m 20 -o "$TMP/j.body" -w '%{http_code} %{time_total}' \
    -H 'Content-Type: application/x-draco' --data-binary "@$TMP/in/good_octa.drc" \
    "$URL/shell?wait=true&resolution=12&diag_samples=16")
[ "${j% *}" = 200 ] || fail "small job with $opened half-open connections: ${j% *}"
awk -v t="${j#* }" -v l=$lim 'BEGIN { exit !(t < l) }' || fail "small job took ${j#* } s"
req "$TMP/m1" "$URL/metrics" >/dev/null
held=$(sed -n 's/^shelld_connections \([0-9]*\)$/\1/p' "$TMP/m1.body")
refused=$(sed -n 's/^shelld_connections_refused_total{limit="per-ip"} \([0-9]*\)$/\1/p' "$TMP/m1.body")
[ "$held" -le 66 ] || fail "the daemon holds $held connections (--max-conns-per-ip 64)"
[ "$refused" -ge $((opened - 64)) ] || fail "refused per-ip: $refused of $opened"
rss=$(sed -n 's/^VmRSS:[[:space:]]*\([0-9]*\) kB/\1/p' "/proc/$PID/status")
note "$opened half-open connections from 127.0.0.2: daemon holds $held, refused $refused at accept; /healthz ${t#* } s, small job ${j#* } s; daemon RSS ${rss} kB"
# the header deadline frees them; the address is served again
i=0
until [ "$(sed -n 's/^open //p' "$S" | tail -n 1)" = 0 ] || [ $i -ge 100 ]; do
    sleep 0.1; i=$((i + 1))
done
[ "$(sed -n 's/^open //p' "$S" | tail -n 1)" = 0 ] || fail "held connections not closed: $(tail -n 1 "$S")"
req "$TMP/m2" "$URL/metrics" >/dev/null
closed=$(sed -n 's/^shelld_connections_closed_total{reason="header-timeout"} \([0-9]*\)$/\1/p' "$TMP/m2.body")
[ "$closed" -ge $((held - 2)) ] || fail "header-timeout closes: $closed, held $held"
[ "$(curl -s -m 5 --interface 127.0.0.2 -o /dev/null -w '%{http_code}' "$URL/healthz")" = 200 ] ||
    fail "127.0.0.2 not served after its connections were closed"
touch "$S.stop"
wait "$HOLDER"
note "after --header-timeout 4: $closed closed, 127.0.0.2 served again"
stop_shelld 30

# the reserve: 4 addresses x 16 connections against --max-conns 64 with 8 kept back
start_shelld --max-conns 64 --max-conns-per-ip 16 --conn-reserve 8 --header-timeout 30
port=${URL##*:}
: >"$S"
for a in 2 3 4 5; do
    $PY "$ROOT/tests/api/lib/slow_clients.py" hold "$port" 16 127.0.0.$a 30 "$S.$a" &
    eval "H$a=$!"
    sleep 0.3
done
i=0
until [ "$(cat "$S".[2-5] 2>/dev/null | grep -c '^opened')" = 4 ] || [ $i -ge 100 ]; do sleep 0.1; i=$((i + 1)); done
sleep 0.5
req "$TMP/m3" "$URL/metrics" >/dev/null
held=$(sed -n 's/^shelld_connections \([0-9]*\)$/\1/p' "$TMP/m3.body")
reserve=$(sed -n 's/^shelld_connections_refused_total{limit="reserve"} \([0-9]*\)$/\1/p' "$TMP/m3.body")
[ "$held" -le 57 ] || fail "the daemon holds $held connections, more than --max-conns - --conn-reserve + 1"
[ "$reserve" -ge 7 ] || fail "reserve refusals: $reserve"
[ "$(curl -s -m 5 -o /dev/null -w '%{http_code}' "$URL/healthz")" = 200 ] ||
    fail "a new address was not served from the reserve"
note "64 connections from 4 addresses: $held held, $reserve refused to keep the reserve; a new address served"
for a in 2 3 4 5; do touch "$S.$a.stop"; eval "wait \$H$a"; done
stop_shelld 30

# a body below --min-upload-rate is closed once it has had --header-timeout
start_shelld --header-timeout 2 --min-upload-rate 1K
port=${URL##*:}
s=$($PY "$ROOT/tests/api/lib/slow_clients.py" trickle "$port" 127.0.0.2 100 15)
[ "$s" != open ] || fail "a 100 bytes/s upload was not closed within 15 s"
awk -v t="$s" 'BEGIN { exit !(t >= 1.5 && t < 6) }' || fail "slow upload closed after $s s"
req "$TMP/m4" "$URL/metrics" >/dev/null
grep -q '^shelld_connections_closed_total{reason="slow-upload"} 1$' "$TMP/m4.body" ||
    fail "slow-upload not counted: $(grep closed_total "$TMP/m4.body")"
healthy
note "an upload at 100 bytes/s (--min-upload-rate 1K): closed after $s s"
echo PASS
