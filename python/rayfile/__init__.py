"""Render Rayfile scenes from Python and get numpy arrays.

    import rayfile
    scene = rayfile.load("examples/cornell.ray")
    image = scene.render(samples=4)      # float32, (height, width, 3), linear RGB

load() and loads() read a scene (rayfile.SceneError says where it is wrong);
Scene.render() renders it with the settings of `rayfile render`; compare() gives
the figures of `rayfile compare`; write() writes PNG, EXR or PFM files as the
renderer does.
"""

from ._rayfile import (
    Comparison,
    Scene,
    SceneError,
    SceneWarning,
    __version__,
    compare,
    load,
    loads,
    render,
    write,
)

__all__ = [
    "Comparison",
    "Scene",
    "SceneError",
    "SceneWarning",
    "__version__",
    "compare",
    "load",
    "loads",
    "render",
    "write",
]
