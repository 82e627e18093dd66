#!/bin/sh
# Every parameter's default and range as the code has it (`shellmesh --params-json`: the
# table in proto/params.c, with sm_params_default()'s values; cross-checked against the
# "params" object of a default run's diagnostics) against openapi.yaml
# (components.schemas.Params: every parameter, its type, default, minimum / maximum /
# exclusiveMinimum / exclusiveMaximum, enum), README (the job-parameter paragraph: each
# default and range it gives; a numeric parameter it lists must give its range),
# `shellmesh --help` (each option that names a parameter: its "(default)" at the end, its
# range "8..512" / "(0, 1]" if numeric, its words if an enum) and `shelld --help` (the job
# parameter list from sm_params_help(): every JSON parameter, same checks).
set -eu
BUILD=${BUILD:-build}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$BUILD/shellmesh" tests/data/box.obj -o "$tmp/b.vtu" --diagnostics "$tmp/d.json" --quiet
"$BUILD/shellmesh" --params-json > "$tmp/table.json"
"$BUILD/shellmesh" --help > "$tmp/help.txt" 2>&1 || true
if [ -x "$BUILD/shelld" ]; then "$BUILD/shelld" --help > "$tmp/shelld.txt" 2>&1 || true
else : > "$tmp/shelld.txt"; fi
/usr/bin/python3 - "$tmp/table.json" "$tmp/d.json" openapi.yaml README.md "$tmp/help.txt" \
    "$tmp/shelld.txt" <<'PY'
import json, re, sys, yaml
table = {e["name"]: e for e in json.load(open(sys.argv[1]))}
diag = json.load(open(sys.argv[2]))["params"]
diag.pop("format", None)          # the run's output format (-o b.vtu), not a default
spec = yaml.safe_load(open(sys.argv[3]))["components"]["schemas"]["Params"]["properties"]
readme = open(sys.argv[4]).read()
help_txt = open(sys.argv[5]).read()
shelld_txt = open(sys.argv[6]).read()
bad = []
BOUNDS = ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum")
def same(a, b):
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(a - b) <= 1e-12 * max(1, abs(a))
    return str(a) == str(b)
def numeric(e):
    return e["kind"] in ("integer", "number")
def want(e):
    """the table's range as (lo, hi, lo_open, hi_open)"""
    lo_open = "exclusiveMinimum" in e
    hi_open = "exclusiveMaximum" in e
    return (e["exclusiveMinimum" if lo_open else "minimum"],
            e["exclusiveMaximum" if hi_open else "maximum"], lo_open, hi_open)
def show(r):
    lo, hi, lo_open, hi_open = r
    if not lo_open and not hi_open and lo == int(lo) and hi == int(hi):
        return f"{lo:g}..{hi:g}"
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
NUM = r"-?\d+(?:\.\d+)?"
RANGE = re.compile(rf"(?<![\w.^])({NUM})\.\.({NUM})(?![\w.])"
                   rf"|([\[(])\s*({NUM})\s*,\s*({NUM})\s*([\])])")
def ranges(text):
    """every "a..b" (closed) and "(a, b]"-style interval in text"""
    out = []
    for m in RANGE.finditer(text):
        if m.group(1) is not None:
            out.append((float(m.group(1)), float(m.group(2)), False, False))
        else:
            out.append((float(m.group(4)), float(m.group(5)), m.group(3) == "(",
                        m.group(6) == ")"))
    return out
def check_range(where, name, text):
    """text documents a numeric parameter: it must state the table's range"""
    e = table[name]
    w = want(e)
    got = ranges(text)
    if not got:
        bad.append(f"{where}: '{name}' gives no range (code {show(w)})")
    elif not (same(got[0][0], w[0]) and same(got[0][1], w[1]) and got[0][2:] == w[2:]):
        bad.append(f"{where}: '{name}' range {show(got[0])}, code {show(w)}")
def check_words(where, name, text):
    missing = [x for x in table[name]["enum"] if not re.search(r"(?<![\w-])%s(?![\w-])" % re.escape(x), text)]
    if missing:
        bad.append(f"{where}: '{name}' does not name the words {missing} (code {table[name]['enum']})")
def check_default(where, name, text):
    value = table[name]["default"]
    try:
        ok = (same(float(text), value) if isinstance(value, (int, float))
              and not isinstance(value, bool) else text == str(value).lower()
              if isinstance(value, bool) else text == str(value))
    except ValueError:
        ok = False
    if not ok:
        bad.append(f"{where}: '{name}' default '{text}', code {value!r}")

# the table's defaults are the defaults a run uses (diagnostics "params")
for name, value in diag.items():
    if name not in table:
        bad.append(f"diagnostics: parameter '{name}' is not in the code's table")
    elif not same(table[name]["default"], value):
        bad.append(f"--params-json: '{name}' default {table[name]['default']!r}, a default run "
                   f"uses {value!r}")
json_names = [n for n, e in table.items() if e.get("json", True)]

