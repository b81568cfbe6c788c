"""Writing the Rayfile text and binary PLY meshes, independent of bpy.

The exporter gathers the scene into :class:`Material` records, triangles and
settings; this module turns them into the format's commands, numbering materials and
textures as it goes.
"""

import math
import struct
from dataclasses import dataclass, field

BLACK = (0.0, 0.0, 0.0)


@dataclass
class Material:
    """One ``#material``: the surface side's coefficients, used for both sides (a
    Blender surface scatters alike on either side), the transmission part, and a
    texture file that multiplies the diffuse colour."""

    diffuse: tuple = BLACK
    specular: tuple = BLACK
    exponent: float = 0.0
    emission: tuple = BLACK
    transmit_diffuse: tuple = BLACK
    transmit_specular: tuple = BLACK
    transmit_exponent: float = 0.0
    kt: float = 0.0
    ior: float = 1.0
    texture: str = None  # a path relative to the .ray file
    name: str = ""

    def emits(self):
        """Whether the material is a light."""
        return any(c > 0.0 for c in self.emission)

    def key(self):
        """What makes two materials the same command."""
        return (
            self.diffuse,
            self.specular,
            self.exponent,
            self.emission,
            self.transmit_diffuse,
            self.transmit_specular,
            self.transmit_exponent,
            self.kt,
            self.ior,
            self.texture,
        )


def fmt(x):
    """A number as the format reads it: ``inf`` for infinite exponents, otherwise the
    shortest text that reads back as the same double."""
    if math.isinf(x):
        return "inf"
    if x == 0.0:
        return "0"
    return repr(float(x))


def fmt3(v):
    return " ".join(fmt(c) for c in v)


class Bounds:
    """The axis-aligned bounding box of the points added (numpy arrays of rows, or
    sequences of tuples)."""

    def __init__(self):
        self.lo = [math.inf] * 3
        self.hi = [-math.inf] * 3

    def empty(self):
        return self.lo[0] > self.hi[0]

    def copy(self):
        b = Bounds()
        b.lo, b.hi = list(self.lo), list(self.hi)
        return b

    def add_points(self, points):
        if len(points) == 0:
            return
        if hasattr(points, "min"):  # numpy: the extremes made in C
            lo, hi = points.min(axis=0), points.max(axis=0)
        else:
            lo = [min(p[k] for p in points) for k in range(3)]
            hi = [max(p[k] for p in points) for k in range(3)]
        self.lo = [min(a, float(b)) for a, b in zip(self.lo, lo)]
        self.hi = [max(a, float(b)) for a, b in zip(self.hi, hi)]


