#!/bin/sh
# shellmesh: runs every libFuzzer harness (make fuzz) for FUZZ_SECONDS each.
#   tests/fuzz/run.sh [NAME...]       default: every build/fuzz/fuzz_* binary
# Seeds: tests/fuzz/corpus/NAME/ (kept small, in git). New inputs go to a work corpus under
# build/fuzz/corpus/NAME/ (not in git). A crash, leak, timeout or out-of-memory input is
# copied to tests/fuzz/regressions/NAME/, which make test replays (tests/integration/
# fuzz_replay.sh). Prints one summary line per harness: runs, execs/s, coverage, findings.
set -u
BUILD=${BUILD:-build/fuzz}
FUZZ_SECONDS=${FUZZ_SECONDS:-60}
cd "$(dirname "$0")/../.." || exit 1
names="$*"
if [ -z "$names" ]; then
    for b in "$BUILD"/fuzz/fuzz_*; do
        [ -x "$b" ] && names="$names ${b##*/fuzz_}"
    done
fi
[ -n "$names" ] || { echo "no fuzz harnesses in $BUILD/fuzz (make config=fuzz fuzz-build)"; exit 1; }
# Leaks are checked by libFuzzer itself (-detect_leaks); the daemon harness keeps threads.
export ASAN_OPTIONS=${ASAN_OPTIONS:-abort_on_error=0:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
bad=0
summary=""
for n in $names; do
    bin="$BUILD/fuzz/fuzz_$n"
    [ -x "$bin" ] || { echo "missing $bin"; bad=1; continue; }
    work="$BUILD/corpus/$n"
    art="$BUILD/artifacts/$n"
    mkdir -p "$work" "$art" "tests/fuzz/corpus/$n"
    log="$BUILD/fuzz_$n.log"
    # -fork is not used: the daemon harness keeps state across inputs on purpose.
    extra=""
    case $n in
    http) extra="-timeout=20" ;;
    draco) extra="-timeout=20" ;;
    *) extra="-timeout=10" ;;
    esac
    dict=""
    [ -f "tests/fuzz/$n.dict" ] && dict="-dict=tests/fuzz/$n.dict"
    echo "fuzz $n: $FUZZ_SECONDS s"
    # shellcheck disable=SC2086
    "$bin" -max_total_time="$FUZZ_SECONDS" -rss_limit_mb=2048 -malloc_limit_mb=1024 \
        -max_len=65536 -print_final_stats=1 $extra $dict -artifact_prefix="$art/" \
        "$work" "tests/fuzz/corpus/$n" >"$log" 2>&1
    rc=$?
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    eps=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -n 1)
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 | sed 's/cov: //')
    found=0
    for f in "$art"/*; do
        [ -f "$f" ] || continue
        mkdir -p "tests/fuzz/regressions/$n"
        cp "$f" "tests/fuzz/regressions/$n/"
        echo "  finding: $f -> tests/fuzz/regressions/$n/$(basename "$f")"
        found=$((found + 1))
        rm -f "$f"
    done
    line="fuzz $n: ${runs:-?} runs in $FUZZ_SECONDS s, ${eps:-?} execs/s, cov ${cov:-?}, findings $found (exit $rc)"
    echo "$line"
    summary="$summary$line
"
    if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
        bad=1
        grep -E 'ERROR|SUMMARY|==[0-9]+==|Test unit written' "$log" | head -n 20 | sed 's/^/  /'
    fi
done
printf '%s' "$summary"
[ "$bad" -eq 0 ]
