#!/bin/sh
# Many jobs through one daemon, then a clean exit: the leak run. tests/load/shload submits
# small jobs on 4 connections for 10 s (each also polled), up to 30 of them are downloaded in
# every format, previewed, followed over SSE and deleted; then SIGTERM. Under config=sanitize
# LeakSanitizer checks the daemon at exit (and the job store frees every job it still
# holds), so anything a job leaked shows as a report and a non-zero exit status. Every
# accepted job must have succeeded.
. "$(dirname "$0")/lib/common.sh"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$TMP/in" >/dev/null || fail "inputs"
start_shelld --workers 2 --queue 32 --result-ttl 600
port=${URL##*:}
if ! "$ROOT/$BUILD/load/shload" --port "$port" --conns 4 --seconds 10 --get-ratio 1 \
    --mesh "$TMP/in/good_octa.drc" --query "resolution=12&diag_samples=16" >"$TMP/load.out" 2>&1; then
    # Under ASan (gcc 12's libasan) a Draco child forked from the multi-threaded daemon can
    # deadlock in the sanitizer's own locks; the parent's wall-clock limit kills it and the
    # job fails cleanly (422). That, and only that, is tolerated in the sanitizer build, for
    # at most 2 % of the jobs; a release build must lose nothing.
    case "$BUILD" in *sanitize*) ;; *) fail "load client: $(cat "$TMP/load.out")" ;; esac
    grep -q 'is gone (404)\|not final after' "$TMP/load.out" && fail "lost jobs: $(cat "$TMP/load.out")"
    nfail=$(grep -c 'ended failed' "$TMP/load.out")
    nwall=$(grep 'ended failed' "$TMP/load.out" | grep -c 'wall-clock limit')
    nacc=$(sed -n 's/^accepted jobs \([0-9]*\).*/\1/p' "$TMP/load.out")
    [ "$nfail" = "$nwall" ] && [ $((nfail * 50)) -le "${nacc:-0}" ] ||
        fail "load client: $(cat "$TMP/load.out")"
    note "ASan build: $nfail of $nacc decoding children hung in the sanitizer and were killed"
fi
n=$(sed -n 's/^accepted jobs \([0-9]*\).*/\1/p' "$TMP/load.out")
[ "${n:-0}" -ge 20 ] || fail "only ${n:-0} jobs accepted: $(cat "$TMP/load.out")"
note "$(grep -E '^(accepted|drained|lost)' "$TMP/load.out" | tr '\n' ' ')"
k=0
# the ids of succeeded jobs, from the log; every third one exercised in full
for id in $(sed -n 's/.*job=\([0-9a-f]\{32\}\) succeeded: .*/\1/p' "$LOG" | awk 'NR % 3 == 0' | head -n 30); do
    for f in msh msh-ascii vtu vtk mesh node ele; do
        [ "$(req "$TMP/r" "$URL/jobs/$id/result?format=$f")" = 200 ] || fail "result $id $f"
    done
    [ "$(req "$TMP/p" "$URL/jobs/$id/preview.png?size=64&cut=xyz")" = 200 ] || fail "preview $id"
    curl -s -m 10 "$URL/jobs/$id/events" | grep -q '^event: succeeded' || fail "events $id"
    [ "$(req "$TMP/d" -X DELETE "$URL/jobs/$id")" = 204 ] || fail "delete $id"
    k=$((k + 1))
done
[ "$k" -ge 5 ] || fail "only $k jobs exercised"
note "$k jobs downloaded in 7 formats, previewed, streamed and deleted"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC (a LeakSanitizer report exits non-zero)"
grep -q "LeakSanitizer\|==$PID==" "$LOG" && fail "sanitizer report: $(grep -A5 'ERROR' "$LOG" | head -20)"
echo PASS