@dataclass
class SceneText:
    """The commands of one scene, in order: settings, textures, materials, shapes;
    and the bounds of the shapes written."""

    settings: list = field(default_factory=list)
    textures: list = field(default_factory=list)
    materials: list = field(default_factory=list)
    shapes: list = field(default_factory=list)
    vertex_count: int = 0
    bounds: Bounds = field(default_factory=Bounds)
    _material_ids: dict = field(default_factory=dict)

    def material(self, m):
        """The number of material ``m``, declaring it (and its texture) on first use."""
        k = m.key()
        if k in self._material_ids:
            return self._material_ids[k]
        texid = -1
        if m.texture is not None:
            if m.texture not in self.textures:
                self.textures.append(m.texture)
            texid = self.textures.index(m.texture)
        surface = f"{fmt3(m.diffuse)}  {fmt3(m.specular)}  {fmt(m.exponent)}"
        lines = [
            f"#material  // {len(self.materials)}: {m.name}" if m.name else "#material",
            f"  {surface}",
            f"  {fmt3(m.emission)}",
            f"  {surface}",
            f"  {fmt3(m.transmit_diffuse)}  {fmt3(m.transmit_specular)}  {fmt(m.transmit_exponent)}",
            f"  {fmt(m.kt)} {fmt(m.ior)} {texid}",
        ]
        self.materials.append("\n".join(lines))
        self._material_ids[k] = len(self.materials) - 1
        return self._material_ids[k]

    def triangle_light(self, material_id, corners, comment=""):
        """An emitting triangle whose normal is (v1-v0) x (v2-v0)."""
        first = self.vertex_count
        if comment:
            self.shapes.append(f"// {comment}")
        for p in corners:
            self.shapes.append(f"#vertex {fmt3(p)}  0 0 1  0 0")
        self.vertex_count += 3
        self.bounds.add_points([tuple(p) for p in corners])
        self.shapes.append(f"#shape_trianglelight {material_id}  {first} {first + 1} {first + 2}  0")

    def sphere_light(self, material_id, centre, radius, comment=""):
        if comment:
            self.shapes.append(f"// {comment}")
        self.shapes.append(f"#shape_spherelight {material_id}  {fmt3(centre)}  {fmt(radius)}")
        self.bounds.add_points([tuple(c + s * radius for c in centre) for s in (-1.0, 1.0)])

    def mesh(self, path, material_id, light, comment=""):
        if comment:
            self.shapes.append(f"// {comment}")
        command = "#meshlight" if light else "#mesh"
        self.shapes.append(f"{command} {path} {material_id} 1")

    def text(self, header=""):
        parts = []
        if header:
            parts.append("\n".join(f"// {line}" for line in header.splitlines()))
        parts.append("\n".join(self.settings))
        parts.extend(f"#texture {t}" for t in self.textures)
        parts.extend(self.materials)
        parts.append("\n".join(self.shapes))
        return "\n".join(p for p in parts if p) + "\n"


def write_ply(path, positions, normals, uvs, triangles):
    """Write a binary little-endian PLY: per vertex x y z nx ny nz u v (float32), per
    face a list of three int32 corners. ``positions`` etc. are sequences of tuples;
    ``triangles`` of index triples."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by rayfile_blender\n"
        f"element vertex {len(positions)}\n"
        "property float x\nproperty float y\nproperty float z\n"
        "property float nx\nproperty float ny\nproperty float nz\n"
        "property float u\nproperty float v\n"
        f"element face {len(triangles)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if hasattr(positions, "dtype"):
            # numpy arrays: the same records, packed in C.
            import numpy as np

            vertices = np.empty(len(positions), [("p", "<f4", 3), ("n", "<f4", 3), ("t", "<f4", 2)])
            vertices["p"], vertices["n"], vertices["t"] = positions, normals, uvs
            faces = np.empty(len(triangles), [("k", "u1"), ("i", "<i4", 3)])
            faces["k"], faces["i"] = 3, triangles
            f.write(vertices.tobytes())
            f.write(faces.tobytes())
            return
        vertex = struct.Struct("<8f")
        face = struct.Struct("<B3i")
        f.write(b"".join(vertex.pack(*p, *n, *t) for p, n, t in zip(positions, normals, uvs)))
        f.write(b"".join(face.pack(3, *t) for t in triangles))


def read_pfm(path):
    """Read a colour PFM: ``(width, height, values)`` with values a flat list of RGB
    floats, rows bottom to top as the file stores them (Blender's order too)."""
    with open(path, "rb") as f:
        data = f.read()
    # The header is three whitespace-separated tokens after "PF", then one whitespace.
    tokens = []
    pos = 0
    while len(tokens) < 4:
        while data[pos : pos + 1].isspace():
            pos += 1
        start = pos
        while not data[pos : pos + 1].isspace():
            pos += 1
        tokens.append(data[start:pos].decode("ascii"))
    pos += 1
    if tokens[0] != "PF":
        raise ValueError(f"{path}: not a colour PFM")
    width, height, scale = int(tokens[1]), int(tokens[2]), float(tokens[3])
    order = "<" if scale < 0 else ">"
    count = width * height * 3
    values = struct.unpack_from(f"{order}{count}f", data, pos)
    return width, height, list(values)
