#!/bin/sh
# shellmesh: the daemon's tests under ThreadSanitizer (make tsan; BUILD=build/tsan).
# Runs the server's unit binaries and the API scripts whose jobs are small (shell_flow,
# errors, bad_inputs, many_jobs: concurrent submissions, polling, downloads, previews, SSE
# and deletes; linger, slow_clients: lingering close, connection limits and the sweeper;
# the bunny-at-resolution-512 jobs of jobs.sh, faults.sh and sigterm.sh take
# many minutes under TSan) against a TSan-built shelld, with one
# OpenMP thread per job (libgomp is not instrumented, so its own barriers would be reported)
# and generous request time limits (TSan runs 5-15x slower). Any report fails the run: TSan
# writes each process's reports to its own file under a fresh directory. Ends with the line
# "N passed, N failed".
set -u
BUILD=${BUILD:-build/tsan}
export BUILD
cd "$(dirname "$0")/.." || exit 1
reports=$(mktemp -d)
export TSAN_OPTIONS="halt_on_error=0 second_deadlock_stack=1 log_path=$reports/tsan suppressions=$PWD/tests/tsan.supp"
export OMP_NUM_THREADS=1 SHELLD_THREADS=1 REQ_TIMEOUT=300
passed=0
failed=0
log=$(mktemp)
check_reports() {   # name: fail it when TSan wrote a report meanwhile
    if ls "$reports"/tsan.* >/dev/null 2>&1; then
        echo "FAIL tsan.$1: ThreadSanitizer report"
        grep -h -A12 'WARNING: ThreadSanitizer' "$reports"/tsan.* | head -n 40 | sed 's/^/  /'
        mkdir -p "$reports/seen"
        mv "$reports"/tsan.* "$reports/seen/"
        return 1
    fi
    return 0
}
for t in jobq jobs evlog rstream shelld_misc framing multipart pview conns; do
    "$BUILD/tests/test_$t" >"$log" 2>&1
    p=$(grep -c '^PASS ' "$log")
    f=$(grep -c '^FAIL ' "$log")
    grep '^FAIL ' "$log"
    check_reports "test_$t" || f=$((f + 1))
    echo "unit test_$t: $p passed, $f failed"
    passed=$((passed + p)); failed=$((failed + f))
done
for s in shell_flow errors bad_inputs many_jobs linger slow_clients; do
    start=$(date +%s)
    if sh "tests/api/$s.sh" >"$log" 2>&1 && check_reports "$s"; then
        echo "PASS tsan.$s ($(( $(date +%s) - start )) s)"
        passed=$((passed + 1))
    else
        echo "FAIL tsan.$s"; tail -n 15 "$log" | sed 's/^/  /'
        check_reports "$s"
        failed=$((failed + 1))
    fi
done
rm -rf "$reports" "$log"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
