#!/usr/bin/env bash
# A Slurm job array of dem-workers on cluster nodes, each pulling jobs from a dem-server that runs
# elsewhere (reachable from the nodes), with as many OpenMP threads as cores allocated to its task.
#
#   DEM_SERVER=head-node:50051 DEM_WORKER_TOKEN_FILE=$HOME/.demservice/worker.token \
#     sbatch --array=1-8 --cpus-per-task=16 --time=24:00:00 deploy/slurm/dem-workers.sbatch
#
# Each array task runs one worker until it is stopped; a stopped worker checkpoints its running job
# and hands it back to the queue, and another worker resumes it from the checkpoint. The worker must
# get exactly one SIGTERM (a second one makes it exit at once, without handing its job back):
# - the time limit: --signal below sends USR1 to this shell alone, 120 s before the end; the shell
#   sends the worker SIGTERM (scancel --batch --signal=USR1 JOB does the same by hand);
# - scancel JOB (or JOB_TASK), preemption, the time limit itself: Slurm sends SIGTERM to every
#   process of the job, the worker included, and SIGKILL KillWait seconds later; this shell passes
#   nothing on and waits for the worker.
# DEM_WORKER (default: dem-worker on PATH) may name the binary; DEM_WORKER_MAX_JOBS (default 0: no
# limit) stops a worker after that many jobs; DEM_WORKER_TLS_CA (PEM CAs) connects with TLS.
#SBATCH --job-name=dem-workers
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=4
#SBATCH --signal=B:USR1@120
#SBATCH --output=dem-worker-%A_%a.log
set -euo pipefail

: "${DEM_SERVER:?set DEM_SERVER=HOST:PORT of the dem-server}"
worker=${DEM_WORKER:-dem-worker}
threads=${SLURM_CPUS_PER_TASK:-1}
name="slurm-${SLURM_ARRAY_JOB_ID:-${SLURM_JOB_ID:-0}}-${SLURM_ARRAY_TASK_ID:-0}-$(hostname -s)"

args=(--server "$DEM_SERVER" --threads "$threads" --name "$name" --max-jobs "${DEM_WORKER_MAX_JOBS:-0}")
if [[ -n "${DEM_WORKER_TOKEN_FILE:-}" ]]; then args+=(--token-file "$DEM_WORKER_TOKEN_FILE"); fi
if [[ -n "${DEM_WORKER_TLS_CA:-}" ]]; then args+=(--tls-ca "$DEM_WORKER_TLS_CA"); fi

export OMP_PROC_BIND=close OMP_PLACES=cores
# The worker runs in the background so that this shell can take USR1 while it runs.
"$worker" "${args[@]}" &
pid=$!
told=0
trap 'if [[ $told == 0 ]]; then told=1; kill -TERM "$pid" 2>/dev/null || true; fi' USR1
trap ':' TERM INT
# A trapped signal ends a wait while the worker still runs (it hands its job back): wait again.
status=0
while :; do
  status=0
  wait "$pid" || status=$?
  kill -0 "$pid" 2>/dev/null || break
done
exit "$status"
