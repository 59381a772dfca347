#!/usr/bin/env bash
# Workers for a csm server as a Slurm job array: each array task is one `csm work` process
# using the cores Slurm gives it. Submit with
#   CSM_SERVER=http://server-host:8080 CSM_WORKER_TOKEN=... sbatch --array=1-16 deploy/csm-workers.slurm
# Slurm sends SIGTERM at the time limit (and on scancel): the worker finishes the
# configuration in progress and releases its batch, which another worker then leases.
#SBATCH --job-name=csm-workers
#SBATCH --cpus-per-task=8
#SBATCH --mem=8G
#SBATCH --time=12:00:00
#SBATCH --signal=TERM@60
#SBATCH --output=csm-worker-%A_%a.log
set -euo pipefail
: "${CSM_SERVER:?set CSM_SERVER to the server URL, e.g. http://server-host:8080}"
: "${CSM_WORKER_TOKEN:?set CSM_WORKER_TOKEN to the worker token of the server}"
CSM_BIN=${CSM_BIN:-csm}
export CSM_SERVER CSM_WORKER_TOKEN
# exec so that Slurm's SIGTERM reaches the worker itself.
exec "$CSM_BIN" work --server "$CSM_SERVER" --threads "${SLURM_CPUS_PER_TASK:-1}"
