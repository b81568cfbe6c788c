"""Rayfile for Blender: export a scene to the Rayfile format (File > Export > Rayfile)
and render it inside Blender with the render engine "Rayfile".

``docs/blender.md`` in the renderer's repository explains install, export, render
and what maps to what.
"""

bl_info = {
    "name": "Rayfile",
    "author": "The rayfile authors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "File > Export > Rayfile (.ray); Render Properties > Render Engine",
    "description": "Export to the Rayfile scene format and render with rayfile",
    "category": "Render",
}

try:
    import bpy
except ImportError:  # outside Blender: only the modules that need no bpy are used
    bpy = None

if bpy is not None:
    from .addon import register, unregister  # noqa: F401
