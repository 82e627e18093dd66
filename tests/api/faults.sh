#!/bin/sh
# shelld under client faults: clients that disconnect mid-upload, mid-SSE and mid-download
# (each more often than the limits allow, so a leaked slot or reservation would show as a
# 503/429 afterwards), a DELETE storm on queued, running and finished jobs, and a result
# store too small for any result. After each, the daemon is healthy, its gauges are back to
# zero and it still serves a full job. (--job-timeout: jobs.sh; SIGTERM: sigterm.sh.)
. "$(dirname "$0")/lib/common.sh"
bunny_drc
slow=1
case "$BUILD" in *sanitize*|*tsan*) slow=4;; esac

gauge() {   # metric name -> value
    curl -s -m 10 "$URL/metrics" | awk -v m="$1" '$1 == m {print $2}'
}

# wait_gauge NAME VALUE SECONDS
wait_gauge() {
    i=0
    while [ "$(gauge "$1")" != "$2" ] && [ $i -lt $(($3 * 10)) ]; do sleep 0.1; i=$((i + 1)); done
    [ "$(gauge "$1")" = "$2" ] || fail "$1 is $(gauge "$1"), expected $2"
}

# -- uploads cut off: 12 clients declare 1 MiB and vanish after 64 KiB. The daemon reserves
# each declared body against max-upload * (queue + workers) = 2 MiB, so one leaked
# reservation would refuse the full upload that follows.
start_shelld --workers 1 --queue 1 --max-upload 1M --heartbeat 0.2 --max-streams 4
port=${URL##*:}
$PY - "$port" <<'PYEOF' || fail "upload clients"
import socket, sys, time
port = int(sys.argv[1])
for k in range(12):
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(b"POST /shell HTTP/1.1\r\nHost: x\r\nContent-Type: application/x-draco\r\n"
              b"Content-Length: 1048576\r\n\r\n" + b"D" * 65536)
    if k % 2:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\1\0\0\0\0\0\0\0")  # RST
    s.close()
    time.sleep(0.2)
time.sleep(0.5)
PYEOF
# (a reset that arrives before the request was read leaves nothing to abort)
i=0
until [ "$(grep -c 'upload aborted' "$LOG")" -ge 6 ] || [ $i -ge $((50 * slow)) ]; do sleep 0.1; i=$((i + 1)); done
[ "$(grep -c 'upload aborted' "$LOG")" -ge 6 ] || fail "cut uploads not noticed: $(grep -c 'upload aborted' "$LOG")"
head -c 1000000 /dev/zero | tr '\0' 'x' >"$TMP/pad.bin"
code=$(req "$TMP/full" -H 'Content-Type: application/x-draco' --data-binary "@$TMP/pad.bin" "$URL/shell")
expect_problem "$TMP/full" 422 "$code"   # a 1 MB body is taken (and refused as not Draco)
code=$(req "$TMP/ok" -F "mesh=@$DRC" "$URL/shell?wait=true&resolution=24")
[ "$code" = 200 ] || fail "job after the cut uploads: $code"
note "12 uploads cut off mid-body: every reservation released, full uploads still taken"

# -- event streams cut off: a job runs long; 12 subscribers (limit 4) leave after 0.5 s.
[ "$(req "$TMP/long" -F "mesh=@$DRC" -F 'params={"resolution":400,"layers":3}' "$URL/shell")" = 202 ] || fail "long job"
L=$(jq -r .id "$TMP/long.body")
wait_state "$L" running 30
for round in 1 2 3; do
    cpids=""
    for k in 1 2 3 4; do
        curl -s -N -m 0.5 "$URL/jobs/$L/events" >"$TMP/sse$round$k" 2>/dev/null &
        cpids="$cpids $!"
    done
    for p in $cpids; do wait "$p" 2>/dev/null; done
    for k in 1 2 3 4; do
        grep -q '^event: started' "$TMP/sse$round$k" ||
            fail "round $round: a subscriber got no history: $(head -c 300 "$TMP/sse$round$k")"
    done
    wait_gauge shelld_streams 0 $((10 * slow))
done
code=$(curl -s -N -m 1 -o "$TMP/sse_after" -w '%{http_code}' "$URL/jobs/$L/events")
[ "$code" = 200 ] || fail "SSE after 12 cut streams: $code"
note "12 event streams cut off (limit 4): slots freed (heartbeat notices the gone client)"

# -- downloads cut off: clients with a 4 KiB receive buffer ask for a result of about 1 MB,
# read its first bytes and reset the connection; 6 at a time against --max-streams 4 (a
# download whose bytes all fit in the socket buffers ends early and frees its slot).
code=$(req "$TMP/dl" -X DELETE "$URL/jobs/$L")
[ "$code" = 202 ] || fail "cancel long job: $code"
wait_state "$L" canceled $((10 * slow))
code=$(req "$TMP/big" -F "mesh=@$DRC" -F 'params={"resolution":48,"layers":2,"format":"msh-ascii"}' "$URL/shell?wait=true")
[ "$code" = 200 ] || fail "big job: $code"
BIG=$(header X-Job-Id "$TMP/big.headers")
full=$(wc -c <"$TMP/big.body")
[ "$full" -gt 500000 ] || fail "result too small for the test: $full bytes"
$PY - "$port" "$BIG" >"$TMP/cut.txt" <<'PYEOF' || fail "download clients: $(cat "$TMP/cut.txt")"
import socket, sys, time
port, jid = int(sys.argv[1]), sys.argv[2]
for rnd in range(3):
    ss = []
    for k in range(6):
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.connect(("127.0.0.1", port))
        s.sendall(("GET /jobs/%s/result HTTP/1.1\r\nHost: x\r\n\r\n" % jid).encode())
        ss.append(s)
    time.sleep(0.3)
    codes = sorted(s.recv(64)[9:12].decode() for s in ss)
    print(" ".join(codes))
    assert set(codes) <= {"200", "429"} and "200" in codes, codes
    for s in ss:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\1\0\0\0\0\0\0\0")
        s.close()
    time.sleep(0.5)
PYEOF
wait_gauge shelld_streams 0 $((10 * slow))
code=$(req "$TMP/again" "$URL/jobs/$BIG/result")
[ "$code" = 200 ] && cmp -s "$TMP/again.body" "$TMP/big.body" || fail "full download after cut ones: $code"
note "18 downloads reset mid-stream, 6 at a time against a limit of 4 ($(tr '\n' ' ' <"$TMP/cut.txt")): slots freed, result intact"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
grep -q "==$PID==" "$LOG" && fail "sanitizer report"

# -- DELETE storm: 24 jobs, each deleted by 4 clients at once while the 2 workers run. The 96
# clients come from one address: above the default 64 connections per address, so on a
# loaded machine some would be refused at accept (curl 000); this part tests deletes.
start_shelld --workers 2 --queue 32 --max-conns-per-ip 256
: >"$TMP/ids"
for k in $(seq 1 24); do
    [ "$(req "$TMP/s$k" -F "mesh=@$DRC" "$URL/shell?resolution=$((24 + k))")" = 202 ] || fail "submit $k"
    jq -r .id "$TMP/s$k.body" >>"$TMP/ids"
done
pids=""
while read -r id; do
    for c in 1 2 3 4; do
        curl -s -m 30 -o /dev/null -w '%{http_code}\n' -X DELETE "$URL/jobs/$id" >>"$TMP/codes" &
        pids="$pids $!"
    done
done <"$TMP/ids"
for p in $pids; do wait "$p"; done
bad=$(grep -v -E '^(200|202|204|404)$' "$TMP/codes" | head -n 3)
[ -z "$bad" ] || fail "DELETE storm answers: $bad"
wait_gauge shelld_workers_busy 0 $((30 * slow))
wait_gauge shelld_queue_depth 0 5
while read -r id; do   # each job is canceled, or finished and deleted (404)
    code=$(req "$TMP/j" "$URL/jobs/$id")
    st=$(jq -r .status "$TMP/j.body")
    [ "$code" = 404 ] && st=gone
    case "$st" in canceled|gone|succeeded) ;; *) fail "job $id is $st after the storm";; esac
    [ "$st" = canceled ] || [ "$st" = gone ] || [ "$(curl -s -o /dev/null -w '%{http_code}' -X DELETE "$URL/jobs/$id")" = 204 ] || fail "delete of finished $id"
done <"$TMP/ids"
code=$(req "$TMP/ok2" -F "mesh=@$DRC" "$URL/shell?wait=true&resolution=24")
[ "$code" = 200 ] || fail "job after the DELETE storm: $code"
note "DELETE storm: $(wc -l <"$TMP/codes") DELETEs on 24 jobs: $(sort "$TMP/codes" | uniq -c | tr -s ' \n' ' ')"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"

# -- result store at its byte cap: a cap below any result fails the job (422 result-limit)
# instead of storing it; the daemon keeps serving.
start_shelld --workers 1 --max-results-bytes 1K
code=$(req "$TMP/cap" -F "mesh=@$DRC" "$URL/shell?wait=true&resolution=24")
expect_problem "$TMP/cap" 422 "$code"
jq -e '.type == "urn:shellmesh:problem:result-limit"' "$TMP/cap.body" >/dev/null ||
    fail "byte cap: $(cat "$TMP/cap.body")"
[ "$(gauge shelld_result_bytes)" = 0 ] || fail "result bytes $(gauge shelld_result_bytes) over a 1K cap"
healthy
note "result larger than the whole store: 422 result-limit, nothing stored"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
grep -q "==$PID==" "$LOG" && fail "sanitizer report"
echo PASS
