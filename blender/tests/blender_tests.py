"""The add-on's tests inside a headless Blender (docs/blender.md, "Tests").

    blender -b --factory-startup -noaudio --python blender/tests/blender_tests.py -- \
        --rayfile target/release/rayfile --work DIR [--site SITE_PACKAGES] [--only NAME]
    VENV/bin/python blender/tests/blender_tests.py -- ...    (the bpy module)

Builds the test scenes, exports them, renders them with rayfile and with Cycles, and
holds the images to each other; checks the camera, lights and meshes the export
writes against Blender's own figures; renders through the render engine (the
command, and the Python module where --site makes it importable). Prints a table
and exits with status 1 when a check fails.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

# bpy first: as a Python module (the wheels), importing it makes addon_utils importable.
import bpy  # noqa: E402, I001
import addon_utils  # noqa: E402
from bpy_extras.object_utils import world_to_camera_view  # noqa: E402
from mathutils import Vector  # noqa: E402

import scenes  # noqa: E402

# Bounces of every Cycles render (and the matching --max-depth of ours).
BOUNCES = 6
# Samples per pixel of the compared renders, and of the Cycles references.
SAMPLES = 64
REFERENCE_SAMPLES = 1024

failures = []
rows = []
# Whether Cycles guides its paths (--cycles-guiding).
GUIDING = False


def check(ok, what):
    print(("ok   " if ok else "FAIL ") + what, flush=True)
    if not ok:
        failures.append(what)


def parse():
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    p = argparse.ArgumentParser()
    p.add_argument("--rayfile", required=True)
    p.add_argument("--work", required=True)
    p.add_argument("--site", help="a site-packages folder holding the rayfile module (and numpy)")
    p.add_argument("--only", action="append", help="run only these tests")
    p.add_argument("--room-size", default="96x72", help="the compared room's resolution, WxH")
    p.add_argument("--require-module", action="store_true", help="fail where the module is not importable")
    p.add_argument(
        "--cycles-guiding", action="store_true", help="Cycles with path guiding (Blender 3.4 and later, CPU only)"
    )
    p.add_argument("--addon-zip", help="install the add-on from this zip (else use the source folder)")
    p.add_argument("--samples", type=int, default=SAMPLES, help="samples per pixel of the compared renders")
    p.add_argument(
        "--reference-samples", type=int, default=REFERENCE_SAMPLES, help="samples per pixel of Cycles' references"
    )
    p.add_argument(
        "--guiding-figures",
        type=int,
        metavar="RUNS",
        default=0,
        help="doorway: also time Cycles with path guiding and ours with --guiding off, on and auto, RUNS times each",
    )
    return p.parse_args(argv)


def cycles(scene, samples, seed, bounces=BOUNCES):
    """Cycles set up as docs/blender.md says a comparable image needs."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.seed = seed
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.blur_glossy = 0.0
    c.light_sampling_threshold = 0.0
    c.max_bounces = bounces
    for kind in ("diffuse", "glossy", "transmission", "transparent_max", "volume"):
        setattr(c, f"{kind}_bounces", bounces)
    c.caustics_reflective = True
    c.caustics_refractive = True
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    # Cycles' defaults otherwise: its light tree on (Blender 3.5 and later), path
    # guiding off unless asked for.
    c.use_guiding = GUIDING
    c.use_surface_guiding = c.use_volume_guiding = True
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.render.threads_mode = "AUTO"


def render_to_exr(scene, path):
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.filepath = path
    t = time.monotonic()
    bpy.ops.render.render(write_still=True)
    return time.monotonic() - t, load_exr(path)


def render_stopped(scene, path, passes):
    """render_to_exr with Esc pressed once `passes` passes are done."""
    from rayfile_blender import engine

    original = engine.RayfileRenderEngine.stop_requested
    engine.RayfileRenderEngine.stop_requested = lambda self: engine.last_render.get("passes", 0) >= passes
    try:
        return render_to_exr(scene, path)
    finally:
        engine.RayfileRenderEngine.stop_requested = original


def load_exr(path):
    """RGB floats of an image file, rows bottom to top."""
    img = bpy.data.images.load(path)
    px = list(img.pixels)
    bpy.data.images.remove(img)
    return [v for i, v in enumerate(px) if i % 4 != 3]


def ours(args, ray, out, samples=None, seed=0, depth=BOUNCES + 1, options=()):
    """Render with the rayfile command, given ``options`` besides; (wall seconds of
    the whole command, as Cycles' time holds its scene sync and hierarchy too; RGB rows
    bottom to top)."""
    from rayfile_blender.scenefile import read_pfm

    cmd = [args.rayfile, "render", ray, "-o", out, "--quiet", "--max-depth", str(depth), "--seed", str(seed)]
    if samples is not None:
        cmd += ["--samples", str(samples)]
    cmd += list(options)
    t = time.monotonic()
    subprocess.run(cmd, check=True)
    return time.monotonic() - t, read_pfm(out)[2]


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def mean(values):
    return sum(values) / len(values)


def rel_mse(x, ref):
    """The project's relative MSE: mean of (x - ref)^2 / (ref^2 + 0.01)."""
    return sum((a - b) ** 2 / (b * b + 0.01) for a, b in zip(x, ref)) / len(ref)


def export(scene, path):
    scene.rayfile.samples = SAMPLES
    os.makedirs(os.path.dirname(path), exist_ok=True)
    from rayfile_blender import export as exporter

    return exporter.export(bpy.context.evaluated_depsgraph_get(), path)


