# Independent band check of a written command against the programmed polyline of a
# bench_large program: every sample's 3D distance to the whole polyline via an XY grid
# of buckets (each segment filed in every cell its D-widened bounding box touches).
import sys, math
prog, csv, D = sys.argv[1], sys.argv[2], float(sys.argv[3])
pts = []; pos = [0.0, 0.0, 0.0]
for line in open(prog):
    w = line.split()
    if not w or w[0] not in ("G0", "G1"):
        continue
    for t in w[1:]:
        k = "XYZ".find(t[0])
        if k >= 0:
            pos[k] = float(t[1:])
    pts.append(tuple(pos))
pts = [(0.0, 0.0, 0.0)] + pts
C = 0.5
cells = {}
for i in range(len(pts) - 1):
    a, b = pts[i], pts[i + 1]
    for cx in range(math.floor((min(a[0], b[0]) - D) / C), math.floor((max(a[0], b[0]) + D) / C) + 1):
        for cy in range(math.floor((min(a[1], b[1]) - D) / C), math.floor((max(a[1], b[1]) + D) / C) + 1):
            cells.setdefault((cx, cy), []).append(i)
def dist(p, a, b):
    ab = [b[k] - a[k] for k in range(3)]; ap = [p[k] - a[k] for k in range(3)]
    l2 = sum(x * x for x in ab)
    u = 0.0 if l2 == 0 else max(0.0, min(1.0, sum(ap[k] * ab[k] for k in range(3)) / l2))
    return math.sqrt(sum((ap[k] - u * ab[k]) ** 2 for k in range(3)))
worst = (0.0, None)
f = open(csv); f.readline()
for n, line in enumerate(f):
    t, x, y, z = map(float, line.split(","))
    p = (x, y, z)
    segs = cells.get((math.floor(x / C), math.floor(y / C)), [])
    d = min((dist(p, pts[i], pts[i + 1]) for i in segs), default=math.inf)
    if d > worst[0]:
        worst = (d, t)
print(f"samples {n + 1}, segments {len(pts) - 1}, worst distance {worst[0]:.6f} mm at t = {worst[1]}")
