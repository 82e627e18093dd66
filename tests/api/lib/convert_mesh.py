#!/usr/bin/python3
"""Writes an OBJ's triangles as OFF, PLY (ASCII or binary little-endian) or STL (ASCII or
binary), positions at full precision (repr of the doubles; binary STL is float32 by its
format). Usage: convert_mesh.py IN.obj OUT.{off,ply,stl} [--binary]"""
import struct
import sys


def read_obj(path):
    V, F = [], []
    with open(path) as f:
        for line in f:
            w = line.split()
            if not w:
                continue
            if w[0] == "v":
                V.append(tuple(float(x) for x in w[1:4]))
            elif w[0] == "f":
                idx = [int(x.split("/")[0]) for x in w[1:]]
                idx = [i - 1 if i > 0 else len(V) + i for i in idx]
                for k in range(1, len(idx) - 1):
                    F.append((idx[0], idx[k], idx[k + 1]))
    return V, F


def main():
    src, dst = sys.argv[1], sys.argv[2]
    binary = "--binary" in sys.argv[3:]
    V, F = read_obj(src)
    ext = dst.rsplit(".", 1)[-1].lower()
    if ext == "off":
        with open(dst, "w") as f:
            f.write("OFF\n%d %d 0\n" % (len(V), len(F)))
            for v in V:
                f.write("%r %r %r\n" % v)
            for t in F:
                f.write("3 %d %d %d\n" % t)
    elif ext == "ply":
        head = ("ply\nformat %s 1.0\nelement vertex %d\nproperty double x\nproperty double y\n"
                "property double z\nelement face %d\nproperty list uchar int vertex_indices\n"
                "end_header\n") % ("binary_little_endian" if binary else "ascii", len(V), len(F))
        with open(dst, "wb") as f:
            f.write(head.encode())
            if binary:
                for v in V:
                    f.write(struct.pack("<3d", *v))
                for t in F:
                    f.write(struct.pack("<B3i", 3, *t))
            else:
                f.write("".join("%r %r %r\n" % v for v in V).encode())
                f.write("".join("3 %d %d %d\n" % t for t in F).encode())
    elif ext == "stl":
        if binary:
            with open(dst, "wb") as f:
                f.write(b"shellmesh test".ljust(80, b" "))
                f.write(struct.pack("<I", len(F)))
                for t in F:
                    f.write(struct.pack("<3f", 0, 0, 0))
                    for i in t:
                        f.write(struct.pack("<3f", *V[i]))
                    f.write(b"\0\0")
        else:
            with open(dst, "w") as f:
                f.write("solid test\n")
                for t in F:
                    f.write(" facet normal 0 0 0\n  outer loop\n")
                    for i in t:
                        f.write("   vertex %r %r %r\n" % V[i])
                    f.write("  endloop\n endfacet\n")
                f.write("endsolid test\n")
    else:
        sys.exit("unknown output extension: " + dst)


main()