def compare(args, name, scene, efficiency=True, options=()):
    """Export ``scene``, render it with both renderers (ours given ``options``), hold
    ours to Cycles: the mean within 2% of the reference's and, with ``efficiency``, our
    relMSE at most twice Cycles' at equal samples. Returns the scene file and the two
    images."""
    ray = os.path.join(args.work, name, f"{name}.ray")
    result = export(scene, ray)
    check(not result.warnings, f"{name}: exported without warnings {result.warnings}")
    t_ours, img = ours(args, ray, os.path.join(args.work, name, "ours.pfm"), seed=1, options=options)
    cycles(scene, SAMPLES, seed=1)
    t_cyc, cyc = render_to_exr(scene, os.path.join(args.work, name, "cycles.exr"))
    cycles(scene, REFERENCE_SAMPLES, seed=2)
    _, ref = render_to_exr(scene, os.path.join(args.work, name, "cycles-ref.exr"))
    m_ref = mean(ref)
    e_ours, e_cyc = rel_mse(img, ref), rel_mse(cyc, ref)
    d_ours, d_cyc = mean(img) / m_ref - 1.0, mean(cyc) / m_ref - 1.0
    rows.append((name, m_ref, d_ours, d_cyc, e_ours, e_cyc, t_ours, t_cyc))
    check(abs(d_ours) <= 0.02, f"{name}: our mean within 2% of Cycles' reference ({d_ours:+.2%})")
    if efficiency:
        check(e_ours <= 2.0 * e_cyc, f"{name}: our relMSE {e_ours:.4g} at most twice Cycles' {e_cyc:.4g}")
    return ray, img, ref


def test_room(args):
    width, height = (int(v) for v in args.room_size.split("x"))
    compare(args, "room", scenes.room(width, height))


def test_many_lights(args):
    """A room of 24 small point lights of many powers, which Cycles samples by its
    light tree (on by default since 3.5) and the renderer by its own choice
    (`auto`)."""
    width, height = (int(v) for v in args.room_size.split("x"))
    compare(args, "many-lights", scenes.many_lights(width, height))


def test_doorway(args):
    """Two rooms joined by a doorway, lit by a point light in the side room that
    nothing the camera sees is lit by directly (scenes.doorway): their light comes off
    the side room's walls, through the doorway. Its light after one bounce is spread
    more evenly than in the project's rooms of the kind, but guiding still pays there
    (docs/performance.md), and `--guiding auto` guides it (checked). Held to Cycles
    as the other scenes are, guided; with --guiding-figures RUNS, also the figures
    of docs/performance.md."""
    width, height = (int(v) for v in args.room_size.split("x"))
    scene = scenes.doorway(width, height)
    stats = os.path.join(args.work, "doorway", "stats.json")
    ray, _, ref = compare(args, "doorway", scene, options=["--guiding", "auto", "--stats", stats])
    with open(stats) as f:
        chosen = json.load(f)["settings"]["guiding"]
    check(chosen == "on", f"doorway: --guiding auto guides this room ({chosen})")
    if args.guiding_figures > 0:
        guiding_figures(args, scene, ray, ref, args.guiding_figures)


