#!/usr/bin/env python3
"""Writes the simple meshes of the robot packages in this folder (binary and ASCII STL).

Run from this folder: python3 make_meshes.py. Shapes are boxes and cylinders in metres, sized
to the links they stand for; cylinders are along z and centred on the origin unless stated.
"""
import math
import os
import struct


def box(sx, sy, sz, cz=0.0):
    x, y, z = sx / 2, sy / 2, sz / 2
    v = [(-x, -y, cz - z), (x, -y, cz - z), (x, y, cz - z), (-x, y, cz - z),
         (-x, -y, cz + z), (x, -y, cz + z), (x, y, cz + z), (-x, y, cz + z)]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    tris = []
    for a, b, c, d in quads:
        tris += [(v[a], v[b], v[c]), (v[a], v[c], v[d])]
    return tris


def cylinder(r, h, cz=0.0, n=16):
    tris = []
    lo, hi = cz - h / 2, cz + h / 2
    for k in range(n):
        a0, a1 = 2 * math.pi * k / n, 2 * math.pi * (k + 1) / n
        p0, p1 = (r * math.cos(a0), r * math.sin(a0)), (r * math.cos(a1), r * math.sin(a1))
        tris.append(((0, 0, lo), (p1[0], p1[1], lo), (p0[0], p0[1], lo)))
        tris.append(((0, 0, hi), (p0[0], p0[1], hi), (p1[0], p1[1], hi)))
        tris.append(((p0[0], p0[1], lo), (p1[0], p1[1], lo), (p1[0], p1[1], hi)))
        tris.append(((p0[0], p0[1], lo), (p1[0], p1[1], hi), (p0[0], p0[1], hi)))
    return tris


def normal(t):
    (ax, ay, az), (bx, by, bz), (cx, cy, cz) = t
    u, w = (bx - ax, by - ay, bz - az), (cx - ax, cy - ay, cz - az)
    n = (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])
    m = math.sqrt(sum(c * c for c in n)) or 1.0
    return tuple(c / m for c in n)


def write_binary(path, tris):
    with open(path, "wb") as f:
        f.write(b"mpc-testbed generated mesh".ljust(80, b" "))
        f.write(struct.pack("<I", len(tris)))
        for t in tris:
            f.write(struct.pack("<3f", *normal(t)))
            for p in t:
                f.write(struct.pack("<3f", *p))
            f.write(struct.pack("<H", 0))


def write_ascii(path, tris):
    with open(path, "w") as f:
        f.write("solid mesh\n")
        for t in tris:
            f.write("  facet normal %g %g %g\n    outer loop\n" % normal(t))
            for p in t:
                f.write("      vertex %g %g %g\n" % p)
            f.write("    endloop\n  endfacet\n")
        f.write("endsolid mesh\n")


MESHES = {
    "ur5_description/meshes/base.stl": (cylinder(0.075, 0.09, 0.045), write_binary),
    "ur5_description/meshes/shoulder.stl": (cylinder(0.06, 0.15), write_binary),
    "ur5_description/meshes/upperarm.stl": (cylinder(0.055, 0.425, 0.2125), write_binary),
    "ur5_description/meshes/forearm.stl": (cylinder(0.045, 0.39225, 0.196), write_binary),
    "ur5_description/meshes/wrist.stl": (cylinder(0.04, 0.12), write_ascii),
    "rrbot_description/meshes/hokuyo.stl": (box(0.1, 0.1, 0.1), write_ascii),
    "leg_description/meshes/thigh.stl": (box(0.04, 0.04, 0.209, -0.1045), write_binary),
    "leg_description/meshes/shank.stl": (box(0.02, 0.02, 0.195, -0.0975), write_binary),
}

if __name__ == "__main__":
    here = os.path.dirname(os.path.abspath(__file__))
    for rel, (tris, write) in MESHES.items():
        path = os.path.join(here, rel)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        write(path, tris)
