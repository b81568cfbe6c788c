"""Export of an evaluated Blender scene (a depsgraph) to a Rayfile scene.

Meshes go to binary PLY files beside the ``.ray`` file, one per object (or instance)
and material, in world space; lights become emitting triangles and sphere lights, a
sun a far disk and a world of one colour an emitting sphere around it all; every
unit as the running Blender defines it (``units``). The active camera, resolution and samples become the format's settings. Whatever
the format cannot hold is a warning that names the object and what was done
instead; nothing in an ordinary scene makes the export fail.
"""

import math
import os
from dataclasses import dataclass, field

import bpy
from mathutils import Vector

try:
    import numpy as np
except ImportError:  # Debian's Blender: its Python has no numpy unless it is installed
    np = None

from . import units
from .materials import MaterialConverter, rgb, scale, uses_nodes
from .scenefile import Bounds, Material, SceneText, write_ply

# Sides of the polygon that stands for a disk or ellipse area light.
DISK_SIDES = 32
# Radius given to a point light of radius 0 (Cycles' delta light), in metres.
POINT_RADIUS_MIN = 0.001
# Cycles' ray visibility of an object (Object > Visibility > Ray Visibility).
RAY_VISIBILITY = ("camera", "diffuse", "glossy", "transmission", "volume_scatter", "shadow")
# A sun is a disk this many half-diagonals of the scene away (its light then varies
# by about 0.2% across the scene), and at least this wide, in radians (Cycles
# takes 0 as a sun of no size).
SUN_DISTANCE = 1000.0
SUN_ANGLE_MIN = 1e-3
# The sphere that stands for a world of one colour: its radius in half-diagonals of
# the scene's bounds, and the subdivisions of its icosahedron (1280 triangles).
ENCLOSURE_SCALE = 4.0
ENCLOSURE_SUBDIVISIONS = 3
# The back copy of an open emitting surface sits this far behind it, as a fraction
# of the surface's size (see docs/blender.md, "Emission").
BACK_OFFSET = 1e-4


@dataclass
class ExportSettings:
    """What the export writes besides the scene's content."""

    samples: int = 64
    integrator: str = "regular"
    depository: tuple = (128, 128)
    light_paths: int = 1000000


@dataclass
class ExportResult:
    path: str
    warnings: list = field(default_factory=list)
    files: list = field(default_factory=list)
    meshes: int = 0
    lights: int = 0


def settings_of(scene):
    """The export settings of a scene's Rayfile render properties."""
    p = scene.rayfile
    return ExportSettings(
        samples=p.samples,
        integrator=p.integrator,
        depository=(p.depository_size, p.depository_size),
        light_paths=p.light_paths,
    )


def export(depsgraph, filepath, settings=None):
    """Write the scene of ``depsgraph`` to ``filepath`` and its meshes beside it."""
    scene = depsgraph.scene_eval
    settings = settings or settings_of(scene.original if hasattr(scene, "original") else scene)
    filepath = os.path.abspath(filepath)
    out_dir = os.path.dirname(filepath)
    stem = os.path.splitext(os.path.basename(filepath))[0]
    os.makedirs(out_dir, exist_ok=True)
    result = ExportResult(path=filepath)

    def warn(message):
        result.warnings.append(message)
        print(f"rayfile export: warning: {message}")

    text = SceneText()
    converter = MaterialConverter(out_dir, stem, warn)
    names = set()

    _settings(scene, settings, text, depsgraph, warn)
    world = _world(scene, warn)
    if scene.camera is not None:
        text.bounds.add_points([tuple(scene.camera.evaluated_get(depsgraph).matrix_world.translation)])
    suns = []
    for inst in depsgraph.object_instances:
        obj = inst.object
        if not inst.is_instance and obj.original.hide_render:
            continue
        if inst.is_instance and inst.parent.original == obj.original:
            # A curve or text object's own geometry, listed again as its instance.
            continue
        matrix = inst.matrix_world.copy()
        name = obj.name if not inst.is_instance else f"{inst.parent.name}/{obj.name}"
        links = getattr(obj, "light_linking", None)  # Blender 4.0 on
        if links is not None and (links.receiver_collection or links.blocker_collection):
            warn(f"object '{name}': light and shadow linking are not supported; it lights and shadows everything")
        if obj.type == "LIGHT" and obj.data.type == "SUN":
            suns.append((obj.data, matrix, name))  # placed once the scene's size is known
        elif obj.type == "LIGHT":
            result.lights += _light(obj, matrix, name, text, warn)
        elif obj.type in ("MESH", "CURVE", "SURFACE", "META", "FONT"):
            hidden = [f for f in RAY_VISIBILITY if not getattr(obj, f"visible_{f}", True)]
            if hidden:
                warn(f"object '{name}': hiding it from {', '.join(hidden)} rays is not supported; seen by all")
            files = _mesh(obj, matrix, name, text, converter, out_dir, stem, names, warn)
            result.files.extend(files)
            result.meshes += len(files)
        elif obj.type == "VOLUME":
            warn(f"object '{name}': volumes are not supported; skipped")
        elif obj.type in ("CURVES", "GPENCIL", "GREASEPENCIL", "POINTCLOUD"):  # GREASEPENCIL: 4.3 on
            warn(f"object '{name}': {obj.type} objects are not supported; skipped")
    scene_bounds = text.bounds.copy()
    for light, matrix, name in suns:
        result.lights += _sun(light, matrix, name, text, scene_bounds, warn)
    if world is not None and max(world) > 0.0:
        _enclosure(text, world, text.bounds)
        if scene.render.film_transparent:
            warn(f"scene '{scene.name}': a transparent film is not supported; the world is seen behind the scene")
    header = f"Exported from Blender {bpy.app.version_string} by rayfile_blender.\nScene '{scene.name}'."
    with open(filepath, "w", encoding="utf-8") as f:
        f.write(text.text(header))
    return result


