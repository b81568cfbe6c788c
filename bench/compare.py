"""End-to-end efficiency of our renderer against Mitsuba 3, on scenes with a depth-8 reference.

usage: bench/.venv/bin/python bench/compare.py [--spp 64] [--repeat 1] [--scenes cornell ...]
           (scenes: cornell, cornell-mesh, cornell-mesh1m (made by mkmesh.py 1000000 the
           first time, into bench/.cache), cornell-spheres, and objects, bunny, ogre,
           many-lights, mesh-light, corridor, doorway, gap, wide (bench/mkscenes.py, each with a reference
           rendered once by Mitsuba))
           [--integrators cornell-spheres=regular,bidirectional] [--rayfile PATH]
           [--mitsuba-only] [--mitsuba-scalar] [--isa native|avx2] [--light-sampler auto|power|tree] [--guiding auto|on|off]
           [--json OUT] [--keep DIR]

Both renderers trace paths of at most 8 scattering events without russian roulette, so both
converge to the same image as the reference; efficiency = 1 / (relMSE * seconds) then says
which one gets there faster. See bench/README.md."""
import argparse, json, math, os, statistics, subprocess, sys, tempfile
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# CI clones the repo beside a copy of shared/, so shared/ is found relative to the repo.
SHARED = os.path.join(os.path.dirname(ROOT), 'shared')
sys.path.insert(0, os.path.join(SHARED, 'tools'))
import rayfile  # noqa: E402  (shared/tools' parser, the one ray2mi.py uses)

MAX_DEPTH = 8  # the references are shared/refs/*-d8.pfm
DEFAULT_INTEGRATORS = {'cornell': ['regular'],
                       'cornell-mesh': ['regular'],
                       'cornell-mesh1m': ['regular'],
                       'cornell-spheres': ['regular', 'bidirectional', 'backandreg'],
                       'objects': ['regular'],
                       'bunny': ['regular'],
                       'ogre': ['regular'],
                       'many-lights': ['regular', 'bidirectional'],
                       'mesh-light': ['regular', 'bidirectional'],
                       'corridor': ['regular', 'bidirectional'],
                       'doorway': ['regular', 'bidirectional'],
                       'gap': ['regular'],
                       'wide': ['regular'],
                       'cove': ['regular']}
# Scenes made by a tool rather than stored: name -> (tool, its arguments before OUT.ray).
GENERATED = {'cornell-mesh1m': (os.path.join(SHARED, 'tools', 'mkmesh.py'), ['1000000']),
             'objects': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['objects']),
             'bunny': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['bunny']),
             'ogre': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['ogre']),
             'many-lights': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['many-lights']),
             'mesh-light': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['mesh-light']),
             'corridor': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['corridor']),
             'doorway': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['doorway']),
             'gap': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['gap']),
             'wide': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['wide']),
             'cove': (os.path.join(ROOT, 'bench', 'mkscenes.py'), ['cove'])}
CACHE = os.path.join(ROOT, 'bench', '.cache')
# A generated scene without a stored reference gets one from Mitsuba, once: REF_PASSES
# passes of REF_SPP samples, with seeds of their own (REF_SEED), so that its noise is
# independent of the benchmark renders'. Its error adds about 1/64 to a 64-spp row's.
REF_SPP, REF_PASSES, REF_SEED = 64, 64, 7
# Fewer passes where the lights make Mitsuba slow (about 5 minutes each on 2 cores):
# its error then adds about 1/32 to a 64-spp row's.
REF_PASSES_OF = {'many-lights': 32, 'mesh-light': 32, 'corridor': 32, 'doorway': 256}


class Failed(Exception):
    """A render that did not give a usable image: reported in its row, the others go on."""


def scene_path(name):
    """The scene file; generated scenes are written once into bench/.cache."""
    if name not in GENERATED:
        return os.path.join(SHARED, 'scenes', name + '.ray')
    tool, tool_args = GENERATED[name]
    path = os.path.join(CACHE, name + '.ray')
    if not os.path.exists(path):
        os.makedirs(CACHE, exist_ok=True)
        tmp = path + '.tmp'
        run([sys.executable, tool] + tool_args + [tmp])
        os.replace(tmp, path)
    return path


