#!/usr/bin/env python3
"""A new layer of nodes as held-out points of the atlas built without it.

Every computed node at PHI in NEW_ATLAS is compared with the answer of OLD_ATLAS (an atlas
file without that layer) at the same state point: the relative deviation, and whether it lies
within the combined error sqrt(atlas total^2 + node total^2), the criterion of
`csm atlas validate`. The nodes were computed after OLD_ATLAS was written and never entered it,
so they measure its interpolation in phi where it is widest; once they are in the atlas they
are nodes, and only a fresh draw validates the new atlas.

    scripts/atlas_layer_check.py PHI OLD_ATLAS NEW_ATLAS OUT_CSV   (CSM: the csm binary)
"""
import csv
import json
import os
import subprocess
import sys

LIMITS = {"dt": 0.01, "dr": 0.01, "k": 0.02, "eta": 0.01}


def main():
    phi, old, new, out = float(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    csm = os.environ.get("CSM", "target/release/csm")
    nodes = [n for n in json.load(open(new))["nodes"] if n["phi"] == phi and n["source"] == "job"]
    if not nodes:
        sys.exit(f"no computed nodes at phi {phi} in {new}")
    rows = []
    for node in nodes:
        args = [csm, "estimate", "--atlas", old, "--gamma", str(node["gamma"]),
                "--y", str(node["y"]), "--phi", str(phi), "--json"]
        est = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout)
        for q, mine in sorted(node["values"].items()):
            a = est["coefficients"][q]
            dev = (a["value"] - mine["value"]) / mine["value"]
            combined = (a["total"] ** 2 + mine["total"] ** 2) ** 0.5
            rows.append({
                "gamma": node["gamma"], "y": node["y"], "phi": phi, "quantity": q,
                "node_value": f"{mine['value']:.8f}", "node_total": f"{mine['total']:.3e}",
                "atlas_value": f"{a['value']:.8f}", "atlas_total": f"{a['total']:.3e}",
                "atlas_interpolation_error": f"{a['interpolation_error']:.3e}",
                "relative_deviation": f"{dev:+.4e}",
                "within": str(abs(a["value"] - mine["value"]) <= combined).lower(),
            })
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"{len(nodes)} nodes at phi {phi} against {old}")
    print("| coefficient | largest |deviation| | within 1 % (K: 2 %) | within the combined error |")
    print("|---|---|---|---|")
    for q in ["dt", "dr", "k", "eta"]:
        rs = [r for r in rows if r["quantity"] == q]
        devs = [abs(float(r["relative_deviation"])) for r in rs]
        near = sum(d <= LIMITS[q] for d in devs)
        within = sum(r["within"] == "true" for r in rs)
        print(f"| {q} | {100 * max(devs):.2f} % | {near}/{len(rs)} | {within}/{len(rs)} |")


if __name__ == "__main__":
    main()
