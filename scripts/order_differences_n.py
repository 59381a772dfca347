#!/usr/bin/env python3
"""The N-dependence of the order differences (issue 27): from `csm reproduce` runs of the same
state points at several particle counts N (every configuration solved at every order, its raw
values in OUT/configurations.csv), the per-configuration steps X(L) - X(L-1) averaged at each N,
raw and with Ladd's finite-size term of each order added for Dt and K (the term is
A/eta_inf(L), so it moves from order to order with eta_inf; docs/precision.md section 4).

    scripts/order_differences_n.py OUT.csv N=DIR [N=DIR ...]

A mixed-N plan takes its order differences at a small N and adds them to a base level at a
large N; the difference of a step between two N is the error of that assumption. Writes one
row per particle, phi, coefficient, N and step, and prints each step's change from the
smallest to the largest N in units of its standard error, and, for a step measured at three
or more N, weighted straight-line fits of it in 1/N and in N^(-1/3) (the law of Hasimoto's and
Ladd's leading finite-size term) with their chi-squared and their N -> infinity intercepts:
which law the step follows decides whether a step measured at small N can be carried to a
large one.

Ladd's term (A. J. C. Ladd, J. Chem. Phys. 93, 3484 (1990); Hasimoto's constant 1.7601,
H. Hasimoto, J. Fluid Mech. 5, 317 (1959)) needs the particle's D0t_hs/D0t; it is read from
the finite-size ladders of results/error-model (their finite_size_term column with the same
row's eta_inf), or 1 for hard spheres.
"""

import csv
import math
import sys
from collections import defaultdict

HASIMOTO = 1.7601
LADDERS = [
    "results/error-model/finite-size.csv",
    "results/error-model/dilute/finite-size.csv",
    "results/error-model/l3-two-body/finite-size.csv",
]


def s0_carnahan_starling(phi):
    return (1 - phi) ** 4 / ((1 + 2 * phi) ** 2 + phi ** 3 * (phi - 4))


def mobility_ratios():
    """D0t_hs/D0t per (gamma, y), from a ladder row's term = 1.7601 (phi/N)^(1/3) r / eta."""
    rows = defaultdict(dict)
    for path in LADDERS:
        try:
            with open(path) as f:
                for r in csv.DictReader(f):
                    key = (r["gamma"], r["y"], r["phi"], r["order"], r["n"], r["configs"])
                    rows[key][r["quantity"]] = r
        except FileNotFoundError:
            pass
    ratio = {}
    for (gamma, y, phi, _, n, _), q in rows.items():
        if "Dt" in q and "eta" in q and (gamma, y) not in ratio:
            term = float(q["Dt"]["finite_size_term"])
            eta = float(q["eta"]["value"])
            ratio[(gamma, y)] = term * eta / (HASIMOTO * (float(phi) / int(n)) ** (1 / 3))
    return ratio


def mean_se(xs):
    n = len(xs)
    m = sum(xs) / n
    if n < 2:
        return m, float("nan")
    v = sum((x - m) ** 2 for x in xs) / (n - 1)
    return m, math.sqrt(v / n)


def line_fit(xs, ms, ses):
    """Weighted least-squares line m = a + b x: (a, se(a), b, chi-squared)."""
    w = [1 / e ** 2 for e in ses]
    sw = sum(w)
    xm = sum(wi * x for wi, x in zip(w, xs)) / sw
    ym = sum(wi * m for wi, m in zip(w, ms)) / sw
    sxx = sum(wi * (x - xm) ** 2 for wi, x in zip(w, xs))
    b = sum(wi * (x - xm) * (m - ym) for wi, x, m in zip(w, xs, ms)) / sxx
    a = ym - b * xm
    chi2 = sum(wi * (m - a - b * x) ** 2 for wi, x, m in zip(w, xs, ms))
    se_a = math.sqrt(1 / sw + xm ** 2 / sxx)
    return a, se_a, b, chi2