def guiding_figures(args, scene, ray, ref, runs):
    """Cycles without and with path guiding and ours with each --guiding, at equal
    samples, against one unguided reference: the median of ``runs`` wall times (the
    renderers in turn within each run), the relMSE (the same every run, as the seeds
    are) and the efficiency 1 / (relMSE x seconds) over unguided Cycles'."""
    global GUIDING

    work = os.path.join(args.work, "doorway")
    kept = GUIDING

    def run_cycles(guided):
        global GUIDING
        GUIDING = guided
        cycles(scene, SAMPLES, seed=1)
        return render_to_exr(scene, os.path.join(work, f"cycles-guided-{guided}.exr"))

    renders = {
        "Cycles, CPU": lambda: run_cycles(False),
        "Cycles, CPU, path guiding": lambda: run_cycles(True),
    }
    for mode in ("off", "on", "auto"):
        out = os.path.join(work, f"ours-{mode}.pfm")
        renders[f"rayfile regular, --guiding {mode}"] = lambda out=out, mode=mode: ours(
            args, ray, out, seed=1, options=["--guiding", mode]
        )
    times = {name: [] for name in renders}
    errors = {}
    try:
        for _ in range(runs):
            for name, render in renders.items():
                t, img = render()
                times[name].append(t)
                errors[name] = rel_mse(img, ref)
    finally:
        GUIDING = kept
    print(f"\ndoorway, {scene.render.resolution_x} x {scene.render.resolution_y}, {SAMPLES} spp, {BOUNCES} bounces,")
    print(f"against Cycles' {REFERENCE_SAMPLES} spp; median of {runs} runs")
    print("renderer | seconds | relMSE | efficiency ratio to Cycles | seconds of each run")
    base = None
    for name in renders:
        t = sorted(times[name])[len(times[name]) // 2]
        efficiency = 1.0 / (errors[name] * t)
        base = base or efficiency
        each = ", ".join(f"{v:.3f}" for v in times[name])
        print(f"{name} | {t:.3f} | {errors[name]:.4g} | {efficiency / base:.2f} | {each}")


def test_plane(args):
    path = os.path.join(args.work, "waves-source.png")
    compare(args, "plane", scenes.textured_plane(path))


def test_emitters(args):
    """Emissive meshes: Cycles lights both sides of a face; the export's back copy of
    an open surface does so too (docs/blender.md, "Emission"). The pixels that see the
    panel's back, and the image, agree with Cycles within 2%; without the back copy
    those pixels would be black. Our error per sample is at most twice Cycles': the
    light tree (which `auto` takes here, as power would send half the panel's samples
    to the copy facing away) chooses the side that faces the point lit."""
    scene = scenes.emitters()
    ray, img, ref = compare(args, "emitters", scene)
    backs = [line for line in read(ray).splitlines() if line.startswith("#meshlight") and "-back.ply" in line]
    check(len(backs) == 1 and "panel" in backs[0], f"emitters: only the open panel has a back copy {backs}")
    panel = bpy.data.objects["panel"]
    w, h = scene.render.resolution_x, scene.render.resolution_y
    corners = [world_to_camera_view(scene, scene.camera, panel.matrix_world @ v.co) for v in panel.data.vertices]
    # Pixels wholly inside the panel's image, one pixel in from its edges.
    x0, x1 = int(min(c.x for c in corners) * w) + 2, int(max(c.x for c in corners) * w) - 2
    y0, y1 = int(min(c.y for c in corners) * h) + 2, int(max(c.y for c in corners) * h) - 2
    inside = [3 * (y * w + x) + k for y in range(y0, y1 + 1) for x in range(x0, x1 + 1) for k in range(3)]
    d = sum(img[i] for i in inside) / sum(ref[i] for i in inside) - 1.0
    check(len(inside) >= 30 and abs(d) <= 0.02, f"emitters: the panel's back, {len(inside) // 3} pixels, {d:+.2%}")


def test_unsupported(args):
    """Every unsupported thing warns, naming its object, and the scene still exports
    and renders."""
    scene = scenes.unsupported()
    ray = os.path.join(args.work, "unsupported", "unsupported.ray")
    warnings = export(scene, ray).warnings
    expected = [
        ("the spot", "spot cone"),
        ("tiny point", "radius 0"),
        ("narrow area", "spread"),
        ("black", "world light"),
        ("smoke", "volume"),
        ("blob", "Mix Shader"),
        ("blob", "Noise Texture"),
        ("blob", "Subsurface"),
        ("label", "Toon"),
        ("label", "shadow rays"),
        ("camera", "lens shift"),
        ("camera", "6-bladed"),
    ]
    if bpy.app.version >= (4, 0, 0):
        expected.append(("the spot", "light and shadow linking"))
    for obj, what in expected:
        hit = [w for w in warnings if f"'{obj}'" in w and what in w]
        check(len(hit) == 1, f"unsupported: one warning names '{obj}' and says '{what}'")
    check(len(warnings) == len(expected), f"unsupported: {len(warnings)} warnings, {len(expected)} expected")
    text = read(ray)
    check(text.count("#depthoffield") == 1, "unsupported: depth of field kept")
    labels = [l for l in text.splitlines() if l.startswith("#mesh") and "label" in l]
    check(len(labels) == 1, f"unsupported: the text object exported once {labels}")
    proc = subprocess.run([args.rayfile, "check", ray], capture_output=True, text=True)
    check(proc.returncode == 0, f"unsupported: rayfile check accepts the export {proc.stderr[-300:]}")
    proc = subprocess.run(
        [
            args.rayfile,
            "render",
            ray,
            "-o",
            os.path.join(args.work, "unsupported", "u.png"),
            "--samples",
            "2",
            "--quiet",
        ],
        capture_output=True,
        text=True,
    )
    check(proc.returncode == 0, "unsupported: the export renders")


def camera_rays(text):
    """The #camera and #resolution of an exported scene."""
    words = text.split()
    cam = [float(x) for x in words[words.index("#camera") + 1 : words.index("#camera") + 11]]
    i = words.index("#resolution")
    return cam, int(words[i + 1]), int(words[i + 2])


def project(cam, width, height, point):
    """Where the format's pinhole camera (docs/format.md) sees ``point``, as Blender's
    normalized view coordinates: (0, 0) bottom left, (1, 1) top right."""
    eye, towards, up, ha = Vector(cam[0:3]), Vector(cam[3:6]).normalized(), Vector(cam[6:9]), cam[9]
    right = towards.cross(up).normalized()
    true_up = right.cross(towards)
    d = Vector(point) - eye
    z = d.dot(towards)
    tan_v = math.tan(ha)
    tan_h = tan_v * width / height
    return (0.5 + d.dot(right) / z / tan_h / 2.0, 0.5 + d.dot(true_up) / z / tan_v / 2.0)


def test_camera(args):
    """The exported camera sees every point where Blender's camera does, for each
    sensor fit, landscape and portrait."""
    points = [(0.3, 0.5, 0.2), (-0.6, 0.2, 1.1), (0.1, -0.4, 0.8)]
    for fit in ("AUTO", "HORIZONTAL", "VERTICAL"):
        for width, height in ((96, 54), (40, 90)):
            scene = scenes.empty_scene()
            cam = scenes.camera((0.4, -3.0, 1.2), (0, 0, 0.5), lens=40.0, fit=fit)
            cam.data.sensor_height = 20.0
            scene.render.resolution_x, scene.render.resolution_y = width, height
            ray = os.path.join(args.work, "camera", "camera.ray")
            export(scene, ray)
            c, w, h = camera_rays(read(ray))
            worst = 0.0
            for p in points:
                want = world_to_camera_view(scene, cam, Vector(p))
                got = project(c, w, h, p)
                worst = max(worst, abs(got[0] - want.x), abs(got[1] - want.y))
            check(worst < 1e-5, f"camera {fit} {width}x{height}: projections agree ({worst:.2g})")
    # Depth of field: focused on an object, at its distance along the view; the
    # aperture's diameter fl / aper is Cycles' focal length / f-stop.
    target = bpy.data.objects.new("target", None)
    target.location = (1.0, 1.0, 0.0)
    scene.collection.objects.link(target)
    cam.data.dof.use_dof = True
    cam.data.dof.focus_object = target
    cam.data.dof.aperture_fstop = 2.0
    export(scene, ray)
    words = read(ray).split()
    i = words.index("#depthoffield")
    fl, aper = float(words[i + 1]), float(words[i + 2])
    view = cam.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))
    distance = (target.location - cam.location).dot(view.normalized())
    check(abs(fl - distance) < 1e-6, f"camera: focus distance {fl} along the view, want {distance}")
    check(abs(fl / aper - 0.040 / 2.0) < 1e-9, f"camera: aperture diameter {fl / aper}, want 0.02")