def ref_path(name):
    """The stored depth-8 reference, or for a generated scene without one, Mitsuba's
    (rendered by `make_ref` into bench/.cache)."""
    stored = os.path.join(SHARED, 'refs', '%s-d%d.pfm' % (name, MAX_DEPTH))
    if name in GENERATED and not os.path.exists(stored):
        passes = REF_PASSES_OF.get(name, REF_PASSES)
        return os.path.join(CACHE, '%s-d%d-mitsuba%d.pfm' % (name, MAX_DEPTH, REF_SPP * passes))
    return stored


def make_ref(name):
    """Renders a generated scene's missing reference with Mitsuba `llvm_ad_rgb`."""
    path = ref_path(name)
    if os.path.exists(path) or not path.startswith(CACHE):
        return
    passes = REF_PASSES_OF.get(name, REF_PASSES)
    print('%s: rendering a reference with Mitsuba, %d spp' % (name, REF_SPP * passes), flush=True)
    with tempfile.TemporaryDirectory(prefix='bench-ref-') as tmp:
        out = os.path.join(tmp, 'ref.pfm')
        run([sys.executable, os.path.join(SHARED, 'tools', 'ray2mi.py'), scene_path(name), out,
             '--spp', str(REF_SPP), '--passes', str(passes), '--seed', str(REF_SEED),
             '--max-depth', str(MAX_DEPTH), '--rr-depth', '1000'], env=mitsuba_env(tmp))
        os.replace(out, path)


def read_pfm(path):
    """A PFM as a float32 array (h, w, c), row 0 at the top."""
    with open(path, 'rb') as f:
        data = f.read()
    # The pixels are the file's last w*h*c*4 bytes, so the header's whitespace doesn't matter.
    parts = data.split(maxsplit=4)
    magic, w, h, scale = parts[0], int(parts[1]), int(parts[2]), float(parts[3])
    channels = {b'PF': 3, b'Pf': 1}[magic]
    offset = len(data) - w * h * channels * 4
    img = np.frombuffer(data, dtype='<f4' if scale < 0 else '>f4', offset=offset)
    # PFM stores rows bottom to top.
    return img.reshape(h, w, channels)[::-1].astype(np.float32)


def write_pfm(path, img):
    img = np.ascontiguousarray(img[::-1], dtype='<f4')
    with open(path, 'wb') as f:
        f.write(b'PF\n%d %d\n-1.0\n' % (img.shape[1], img.shape[0]))
        f.write(img.tobytes())


def rel_mse(img, ref):
    """Mean over pixels and channels of (x - ref)^2 / (ref^2 + 0.01); 0.01 keeps dark pixels from dominating."""
    if img.shape != ref.shape:
        raise Failed('image is %s, reference %s' % (img.shape, ref.shape))
    img, ref = img.astype(np.float64), ref.astype(np.float64)
    return float(np.mean((img - ref) ** 2 / (ref ** 2 + 0.01)))


def run(cmd, env=None):
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    except OSError as e:  # e.g. the binary is not built yet
        raise Failed(str(e))
    if p.returncode != 0:
        tail = (p.stderr.strip() or p.stdout.strip()).splitlines()[-3:]
        raise Failed('exit %d: %s' % (p.returncode, ' | '.join(tail)))
    return p.stdout


def mitsuba_env(tmp):
    env = dict(os.environ, TMPDIR=tmp)  # ray2mi.py writes its textures and meshes under TMPDIR
    path_file = os.path.join(ROOT, 'bench', '.venv', 'llvm-path')
    if 'DRJIT_LIBLLVM_PATH' not in env and os.path.exists(path_file):
        env['DRJIT_LIBLLVM_PATH'] = open(path_file).read().strip().split('=', 1)[1]
    return env


# --isa avx2: both renderers as on a machine with AVX2 and no AVX-512. Ours through
# RAYFILE_ISA; Mitsuba's LLVM kernels compiled for Haswell with 8 lanes
# (bench/isa/mitsuba-isa.py) and its Embree capped at AVX2 (bench/isa/embree-isa.cpp).
AVX2_FEATURES = '+avx,+avx2,+fma,+f16c,+bmi,+bmi2,+lzcnt,+popcnt,+sse4.2'