def print_n_laws(by):
    """Each step measured at three or more N, fitted in 1/N and in N^(-1/3)."""
    laws = [("1/N", -1.0), ("N^-1/3", -1 / 3)]
    print()
    print(f"{'point':>16} {'q':>4} {'step':>5} {'terms':>6} {'Ns':>11}"
          + "".join(f" {name + ' chi2':>12} {name + ' at inf':>14}" for name, _ in laws))
    for key, per_n in sorted(by.items()):
        ns = sorted(per_n)
        if len(ns) < 3:
            continue
        for terms, (mi, si) in (("raw", (7, 8)), ("Ladd", (9, 10))):
            ms = [per_n[n][mi] for n in ns]
            ses = [per_n[n][si] for n in ns]
            cells = ""
            for _, power in laws:
                a, se_a, _, chi2 = line_fit([n ** power for n in ns], ms, ses)
                cells += f" {chi2:>12.1f} {a:>+8.5f}({se_a * 1e5:>4.0f})"
            point = key[0] + ":" + key[1] + ":" + key[2]
            print(f"{point:>16} {key[3]:>4} {key[4]:>5} {terms:>6} {','.join(map(str, ns)):>11}{cells}")
    print("chi-squared on (number of N - 2) degrees of freedom per row; intercept errors in 1e-5")


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out = sys.argv[1]
    runs = []
    for arg in sys.argv[2:]:
        n, d = arg.split("=", 1)
        runs.append((int(n), d))
    ratios = mobility_ratios()
    # (gamma, y, phi, N) -> configuration -> order -> values
    values = defaultdict(lambda: defaultdict(dict))
    for n, d in runs:
        with open(f"{d}/configurations.csv") as f:
            for r in csv.DictReader(f):
                key = (r["gamma"], r["y"], r["phi"], n)
                values[key][int(r["configuration"])][int(r["order"])] = {
                    q: float(r[q]) if r[q] not in ("", "null") else None
                    for q in ("Dt", "Dr", "K", "eta")
                }
    table = []
    for (gamma, y, phi, n), configs in sorted(values.items()):
        hs = gamma in ("1", "1.0")
        r = 1.0 if hs else ratios.get((gamma, y))
        p = float(phi)
        ladd = None if r is None else HASIMOTO * (p / n) ** (1 / 3) * r
        orders = sorted({o for c in configs.values() for o in c})
        for lo, hi in zip(orders, orders[1:]):
            both = [c for c in configs.values() if lo in c and hi in c]
            for q in ("Dt", "Dr", "K", "eta"):
                raw, corrected = [], []
                for c in both:
                    a, b = c[lo][q], c[hi][q]
                    if a is None or b is None:
                        continue
                    raw.append(b - a)
                    if q in ("Dt", "K") and ladd is not None and c[lo]["eta"] and c[hi]["eta"]:
                        factor = 1.0 if q == "Dt" else s0_carnahan_starling(p)
                        corrected.append(
                            b - a + ladd * factor * (1 / c[hi]["eta"] - 1 / c[lo]["eta"])
                        )
                    else:
                        corrected.append(b - a)
                if len(raw) < 2:
                    continue
                m, se = mean_se(raw)
                mc, sec = mean_se(corrected)
                table.append((gamma, y, phi, q, n, f"{lo}->{hi}", len(raw), m, se, mc, sec))
    with open(out, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["gamma", "y", "phi", "quantity", "n", "step", "configs", "mean", "stderr",
             "mean_ladd_per_order", "stderr_ladd_per_order"]
        )
        for row in table:
            w.writerow(row[:7] + tuple(f"{x:.7f}" for x in row[7:]))
    # Each step from the smallest to the largest N measured.
    by = defaultdict(dict)
    for row in table:
        by[row[:4] + (row[5],)][row[4]] = row
    print(f"{'point':>16} {'q':>4} {'step':>5} {'N lo':>5} {'N hi':>5} {'raw lo':>10} {'raw hi':>10}"
          f" {'change/se':>9} {'Ladd lo':>10} {'Ladd hi':>10} {'change/se':>9}")
    for key, per_n in sorted(by.items()):
        ns = sorted(per_n)
        if len(ns) < 2:
            continue
        a, b = per_n[ns[0]], per_n[ns[-1]]
        z = (b[7] - a[7]) / math.hypot(a[8], b[8])
        zc = (b[9] - a[9]) / math.hypot(a[10], b[10])
        print(f"{key[0] + ':' + key[1] + ':' + key[2]:>16} {key[3]:>4} {key[4]:>5} {ns[0]:>5} {ns[-1]:>5}"
              f" {a[7]:>10.5f} {b[7]:>10.5f} {z:>9.1f} {a[9]:>10.5f} {b[9]:>10.5f} {zc:>9.1f}")
    print_n_laws(by)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