def test_lights(args):
    """Area lights' radiance is P / (4 A) over their true area (kept by the polygon
    of a disk); point lights' P / (4 pi^2 r^2)."""
    scene = scenes.empty_scene()
    scenes.camera((0, -3, 1), (0, 0, 0))
    rect = scenes.light("rect", "AREA", (0, 0, 2), shape="RECTANGLE", size=0.5, size_y=0.2, energy=30.0)
    rect.scale = (2.0, 1.5, 1.0)
    scenes.light("disk", "AREA", (1, 0, 2), shape="DISK", size=0.4, energy=10.0, color=(1.0, 0.5, 0.25))
    scenes.light("bulb", "POINT", (0, 1, 1), energy=100.0, shadow_soft_size=0.25)
    ray = os.path.join(args.work, "lights", "lights.ray")
    export(scene, ray)
    text = read(ray)
    words = text.split()
    emissions = []
    for i, w in enumerate(words):
        if w == "#material":
            j = i + 1
            while words[j].startswith("//") or not _number(words[j]):
                j += 1
            emissions.append(float(words[j + 7]))
    verts = [[float(x) for x in words[i + 1 : i + 4]] for i, w in enumerate(words) if w == "#vertex"]
    areas = []
    for i, w in enumerate(words):
        if w == "#shape_trianglelight":
            m, a, b, c = (int(x) for x in words[i + 1 : i + 5])
            u = Vector(verts[b]) - Vector(verts[a])
            v = Vector(verts[c]) - Vector(verts[a])
            n = u.cross(v)
            areas.append((m, n.length / 2.0, n.normalized().z))
    rect_area = 0.5 * 2.0 * 0.2 * 1.5
    disk_area = math.pi / 4.0 * 0.4 * 0.4
    got = {m: sum(a for mm, a, _ in areas if mm == m) for m in {m for m, _, _ in areas}}
    check(abs(got[0] - rect_area) < 1e-6 and abs(got[1] - disk_area) < 1e-6, f"lights: triangle areas {got}")
    check(all(abs(z + 1.0) < 1e-6 for _, _, z in areas), "lights: area lights face their local -Z")
    # Radiance per watt and square metre: Blender 3's P / (4 A), Blender 4's P / (pi A);
    # test_light_units holds both to Cycles.
    per_watt = 0.25 if bpy.app.version < (4, 0, 0) else 1.0 / math.pi
    want = 30.0 * per_watt / rect_area
    check(abs(emissions[0] - want) < 1e-6 * want, f"lights: rectangle radiance {emissions[0]}, want {want}")
    want = 10.0 * per_watt / disk_area
    check(abs(emissions[1] - want) < 1e-6 * want, f"lights: disk radiance {emissions[1]}, want {want}")
    want = 100.0 / (4 * math.pi**2 * 0.25**2)
    check(abs(emissions[2] - want) < 1e-6 * want, f"lights: point radiance {emissions[2]}, want {want}")
    sphere = [l.split() for l in text.splitlines() if l.startswith("#shape_spherelight")]
    check(
        sphere == [["#shape_spherelight", "2", "0", "1.0", "1.0", "0.25"]], f"lights: point light as a sphere {sphere}"
    )


def test_light_units(args):
    """Each kind of light lights a floor as Cycles' light of the same settings does:
    the direct light (0 bounces, our depth 1) on the floor beneath it, seen by a
    camera under the light, within 2% of Cycles' mean. The cases are the units of
    docs/blender.md: every area shape, scale, point lights, and Blender 4's Normalize
    off and sphere lights without soft falloff."""
    cases = {
        "square": dict(kind="AREA", shape="SQUARE", size=0.5),
        "rectangle": dict(kind="AREA", shape="RECTANGLE", size=0.5, size_y=0.2, scale=(2.0, 1.5, 1.0)),
        "disk": dict(kind="AREA", shape="DISK", size=0.6),
        "ellipse": dict(kind="AREA", shape="ELLIPSE", size=0.6, size_y=0.3),
        "near square": dict(kind="AREA", shape="SQUARE", size=2.0, z=0.5),
        "point": dict(kind="POINT", shadow_soft_size=0.1),
        "sun": dict(kind="SUN", angle=math.radians(2.0)),
        "tilted sun": dict(kind="SUN", angle=math.radians(0.526), rotation=(0.6, 0.0, 0.3)),
    }
    if "normalize" in bpy.types.AreaLight.bl_rna.properties:  # Blender 4.5 on
        cases["square, not normalized"] = dict(kind="AREA", shape="SQUARE", size=0.5, normalize=False)
        cases["disk, not normalized"] = dict(kind="AREA", shape="DISK", size=1.2, normalize=False)
        cases["point, not normalized"] = dict(kind="POINT", shadow_soft_size=0.1, normalize=False)
    if bpy.app.version >= (4, 0, 0):
        # A sphere without the soft falloff is the format's sphere light, near too.
        cases["near sphere"] = dict(kind="POINT", shadow_soft_size=0.5, z=0.9, use_soft_falloff=False)
    work = os.path.join(args.work, "light-units")
    for name, props in cases.items():
        props = dict(props)
        kind, z, scale = props.pop("kind"), props.pop("z", 1.5), props.pop("scale", (1.0, 1.0, 1.0))
        rotation = props.pop("rotation", (0.0, 0.0, 0.0))
        scene = scenes.empty_scene()
        floor = [(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)]
        scenes.add_object("floor", scenes.quad("floor", floor), scenes.diffuse("grey", (0.5, 0.5, 0.5)))
        # Below the light, looking down: the light stays out of view.
        scenes.camera((0.2, 0.1, 0.3), (0.2, 0.1, 0.0), lens=12.0)
        scene.render.resolution_x, scene.render.resolution_y = 32, 24
        energy = 2.0 if kind == "SUN" else 50.0  # W/m^2 for a sun, W for the others
        scenes.light("lamp", kind, (0.0, 0.0, z), rotation, energy=energy, **props).scale = scale
        slug = name.replace(" ", "-").replace(",", "")
        ray = os.path.join(work, f"{slug}.ray")
        warnings = export(scene, ray).warnings
        _, img = ours(args, ray, os.path.join(work, f"{slug}.pfm"), samples=256, depth=1)
        cycles(scene, 256, seed=1, bounces=0)
        _, cyc = render_to_exr(scene, os.path.join(work, f"{slug}.exr"))
        d = mean(img) / mean(cyc) - 1.0
        check(not warnings and abs(d) <= 0.02, f"light units: {name}: our mean {d:+.2%} from Cycles' {warnings}")


def _number(w):
    try:
        float(w)
        return True
    except ValueError:
        return False


