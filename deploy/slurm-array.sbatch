#!/usr/bin/env bash
# A Slurm job array that runs a scenario's grid in 8 shards into one shared
# directory. unspool reads SLURM_ARRAY_TASK_ID / _MIN / _STEP / _COUNT itself.
# Submit from the repository root:   sbatch deploy/slurm-array.sbatch
# then, after the array:              target/release/unspool merge /shared/unspool/paper-heliogyro
#SBATCH --job-name=unspool
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --time=12:00:00
#SBATCH --output=unspool-%A_%a.log
set -euo pipefail
scenario=${SCENARIO:-scenarios/paper-heliogyro.toml}
out=${OUT:-/shared/unspool/paper-heliogyro}
# one run per allocated core; finished runs are skipped if the task is requeued
srun target/release/unspool run "$scenario" --out "$out" --jobs "${SLURM_CPUS_PER_TASK:-2}" --progress never
