"""Tests of the add-on's modules that need no Blender: units, the scene and PLY
writers, the pass plan and the tev receiver (docs/blender.md, "Tests").

    python3 -m unittest discover -s blender/tests -p 'test_*.py'

The receiver is tested against the real ``rayfile render --display-server``: the
binary is ``$RAYFILE_BIN`` or ``target/release/rayfile``.
"""

import math
import os
import struct
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "blender"))

from rayfile_blender import passes, scenefile, tev, units  # noqa: E402


class Units(unittest.TestCase):
    def test_area_light_area(self):
        self.assertAlmostEqual(units.area_light_area("SQUARE", 2.0, 9.0), 4.0)
        self.assertAlmostEqual(units.area_light_area("SQUARE", 1.0, 9.0, 2.0, 3.0), 6.0)
        self.assertAlmostEqual(units.area_light_area("RECTANGLE", 1.0, 0.5, 1.0, -2.0), 1.0)
        self.assertAlmostEqual(units.area_light_area("DISK", 2.0, 9.0), math.pi)
        self.assertAlmostEqual(units.area_light_area("ELLIPSE", 2.0, 1.0), math.pi / 2)

    def test_radiance(self):
        # Blender 3: P / (4 A) for area lights, P / (4 pi^2 r^2) for point lights.
        self.assertEqual(units.area_light_radiance(40.0, (1.0, 0.5, 0.0), 0.25, (3, 4, 1)), (40.0, 20.0, 0.0))
        r = units.point_light_radiance(100.0, (1.0, 1.0, 1.0), 0.5)
        self.assertAlmostEqual(r[0], 100.0 / math.pi**2)
        # Seen from afar the sphere is a disk of area pi r^2: intensity P / (4 pi).
        self.assertAlmostEqual(r[0] * math.pi * 0.5**2, 100.0 / (4 * math.pi), places=9)

    def test_radiance_blender_4(self):
        # Blender 4 and later: an area light emits its power, pi L A = P; 4/pi times
        # Blender 3's radiance. With Normalize off the size does not count: P / pi.
        for version in ((4, 0, 0), (4, 5, 18), (5, 0, 1)):
            r = units.area_light_radiance(40.0, (1.0, 0.5, 0.0), 0.25, version)
            self.assertAlmostEqual(math.pi * r[0] * 0.25, 40.0)
            self.assertAlmostEqual(r[0] / units.area_light_radiance(40.0, (1, 1, 1), 0.25, (3, 6, 0))[0], 4 / math.pi)
            self.assertAlmostEqual(r[1], r[0] / 2)
            for area in (0.25, 3.0):
                r = units.area_light_radiance(40.0, (1.0, 1.0, 1.0), area, version, normalize=False)
                self.assertAlmostEqual(r[0], 40.0 / math.pi)
        self.assertAlmostEqual(units.point_light_radiance(50.0, (1, 1, 1), 0.1, normalize=False)[0], 50.0 / math.pi)

    def test_sun(self):
        # A disk of angular diameter 2a and radiance L gives a surface facing it the
        # irradiance L pi sin^2 a: the sun's strength.
        angle = math.radians(0.526)
        r = units.sun_radiance(3.0, (1.0, 0.5, 0.0), angle)
        self.assertAlmostEqual(r[0] * math.pi * math.sin(angle / 2) ** 2, 3.0)
        self.assertEqual(r[2], 0.0)
        self.assertAlmostEqual(r[1], r[0] / 2)

    def test_principled_f0(self):
        # v1: 0.08 x Specular whatever the IOR; v2: the IOR's Fresnel reflectance,
        # which Specular IOR Level 0.5 leaves as it is and 0 removes.
        self.assertAlmostEqual(units.principled_f0((3, 4, 1), 0.5, 1.33), 0.04)
        self.assertAlmostEqual(units.principled_f0((3, 4, 1), 1.0, 1.5), 0.08)
        self.assertAlmostEqual(units.principled_f0((4, 5, 18), 0.5, 1.5), 0.04)
        self.assertAlmostEqual(units.principled_f0((5, 0, 1), 0.5, 1.33), (0.33 / 2.33) ** 2)
        self.assertEqual(units.principled_f0((5, 0, 1), 0.0, 1.5), 0.0)
        self.assertEqual(units.principled_f0((5, 0, 1), 1.0, 1000.0), 1.0)

    def test_principled_v1_tint(self):
        self.assertEqual(units.principled_v1_tint(0.0, (0.8, 0.2, 0.1)), (1.0, 1.0, 1.0))
        lum = 0.2126 * 0.8 + 0.7152 * 0.2 + 0.0722 * 0.1
        full = units.principled_v1_tint(1.0, (0.8, 0.2, 0.1))
        for got, want in zip(full, (0.8 / lum, 0.2 / lum, 0.1 / lum)):
            self.assertAlmostEqual(got, want)
        half = units.principled_v1_tint(0.5, (0.8, 0.2, 0.1))
        self.assertAlmostEqual(half[0], 0.5 + 0.5 * 0.8 / lum)
        self.assertEqual(units.principled_v1_tint(1.0, (0.0, 0.0, 0.0)), (1.0, 1.0, 1.0))

    def test_icosphere(self):
        tris = units.icosphere(2)
        self.assertEqual(len(tris), 20 * 16)
        edges = {}
        area = 0.0
        for a, b, c in tris:
            u = [b[k] - a[k] for k in range(3)]
            v = [c[k] - a[k] for k in range(3)]
            n = (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])
            self.assertGreater(sum(n[k] * (a[k] + b[k] + c[k]) for k in range(3)), 0.0)  # outward
            area += math.sqrt(sum(x * x for x in n)) / 2.0
            for p, q in ((a, b), (b, c), (c, a)):
                key = tuple(sorted((tuple(round(x, 9) for x in p), tuple(round(x, 9) for x in q))))
                edges[key] = edges.get(key, 0) + 1
            for p in (a, b, c):
                self.assertAlmostEqual(sum(x * x for x in p), 1.0)
        self.assertTrue(all(n == 2 for n in edges.values()))  # closed: no ray leaves it
        self.assertAlmostEqual(area / (4 * math.pi), 1.0, delta=0.02)

    def test_phong_exponent(self):
        self.assertEqual(units.phong_exponent(0.0), math.inf)
        self.assertEqual(units.phong_exponent(0.05), math.inf)  # above the delta threshold
        self.assertAlmostEqual(units.phong_exponent(0.5), 2 / 0.0625 - 2)
        self.assertEqual(units.phong_exponent(1.0), 0.0)
        self.assertEqual(units.phong_exponent(3.0), 0.0)  # clamped like Blender's slider
        values = [units.phong_exponent(r / 10) for r in range(2, 11)]
        self.assertEqual(values, sorted(values, reverse=True))

    def test_camera_half_angle(self):
        ax, ay = 2 * math.atan(18 / 50), 2 * math.atan(12 / 50)
        # Landscape AUTO and HORIZONTAL: the sensor width spans the image width.
        want = math.atan(18 / 50 * 54 / 96)
        self.assertAlmostEqual(units.camera_half_angle("AUTO", ax, ay, 96, 54), want)
        self.assertAlmostEqual(units.camera_half_angle("HORIZONTAL", ax, ay, 96, 54), want)
        # Portrait AUTO: the sensor width spans the height.
        self.assertAlmostEqual(units.camera_half_angle("AUTO", ax, ay, 40, 90), ax / 2)
        self.assertAlmostEqual(units.camera_half_angle("HORIZONTAL", ax, ay, 40, 90), math.atan(18 / 50 * 90 / 40))
        self.assertAlmostEqual(units.camera_half_angle("VERTICAL", ax, ay, 96, 54), ay / 2)

    def test_depth_of_field(self):
        fl, aper = units.depth_of_field(2.5, 2.8, 35.0)
        self.assertEqual(fl, 2.5)
        # The format's aperture diameter fl / aper is Cycles' focal length / f-stop.
        self.assertAlmostEqual(fl / aper, 0.035 / 2.8)

    def test_max_depth(self):
        self.assertEqual(units.max_depth(0), 1)  # direct light only
        self.assertEqual(units.max_depth(6), 7)

    def test_disk_polygon(self):
        r = units.disk_polygon_radius(2.0, 32)
        self.assertAlmostEqual(0.5 * 32 * r * r * math.sin(2 * math.pi / 32), math.pi * 4.0)


