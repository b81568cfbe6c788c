"""The example of docs/python.md runs as it stands and plots its figure."""

import os
import shutil
import subprocess
import sys

from conftest import ROOT


def test_the_plotting_example_runs(tmp_path):
    page = (ROOT / "docs" / "python.md").read_text()
    code = page.split("```python\n", 1)[1].split("```", 1)[0]
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('<rayfile.Scene "examples/cornell.ray": 320 x 240, 64 spp, regular,')
    plot = (tmp_path / "cornell-plot.png").read_bytes()
    assert plot.startswith(b"\x89PNG") and len(plot) > 10000