def embree_shim():
    """The preloaded library that caps Mitsuba's Embree, built once into bench/.cache."""
    src = os.path.join(ROOT, 'bench', 'isa', 'embree-isa.cpp')
    lib = os.path.join(CACHE, 'embree-isa.so')
    if not os.path.exists(lib) or os.path.getmtime(lib) < os.path.getmtime(src):
        os.makedirs(CACHE, exist_ok=True)
        run(['g++', '-O2', '-shared', '-fPIC', src, '-o', lib, '-ldl'])
    return lib


def mitsuba_command(isa, variant):
    """The command line that runs ray2mi.py, and what it adds to the environment."""
    ray2mi = os.path.join(SHARED, 'tools', 'ray2mi.py')
    if isa == 'native' or not variant.startswith('llvm'):
        return [sys.executable, ray2mi], {}
    import mitsuba
    extra = {'LD_PRELOAD': embree_shim(), 'EMBREE_EXTRA_CONFIG': 'max_isa=avx2',
             'EMBREE_LIB': os.path.join(os.path.dirname(mitsuba.__file__), 'libembree3.so')}
    return [sys.executable, os.path.join(ROOT, 'bench', 'isa', 'mitsuba-isa.py'),
            '--variant', variant, '--cpu', 'haswell', '--features', AVX2_FEATURES,
            '--width', '8', '--', ray2mi], extra


def render_mitsuba(scene, spp, tmp, variant='llvm_ad_rgb', isa='native'):
    out = os.path.join(tmp, 'mitsuba.pfm')
    command, extra = mitsuba_command(isa, variant)
    # --warmup renders once first, so "seconds" leaves out the JIT compilation.
    stdout = run(command + [scene, out, '--spp', str(spp), '--variant', variant,
                            '--max-depth', str(MAX_DEPTH), '--rr-depth', '1000', '--warmup'],
                 env=dict(mitsuba_env(tmp), **extra))
    try:
        # Mitsuba logs warnings to stdout too, in colour codes that may end on the JSON
        # line, so the JSON is the last line's text from its '{'.
        last = stdout.strip().splitlines()[-1]
        seconds = float(json.loads(last[last.index('{'):])['seconds'])
        img = read_pfm(out)
    except (IndexError, OSError, ValueError, KeyError) as e:
        raise Failed('bad output: %s' % e)
    # Its stratified sampler rounds the count up to a square (warning on stdout).
    return math.ceil(math.sqrt(spp)) ** 2, seconds, img


def strata(scene):
    s = rayfile.parse(open(scene).read())['settings']
    return int(s.get('SW', [1])[0]) * int(s.get('SH', [1])[0])


def render_ours(binary, scene, spp, integrator, tmp, isa='native', light_sampler=None, guiding=None):
    # Our --samples is per stratification cell, so the pixel gets samples * SW * SH.
    cells = strata(scene)
    k = spp // cells
    if k < 1 or k * cells != spp:
        raise Failed('%d spp is not a multiple of the scene\'s %d strata' % (spp, cells))
    out, stats = os.path.join(tmp, 'ours.pfm'), os.path.join(tmp, 'stats.json')
    for p in (out, stats):  # so a stale file from the last run can't pass for this one
        if os.path.exists(p):
            os.remove(p)
    env = dict(os.environ, RAYFILE_ISA=isa) if isa != 'native' else None
    run([binary, 'render', scene, '-o', out, '--samples', str(k), '--max-depth', str(MAX_DEPTH),
         '--no-russian', '--stats', stats, '--quiet', '--integrator', integrator]
        + (['--light-sampler', light_sampler] if light_sampler else [])
        + (['--guiding', guiding] if guiding else []), env=env)
    try:
        seconds = float(json.load(open(stats))['render_seconds'])
        img = read_pfm(out)
    except (OSError, ValueError, KeyError) as e:
        raise Failed('bad output: %s' % e)
    return k * cells, seconds, img


def measure(render, ref, repeat):
    """The last image, the median render time over the repeats and relMSE averaged over them
    (the same each time if the seed is fixed)."""
    times, errors = [], []
    for _ in range(repeat):
        spp, seconds, img = render()
        times.append(seconds)
        errors.append(rel_mse(img, ref))
    seconds, err = statistics.median(times), statistics.mean(errors)
    return img, dict(spp=spp, seconds=seconds, rel_mse=err,
                     efficiency=1.0 / (err * seconds) if err * seconds > 0 else float('inf'))


