//! Splits polygons into triangles: a fan when convex, ear clipping when concave, in the
//! plane that fits the polygon best (see the module documentation of [`crate::mesh`]).

use glam::{Vec2, Vec3};

/// Concave polygons with more corners than this are split as fans. Ear clipping costs
/// up to the cube of the corner count, and a face this large is a cap or a mistake far
/// more often than a concave outline that matters.
pub const MAX_EAR_CLIPPING_CORNERS: usize = 256;

/// How a polygon was split, when it was not the usual way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Split {
    /// Convex: a fan. Concave: ear clipping. Either way, the right triangles.
    Exact,
    /// The corners lie on one line (or a point): no plane, so a fan.
    NoPlane,
    /// Concave with more than [`MAX_EAR_CLIPPING_CORNERS`] corners: a fan.
    TooLarge,
    /// Ear clipping ran out of ears (a self-intersecting outline): the rest as a fan.
    NoEar,
}

impl Split {
    /// A key for the note that says it, and the note's words; `None` for [`Split::Exact`].
    pub(super) fn note(self) -> Option<(&'static str, &'static str)> {
        match self {
            Split::Exact => None,
            Split::NoPlane => Some((
                "split-no-plane",
                "Polygons whose corners lie on one line were split as fans of degenerate triangles",
            )),
            Split::TooLarge => Some((
                "split-too-large",
                "Concave polygons of more than 256 corners were split as fans, which may cover area outside them",
            )),
            Split::NoEar => Some((
                "split-no-ear",
                "Self-intersecting polygons were split partly as fans, which may cover area outside them",
            )),
        }
    }
}

/// Reusable buffers, so that splitting a million polygons allocates a few times only.
#[derive(Default)]
pub(super) struct Triangulator {
    flat: Vec<Vec2>,
    /// The corners not yet cut off, by number.
    left: Vec<u32>,
}

impl Triangulator {
    /// Splits the polygon with corners `points` (in order, at least three) into
    /// triangles, pushing each as three corner numbers (indices into `points`) to `out`.
    pub(super) fn split(&mut self, points: &[Vec3], out: &mut Vec<[u32; 3]>) -> Split {
        let n = points.len();
        if n <= 3 {
            if n == 3 {
                out.push([0, 1, 2]);
            }
            return Split::Exact;
        }
        let centre = points.iter().copied().sum::<Vec3>() / n as f32;
        // Newell's normal: twice the vector area, exact for planar polygons and the best
        // fit for warped ones. Taken about the centre to keep the products small.
        let mut normal = Vec3::ZERO;
        for (i, &p) in points.iter().enumerate() {
            let q = points[(i + 1) % n];
            normal += (p - centre).cross(q - centre);
        }
        let len = normal.length();
        if !(len > 0.0) || !len.is_finite() {
            fan(n, out);
            return Split::NoPlane;
        }
        let normal = normal / len;
        // A basis of the plane, right-handed with the normal, so that the polygon runs
        // counter-clockwise in it.
        let u = normal.any_orthonormal_vector();
        let v = normal.cross(u);
        self.flat.clear();
        self.flat.extend(points.iter().map(|&p| Vec2::new((p - centre).dot(u), (p - centre).dot(v))));
        let flat = &self.flat;
        let turn = |i: usize| {
            let (a, b, c) = (flat[(i + n - 1) % n], flat[i], flat[(i + 1) % n]);
            (b - a).perp_dot(c - b)
        };
        if (0..n).all(|i| turn(i) >= 0.0) {
            fan(n, out);
            return Split::Exact;
        }
        if n > MAX_EAR_CLIPPING_CORNERS {
            fan(n, out);
            return Split::TooLarge;
        }
        self.clip_ears(out)
    }

    /// Ear clipping on the flattened polygon: cuts off, one at a time, a convex corner
    /// whose triangle holds no other corner.
    fn clip_ears(&mut self, out: &mut Vec<[u32; 3]>) -> Split {
        let flat = &self.flat;
        self.left.clear();
        self.left.extend(0..flat.len() as u32);
        let left = &mut self.left;
        // Where the search resumes: next to the last cut, so that a run of ears is found
        // in one sweep instead of rescanning from the start.
        let mut start = 0;
        while left.len() > 3 {
            let m = left.len();
            // First only corners that turn strictly left; then, if there are none, also
            // straight ones (their triangle has no area, but removing them lets the
            // rest be clipped).
            let found = [false, true].into_iter().find_map(|straight_ok| {
                (0..m).map(|k| (start + k) % m).find(|&k| {
                    let (a, b, c) = (left[(k + m - 1) % m], left[k], left[(k + 1) % m]);
                    let (pa, pb, pc) = (flat[a as usize], flat[b as usize], flat[c as usize]);
                    let t = (pb - pa).perp_dot(pc - pb);
                    let convex = if straight_ok { t >= 0.0 } else { t > 0.0 };
                    convex
                        && !left.iter().any(|&o| {
                            o != a && o != b && o != c && inside_or_on(flat[o as usize], pa, pb, pc)
                        })
                })
            });
            let Some(k) = found else {
                for i in 1..m - 1 {
                    out.push([left[0], left[i], left[i + 1]]);
                }
                return Split::NoEar;
            };
            out.push([left[(k + m - 1) % m], left[k], left[(k + 1) % m]]);
            left.remove(k);
            start = if k == 0 { 0 } else { k - 1 };
        }
        out.push([left[0], left[1], left[2]]);
        Split::Exact
    }
}

/// Triangles `(0, i, i + 1)` for a polygon of `n` corners.
fn fan(n: usize, out: &mut Vec<[u32; 3]>) {
    for i in 1..n as u32 - 1 {
        out.push([0, i, i + 1]);
    }
}

/// Whether `p` lies inside triangle `a b c` (counter-clockwise) or on its edges.
fn inside_or_on(p: Vec2, a: Vec2, b: Vec2, c: Vec2) -> bool {
    (b - a).perp_dot(p - a) >= 0.0 && (c - b).perp_dot(p - b) >= 0.0 && (a - c).perp_dot(p - c) >= 0.0
}
