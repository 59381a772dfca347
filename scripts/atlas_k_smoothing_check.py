#!/usr/bin/env python3
"""K's nodes of the atlas of record, left out one at a time and predicted two ways, per volume
fraction (docs/atlas.md §2, the rule by which K's smoothing was taken):

* the local interpolation: linear in the particle coordinate s between the node's two
  neighbours on its line (the hard sphere ends every line), and linear across the lines in
  gamma between the neighbouring lines, each read linearly in s;
* the layer's fit: the weighted least-squares tensor product of Chebyshev polynomials in
  (gamma, s) of atlas/src/smoothing.rs, without the node (closed form r / (1 - h)), at the
  degree 2..6 of smallest leave-one-out error.

Both deviations hold the node's own noise (about 0.9 % for K). Prints the root mean square of
the relative deviations. Needs numpy.

    python3 scripts/atlas_k_smoothing_check.py [atlas/data/atlas.json]
"""
import bisect
import collections
import json
import sys

import numpy as np

EXACT_WEIGHTING, FLOOR_WEIGHTING = 1e-3, 1e-2  # as atlas/src/smoothing.rs


def coordinate(atlas):
    c = atlas["coordinate"]
    gs, ts, om = c["gamma"], c["t"], c["omega"]

    def cell(xs, x):
        i = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
        return i, (x - xs[i]) / (xs[i + 1] - xs[i])

    def s_of(g, y):
        if g >= 1 or y is None or y == float("inf"):
            return 1.0
        i, u = cell(gs, g)
        j, v = cell(ts, y / (1 + y))
        o = ((1 - u) * (1 - v) * om[i][j] + u * (1 - v) * om[i + 1][j]
             + (1 - u) * v * om[i][j + 1] + u * v * om[i + 1][j + 1])
        return min(max((o - g) / (1 - g), 0.0), 1.0)

    return s_of


def basis(g, s, d):
    tg = np.polynomial.chebyshev.chebvander(np.atleast_1d(2 * g - 1), d)[0]
    ts = np.polynomial.chebyshev.chebvander(np.atleast_1d(2 * s - 1), d)[0]
    return np.outer(tg, ts).ravel()


def fit_leave_out(rows, d):
    comp = [i for i, r in enumerate(rows) if not r["exact"]]
    if len(comp) < 2 * (d + 1) ** 2:
        return None
    med = sorted(rows[i]["se"] for i in comp if rows[i]["se"] > 0)
    med = med[len(med) // 2]
    sig = np.array([EXACT_WEIGHTING * med if r["exact"] else max(r["se"], FLOOR_WEIGHTING * med)
                    for r in rows])
    x = np.array([basis(r["g"], r["s"], d) for r in rows])
    k = np.array([r["K"] for r in rows])
    u, sv, vt = np.linalg.svd(x / sig[:, None], full_matrices=False)
    c = vt.T @ ((u.T @ (k / sig)) / sv)
    h = (u ** 2).sum(1)
    r = k - x @ c
    rel = [r[i] / (1 - h[i]) / k[i] for i in comp]
    return float(np.sqrt(np.mean(np.square(rel))))


def local_leave_out(rows):
    hs = [r for r in rows if r["g"] >= 1]
    lines = collections.defaultdict(list)
    for r in rows:
        if r["g"] < 1:
            lines[r["g"]].append(r)
    for g in lines:
        lines[g] = sorted(lines[g] + hs, key=lambda r: r["s"])

    def on_line(g, s):
        line = lines[g]
        for a, b in zip(line, line[1:]):
            if a["s"] <= s <= b["s"]:
                t = (s - a["s"]) / (b["s"] - a["s"]) if b["s"] > a["s"] else 0.0
                return (1 - t) * a["K"] + t * b["K"]
        return line[-1]["K"] if s > line[-1]["s"] else line[0]["K"]

    in_s, across = [], []
    for line in lines.values():
        for a, b, c in zip(line, line[1:], line[2:]):
            if b["exact"]:
                continue
            t = (b["s"] - a["s"]) / (c["s"] - a["s"])
            in_s.append(((1 - t) * a["K"] + t * c["K"] - b["K"]) / b["K"])
    gs = sorted(lines)
    for lo, g, hi in zip(gs, gs[1:], gs[2:]):
        t = (g - lo) / (hi - lo)
        for r in lines[g]:
            if r["exact"] or r["g"] >= 1:
                continue
            p = (1 - t) * on_line(lo, r["s"]) + t * on_line(hi, r["s"])
            across.append((p - r["K"]) / r["K"])
    rms = lambda v: float(np.sqrt(np.mean(np.square(v))))
    return rms(in_s), len(in_s), rms(across), len(across)


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "atlas/data/atlas.json"
    atlas = json.load(open(path))
    s_of = coordinate(atlas)
    layers = collections.defaultdict(list)
    for n in atlas["nodes"]:
        v = n["values"].get("k")
        if v is None:
            continue
        y = n["y"] if isinstance(n["y"], (int, float)) else float("inf")
        layers[n["phi"]].append(dict(g=n["gamma"], s=s_of(n["gamma"], y), K=v["value"],
                                     se=v["stderr"], exact=n["source"] == "exact"))
    print(f"{path}: K's nodes left out one at a time, rms deviation relative to the node")
    print("phi | local in s (nodes) | local across lines (nodes) | layer fit: degree, leave-one-out")
    for phi in sorted(layers):
        rows = layers[phi]
        a, na, b, nb = local_leave_out(rows)
        fits = {d: fit_leave_out(rows, d) for d in range(2, 7)}
        fits = {d: v for d, v in fits.items() if v is not None}
        d = min(fits, key=fits.get)
        print(f"{phi:.2f} | {100*a:.2f} % ({na}) | {100*b:.2f} % ({nb}) | {d}, {100*fits[d]:.2f} %")


if __name__ == "__main__":
    main()
