#!/usr/bin/env python3
"""A new layer (or line) of nodes as held-out points of the atlas built without it.

Every computed node at PHI in NEW_ATLAS (with `gamma=G` in place of PHI: every computed node
of the line gamma = G, the layer of the dense band left out since the atlas answers there at
looser targets) is compared with the answer of OLD_ATLAS (an atlas file without that layer or
line) at the same state point: the relative deviation, and whether it lies
within the combined error sqrt(atlas total^2 + node total^2), the criterion of
`csm atlas validate`. The nodes were computed after OLD_ATLAS was written and never entered it,
so they measure its interpolation where it is widest (in phi for a layer, across lines for a
line); once they are in the atlas they
are nodes, and only a fresh draw validates the new atlas.

    scripts/atlas_layer_check.py PHI|gamma=G OLD_ATLAS NEW_ATLAS OUT_CSV   (CSM: the csm binary)
"""
import csv
import json
import os
import subprocess
import sys

LIMITS = {"dt": 0.01, "dr": 0.01, "k": 0.02, "eta": 0.01}


def main():
    which, old, new, out = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
    csm = os.environ.get("CSM", "target/release/csm")
    atlas = json.load(open(new))
    if which.startswith("gamma="):
        gamma = float(which[len("gamma="):])
        dense_from = atlas.get("dense_from") or float("inf")
        picked = lambda n: n["gamma"] == gamma and n["phi"] < dense_from
        where = f"on the line gamma {gamma}"
    else:
        phi = float(which)
        picked = lambda n: n["phi"] == phi
        where = f"at phi {phi}"
    nodes = [n for n in atlas["nodes"] if picked(n) and n["source"] == "job"]
    if not nodes:
        sys.exit(f"no computed nodes {where} in {new}")
    rows = []
    for node in nodes:
        phi = node["phi"]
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
    print(f"{len(nodes)} nodes {where} against {old}")
    phis = sorted({r["phi"] for r in rows})
    header = "| phi | coefficient | largest |deviation| | within 1 % (K: 2 %) | within the combined error |"
    columns = 5 if len(phis) > 1 else 4
    print(header if len(phis) > 1 else header.replace("| phi ", "", 1))
    print("|---" * columns + "|")
    for p in phis + ([None] if len(phis) > 1 else []):
        for q in ["dt", "dr", "k", "eta"]:
            rs = [r for r in rows if r["quantity"] == q and p in (None, r["phi"])]
            devs = [abs(float(r["relative_deviation"])) for r in rs]
            near = sum(d <= LIMITS[q] for d in devs)
            within = sum(r["within"] == "true" for r in rs)
            label = "" if len(phis) == 1 else f"| {'all' if p is None else p} "
            print(f"{label}| {q} | {100 * max(devs):.2f} % | {near}/{len(rs)} | {within}/{len(rs)} |")

if __name__ == "__main__":
    main()
