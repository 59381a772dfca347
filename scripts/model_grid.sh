#!/usr/bin/env bash
# Our precise values over the grid of the published Tables I-II (gamma x y x phi), one
# `csm run --target T` (the planner: first round plus rounds until every coefficient meets T)
# per state point, each into its own job JSON (scripts/grid_jobs.sh), computed even where the
# atlas would meet T (`--compute`: these values are what the atlas and the models are checked
# against). Resumes.
#
#   scripts/model_grid.sh OUT [TARGET] [MAX_CONFIGS]
#
# `csm models --grid OUT` reads the JSONs.
set -euo pipefail
out=${1:?usage: model_grid.sh OUT [TARGET] [MAX_CONFIGS]}
exec "$(dirname "$0")/grid_jobs.sh" "$out" --target "${2:-0.01}" --max-configs "${3:-256}" --compute
