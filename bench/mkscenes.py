"""Benchmark and test scenes that are generated rather than stored.

usage: python3 bench/mkscenes.py {objects,many-lights,mesh-light,corridor,doorway,gap,wide,cove,bunny,ogre} OUT.ray
           [WIDTH HEIGHT]

`objects`: the Cornell room of `cornell-mesh.ray` (walls and ceiling light as
triangles) with 35 small meshes on its floor, loaded by `#mesh` from two OBJ files
written beside OUT.ray (an icosphere of 320 triangles with vertex normals, and a cube of
quads) and placed by `#translate`, in six diffuse materials. Many small shapes of a few
hundred triangles each, several materials: the kind of scene the fixed benchmarks do
not cover.

`many-lights`: the same room without its ceiling light, lit by 24 small lights of
powers over a range of 30: 12 spheres and 12 triangles, near the walls, the ceiling and
in the air, with two diffuse boxes on the floor casting their shadows.

`mesh-light`: the same room lit by a torus of 960 triangles under `#meshlight` (an OBJ
file written beside OUT.ray), floating above the floor, and a dim ceiling light.

`corridor`: a corridor 13 units long seen from one end, lit by 16 small square lights
along its ceiling (32 emitting triangles): where choosing lights by power sends most
samples to lights far from the point lit.

`doorway`: the room with its right wall white and 0.2 thick, through which a doorway
(0.6 wide, 1.55 high: 23% of the wall) opens into a closed side room 1.2 wide, lit only by
one sphere light of radius 0.07 in the side room's front corner by the shared wall, with
a tall white box and a low ochre one on the main room's floor. The camera does not see the
light, and the wall's thickness hides the whole main room from it (only the doorway's
far jamb and the bit of the side room seen through the doorway are lit directly): shadow
rays from the main room never reach the light, and its light gets there only after
bouncing off the side room's walls and through the doorway.

`gap`, `wide`: the same two rooms joined otherwise, with other boxes. `gap`: a gap 0.2
wide and 1.8 high, the light (radius 0.06) low in the side room's far back corner, so
that a streak of its light falls through the gap into the main room. `wide`: a doorway
0.7 wide and 1.3 high near the front, the light (radius 0.05) high at the side room's
back, lighting a patch of the main room's floor directly.

`cove`: the room without its ceiling light, lit by a sphere light (radius 0.05) hidden
on a ledge along the top of the back wall, behind a valance that rises above it (cove
lighting): the light reaches the room only off the ceiling and the walls above the
valance, and all that the camera sees below the valance is lit indirectly.

`bunny`, `ogre`: the lit room around one real model from bench/models (the scanned
Stanford Bunny, 69,451 triangles; the modelled Ogre, 124,008 triangles), scaled to
stand 1.1 units tall on the floor in the middle, flat-shaded and diffuse white,
loaded by `#mesh` from a binary PLY written beside OUT.ray (the format has no scale).

WIDTH and HEIGHT (default 320 240) set `#resolution`. Deterministic: the same files
every time."""
import math
import os
import struct
import sys

HERE = os.path.dirname(os.path.abspath(__file__))

ROOM = """#resolution 320 240
#SW 4
#SH 4
#N 4
#camera 0 0 3.9  0 0 -1  0 1 0  0.343024
"""

# (diffuse rgb, emitted rgb): white, red, green walls; the light; then the objects' colours.
MATERIALS = [((0.8, 0.8, 0.8), (0, 0, 0)), ((0.57, 0.043, 0.044), (0, 0, 0)),
             ((0.105, 0.378, 0.076), (0, 0, 0)), ((0, 0, 0), (17, 12, 4)),
             ((0.75, 0.6, 0.1), (0, 0, 0)), ((0.1, 0.2, 0.7), (0, 0, 0)),
             ((0.35, 0.35, 0.35), (0, 0, 0)), ((0.8, 0.35, 0.1), (0, 0, 0)),
             ((0.45, 0.15, 0.55), (0, 0, 0))]
OBJECT_MATERIALS = [0, 4, 5, 6, 7, 8]

# Faces of the room: material, four corners, normal.
WALLS = [(0, [(-1, -1, -1), (-1, -1, 1), (1, -1, 1), (1, -1, -1)], (0, 1, 0)),
         (0, [(-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1)], (0, -1, 0)),
         (0, [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1)], (0, 0, 1)),
         (1, [(-1, -1, -1), (-1, 1, -1), (-1, 1, 1), (-1, -1, 1)], (1, 0, 0)),
         (2, [(1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1)], (-1, 0, 0))]
