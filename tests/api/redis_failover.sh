#!/bin/sh
# Shared queue, nodes that die: a node killed (SIGKILL) mid-job stops heartbeating, another
# node claims the job after --claim-timeout and finishes it (attempt 2; the event stream
# followed on the survivor shows both starts and ends with succeeded); a job whose nodes die
# --max-attempts times fails with 500 attempts-exhausted saying why; SIGTERM on a node with a
# running job hands the job back to the queue at once, and another node finishes it.
. "$(dirname "$0")/lib/common.sh"
. "$(dirname "$0")/lib/redis.sh"
bunny_drc
start_redis
FLAGS="--workers 1 --claim-timeout 3 --max-attempts 2"
start_node A $FLAGS
start_node B $FLAGS
JOB='{"resolution":128,"layers":2}'

# runner ID: the node name (A, B, ...) whose process runs job ID
runner() {
    nid=$(curl -s -m 5 "$A_URL/jobs/$1" | jq -r .node)
    [ -n "$LIVE_URL" ] && nid=$(curl -s -m 5 "$LIVE_URL/jobs/$1" | jq -r .node)
    p=$(pid_of_node "$nid")
    for n in $NODES; do
        eval "q=\${${n}_PID:-}"
        [ "$q" = "$p" ] && { echo "$n"; return 0; }
    done
    echo "?"
}
LIVE_URL=""

[ "$(req "$TMP/s" -F "mesh=@$DRC" -F "params=$JOB" "$A_URL/shell")" = 202 ] || failn "submit"
ID=$(jq -r .id "$TMP/s.body")
wait_job "$A_URL" "$ID" running 30
sleep 0.5
R=$(runner "$ID")
case "$R" in A) S=B;; B) S=A;; *) failn "no node runs job $ID";; esac
eval "SURL=\$${S}_URL"
LIVE_URL=$SURL
curl -s -N -m 120 "$SURL/jobs/$ID/events" >"$TMP/s.sse" &
SSE=$!
kill_node "$R"
note "node $R killed (SIGKILL) while running job $ID"
wait_job "$SURL" "$ID" succeeded 120
wait "$SSE"
req "$TMP/j" "$SURL/jobs/$ID" >/dev/null
jq -e '.attempts == 2' "$TMP/j.body" >/dev/null || failn "attempts: $(jq -c '{attempts,node}' "$TMP/j.body")"
[ "$(grep -c '^event: started$' "$TMP/s.sse")" = 2 ] || failn "two starts expected in the stream"
grep '^data:' "$TMP/s.sse" | grep '"attempt":2' >/dev/null || failn "no attempt 2 start event"
grep '^event:' "$TMP/s.sse" | tail -n 1 | grep -q succeeded || failn "stream did not end with succeeded"
eval "slog=\$${S}_LOG"
grep -q "claiming a job whose node stopped heartbeating" "$slog" || failn "no claim logged on $S"
[ "$(req "$TMP/r" "$SURL/jobs/$ID/result")" = 200 ] || failn "result"
TETS=$(jq .diagnostics.tets "$TMP/j.body")
$PY -c "import meshio,sys; m=meshio.read(sys.argv[1], file_format='gmsh'); assert sum(len(c.data) for c in m.cells)==$TETS" "$TMP/r.body" ||
    failn "result unreadable"
note "node $S claimed the job after the claim timeout and finished it (attempt 2, $TETS tets)"

# Attempts used up: the job's node dies twice; the third node to take it fails it.
start_node C $FLAGS
LIVE_URL=$SURL
[ "$(req "$TMP/s2" -F "mesh=@$DRC" -F "params=$JOB" "$SURL/shell")" = 202 ] || failn "submit 2"
J2=$(jq -r .id "$TMP/s2.body")
for round in 1 2; do
    i=0
    while [ $i -lt 300 ]; do
        st=$(curl -s -m 5 "$C_URL/jobs/$J2" | jq -r '"\(.status) \(.attempts)"')
        [ "$st" = "running $round" ] && break
        sleep 0.2
        i=$((i + 1))
    done
    [ "$st" = "running $round" ] || failn "job 2 not running attempt $round: $st"
    LIVE_URL=$C_URL
    R=$(runner "$J2")
    [ "$R" != "?" ] || failn "no node runs job 2"
    kill_node "$R"
    note "job 2, attempt $round: node $R killed"
    start_node "N$round" $FLAGS
    eval "C_URL=\$N${round}_URL"
done
wait_job "$C_URL" "$J2" failed 60
code=$(req "$TMP/j2" "$C_URL/jobs/$J2")
jq -e '.error.type == "urn:shellmesh:problem:attempts-exhausted" and .error.status == 500 and
    (.error.detail | test("max-attempts 2"))' "$TMP/j2.body" >/dev/null ||
    failn "attempts-exhausted: $(jq -c .error "$TMP/j2.body")"
note "after 2 lost starts: failed, 500 attempts-exhausted ($(jq -r .error.detail "$TMP/j2.body" | cut -c1-60)...)"

# SIGTERM with --drain-timeout 0 on the only node, which runs a job: the job goes back to
# the queue at once (not counted as an attempt) and the next node finishes it.
for n in $NODES; do
    eval "q=\${${n}_PID:-}"
    if [ -n "$q" ]; then
        stop_node "$n"
        [ "$RC" = 0 ] || failn "node $n exit status $RC"
    fi
done
start_node D --workers 1 --claim-timeout 3 --drain-timeout 0
[ "$(req "$TMP/s3" -F "mesh=@$DRC" -F "params=$JOB" "$D_URL/shell")" = 202 ] || failn "submit 3"
J3=$(jq -r .id "$TMP/s3.body")
wait_job "$D_URL" "$J3" running 30
start_node E --workers 1 --claim-timeout 3
stop_node D 20
[ "$RC" = 0 ] || failn "node D exit status $RC"
grep -q "job=$J3 back in the shared queue" "$D_LOG" || failn "D did not hand job 3 back"
wait_job "$E_URL" "$J3" succeeded 120
req "$TMP/j3" "$E_URL/jobs/$J3" >/dev/null
jq -e '.attempts == 1' "$TMP/j3.body" >/dev/null || failn "job 3 attempts: $(jq .attempts "$TMP/j3.body")"
curl -s -m 10 "$E_URL/jobs/$J3/events" >"$TMP/j3.sse"
grep -q '"reason":"node-shutdown"' "$TMP/j3.sse" || failn "no requeue event"
grep -q "claiming" "$E_LOG" && failn "E claimed job 3 by timeout instead of taking it from the queue"
note "SIGTERM on D (--drain-timeout 0): job 3 back in the queue at once, finished on E"
stop_node E
[ "$RC" = 0 ] || failn "node E exit status $RC"
echo PASS