def _settings(scene, settings, text, depsgraph, warn):
    r = scene.render
    width = max(1, r.resolution_x * r.resolution_percentage // 100)
    height = max(1, r.resolution_y * r.resolution_percentage // 100)
    if r.pixel_aspect_x != r.pixel_aspect_y:
        warn(f"scene '{scene.name}': non-square pixels are not supported; square")
    text.settings += [f"#resolution {width} {height}", f"#N {settings.samples}", "#SW 1", "#SH 1"]
    if settings.integrator == "bidirectional":
        text.settings.append("#bidirectional")
    elif settings.integrator in ("backward", "backandreg"):
        w, h = settings.depository
        text.settings.append(f"#{settings.integrator} {w} {h} {settings.light_paths}")
    text.settings.append(_camera(scene, width, height, depsgraph, warn))


def _camera(scene, width, height, depsgraph, warn):
    cam_obj = scene.camera
    if cam_obj is None:
        warn(f"scene '{scene.name}': no active camera; looking at the origin from (0, -10, 0)")
        return "#camera 0 -10 0  0 1 0  0 0 1  0.3"
    ev = cam_obj.evaluated_get(depsgraph)
    cam = ev.data
    m = ev.matrix_world
    pos = m.translation
    rot = m.to_3x3().normalized()
    towards = (rot @ Vector((0.0, 0.0, -1.0))).normalized()
    up = (rot @ Vector((0.0, 1.0, 0.0))).normalized()
    name = f"camera '{cam_obj.name}'"
    if cam.type != "PERSP":
        warn(f"{name}: {cam.type} projection is not supported; exported as perspective")
    if cam.shift_x != 0.0 or cam.shift_y != 0.0:
        warn(f"{name}: lens shift is not supported; ignored")
    ha = units.camera_half_angle(cam.sensor_fit, cam.angle_x, cam.angle_y, width, height)
    line = f"#camera {_v(pos)}  {_v(towards)}  {_v(up)}  {ha!r}"
    if cam.dof.use_dof:
        if cam.dof.focus_object is not None:
            target = cam.dof.focus_object.evaluated_get(depsgraph).matrix_world.translation
            distance = (target - pos).dot(towards)
        else:
            distance = cam.dof.focus_distance
        if distance <= 0.0:
            warn(f"{name}: focus distance {distance:.3g} is not in front of the camera; no depth of field")
        else:
            fl, aper = units.depth_of_field(distance, cam.dof.aperture_fstop, cam.lens)
            line += f"\n#depthoffield {fl!r} {aper!r}"
            if cam.dof.aperture_blades >= 3:
                warn(f"{name}: a {cam.dof.aperture_blades}-bladed aperture is not supported; round")
            if cam.dof.aperture_ratio != 1.0:
                warn(f"{name}: aperture ratio {cam.dof.aperture_ratio:.3g} is not supported; round")
    return line


def _world(scene, warn):
    """The radiance of the world where it is one colour (a Background node with a
    constant colour and strength, or a world without nodes), else None with a
    warning where the world lights the scene."""
    world = scene.world
    if world is None:
        return None
    what = f"world '{world.name}'"
    if not uses_nodes(world):
        return rgb(world.color)
    for node in world.node_tree.nodes:
        if node.bl_idname != "ShaderNodeOutputWorld" or not node.is_active_output:
            continue
        if node.inputs["Volume"].is_linked:
            warn(f"{what}: world volume is not supported; ignored")
        surface = node.inputs["Surface"]
        if not surface.is_linked:
            return None
        src = surface.links[0].from_node
        if src.bl_idname == "ShaderNodeBackground" and not src.inputs["Color"].is_linked and not src.inputs["Strength"].is_linked:
            return scale(rgb(src.inputs["Color"].default_value), src.inputs["Strength"].default_value)
        warn(f"{what}: world light other than one colour is not supported; the world is black")
        return None
    return None


def _enclosure(text, radiance, bounds):
    """A world of one colour as the inside of a sphere around the scene, emitting that
    radiance inward: every ray that leaves the scene meets it, as it would Cycles'
    world, whatever the sphere's size. It is black otherwise, so it only emits.

    Lights are sampled by area; on a sphere centred on the scene and large beside
    it, that is nearly uniform in direction, as Cycles samples a world of one colour.
    """
    lo, hi = (bounds.lo, bounds.hi) if not bounds.empty() else ([-1.0] * 3, [1.0] * 3)
    centre = [(a + b) / 2.0 for a, b in zip(lo, hi)]
    radius = ENCLOSURE_SCALE * max(math.dist(lo, hi) / 2.0, 1.0)
    mid = text.material(Material(emission=radiance, name="world"))
    comment = "the world's colour, emitted into the scene from the inside of a sphere"
    for tri in units.icosphere(ENCLOSURE_SUBDIVISIONS):
        # Corners wound so that (v1-v0) x (v2-v0) points to the centre.
        corners = [[centre[k] + radius * p[k] for k in range(3)] for p in reversed(tri)]
        text.triangle_light(mid, corners, comment=comment)
        comment = ""


def _light(obj, matrix, name, text, warn):
    """Export one light; returns the number of lights written (0 or 1)."""
    light = obj.data
    what = f"light '{name}'"
    if light.use_nodes:
        warn(f"{what}: light nodes are not supported; its colour and power are used")
    colour = rgb(light.color)
    if light.type in ("POINT", "SPOT"):
        if light.type == "SPOT":
            warn(f"{what}: spot cone is not supported; exported as a point light of the same power")
        r = light.shadow_soft_size
        if r <= 0.0:
            warn(f"{what}: radius 0 is not supported; exported with radius {POINT_RADIUS_MIN} m")
            r = POINT_RADIUS_MIN
        radiance = units.point_light_radiance(light.energy, colour, r, _normalized(light))
        mid = text.material(Material(emission=radiance, name=f"light {name}"))
        text.sphere_light(mid, matrix.translation, r, comment=f"{what}: {light.energy} W point light")
        return 1
    if light.type != "AREA":
        warn(f"{what}: {light.type} lights are not supported; skipped")
        return 0
    if hasattr(light, "spread") and light.spread < math.pi - 1e-6:
        warn(f"{what}: spread {math.degrees(light.spread):.0f} degrees is not supported; 180")
    sx = matrix.col[0].to_3d().length
    sy = matrix.col[1].to_3d().length
    area = units.area_light_area(light.shape, light.size, light.size_y, sx, sy)
    if area <= 0.0:
        warn(f"{what}: zero area; skipped")
        return 0
    radiance = units.area_light_radiance(light.energy, colour, area, bpy.app.version, _normalized(light))
    mid = text.material(Material(emission=radiance, name=f"light {name}"))
    hx = light.size / 2.0
    hy = (light.size if light.shape in ("SQUARE", "DISK") else light.size_y) / 2.0
    if light.shape in ("SQUARE", "RECTANGLE"):
        a, b, c, d = (-hx, -hy), (-hx, hy), (hx, hy), (hx, -hy)
        local = [(a, b, c), (a, c, d)]
    else:
        k = units.disk_polygon_radius(1.0, DISK_SIDES)
        ring = [
            (k * hx * math.cos(2 * math.pi * i / DISK_SIDES), k * hy * math.sin(2 * math.pi * i / DISK_SIDES))
            for i in range(DISK_SIDES)
        ]
        local = [((0.0, 0.0), ring[(i + 1) % DISK_SIDES], ring[i]) for i in range(DISK_SIDES)]
    # These corners wind so that (v1-v0) x (v2-v0) is the light's local -Z, the side
    # Cycles' area lights emit to; a mirroring matrix turns the winding.
    flip = matrix.to_3x3().determinant() < 0.0
    comment = f"{what}: {light.energy} W {light.shape.lower()} area light, {area:.6g} m^2"
    for tri in local:
        corners = [matrix @ Vector((x, y, 0.0)) for x, y in tri]
        if flip:
            corners = [corners[0], corners[2], corners[1]]
        text.triangle_light(mid, corners, comment=comment)
        comment = ""
    return 1


def _sun(light, matrix, name, text, bounds, warn):
    """A sun as a far disk (a polygon of its area) in the direction the sun shines
    from, facing the scene, subtending the sun's angle: its radiance gives the sun's
    strength as the irradiance of a surface facing it. Returns 1."""
    what = f"light '{name}'"
    if light.use_nodes:
        warn(f"{what}: light nodes are not supported; its colour and power are used")
    angle = light.angle
    if angle < SUN_ANGLE_MIN:
        warn(f"{what}: angle {angle:.3g} rad is not supported; {SUN_ANGLE_MIN} rad")
        angle = SUN_ANGLE_MIN
    lo, hi = (bounds.lo, bounds.hi) if not bounds.empty() else ([-1.0] * 3, [1.0] * 3)
    centre = Vector([(a + b) / 2.0 for a, b in zip(lo, hi)])
    distance = SUN_DISTANCE * max(math.dist(lo, hi) / 2.0, 1.0)
    rot = matrix.to_3x3().normalized()
    # The sun shines along its local -Z: it is seen toward local +Z.
    towards_sun = (rot @ Vector((0.0, 0.0, 1.0))).normalized()
    u = rot @ Vector((1.0, 0.0, 0.0))
    u = (u - u.dot(towards_sun) * towards_sun).normalized()
    v = towards_sun.cross(u)
    radius = distance * math.tan(angle / 2.0)
    radiance = units.sun_radiance(light.energy, rgb(light.color), angle)
    mid = text.material(Material(emission=radiance, name=f"light {name}"))
    k = radius * units.disk_polygon_radius(1.0, DISK_SIDES)
    middle = centre + distance * towards_sun
    turns = [2.0 * math.pi * i / DISK_SIDES for i in range(DISK_SIDES)]
    ring = [middle + k * (math.cos(t) * u + math.sin(t) * v) for t in turns]
    comment = f"{what}: {light.energy} W/m^2 sun, {math.degrees(angle):.3g} degrees across, {distance:.6g} m away"
    for i in range(DISK_SIDES):
        # Wound so that (v1-v0) x (v2-v0) points back at the scene: the ring turns
        # counter-clockwise about the direction to the sun.
        text.triangle_light(mid, [middle, ring[(i + 1) % DISK_SIDES], ring[i]], comment=comment)
        comment = ""
    return 1


def _normalized(light):
    """Whether the light's power is spread over its size: always before Blender
    4.5's Normalize option, which is on by default."""
    return getattr(light, "normalize", True)


def _mesh(obj, matrix, name, text, converter, out_dir, stem, names, warn):
    """Write one object's triangles, a PLY file per material; returns the files."""
    try:
        me = obj.to_mesh()
    except RuntimeError:
        return []
    if me is None:
        return []
    try:
        if bpy.app.version < (4, 1, 0):
            me.calc_normals_split()
        me.calc_loop_triangles()
        return _write_mesh(obj, me, matrix, name, text, converter, out_dir, stem, names, warn)
    finally:
        obj.to_mesh_clear()


def _write_mesh(obj, me, matrix, name, text, converter, out_dir, stem, names, warn):
    if len(me.loop_triangles) == 0:
        return []
    groups = _triangles_numpy(me, matrix) if np is not None else _triangles_python(me, matrix)
    slots = obj.material_slots
    files = []
    for mat_index, (positions, normals, uvs, faces, closed) in sorted(groups.items()):
        mat = slots[mat_index].material if mat_index < len(slots) else None
        material = converter.convert(mat, name)
        if material is None:
            continue
        mat_name = mat.name if mat is not None else "default"
        base = _unique(names, _safe(f"{stem}-{name}-{mat_name}"))
        light = material.emits()
        mid = text.material(material)
        path = f"{base}.ply"
        write_ply(os.path.join(out_dir, path), positions, normals, uvs, faces)
        text.mesh(path, mid, light, comment=f"object '{name}', material '{mat_name}'")
        text.bounds.add_points(positions)
        files.append(path)
        if light and not closed:
            # Cycles' emission leaves both sides of a face, the format's only the normal
            # side: an open emitter gets a back copy, turned around and set a hair behind.
            path = f"{base}-back.ply"
            back_pos, back_nor, back_faces = _back(positions, normals, faces)
            write_ply(os.path.join(out_dir, path), back_pos, back_nor, uvs, back_faces)
            text.mesh(path, mid, True, comment=f"object '{name}': the back of its open emitting surface")
            files.append(path)
    return files


def _triangles_numpy(me, matrix):
    """The evaluated mesh's triangles in world space, per material index:
    ``(positions, normals, uvs, faces, closed)``, numpy arrays read with
    ``foreach_get``. A vertex of the file is a distinct (vertex, split normal, uv) of
    the mesh, numbered in the order the triangles first use it."""
    tris, loops = me.loop_triangles, me.loops
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    lnor = np.empty(len(loops) * 3, np.float32)
    loops.foreach_get("normal", lnor)
    lvert = np.empty(len(loops), np.int32)
    loops.foreach_get("vertex_index", lvert)
    uv = np.zeros(len(loops) * 2, np.float32)
    if me.uv_layers.active is not None:
        me.uv_layers.active.data.foreach_get("uv", uv)
    tri_loops = np.empty(len(tris) * 3, np.int32)
    tris.foreach_get("loops", tri_loops)
    tri_mat = np.empty(len(tris), np.int32)
    tris.foreach_get("material_index", tri_mat)
    co, lnor, uv, tri_loops = co.reshape(-1, 3), lnor.reshape(-1, 3), uv.reshape(-1, 2), tri_loops.reshape(-1, 3)

    m = np.array(matrix, np.float64)
    linear, offset = m[:3, :3], m[:3, 3]
    normal_matrix = np.array(matrix.to_3x3().inverted_safe().transposed(), np.float64)
    flip = np.linalg.det(linear) < 0.0
    groups = {}
    for mat_index in np.unique(tri_mat):
        corners = tri_loops[tri_mat == mat_index].ravel()
        vertex = _vertex_numbers(corners, lvert, lnor, uv)
        # Number the vertices by first use, as the loop of _triangles_python does.
        _, first, inverse = np.unique(vertex, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        faces = rank[inverse.ravel()].reshape(-1, 3)
        used = corners[first[order]]
        positions = co[lvert[used]] @ linear.T + offset
        normals = lnor[used] @ normal_matrix.T
        length = np.linalg.norm(normals, axis=1)
        # A degenerate face's normal is zero: any unit normal will do.
        degenerate = length == 0.0
        normals[degenerate] = (0.0, 0.0, 1.0)
        length[degenerate] = 1.0
        normals /= length[:, None]
        if flip:
            faces = faces[:, [0, 2, 1]]
        tri_verts = lvert[corners].reshape(-1, 3).astype(np.int64)
        edges = np.sort(np.concatenate([tri_verts[:, [0, 1]], tri_verts[:, [1, 2]], tri_verts[:, [2, 0]]]), axis=1)
        _, count = np.unique(edges[:, 0] * len(co) + edges[:, 1], return_counts=True)
        groups[int(mat_index)] = (positions, normals, uv[used], faces, bool(np.all(count == 2)))
    return groups


def _vertex_numbers(corners, lvert, lnor, uv):
    """For each corner (a loop), a number shared by the corners of the same vertex,
    split normal and uv: the rows of (vertex, normal, uv) sorted as integers."""
    loops, loop_of_corner = np.unique(corners, return_inverse=True)
    rows = np.empty((len(loops), 6), np.int32)
    rows[:, 0] = lvert[loops]
    # + 0.0 turns -0.0 into 0.0, which a comparison of floats holds equal too.
    rows[:, 1:4] = (lnor[loops] + np.float32(0.0)).view(np.int32)
    rows[:, 4:6] = (uv[loops] + np.float32(0.0)).view(np.int32)
    order = np.lexsort(rows.T[::-1])
    ordered = rows[order]
    new = np.ones(len(loops), bool)
    new[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    number = np.empty(len(loops), np.int64)
    number[order] = np.cumsum(new) - 1
    return number[loop_of_corner.ravel()]


def _triangles_python(me, matrix):
    """``_triangles_numpy`` for a Blender whose Python has no numpy (Debian's), in
    lists and a loop per corner."""
    tris, loops = me.loop_triangles, me.loops
    n_loops = len(loops)
    co = [0.0] * (len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    lnor = [0.0] * (n_loops * 3)
    loops.foreach_get("normal", lnor)
    lvert = [0] * n_loops
    loops.foreach_get("vertex_index", lvert)
    uv = [0.0] * (n_loops * 2)
    if me.uv_layers.active is not None:
        me.uv_layers.active.data.foreach_get("uv", uv)
    tri_loops = [0] * (len(tris) * 3)
    tris.foreach_get("loops", tri_loops)
    tri_mat = [0] * len(tris)
    tris.foreach_get("material_index", tri_mat)

    normal_matrix = matrix.to_3x3().inverted_safe().transposed()
    flip = matrix.to_3x3().determinant() < 0.0
    by_material = {}
    for t, m in enumerate(tri_mat):
        by_material.setdefault(m, []).append(t)
    groups = {}
    for mat_index, group in by_material.items():
        index_of = {}
        positions, normals, uvs, faces = [], [], [], []
        for t in group:
            corners = []
            for lo in tri_loops[3 * t : 3 * t + 3]:
                v = lvert[lo]
                n = (lnor[3 * lo], lnor[3 * lo + 1], lnor[3 * lo + 2])
                tc = (uv[2 * lo], uv[2 * lo + 1])
                key = (v, n, tc)
                i = index_of.get(key)
                if i is None:
                    i = index_of[key] = len(positions)
                    p = matrix @ Vector(co[3 * v : 3 * v + 3])
                    wn = normal_matrix @ Vector(n)
                    if wn.length_squared == 0.0:
                        wn = Vector((0.0, 0.0, 1.0))  # a degenerate face: any unit normal
                    positions.append(tuple(p))
                    normals.append(tuple(wn.normalized()))
                    uvs.append(tc)
                corners.append(i)
            faces.append((corners[0], corners[2], corners[1]) if flip else tuple(corners))
        closed = _closed([tuple(lvert[lo] for lo in tri_loops[3 * t : 3 * t + 3]) for t in group])
        groups[mat_index] = (positions, normals, uvs, faces, closed)
    return groups


def _back(positions, normals, faces):
    """The back copy of an open emitting surface: set behind it by BACK_OFFSET of its
    size, normals and winding turned."""
    size = _extent(positions)
    if np is not None and isinstance(positions, np.ndarray):
        return positions - BACK_OFFSET * size * normals, -normals, faces[:, [0, 2, 1]]
    back_pos = [tuple(p[k] - BACK_OFFSET * size * n[k] for k in range(3)) for p, n in zip(positions, normals)]
    back_nor = [tuple(-c for c in n) for n in normals]
    return back_pos, back_nor, [(a, c, b) for a, b, c in faces]


def _closed(triangles):
    """Whether triangles (vertex index triples) close up: every edge shared by two."""
    count = {}
    for a, b, c in triangles:
        for e in ((a, b), (b, c), (c, a)):
            k = (min(e), max(e))
            count[k] = count.get(k, 0) + 1
    return all(n == 2 for n in count.values())


def _extent(points):
    """The length of the diagonal of the points' bounding box (at least 1 mm)."""
    b = Bounds()
    b.add_points(points)
    return max(math.dist(b.lo, b.hi), 1e-3)


def _safe(name):
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def _unique(names, base):
    name, i = base, 1
    while name in names:
        i += 1
        name = f"{base}-{i}"
    names.add(name)
    return name


def _v(v):
    return " ".join(repr(float(c)) for c in v)
