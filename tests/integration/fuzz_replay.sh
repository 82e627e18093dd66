#!/bin/sh
# Replays every fuzz regression input (tests/fuzz/regressions/NAME/*: crashes, leaks and
# out-of-memory inputs the fuzzers found, kept after the fix) and every seed
# (tests/fuzz/corpus/NAME/*) through the same harness entry point, linked without libFuzzer
# (BUILD/fuzz/replay_NAME). In config=sanitize this runs under ASan + UBSan.
set -u
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=${BUILD:-build}
cd "$ROOT" || exit 1
n_bins=0
for src in tests/fuzz/fuzz_*.c; do
    name=$(basename "$src" .c)
    name=${name#fuzz_}
    bin="$BUILD/fuzz/replay_$name"
    [ -x "$bin" ] || { echo "FAIL: $bin is not built"; exit 1; }
    dirs=""
    for d in "tests/fuzz/corpus/$name" "tests/fuzz/regressions/$name"; do
        [ -d "$d" ] && dirs="$dirs $d"
    done
    [ -n "$dirs" ] || { echo "FAIL: no seeds for $name"; exit 1; }
    # shellcheck disable=SC2086
    out=$("$bin" $dirs 2>&1) || { echo "FAIL: replay_$name"; echo "$out" | tail -n 30; exit 1; }
    echo "ok: $name: $(echo "$out" | tail -n 1)"
    n_bins=$((n_bins + 1))
done
echo "PASS ($n_bins harnesses)"
