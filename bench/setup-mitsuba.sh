#!/usr/bin/env bash
# Sets up Mitsuba 3 for bench/compare.py. Idempotent: each step is skipped when done.
# Prints the DRJIT_LIBLLVM_PATH export line and keeps it in bench/.venv/llvm-path,
# which compare.py reads, so running compare.py needs no export.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
venv="$here/.venv"
MITSUBA_VERSION=3.9.1

# Mitsuba's fast CPU variant (llvm_ad_rgb) JIT-compiles through LLVM, loaded at run time.
if ! dpkg-query -W -f='${Status}' libllvm19 2>/dev/null | grep -q 'install ok installed'; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo=sudo
  $sudo apt-get update
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y libllvm19
fi
llvm=$(dpkg -L libllvm19 | grep -E '/libLLVM\.so\.19' | head -n 1)
[ -n "$llvm" ] || { echo "libLLVM.so.19 not found in libllvm19" >&2; exit 1; }

[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
if ! "$venv/bin/python" -c "import mitsuba, numpy, PIL, sys; sys.exit(mitsuba.__version__ != '$MITSUBA_VERSION')" 2>/dev/null; then
  "$venv/bin/pip" install --quiet "mitsuba==$MITSUBA_VERSION" numpy pillow
fi

# Dr.Jit finds LLVM only through this variable; compare.py reads the file.
echo "export DRJIT_LIBLLVM_PATH=$llvm" > "$venv/llvm-path"
cat "$venv/llvm-path"
