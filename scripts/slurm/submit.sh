#!/usr/bin/env bash
# Submits a rayfile render to Slurm as N parts (a job array) and a merge job that runs
# when every part has succeeded.
#
#   scripts/slurm/submit.sh SCENE N OUTPUT [rayfile render options...]
#
# Parts and checkpoints go to $RAYFILE_WORK_DIR (default: OUTPUT's folder/OUTPUT's
# name.parts), which must be on storage that every node sees. Extra sbatch options
# for both jobs (partition, time, account...) come from $SBATCH_OPTIONS, e.g.
#   SBATCH_OPTIONS="--partition=render --time=04:00:00" submit.sh scene.ray 32 out.exr
# Prints the two job ids.
set -euo pipefail

if [ "$#" -lt 3 ]; then
    echo "usage: $0 SCENE N OUTPUT [rayfile render options...]" >&2
    exit 2
fi
scene=$1
parts=$2
output=$3
shift 3
case $parts in
    '' | *[!0-9]* | 0) echo "$0: N must be a whole number of parts, at least 1" >&2; exit 2 ;;
esac
here=$(cd "$(dirname "$0")" && pwd)
work=${RAYFILE_WORK_DIR:-$(dirname "$output")/$(basename "$output").parts}
mkdir -p "$work"
read -r -a extra <<<"${SBATCH_OPTIONS:-}"

array=$(sbatch --parsable "${extra[@]}" --array="0-$((parts - 1))" \
    "$here/render.sbatch" "$scene" "$parts" "$work" "$@")
array=${array%%;*}
merge=$(sbatch --parsable "${extra[@]}" --dependency="afterok:$array" \
    "$here/merge.sbatch" "$parts" "$work" "$output")
merge=${merge%%;*}
echo "parts: job array $array ($parts tasks); merge: job $merge (after all parts succeed)"
echo "array=$array merge=$merge"
