#!/bin/sh
# The element-quality table of docs/RESULTS.md: every method at 1 layer and force with
# --layers auto on every test mesh, measured by the project's diagnostics (validity, fill,
# tets, shares of tets whose smallest dihedral is below 1/5/10 degrees and its median, the
# surface's smallest triangle angle, shell-stage and total seconds), with TetGen -pYq on the
# same surface beside it (quality measured by scripts/tet_quality.py, independent numpy code,
# which also re-measures our own shells: the two agree to the 0.01-degree bin).
# usage: scripts/quality.sh [BUILD] > table.md
#   env: METHODS (sdf aof junctions force potential), MESHES (the closed test meshes),
#        RESOLUTION (128)
set -eu
BUILD=${1:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
methods=${METHODS:-sdf aof junctions force potential}
meshes=${MESHES:-box cylinder pointy tube sphere torus bunny spot cheburashka rocker-arm teapot}
res=${RESOLUTION:-128}
PY=/usr/bin/python3
pct() { jq -r "(. * 1000 | round) / 10" ; }
printf '| mesh | run | valid | tets | fill %% | < 1 deg %% | < 5 deg %% | < 10 deg %% | median deg | surface min angle deg | shell s | total s |\n'
printf '|---|---|---|---|---|---|---|---|---|---|---|---|\n'
for m in $meshes; do
    f="tests/data/$m.obj"
    [ -f "$f" ] || { echo "quality.sh: no mesh $f" >&2; exit 2; }
    for run in $methods force-auto; do
        method=${run%-auto}
        layers=1
        [ "$run" = force-auto ] && layers=auto
        rc=0
        "$BUILD/shellmesh" "$f" -o "$tmp/out.vtu" --method "$method" --resolution "$res" \
            --layers "$layers" --diagnostics "$tmp/d.json" --quiet 2>"$tmp/err" || rc=$?
        if [ "$rc" -ne 0 ]; then
            printf '| %s | %s, L %s | no (exit %s: %s) |||||||||\n' "$m" "$method" "$layers" "$rc" \
                "$(cut -c 1-160 "$tmp/err" | tr '|\n' '/ ' | sed 's/^shellmesh: [^:]*: //')"
            continue
        fi
        jq -r --arg m "$m" --arg run "$method, L $layers" '
          def r(x; d): (x * pow(10; d) | round) / pow(10; d);
          "| \($m) | \($run) | \(if .validation.valid and .boundary_faces_missing == 0 then "yes" else "NO" end) | \(.tets) | \(r(.fill*100;1)) | \(r(.quality.below_1_deg*100;2)) | \(r(.quality.below_5_deg*100;2)) | \(r(.quality.below_10_deg*100;2)) | \(r(.quality.median_min_dihedral_deg;1)) | \(r(.quality.surface_min_angle_deg;1)) | \(r(.seconds.shell;2)) | \(r(.seconds.total;2)) |"' "$tmp/d.json"
    done
    # TetGen -pYq on the same surface (the whole solid; fill 100 % by construction)
    awk 'BEGIN { nv = 0; nf = 0 }
         $1 == "v" { v[nv++] = $2 " " $3 " " $4 }
         $1 == "f" { split($2, a, "/"); split($3, b, "/"); split($4, c, "/");
                     f[nf++] = (a[1] - 1) " " (b[1] - 1) " " (c[1] - 1) }
         END { print "OFF"; print nv, nf, 0; for (i = 0; i < nv; i++) print v[i];
               for (i = 0; i < nf; i++) print 3, f[i] }' "$f" > "$tmp/tg.off"
    rm -f "$tmp"/tg.1.*
    t0=$(date +%s.%N)
    if tetgen -pYqQ "$tmp/tg.off" > "$tmp/tg.log" 2>&1 && [ -s "$tmp/tg.1.ele" ]; then
        t1=$(date +%s.%N)
        $PY scripts/tet_quality.py "$tmp/tg.1.node" | jq -r --arg m "$m" \
            --arg s "$(awk -v a="$t0" -v b="$t1" 'BEGIN { print b - a }')" '
          def r(x; d): (x * pow(10; d) | round) / pow(10; d);
          "| \($m) | TetGen -pYq | yes | \(.tets) | 100 | \(r(.below_1_deg*100;2)) | \(r(.below_5_deg*100;2)) | \(r(.below_10_deg*100;2)) | \(r(.median_min_dihedral_deg;1)) | | | \(r($s | tonumber;2)) |"'
    else
        printf '| %s | TetGen -pYq | no (%s) |||||||||\n' "$m" "$(tail -c 120 "$tmp/tg.log" | tr '|\n' '/ ')"
    fi
done
