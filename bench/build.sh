#!/usr/bin/env bash
# The BVH build beside Embree 3's on the same triangles (lat-long spheres of 1M and 4M
# triangles): ours by `cargo bench --bench kernels -- build` on 1 thread and on all
# threads, Embree's by bench/embree-build.cpp (built here with Debian's libembree-dev),
# alternately ROUNDS times (default 3), since the machine's speed drifts; prints every
# run's lines, then the median of each.
#
#   bench/build.sh                       # 1M and 4M triangles, build quality medium
#   BUILD_SIZES=4000000 ROUNDS=5 bench/build.sh
#
# Needs `apt-get install -y libembree-dev g++`.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
rounds=${ROUNDS:-3}
sizes=${BUILD_SIZES:-1000000,4000000}
quality=${EMBREE_QUALITY:-medium}
if ! dpkg-query -W -f='${Status}' libembree-dev 2>/dev/null | grep -q 'install ok installed'; then
  echo "libembree-dev is not installed: apt-get install -y libembree-dev g++" >&2
  exit 1
fi
out="$root/target/embree-bench"
mkdir -p "$out"
g++ -O3 -march=native -std=c++17 "$root/bench/embree-build.cpp" -lembree3 -o "$out/embree-build"
(cd "$root" && cargo build --release --bench kernels --quiet)

log="$out/build-runs.txt"
: > "$log"
for ((i = 1; i <= rounds; i++)); do
  echo "round $i of $rounds" >&2
  for threads in 1 all; do
    env_threads=()
    [ "$threads" = 1 ] && env_threads=(RAYON_NUM_THREADS=1)
    (cd "$root" && env "${env_threads[@]}" BUILD_SIZES="$sizes" cargo bench --quiet --bench kernels -- build) \
      | grep 'triangles' | sed "s/^/rayfile, $threads threads: /" | tee -a "$log"
  done
  "$out/embree-build" "$quality" ${sizes//,/ } | grep 'triangles' | sed 's/^/embree: /' | tee -a "$log"
done

echo "median of $rounds rounds:"
# A line's key is everything but its seconds; the median is taken over a key's runs.
python3 - "$log" <<'PY'
import re, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    m = re.search(r'([0-9.]+) s\b', line)
    if not m:
        print(line.rstrip()) if 'bytes per triangle' in line and line not in runs else None
        continue
    key = (line[:m.start()] + '#' + line[m.end():]).strip()
    runs.setdefault(key, []).append(float(m.group(1)))
for key, ts in runs.items():
    print(key.replace('#', '%.3f s' % statistics.median(ts)))
PY