HEADER = '%-16s %-20s %5s %9s %10s %11s %8s' % (
    'scene', 'renderer', 'spp', 'seconds', 'relMSE', 'efficiency', 'ratio')


def print_row(row):
    # Printed as each run ends, so a long benchmark shows progress.
    if 'failed' in row:
        print('%-16s %-20s FAILED: %s' % (row['scene'], row['renderer'], row['failed']), flush=True)
        return
    print('%-16s %-20s %5d %9.3f %10.3e %11.4g %8s' % (
        row['scene'], row['renderer'], row['spp'], row['seconds'], row['rel_mse'],
        row['efficiency'], '%.3f' % row['ratio'] if 'ratio' in row else '-'), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--spp', type=int, default=64, help='samples per pixel, both renderers')
    ap.add_argument('--repeat', type=int, default=1, help='runs per renderer; the median time is kept')
    ap.add_argument('--scenes', nargs='+', default=list(DEFAULT_INTEGRATORS),
                    help='names in shared/scenes that have shared/refs/NAME-d8.pfm, or generated ones')
    ap.add_argument('--integrators', action='append', default=[], metavar='SCENE=A,B',
                    help='our integrators to try on SCENE (default: %s)' % DEFAULT_INTEGRATORS)
    ap.add_argument('--rayfile', default=os.path.join(ROOT, 'target', 'release', 'rayfile'))
    ap.add_argument('--mitsuba-only', action='store_true', help='skip our renderer')
    ap.add_argument('--mitsuba-scalar', action='store_true',
                    help="also render with Mitsuba's scalar_rgb variant (one path at a time, as ours)")
    ap.add_argument('--isa', choices=['native', 'avx2'], default='native',
                    help='avx2: both renderers as on a machine without AVX-512')
    ap.add_argument('--light-sampler', choices=['auto', 'power', 'tree'],
                    help="our renders' --light-sampler (default: the renderer's own, auto)")
    ap.add_argument('--guiding', choices=['auto', 'on', 'off'],
                    help="our renders' --guiding (default: the renderer's own, auto)")
    ap.add_argument('--json', metavar='OUT', help='write the results as JSON')
    ap.add_argument('--keep', metavar='DIR', help='write each render to DIR/SCENE-RENDERER.pfm')
    args = ap.parse_args()
    integrators = dict(DEFAULT_INTEGRATORS)
    for item in args.integrators:
        name, _, names = item.partition('=')
        integrators[name] = [n for n in names.split(',') if n]

    for name in args.scenes:  # fail before any rendering, not halfway through
        try:
            make_ref(name)
        except Failed as e:
            ap.error('%s: no reference: %s' % (name, e))
        for path in (scene_path(name), ref_path(name)):
            if not os.path.exists(path):
                ap.error('%s: no %s' % (name, path))

    results = []
    print(HEADER)
    with tempfile.TemporaryDirectory(prefix='bench-') as tmp:
        for name in args.scenes:
            scene, ref = scene_path(name), read_pfm(ref_path(name))
            runs = [('mitsuba', render_mitsuba, (scene, args.spp, tmp, 'llvm_ad_rgb', args.isa))]
            if args.mitsuba_scalar:
                runs.append(('mitsuba/scalar', render_mitsuba, (scene, args.spp, tmp, 'scalar_rgb')))
            if not args.mitsuba_only:
                runs += [('ours/' + i, render_ours, (args.rayfile, scene, args.spp, i, tmp, args.isa, args.light_sampler, args.guiding))
                         for i in integrators.get(name, ['regular'])]
            base = None
            for renderer, render, render_args in runs:
                row = dict(scene=name, renderer=renderer)
                try:
                    img, stats = measure(lambda: render(*render_args), ref, args.repeat)
                    row.update(stats)
                    if args.keep:
                        os.makedirs(args.keep, exist_ok=True)
                        write_pfm(os.path.join(args.keep, '%s-%s.pfm' % (name, renderer.replace('/', '-'))), img)
                except Failed as e:
                    row['failed'] = str(e)
                if renderer == 'mitsuba':
                    base = row.get('efficiency')
                if base and 'efficiency' in row:
                    row['ratio'] = row['efficiency'] / base
                results.append(row)
                print_row(row)
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == '__main__':
    sys.exit(main())
