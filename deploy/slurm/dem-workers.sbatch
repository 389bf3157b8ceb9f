#!/usr/bin/env bash
# A Slurm job array of dem-workers on cluster nodes, each pulling jobs from a dem-server that runs
# elsewhere (reachable from the nodes), with as many OpenMP threads as cores allocated to its task.
#
#   DEM_SERVER=head-node:50051 DEM_WORKER_TOKEN_FILE=$HOME/.demservice/worker.token \
#     sbatch --array=1-8 --cpus-per-task=16 --time=24:00:00 deploy/slurm/dem-workers.sbatch
#
# Each array task runs one worker until the job's time limit; Slurm sends SIGTERM first (--signal
# below: 120 s before the end), so the worker checkpoints its job and hands it back to the queue,
# and another worker resumes it from the checkpoint. DEM_WORKER (default: dem-worker on PATH) may
# name the binary; DEM_WORKER_MAX_JOBS (default 0: no limit) stops a worker after that many jobs.
#SBATCH --job-name=dem-workers
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=4
#SBATCH --signal=B:TERM@120
#SBATCH --output=dem-worker-%A_%a.log
set -euo pipefail

: "${DEM_SERVER:?set DEM_SERVER=HOST:PORT of the dem-server}"
worker=${DEM_WORKER:-dem-worker}
threads=${SLURM_CPUS_PER_TASK:-1}
name="slurm-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-0}}-${SLURM_ARRAY_TASK_ID:-0}-$(hostname -s)"

args=(--server "$DEM_SERVER" --threads "$threads" --name "$name" --max-jobs "${DEM_WORKER_MAX_JOBS:-0}")
if [[ -n "${DEM_WORKER_TOKEN_FILE:-}" ]]; then args+=(--token-file "$DEM_WORKER_TOKEN_FILE"); fi

export OMP_PROC_BIND=close OMP_PLACES=cores
# The worker runs in the background so that the batch shell receives Slurm's SIGTERM and passes it on.
"$worker" "${args[@]}" &
pid=$!
trap 'kill -TERM "$pid" 2>/dev/null || true' TERM INT
status=0
wait "$pid" || status=$?
# A signal ends the first wait while the worker still hands its job back: wait for it to finish.
if kill -0 "$pid" 2>/dev/null; then
  status=0
  wait "$pid" || status=$?
fi
exit "$status"
