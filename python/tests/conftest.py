"""What the tests of the Python module share: the test scenes, the command line to
compare with, and PFM files read without the module."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"


def rayfile_binary() -> pathlib.Path:
    """The command line built from the same source (RAYFILE_BIN, or the release build)."""
    path = pathlib.Path(os.environ.get("RAYFILE_BIN", ROOT / "target" / "release" / "rayfile")).resolve()
    if not path.is_file():
        pytest.fail(f"no rayfile command line at {path}: run `cargo build --release` first")
    return path


@pytest.fixture
def cli(tmp_path):
    """Runs `rayfile ARGS...` in tmp_path; returns the finished process."""

    def run(*args, ok=True):
        proc = subprocess.run(
            [str(rayfile_binary()), *map(str, args)], cwd=tmp_path, capture_output=True, text=True
        )
        if ok:
            assert proc.returncode == 0, proc.stderr
        return proc

    return run


def read_pfm(path) -> np.ndarray:
    """A PFM file as float32 (height, width, channels), rows top to bottom, read here
    with numpy alone so that the module's own reader is not what is tested."""
    data = pathlib.Path(path).read_bytes()
    magic, size, scale, body = data.split(b"\n", 3)
    width, height = map(int, size.split())
    channels = {b"PF": 3, b"Pf": 1}[magic]
    dtype = "<f4" if float(scale) < 0 else ">f4"
    pixels = np.frombuffer(body, dtype=dtype, count=width * height * channels)
    return pixels.reshape(height, width, channels)[::-1].astype(np.float32)


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two float32 arrays hold the same bits (NaN and -0 included)."""
    a, b = np.ascontiguousarray(a, np.float32), np.ascontiguousarray(b, np.float32)
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))