def test_mesh(args):
    """The monkey's PLY holds every triangle of the subdivided mesh, smooth normals
    and UVs, in world space."""
    scene = scenes.room(24, 18)
    ray = os.path.join(args.work, "mesh", "mesh.ray")
    export(scene, ray)
    monkey = bpy.data.objects["monkey"].evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = monkey.to_mesh()
    me.calc_loop_triangles()
    count = len(me.loop_triangles)
    world = [monkey.matrix_world @ v.co for v in me.vertices]
    monkey.to_mesh_clear()
    proc = subprocess.run([args.rayfile, "check", ray], capture_output=True, text=True)
    line = [l for l in proc.stdout.splitlines() if "monkey" in l][0]
    check(f"{count} triangles" in line, f"mesh: {count} triangles in `{line.strip()}`")
    want = [[f(v[k] for v in world) for k in range(3)] for f in (min, max)]
    got = [[float(x) for x in part.split(")")[0].split(",")] for part in line.split("(")[1:3]]
    worst = max(abs(g - w) for gs, ws in zip(got, want) for g, w in zip(gs, ws))
    check(worst < 1e-5, f"mesh: world-space bounds {got}, Blender's {want}")
    with open(os.path.join(args.work, "mesh", "mesh-monkey-orange.ply"), "rb") as f:
        header = f.read(400).split(b"end_header")[0].decode()
    check("property float nx" in header and "property float u" in header, "mesh: normals and uvs in the PLY")

    # Without numpy (Debian's Blender has none) the export loops in Python over the
    # same arrays: the files hold the same triangles, within a float's rounding.
    from rayfile_blender import export as exporter

    numpy_module = exporter.np
    if numpy_module is not None:
        started = time.monotonic()
        export(scene, ray)
        t_numpy = time.monotonic() - started
        exporter.np = None
        try:
            started = time.monotonic()
            export(scene, os.path.join(args.work, "mesh-python", "mesh.ray"))
            t_python = time.monotonic() - started
        finally:
            exporter.np = numpy_module
        print(f"mesh: the room exported in {t_numpy:.2f} s with numpy, {t_python:.2f} s without")
        a = read_ply(os.path.join(args.work, "mesh", "mesh-monkey-orange.ply"))
        b = read_ply(os.path.join(args.work, "mesh-python", "mesh-monkey-orange.ply"))
        same = a[2] == b[2] and all(
            abs(x - y) <= 1e-5 for part in (0, 1, 3) for u, v in zip(a[part], b[part]) for x, y in zip(u, v)
        )
        check(same and len(a[0]) == len(b[0]), f"mesh: numpy and Python exports agree ({len(a[2])} triangles)")
        names = sorted(os.listdir(os.path.join(args.work, "mesh")))
        check(names == sorted(os.listdir(os.path.join(args.work, "mesh-python"))), f"mesh: the same files {names}")
    else:
        print("skip mesh numpy: this Blender's Python has no numpy")

    # Smooth shading with sharp edges by angle (Blender 3's auto smooth, Blender 4.1's
    # sharp edges from an angle): a smooth cube's 90-degree edges are sharp, so each
    # face keeps its own normal; without them the corners' normals are averaged.
    for sharp in (False, True):
        scene = scenes.empty_scene()
        scenes.camera((0, -3, 1), (0, 0, 0))
        me = scenes.primitive(bpy.ops.mesh.primitive_cube_add, size=1.0)
        me.uv_layers.remove(me.uv_layers[0])  # its seams would split the corners too
        for poly in me.polygons:
            poly.use_smooth = True
        if sharp and bpy.app.version < (4, 1, 0):
            me.use_auto_smooth = True
            me.auto_smooth_angle = math.radians(30.0)
        elif sharp:
            me.set_sharp_from_angle(angle=math.radians(30.0))
        scenes.add_object("cube", me)
        ray = os.path.join(args.work, "smooth", "smooth.ray")
        export(scene, ray)
        pos, nor, faces, _ = read_ply(os.path.join(args.work, "smooth", "smooth-cube-default.ply"))
        axis_aligned = all(max(abs(c) for c in n) > 0.9999 for n in nor)
        ok = (len(pos), axis_aligned) == ((24, True) if sharp else (8, False))
        check(ok and len(faces) == 12, f"mesh: a smooth cube {'with' if sharp else 'without'} sharp edges, {len(pos)} vertices")

    # A mirrored object (negative scale): its faces are turned so that their winding's
    # normal agrees with the (transformed) shading normals, as on any other object.
    scene = scenes.empty_scene()
    scenes.camera((0, -3, 1), (0, 0, 0))
    for name, sx in (("plain", 1.0), ("mirrored", -1.0)):
        obj = scenes.add_object(name, scenes.quad(name, [(0, 0, 0), (1, 0, 0), (1, 1, 0.2), (0, 1, 0.2)]))
        obj.scale = (sx, 1.0, 1.0)
    ray = os.path.join(args.work, "mirror", "mirror.ray")
    export(scene, ray)
    for name in ("plain", "mirrored"):
        pos, nor, faces, _ = read_ply(os.path.join(args.work, "mirror", f"mirror-{name}-default.ply"))
        agree = all(
            (Vector(pos[b]) - Vector(pos[a])).cross(Vector(pos[c]) - Vector(pos[a])).dot(Vector(nor[a])) > 0.0
            for a, b, c in faces
        )
        check(agree and len(faces) == 2, f"mesh: {name} faces wind as their normals point")


def read_ply(path):
    """Positions, normals, faces and uvs of a PLY file written by the export."""
    import struct

    with open(path, "rb") as f:
        data = f.read()
    header, body = data.split(b"end_header\n", 1)
    words = header.decode().split()
    nv = int(words[words.index("vertex") + 1])
    nf = int(words[words.index("face") + 1])
    verts = [struct.unpack_from("<8f", body, 32 * i) for i in range(nv)]
    faces = [struct.unpack_from("<B3i", body, 32 * nv + 13 * i)[1:] for i in range(nf)]
    return [v[0:3] for v in verts], [v[3:6] for v in verts], faces, [v[6:8] for v in verts]


def test_bounces(args):
    """Cycles' Max Bounces B is our --max-depth B + 1 (units.max_depth): with one
    bounce the room's means agree, and one depth more or less is far off."""
    from rayfile_blender import units

    scene = scenes.room(48, 36)
    ray = os.path.join(args.work, "bounces", "bounces.ray")
    export(scene, ray)
    cycles(scene, 256, seed=1, bounces=1)
    _, cyc = render_to_exr(scene, os.path.join(args.work, "bounces", "cycles.exr"))
    m = mean(cyc)
    d = units.max_depth(1)
    got = {}
    for depth in (d - 1, d, d + 1):
        _, img = ours(args, ray, os.path.join(args.work, "bounces", f"d{depth}.pfm"), samples=256, depth=depth)
        got[depth] = mean(img) / m - 1.0
    check(abs(got[d]) < 0.01, f"bounces: Cycles' 1 bounce is our depth {d} ({got[d]:+.2%})")
    check(got[d - 1] < -0.1 and got[d + 1] > 0.1, f"bounces: depths {d - 1} and {d + 1} are far off {got}")


