"""Renders from Python are the command line's renders: the same bits, the same AOVs,
whatever the thread count."""

import json
import os
import time

import numpy as np
import pytest
import rayfile
from conftest import DATA, read_pfm, same_bits

# Small renders: the bits must match at any size and sample count.
SMALL = dict(samples=1, resolution=(96, 72))


@pytest.mark.parametrize("scene", ["cornell-spheres.ray", "textured.ray"])
@pytest.mark.parametrize("integrator", ["regular", "bidirectional"])
def test_the_array_is_the_pfm_of_the_command_line(cli, tmp_path, scene, integrator):
    cli("render", DATA / scene, "-o", "out.pfm", "--samples", 1, "--resolution", "96x72",
        "--integrator", integrator, "--seed", 7, "--quiet")
    image = rayfile.load(DATA / scene).render(**SMALL, integrator=integrator, seed=7, progress=False)
    assert image.dtype == np.float32 and image.shape == (72, 96, 3)
    assert image.flags["C_CONTIGUOUS"]
    assert image.mean() > 0.01
    assert same_bits(image, read_pfm(tmp_path / "out.pfm"))


def test_the_thread_count_changes_no_bit():
    scene = rayfile.load(DATA / "cornell.ray")
    one = scene.render(**SMALL, threads=1, progress=False)
    two = scene.render(**SMALL, threads=2, progress=False)
    assert same_bits(one, two)
    other_seed = scene.render(**SMALL, seed=1, progress=False)
    assert not same_bits(one, other_seed)


def test_settings_change_the_render_as_their_options_do(cli, tmp_path):
    cli("render", DATA / "cornell.ray", "-o", "out.pfm", "--samples", 1, "--resolution", "64x48",
        "--max-depth", 2, "--no-russian", "--integrator", "backward", "--quiet")
    image = rayfile.render(DATA / "cornell.ray", samples=1, resolution=(64, 48), max_depth=2,
                           russian=False, integrator="backward", progress=False)
    assert same_bits(image, read_pfm(tmp_path / "out.pfm"))


@pytest.mark.parametrize("sampler", ["power", "tree"])
def test_the_light_sampler_is_the_command_lines(cli, tmp_path, sampler):
    cli("render", DATA / "many-lights.ray", "-o", "out.pfm", "--samples", 1, "--resolution", "64x48",
        "--light-sampler", sampler, "--quiet")
    scene = rayfile.load(DATA / "many-lights.ray")
    image = scene.render(samples=1, resolution=(64, 48), light_sampler=sampler, progress=False)
    assert same_bits(image, read_pfm(tmp_path / "out.pfm"))
    # The two choices draw other light points.
    other = "tree" if sampler == "power" else "power"
    assert not same_bits(image, scene.render(samples=1, resolution=(64, 48), light_sampler=other, progress=False))


@pytest.mark.parametrize("mode", ["on", "off"])
def test_guiding_is_the_command_lines(cli, tmp_path, mode):
    cli("render", DATA / "cornell.ray", "-o", "out.pfm", "--samples", 1, "--resolution", "64x48",
        "--integrator", "regular", "--guiding", mode, "--stats", "stats.json", "--quiet")
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["settings"]["guiding"] == mode
    assert (stats["guide_regions"] > 0) == (mode == "on")
    scene = rayfile.load(DATA / "cornell.ray")
    settings = dict(samples=1, resolution=(64, 48), integrator="regular", progress=False)
    image = scene.render(**settings, guiding=mode)
    assert same_bits(image, read_pfm(tmp_path / "out.pfm"))
    # Guided bounces are other bounces.
    other = "off" if mode == "on" else "on"
    assert not same_bits(image, scene.render(**settings, guiding=other))


def test_a_bad_guiding_mode_is_refused():
    scene = rayfile.load(DATA / "cornell.ray")
    with pytest.raises(ValueError, match="unknown guiding mode `yes`: use auto, on or off"):
        scene.render(samples=1, guiding="yes", progress=False)
    with pytest.raises(TypeError, match="guiding must be a str"):
        scene.render(samples=1, guiding=True, progress=False)


def test_the_aov_dict_holds_the_command_lines_aov_files(cli, tmp_path):
    cli("render", DATA / "textured.ray", "-o", "out.pfm", "--samples", 1, "--resolution", "96x72",
        "--aov", "albedo,normal,depth,spp", "--quiet")
    scene = rayfile.load(DATA / "textured.ray")
    out = scene.render(**SMALL, aov=("spp", "albedo", "normal", "depth"), progress=False)
    assert list(out) == ["image", "albedo", "normal", "depth", "spp"]
    assert same_bits(out["image"], read_pfm(tmp_path / "out.pfm"))
    shapes = {"albedo": (72, 96, 3), "normal": (72, 96, 3), "depth": (72, 96), "spp": (72, 96)}
    for name, shape in shapes.items():
        assert out[name].shape == shape and out[name].dtype == np.float32, name
        expected = read_pfm(tmp_path / f"out.{name}.pfm")
        assert same_bits(out[name], expected.reshape(shape)), name
    assert np.all(out["spp"] == 16)
    # One string names AOVs as --aov does.
    depth = scene.render(**SMALL, aov="depth", progress=False)
    assert list(depth) == ["image", "depth"] and same_bits(depth["depth"], out["depth"])


