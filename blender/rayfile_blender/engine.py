"""The "Rayfile" render engine: F12 exports the scene to a temporary folder and
renders it with the ``rayfile`` Python module where Blender's Python can import it,
else with the ``rayfile`` command, showing every pass as it finishes. Esc stops the
render and keeps the passes done.
"""

import itertools
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time

import bpy

from . import export as exporter
from .passes import chunks
from .scenefile import read_pfm
from .tev import Receiver

# What the last render did, for the status line and the tests: the way it rendered
# ("module" or "command"), the passes shown, whether it was stopped, the warnings.
last_render = {}


def find_module():
    """The ``rayfile`` Python module, or None where Blender's Python lacks it."""
    try:
        import rayfile
    except ImportError:
        return None
    return rayfile if hasattr(rayfile, "load") else None


def preferences():
    addon = bpy.context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


def command_path():
    """The ``rayfile`` command the preferences name (default: found on PATH)."""
    prefs = preferences()
    name = prefs.rayfile_command if prefs is not None and prefs.rayfile_command else "rayfile"
    name = bpy.path.abspath(name)
    return shutil.which(name) or name


class RayfileRenderEngine(bpy.types.RenderEngine):
    bl_idname = "RAYFILE"
    bl_label = "Rayfile"
    bl_use_preview = False
    bl_use_postprocess = True
    # Blender's own shader nodes in the shader editor (the export reads them), and
    # EEVEE for the viewport's material preview.
    bl_use_shading_nodes_custom = False
    bl_use_eevee_viewport = True

    def render(self, depsgraph):
        scene = depsgraph.scene
        props = scene.rayfile
        r = scene.render
        width = max(1, r.resolution_x * r.resolution_percentage // 100)
        height = max(1, r.resolution_y * r.resolution_percentage // 100)
        last_render.clear()
        last_render.update(passes=0, stopped=False, way=None, warnings=[], error=None)
        with tempfile.TemporaryDirectory(prefix="rayfile-") as tmp:
            ray = os.path.join(tmp, "scene.ray")
            self.update_stats("", "Rayfile: exporting")
            result = exporter.export(depsgraph, ray, exporter.settings_of(scene))
            last_render["warnings"] = result.warnings
            for w in result.warnings:
                self.report({"WARNING"}, w)
            module = find_module() if props.use_module else None
            self.result = self.begin_result(0, 0, width, height)
            try:
                if module is not None:
                    last_render["way"] = "module"
                    self._render_module(module, ray, props, width, height)
                else:
                    last_render["way"] = "command"
                    self._render_command(ray, tmp, props, width, height)
            except Exception as e:  # a scene the renderer refuses, a module error
                self._fail(f"{type(e).__name__}: {e}")
            finally:
                self.end_result(self.result)

    def _show(self, rows, width, height, bottom_first, final=False):
        """Put an RGB image (flat floats, rows bottom first or top first) into the
        render result, whose rows run bottom first."""
        if not bottom_first:
            stride = width * 3
            rows = list(
                itertools.chain.from_iterable(rows[y * stride : (y + 1) * stride] for y in range(height - 1, -1, -1))
            )
        # zip over slices: the pixels made in C, not one Python step each.
        pixels = list(zip(rows[0::3], rows[1::3], rows[2::3], itertools.repeat(1.0)))
        self.result.layers[0].passes["Combined"].rect = pixels
        if not final:
            self.update_result(self.result)
            last_render["passes"] += 1

    def _render_command(self, ray, tmp, props, width, height):
        exe = command_path()
        out = os.path.join(tmp, "render.pfm")
        receiver = Receiver()
        cmd = [exe, "render", ray, "-o", out, "--quiet", "--seed", str(props.seed)]
        stats = os.path.join(tmp, "stats.json")
        cmd += ["--max-depth", str(props.max_depth), "--display-server", receiver.address(), "--stats", stats]
        cmd += ["--light-sampler", props.light_sampler, "--guiding", props.guiding]
        if props.time_limit > 0.0:
            cmd += ["--time-limit", repr(props.time_limit)]
        if props.denoise:
            cmd.append("--denoise")
        if props.threads > 0:
            cmd += ["--threads", str(props.threads)]
        errors = open(os.path.join(tmp, "stderr.txt"), "w+")
        try:
            proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=errors)
        except OSError as e:
            receiver.close()
            errors.close()
            self._fail(f"cannot run the rayfile command '{exe}' ({e}); name it in the add-on's preferences")
            return
        shown = 0
        try:
            while True:
                done = proc.poll() is not None
                if not done and not last_render["stopped"] and self.stop_requested():
                    # The command writes the image of the passes it finished and ends.
                    proc.send_signal(signal.SIGINT)
                    last_render["stopped"] = True
                latest = receiver.take()
                if latest is not None and latest[0] != shown:
                    shown = latest[0]
                    self._show(latest[1], width, height, bottom_first=False)
                    self.update_stats("", f"Rayfile: pass {shown}")
                if done:
                    break
                time.sleep(0.05)
        finally:
            receiver.close()
        errors.seek(0)
        message = errors.read().strip()
        errors.close()
        latest = receiver.take()
        last_render["frames"] = latest[0] if latest is not None else 0
        if os.path.exists(stats):
            with open(stats) as f:
                figures = json.load(f)
            last_render.update(passes_done=figures["passes_done"], stop_reason=figures["stop_reason"])
            self.update_stats("", f"Rayfile: {figures['samples_per_pixel']} spp, {figures['stop_reason']}")
        if os.path.exists(out):
            w, h, values = read_pfm(out)
            self._show(values, w, h, bottom_first=True, final=True)
            self.update_progress(1.0)
        elif proc.returncode != 0 and not last_render["stopped"]:
            self._fail(f"rayfile render failed: {message or 'exit status ' + str(proc.returncode)}")

    def _render_module(self, rayfile, ray, props, width, height):
        import numpy as np

        scene = rayfile.load(ray)
        started = time.monotonic()
        settings = dict(
            max_depth=props.max_depth,
            threads=props.threads or None,
            light_sampler=props.light_sampler,
            guiding=props.guiding,
        )
        if props.denoise:
            # Denoising is made once, from the whole render: one call, no passes shown.
            limit = props.time_limit if props.time_limit > 0.0 else None
            image = scene.render(seed=props.seed, time_limit=limit, denoise=True, progress=self._progress, **settings)
            self._show(np.ascontiguousarray(image[::-1]).ravel().tolist(), width, height, True, final=True)
            return
        total = np.zeros((height, width, 3))
        weight = np.zeros((height, width, 1))
        plan = chunks(props.samples)
        for i, k in enumerate(plan):
            limit = None
            if props.time_limit > 0.0:
                limit = props.time_limit - (time.monotonic() - started)
                if limit <= 0.0:
                    break
            try:
                # Each pass is an independent render with a seed of its own; their
                # mean, weighted by every pixel's samples, is the image.
                out = scene.render(
                    samples=k, seed=props.seed + i, time_limit=limit, aov=("spp",), progress=self._progress, **settings
                )
            except _Stopped:
                last_render["stopped"] = True
                break
            spp = out["spp"][..., None].astype(np.float64)
            total += out["image"] * spp
            weight += spp
            image = total / np.maximum(weight, 1.0)
            self._show(image[::-1].ravel().tolist(), width, height, bottom_first=True)
            self.update_progress((i + 1) / len(plan))
            self.update_stats("", f"Rayfile: pass {i + 1} of {len(plan)}")
        if last_render["passes"] > 0:
            image = total / np.maximum(weight, 1.0)
            self._show(image[::-1].ravel().tolist(), width, height, bottom_first=True, final=True)

    def stop_requested(self):
        """Whether the user pressed Esc (one place, so that tests can press it)."""
        return self.test_break()

    def _progress(self, done, total):
        if self.stop_requested():
            raise _Stopped()

    def _fail(self, message):
        last_render["error"] = message
        self.report({"ERROR"}, message)
        print(f"rayfile render: error: {message}")


class _Stopped(Exception):
    """Esc, seen between two tiles of a module render."""