def materials_of(text):
    """{name: the 27 numbers} of every #material of an exported scene."""
    out, lines = {}, text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("#material"):
            name = line.split(": ", 1)[1] if ": " in line else str(len(out))
            out[name] = [float(w) for w in " ".join(lines[i + 1 : i + 6]).split()]
    return out


def test_materials(args):
    """Each shader node becomes the material docs/blender.md's table gives."""
    from rayfile_blender import units

    scene = scenes.empty_scene()
    scenes.camera((0, -3, 1), (0, 0, 0))
    tex_path = os.path.join(args.work, "materials-source.png")
    scenes.pattern_png(tex_path, 8)
    textured = scenes.diffuse("textured", (0.5, 0.5, 0.5))
    tree = textured.node_tree
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(tex_path)
    tree.links.new(tex.outputs["Color"], tree.nodes["Diffuse BSDF"].inputs["Color"])
    mats = [
        scenes.diffuse("diffuse", (0.2, 0.4, 0.6)),
        scenes.node_material("glossy", "ShaderNodeBsdfGlossy", Color=(0.9, 0.8, 0.7, 1.0), Roughness=0.5),
        scenes.node_material("glass", "ShaderNodeBsdfGlass", Color=(1.0, 1.0, 0.9, 1.0), Roughness=0.0, IOR=1.33),
        scenes.node_material("emission", "ShaderNodeEmission", Color=(1.0, 0.5, 0.25, 1.0), Strength=3.0),
        scenes.node_material(
            "metal",
            "ShaderNodeBsdfPrincipled",
            **{"Base Color": (0.9, 0.6, 0.2, 1.0), "Metallic": 1.0, "Roughness": 0.3},
        ),
        scenes.node_material("plastic", "ShaderNodeBsdfPrincipled"),
        scenes.node_material(
            "clear", "ShaderNodeBsdfPrincipled", **{"Transmission": 1.0, "Roughness": 0.0, "IOR": 1.45}
        ),
        scenes.node_material(
            "frosted", "ShaderNodeBsdfPrincipled", **{"Transmission": 1.0, "Roughness": 0.5, "IOR": 1.5}
        ),
        scenes.node_material("shiny", "ShaderNodeBsdfPrincipled", **{"Specular": 0.8, "IOR": 1.33}),
        scenes.node_material("tinted", "ShaderNodeBsdfPrincipled", **{"Base Color": (0.8, 0.2, 0.1, 1.0)}),
        textured,
    ]
    # v1's Specular Tint is a number, v2's a colour.
    tint_socket = scenes.socket(bpy.data.materials["tinted"].node_tree.nodes["Principled BSDF"], "Specular Tint")
    tint_socket.default_value = 0.5 if tint_socket.type == "VALUE" else (1.0, 0.5, 0.25, 1.0)
    for i, mat in enumerate(mats):
        scenes.add_object(
            mat.name, scenes.quad(mat.name, [(i, 0, 0), (i + 0.5, 0, 0), (i + 0.5, 0.5, 0), (i, 0.5, 0)]), mat
        )
    ray = os.path.join(args.work, "materials", "materials.ray")
    export(scene, ray)
    got = materials_of(read(ray))
    inf = math.inf
    # Principled v1 (Blender 3): f0 = 0.08 x Specular, IOR 1.45 by default, transmission
    # by its own roughness. v2 (Blender 4): f0 from the IOR, 1.5 by default, times
    # 2 x Specular IOR Level; transmission by the Roughness.
    if bpy.app.version < (4, 0, 0):
        ior, f0, shiny_f0, frosted_n = 1.45, 0.08 * 0.5, 0.08 * 0.8, inf
    else:
        ior, f0, shiny_f0, frosted_n = 1.5, 0.04 * 2 * 0.5, (0.33 / 2.33) ** 2 * 2 * 0.8, 30.0
    if bpy.app.version < (4, 0, 0):
        lum = 0.2126 * 0.8 + 0.7152 * 0.2 + 0.0722 * 0.1
        tint = [f0 * (0.5 + 0.5 * c / lum) for c in (0.8, 0.2, 0.1)]
    else:
        tint = [f0 * c for c in (1.0, 0.5, 0.25)]
    tinted = [0.8 * (1 - f0), 0.2 * (1 - f0), 0.1 * (1 - f0)] + tint + [30]
    # sd(3) ss(3) sn, e(3), id(3) is(3) in, rd(3) rs(3) rn, kt ir texid
    want = {
        "diffuse": [0.2, 0.4, 0.6, 0, 0, 0, 0, 0, 0, 0, 0.2, 0.4, 0.6, 0, 0, 0, 0] + [0] * 7 + [0, 1, -1],
        "glossy": [0, 0, 0, 0.9, 0.8, 0.7, 30, 0, 0, 0, 0, 0, 0, 0.9, 0.8, 0.7, 30] + [0] * 7 + [0, 1, -1],
        "glass": [0] * 17 + [0, 0, 0, 1, 1, 0.9, inf, 1, 1.33, -1],
        "emission": [0] * 7 + [3, 1.5, 0.75] + [0] * 14 + [0, 1, -1],
        "metal": [0, 0, 0, 0.9, 0.6, 0.2, units.phong_exponent(0.3), 0, 0, 0]
        + [0, 0, 0, 0.9, 0.6, 0.2, units.phong_exponent(0.3)]
        + [0] * 7
        + [0, ior, -1],
        "plastic": [0.8 * (1 - f0)] * 3
        + [f0] * 3
        + [30, 0, 0, 0]
        + [0.8 * (1 - f0)] * 3
        + [f0] * 3
        + [30]
        + [0] * 7
        + [0, ior, -1],
        "clear": [0] * 17 + [0, 0, 0, 0.8, 0.8, 0.8, inf, 1, 1.45, -1],
        "frosted": [0] * 17 + [0, 0, 0, 0.8, 0.8, 0.8, frosted_n, 1, 1.5, -1],
        "shiny": [0.8 * (1 - shiny_f0)] * 3
        + [shiny_f0] * 3
        + [30, 0, 0, 0]
        + [0.8 * (1 - shiny_f0)] * 3
        + [shiny_f0] * 3
        + [30]
        + [0] * 7
        + [0, 1.33, -1],
        "tinted": tinted + [0, 0, 0] + tinted + [0] * 7 + [0, ior, -1],
        "textured": [1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0] + [0] * 7 + [0, 1, 0],
    }
    for name, numbers in want.items():
        g = got.get(name)
        ok = (
            g is not None
            and len(g) == 27
            and all((a == b) if math.isinf(b) else abs(a - b) <= 1e-6 * max(1.0, abs(b)) for a, b in zip(g, numbers))
        )
        check(ok, f"materials: {name}" + ("" if ok else f" is {g}, want {numbers}"))
    copied = os.path.join(args.work, "materials", "materials-materials-source.png")
    check(
        "#texture materials-materials-source.png" in read(ray) and os.path.exists(copied),
        "materials: the texture copied beside the scene",
    )


