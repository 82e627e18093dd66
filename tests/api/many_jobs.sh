#!/bin/sh
# Many jobs through one daemon, then a clean exit: the leak run. tests/load/shload submits
# small jobs on 4 connections for 10 s or until 4,000 are accepted (each also polled; the
# daemon keeps at most 10,000 finished jobs, and a fast machine submits ~1,000 a second), up to 30 of them are downloaded in
# every format, previewed, followed over SSE and deleted; then SIGTERM. Under config=sanitize
# LeakSanitizer checks the daemon at exit (and the job store frees every job it still
# holds), so anything a job leaked shows as a report and a non-zero exit status. Every
# accepted job must have succeeded, in every build (the Draco children are forked by the
# daemon's single-threaded zygote, so no sanitizer lock is inherited from another thread).
. "$(dirname "$0")/lib/common.sh"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$TMP/in" >/dev/null || fail "inputs"
start_shelld --workers 2 --queue 32 --result-ttl 600
port=${URL##*:}
"$ROOT/$BUILD/load/shload" --port "$port" --conns 4 --seconds 10 --get-ratio 1 --max-jobs 4000 \
    --mesh "$TMP/in/good_octa.drc" --query "resolution=12&diag_samples=16" >"$TMP/load.out" 2>&1 ||
    fail "load client: $(cat "$TMP/load.out")"
n=$(sed -n 's/^accepted jobs \([0-9]*\).*/\1/p' "$TMP/load.out")
[ "${n:-0}" -ge 20 ] || fail "only ${n:-0} jobs accepted: $(cat "$TMP/load.out")"
note "$(grep -E '^(accepted|drained|lost)' "$TMP/load.out" | tr '\n' ' ')"
formats="msh msh-ascii vtu vtk mesh node ele"
k=0
# the ids of succeeded jobs, from the log; every third one exercised in full
for id in $(sed -n 's/.*job=\([0-9a-f]\{32\}\) succeeded: .*/\1/p' "$LOG" | awk 'NR % 3 == 0' | head -n 30); do
    for f in $formats; do
        [ "$(req "$TMP/r" "$URL/jobs/$id/result?format=$f")" = 200 ] || fail "result $id $f"
    done
    [ "$(req "$TMP/p" "$URL/jobs/$id/preview.png?size=64&cut=xyz")" = 200 ] || fail "preview $id"
    curl -s -m 10 "$URL/jobs/$id/events" | grep -q '^event: succeeded' || fail "events $id"
    [ "$(req "$TMP/d" -X DELETE "$URL/jobs/$id")" = 204 ] || fail "delete $id"
    k=$((k + 1))
done
[ "$k" -ge 5 ] || fail "only $k jobs exercised"
note "$k jobs downloaded ($formats), previewed, streamed and deleted"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC (a LeakSanitizer report exits non-zero)"
grep -q "LeakSanitizer\|==$PID==" "$LOG" && fail "sanitizer report: $(grep -A5 'ERROR' "$LOG" | head -20)"
echo PASS
