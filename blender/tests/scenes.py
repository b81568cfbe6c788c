"""The test scenes of docs/blender.md, "Tests", built with bpy from an empty file."""

import math
import struct
import zlib

import bpy
from mathutils import Vector


def empty_scene():
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    world = bpy.data.worlds.new("black")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0
    scene.world = world
    return scene


def socket(node, name):
    """Input ``name`` of ``node`` by its Blender 3 name, also where Blender 4 renamed it."""
    from rayfile_blender.materials import _input

    return _input(node, name)


def new_material(name):
    """A material drawn by its node tree (Blender 5.0 always uses the tree and
    deprecates ``use_nodes``)."""
    mat = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    return mat


def node_material(name, kind, **inputs):
    """A material whose surface is one shader node of ``kind`` with ``inputs`` set."""
    mat = new_material(name)
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    shader = tree.nodes.new(kind)
    for key, value in inputs.items():
        socket(shader, key).default_value = value
    tree.links.new(shader.outputs[0], out.inputs["Surface"])
    return mat


def diffuse(name, rgb):
    return node_material(name, "ShaderNodeBsdfDiffuse", Color=(*rgb, 1.0))


def add_object(name, mesh, material=None, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1)):
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    obj.rotation_euler = rotation
    obj.scale = scale
    if material is not None:
        obj.data.materials.append(material)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def quad(name, corners):
    """A one-face mesh with the given four corners (its normal by their winding)."""
    me = bpy.data.meshes.new(name)
    me.from_pydata([Vector(c) for c in corners], [], [(0, 1, 2, 3)])
    uv = me.uv_layers.new()
    for loop, t in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = t
    return me


def primitive(op, **kw):
    """Mesh data made by a primitive operator, its object removed."""
    op(**kw)
    obj = bpy.context.active_object
    me = obj.data
    bpy.data.objects.remove(obj)
    return me


def camera(location, look_at, lens=35.0, fit="AUTO"):
    cam = bpy.data.cameras.new("camera")
    cam.lens = lens
    cam.sensor_fit = fit
    obj = bpy.data.objects.new("camera", cam)
    obj.location = location
    direction = Vector(look_at) - Vector(location)
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.scene.camera = obj
    return obj


def light(name, kind, location, rotation=(0, 0, 0), **props):
    data = bpy.data.lights.new(name, kind)
    for key, value in props.items():
        setattr(data, key, value)
    obj = bpy.data.objects.new(name, data)
    obj.location = location
    obj.rotation_euler = rotation
    bpy.context.scene.collection.objects.link(obj)
    return obj


def box_walls():
    """The floor, ceiling and three walls of a box room 2 wide and high, open toward
    -Y where the camera stands."""
    grey = diffuse("grey", (0.7, 0.7, 0.7))
    walls = {
        "floor": ([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], grey),
        "ceiling": ([(-1, -1, 2), (-1, 1, 2), (1, 1, 2), (1, -1, 2)], diffuse("white", (0.8, 0.8, 0.8))),
        "back": ([(-1, 1, 0), (1, 1, 0), (1, 1, 2), (-1, 1, 2)], grey),
        "left": ([(-1, -1, 0), (-1, 1, 0), (-1, 1, 2), (-1, -1, 2)], diffuse("red", (0.7, 0.12, 0.1))),
        "right": ([(1, -1, 0), (1, -1, 2), (1, 1, 2), (1, 1, 0)], diffuse("green", (0.12, 0.55, 0.15))),
    }
    for name, (corners, mat) in walls.items():
        add_object(name, quad(name, corners), mat)


