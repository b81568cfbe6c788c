#!/usr/bin/env bash
# Makes docs/gallery.md and docs/gallery/: every scene of examples/ raced by the four
# integrators (`rayfile race`), each one's image at equal time side by side, the race's
# plot and verdict, and the command that makes each image again.
#
#   scripts/gallery.sh                 # 3 s for each integrator's last render, 240x180
#   GALLERY_TIME=10 GALLERY_RESOLUTION=320x240 scripts/gallery.sh
#
# Each scene takes about 13 times GALLERY_TIME: a short trial, a reference for 4 times
# it, then each integrator's renders (about twice it each); five scenes at the defaults
# take about 3.5 minutes on two cores.
set -euo pipefail
cd "$(dirname "$0")/.."

time=${GALLERY_TIME:-3}
resolution=${GALLERY_RESOLUTION:-240x180}
out=docs/gallery
cargo build --release --quiet
bin=target/release/rayfile
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

scenes=(examples/*.ray)
for scene in "${scenes[@]}"; do
    name=$(basename "$scene" .ray)
    echo "racing $scene" >&2
    "$bin" race "$scene" --time "$time" --resolution "$resolution" -o "$work/$name.svg" \
        >"$work/$name.verdict" 2>"$work/$name.log"
    cp "$work/$name.svg" "$work/$name.csv" "$out/"
    for png in "$work/$name"-*.png; do
        cp "$png" "$out/"
    done
done

cpu=$(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //' || echo "unknown")
python3 - "$work" "$time" "$resolution" "$cpu" "$(nproc)" "$(date +%Y-%m-%d)" "${scenes[@]}" \
    >docs/gallery.md <<'EOF'
import csv
import sys
from pathlib import Path

work, time, resolution, cpu, threads, day, *scenes = sys.argv[1:]
work = Path(work)
kinds = ["regular", "backward", "backandreg", "bidirectional"]

print("# Gallery: which integrator for which scene")
print()
print(f"Every scene of `examples/`, raced by the four integrators with `rayfile race`: each")
print(f"integrator's last render took about {time} s, at {resolution} pixels, so the images")
print("side by side are of equal time. Under them: the race's plot of relative MSE against")
print("time (every point a render of its own), its verdict, and the command that makes each")
print("image again, the same bits on any number of threads (the race's table,")
print("`gallery/SCENE.csv`, gives every point). Each race renders its reference first, for")
print("the four integrators' time together, with the regular or the bidirectional tracer,")
print("whichever had the least error per time on a short trial (`docs/race.md`); the")
print("reference's own noise is in every error, so the curves flatten a little toward it.")
print()
print(f"Made by `scripts/gallery.sh` on {day}, on {threads} threads of an {cpu}: the times,")
print("and with them the samples each integrator reached, vary from run to run and machine")
print("to machine; the images of a given row of a table do not.")
print()
for scene in scenes:
    name = Path(scene).stem
    text = Path(scene).read_text()
    about = []
    for line in text.splitlines():
        if not line.startswith("//"):
            break
        about.append(line[2:].strip())
    print(f"## {name}")
    print()
    if about:
        print(" ".join(about))
        print()
    print(f"    rayfile race {scene} --time {time} --resolution {resolution} -o {name}.svg")
    print()
    rows = list(csv.DictReader((work / f"{name}.csv").open()))
    last = {r["integrator"]: r for r in rows}
    print("| " + " | ".join(kinds) + " |")
    print("| " + " | ".join("---" for _ in kinds) + " |")
    print("| " + " | ".join(f"![{k}](gallery/{name}-{k}.png)" for k in kinds) + " |")
    cells = []
    for k in kinds:
        r = last[k]
        cells.append(f"{r['samples_per_pixel']} spp, {float(r['seconds']):.2f} s, relMSE {float(r['rel_mse']):.2e}")
    print("| " + " | ".join(cells) + " |")
    print()
    print(f"![relative MSE against time, {name}](gallery/{name}.svg)")
    print()
    log = (work / f"{name}.log").read_text().splitlines()
    for line in [l for l in log if l.startswith("reference: ")] + (work / f"{name}.verdict").read_text().splitlines():
        print(f"    {line}")
    print()
    print("Each image again:")
    print()
    for k in kinds:
        r = last[k]
        light = f" --light-paths {r['light_paths']}" if r["light_paths"] else ""
        print(
            f"    rayfile render {scene} --integrator {k} --samples {r['samples_per_cell']}{light} "
            f"--seed {r['seed']} --resolution {resolution} -o {name}-{k}.png"
        )
    print()
EOF
echo "wrote docs/gallery.md" >&2