def test_a_target_error_and_adaptive_sampling_give_the_command_lines_bits(cli, tmp_path):
    # Pixels are chosen from 63 samples on; the target is reached a few passes later.
    cli("render", DATA / "cornell.ray", "-o", "out.pfm", "--samples", 8, "--resolution", "48x36",
        "--target-error", "0.002", "--adaptive", "--aov", "spp", "--quiet")
    out = rayfile.load(DATA / "cornell.ray").render(samples=8, resolution=(48, 36), target_error=0.002,
                                                    adaptive=True, aov=["spp"], progress=False)
    assert same_bits(out["image"], read_pfm(tmp_path / "out.pfm"))
    assert same_bits(out["spp"], read_pfm(tmp_path / "out.spp.pfm")[..., 0])
    assert out["spp"].min() < out["spp"].max(), "adaptive sampling gave every pixel the same samples"


def test_a_target_error_not_reached_is_a_warning():
    scene = rayfile.load(DATA / "cornell.ray")
    with pytest.warns(RuntimeWarning, match="the target error 0.000001 was not reached: estimated") as caught:
        scene.render(samples=1, resolution=(32, 24), target_error=1e-6, progress=False)
    assert caught[0].filename == __file__, "the warning is not the caller's"


def test_a_time_limit_stops_a_long_render_with_an_image():
    scene = rayfile.load(DATA / "cornell.ray")
    started = time.monotonic()
    out = scene.render(samples=100000, resolution=(64, 48), time_limit=0.5, aov="spp", progress=False)
    # More than an hour at full length; the limit counts from the call.
    assert time.monotonic() - started < 2.0
    spp = out["spp"]
    assert 1 <= spp.min() == spp.max() < 100000 * 16
    assert out["image"].mean() > 0.01


def test_the_progress_callable_gets_every_pass():
    seen = []
    scene = rayfile.load(DATA / "cornell.ray")
    scene.render(**SMALL, progress=lambda done, total: seen.append((done, total)))
    total = seen[-1][1]
    assert seen == [(k, total) for k in range(1, total + 1)]


def test_an_exception_of_the_progress_callable_stops_the_render():
    class Enough(Exception):
        pass

    def stop_after_two(done, total):
        if done == 2:
            raise Enough()

    with pytest.raises(Enough):
        scene = rayfile.load(DATA / "cornell.ray")
        scene.render(samples=100000, resolution=(32, 24), progress=stop_after_two)


def test_bad_settings_are_refused_by_name():
    scene = rayfile.load(DATA / "cornell.ray")
    refused = [
        (dict(samples=0), ValueError, "samples must be at least 1"),
        (dict(seed=-1), ValueError, "seed must be at least 0"),
        (dict(resolution=(0, 10)), ValueError, "width must be at least 1"),
        (dict(integrator="forward"), ValueError, "unknown integrator `forward`"),
        (dict(light_sampler="bvh"), ValueError, "unknown light sampler `bvh`"),
        (dict(guiding="yes"), ValueError, "unknown guiding mode `yes`"),
        (dict(aov=("albedo", "colour")), ValueError, "unknown AOV `colour`"),
        (dict(aov=3), TypeError, "aov must be a sequence"),
        (dict(adaptive=True), ValueError, "adaptive=True needs target_error"),
        (dict(target_error=0.0), ValueError, "target_error must be a relative MSE greater than 0"),
        (dict(time_limit=-1.0), ValueError, "time_limit must be a number of seconds greater than 0"),
        (dict(threads=0), ValueError, "threads must be at least 1"),
        (dict(progress="yes"), TypeError, "progress must be True, False or a callable"),
        (dict(samples=1.5), TypeError, "integer"),
    ]
    for settings, error, message in refused:
        with pytest.raises(error, match=message):
            scene.render(**{"progress": False, **settings})


def test_denoise_gives_the_command_lines_denoised_image(cli, tmp_path):
    # The real library, as the command line's tests take it: required where
    # RAYFILE_TEST_OIDN=require (.ci/run sets it and RAYFILE_OIDN), else found or skipped.
    if os.environ.get("RAYFILE_TEST_OIDN") != "require" and not os.environ.get("RAYFILE_OIDN"):
        pytest.skip("no Open Image Denoise named by RAYFILE_OIDN")
    cli("render", DATA / "cornell.ray", "-o", "out.pfm", "--samples", 1, "--resolution", "96x72",
        "--denoise", "--quiet")
    scene = rayfile.load(DATA / "cornell.ray")
    image = scene.render(**SMALL, denoise=True, progress=False)
    assert same_bits(image, read_pfm(tmp_path / "out.pfm"))
    noisy = scene.render(**SMALL, progress=False)
    assert not same_bits(image, noisy)
    out = scene.render(**SMALL, denoise=True, aov="depth", progress=False)
    assert list(out) == ["image", "noisy", "depth"]
    assert same_bits(out["image"], image) and same_bits(out["noisy"], noisy)