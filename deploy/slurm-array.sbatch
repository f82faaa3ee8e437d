#!/usr/bin/env bash
# A Slurm job array that runs a scenario's grid in 8 shards into one shared
# directory. unspool reads SLURM_ARRAY_TASK_ID / _MIN / _STEP / _COUNT itself.
# Submit from the repository root:   sbatch deploy/slurm-array.sbatch
# (SCENARIO, OUT and UNSPOOL, the binary, may be set in the environment.)
#
# The tasks may start in the same second on several hosts: each run is taken by
# one process through a claim under OUT/runs/<run_id>/.claims (atomic on NFS too), and the
# task that finds the grid complete writes OUT/summary.parquet. A requeued or
# repeated task skips the finished runs and reruns those whose owner died (its
# claim goes stale 120 s after its last heartbeat). Check the result with
#   target/release/unspool verify "$OUT"      # exit 0: every output intact
# and, if a task failed for good, rerun it or all of them: nothing is lost.
# scripts/slurm-test runs this file as a 4-task array on a local cluster.
#SBATCH --job-name=unspool
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --time=12:00:00
#SBATCH --output=unspool-%A_%a.log
set -euo pipefail
scenario=${SCENARIO:-scenarios/paper-heliogyro.toml}
out=${OUT:-/shared/unspool/paper-heliogyro}
unspool=${UNSPOOL:-target/release/unspool}
# one run per allocated core
srun "$unspool" run "$scenario" --out "$out" --jobs "${SLURM_CPUS_PER_TASK:-2}" --progress never
