#!/usr/bin/env python3
"""Sets the fits of a ladder of `csm error-model finite-size` (`X_N = X_inf + c / N`, as
`csm error-model table` writes them to `finite-size-fits.csv`) against the residual table
the jobs' systematic error uses (physics/data/finite-size-residual.csv): each fit's
`(|c| + se(c)) / strength(X_inf)`, `strength(X) = min(|X|, |1 - X|)`, over the table's value
at that phi (linear between its fractions, held beyond them). A ratio above 1 is a residual
the job's systematic error does not bound (docs/precision.md §4).

    scripts/finite_size_strength.py FITS_CSV [RESIDUAL_TABLE]
"""
import csv
import sys
from collections import defaultdict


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
    rows = sorted(
        csv.DictReader(open(sys.argv[1])),
        key=lambda r: (float(r["gamma"]), float(r["y"]), float(r["phi"]), r["quantity"]),
    )
    for r in rows:
        x_inf, c, se = float(r["x_inf"]), float(r["c"]), float(r["se_c"])
        strength = min(abs(x_inf), abs(1 - x_inf))
        measured = (abs(c) + se) / strength if strength > 0 else float("inf")
        bound = allowed(table, float(r["phi"]), r["quantity"])
        ratio = measured / bound if bound > 0 else float("inf")
        print(
            f"{r['gamma']} {r['y']} {r['phi']} {r['order']} {r['quantity']:>3}  {x_inf:.5f}"
            f"  {c:+.5f} +- {se:.5f}  {float(r['chi2_inverse_n']):5.1f}"
            f"  {measured:7.2f}  {bound:5.2f}  {ratio:6.1f}"
        )


if __name__ == "__main__":
    main()