class SceneText(unittest.TestCase):
    def test_numbers(self):
        self.assertEqual(scenefile.fmt(math.inf), "inf")
        self.assertEqual(scenefile.fmt(0.0), "0")
        self.assertEqual(float(scenefile.fmt(0.1)), 0.1)

    def test_materials_numbered_once(self):
        t = scenefile.SceneText()
        a = scenefile.Material(diffuse=(0.5, 0.5, 0.5))
        b = scenefile.Material(emission=(1.0, 2.0, 3.0))
        c = scenefile.Material(diffuse=(1.0, 1.0, 1.0), texture="wood.png")
        d = scenefile.Material(specular=(1.0, 1.0, 1.0), texture="wood.png")
        self.assertEqual([t.material(m) for m in (a, b, a, c, d)], [0, 1, 0, 2, 3])
        self.assertEqual(t.textures, ["wood.png"])
        self.assertTrue(b.emits() and not a.emits())
        words = t.materials[2].split()
        numbers = [w for w in words if not w.startswith("#") and not w.startswith("//")]
        self.assertEqual(len(numbers), 27)
        self.assertEqual(numbers[-1], "0")  # the texture's number

    def test_text_order(self):
        t = scenefile.SceneText()
        t.settings.append("#resolution 4 3")
        m = t.material(scenefile.Material(emission=(1, 1, 1)))
        t.triangle_light(m, [(0, 0, 0), (1, 0, 0), (0, 1, 0)])
        t.sphere_light(m, (0, 0, 1), 0.5)
        text = t.text("header")
        self.assertLess(text.index("#resolution"), text.index("#material"))
        self.assertLess(text.index("#material"), text.index("#vertex"))
        self.assertIn("#shape_trianglelight 0  0 1 2  0", text)
        self.assertIn("#shape_spherelight 0  0 0 1.0  0.5", text)
        self.assertEqual(t.vertex_count, 3)