LIGHT = [(-0.25, 0.99, -0.2), (0.25, 0.99, -0.2), (0.25, 0.99, 0.2), (-0.25, 0.99, 0.2)]


def material(diffuse, emitted):
    d = ' '.join('%g' % c for c in diffuse)
    e = ' '.join('%g' % c for c in emitted)
    return '#material\n  %s 0 0 0 0\n  %s\n  %s 0 0 0 0\n  0 0 0 0 0 0 0\n  0 1 -1\n' % (d, e, d)


def icosphere(subdivisions):
    """Unit icosphere: vertices and triangles, counter-clockwise seen from outside."""
    t = (1 + math.sqrt(5)) / 2
    verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
             (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    verts = [tuple(c / math.sqrt(sum(x * x for x in v)) for c in v) for v in verts]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
             (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
             (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        middle = {}

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in middle:
                m = [(p + q) / 2 for p, q in zip(verts[a], verts[b])]
                n = math.sqrt(sum(x * x for x in m))
                verts.append(tuple(x / n for x in m))
                middle[key] = len(verts) - 1
            return middle[key]
        new = []
        for a, b, c in faces:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return verts, faces


def sphere_obj(radius):
    verts, faces = icosphere(2)
    lines = ['# icosphere, %d triangles' % len(faces)]
    lines += ['v %.6f %.6f %.6f' % tuple(radius * c for c in v) for v in verts]
    lines += ['vn %.6f %.6f %.6f' % v for v in verts]
    lines += ['f %d//%d %d//%d %d//%d' % (a + 1, a + 1, b + 1, b + 1, c + 1, c + 1) for a, b, c in faces]
    return '\n'.join(lines) + '\n'


def cube_obj(half):
    lines = ['# cube of quads']
    lines += ['v %g %g %g' % (x * half, y * half, z * half)
              for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    # Corners numbered 1 + 4x + 2y + z; each face counter-clockwise seen from outside.
    for f in [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]:
        lines.append('f %d %d %d %d' % f)
    return '\n'.join(lines) + '\n'


def room(text, lit=True):
    """The room's walls (and, if `lit`, its ceiling light) appended to `text`, as
    triangles; returns the next vertex and shape numbers."""
    vertex, shape = 0, 0
    for m, corners, n in WALLS + ([(3, LIGHT, (0, -1, 0))] if lit else []):
        uvs = [(0, 0), (1, 0), (1, 1), (0, 1)]
        for c, uv in zip(corners, uvs):
            text.append('#vertex %g %g %g  %g %g %g  %g %g\n' % (c + n + uv))
        kind = '#shape_trianglelight' if m >= 3 else '#shape_triangle'
        text.append('%s %d %d %d %d 0\n' % (kind, m, vertex, vertex + 1, vertex + 2))
        text.append('%s %d %d %d %d 0\n' % (kind, m, vertex, vertex + 2, vertex + 3))
        vertex, shape = vertex + 4, shape + 2
    return vertex, shape


def objects(out):
    base = os.path.dirname(os.path.abspath(out))
    radius, half = 0.09, 0.075
    with open(os.path.join(base, 'objects-sphere.obj'), 'w') as f:
        f.write(sphere_obj(radius))
    with open(os.path.join(base, 'objects-cube.obj'), 'w') as f:
        f.write(cube_obj(half))
    text = [ROOM] + [material(d, e) for d, e in MATERIALS]
    _, shape = room(text)
    k = 0
    for row in range(5):
        for col in range(7):
            x, z = -0.78 + 0.26 * col, -0.75 + 0.3 * row + (0.08 if col % 2 else 0)
            sphere = (row + col) % 2 == 0
            lift = radius if sphere else half
            mat = OBJECT_MATERIALS[k % len(OBJECT_MATERIALS)]
            name, smooth = ('objects-sphere.obj', 1) if sphere else ('objects-cube.obj', 0)
            text.append('#mesh %s %d %d\n' % (name, mat, smooth))
            text.append('#translate %d %g %g %g\n' % (shape, x, -1 + lift, z))
            shape, k = shape + 1, k + 1
    with open(out, 'w') as f:
        f.write(''.join(text))


def many_lights(out):
    # Materials: the room's three, then 24 emitters of radiance over a range of 30.
    mats = MATERIALS[:3]
    lights = []
    for k in range(24):
        # A golden-angle spiral of positions through the room, some near the walls.
        t = (k + 0.5) / 24
        phi = k * 2.399963
        r = 0.35 + 0.5 * ((k * 7) % 24) / 24
        pos = (r * math.cos(phi), -0.75 + 1.6 * t, r * math.sin(phi) * 0.9 - 0.05)
        power = 0.3 + 9.0 * ((k * 11) % 24) / 23
        colour = [(1.0, 0.85, 0.6), (0.7, 0.85, 1.0), (1.0, 1.0, 1.0)][k % 3]
        size = 0.025 + 0.035 * ((k * 5) % 24) / 23
        lights.append((pos, size, tuple(c * power for c in colour)))
        mats.append(((0, 0, 0), tuple(c * power / (size * size * 400) for c in colour)))
    text = [ROOM] + [material(d, e) for d, e in mats]
    vertex, shape = room(text, lit=False)
    for k, (pos, size, _) in enumerate(lights):
        m = 3 + k
        if k % 2 == 0:
            text.append('#shape_spherelight %d %g %g %g %g\n' % ((m,) + pos + (size,)))
        else:
            # An equilateral triangle facing the room's centre.
            c = pos
            to = [-x for x in c]
            n = math.sqrt(sum(x * x for x in to)) or 1.0
            w = [x / n for x in to]
            a = [0.0, 1.0, 0.0] if abs(w[1]) < 0.9 else [1.0, 0.0, 0.0]
            u = [a[1] * w[2] - a[2] * w[1], a[2] * w[0] - a[0] * w[2], a[0] * w[1] - a[1] * w[0]]
            un = math.sqrt(sum(x * x for x in u))
            u = [x / un for x in u]
            v = [w[1] * u[2] - w[2] * u[1], w[2] * u[0] - w[0] * u[2], w[0] * u[1] - w[1] * u[0]]
            s = size * 2.2
            corners = []
            for j in range(3):
                ang = 2 * math.pi * j / 3
                corners.append(tuple(c[i] + s * (math.cos(ang) * u[i] + math.sin(ang) * v[i]) for i in range(3)))
            # Wound so that (v1 - v0) x (v2 - v0) points along w, toward the centre.
            e1 = [corners[1][i] - corners[0][i] for i in range(3)]
            e2 = [corners[2][i] - corners[0][i] for i in range(3)]
            cr = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]]
            if sum(cr[i] * w[i] for i in range(3)) < 0:
                corners = [corners[0], corners[2], corners[1]]
            for cc in corners:
                text.append('#vertex %g %g %g  %g %g %g  0 0\n' % (cc + tuple(w)))
            text.append('#shape_trianglelight %d %d %d %d 0\n' % (m, vertex, vertex + 1, vertex + 2))
            vertex += 3
        shape += 1
    for centre, size in [((-0.4, -0.7, -0.3), (0.5, 0.6, 0.5)), ((0.45, -0.8, 0.25), (0.45, 0.4, 0.45))]:
        text.append('#shape_box 0 %g %g %g %g %g %g\n' % (centre + size))
        shape += 1
    with open(out, 'w') as f:
        f.write(''.join(text))


def torus_obj(major, minor, rings, sides):
    """A torus about the y axis: rings x sides quads, split in two triangles each."""
    lines = ['# torus, %d triangles' % (2 * rings * sides)]
    for i in range(rings):
        a = 2 * math.pi * i / rings
        for j in range(sides):
            b = 2 * math.pi * j / sides
            r = major + minor * math.cos(b)
            lines.append('v %.6f %.6f %.6f' % (r * math.cos(a), minor * math.sin(b), r * math.sin(a)))
    for i in range(rings):
        for j in range(sides):
            v00 = i * sides + j + 1
            v01 = i * sides + (j + 1) % sides + 1
            v10 = ((i + 1) % rings) * sides + j + 1
            v11 = ((i + 1) % rings) * sides + (j + 1) % sides + 1
            # Counter-clockwise seen from outside.
            lines.append('f %d %d %d' % (v00, v01, v11))
            lines.append('f %d %d %d' % (v00, v11, v10))
    return '\n'.join(lines) + '\n'


def mesh_light(out):
    base = os.path.dirname(os.path.abspath(out))
    with open(os.path.join(base, 'mesh-light-torus.obj'), 'w') as f:
        f.write(torus_obj(0.42, 0.07, 24, 20))
    mats = MATERIALS[:3] + [((0, 0, 0), (1.2, 0.9, 0.6)), ((0, 0, 0), (2.0, 3.5, 6.0))]
    text = [ROOM] + [material(d, e) for d, e in mats]
    vertex, shape = room(text, lit=True)
    text.append('#meshlight mesh-light-torus.obj 4 0\n')
    text.append('#translate %d 0 -0.45 -0.1\n' % shape)
    shape += 1
    text.append('#shape_box 0 0 -0.85 -0.1 0.3 0.3 0.3\n')
    with open(out, 'w') as f:
        f.write(''.join(text))


def read_ply(path):
    """Vertices and triangles of a binary little-endian PLY of float x, y, z and
    uchar-counted int triangles, as bench/models holds."""
    with open(path, 'rb') as f:
        data = f.read()
    end = data.index(b'end_header\n') + len(b'end_header\n')
    header = data[:end].decode().split('\n')
    nv = next(int(l.split()[2]) for l in header if l.startswith('element vertex'))
    nf = next(int(l.split()[2]) for l in header if l.startswith('element face'))
    verts = list(struct.iter_unpack('<3f', data[end:end + 12 * nv]))
    faces = [t[1:] for t in struct.iter_unpack('<B3i', data[end + 12 * nv:end + 12 * nv + 13 * nf])]
    return verts, faces


def write_ply(path, verts, faces):
    head = ('ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\n'
            'property float y\nproperty float z\nelement face %d\n'
            'property list uchar int vertex_indices\nend_header\n') % (len(verts), len(faces))
    with open(path, 'wb') as f:
        f.write(head.encode())
        f.write(b''.join(struct.pack('<3f', *v) for v in verts))
        f.write(b''.join(struct.pack('<B3i', 3, *t) for t in faces))


def model(name, height=1.1):
    """A scene maker for the room around model NAME of bench/models."""
    def make(out):
        verts, faces = read_ply(os.path.join(HERE, 'models', name + '.ply'))
        lo = [min(v[a] for v in verts) for a in range(3)]
        hi = [max(v[a] for v in verts) for a in range(3)]
        k = height / (hi[1] - lo[1])
        centre = [(lo[a] + hi[a]) / 2 for a in range(3)]
        placed = [((v[0] - centre[0]) * k, (v[1] - lo[1]) * k - 1, (v[2] - centre[2]) * k) for v in verts]
        base = os.path.dirname(os.path.abspath(out))
        write_ply(os.path.join(base, name + '-placed.ply'), placed, faces)
        text = [ROOM] + [material(d, e) for d, e in MATERIALS[:4]]  # white, red, green, the light
        room(text)
        text.append('#mesh %s-placed.ply 0 0\n' % name)
        with open(out, 'w') as f:
            f.write(''.join(text))
    return make


def corridor(out):
    """A corridor 2 wide and high and 13 long, seen from one end, lit by 16 small square
    lights along its ceiling: most lights are far from most of what the camera sees."""
    length = 12.0
    text = ['#resolution 320 240\n#SW 4\n#SH 4\n#N 4\n#camera 0 0 0.9  0 0 -1  0 1 0  0.5\n']
    for d, e in [((0.8, 0.8, 0.8), (0, 0, 0)), ((0.57, 0.043, 0.044), (0, 0, 0)),
                 ((0.105, 0.378, 0.076), (0, 0, 0)), ((0, 0, 0), (30, 30, 30))]:
        text.append(material(d, e))
    z0, z1 = -length, 1.0
    # Material, corners (counter-clockwise seen from inside), normal.
    faces = [(0, [(-1, -1, z1), (1, -1, z1), (1, -1, z0), (-1, -1, z0)], (0, 1, 0)),
             (0, [(-1, 1, z0), (1, 1, z0), (1, 1, z1), (-1, 1, z1)], (0, -1, 0)),
             (1, [(-1, -1, z0), (-1, 1, z0), (-1, 1, z1), (-1, -1, z1)], (1, 0, 0)),
             (2, [(1, -1, z1), (1, 1, z1), (1, 1, z0), (1, -1, z0)], (-1, 0, 0)),
             (0, [(-1, -1, z0), (1, -1, z0), (1, 1, z0), (-1, 1, z0)], (0, 0, 1)),
             (0, [(-1, -1, z1), (-1, 1, z1), (1, 1, z1), (1, -1, z1)], (0, 0, -1))]
    n, h = 16, 0.12
    for k in range(n):
        z = 0.5 - (length - 0.5) * k / (n - 1)
        faces.append((3, [(-h, 0.98, z - h), (h, 0.98, z - h), (h, 0.98, z + h), (-h, 0.98, z + h)], (0, -1, 0)))
    vertex = 0
    for m, corners, normal in faces:
        for c in corners:
            text.append('#vertex %g %g %g  %g %g %g  0 0\n' % (tuple(c) + normal))
        kind = '#shape_trianglelight' if m == 3 else '#shape_triangle'
        text.append('%s %d %d %d %d 0\n' % (kind, m, vertex, vertex + 1, vertex + 2))
        text.append('%s %d %d %d %d 0\n' % (kind, m, vertex, vertex + 2, vertex + 3))
        vertex += 4
    with open(out, 'w') as f:
        f.write(''.join(text))


def doorway(out):
    """The Cornell room lit only through a doorway from a side room, by one small sphere
    light there that neither the camera nor any surface of the main room sees, but for
    the far jamb of the doorway."""
    # Radius 0.07, in the side room's front corner by the shared wall, 0.13 from it and
    # from the slab, above the lintel: seen from there the doorway is so oblique that the
    # wall's thickness hides all of the main room.
    two_rooms(out, (1.2, 2.4, -0.85, -0.25, 0.55, 0.85), (1.4, 0.75, 0.65, 0.07),
              [(0, -0.35, -0.4, -0.35, 0.55, 1.2, 0.55), (3, 0.4, -0.7, 0.3, 0.55, 0.6, 0.55)])


def gap(out):
    """The two rooms of `doorway` joined by a narrow, tall gap instead, the light low in
    the side room's far back corner: a streak of its light falls through the gap."""
    two_rooms(out, (1.2, 2.6, -0.7, -0.5, 0.8, 0.85), (2.3, -0.6, -0.85, 0.06),
              [(3, -0.4, -0.6, 0.1, 0.5, 0.8, 0.5), (0, 0.3, -0.8, -0.5, 0.4, 0.4, 0.4)])


def wide(out):
    """The two rooms of `doorway` joined by a wide, low doorway near the front, the light
    high at the side room's back: a patch of the main room's floor lit directly."""
    two_rooms(out, (1.15, 2.2, -0.2, 0.5, 0.3, 0.85), (1.9, 0.85, -0.85, 0.05),
              [(0, -0.5, -0.5, -0.5, 0.6, 1.0, 0.6), (3, 0.5, -0.75, 0.0, 0.4, 0.5, 0.4)])


def cove(out):
    """The Cornell room without its ceiling light, lit by a sphere light hidden in a
    cove: on a ledge along the top of the back wall, behind a valance that rises above
    the light, so that its light reaches the room only off the ceiling and the walls
    above the valance's height, spread over the whole ceiling."""
    text = [ROOM]
    # The room's white, red and green; a strong light; the low box's ochre.
    for d, e in MATERIALS[:3] + [((0, 0, 0), (400, 340, 240)), MATERIALS[4]]:
        text.append(material(d, e))
    room(text, lit=False)
    # The ledge (y 0.52 to 0.58, z -1 to -0.6), the valance at its front edge up to
    # y 0.8, and the light on the ledge behind it.
    text.append('#shape_box 0 0 0.55 -0.8 2 0.06 0.4\n')
    text.append('#shape_box 0 0 0.66 -0.58 2 0.28 0.04\n')
    text.append('#shape_spherelight 3 0 0.68 -0.83 0.05\n')
    for b in [(0, -0.35, -0.4, -0.35, 0.55, 1.2, 0.55), (4, 0.4, -0.7, 0.3, 0.55, 0.6, 0.55)]:
        text.append('#shape_box %d %g %g %g %g %g %g\n' % b)
    with open(out, 'w') as f:
        f.write(''.join(text))


def two_rooms(out, walls, light, boxes):
    """The Cornell room beside a side room, joined by a doorway, lit by one sphere light
    (x, y, z, radius) in the side room; `boxes` are (material, centre, size)."""
    text = [ROOM]
    # White and red walls; the light; the low box's ochre.
    for d, e in [((0.8, 0.8, 0.8), (0, 0, 0)), ((0.57, 0.043, 0.044), (0, 0, 0)),
                 ((0, 0, 0), (1000, 850, 600)), ((0.75, 0.6, 0.1), (0, 0, 0))]:
        text.append(material(d, e))
    # The main room, -1 <= x, y, z <= 1, is open at z = 1 towards the camera. The wall it
    # shares with the side room fills 1 <= x <= x1, with the doorway z0 <= z <= z1,
    # y <= top through it. The side room, x1 <= x <= x2, z <= zf, is closed at the
    # front by a slab (a box) out to z = 1, so that what the camera sees of it from
    # outside is a solid: a ray that grazes an edge there finds no lit side behind it.
    x1, x2, z0, z1, top, zf = walls

    def rect(m, axis, c, u, v, facing):
        """The rectangle at coordinate `axis` = c, over ranges u and v of the next two
        axes in cyclic order, its normal along +axis (facing 1) or -axis (facing -1)."""
        corners = []
        for a, b in [(u[0], v[0]), (u[1], v[0]), (u[1], v[1]), (u[0], v[1])]:
            p = [0.0, 0.0, 0.0]
            p[axis], p[(axis + 1) % 3], p[(axis + 2) % 3] = c, a, b
            corners.append(tuple(p))
        n = [0, 0, 0]
        n[axis] = facing
        return m, corners if facing > 0 else corners[::-1], tuple(n)

    X, Y, Z = 0, 1, 2
    faces = [rect(0, Y, -1, (-1, 1), (-1, x2), 1),       # floor of both rooms
             rect(0, Y, 1, (-1, 1), (-1, x2), -1),       # ceiling of both rooms
             rect(0, Z, -1, (-1, x2), (-1, 1), 1),       # back wall of both rooms
             rect(1, X, -1, (-1, 1), (-1, 1), 1),        # main room's left wall, red
             rect(0, X, x2, (-1, 1), (-1, zf), -1)]      # side room's far wall
    for x, facing in [(1, -1), (x1, 1)]:                 # the shared wall's two faces
        faces += [rect(0, X, x, (-1, 1), (-1, z0), facing),
                  rect(0, X, x, (-1, 1), (z1, zf), facing),
                  rect(0, X, x, (top, 1), (z0, z1), facing)]
    faces += [rect(0, Z, z0, (1, x1), (-1, top), 1),     # the doorway's jambs
              rect(0, Z, z1, (1, x1), (-1, top), -1),
              rect(0, Y, top, (z0, z1), (1, x1), -1)]    # and its lintel
    vertex = 0
    for m, corners, normal in faces:
        for c in corners:
            text.append('#vertex %g %g %g  %g %g %g  0 0\n' % (tuple(c) + normal))
        text.append('#shape_triangle %d %d %d %d 0\n' % (m, vertex, vertex + 1, vertex + 2))
        text.append('#shape_triangle %d %d %d %d 0\n' % (m, vertex, vertex + 2, vertex + 3))
        vertex += 4
    # The slab: the side room's front wall, and the main room's right wall for z > zf.
    text.append('#shape_box 0 %g 0 %g %g 2 %g\n' % ((1 + x2) / 2, (zf + 1) / 2, x2 - 1, 1 - zf))
    text.append('#shape_spherelight 2 %g %g %g %g\n' % light)
    for b in boxes:
        text.append('#shape_box %d %g %g %g %g %g %g\n' % b)
    with open(out, 'w') as f:
        f.write(''.join(text))


SCENES = {'objects': objects, 'many-lights': many_lights, 'mesh-light': mesh_light, 'corridor': corridor,
          'doorway': doorway, 'gap': gap, 'wide': wide, 'cove': cove, 'bunny': model('stanford-bunny'), 'ogre': model('ogre')}

if __name__ == '__main__':
    if len(sys.argv) not in (3, 5) or sys.argv[1] not in SCENES:
        sys.exit('usage: mkscenes.py {%s} OUT.ray [WIDTH HEIGHT]' % ','.join(SCENES))
    SCENES[sys.argv[1]](sys.argv[2])
    if len(sys.argv) == 5:
        with open(sys.argv[2]) as f:
            text = f.read().replace('#resolution 320 240', '#resolution %s %s' % (sys.argv[3], sys.argv[4]), 1)
        with open(sys.argv[2], 'w') as f:
            f.write(text)