def room(width=96, height=72):
    """A box room lit by a square area light in its ceiling, with a smooth subdivided
    monkey, a glass sphere, a mirror on the left wall and an open emitting strip."""
    scene = empty_scene()
    box_walls()
    monkey = add_object(
        "monkey",
        primitive(bpy.ops.mesh.primitive_monkey_add, size=1.0),
        diffuse("orange", (0.8, 0.45, 0.15)),
        location=(0.4, 0.25, 0.45),
        rotation=(math.radians(-15), 0, math.radians(-20)),
        scale=(0.4, 0.4, 0.4),
    )
    monkey.modifiers.new("subdivision", "SUBSURF").levels = 2
    for p in monkey.data.polygons:
        p.use_smooth = True
    glass = node_material(
        "glass",
        "ShaderNodeBsdfPrincipled",
        **{"Base Color": (1.0, 1.0, 1.0, 1.0), "Transmission": 1.0, "Roughness": 0.0, "IOR": 1.5},
    )
    sphere = primitive(bpy.ops.mesh.primitive_uv_sphere_add, segments=64, ring_count=32, radius=0.3)
    for p in sphere.polygons:
        p.use_smooth = True
    add_object("glass sphere", sphere, glass, location=(-0.4, -0.3, 0.3))
    mirror = node_material("mirror", "ShaderNodeBsdfGlossy", Color=(0.9, 0.9, 0.9, 1.0), Roughness=0.0)
    add_object(
        "mirror", quad("mirror", [(-0.99, -0.2, 0.5), (-0.99, 0.7, 0.5), (-0.99, 0.7, 1.4), (-0.99, -0.2, 1.4)]), mirror
    )
    glow = node_material("glow", "ShaderNodeEmission", Color=(1.0, 0.85, 0.6, 1.0), Strength=4.0)
    add_object("strip", quad("strip", [(0.3, 0.55, 1.6), (0.8, 0.55, 1.6), (0.8, 0.7, 1.6), (0.3, 0.7, 1.6)]), glow)
    light("ceiling light", "AREA", (0, 0, 1.98), shape="SQUARE", size=0.6, energy=40.0)
    camera((0, -2.8, 0.9), (0, 0, 0.55))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def many_lights(width=96, height=72):
    """The box room lit by 24 point lights of radius 3 to 7 mm and powers over a range
    of 50 through its upper part, with two boxes on the floor casting their shadows;
    the camera sees the room's lower part, below the lights. Deterministic (a fixed
    sequence of numbers places them). The format's lights are surfaces, which block
    light, Blender's are not (docs/blender.md): the lights are kept small, so that
    they hide little of one another and of the walls."""
    scene = empty_scene()
    box_walls()
    grey = diffuse("box grey", (0.6, 0.6, 0.55))
    add_object("box a", primitive(bpy.ops.mesh.primitive_cube_add, size=0.5), grey, location=(-0.4, 0.3, 0.25))
    add_object(
        "box b",
        primitive(bpy.ops.mesh.primitive_cube_add, size=0.35),
        grey,
        location=(0.45, -0.1, 0.175),
        rotation=(0, 0, math.radians(30)),
    )
    state = 12345

    def number():
        nonlocal state
        state = (state * 1103515245 + 12345) % 2**31
        return state / 2**31

    colours = [(1.0, 0.85, 0.7), (0.7, 0.8, 1.0), (1.0, 1.0, 1.0), (1.0, 0.6, 0.4)]
    for k in range(24):
        location = (-0.85 + 1.7 * number(), -0.6 + 1.45 * number(), 1.3 + 0.6 * number())
        light(
            f"point {k}",
            "POINT",
            location,
            shadow_soft_size=0.003 + 0.004 * number(),
            energy=0.5 + 24.5 * number() ** 2,
            color=colours[k % 4],
        )
    # Cycles does not show lights to camera rays (docs/blender.md): the camera sees the
    # lower part of the room only.
    camera((0, -2.8, 0.6), (0, 0.3, 0.35), lens=60.0)
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def doorway(width=96, height=72):
    """Two closed box rooms side by side, joined by a doorway in their shared wall (a
    quarter of its area), lit only by a small strong point light in the side room
    (+X): the camera, in the main room facing its back wall, sees neither the light
    nor the doorway, and nothing it sees is lit directly (the light's beam through the
    doorway falls on the floor and the front wall, out of its view); its light comes
    off the side room's walls. Diffuse walls, the main room's left wall red, two grey
    boxes. The light is 60 cm or more from every surface, twenty radii: Cycles' soft
    falloff and the format's sphere light agree there (docs/blender.md)."""
    scene = empty_scene()
    grey = diffuse("grey", (0.7, 0.7, 0.7))
    white = diffuse("white", (0.8, 0.8, 0.8))
    red = diffuse("red", (0.7, 0.12, 0.1))
    # The main room is x in [-1, 1], the side room x in [1, 2.2]; both y in [-1, 1] and
    # z in [0, 2]. The doorway: y in [-0.85, -0.15], z in [0, 1.45] of the wall x = 1.
    y0, y1, top = -0.85, -0.15, 1.45
    walls = {
        "floor": ([(-1, -1, 0), (2.2, -1, 0), (2.2, 1, 0), (-1, 1, 0)], grey),
        "ceiling": ([(-1, -1, 2), (-1, 1, 2), (2.2, 1, 2), (2.2, -1, 2)], white),
        "back": ([(-1, 1, 0), (2.2, 1, 0), (2.2, 1, 2), (-1, 1, 2)], grey),
        "front": ([(-1, -1, 0), (-1, -1, 2), (2.2, -1, 2), (2.2, -1, 0)], grey),
        "left": ([(-1, -1, 0), (-1, 1, 0), (-1, 1, 2), (-1, -1, 2)], red),
        "far": ([(2.2, -1, 0), (2.2, -1, 2), (2.2, 1, 2), (2.2, 1, 0)], grey),
        # The shared wall, around the doorway.
        "shared front": ([(1, -1, 0), (1, -1, 2), (1, y0, 2), (1, y0, 0)], grey),
        "shared back": ([(1, y1, 0), (1, y1, 2), (1, 1, 2), (1, 1, 0)], grey),
        "lintel": ([(1, y0, top), (1, y0, 2), (1, y1, 2), (1, y1, top)], grey),
    }
    for name, (corners, mat) in walls.items():
        add_object(name, quad(name, corners), mat)
    box = diffuse("box grey", (0.6, 0.6, 0.55))
    add_object("box a", primitive(bpy.ops.mesh.primitive_cube_add, size=0.5), box, location=(-0.45, 0.35, 0.25))
    add_object(
        "box b",
        primitive(bpy.ops.mesh.primitive_cube_add, size=1.0),
        box,
        location=(0.45, 0.45, 0.4),
        rotation=(0, 0, math.radians(25)),
        scale=(0.35, 0.35, 0.8),
    )
    light("bulb", "POINT", (1.6, 0.4, 1.3), shadow_soft_size=0.03, energy=300.0, color=(1.0, 0.9, 0.75))
    camera((-0.2, -0.95, 1.1), (0.05, 1.0, 0.6), lens=20.0)
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def pattern_png(path, size=64):
    """Write an 8-bit sRGB PNG of smooth waves of colour, different along u and v (so
    that a flipped or turned texture shows), without any imaging library.

    Smooth, because Cycles interpolates 8-bit sRGB textures before decoding them and
    the renderer after: where neighbouring texels differ much (magnified sharp edges)
    the two differ, and the test holds the renderers to each other where the scene
    means the same for both (docs/blender.md, "Textures")."""
    rows = []
    for y in range(size):
        row = bytearray([0])
        v = 1.0 - (y + 0.5) / size  # PNG rows run top to bottom; v = 0 is the bottom
        for x in range(size):
            u = (x + 0.5) / size
            rgb = (
                0.55 + 0.4 * math.sin(2 * math.pi * 2 * u),
                0.5 + 0.35 * math.sin(2 * math.pi * (u + 3 * v)),
                0.15 + 0.7 * v,
            )
            row += bytes(round(255 * c) for c in rgb)
        rows.append(bytes(row))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(b"".join(rows))) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def textured_plane(texture_path, width=96, height=72):
    """A textured plane and a grey box under a point light, seen with depth of field."""
    scene = empty_scene()
    pattern_png(texture_path)
    mat = new_material("waves")
    tree = mat.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(texture_path)
    tree.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    add_object("plane", quad("plane", [(-1.5, -1.5, 0), (1.5, -1.5, 0), (1.5, 1.5, 0), (-1.5, 1.5, 0)]), mat)
    box = primitive(bpy.ops.mesh.primitive_cube_add, size=0.4)
    add_object("box", box, diffuse("grey", (0.6, 0.6, 0.6)), location=(-0.2, 0.1, 0.2), rotation=(0, 0, 0.5))
    light("bulb", "POINT", (0.4, 0.3, 1.4), energy=60.0, shadow_soft_size=0.1)
    cam = camera((0, -2.4, 1.7), (0, 0, 0)).data
    # A wide aperture focused on the box: the plane blurs in front and behind.
    cam.dof.use_dof = True
    cam.dof.focus_object = bpy.data.objects["box"]
    cam.dof.aperture_fstop = 0.8
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def emitters(width=64, height=48):
    """Emissive meshes only: an open panel seen from its back, its front lighting a
    wall, and a closed emitting cube, over a grey floor."""
    scene = empty_scene()
    grey = diffuse("grey", (0.6, 0.6, 0.6))
    add_object("floor", quad("floor", [(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)]), grey)
    add_object("wall", quad("wall", [(-2, 1, 0), (2, 1, 0), (2, 1, 2), (-2, 1, 2)]), grey)
    warm = node_material("warm", "ShaderNodeEmission", Color=(1.0, 0.7, 0.4, 1.0), Strength=3.0)
    # Wound so that its normal points to +Y, at the wall: the camera sees its back.
    add_object("panel", quad("panel", [(-0.9, 0.6, 0.3), (-0.9, 0.6, 1.1), (-0.1, 0.6, 1.1), (-0.1, 0.6, 0.3)]), warm)
    cool = node_material("cool", "ShaderNodeEmission", Color=(0.4, 0.6, 1.0, 1.0), Strength=2.0)
    add_object("cube", primitive(bpy.ops.mesh.primitive_cube_add, size=0.4), cool, location=(0.7, 0.0, 0.2))
    camera((0, -3.2, 1.0), (0, 0.5, 0.5))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene


