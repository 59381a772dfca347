#!/usr/bin/env bash
# One job per state point of the published grid on one fixed level of theory
# (scripts/grid_jobs.sh), each into its own job JSON: the measurements `csm error-model table`
# turns into the planner's table (per-configuration spread of the base level and of the order
# differences, truncation error in L, solver seconds per configuration). Resumes.
#
#   scripts/theory_grid.sh OUT LEVEL...      e.g. scripts/theory_grid.sh results/error-model/n27 \
#                                                 27:2:32:tb 27:3:8:tb:r2 27:4:8:tb:r2
set -euo pipefail
out=${1:?usage: theory_grid.sh OUT LEVEL...}
shift
[[ $# -ge 1 ]] || { echo "give at least one level N:L:M[:tb][:rR]" >&2; exit 2; }
levels=()
for l in "$@"; do levels+=(--level "$l"); done
exec "$(dirname "$0")/grid_jobs.sh" "$out" "${levels[@]}"
