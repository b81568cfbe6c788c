"""The add-on's Blender side: render properties, preferences, the export operator
and menu entry, the render panel, and their registration."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from . import engine, export

INTEGRATORS = [
    ("regular", "Regular", "Path tracing with next-event estimation and MIS"),
    ("bidirectional", "Bidirectional", "Bidirectional path tracing"),
    ("backward", "Backward", "Light paths into depositories, looked up by the camera"),
    ("backandreg", "Backward and regular", "Caustic depositories plus regular path tracing"),
]

LIGHT_SAMPLERS = [
    ("auto", "Auto", "The light tree where it pays (many emitters, mesh lights), by power elsewhere"),
    ("power", "Power", "Each light by its power, a mesh light's triangles by area"),
    ("tree", "Light Tree", "A light tree over every emitter, weighed by what each can send to the point lit"),
]

GUIDING_MODES = [
    ("auto", "Auto", "On where most of the direct light at the surfaces the camera sees is blocked"),
    ("on", "On", "A share of the bounces drawn from the incident light learned from the first passes"),
    ("off", "Off", "Every bounce drawn by the material"),
]


class RayfileSceneProperties(bpy.types.PropertyGroup):
    """The render properties of the Rayfile engine, also what the export writes."""

    samples: IntProperty(name="Samples", description="Samples per pixel (#N)", default=64, min=1, soft_max=4096)
    integrator: EnumProperty(name="Integrator", items=INTEGRATORS, default="regular")
    light_sampler: EnumProperty(
        name="Light Sampler",
        description="How next-event estimation chooses a light (--light-sampler)",
        items=LIGHT_SAMPLERS,
        default="auto",
    )
    guiding: EnumProperty(
        name="Guiding",
        description=(
            "Path guiding for the regular integrator: a share of bounces drawn from distributions of incident"
            " light learned from the render's first passes; Auto turns it on where most of the direct light"
            " at the surfaces the camera sees is blocked (--guiding)"
        ),
        items=GUIDING_MODES,
        default="auto",
    )
    max_depth: IntProperty(
        name="Max Depth",
        description="Largest number of scattering events of a path; Cycles' Max Bounces + 1",
        default=16,
        min=1,
        max=1024,
    )
    time_limit: FloatProperty(
        name="Time Limit",
        description="Stop after about this many seconds (0: none)",
        default=0.0,
        min=0.0,
        unit="TIME_ABSOLUTE",
    )
    denoise: BoolProperty(name="Denoise", description="Denoise with Open Image Denoise 2", default=False)
    seed: IntProperty(name="Seed", default=0, min=0)
    threads: IntProperty(name="Threads", description="Worker threads (0: every core)", default=0, min=0)
    depository_size: IntProperty(
        name="Depository Size",
        description="Texels across each shape's depository (backward integrators)",
        default=128,
        min=1,
    )
    light_paths: IntProperty(
        name="Light Paths", description="Light paths per light (backward integrators)", default=1000000, min=1
    )
    use_module: BoolProperty(
        name="Use Python Module",
        description="Render through the rayfile Python module when Blender's Python can import it",
        default=True,
    )


class RayfilePreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    rayfile_command: StringProperty(
        name="rayfile command",
        description="The rayfile program, used where the Python module is not importable",
        default="rayfile",
        subtype="FILE_PATH",
    )

    def draw(self, context):
        self.layout.prop(self, "rayfile_command")
        module = engine.find_module()
        self.layout.label(text="Python module: " + ("found" if module else "not importable; the command is used"))


class EXPORT_SCENE_OT_rayfile(bpy.types.Operator, ExportHelper):
    """Export the scene to a Rayfile scene, its meshes as PLY files beside it"""

    bl_idname = "export_scene.rayfile"
    bl_label = "Export Rayfile"
    filename_ext = ".ray"
    filter_glob: StringProperty(default="*.ray", options={"HIDDEN"})

    def execute(self, context):
        depsgraph = context.evaluated_depsgraph_get()
        result = export.export(depsgraph, self.filepath, export.settings_of(context.scene))
        for w in result.warnings:
            self.report({"WARNING"}, w)
        self.report({"INFO"}, f"Wrote {result.path}: {result.meshes} meshes, {result.lights} lights")
        return {"FINISHED"}


def menu_export(self, context):
    self.layout.operator(EXPORT_SCENE_OT_rayfile.bl_idname, text="Rayfile (.ray)")


class RAYFILE_PT_render(bpy.types.Panel):
    bl_label = "Rayfile"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "render"
    COMPAT_ENGINES = {"RAYFILE"}

    @classmethod
    def poll(cls, context):
        return context.engine in cls.COMPAT_ENGINES

    def draw(self, context):
        p = context.scene.rayfile
        layout = self.layout
        layout.use_property_split = True
        for name in (
            "integrator", "light_sampler", "guiding", "samples", "max_depth", "time_limit", "denoise", "seed", "threads"
        ):
            layout.prop(p, name)
        if p.integrator in ("backward", "backandreg"):
            layout.prop(p, "depository_size")
            layout.prop(p, "light_paths")
        layout.prop(p, "use_module")


def _compatible_panels():
    """Blender's panels that make sense for this engine: the generic ones (listed for
    the legacy engine name BLENDER_RENDER: output, format, colour management, camera,
    light and mesh data) and the material slots and surface and the world's surface,
    which draw the node trees the export reads (EEVEE's panels: the same names in
    Blender 3.4 to 5.0)."""
    extra = ("EEVEE_MATERIAL_PT_context_material", "EEVEE_MATERIAL_PT_surface", "EEVEE_WORLD_PT_surface")
    return [
        panel
        for panel in bpy.types.Panel.__subclasses__()
        if "BLENDER_RENDER" in getattr(panel, "COMPAT_ENGINES", ()) or panel.__name__ in extra
    ]


classes = (
    RayfileSceneProperties,
    RayfilePreferences,
    EXPORT_SCENE_OT_rayfile,
    engine.RayfileRenderEngine,
    RAYFILE_PT_render,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.rayfile = bpy.props.PointerProperty(type=RayfileSceneProperties)
    bpy.types.TOPBAR_MT_file_export.append(menu_export)
    for panel in _compatible_panels():
        panel.COMPAT_ENGINES.add("RAYFILE")


def unregister():
    for panel in _compatible_panels():
        panel.COMPAT_ENGINES.discard("RAYFILE")
    bpy.types.TOPBAR_MT_file_export.remove(menu_export)
    del bpy.types.Scene.rayfile
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
