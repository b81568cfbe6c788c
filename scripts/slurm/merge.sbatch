#!/usr/bin/env bash
# Merges the parts of a rayfile render written by render.sbatch into one image.
#
#   sbatch --dependency=afterok:ARRAY_JOB merge.sbatch N WORKDIR OUTPUT
#
# The image is the same, byte for byte, as one machine rendering all the samples.
#
#SBATCH --job-name=rayfile-merge
#SBATCH --output=rayfile-merge-%j.log
#SBATCH --cpus-per-task=1
set -euo pipefail

if [ "$#" -ne 3 ]; then
    echo "usage: sbatch --dependency=afterok:ARRAY_JOB $0 N WORKDIR OUTPUT" >&2
    exit 2
fi
parts=$1
work=$2
output=$3
rayfile=${RAYFILE:-rayfile}

files=()
for ((i = 0; i < parts; i++)); do
    files+=("$work/part-$i.rfpart")
done
exec "$rayfile" merge "${files[@]}" -o "$output"
