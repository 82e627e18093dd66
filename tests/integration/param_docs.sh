#!/bin/sh
# Every parameter's default as the code has it (the "params" object of a default run's
# diagnostics) against openapi.yaml (components.schemas.Params: every parameter, its
# default), README (the job-parameter list: each default it gives) and `shellmesh --help`
# (the "(default)" at the end of each option that names a parameter).
set -eu
BUILD=${BUILD:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$BUILD/shellmesh" tests/data/box.obj -o "$tmp/b.vtu" --diagnostics "$tmp/d.json" --quiet
"$BUILD/shellmesh" --help > "$tmp/help.txt" 2>&1 || true
/usr/bin/python3 - "$tmp/d.json" openapi.yaml README.md "$tmp/help.txt" <<'PY'
import json, re, sys, yaml
code = json.load(open(sys.argv[1]))["params"]
code.pop("format", None)          # a job setting, checked below with its own default
spec = yaml.safe_load(open(sys.argv[2]))["components"]["schemas"]["Params"]["properties"]
readme = open(sys.argv[3]).read()
help_txt = open(sys.argv[4]).read()
bad = []
def same(a, b):
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(a - b) <= 1e-12 * max(1, abs(a))
    return str(a) == str(b)
# the code's JSON names that openapi calls differently: none; booleans shown as flags in CLI
for name, value in code.items():
    if name not in spec:
        bad.append(f"openapi.yaml: no parameter '{name}'")
        continue
    d = spec[name].get("default")
    if name == "trace_end":       # JSON echo of the boolean 'critical'
        value = "critical" if value in (True, "critical") else "junction"
    if not same(d, value):
        bad.append(f"openapi.yaml: '{name}' default {d!r}, code {value!r}")
if spec.get("format", {}).get("default") != "msh":
    bad.append("openapi.yaml: 'format' default is not msh")
for name in spec:
    if name not in code and name not in ("format", "threads"):
        bad.append(f"openapi.yaml documents '{name}', which the code does not have")
# README: "`name` (..., default)" in the job-parameter paragraph
para = readme[readme.index("Job parameters"):]
para = para[:para.index("Unknown names are refused")]
for m in re.finditer(r"`([a-z_]+)`\s+\(([^()]*(?:\([^()]*\)[^()]*)*)\)", para):
    name, inner = m.group(1), m.group(2)
    if name not in code:
        continue
    last = inner.split(",")[-1].strip().strip("`").strip('"')
    if name in ("method", "spacing") and "/" in inner:
        last = inner.split("/")[0].strip("`")
    if last.startswith("boolean"):
        continue
    value = code[name]
    if isinstance(value, bool):
        ok = last.split(":")[0].strip() in (str(value).lower(),)
    elif isinstance(value, (int, float)):
        try:
            ok = same(float(last.split(":")[0]), value)
        except ValueError:
            ok = False
    else:
        ok = last == str(value)
    if not ok:
        bad.append(f"README: '{name}' default '{last}', code {value!r}")
for name in ("allow_open", "allow_invalid", "repair"):
    m = re.search(r"`%s`\s+\(boolean, (true|false)" % name, para)
    if not m or (m.group(1) == "true") != bool(code[name]):
        bad.append(f"README: boolean '{name}' default missing or not {code[name]}")
# --help: "--opt ARG ... (default)" where opt is a parameter name with - for _
opts = re.split(r"\n(?=\s+(?:-\w, )?--)", help_txt)
for block in opts:
    m = re.match(r"\s+(?:-\w, )?--([a-z-]+) [A-Z]+", block)
    if not m:
        continue
    name = m.group(1).replace("-", "_")
    if name not in code:
        continue
    d = re.findall(r"\(([^()]*)\)\s*$", block.strip())
    if not d:
        bad.append(f"--help: --{m.group(1)} gives no default")
        continue
    text = d[-1].split(":")[0].split(" = ")[0].strip()
    value = code[name]
    if name == "trace_end":
        value = "critical" if value in (True, "critical") else "junction"
    try:
        ok = same(float(text), value) if isinstance(value, (int, float)) and not isinstance(value, bool) else text == str(value)
    except ValueError:
        ok = False
    if not ok:
        bad.append(f"--help: --{m.group(1)} default '{text}', code {value!r}")
for b in bad:
    print("ERROR:", b)
print(f"{len(code)} parameters checked against openapi.yaml, README and --help: {len(bad)} mismatches")
sys.exit(1 if bad else 0)
PY