def test_instances(args):
    """Instances are expanded: a collection instanced twice gives a mesh per copy,
    each where its instance puts it."""
    scene = scenes.empty_scene()
    scenes.camera((0, -5, 1), (0, 0, 0))
    coll = bpy.data.collections.new("parts")
    cube = bpy.data.objects.new("part", scenes.primitive(bpy.ops.mesh.primitive_cube_add, size=0.5))
    coll.objects.link(cube)
    for i, x in enumerate((-1.0, 2.0)):
        empty = bpy.data.objects.new(f"copy{i}", None)
        empty.instance_type = "COLLECTION"
        empty.instance_collection = coll
        empty.location = (x, 0.0, 0.0)
        scene.collection.objects.link(empty)
    ray = os.path.join(args.work, "instances", "instances.ray")
    export(scene, ray)
    proc = subprocess.run([args.rayfile, "check", ray], capture_output=True, text=True)
    lows = sorted(
        float(l.split("(")[1].split(",")[0])
        for l in proc.stdout.splitlines()
        if l.strip().startswith("mesh ") and "part" in l
    )
    check(lows == [-1.25, 1.75], f"instances: two copies at x = -1.25 and 1.75, got {lows}")


def test_default_scene(args):
    """Blender's default scene (cube, point light, camera, grey world) exports without
    a warning, its world the enclosing emitter, and renders: with the command, and
    with F12 through the engine, by the command and by the module."""
    from rayfile_blender import engine

    bpy.ops.wm.read_homefile(use_factory_startup=True)
    scene = bpy.context.scene
    ray = os.path.join(args.work, "default", "default.ray")
    result = export(scene, ray)
    check(not result.warnings, f"default scene: exported without warnings {result.warnings}")
    world = [l for l in read(ray).splitlines() if l.startswith("#material") and "world" in l]
    check(len(world) == 1, f"default scene: the world is an emitter {world}")
    proc = subprocess.run(
        [args.rayfile, "render", ray, "-o", ray[:-4] + ".png", "--samples", "1", "--resolution", "96x54", "--quiet"],
        capture_output=True,
        text=True,
    )
    check(proc.returncode == 0, f"default scene: renders {proc.stderr[-300:]}")
    bpy.context.preferences.addons["rayfile_blender"].preferences.rayfile_command = os.path.abspath(args.rayfile)
    scene.render.engine = "RAYFILE"
    scene.render.resolution_percentage = 5
    scene.rayfile.samples = 4
    for use_module in (False, True):
        if use_module and engine.find_module() is None:
            continue
        scene.rayfile.use_module = use_module
        _, img = render_to_exr(scene, os.path.join(args.work, "default", f"f12-{use_module}.exr"))
        log = dict(engine.last_render)
        check(
            log["error"] is None and log["way"] == ("module" if use_module else "command") and mean(img) > 0.0,
            f"default scene: F12 renders through the {log['way']} (mean {mean(img):.4g})",
        )


def test_world(args):
    """A world of one colour lights a scene as Cycles' does: the enclosing emitter."""
    scene = scenes.world_lit()
    compare(args, "world", scene)
    # Cycles' transparent film hides the world from the camera; the format cannot.
    scene.render.film_transparent = True
    warnings = export(scene, os.path.join(args.work, "world", "transparent.ray")).warnings
    check(len(warnings) == 1 and "transparent film" in warnings[0], f"world: a transparent film warns {warnings}")


