#!/usr/bin/python3
"""Writes the inputs of tests/api/bad_inputs.tsv into a directory (argument 1): small meshes
as OBJ, encoded to Draco with draco_encoder (no quantisation, so NaN, Inf and exact
coordinates survive), and hand-made bodies (multipart, JSON, Draco headers)."""
import os
import subprocess
import sys

D = sys.argv[1]
os.makedirs(D, exist_ok=True)

OCTA_V = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
OCTA_F = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
TET_V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def obj(name, V, F):
    path = os.path.join(D, name + ".obj")
    with open(path, "w") as f:
        for v in V:
            f.write("v %s %s %s\n" % tuple(v))
        for t in F:
            f.write("f %d %d %d\n" % tuple(i + 1 for i in t))
    return path


def drc(name, V, F, extra=()):
    src = obj(name, V, F)
    out = os.path.join(D, name + ".drc")
    subprocess.run(["draco_encoder", "-i", src, "-o", out, "-qp", "0", "-cl", "0", *extra],
                   check=True, stdout=subprocess.DEVNULL)
    return out


def write(name, data):
    with open(os.path.join(D, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


drc("good_octa", OCTA_V, OCTA_F)
drc("nan", [("nan", 0, 0)] + TET_V[1:], TET_F)
drc("inf", [("inf", 0, 0)] + TET_V[1:], TET_F)
drc("single_triangle", TET_V[:3], [(0, 1, 2)])
drc("open", OCTA_V, OCTA_F[:-1])
# a fin: a fifth point and a triangle on the tet's edge (0, 1), so that edge has 3 triangles
drc("nonmanifold", TET_V + [(0.5, -1, 0.5)], TET_F + [(0, 1, 4)])
drc("inside_out", OCTA_V, [(a, c, b) for a, b, c in OCTA_F])
# two closed octahedra that pass through each other (centres 0.5 apart)
drc("self_intersecting", OCTA_V + [(x + 0.5, y, z) for x, y, z in OCTA_V],
    OCTA_F + [(a + 6, b + 6, c + 6) for a, b, c in OCTA_F])
# every triangle has zero area: nothing is left after dropping degenerate triangles
drc("degenerate", [(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0)], TET_F)
drc("point_cloud", OCTA_V, OCTA_F, ["-point_cloud"])


def varint(n):
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


# "DRACO" 2.2, triangle mesh, edgebreaker, no flags; then a header claiming 3e9 vertices
# and faces in a 100-byte file
n = 3_000_000_000
write("huge_counts.drc", b"DRACO" + bytes([2, 2, 1, 1, 0, 0, 0]) + varint(n) + varint(n)
      + bytes([1]) + varint(n) + varint(0) + b"\0" * 64)
write("draco_v1.drc", b"DRACO" + bytes([1, 3, 1, 1, 0, 0]) + b"\0" * 32)
write("random.bin", bytes((i * 197 + 13) % 256 for i in range(4000)))
write("empty.bin", b"")

good = open(os.path.join(D, "good_octa.drc"), "rb").read()
B = b"cat4l0gue"


def part(name, data, ctype=None):
    h = b'--' + B + b'\r\nContent-Disposition: form-data; name="' + name + b'"'
    if name == b"mesh":
        h += b'; filename="m.drc"'
    h += b"\r\n"
    if ctype:
        h += b"Content-Type: " + ctype + b"\r\n"
    return h + b"\r\n" + data + b"\r\n"


full = part(b"mesh", good, b"application/x-draco") + b"--" + B + b"--\r\n"
write("mp_truncated.body", full[: len(full) // 2])
write("mp_no_close.body", part(b"mesh", good))
write("mp_no_name.body", b"--" + B + b"\r\nContent-Disposition: form-data\r\n\r\nx\r\n--" + B
      + b"--\r\n")
write("mp_unknown_field.body", part(b"mesh", good) + part(b"colour", b"red") + b"--" + B
      + b"--\r\n")
write("mp_twice.body", part(b"mesh", good) + part(b"mesh", good) + b"--" + B + b"--\r\n")
write("mp_no_mesh.body", part(b"params", b"{}") + b"--" + B + b"--\r\n")
write("mp_many_parts.body", b"".join(part(b"p%d" % i, b"v") for i in range(20)) + b"--" + B
      + b"--\r\n")
write("mp_big_headers.body", b"--" + B + b"\r\nX-Pad: " + b"a" * 9000
      + b"\r\nContent-Disposition: form-data; name=\"mesh\"\r\n\r\n" + good + b"\r\n--" + B
      + b"--\r\n")

write("params_bad_utf8.json", b'{"method":"\xff\xfe sdf"}')
write("params_bad_utf8_key.json", b'{"la\xc3yers":2}')
write("params_deep.json", "[" * 5000 + "]" * 5000)
write("params_deep_value.json", '{"layers":' + "[" * 500 + "]" * 500 + "}")
write("params_huge.json", '{"layers":[' + ",".join(["1"] * 300000) + "]}")
write("params_trailing.json", '{"layers":2} x')
write("params_not_object.json", "[1,2]")
write("params_dup.json", '{"layers":2,"layers":3}')
write("params_nan.json", '{"rho":NaN}')
write("params_exp.json", '{"resolution":1e999}')
write("params_nul.json", b'{"layers":2}\x00{"layers":3}')
