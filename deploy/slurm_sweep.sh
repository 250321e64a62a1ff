#!/bin/bash
# A sweep on a Slurm cluster: one array task per shard, then a merge job.
#
#   sbatch --array=0-7 deploy/slurm_sweep.sh            # 8 shards (indices 0..7)
#   sbatch --dependency=afterany:<array job id> --wrap \
#     "mpc-testbed merge runs/sweep-shard-* --out runs/sweep"
#
# WORLD, SWEEP_ARGS (what varies and the controllers), OUT and MPC_TESTBED (the binary) may be
# set in the environment (sbatch --export=ALL,WORLD=...).
#
# Each array task runs `sweep --shard env/N`: the shard index comes from SLURM_ARRAY_TASK_ID
# (0-based, as --array=0-7 sets it), N from SLURM_ARRAY_TASK_COUNT. A task that is killed
# (preempted, over its time) keeps its finished cases; requeue it and --resume runs the rest.
# Exit 1 (a run did not end ok) is a result, not a job failure: see sweep.csv.
#SBATCH --job-name=mpc-sweep
#SBATCH --cpus-per-task=4
#SBATCH --time=02:00:00
#SBATCH --output=runs/slurm-%A_%a.out
set -euo pipefail

WORLD=${WORLD:-worlds/satellite_rendezvous.toml}
# What varies (word-split on purpose: flags and their values).
SWEEP_ARGS=${SWEEP_ARGS:---controllers nmpc,ampc --grid model.mismatch.link.base.mass=0.5:2.0:7 --grid model.mismatch.link.link1.mass=0.7:1.3:7}
OUT=${OUT:-runs/sweep}
SHARDS=${SLURM_ARRAY_TASK_COUNT:?run as an array job: sbatch --array=0-N}
BIN=${MPC_TESTBED:-mpc-testbed}

set +e
# shellcheck disable=SC2086
"$BIN" sweep "$WORLD" $SWEEP_ARGS \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --shard "env/$SHARDS" \
  --resume \
  --out "$OUT-shard-${SLURM_ARRAY_TASK_ID}"
code=$?
set -e
# 0: every run ok; 1: some runs failed (recorded in sweep.csv); 2: bad input.
[ "$code" -le 1 ]