# openapi.yaml
for name in json_names:
    e = table[name]
    if name not in spec:
        bad.append(f"openapi.yaml: no parameter '{name}'")
        continue
    s = spec[name]
    if not same(s.get("default"), e["default"]):
        bad.append(f"openapi.yaml: '{name}' default {s.get('default')!r}, code {e['default']!r}")
    num, words = s, s
    if "oneOf" in s:              # layers: an integer or a word
        num = next((b for b in s["oneOf"] if b.get("type") in ("integer", "number")), {})
        words = next((b for b in s["oneOf"] if b.get("type") == "string"), {})
    kind = {"integer": "integer", "number": "number", "boolean": "boolean", "enum": "string"}[e["kind"]]
    if (num if numeric(e) else s).get("type") != kind:
        bad.append(f"openapi.yaml: '{name}' type {(num if numeric(e) else s).get('type')!r}, code {kind}")
    if numeric(e):
        have = {k: num[k] for k in BOUNDS if k in num}
        code = {k: e[k] for k in BOUNDS if k in e}
        if set(have) != set(code) or any(not same(have[k], code[k]) for k in code):
            bad.append(f"openapi.yaml: '{name}' range {have}, code {code}")
    if "enum" in e and sorted(words.get("enum", [])) != sorted(e["enum"]):
        bad.append(f"openapi.yaml: '{name}' enum {words.get('enum')}, code {e['enum']}")
for name in spec:
    if name not in json_names:
        bad.append(f"openapi.yaml documents '{name}', which the code's table does not have "
                   f"as a JSON parameter")

# README: "`name` (range, default)" items in the job-parameter paragraph
para = readme[readme.index("Job parameters"):]
para = para[:para.index("Unknown names are refused")]
items = [m for m in re.finditer(r"`([a-z_]+)`\s+\(", para) if m.group(1) in table]
readme_seen = set()
for i, m in enumerate(items):
    name = m.group(1)
    end = items[i + 1].start() if i + 1 < len(items) else len(para)
    inner = para[m.end():end]
    # up to the item's closing parenthesis (words after it, like "; force", are prose)
    inner = inner[:inner.rindex(")")] if ")" in inner else inner.rstrip(" ,\n")
    readme_seen.add(name)
    e = table[name]
    if numeric(e):
        check_range("README", name, inner)
    if e["kind"] == "enum":
        listed = re.findall(r"`([a-z-]+)`", inner)
        extra = [x for x in listed if x not in e["enum"]]
        if extra:
            bad.append(f"README: '{name}' lists {extra}, not among the code's {e['enum']}")
    if name == "format":          # "...; default `msh`"
        d = re.search(r"default `([a-z-]+)`", inner)
        check_default("README", name, d.group(1) if d else "")
        continue
    if name in ("method", "spacing") and "/" not in inner and "," not in inner:
        last = inner.strip("`")
    elif "/" in inner and e["kind"] == "enum":
        last = inner.split("/")[0].strip("`")
    else:
        last = inner.split(",")[-1].strip().strip("`").strip('"').split(":")[0].strip()
    check_default("README", name, last)
for name in ("allow_open", "allow_invalid", "repair"):
    if name not in readme_seen:
        bad.append(f"README: boolean '{name}' not listed")

# shellmesh --help: "--opt ARG ... (default)" where opt is a parameter name with - for _
help_seen = set()
for block in re.split(r"\n(?=\s+(?:-\w, )?--)", help_txt):
    m = re.match(r"\s+(?:-\w, )?--([a-z-]+) [A-Z]+", block)
    if not m:
        continue
    name = m.group(1).replace("-", "_")
    if name not in table:
        continue
    help_seen.add(name)
    e = table[name]
    body = block[m.end():]
    if numeric(e):
        check_range(f"--help --{m.group(1)}", name, body)
    if "enum" in e:
        check_words(f"--help --{m.group(1)}", name, body)
    d = re.findall(r"\(([^()]*)\)\s*$", block.strip())
    if not d:
        bad.append(f"--help: --{m.group(1)} gives no default")
        continue
    check_default(f"--help --{m.group(1)}", name, d[-1].split(":")[0].split(" = ")[0].strip())

# shelld --help: the job parameter list, "  name  text (default)", every JSON parameter
shelld_seen = set()
if shelld_txt:
    plist = shelld_txt[shelld_txt.index("Job parameters"):].split("\n", 1)[1]
    for block in re.split(r"\n(?=  [a-z_]+\s)", plist):
        m = re.match(r"  ([a-z_]+)\s", block)
        if not m or m.group(1) not in table:
            continue
        name = m.group(1)
        shelld_seen.add(name)
        e = table[name]
        body = block[m.end():]
        if numeric(e):
            check_range("shelld --help", name, body)
        if "enum" in e:
            check_words("shelld --help", name, body)
        d = re.findall(r"\(([^()]*)\)\s*$", block.strip())
        if not d:
            bad.append(f"shelld --help: '{name}' gives no default")
            continue
        check_default("shelld --help", name, d[-1].split(":")[0].split(" = ")[0].strip().strip('"'))
    for name in json_names:
        if name not in shelld_seen:
            bad.append(f"shelld --help: parameter '{name}' is not listed")
for b in bad:
    print("ERROR:", b)
print(f"{len(table)} parameters of the code's table checked against openapi.yaml, README "
      f"({len(readme_seen)} listed), shellmesh --help ({len(help_seen)} options) and shelld "
      f"--help ({len(shelld_seen)}): {len(bad)} mismatches")
sys.exit(1 if bad else 0)
PY
