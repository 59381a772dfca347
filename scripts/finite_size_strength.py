#!/usr/bin/env python3
"""Fits a ladder of `csm error-model finite-size` (corrected values at several N) by
`X_N = X_inf + c / N` (weighted least squares, per state point and coefficient) and sets each
fit's `(|c| + se(c)) / strength(X_inf)`, `strength(X) = min(|X|, |1 - X|)`, against the value
the embedded residual table allows at that phi (physics/data/finite-size-residual.csv, linear
between its fractions, held beyond them): a ratio above 1 is a residual the job's
systematic error does not bound (docs/precision.md §4).

    scripts/finite_size_strength.py LADDER_CSV [RESIDUAL_TABLE]
"""
import csv
import sys
from collections import defaultdict


def fits(path):
    ladders = defaultdict(list)
    for r in csv.DictReader(open(path)):
        key = (r["gamma"], r["y"], r["phi"], r["order"], r["quantity"])
        ladders[key].append((int(r["n"]), float(r["value"]), float(r["stderr"])))
    out = {}
    for key, rungs in ladders.items():
        if len(rungs) < 3:
            continue
        w = [1 / s**2 if s > 0 else 1e30 for _, _, s in rungs]
        x = [1 / n for n, _, _ in rungs]
        y = [v for _, v, _ in rungs]
        sw = sum(w)
        sx = sum(a * b for a, b in zip(w, x))
        sy = sum(a * b for a, b in zip(w, y))
        sxx = sum(a * b * b for a, b in zip(w, x))
        sxy = sum(a * b * c for a, b, c in zip(w, x, y))
        det = sw * sxx - sx * sx
        c = (sw * sxy - sx * sy) / det
        x_inf = (sy - c * sx) / sw
        chi2 = sum(a * (v - x_inf - c * b) ** 2 for a, b, v in zip(w, x, y))
        out[key] = (x_inf, c, (sw / det) ** 0.5, chi2)
    return out


def allowed(table, phi, q):
    points = sorted(table[q])
    for i, (p, c) in enumerate(points):
        if p >= phi:
            if i == 0:
                return c
            p0, c0 = points[i - 1]
            return c0 + (c - c0) * (phi - p0) / (p - p0)
    return points[-1][1]


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    table_path = sys.argv[2] if len(sys.argv) > 2 else "physics/data/finite-size-residual.csv"
    table = defaultdict(list)
    for r in csv.DictReader(open(table_path)):
        table[r["quantity"]].append((float(r["phi"]), float(r["c_strength"])))
    print(f"{sys.argv[1]}: X_N = X_inf + c/N against the residual table {table_path}")
    print("gamma  y  phi  L  coefficient  X_inf  c +- se(c)  chi2 (1 dof)  (|c|+se)/strength  table  ratio")
    for key, (x_inf, c, se, chi2) in sorted(fits(sys.argv[1]).items()):
        gamma, y, phi, order, q = key
        strength = min(abs(x_inf), abs(1 - x_inf))
        measured = (abs(c) + se) / strength if strength > 0 else float("inf")
        bound = allowed(table, float(phi), q)
        ratio = measured / bound if bound > 0 else float("inf")
        print(
            f"{gamma} {y} {phi} {order} {q:>3}  {x_inf:.5f}  {c:+.5f} +- {se:.5f}  {chi2:5.1f}"
            f"  {measured:7.2f}  {bound:5.2f}  {ratio:6.1f}"
        )


if __name__ == "__main__":
    main()
