"""Conversions from Blender's (Cycles 3.x) quantities to the Rayfile format's.

Nothing here imports bpy, so the rules can be tested by a plain Python
(``blender/tests/test_units.py``). Every figure follows ``docs/blender.md``.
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


def area_light_radiance(power, colour, area):
    """Radiance of an area light of ``power`` watts over ``area``: Cycles 3.x gives
    P / (4 A) (times the colour), emitted on one side."""
    k = power / (4.0 * area)
    return tuple(k * c for c in colour)


def point_light_radiance(power, colour, radius):
    """Radiance of a point light of ``power`` watts shown as a sphere of ``radius``:
    P / (4 pi^2 r^2), so that its intensity is P / (4 pi) as in Cycles 3.x."""
    k = power / (4.0 * math.pi * math.pi * radius * radius)
    return tuple(k * c for c in colour)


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
