#!/usr/bin/env bash
# Workers for a csm server as a Slurm job array: each array task is one `csm work` process
# using the cores Slurm gives it, named after its array job and index
# (slurm-ARRAYJOB_INDEX@NODE, as the server's batches and page show it). Submit with
#   CSM_SERVER=http://server-host:8080 CSM_WORKER_TOKEN=... CSM_MAX_IDLE=300 \
#     sbatch --array=1-16 deploy/csm-workers.slurm
# With CSM_MAX_IDLE=S a task exits (status 0) once the server has had no work for it for S
# seconds, so that the array ends with the queue instead of idling to the time limit; without
# it the tasks run until the time limit. Slurm sends SIGTERM at the time limit (and on
# scancel): the worker finishes the configuration in progress and releases its batch, which
# another worker then leases. CSM_BIN names the binary if `csm` is not on the PATH;
# CSM_WORKER_NAME replaces the name.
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
node=${SLURMD_NODENAME:-$(uname -n)}
name=${CSM_WORKER_NAME:-"slurm-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-none}}_${SLURM_ARRAY_TASK_ID:-0}@$node"}
args=(work --server "$CSM_SERVER" --threads "${SLURM_CPUS_PER_TASK:-1}" --name "$name")
if [ -n "${CSM_MAX_IDLE:-}" ]; then
    args+=(--max-idle "$CSM_MAX_IDLE")
fi
# exec so that Slurm's SIGTERM reaches the worker itself.
exec "$CSM_BIN" "${args[@]}"
