#!/usr/bin/env bash
# Traversal on the rays of real renders, ours beside Embree 3's (bench/README.md).
#
#   bench/rays.sh                      # every case below, 3 rounds
#   ROUNDS=5 bench/rays.sh cornell-mesh objects
#   RAYFILE_ISA=avx2 bench/rays.sh     # our AVX2 kernels (Embree stays at its widest)
#   bench/rays.sh --split cornell-mesh # the render's time outside traversal, no Embree
#
# Each case is recorded once into bench/.cache/rays (a render on one thread with the ray
# log on), then both sides trace the same rays, ours first, then Embree's, one thread,
# and print M rays/s of the thread's processor time for single rays and groups of 8 and 16.
# With --split, each case is rendered again (the same rays, without the ray log) and its
# processor time is split into the time of its rays at the kernels' rate and the rest.
set -euo pipefail
split=0
if [ "${1:-}" = --split ]; then
  split=1
  shift
fi
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
shared=$(cd "$root/../shared" 2>/dev/null && pwd || true)
cache="$root/bench/.cache/rays"
rounds=${ROUNDS:-3}
mkdir -p "$cache"

# name: scene file, then render options of the recording.
declare -A scene opts
scene[cornell-mesh]="$root/tests/data/cornell-mesh.ray"
opts[cornell-mesh]="--samples 1"
scene[objects]="$root/bench/.cache/objects.ray"
opts[objects]="--samples 1"
scene[cornell-mesh1m]="$root/bench/.cache/cornell-mesh1m.ray"
opts[cornell-mesh1m]="--samples 1"
scene[cornell-spheres-bdpt]="$root/tests/data/cornell-spheres.ray"
opts[cornell-spheres-bdpt]="--samples 1 --integrator bidirectional"
order=(cornell-mesh objects cornell-mesh1m cornell-spheres-bdpt)
[ $# -gt 0 ] && order=("$@")

# The generated scenes, as bench/compare.py makes them.
[ -f "${scene[objects]}" ] || python3 "$root/bench/mkscenes.py" objects "${scene[objects]}"
if [ ! -f "${scene[cornell-mesh1m]}" ]; then
  [ -n "$shared" ] || { echo "mkmesh.py not found beside the repository" >&2; exit 1; }
  python3 "$shared/tools/mkmesh.py" 1000000 "${scene[cornell-mesh1m]}"
fi

embree="$root/target/embree-bench/embree-rays"
if [ "$split" = 0 ] && { [ ! -x "$embree" ] || [ "$root/bench/embree-rays.cpp" -nt "$embree" ]; }; then
  mkdir -p "$(dirname "$embree")"
  g++ -O3 -march=native -std=c++17 "$root/bench/embree-rays.cpp" -lembree3 -o "$embree"
fi
cd "$root"
# One build for both steps: the ray log is in the integrators, not in the kernels timed.
bench=(cargo bench -q --features record-rays --bench rays --)

for name in "${order[@]}"; do
  s=${scene[$name]:?unknown case $name}
  out="$cache/$name"
  if [ ! -f "$out.rays" ]; then
    # shellcheck disable=SC2086
    "${bench[@]}" record "$s" "$out" ${opts[$name]}
  fi
  if [ "$split" = 1 ]; then
    # shellcheck disable=SC2086
    cargo bench -q --bench rays -- split "$s" "$out" "$rounds" ${opts[$name]}
    continue
  fi
  echo "== $name"
  "${bench[@]}" time "$s" "$out" "$rounds"
  "$embree" "$out" "$rounds"
done
