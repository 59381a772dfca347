#!/usr/bin/env bash
# One `csm run` per state point of the grid of the published Tables I-II (gamma x y x phi),
# each into its own job JSON OUT/g<gamma>_y<y>_phi<phi>.json; the remaining arguments go to
# every `csm run` (a target, or explicit levels). Resumes: points with a JSON are skipped.
#
#   scripts/grid_jobs.sh OUT CSM_RUN_ARGS...
#
# Hard spheres (gamma = 1) do not depend on y: they run once per phi (as y = inf). gamma = 0 at
# y = 0 is no particle at all and is skipped. Used by scripts/model_grid.sh and
# scripts/theory_grid.sh.
set -euo pipefail
out=${1:?usage: grid_jobs.sh OUT CSM_RUN_ARGS...}
shift
csm=${CSM:-target/release/csm}
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for phi in 0.05 0.15 0.25 0.35 0.45; do
  for y in 10 100 20 50 0; do
    for gamma in 0 0.6 0.8 0.9 0.95 0.97 1; do
      if [[ $gamma == 0 && $y == 0 ]]; then continue; fi
      yy=$y
      if [[ $gamma == 1 ]]; then yy=inf; fi
      name="g${gamma}_y${yy}_phi${phi}.json"
      [[ -s $out/$name ]] && continue
      rm -rf "$work"/*
      "$csm" run --gamma "$gamma" --y "$yy" --phi "$phi" "$@" \
        --db "$work/job.sqlite" --out "$work" --json >/dev/null
      mv "$work/job-1.json" "$out/$name"
      echo "$name $(jq -r '.result.extrapolation.stopping // ""' "$out/$name")"
    done
  done
done
