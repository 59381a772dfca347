#!/usr/bin/env bash
# One job per state point of the published grid (gamma x y x phi, as scripts/model_grid.sh)
# on one fixed level of theory, each into its own job JSON: the measurements `csm error-model`
# turns into the planner's table (per-configuration spread of the base level and of the order
# differences, truncation error in L, CPU seconds per configuration). Resumes: points with a
# JSON are skipped.
#
#   scripts/theory_grid.sh OUT LEVEL...      e.g. scripts/theory_grid.sh results/error-model/n27 \
#                                                 27:2:32:tb 27:3:8:tb:r2 27:4:8:tb:r2
set -euo pipefail
out=${1:?usage: theory_grid.sh OUT LEVEL...}
shift
[[ $# -ge 1 ]] || { echo "give at least one level N:L:M[:tb][:rR]" >&2; exit 2; }
levels=()
for l in "$@"; do levels+=(--level "$l"); done
csm=${CSM:-target/release/csm}
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for phi in 0.05 0.15 0.25 0.35 0.45; do
  for y in 10 100 20 50 0; do
    for gamma in 0 0.6 0.8 0.9 0.95 0.97 1; do
      if [[ $gamma == 0 && $y == 0 ]]; then continue; fi
      yy=$y
      if [[ $gamma == 1 ]]; then
        [[ $y == 10 ]] || continue
        yy=inf
      fi
      name="g${gamma}_y${yy}_phi${phi}.json"
      [[ -s $out/$name ]] && continue
      rm -rf "$work"/*
      "$csm" run --gamma "$gamma" --y "$yy" --phi "$phi" "${levels[@]}" \
        --db "$work/job.sqlite" --out "$work" --json >/dev/null
      mv "$work/job-1.json" "$out/$name"
      echo "$name"
    done
  done
done
