"""Scenes from files and from text: what `rayfile check` says of them, their errors
with line and column, files that cannot be read."""

import shutil

import pytest
import rayfile
from conftest import DATA, same_bits

SMALL = dict(samples=1, resolution=(64, 48), progress=False)


def test_a_scene_tells_what_rayfile_check_prints(cli):
    scene = rayfile.load(DATA / "textured.ray")
    out = cli("check", DATA / "textured.ray").stdout
    field = {line.split()[0]: line.split(None, 1)[1] for line in out.splitlines()[1:]}
    assert field["resolution"] == "%d x %d" % scene.resolution == "320 x 240"
    cells = f"(4 x 4 cells, {scene.samples_per_cell} each)"
    assert field["samples"].startswith(f"{scene.samples} per pixel {cells}")
    assert scene.strata == (4, 4) and scene.samples == 32
    assert field["integrator"] == "regular path tracing" and scene.integrator == "regular"
    assert int(field["shapes"]) == scene.shapes == 14
    assert int(field["lights"]) == scene.lights == 2
    assert int(field["textures"]) == scene.textures == 1
    assert int(field["materials"]) == scene.materials
    assert int(field["vertices"]) == scene.vertices
    assert scene.meshes == 0 and scene.depositories is None
    lo, hi = scene.bounds
    assert field["bounds"] == "(%g, %g, %g) to (%g, %g, %g)" % (*lo, *hi)
    assert scene.warnings == []
    assert str(scene.path) == str(DATA / "textured.ray")
    assert "320 x 240" in repr(scene)


def test_a_scene_error_has_the_diagnostic_and_its_place(cli, tmp_path):
    text = (DATA / "cornell.ray").read_text().replace("#SH 4", "#SH four", 1)
    bad = tmp_path / "bad.ray"
    bad.write_text(text)
    printed = cli("check", bad, ok=False).stderr.strip()
    with pytest.raises(rayfile.SceneError) as caught:
        rayfile.load(bad)
    e = caught.value
    line = text.splitlines().index("#SH four") + 1
    assert (e.file, e.line, e.column) == (str(bad), line, 5)
    assert e.errors == [(line, 5, "expected an integer for `h` of #SH, found `four`")]
    assert str(e) == printed
    assert str(e).startswith(f"{bad}:{line}:5: error: ")
    assert isinstance(e, Exception) and not isinstance(e, OSError)


def test_a_scene_from_text_has_its_errors_at_line_and_column():
    with pytest.raises(rayfile.SceneError) as caught:
        rayfile.loads("#resolution 64 48\n#camera 0 0 4  0 0 -1  0 1 0  0.5\n#SW x\n")
    e = caught.value
    assert (e.file, e.line, e.column) == ("<string>", 3, 5)
    assert str(e).startswith("<string>:3:5: error: ")
    assert " 3 | #SW x\n" in str(e)


def test_a_scene_from_text_finds_its_texture_through_base_dir(tmp_path, monkeypatch):
    text = (DATA / "textured.ray").read_text()
    from_file = rayfile.load(DATA / "textured.ray").render(**SMALL)
    from_text = rayfile.loads(text, base_dir=DATA)
    assert from_text.textures == 1 and str(from_text.path) == "<string>"
    assert same_bits(from_text.render(**SMALL), from_file)
    # Elsewhere the texture is not there: an error at the #texture line.
    monkeypatch.chdir(tmp_path)
    with pytest.raises(rayfile.SceneError, match="cannot load texture `textures/grid.png`") as caught:
        rayfile.loads(text)
    assert caught.value.line == text.splitlines().index("#texture textures/grid.png") + 1
    shutil.copytree(DATA / "textures", tmp_path / "textures")
    assert same_bits(rayfile.loads(text).render(**SMALL), from_file)


def test_files_that_cannot_be_read_raise_os_errors_naming_them(tmp_path):
    missing = tmp_path / "missing.ray"
    with pytest.raises(FileNotFoundError) as caught:
        rayfile.load(missing)
    assert caught.value.filename == str(missing)
    assert str(missing) in str(caught.value)
    with pytest.raises(IsADirectoryError):
        rayfile.load(tmp_path)
    with pytest.raises(FileNotFoundError):
        rayfile.render(missing, samples=1)


def test_scene_warnings_are_python_warnings():
    text = (DATA / "cornell.ray").read_text() + "#russian 0.2\n"
    with pytest.warns(rayfile.SceneWarning) as caught:
        scene = rayfile.loads(text, base_dir=DATA)
    assert [str(w.message) for w in caught] == scene.warnings
    assert caught[0].filename == __file__, "the warning is not the caller's"
    assert scene.warnings and scene.warnings[0].startswith("<string>:")