class Files(unittest.TestCase):
    def test_ply(self):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "m.ply")
            pos = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.5)]
            nor = [(0.0, 0.0, 1.0)] * 3
            uv = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
            scenefile.write_ply(path, pos, nor, uv, [(0, 1, 2)])
            with open(path, "rb") as f:
                data = f.read()
        header, body = data.split(b"end_header\n")
        self.assertIn(b"binary_little_endian", header)
        self.assertIn(b"element vertex 3", header)
        self.assertEqual(len(body), 3 * 32 + 13)
        self.assertEqual(struct.unpack_from("<8f", body, 64), (0.0, 1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 1.0))
        self.assertEqual(struct.unpack_from("<B3i", body, 96), (3, 0, 1, 2))

    def test_pfm(self):
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "i.pfm")
            values = [float(i) for i in range(2 * 3 * 3)]
            with open(path, "wb") as f:
                f.write(b"PF\n2 3\n-1.0\n" + struct.pack("<18f", *values))
            self.assertEqual(scenefile.read_pfm(path), (2, 3, values))


class Passes(unittest.TestCase):
    def test_chunks(self):
        self.assertEqual(passes.chunks(1), [1])
        self.assertEqual(passes.chunks(16), [1, 1, 2, 4, 8])
        self.assertEqual(passes.chunks(10), [1, 1, 2, 4, 2])
        for n in range(1, 200):
            self.assertEqual(sum(passes.chunks(n)), n)


def packet(kind, payload):
    body = bytes([kind]) + payload
    return struct.pack("<I", len(body) + 4) + body


class Tev(unittest.TestCase):
    def test_packets(self):
        create = packet(4, b"\0img\0" + struct.pack("<3i", 2, 2, 3) + b"R\0G\0B\0")
        names = b"R\0G\0B\0"
        # The bottom row (y = 1) of a 2 x 2 image, channels one after the other.
        values = [1.0, 2.0, 10.0, 20.0, 100.0, 200.0]
        update = packet(
            6,
            b"\0img\0"
            + struct.pack("<i", 3)
            + names
            + struct.pack("<4i", 0, 1, 2, 1)
            + struct.pack("<3q", 0, 2, 4)
            + struct.pack("<3q", 1, 1, 1)
            + struct.pack("<6f", *values),
        )
        image, whole = tev.parse_packet(create[4:], None)
        self.assertFalse(whole)
        image, whole = tev.parse_packet(update[4:], image)
        self.assertTrue(whole)
        self.assertEqual(image.rgb, [0.0] * 6 + [1.0, 10.0, 100.0, 2.0, 20.0, 200.0])

    def test_receiver_against_the_renderer(self):
        binary = os.environ.get("RAYFILE_BIN", os.path.join(ROOT, "target", "release", "rayfile"))
        if not os.path.exists(binary):
            self.skipTest(f"no rayfile binary at {binary}")
        frames = []
        receiver = tev.Receiver(on_frame=lambda image: frames.append(list(image.rgb)))
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "out.pfm")
            subprocess.run(
                [binary, "render", os.path.join(ROOT, "examples", "cornell.ray"), "-o", out, "--quiet"]
                + ["--resolution", "40x30", "--samples", "8", "--display-server", receiver.address()],
                check=True,
            )
            w, h, values = scenefile.read_pfm(out)
        receiver.close()  # reads what the connection still holds, then stops
        # Every pass arrives as a whole image; the last is the image written.
        self.assertGreaterEqual(len(frames), 3)
        top_down = [v for y in range(h - 1, -1, -1) for v in values[y * w * 3 : (y + 1) * w * 3]]
        self.assertEqual(frames[-1], top_down)


if __name__ == "__main__":
    unittest.main()
