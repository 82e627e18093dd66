#!/bin/sh
# shellmesh: runs every test and prints one closing line "N passed, N failed".
#   tests/run.sh            unit binaries, then integration scripts
#   tests/run.sh unit       unit binaries only
# SM_SKIP="name ..." leaves out integration scripts by name (e.g. cli_methods), each
# reported as a SKIP line; SM_NO_API=1 leaves out every tests/api/ script (the daemon).
# Unit binaries print PASS/FAIL lines; integration scripts (tests/integration/*.sh and
# tests/api/*.sh) exit 0 on success and are counted as one test each.
set -u
BUILD=${BUILD:-build}
export BUILD
cd "$(dirname "$0")/.." || exit 1
passed=0
failed=0
failed_names=""
log=$(mktemp)
for t in "$BUILD"/tests/test_*; do
    [ -x "$t" ] || continue
    start=$(date +%s)
    "$t" >"$log" 2>&1
    grep -E '^(PASS|FAIL) ' "$log"
    grep -E '^  ' "$log" | head -40
    p=$(grep -c '^PASS ' "$log")
    f=$(grep -c '^FAIL ' "$log")
    if ! tail -n 1 "$log" | grep -q ' passed, '; then
        echo "FAIL $t (did not finish)"; tail -n 20 "$log"; f=$((f + 1))
    fi
    passed=$((passed + p)); failed=$((failed + f))
    [ "$f" -gt 0 ] && failed_names="$failed_names $(basename "$t")"
    echo "TIME $(basename "$t") $(( $(date +%s) - start )) s"
done
if [ "${1:-all}" != "unit" ]; then
    for s in tests/integration/*.sh tests/api/*.sh; do
        [ -f "$s" ] || continue
        name=$(basename "$s" .sh)
        case " ${SM_SKIP:-} " in *" $name "*) echo "SKIP integration.$name"; continue ;; esac
        case "$s" in tests/api/*)
            [ -n "${SM_NO_API:-}" ] && { echo "SKIP integration.$name"; continue; } ;;
        esac
        start=$(date +%s)
        if sh "$s" >"$log" 2>&1; then
            echo "PASS integration.$name ($(( $(date +%s) - start )) s)"
            passed=$((passed + 1))
        else
            echo "FAIL integration.$name"; tail -n 30 "$log" | sed 's/^/  /'
            failed=$((failed + 1)); failed_names="$failed_names $name"
        fi
    done
fi
rm -f "$log"
[ -n "$failed_names" ] && echo "failed:$failed_names"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
