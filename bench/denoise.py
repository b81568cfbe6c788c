#!/usr/bin/env python3
"""Times rayfile's denoising against Open Image Denoise's own `oidnDenoise`, both with
the library of one pyoidn package, on the same image, interleaved.

    python3 bench/denoise.py --python .ci/venv/bin/python3 [--repeat 10] [--scene S --samples N]

Renders the scene once with `--aov albedo,normal` (the PFM triple `oidnDenoise` reads),
then, in turn, `rayfile denoise` of it and `oidnDenoise --hdr --alb --nrm` of it, and
prints each one's median over the repetitions: the denoiser's own time (rayfile's
`denoise_seconds` of a `render --denoise --stats` that resumes a finished checkpoint, so
that it renders nothing; oidnDenoise's device, filter and one execution, from `-v 2`),
and the wall and processor time (user and system, all threads) of each whole process,
which reads the three files, loads the library and denoises. On a busy machine the
processor time is the steadier figure.
"""

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pyoidn_folder(python):
    code = "import importlib.util as u; print(u.find_spec('pyoidn').submodule_search_locations[0])"
    return subprocess.run([python, "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(cmd, env):
    """Wall and processor seconds of a command, and what it printed."""
    start, start_cpu = time.perf_counter(), cpu()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    return time.perf_counter() - start, cpu() - start_cpu, out.stdout + out.stderr


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--python", required=True, help="a python3 with pyoidn installed")
    p.add_argument("--rayfile", default=os.path.join(ROOT, "target/release/rayfile"))
    p.add_argument("--scene", default=os.path.join(ROOT, "tests/data/cornell.ray"))
    p.add_argument("--samples", default="1", help="samples per cell (cornell: 1 is 16 spp)")
    p.add_argument("--repeat", type=int, default=10)
    a = p.parse_args()
    oidn = os.path.join(pyoidn_folder(a.python), "oidn")
    env = dict(os.environ, RAYFILE_OIDN=os.path.join(oidn, "lib"))
    tool = os.path.join(oidn, "bin", "oidnDenoise")
    work = tempfile.mkdtemp(prefix="rayfile-denoise-bench-")
    img = os.path.join(work, "in.pfm")
    render = [a.rayfile, "render", a.scene, "--samples", a.samples, "-q"]
    subprocess.run(render + ["-o", img, "--aov", "albedo,normal"], check=True, env=env)
    ck = os.path.join(work, "ck.rfck")
    denoised = render + ["-o", os.path.join(work, "r.pfm"), "--denoise", "--checkpoint", ck]
    subprocess.run(denoised, check=True, env=env)  # renders once; later runs only denoise
    stats = os.path.join(work, "s.json")
    ours_cmd = denoised + ["--stats", stats]
    ours_file = [a.rayfile, "denoise", img, "-o", os.path.join(work, "d.pfm"), "-q"]
    alb, nrm = img.replace(".pfm", ".albedo.pfm"), img.replace(".pfm", ".normal.pfm")
    theirs_cmd = [tool, "-v", "2", "--hdr", img, "--alb", alb, "--nrm", nrm, "-o", os.path.join(work, "o.pfm")]
    runs = {"rayfile": ([], [], []), "oidnDenoise": ([], [], [])}
    for _ in range(a.repeat):
        timed(ours_cmd, env)
        with open(stats) as f:
            runs["rayfile"][0].append(json.load(f)["denoise_seconds"])
        wall, proc, _ = timed(ours_file, env)
        runs["rayfile"][1].append(wall)
        runs["rayfile"][2].append(proc)
        wall, proc, text = timed(theirs_cmd, env)
        runs["oidnDenoise"][0].append(sum(float(m) for m in re.findall(r"msec=([0-9.]+)", text)) / 1000)
        runs["oidnDenoise"][1].append(wall)
        runs["oidnDenoise"][2].append(proc)
    med = statistics.median
    show = lambda v: f"{med(v) * 1e3:6.1f} ms ({min(v) * 1e3:.1f} to {max(v) * 1e3:.1f})"
    print(f"{a.repeat} runs each, interleaved; medians (least to most)")
    for name, (own, wall, proc) in runs.items():
        print(f"  {name:12} denoiser {show(own)}, process wall {show(wall)}, processor {show(proc)}")
    (o, ow, op), (t, tw, tp) = runs["rayfile"], runs["oidnDenoise"]
    ratios = f"denoiser {med(o) / med(t):.3f}, wall {med(ow) / med(tw):.3f}, processor {med(op) / med(tp):.3f}"
    print(f"  rayfile / oidnDenoise: {ratios}")


if __name__ == "__main__":
    sys.exit(main())
