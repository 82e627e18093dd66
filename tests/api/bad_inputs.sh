#!/bin/sh
# The catalogue of bad inputs (tests/api/bad_inputs.tsv): each entry is sent to a real
# shelld and must get its expected status and message; every error is problem+json, valid
# UTF-8. Afterwards the daemon is healthy, still meshes a good file, logged no sanitizer
# report, and exits 0 on SIGTERM.
. "$(dirname "$0")/lib/common.sh"
D="$TMP/in"
$PY "$ROOT/tests/api/lib/bad_inputs.py" "$D" || fail "cannot generate the inputs"
start_shelld --workers 2 --max-upload 1M --decode-memory 64M --decode-cpu 5
n=0
bad=0
tab=$(printf '\t')
while IFS="$tab" read -r name status fragment args; do
    case "$name" in ''|'#'*) continue ;; esac
    eval "set -- $args"
    code=$(req "$TMP/r" "$@")
    n=$((n + 1))
    if [ "$code" != "$status" ]; then
        echo "FAIL $name: status $code, expected $status: $(head -c 300 "$TMP/r.body")"
        bad=$((bad + 1))
        continue
    fi
    if [ "$status" -ge 400 ]; then
        ct=$(header Content-Type "$TMP/r.headers")
        if [ "$ct" != "application/problem+json" ] ||
           ! iconv -f UTF-8 -t UTF-8 "$TMP/r.body" >/dev/null 2>&1 ||
           ! jq -e --argjson s "$status" '.status == $s and
                (.type | startswith("urn:shellmesh:problem:")) and (.detail | length > 0)' \
                "$TMP/r.body" >/dev/null 2>&1; then
            echo "FAIL $name: not a valid problem+json document ($ct): $(head -c 300 "$TMP/r.body")"
            bad=$((bad + 1))
            continue
        fi
        got=$(jq -r .detail "$TMP/r.body")
    else
        id=$(header X-Job-Id "$TMP/r.headers")
        got=$(curl -s -m 10 "$URL/jobs/$id")
    fi
    case "$got" in
    *"$fragment"*) echo "ok: $name -> $code: $(printf '%s' "$got" | cut -c1-110)" ;;
    *) echo "FAIL $name: '$fragment' not in: $(printf '%s' "$got" | cut -c1-300)"
       bad=$((bad + 1)) ;;
    esac
done <"$ROOT/tests/api/bad_inputs.tsv"
[ "$n" -ge 60 ] || fail "only $n catalogue entries ran"
[ "$bad" -eq 0 ] || fail "$bad of $n catalogue entries failed"
healthy
code=$(req "$TMP/good" -F "mesh=@$D/good_octa.drc" "$URL/shell?wait=true&resolution=16")
[ "$code" = 200 ] || fail "a good mesh after the catalogue: $code"
kill -0 "$PID" || fail "daemon died"
grep -q "==$PID==" "$LOG" && fail "sanitizer report from the daemon"
stop_shelld
[ "$RC" = 0 ] || fail "exit status $RC"
echo "PASS ($n entries)"
