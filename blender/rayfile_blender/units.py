"""Conversions from Blender's (Cycles') quantities to the Rayfile format's.

Nothing here imports bpy, so the rules can be tested by a plain Python
(``blender/tests/test_addon.py``). Every figure follows ``docs/blender.md``; where a
rule differs between Blender versions, the functions take ``blender``, the version
as a tuple like ``bpy.app.version``.
"""

import math

# A Phong exponent at or above this is a perfect (delta) lobe in the format.
DELTA_EXPONENT = 10000.0


def area_light_area(shape, size, size_y, scale_x=1.0, scale_y=1.0):
    """The emitting area of a Blender area light, in square metres.

    ``shape`` is one of SQUARE, RECTANGLE, DISK, ELLIPSE; ``size`` and ``size_y`` the
    light's sizes and ``scale_x``, ``scale_y`` the lengths of its object's local axes
    in world space. A disk or ellipse covers pi/4 of its bounding rectangle.
    """
    sx = size * abs(scale_x)
    sy = (size if shape in ("SQUARE", "DISK") else size_y) * abs(scale_y)
    area = sx * sy
    if shape in ("DISK", "ELLIPSE"):
        area *= math.pi / 4.0
    return area


# Blender 4.0 made an area light's power what it emits: radiance P / (pi A), where
# Blender 3 gave P / (4 A).
AREA_POWER_EMITTED = (4, 0, 0)


def area_light_radiance(power, colour, area, blender=(3, 4, 0), normalize=True):
    """Radiance of an area light of ``power`` watts over ``area``, emitted on one side.

    Blender 3: P / (4 A). Blender 4 and later: P / (pi A), so that P is the power
    emitted; with the light's Normalize off (an option from 4.5), P / pi whatever its
    size (the radiance of a square metre emitting P). Each checked against its own
    Cycles.
    """
    if blender < AREA_POWER_EMITTED:
        k = power / (4.0 * area)
    elif normalize:
        k = power / (math.pi * area)
    else:
        k = power / math.pi
    return tuple(k * c for c in colour)


def point_light_radiance(power, colour, radius, normalize=True):
    """Radiance of a point or spot light of ``power`` watts shown as a sphere of
    ``radius``: P / (4 pi^2 r^2), so that its intensity is P / (4 pi) (every Blender
    from 3.4); with Normalize off (Blender 4.5 and later), P / pi, as an area light's."""
    if not normalize:
        k = power / math.pi
    else:
        k = power / (4.0 * math.pi * math.pi * radius * radius)
    return tuple(k * c for c in colour)


def sun_radiance(strength, colour, angle):
    """Radiance of a disk of angular diameter ``angle`` whose irradiance on a surface
    facing it is the sun's ``strength`` (W/m^2): E = L pi sin^2(angle / 2)."""
    k = strength / (math.pi * math.sin(angle / 2.0) ** 2)
    return tuple(k * c for c in colour)


def principled_f0(blender, specular, ior):
    """Reflectance at normal incidence of the Principled BSDF's dielectric layer.

    Principled v1 (Blender 3): 0.08 x Specular, whatever the IOR. v2 (Blender 4 and
    later): the IOR's Fresnel reflectance ((ior - 1) / (ior + 1))^2, scaled by
    2 x Specular IOR Level (0.5 leaves it as the IOR gives it)."""
    if blender < (4, 0, 0):
        f0 = 0.08 * specular
    else:
        f0 = ((ior - 1.0) / (ior + 1.0)) ** 2 * 2.0 * specular
    return min(max(f0, 0.0), 1.0)


def phong_exponent(roughness):
    """The Phong exponent of a microfacet lobe of Blender's ``roughness``.

    Blender squares the roughness into the microfacet alpha; a Beckmann lobe of that
    alpha has about the width of Phong's with n = 2 / alpha^2 - 2 (Walter et al. 2007).
    A lobe narrower than the format's delta threshold is a perfect one: ``inf``.
    """
    r = min(max(roughness, 0.0), 1.0)
    alpha = r * r
    if alpha < 1e-6:
        return math.inf
    n = 2.0 / (alpha * alpha) - 2.0
    return math.inf if n >= DELTA_EXPONENT else max(n, 0.0)


def camera_half_angle(sensor_fit, angle_x, angle_y, width, height):
    """Half of the vertical field of view (the format's ``ha``) of a Blender camera.

    ``angle_x`` and ``angle_y`` are the camera's sensor angles (``Camera.angle_x``,
    ``Camera.angle_y``), which do not depend on the render's aspect. AUTO fits the
    sensor width to the larger side of the image, HORIZONTAL to its width, VERTICAL the
    sensor height to its height.
    """
    if sensor_fit == "VERTICAL":
        return angle_y / 2.0
    if sensor_fit == "AUTO" and height > width:
        return angle_x / 2.0
    return math.atan(math.tan(angle_x / 2.0) * height / width)


def depth_of_field(focus_distance, fstop, focal_length_mm):
    """``(fl, aper)`` of ``#depthoffield`` for a thin lens focused at
    ``focus_distance`` (m) with ``fstop`` and the lens' focal length.

    Cycles' aperture radius is focal length / (2 f-stop); the format's is fl / (2
    aper) with fl the focus distance, so aper = f-stop * focus distance / focal length.
    """
    focal_m = focal_length_mm / 1000.0
    return focus_distance, fstop * focus_distance / focal_m


def max_depth(cycles_bounces):
    """The ``--max-depth`` (scattering events) that matches Cycles' ``max_bounces``:
    Cycles counts the bounces after the first hit (0 is direct light only), the format
    counts every scattering event, the first hit included."""
    return cycles_bounces + 1


def disk_polygon_radius(radius, sides):
    """Circumradius of a regular polygon of ``sides`` with the area of a disk of
    ``radius``, so that a light drawn as that polygon keeps its power."""
    polygon_area_per_r2 = 0.5 * sides * math.sin(2.0 * math.pi / sides)
    return radius * math.sqrt(math.pi / polygon_area_per_r2)


def principled_v1_tint(tint, base):
    """Principled v1's specular colour for Specular Tint ``tint``: white mixed with
    the base colour divided by its luminance (Rec. 709 weights), its hue at full
    brightness; white for a black base."""
    lum = 0.2126 * base[0] + 0.7152 * base[1] + 0.0722 * base[2]
    hue = tuple(c / lum for c in base) if lum > 0.0 else (1.0, 1.0, 1.0)
    return tuple(1.0 - tint + tint * h for h in hue)


def icosphere(subdivisions):
    """Triangles (each three unit vectors) of an icosahedron whose faces are split in
    four ``subdivisions`` times, corners pushed onto the unit sphere; each wound so
    that (v1-v0) x (v2-v0) points outward."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    corners = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
    corners += [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4)]
    faces += [(11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8)]
    faces += [(3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]

    def unit(v):
        n = math.sqrt(sum(c * c for c in v))
        return tuple(c / n for c in v)

    tris = [tuple(unit(corners[i]) for i in f) for f in faces]
    for _ in range(subdivisions):
        split = []
        for a, b, c in tris:
            ab, bc, ca = (unit(tuple((x + y) / 2.0 for x, y in zip(p, q))) for p, q in ((a, b), (b, c), (c, a)))
            split += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        tris = split
    return tris
