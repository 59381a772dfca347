#!/usr/bin/env python3
"""Independent-seed check of the atlas's nodes at one volume fraction.

Every computed node at PHI is run again with the node's own plan (its levels, N and orders)
but BASE_CONFIGS base configurations and a seed of its own (9100 + the node's index), and the
node's value is compared with the rerun's: the pull (node - rerun) / sqrt(se_node^2 +
se_rerun^2) uses standard errors only, since both share the plan and so its systematic error.
Over many nodes the pulls have mean 0 and root mean square 1 when the nodes' values and
standard errors are honest.

    scripts/atlas_node_check.py PHI OUT_CSV [BASE_CONFIGS]   (CSM: the csm binary)
"""
import csv
import json
import os
import subprocess
import sys
import tempfile

ATLAS = os.path.join(os.path.dirname(__file__), "..", "atlas", "data", "atlas.json")


def level_arg(level, base_configs):
    parts = [str(level["n"]), str(level["order"])]
    ref = level.get("reference_order")
    parts.append(str(level["configs"] if ref is not None else base_configs))
    if level.get("two_body"):
        parts.append("tb")
    if ref is not None:
        parts.append(f"r{ref}")
    return ":".join(parts)


def main():
    phi = float(sys.argv[1])
    out = sys.argv[2]
    base = int(sys.argv[3]) if len(sys.argv) > 3 else 256
    csm = os.environ.get("CSM", "target/release/csm")
    nodes = [n for n in json.load(open(ATLAS))["nodes"] if n["phi"] == phi and n["source"] == "job"]
    rows = []
    for i, node in enumerate(nodes, start=1):
        args = [csm, "run", "--gamma", str(node["gamma"]), "--y", str(node["y"]), "--phi", str(phi)]
        for level in node["plan"]:
            args += ["--level", level_arg(level, base)]
        with tempfile.TemporaryDirectory() as work:
            args += ["--seed", str(9100 + i), "--db", f"{work}/job.sqlite", "--out", work, "--json"]
            subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            job = json.load(open(f"{work}/job-1.json"))
        for q, mine in sorted(node["values"].items()):
            theirs = job["result"]["coefficients"][q]
            se = (mine["stderr"] ** 2 + theirs["stderr"] ** 2) ** 0.5
            rows.append({
                "gamma": node["gamma"], "y": node["y"], "phi": phi, "quantity": q,
                "node_value": f"{mine['value']:.8f}", "node_stderr": f"{mine['stderr']:.3e}",
                "rerun_value": f"{theirs['value']:.8f}", "rerun_stderr": f"{theirs['stderr']:.3e}",
                "rerun_seed": 9100 + i, "pull": f"{(mine['value'] - theirs['value']) / se:+.3f}",
            })
        print(f"{i}/{len(nodes)} gamma {node['gamma']}, y {node['y']}", file=sys.stderr)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for q in sorted({r["quantity"] for r in rows}):
        p = [float(r["pull"]) for r in rows if r["quantity"] == q]
        mean = sum(p) / len(p)
        rms = (sum(x * x for x in p) / len(p)) ** 0.5
        print(f"{q}: {len(p)} nodes, mean pull {mean:+.2f} (+-{1 / len(p) ** 0.5:.2f}), rms {rms:.2f}")


if __name__ == "__main__":
    main()
