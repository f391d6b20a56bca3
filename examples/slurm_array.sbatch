#!/bin/bash
# Fill one dataset from a SLURM job array: every array task runs a disjoint share (a shard) of
# the study's parts and writes them into the same output directory on a shared file system.
#
#     sbatch examples/slurm_array.sbatch study/studies/paper_case1.toml
#
# `gearsweep run` takes its shard from SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT (task IDs
# 0..N-1 here; any plain range --array=A-B or A-B:STEP works), so no --shard is needed. The
# shards may run at the same time, in any order, or again: a task that is killed (time limit,
# preemption) is resumed by resubmitting the array, or by one plain run after the array:
#
#     gearsweep run study/studies/paper_case1.toml     # completes whatever is missing
#     gearsweep status data/paper_case1
#
#SBATCH --job-name=gearsweep
#SBATCH --array=0-7
#SBATCH --nodes=1
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=16
#SBATCH --time=02:00:00
#SBATCH --output=logs/gearsweep-%A_%a.out
# For a GPU partition instead: #SBATCH --gres=gpu:1  and add  --device cuda:0  below.

set -euo pipefail
STUDY=${1:?usage: sbatch examples/slurm_array.sbatch STUDY.toml [OUTPUT_DIR]}
OUTPUT=${2:-}

cd "${SLURM_SUBMIT_DIR:-.}"
source .venv/bin/activate            # the environment of `pip install -e .`

# The engine's threads use the CPUs SLURM gave this task (gearsweep reads the CPU affinity).
args=(run "$STUDY")
if [ -n "$OUTPUT" ]; then args+=(--output "$OUTPUT"); fi
srun gearsweep "${args[@]}"