def test_engine(args):
    """F12's path: the render engine renders through the command, shows its passes,
    gives the command's very image, and Esc keeps what it has."""
    from rayfile_blender import engine

    # The panels a user sets the scene with show for the engine in every version.
    wanted = ["RENDER_PT_format", "DATA_PT_camera", "DATA_PT_lens", "DATA_PT_light"]
    wanted += ["EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface", "EEVEE_WORLD_PT_surface"]
    panels = {panel.__name__: panel for panel in bpy.types.Panel.__subclasses__()}
    missing = [n for n in wanted if "RAYFILE" not in getattr(panels.get(n), "COMPAT_ENGINES", ())]
    check(not missing, f"engine: Blender's panels show for it (missing: {missing})")

    scene = scenes.room(48, 36)
    p = scene.rayfile
    p.samples, p.max_depth, p.seed, p.use_module = 16, BOUNCES + 1, 3, False
    prefs = bpy.context.preferences.addons["rayfile_blender"].preferences
    prefs.rayfile_command = os.path.abspath(args.rayfile)
    scene.render.engine = "RAYFILE"
    work = os.path.join(args.work, "engine")
    t, img = render_to_exr(scene, os.path.join(work, "engine.exr"))
    log = dict(engine.last_render)
    check(log["way"] == "command" and log["error"] is None, f"engine: rendered through the command {log}")
    check(
        log["frames"] == log["passes_done"] >= 3 and log["passes"] >= 1,
        f"engine: every pass received ({log['frames']} of {log['passes_done']}), {log['passes']} shown",
    )
    ray = os.path.join(work, "same.ray")
    export(scene, ray)
    _, cli = ours(args, ray, os.path.join(work, "same.pfm"), samples=16, seed=3)
    # Blender's image files round trip within a float's rounding, not bit for bit.
    worst = max(abs(a - b) / max(abs(b), 1e-3) for a, b in zip(img, cli))
    check(
        len(img) == len(cli) and worst < 1e-6, f"engine: the command's image (largest relative difference {worst:.2g})"
    )
    rows.append(("engine (command)", mean(cli), 0.0, None, None, None, t, None))

    # Esc after the first pass: the render stops and keeps that pass.
    p.samples = 4096
    t_stop, stopped = render_stopped(scene, os.path.join(work, "stopped.exr"), 1)
    log = dict(engine.last_render)
    check(
        log["stopped"] and log["stop_reason"] == "interrupted" and t_stop < 10.0,
        f"engine: Esc stopped a 4096-spp render after {t_stop:.1f} s, {log['passes_done']} passes",
    )
    d = mean(stopped) / mean(cli) - 1.0
    check(abs(d) < 0.05 and max(stopped) > 0.0, f"engine: the stopped render kept its image (mean {d:+.1%})")

    # The time limit: a 4096-spp render stops after about a second, its image kept.
    p.samples, p.time_limit = 4096, 1.0
    t_lim, limited = render_to_exr(scene, os.path.join(work, "limited.exr"))
    log = dict(engine.last_render)
    d = mean(limited) / mean(cli) - 1.0
    check(
        log["stop_reason"] == "time limit" and t_lim < 5.0 and abs(d) < 0.05,
        f"engine: a 1 s time limit stopped the render after {t_lim:.1f} s (mean {d:+.1%})",
    )
    p.time_limit = 0.0

    # Denoising, where Open Image Denoise is found (.ci/run requires it).
    if os.environ.get("RAYFILE_OIDN"):
        p.samples, p.denoise = 16, True
        _, denoised = render_to_exr(scene, os.path.join(work, "denoised.exr"))
        p.denoise = False
        _, cli256 = ours(args, ray, os.path.join(work, "same256.pfm"), samples=256, seed=5)
        e_noisy, e_denoised = rel_mse(cli, cli256), rel_mse(denoised, cli256)
        check(
            engine.last_render["error"] is None and e_denoised < 0.5 * e_noisy,
            f"engine: denoised 16 spp relMSE {e_denoised:.4g} against 256 spp, noisy {e_noisy:.4g}",
        )
    elif os.environ.get("RAYFILE_TEST_OIDN") == "require":
        check(False, "engine: Open Image Denoise found (RAYFILE_OIDN)")
    else:
        print("skip engine denoise: no RAYFILE_OIDN")

    if engine.find_module() is None:
        if args.require_module:
            check(False, "engine: the rayfile module is importable (--site)")
        else:
            print("skip engine module: the rayfile module is not importable (give --site)")
        return
    p.samples, p.use_module = 64, True
    t_mod, img = render_to_exr(scene, os.path.join(work, "module.exr"))
    log = dict(engine.last_render)
    check(log["way"] == "module" and log["passes"] >= 3, f"engine: rendered through the module {log}")
    _, cli64 = ours(args, ray, os.path.join(work, "same64.pfm"), samples=64, seed=9)
    d = mean(img) / mean(cli64) - 1.0
    check(abs(d) <= 0.02, f"engine: the module's image mean within 2% of the command's ({d:+.2%})")
    rows.append(("engine (module)", mean(img), d, None, None, None, t_mod, None))
    p.samples = 4096
    t_stop, stopped = render_stopped(scene, os.path.join(work, "module-stopped.exr"), 2)
    log = dict(engine.last_render)
    d = mean(stopped) / mean(cli64) - 1.0
    check(
        log["stopped"] and log["passes"] == 2 and t_stop < 10.0 and abs(d) < 0.05,
        f"engine: Esc stopped the module's render after {t_stop:.1f} s, kept 2 passes (mean {d:+.1%})",
    )


TESTS = {
    "camera": test_camera,
    "lights": test_lights,
    "light-units": test_light_units,
    "mesh": test_mesh,
    "materials": test_materials,
    "instances": test_instances,
    "default": test_default_scene,
    "unsupported": test_unsupported,
    "bounces": test_bounces,
    "engine": test_engine,
    "room": test_room,
    "many-lights": test_many_lights,
    "doorway": test_doorway,
    "plane": test_plane,
    "emitters": test_emitters,
    "world": test_world,
}


def main():
    global GUIDING, SAMPLES, REFERENCE_SAMPLES
    args = parse()
    GUIDING = args.cycles_guiding
    SAMPLES, REFERENCE_SAMPLES = args.samples, args.reference_samples
    args.work = os.path.abspath(args.work)
    os.makedirs(args.work, exist_ok=True)
    if args.site:
        # Last, so that a Blender's own numpy is kept where it has one.
        sys.path.append(os.path.abspath(args.site))
    if args.addon_zip:
        # Installed as a user would, into the user scripts folder (BLENDER_USER_SCRIPTS).
        bpy.ops.preferences.addon_install(filepath=os.path.abspath(args.addon_zip), overwrite=True)
    else:
        sys.path.insert(0, os.path.dirname(HERE))  # the add-on's parent folder
    addon_utils.enable("rayfile_blender", default_set=True)
    import rayfile_blender

    print(f"add-on from {os.path.dirname(rayfile_blender.__file__)}")
    started = time.monotonic()
    for name, test in TESTS.items():
        if args.only and name not in args.only:
            continue
        t = time.monotonic()
        test(args)
        print(f"---- {name}: {time.monotonic() - t:.1f} s", flush=True)
    print(
        "\nscene | reference mean | ours vs ref | Cycles vs ref | relMSE ours | relMSE Cycles | s ours | s Cycles | efficiency ours / Cycles"
    )
    for r in rows:
        eff = None if r[5] is None else (r[5] * r[7]) / (r[4] * r[6])
        print(" | ".join("-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)) for v in (*r, eff)))
    print(f"\n{len(failures)} failures, {time.monotonic() - started:.0f} s")
    sys.exit(1 if failures else 0)


main()
