#!/usr/bin/env bash
# One part of a rayfile render, as one task of a Slurm job array.
#
#   sbatch --array=0-(N-1) render.sbatch SCENE N WORKDIR [rayfile render options...]
#
# Task i renders part i/N into WORKDIR/part-i.rfpart, which must be on storage that
# the merge job can read (a shared file system). Each task keeps a checkpoint
# (WORKDIR/part-i.rfck): a task that is preempted, requeued or stopped at its time
# limit (Slurm sends SIGTERM first) resumes where it stopped when it runs again, and
# a task whose part is already complete finishes at once. submit.sh submits the array
# and the merge job (merge.sbatch) together.
#
# The rayfile binary: $RAYFILE, or `rayfile` on the PATH.
#
#SBATCH --job-name=rayfile-part
#SBATCH --output=rayfile-part-%A_%a.log
#SBATCH --cpus-per-task=1
#SBATCH --requeue
# SIGTERM two minutes before the time limit: rayfile saves its checkpoint and exits.
#SBATCH --signal=B:TERM@120
set -euo pipefail

if [ "$#" -lt 3 ]; then
    echo "usage: sbatch --array=0-(N-1) $0 SCENE N WORKDIR [rayfile render options...]" >&2
    exit 2
fi
scene=$1
parts=$2
work=$3
shift 3
index=${SLURM_ARRAY_TASK_ID:?this script runs as a task of a job array (sbatch --array)}
rayfile=${RAYFILE:-rayfile}
threads=${SLURM_CPUS_PER_TASK:-1}

mkdir -p "$work"
# exec: rayfile becomes the batch step's process, so that Slurm's signals reach it.
exec "$rayfile" render "$scene" \
    --passes "$index/$parts" \
    -o "$work/part-$index.rfpart" \
    --checkpoint "$work/part-$index.rfck" \
    --checkpoint-interval "${RAYFILE_CHECKPOINT_INTERVAL:-300}" \
    --threads "$threads" \
    --quiet \
    "$@"
