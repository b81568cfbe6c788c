"""rayfile.write writes the files the renderer writes; rayfile.compare gives the
figures of `rayfile compare`."""

import numpy as np
import pytest
import rayfile
from conftest import DATA, read_pfm, same_bits

RENDER = ["--samples", 1, "--resolution", "64x48", "--quiet"]
SMALL = dict(samples=1, resolution=(64, 48), progress=False)


@pytest.mark.parametrize("name", ["out.png", "out.exr", "out.pfm"])
def test_written_images_are_the_renderers_files(cli, tmp_path, name):
    cli("render", DATA / "cornell.ray", "-o", f"cli-{name}", *RENDER)
    image = rayfile.load(DATA / "cornell.ray").render(**SMALL)
    rayfile.write(tmp_path / name, image)
    assert (tmp_path / name).read_bytes() == (tmp_path / f"cli-{name}").read_bytes()


@pytest.mark.parametrize("extension", ["exr", "pfm"])
def test_written_aov_dicts_are_the_renderers_layers_and_files(cli, tmp_path, extension):
    aovs = "albedo,normal,depth,spp"
    cli("render", DATA / "textured.ray", "-o", f"cli.{extension}", "--aov", aovs, *RENDER)
    out = rayfile.load(DATA / "textured.ray").render(**SMALL, aov="albedo,normal,depth,spp")
    rayfile.write(tmp_path / f"py.{extension}", out)
    names = [""] if extension == "exr" else ["", ".albedo", ".normal", ".depth", ".spp"]
    for n in names:
        written = (tmp_path / f"py{n}.{extension}").read_bytes()
        assert written == (tmp_path / f"cli{n}.{extension}").read_bytes(), n


def test_arrays_of_other_types_and_greyscale_arrays_are_written(tmp_path):
    ramp = np.linspace(0, 1, 4 * 6 * 3).reshape(4, 6, 3)
    rayfile.write(tmp_path / "ramp.pfm", ramp)
    assert same_bits(read_pfm(tmp_path / "ramp.pfm"), ramp.astype(np.float32))
    rayfile.write(tmp_path / "grey.pfm", ramp[..., 0].tolist())
    assert same_bits(read_pfm(tmp_path / "grey.pfm")[..., 0], ramp[..., 0].astype(np.float32))


def test_bad_images_and_files_are_refused(tmp_path):
    image = np.zeros((4, 6, 3), np.float32)
    with pytest.raises(ValueError, match="unknown image format `.jpg`"):
        rayfile.write(tmp_path / "x.jpg", image)
    with pytest.raises(ValueError, match=r"must have the shape \(height, width, 3\), not \(4, 6, 4\)"):
        rayfile.write(tmp_path / "x.pfm", np.zeros((4, 6, 4)))
    with pytest.raises(ValueError, match="written as PFM only"):
        rayfile.write(tmp_path / "x.png", np.zeros((4, 6)))
    with pytest.raises(ValueError, match="at least 1 x 1"):
        rayfile.write(tmp_path / "x.pfm", np.zeros((0, 6, 3)))
    with pytest.raises(TypeError, match="must be an array of numbers"):
        rayfile.write(tmp_path / "x.pfm", "not an image")
    with pytest.raises(ValueError, match=r"the AOV `depth` must have the shape \(4, 6\)"):
        rayfile.write(tmp_path / "x.exr", {"image": image, "depth": np.zeros((4, 6, 3))})
    with pytest.raises(ValueError, match="unknown AOV `colour`"):
        rayfile.write(tmp_path / "x.exr", {"image": image, "colour": image})
    with pytest.raises(ValueError, match='has no "image"'):
        rayfile.write(tmp_path / "x.exr", {"albedo": image})
    missing = tmp_path / "no-such-folder" / "x.pfm"
    with pytest.raises(FileNotFoundError) as caught:
        rayfile.write(missing, image)
    assert caught.value.filename == str(missing)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a refused write left a file"


def test_compare_gives_the_figures_of_rayfile_compare(cli, tmp_path):
    cli("render", DATA / "cornell.ray", "-o", "image.pfm", *RENDER)
    cli("render", DATA / "cornell.ray", "-o", "reference.pfm", "--seed", 1, *RENDER)
    printed = cli("compare", "image.pfm", "reference.pfm").stdout.strip()
    image, reference = read_pfm(tmp_path / "image.pfm"), read_pfm(tmp_path / "reference.pfm")
    figures = rayfile.compare(image, reference)
    assert str(figures) == printed
    assert str(rayfile.compare(tmp_path / "image.pfm", str(tmp_path / "reference.pfm"))) == printed
    assert figures.mean == pytest.approx(image.astype(np.float64).mean(), rel=1e-9)
    assert figures.reference_mean == pytest.approx(reference.astype(np.float64).mean(), rel=1e-9)
    assert figures.mean_difference == pytest.approx(figures.mean / figures.reference_mean - 1)
    x, r = image.astype(np.float64), reference.astype(np.float64)
    assert figures.rel_mse == pytest.approx(np.mean((x - r) ** 2 / (r * r + 0.01)), rel=1e-9)
    assert 0 < figures.block_error < 1
    same = rayfile.compare(image, image)
    assert (same.rel_mse, same.block_error, same.mean_difference) == (0, 0, 0)
    with pytest.raises(ValueError, match="the images differ in size: 64 x 48 and 32 x 48"):
        rayfile.compare(image, image[:, :32])
    with pytest.raises(FileNotFoundError):
        rayfile.compare(tmp_path / "missing.pfm", image)
