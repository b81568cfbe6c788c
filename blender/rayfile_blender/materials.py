"""Blender materials (their Cycles node trees) as the format's materials.

Each function returns a :class:`scenefile.Material` and reports, through ``warn``,
what it could not hold and what it did instead.
"""

import os
import shutil

import bpy

from . import units
from .scenefile import Material

# Cycles' surface for an object without a material.
DEFAULT_GREY = (0.8, 0.8, 0.8)
# Image files the renderer decodes (docs/format.md, "Textures").
TEXTURE_EXTENSIONS = {".png", ".jpg", ".jpeg", ".bmp", ".tga", ".ppm"}


def uses_nodes(block):
    """Whether a material, world or light is drawn by its node tree. Blender 5.0
    always uses the tree (setting ``use_nodes`` there changes nothing, and reading it
    is deprecated)."""
    if block.node_tree is None:
        return False
    return bpy.app.version >= (5, 0, 0) or block.use_nodes


def rgb(v):
    return (float(v[0]), float(v[1]), float(v[2]))


def scale(c, k):
    return tuple(x * k for x in c)


class MaterialConverter:
    """Converts materials once each and copies their textures beside the scene."""

    def __init__(self, out_dir, stem, warn):
        self.out_dir = out_dir
        self.stem = stem
        self.warn = warn
        self.cache = {}
        self.textures = {}

    def convert(self, mat, owner):
        """The format's material for Blender material ``mat`` (None: Cycles' default
        grey) on object ``owner`` (named in warnings); None for a surface that is not
        there (a volume's bounds)."""
        key = mat.name if mat is not None else None
        if key not in self.cache:
            self.cache[key] = self._convert(mat, owner)
        return self.cache[key]

    def _convert(self, mat, owner):
        if mat is None:
            return Material(diffuse=DEFAULT_GREY, name="default grey")
        where = f"material '{mat.name}' of object '{owner}'"
        if not uses_nodes(mat):
            return Material(diffuse=rgb(mat.diffuse_color), name=mat.name)
        output = _output_node(mat.node_tree)
        if output is None:
            self.warn(f"{where}: no Material Output node; exported as Cycles' default grey")
            return Material(diffuse=DEFAULT_GREY, name=mat.name)
        surface = output.inputs["Surface"]
        if output.inputs["Volume"].is_linked:
            if not surface.is_linked:
                # Cycles lets rays through a volume's bounding surface: nothing to export.
                self.warn(f"{where}: volumes are not supported; the object is left out")
                return None
            self.warn(f"{where}: the volume shader is ignored (the format has no volumes)")
        if output.inputs["Displacement"].is_linked:
            self.warn(f"{where}: displacement is ignored")
        if not surface.is_linked:
            return Material(name=mat.name)  # Cycles renders an unlinked surface black
        m = self._shader(surface.links[0].from_node, where)
        m.name = mat.name
        return m

    def _shader(self, node, where):
        # By class name: Blender 4.4 names the Diffuse BSDF's ``type`` DIFFUSE_BSDF,
        # every other version BSDF_DIFFUSE.
        kind = node.bl_idname
        if kind == "ShaderNodeBsdfDiffuse":
            colour, tex = self._colour(node, "Color", where)
            if self._value(node, "Roughness", where) > 0.0:
                self.warn(f"{where}: Diffuse roughness (Oren-Nayar) ignored: Lambertian")
            return Material(diffuse=colour, texture=tex)
        # Blender 4 made Glossy and Anisotropic one node, of the second's class name.
        if kind in ("ShaderNodeBsdfGlossy", "ShaderNodeBsdfAnisotropic"):
            colour, _ = self._colour(node, "Color", where, texture=False)
            if self._value(node, "Anisotropy", where) != 0.0:
                self.warn(f"{where}: {node.name} anisotropy ignored: isotropic")
            n = units.phong_exponent(self._value(node, "Roughness", where))
            return Material(specular=colour, exponent=n)
        if kind == "ShaderNodeBsdfGlass":
            colour, _ = self._colour(node, "Color", where, texture=False)
            n = units.phong_exponent(self._value(node, "Roughness", where))
            ior = self._value(node, "IOR", where)
            return Material(transmit_specular=colour, transmit_exponent=n, kt=1.0, ior=ior)
        if kind == "ShaderNodeEmission":
            colour, _ = self._colour(node, "Color", where, texture=False)
            return Material(emission=scale(colour, self._value(node, "Strength", where)))
        if kind == "ShaderNodeBsdfPrincipled":
            return self._principled(node, where)
        if kind in ("ShaderNodeMixShader", "ShaderNodeAddShader"):
            # Keep the first connected shader: the closest single lobe the format holds.
            for socket in node.inputs:
                if socket.type == "SHADER" and socket.is_linked:
                    self.warn(
                        f"{where}: {node.name} ({node.type}) cannot be held; exported its first shader, "
                        f"{socket.links[0].from_node.name}"
                    )
                    return self._shader(socket.links[0].from_node, where)
        self.warn(f"{where}: shader node {node.name} ({node.type}) is not supported; exported as grey diffuse")
        return Material(diffuse=DEFAULT_GREY)

    def _principled(self, node, where):
        colour, tex = self._colour(node, "Base Color", where)
        metallic = min(max(self._value(node, "Metallic", where), 0.0), 1.0)
        transmission = min(max(self._value(node, "Transmission", where), 0.0), 1.0)
        specular = max(self._value(node, "Specular", where), 0.0)
        roughness = self._value(node, "Roughness", where)
        ior = self._value(node, "IOR", where)
        n = units.phong_exponent(roughness)
        # Thin film and diffuse roughness are v2's (4.2 and 4.3 on); v1 has neither.
        for name in ("Subsurface", "Sheen", "Clearcoat", "Thin Film Thickness", "Diffuse Roughness"):
            if self._value(node, name, where) > 0.0:
                self.warn(f"{where}: Principled {name} ignored")
        if self._value(node, "Alpha", where) < 1.0:
            self.warn(f"{where}: Principled Alpha ignored: opaque")
        emission, _ = self._colour(node, "Emission", where, texture=False)
        emission = scale(emission, self._value(node, "Emission Strength", where))
        kt = transmission * (1.0 - metallic)
        m = Material(emission=emission, kt=kt, ior=ior, texture=tex)
        if kt > 0.0:
            m.transmit_specular = colour if tex is None else (1.0, 1.0, 1.0)
            # Principled v2 (Blender 4) refracts with the surface's own Roughness.
            if _input(node, "Transmission Roughness") is not None:
                roughness = self._value(node, "Transmission Roughness", where)
            m.transmit_exponent = units.phong_exponent(roughness)
        if kt < 1.0:
            # The format scales the reflective part by (1 - kt); Principled weighs its
            # diffuse by (1 - metallic)(1 - transmission) and its metal by metallic.
            rest = 1.0 - kt
            dielectric = (1.0 - metallic) * (1.0 - transmission)
            # The format's Phong lobe has no Fresnel term: the dielectric layer
            # reflects its reflectance at normal incidence, a constant.
            f0 = units.principled_f0(bpy.app.version, specular, ior)
            m.diffuse = scale(colour, dielectric * (1.0 - f0) / rest)
            spec_metal = scale(colour if tex is None else (1.0, 1.0, 1.0), metallic / rest)
            tint = self._specular_tint(node, colour, where)
            m.specular = tuple(s + dielectric * f0 * t / rest for s, t in zip(spec_metal, tint))
            m.exponent = n
            if tex is not None and metallic > 0.0:
                self.warn(f"{where}: a texture colours only the diffuse part; metal kept white")
        return m

    def _specular_tint(self, node, base, where):
        """The colour that multiplies the dielectric layer's reflectance: v2's
        Specular Tint colour; v1's Specular Tint t mixes white with the base colour's
        hue, (1 - t) + t x base / luminance(base)."""
        socket = _input(node, "Specular Tint")
        if socket is None:
            return (1.0, 1.0, 1.0)
        if socket.type == "RGBA":
            tint, _ = self._colour(node, "Specular Tint", where, texture=False)
            return tint
        t = min(max(self._value(node, "Specular Tint", where), 0.0), 1.0)
        return units.principled_v1_tint(t, base)

    def _value(self, node, name, where):
        socket = _input(node, name)
        if socket is None:
            return 0.0
        if socket.is_linked:
            self.warn(
                f"{where}: input '{name}' of {node.name} is driven by "
                f"{socket.links[0].from_node.name}, which is not supported; used its value"
            )
        return float(socket.default_value)

    def _colour(self, node, name, where, texture=True):
        """The colour of input ``name`` and the texture file that multiplies it."""
        socket = _input(node, name)
        if socket is None:
            return (0.0, 0.0, 0.0), None
        colour = rgb(socket.default_value)
        if not socket.is_linked:
            return colour, None
        source = socket.links[0].from_node
        if texture and source.bl_idname == "ShaderNodeTexImage" and source.image is not None:
            tex = self._texture(source, where)
            if tex is not None:
                return (1.0, 1.0, 1.0), tex
        self.warn(
            f"{where}: input '{name}' of {node.name} is driven by {source.name} ({source.type}), "
            f"which is not supported; used its colour {tuple(round(c, 3) for c in colour)}"
        )
        return colour, None

    def _texture(self, node, where):
        """The texture file (relative to the scene) for an Image Texture node, copied
        (or, for a packed or generated image, saved as PNG) beside the scene."""
        image = node.image
        if node.inputs["Vector"].is_linked:
            self.warn(f"{where}: the texture coordinates of {node.name} are ignored: the mesh's UVs")
        if node.interpolation not in ("Linear", "Cubic", "Smart"):
            self.warn(f"{where}: {node.name} interpolation {node.interpolation} ignored: bilinear")
        if node.extension != "REPEAT":
            self.warn(f"{where}: {node.name} extension {node.extension} ignored: repeat")
        if node.projection != "FLAT":
            self.warn(f"{where}: {node.name} projection {node.projection} ignored: the mesh's UVs")
        if image.colorspace_settings.name != "sRGB":
            self.warn(f"{where}: image '{image.name}' is {image.colorspace_settings.name}; read as sRGB")
        if image.name in self.textures:
            return self.textures[image.name]
        source = bpy.path.abspath(image.filepath, library=image.library) if image.filepath else ""
        ext = os.path.splitext(source)[1].lower()
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in os.path.splitext(image.name)[0])
        if image.source == "FILE" and not image.packed_file and os.path.isfile(source) and ext in TEXTURE_EXTENSIONS:
            name = f"{self.stem}-{safe}{ext}"
            shutil.copyfile(source, os.path.join(self.out_dir, name))
        else:
            name = f"{self.stem}-{safe}.png"
            copy = image.copy()
            try:
                copy.filepath_raw = os.path.join(self.out_dir, name)
                copy.file_format = "PNG"
                copy.save()
            except RuntimeError as e:
                self.warn(f"{where}: image '{image.name}' could not be saved ({e}); texture dropped")
                return None
            finally:
                bpy.data.images.remove(copy)
        self.textures[image.name] = name
        return name


# Blender 4.0's Principled BSDF (v2) renamed some of v1's inputs.
RENAMED = {
    "Transmission": "Transmission Weight",
    "Specular": "Specular IOR Level",
    "Emission": "Emission Color",
    "Subsurface": "Subsurface Weight",
    "Sheen": "Sheen Weight",
    "Clearcoat": "Coat Weight",
}


def _input(node, name):
    """Input ``name`` of ``node`` under its Blender 3 or Blender 4 name, or None."""
    socket = node.inputs.get(name)
    if socket is None and name in RENAMED:
        socket = node.inputs.get(RENAMED[name])
    return socket


def _output_node(tree):
    outputs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"]
    for n in outputs:
        if n.is_active_output and n.target in ("ALL", "CYCLES"):
            return n
    return outputs[0] if outputs else None
