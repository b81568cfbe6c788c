"""Runs a Mitsuba 3 script with its LLVM backend compiling for another CPU, for
benchmarks that stand in for a machine without AVX-512.

usage: python mitsuba-isa.py --variant V --cpu CPU --features F --width N -- SCRIPT [ARGS...]

Sets the variant, then asks Dr.Jit (`jit_llvm_set_target`, a function of its core
library without a Python binding) to compile kernels for CPU with features F and N
lanes, before SCRIPT runs as the main program with ARGS. With `--cpu haswell --width 8`
the kernels use AVX2 and eight lanes. Embree, which Mitsuba bundles, picks its
instructions by itself: `embree-isa.cpp` caps those."""
import argparse
import ctypes
import os
import runpy
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--variant', default='llvm_ad_rgb')
    ap.add_argument('--cpu', required=True)
    ap.add_argument('--features', required=True)
    ap.add_argument('--width', type=int, required=True)
    if '--' not in sys.argv[1:-1]:
        ap.error('the script and its arguments come after --')
    split = sys.argv.index('--')
    args = ap.parse_args(sys.argv[1:split])
    script, rest = sys.argv[split + 1], sys.argv[split + 2:]
    import mitsuba as mi
    mi.set_variant(args.variant)
    import drjit as dr
    core = ctypes.CDLL(os.path.join(os.path.dirname(dr.__file__), 'libdrjit-core.so'))
    set_target = getattr(core, '_Z19jit_llvm_set_targetPKcS0_j')
    set_target.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32]
    set_target(args.cpu.encode(), args.features.encode(), args.width)
    width = getattr(core, '_Z21jit_llvm_vector_widthv')
    width.restype = ctypes.c_uint32
    if width() != args.width:
        sys.exit('mitsuba-isa: the LLVM backend kept %d lanes' % width())
    sys.argv = [script] + rest
    runpy.run_path(script, run_name='__main__')


if __name__ == '__main__':
    main()
