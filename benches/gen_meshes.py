#!/usr/bin/env python3
"""Generated benchmark meshes for `feny bench` and the Embree comparison (deterministic).

    python3 benches/gen_meshes.py OUTDIR

Writes to OUTDIR:
  soup.obj       100,000 random small triangles in the unit cube (each vertex = centre +
                 uniform(-0.01, 0.01)^3), seed 1; faces with negative indices.
  terrain.obj    a 501 x 501 heightfield over x,z in [-1,1] (sums of sines), written as
                 250,000 quads "f a b c d" (a reader fan-triangulates them from the first
                 corner: 500,000 triangles).
  thin.obj       100,000 long thin triangles (length 0.02-0.08, width 1e-4) in random
                 directions in the unit cube, seed 2.
  huge.obj       one triangle of side 200 under 100,000 tiny triangles (side ~0.005) in the
                 unit cube, seed 3.
  instances.obj  a 16 x 16 grid of copies of a 1,280-triangle icosphere (radius 0.4,
                 spacing 1): 327,680 triangles, flattened into one mesh.
Numbers are written with '%.7g'.
"""
import math
import os
import random
import sys

FMT = "%.7g"


def vline(p):
    return "v %s %s %s\n" % (FMT % p[0], FMT % p[1], FMT % p[2])


def write(path, verts, faces):
    with open(path + ".tmp", "w", newline="\n") as f:
        f.write("".join(vline(v) for v in verts))
        f.write(faces)
    os.replace(path + ".tmp", path)


def soup(path):
    rng = random.Random(1)
    out = []
    for _ in range(100_000):
        c = [rng.uniform(0.01, 0.99) for _ in range(3)]
        for _ in range(3):
            out.append(vline([c[a] + rng.uniform(-0.01, 0.01) for a in range(3)]))
        out.append("f -3 -2 -1\n")
    with open(path, "w", newline="\n") as f:
        f.write("".join(out))


def terrain(path):
    n = 501
    verts = []
    for j in range(n):
        z = -1 + 2 * j / (n - 1)
        for i in range(n):
            x = -1 + 2 * i / (n - 1)
            y = 0.0
            for o in range(6):
                fr = 2.0 ** o * 1.7
                y += 0.25 / 2 ** o * math.sin(fr * x + 1.3 * o) * math.cos(fr * 1.1 * z + 0.7 * o)
            verts.append((x, y, z))
    faces = []
    for j in range(n - 1):
        for i in range(n - 1):
            a = j * n + i + 1
            faces.append("f %d %d %d %d\n" % (a, a + n, a + n + 1, a + 1))
    write(path, verts, "".join(faces))


def unit(rng):
    while True:
        v = [rng.uniform(-1, 1) for _ in range(3)]
        l = math.sqrt(sum(x * x for x in v))
        if 0.1 < l <= 1:
            return [x / l for x in v]


def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def thin(path):
    rng = random.Random(2)
    verts, faces = [], []
    for k in range(100_000):
        c = [rng.uniform(0, 1) for _ in range(3)]
        d = unit(rng)
        w = cross(d, unit(rng))
        wl = math.sqrt(sum(x * x for x in w)) or 1.0
        length, width = rng.uniform(0.02, 0.08), 1e-4
        verts.append([c[a] - 0.5 * length * d[a] for a in range(3)])
        verts.append([c[a] + 0.5 * length * d[a] for a in range(3)])
        verts.append([c[a] + width * w[a] / wl for a in range(3)])
        faces.append("f %d %d %d\n" % (3 * k + 1, 3 * k + 2, 3 * k + 3))
    write(path, verts, "".join(faces))


def huge(path):
    rng = random.Random(3)
    verts = [(-100, 0, -100), (100, 0, -50), (0, 0, 100)]
    faces = ["f 1 2 3\n"]
    for k in range(100_000):
        c = [rng.uniform(0, 1) for _ in range(3)]
        for _ in range(3):
            verts.append([c[a] + rng.uniform(-0.005, 0.005) for a in range(3)])
        faces.append("f %d %d %d\n" % (3 * k + 4, 3 * k + 5, 3 * k + 6))
    write(path, verts, "".join(faces))


def icosphere(sub):
    t = (1 + math.sqrt(5)) / 2
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t),
         (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    norm = lambda p: tuple(x / math.sqrt(sum(y * y for y in p)) for x in p)
    v = [norm(p) for p in v]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(sub):
        cache = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                v.append(norm(tuple((v[a][i] + v[b][i]) / 2 for i in range(3))))
                cache[key] = len(v) - 1
            return cache[key]

        nf = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return v, f


def instances(path):
    v, f = icosphere(3)
    verts, faces = [], []
    for gz in range(16):
        for gx in range(16):
            base = len(verts)
            verts += [(gx + 0.4 * p[0], 0.4 * p[1], gz + 0.4 * p[2]) for p in v]
            faces += ["f %d %d %d\n" % (base + a + 1, base + b + 1, base + c + 1) for a, b, c in f]
    write(path, verts, "".join(faces))


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "."
    os.makedirs(out, exist_ok=True)
    for name, fn in [("soup", soup), ("terrain", terrain), ("thin", thin), ("huge", huge),
                     ("instances", instances)]:
        p = os.path.join(out, name + ".obj")
        if not os.path.exists(p):
            fn(p)
        print(p)


if __name__ == "__main__":
    main()
