#!/bin/sh
# shellmesh: runs every test and prints one closing line "N passed, N failed".
#   tests/run.sh            unit binaries, then integration scripts
#   tests/run.sh unit       unit binaries only
# SM_SKIP="name ..." leaves out integration scripts by name (e.g. cli_methods), each
# reported as a SKIP line; SM_NO_API=1 leaves out every tests/api/ script (the daemon).
# The tests/api/ scripts run once per job store in SM_API_STORES ("local redis" by
# default): first on the in-process store, then again with SM_STORE=redis (reported as
# integration.NAME@redis; the redis_* scripts, which start their own Redis, run once).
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
# run_script SCRIPT NAME: one integration script, counted as one test
run_script() {
    start=$(date +%s)
    if sh "$1" >"$log" 2>&1; then
        echo "PASS integration.$2 ($(( $(date +%s) - start )) s)"
        passed=$((passed + 1))
    else
        echo "FAIL integration.$2"; tail -n 30 "$log" | sed 's/^/  /'
        failed=$((failed + 1)); failed_names="$failed_names $2"
    fi
}
if [ "${1:-all}" != "unit" ]; then
    for s in tests/integration/*.sh tests/api/*.sh; do
        [ -f "$s" ] || continue
        name=$(basename "$s" .sh)
        case " ${SM_SKIP:-} " in *" $name "*) echo "SKIP integration.$name"; continue ;; esac
        case "$s" in tests/api/*)
            [ -n "${SM_NO_API:-}" ] && { echo "SKIP integration.$name"; continue; } ;;
        esac
        case " ${SM_API_STORES:-local redis} " in
            *" local "*) ;;
            *) case "$s" in tests/api/*) case "$name" in redis_*) ;; *) continue ;; esac ;; esac ;;
        esac
        SM_STORE=local; export SM_STORE
        run_script "$s" "$name"
    done
    case " ${SM_API_STORES:-local redis} " in *" redis "*)
        [ -n "${SM_NO_API:-}" ] || for s in tests/api/*.sh; do
            name=$(basename "$s" .sh)
            case "$name" in redis_*) continue ;; esac
            case " ${SM_SKIP:-} " in *" $name "*|*" $name@redis "*)
                echo "SKIP integration.$name@redis"; continue ;;
            esac
            SM_STORE=redis; export SM_STORE
            run_script "$s" "$name@redis"
        done ;;
    esac
fi
rm -f "$log"
[ -n "$failed_names" ] && echo "failed:$failed_names"
echo "$passed passed, $failed failed"
[ "$failed" -eq 0 ]