def unsupported():
    """A scene of everything the format cannot hold, each named for its warning."""
    scene = room(32, 24)
    bpy.data.objects.remove(bpy.data.objects["strip"])
    # A world of more than one colour: a gradient drives its background.
    bg = scene.world.node_tree.nodes["Background"]
    bg.inputs["Strength"].default_value = 1.0
    gradient = scene.world.node_tree.nodes.new("ShaderNodeTexGradient")
    scene.world.node_tree.links.new(gradient.outputs["Color"], bg.inputs["Color"])
    light("the sun", "SUN", (0, 0, 5), energy=3.0)
    spot = light("the spot", "SPOT", (0.5, -0.5, 1.8), energy=20.0, spot_size=0.6, shadow_soft_size=0.25)
    if hasattr(spot, "light_linking"):  # Blender 4.0 on: the spot lights only the walls
        walls = bpy.data.collections.new("walls")
        walls.objects.link(bpy.data.objects["floor"])
        spot.light_linking.receiver_collection = walls
    light("tiny point", "POINT", (0.0, 0.5, 1.5), energy=5.0, shadow_soft_size=0.0)
    light("narrow area", "AREA", (0.5, 0.5, 1.9), shape="DISK", size=0.2, energy=5.0, spread=math.radians(60))
    # A cube of smoke: a volume shader on its material.
    fog = new_material("fog")
    tree = fog.node_tree
    tree.nodes.remove(tree.nodes["Principled BSDF"])
    vol = tree.nodes.new("ShaderNodeVolumePrincipled")
    tree.links.new(vol.outputs[0], tree.nodes["Material Output"].inputs["Volume"])
    add_object("smoke", primitive(bpy.ops.mesh.primitive_cube_add, size=0.3), fog, location=(0.6, -0.6, 1.2))
    # A mix shader and a noise texture on a base colour.
    mixed = new_material("mixed")
    tree = mixed.node_tree
    principled = tree.nodes["Principled BSDF"]
    noise = tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(noise.outputs["Color"], principled.inputs["Base Color"])
    socket(principled, "Subsurface").default_value = 0.5
    mix = tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(principled.outputs[0], mix.inputs[1])
    tree.links.new(tree.nodes.new("ShaderNodeBsdfTranslucent").outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["Material Output"].inputs["Surface"])
    add_object("blob", primitive(bpy.ops.mesh.primitive_ico_sphere_add, radius=0.2), mixed, location=(0.5, 0.0, 1.0))
    # A text object (meshed, fine) and a shader the format has no lobe for.
    text = bpy.data.curves.new("label", "FONT")
    text.body = "Ray"
    text.size = 0.2
    label = add_object("label", text, node_material("toon", "ShaderNodeBsdfToon"), location=(-0.5, 0.5, 0.05))
    label.visible_shadow = False
    cam = scene.camera.data
    cam.shift_x = 0.05
    cam.dof.use_dof = True
    cam.dof.focus_distance = 2.5
    cam.dof.aperture_fstop = 2.8
    cam.dof.aperture_blades = 6
    return scene


def world_lit(width=48, height=36):
    """A floor, a smooth monkey and a box under a sky of one colour, nothing else."""
    scene = empty_scene()
    bg = scene.world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.5, 0.65, 0.9, 1.0)
    bg.inputs["Strength"].default_value = 1.5
    grey = diffuse("grey", (0.6, 0.6, 0.6))
    add_object("floor", quad("floor", [(-3, -3, 0), (3, -3, 0), (3, 3, 0), (-3, 3, 0)]), grey)
    monkey = add_object(
        "monkey",
        primitive(bpy.ops.mesh.primitive_monkey_add, size=1.0),
        diffuse("orange", (0.8, 0.45, 0.15)),
        location=(0.3, 0.2, 0.5),
        rotation=(math.radians(-15), 0, math.radians(-20)),
        scale=(0.5, 0.5, 0.5),
    )
    for p in monkey.data.polygons:
        p.use_smooth = True
    box = primitive(bpy.ops.mesh.primitive_cube_add, size=0.5)
    add_object("box", box, diffuse("red", (0.7, 0.12, 0.1)), location=(-0.6, -0.1, 0.25), rotation=(0, 0, 0.4))
    camera((0, -3.0, 1.4), (0, 0, 0.35))
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    return scene
