#!/usr/bin/env bash
# Traversal against Embree 3 on the same scene and rays: builds the Embree benchmark
# (C++, kept outside this repository) with Debian's libembree-dev, then runs
# `cargo bench --bench kernels -- traversal` and the Embree benchmark one after the
# other, ROUNDS times (alternating, since the machine's speed drifts), and prints the
# median of each line.
#
#   bench/embree.sh [SOURCE.cpp]
#
# SOURCE.cpp: the benchmark's source, default $EMBREE_BENCH_SRC, else
# ../shared/tools/embree-bench.cpp relative to the repository root. Environment:
# ROUNDS (default 3), EMBREE_QUALITY (medium or high, default medium), EMBREE_BENCH_CXX
# (default g++), EMBREE_ISA (avx2: both sides as on a machine without AVX-512, ours
# through RAYFILE_ISA, Embree capped by the preloaded bench/isa/embree-isa.cpp).
# Needs `apt-get install -y libembree-dev g++`.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
src=${1:-${EMBREE_BENCH_SRC:-$root/../shared/tools/embree-bench.cpp}}
rounds=${ROUNDS:-3}
quality=${EMBREE_QUALITY:-medium}
cxx=${EMBREE_BENCH_CXX:-g++}

[ -f "$src" ] || { echo "no Embree benchmark source at $src (give its path)" >&2; exit 1; }
if ! dpkg-query -W -f='${Status}' libembree-dev 2>/dev/null | grep -q 'install ok installed'; then
  echo "libembree-dev is not installed: apt-get install -y libembree-dev g++" >&2
  exit 1
fi
out="$root/target/embree-bench"
mkdir -p "$out"
# -ffp-contract=off: the scene and rays are computed as our f32 arithmetic does.
"$cxx" -O3 -march=native -ffp-contract=off -std=c++17 "$src" -lembree3 -o "$out/embree-bench"
(cd "$root" && cargo build --release --bench kernels --quiet)
ours_env=() embree_env=()
if [ "${EMBREE_ISA:-}" = avx2 ]; then
  "$cxx" -O2 -shared -fPIC "$root/bench/isa/embree-isa.cpp" -o "$out/embree-isa.so" -ldl
  ours_env=(RAYFILE_ISA=avx2)
  embree_env=(LD_PRELOAD="$out/embree-isa.so" EMBREE_EXTRA_CONFIG=max_isa=avx2)
elif [ -n "${EMBREE_ISA:-}" ]; then
  echo "EMBREE_ISA=$EMBREE_ISA: only avx2 is known" >&2
  exit 1
fi

log="$out/runs.txt"
: > "$log"
for ((i = 1; i <= rounds; i++)); do
  echo "round $i of $rounds" >&2
  (cd "$root" && env "${ours_env[@]}" cargo bench --quiet --bench kernels -- traversal) | sed 's/^/rayfile /' | tee -a "$log"
  env "${embree_env[@]}" "$out/embree-bench" "$quality" | sed 's/^/embree /' | tee -a "$log"
done

# Medians of every "... N M rays/s" line, ours then Embree's.
echo
echo "medians of $rounds rounds ($(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //'))"
python3 - "$log" <<'EOF'
import re, statistics, sys
runs = {}
for line in open(sys.argv[1]):
    m = re.match(r'(rayfile|embree)\s+(.*?):?\s+([0-9.]+) M rays/s', line.rstrip())
    if m:
        runs.setdefault((m.group(1), m.group(2).strip()), []).append(float(m.group(3)))
for (who, label), v in runs.items():
    print("  %-8s %-40s %6.2f M rays/s  (%s)" % (who, label, statistics.median(v), " ".join("%.2f" % x for x in v)))
EOF
