#!/usr/bin/env python3
"""The same held-out points computed twice, at two accuracies (`csm atlas validate
--accuracy nodes` and `--accuracy published`, same draw seed, so the same points and job
seeds): where the two jobs ran at different N (`base_n`), their configurations are
independent, and the difference of their values over the combined reported totals (the
pull) says whether the totals cover what changes with N (docs/atlas.md §4).

    scripts/held_out_n_pairs.py NODES_CSV PUBLISHED_CSV [PHI_MAX]

Prints, per coefficient and pair of N, the count, the mean relative difference (first
minus second) with its standard error, and the mean and root mean square pull; then the
pairs whose pull exceeds 3, with the particle. Points at the same N are left out: with the
same seed they share their configurations.
"""
import csv
import statistics
import sys


def rows(path):
    out = {}
    for r in csv.DictReader(open(path)):
        out[(r["gamma"], r["y"], r["phi"], r["quantity"])] = r
    return out


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    first, second = rows(sys.argv[1]), rows(sys.argv[2])
    phi_max = float(sys.argv[3]) if len(sys.argv) > 3 else 0.45
    groups, large = {}, []
    for key, a in first.items():
        b = second.get(key)
        if b is None or float(key[2]) > phi_max:
            continue
        na, nb = int(a["base_n"]), int(b["base_n"])
        if na == nb:
            continue
        va, vb = float(a["job_value"]), float(b["job_value"])
        combined = (float(a["job_total"]) ** 2 + float(b["job_total"]) ** 2) ** 0.5
        pull = (va - vb) / combined if combined > 0 else float("inf")
        groups.setdefault((key[3], na, nb), []).append(((va - vb) / vb, pull))
        if abs(pull) > 3:
            large.append((key, na, nb, va, float(a["job_total"]), vb, float(b["job_total"]), pull))
    print(f"{sys.argv[1]} against {sys.argv[2]} (phi <= {phi_max}), where the base N differs")
    print("coefficient  N pair  points  mean relative difference  mean pull  rms pull")
    for (q, na, nb), v in sorted(groups.items()):
        rel = [x[0] for x in v]
        pulls = [x[1] for x in v]
        se = statistics.stdev(rel) / len(rel) ** 0.5 if len(rel) > 1 else float("nan")
        rms = (sum(p * p for p in pulls) / len(pulls)) ** 0.5
        print(
            f"{q:>4}  {na:>4} vs {nb:<4} {len(v):>3}  {100 * statistics.mean(rel):+.3f} % "
            f"+- {100 * se:.3f} %  {statistics.mean(pulls):+6.2f}  {rms:6.2f}"
        )
    print("pulls beyond 3 (gamma, y, phi, coefficient: first +- total, second +- total):")
    for key, na, nb, va, ta, vb, tb, pull in sorted(large, key=lambda x: float(x[0][2])):
        print(
            f"  {key[0]}, {key[1]}, {key[2]}, {key[3]}: N {na} {va:.5f} +- {ta:.5f}, "
            f"N {nb} {vb:.5f} +- {tb:.5f}, pull {pull:+.1f}"
        )


if __name__ == "__main__":
    main()
