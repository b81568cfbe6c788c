//! A bounding volume hierarchy over the emitters, to choose one for a receiving point in
//! proportion to an estimate of what it contributes there (Conty Estevez and Kulla 2018,
//! as pbrt-v4's `BVHLightSampler` does it): each node bounds its emitters' positions,
//! total power and directions of emission, and a traversal goes down one child at a
//! time with probability proportional to the children's importance.
//!
//! Every emitter emits over the hemisphere about its normal (a triangle's emitting
//! side, each point of a sphere or box outward), so a node's emission is the cone of
//! its normals (half-angle theta_o about `axis`) widened by a right angle.

#[cfg(target_arch = "x86_64")]
use crate::base::regs::{Avx2, Avx512};
use crate::base::regs::{Isa, Portable, Token, Vf, Vm, Vu};
use crate::base::wide::{Gather, W3, Wf, Wm, Wu};
use crate::geometry::Aabb;
use glam::{Vec3, Vec4};
use std::f32::consts::{FRAC_PI_2, PI};

/// What the tree knows of an emitter, or of a node's emitters together.
#[derive(Clone, Copy, Debug)]
pub struct LightBounds {
    /// Where they lie.
    pub bounds: Aabb,
    /// Their power (mean of the channels).
    pub phi: f32,
    /// The axis of the cone that holds their normals.
    pub axis: Vec3,
    /// Cosine of the cone's half-angle (-1: every direction).
    pub cos_theta_o: f32,
}

/// cos(max(0, a - b)) from the sines and cosines of angles a and b in [0, pi].
#[inline]
fn cos_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b { 1.0 } else { cos_a * cos_b + sin_a * sin_b }
}

/// sin(max(0, a - b)), as [`cos_sub_clamped`].
#[inline]
fn sin_sub_clamped(sin_a: f32, cos_a: f32, sin_b: f32, cos_b: f32) -> f32 {
    if cos_a > cos_b { 0.0 } else { sin_a * cos_b - cos_a * sin_b }
}

#[inline]
fn safe_sqrt(x: f32) -> f32 {
    x.max(0.0).sqrt()
}

impl LightBounds {
    /// Bounds of emitters at `bounds` with power `phi` whose normals are all `axis`
    /// (`cos_theta_o` 1), or any (-1).
    pub fn new(bounds: Aabb, phi: f32, axis: Vec3, cos_theta_o: f32) -> LightBounds {
        LightBounds { bounds, phi: phi.max(0.0), axis, cos_theta_o }
    }

    /// Both sets of emitters together; emitters without power add nothing to the cone.
    pub fn union(&self, o: &LightBounds) -> LightBounds {
        if self.phi == 0.0 {
            return LightBounds { bounds: self.bounds.union(o.bounds), ..*o };
        }
        if o.phi == 0.0 {
            return LightBounds { bounds: self.bounds.union(o.bounds), ..*self };
        }
        let (axis, cos_theta_o) = cone_union(self.axis, self.cos_theta_o, o.axis, o.cos_theta_o);
        LightBounds { bounds: self.bounds.union(o.bounds), phi: self.phi + o.phi, axis, cos_theta_o }
    }

    /// An upper estimate of what the emitters send to point `p` of unit normal `n`; see
    /// `NodeBounds::importance`.
    pub fn importance(&self, p: Vec3, n: Vec3) -> f32 {
        NodeBounds::new(self).importance(p, n)
    }
}

/// [`LightBounds`] as a traversal reads them: the bounding sphere of the box, and the
/// cone's sine beside its cosine.
#[derive(Clone, Copy, Debug)]
struct NodeBounds {
    center: Vec3,
    radius: f32,
    axis: Vec3,
    cos_theta_o: f32,
    sin_theta_o: f32,
    phi: f32,
}

impl NodeBounds {
    fn new(b: &LightBounds) -> NodeBounds {
        let center = b.bounds.center();
        NodeBounds {
            center,
            radius: (b.bounds.max - center).length(),
            axis: b.axis,
            cos_theta_o: b.cos_theta_o,
            sin_theta_o: safe_sqrt(1.0 - b.cos_theta_o * b.cos_theta_o),
            phi: b.phi,
        }
    }

    /// An upper estimate of what the emitters send to point `p` of unit normal `n`
    /// (zero: no receiving normal, the cosine there is left out): power over squared
    /// distance, times the cosines of the smallest angles, over the bounding sphere,
    /// between the emitters' normals and the direction to `p` and between `n` and the
    /// direction to them. Zero only when no emitter can send light to `p`.
    #[inline(always)]
    fn importance(&self, p: Vec3, n: Vec3) -> f32 {
        if self.phi == 0.0 {
            return 0.0;
        }
        let d = p - self.center;
        let len2 = d.length_squared();
        let r2 = self.radius * self.radius;
        if !(len2 > r2) {
            // Inside the bounding sphere every direction is possible; the distance is
            // kept from going to zero.
            return self.phi / r2.max(f32::MIN_POSITIVE);
        }
        let inv_len = 1.0 / len2.sqrt();
        // The cone of directions from p to the bounding sphere.
        let sin_b = self.radius * inv_len;
        let cos_b = safe_sqrt(1.0 - sin_b * sin_b);
        let cos_p = if self.cos_theta_o <= -1.0 {
            1.0
        } else {
            // The smallest angle between a normal and the direction to p.
            let cos_w = self.axis.dot(d) * inv_len;
            let sin_w = safe_sqrt(1.0 - cos_w * cos_w);
            let cos_x = cos_sub_clamped(sin_w, cos_w, self.sin_theta_o, self.cos_theta_o);
            let sin_x = sin_sub_clamped(sin_w, cos_w, self.sin_theta_o, self.cos_theta_o);
            cos_sub_clamped(sin_x, cos_x, sin_b, cos_b)
        };
        if cos_p <= 0.0 {
            return 0.0;
        }
        let mut importance = self.phi * cos_p / len2;
        if n != Vec3::ZERO {
            // Two-sided at the receiver: transmission takes light from behind.
            let cos_i = n.dot(d).abs() * inv_len;
            let sin_i = safe_sqrt(1.0 - cos_i * cos_i);
            importance *= cos_sub_clamped(sin_i, cos_i, sin_b, cos_b);
        }
        importance.max(0.0)
    }
}

/// The smallest cone (axis, cosine of its half-angle) that holds the cones `a` and `b`.
fn cone_union(wa: Vec3, cos_a: f32, wb: Vec3, cos_b: f32) -> (Vec3, f32) {
    let theta_a = cos_a.clamp(-1.0, 1.0).acos();
    let theta_b = cos_b.clamp(-1.0, 1.0).acos();
    let theta_d = wa.dot(wb).clamp(-1.0, 1.0).acos();
    if (theta_d + theta_b).min(PI) <= theta_a {
        return (wa, cos_a);
    }
    if (theta_d + theta_a).min(PI) <= theta_b {
        return (wb, cos_b);
    }
    let theta_o = (theta_a + theta_d + theta_b) * 0.5;
    if theta_o >= PI {
        return (wa, -1.0);
    }
    // Turn a's axis toward b's by the angle that puts the new cone's edge at a's far edge.
    let turn = theta_o - theta_a;
    let about = wa.cross(wb);
    if about.length_squared() < 1e-12 {
        return (wa, -1.0);
    }
    let about = about.normalize();
    let (s, c) = turn.sin_cos();
    // Rodrigues' rotation of wa about a perpendicular axis.
    let axis = (wa * c + about.cross(wa) * s).normalize();
    (axis, theta_o.cos())
}

/// The solid-angle measure of a bounds' emission (Conty Estevez and Kulla's M_Omega):
/// the cone of normals widened by a right angle, weighted by the cosine.
fn emission_measure(cos_theta_o: f32) -> f32 {
    let theta_o = cos_theta_o.clamp(-1.0, 1.0).acos();
    let theta_w = (theta_o + FRAC_PI_2).min(PI);
    let sin_o = theta_o.sin();
    2.0 * PI * (1.0 - cos_theta_o)
        + FRAC_PI_2
            * (2.0 * theta_w * sin_o - (theta_o - 2.0 * theta_w).cos() - 2.0 * theta_o * sin_o + cos_theta_o)
}

/// A node of the binary tree that the build makes.
#[derive(Clone, Copy, Debug)]
struct BuildNode {
    bounds: LightBounds,
    /// The second child (the first is right after it), or the emitter of a leaf.
    index: u32,
    leaf: bool,
}

/// Binary levels each node of the tree that traversals read takes in.
const LEVELS: u32 = 2;
/// Children per node of the tree that traversals read.
const WIDTH: usize = 1 << LEVELS;
/// Four-lane groups of children per node.
const QUADS: usize = WIDTH / 4;

/// Four children's bounds field by field in four-lane vectors, so that their
/// importances are computed side by side.
#[derive(Clone, Copy, Debug)]
struct Quad {
    center: [Vec4; 3],
    radius: Vec4,
    axis: [Vec4; 3],
    cos_theta_o: Vec4,
    sin_theta_o: Vec4,
    /// Zero for an absent child.
    phi: Vec4,
}

/// A node of up to [`WIDTH`] children (a binary node's descendants [`LEVELS`] levels
/// down, or the leaves above them).
#[derive(Clone, Copy, Debug)]
struct Node {
    quads: [Quad; QUADS],
    /// Each child's node, or its emitter when it is a leaf.
    child: [u32; WIDTH],
    leaf: [bool; WIDTH],
}

/// [`cos_sub_clamped`] lane by lane.
#[inline(always)]
fn cos_sub_clamped4(sin_a: Vec4, cos_a: Vec4, sin_b: Vec4, cos_b: Vec4) -> Vec4 {
    Vec4::select(cos_a.cmpgt(cos_b), Vec4::ONE, cos_a * cos_b + sin_a * sin_b)
}

/// [`sin_sub_clamped`] lane by lane.
#[inline(always)]
fn sin_sub_clamped4(sin_a: Vec4, cos_a: Vec4, sin_b: Vec4, cos_b: Vec4) -> Vec4 {
    Vec4::select(cos_a.cmpgt(cos_b), Vec4::ZERO, sin_a * cos_b - cos_a * sin_b)
}

#[inline(always)]
fn safe_sqrt4(x: Vec4) -> Vec4 {
    x.max(Vec4::ZERO).sqrt()
}

impl Quad {
    /// The importance of each child for a receiver at `p` with normal `n`: what
    /// [`NodeBounds::importance`] computes, four lanes at a time with selections.
    #[inline(always)]
    fn importances(&self, p: Vec3, n: Vec3) -> Vec4 {
        let d = [
            Vec4::splat(p.x) - self.center[0],
            Vec4::splat(p.y) - self.center[1],
            Vec4::splat(p.z) - self.center[2],
        ];
        let len2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let r2 = self.radius * self.radius;
        let outside = len2.cmpgt(r2);
        let inv_len = Vec4::ONE / len2.sqrt();
        let sin_b = self.radius * inv_len;
        let cos_b = safe_sqrt4(Vec4::ONE - sin_b * sin_b);
        let (cos_o, sin_o) = (self.cos_theta_o, self.sin_theta_o);
        let cos_w = (self.axis[0] * d[0] + self.axis[1] * d[1] + self.axis[2] * d[2]) * inv_len;
        let sin_w = safe_sqrt4(Vec4::ONE - cos_w * cos_w);
        let cos_x = cos_sub_clamped4(sin_w, cos_w, sin_o, cos_o);
        let sin_x = sin_sub_clamped4(sin_w, cos_w, sin_o, cos_o);
        let cos_p =
            Vec4::select(cos_o.cmple(Vec4::NEG_ONE), Vec4::ONE, cos_sub_clamped4(sin_x, cos_x, sin_b, cos_b));
        let mut far = self.phi * cos_p / len2;
        if n != Vec3::ZERO {
            let cos_i =
                (Vec4::splat(n.x) * d[0] + Vec4::splat(n.y) * d[1] + Vec4::splat(n.z) * d[2]).abs() * inv_len;
            let sin_i = safe_sqrt4(Vec4::ONE - cos_i * cos_i);
            far *= cos_sub_clamped4(sin_i, cos_i, sin_b, cos_b);
        }
        let far = Vec4::select(cos_p.cmpgt(Vec4::ZERO), far, Vec4::ZERO);
        let near = self.phi / r2.max(Vec4::splat(f32::MIN_POSITIVE));
        let importance = Vec4::select(outside, far, near);
        // `max` first, so that a NaN of a lane inside its sphere (0 / 0) becomes zero
        // only where it is not selected away.
        Vec4::select(self.phi.cmpeq(Vec4::ZERO), Vec4::ZERO, importance.max(Vec4::ZERO))
    }
}

impl Node {
    /// The probability of each child, or None when none can light the receiver.
    #[inline(always)]
    fn probabilities(&self, p: Vec3, n: Vec3) -> Option<[f32; WIDTH]> {
        let mut w = [0.0f32; WIDTH];
        for (h, q) in self.quads.iter().enumerate() {
            w[4 * h..4 * h + 4].copy_from_slice(&q.importances(p, n).to_array());
        }
        // In the children's order, as the lanes add them.
        let total = w.iter().fold(0.0f32, |t, &x| t + x);
        (total > 0.0).then(|| w.map(|x| x / total))
    }
}

/// The light tree.
#[derive(Clone, Debug, Default)]
pub struct LightTree {
    nodes: Vec<Node>,
    /// The nodes' bounds again, for the lanes to gather: [`LANE_FIELDS`] fields of
    /// four children per node, field by field (centre x, y, z, axis x, y, z, radius,
    /// cos and sin of the normals' cone, power).
    flat: Vec<f32>,
    /// Each node's four children, as `child` of [`Node`], a leaf's with [`LEAF`] set.
    kids: Vec<u32>,
    /// Of each emitter, its way down from the root: [`LEVELS`] bits per level, the
    /// child taken.
    trail: Vec<u64>,
    /// `flat`'s fields of the first [`TOP_NODES`] nodes again, field by field: entry
    /// `i` of node `j` of `flat` at entry `j` of table `i`, for the lanes to look up
    /// in registers rather than gather from memory.
    top: Vec<Top>,
    /// The levels whose nodes are all among the first [`TOP_NODES`] (all of them, in a
    /// tree of that many nodes or fewer).
    top_levels: u32,
}

/// Nodes whose fields the lanes look up in registers ([`LightTree`]'s `top`).
const TOP_NODES: usize = 32;

/// A field of the first [`TOP_NODES`] nodes, one register of AVX-512 or two.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Top([f32; TOP_NODES]);

/// Fields per child in [`LightTree`]'s `flat`.
const FIELDS: usize = 10;
/// Floats per node in [`LightTree`]'s `flat`.
const LANE_FIELDS: usize = FIELDS * WIDTH;
/// The bit of a leaf in [`LightTree`]'s `kids`.
const LEAF: u32 = 1 << 31;

/// Splitting buckets per axis.
const BUCKETS: usize = 12;
/// Deeper than this, nodes split at the median, so that a trail fits its 64 bits (at
/// most 21 levels of eight children: 30 binary levels, then at most 32 of medians).
const MAX_SAH_DEPTH: u32 = 30;

impl LightTree {
    /// The tree over emitters with bounds `lights` (indexed as given).
    pub fn new(lights: &[LightBounds]) -> LightTree {
        let mut tree =
            LightTree { trail: vec![0; lights.len()], top_levels: u32::MAX, ..LightTree::default() };
        if lights.is_empty() {
            return tree;
        }
        let mut binary = Vec::with_capacity(2 * lights.len());
        let mut order: Vec<u32> = (0..lights.len() as u32).collect();
        build(lights, &mut order, 0, &mut binary);
        tree.widen(&binary);
        for node in &tree.nodes {
            let fields = |q: &Quad| {
                [
                    q.center[0],
                    q.center[1],
                    q.center[2],
                    q.axis[0],
                    q.axis[1],
                    q.axis[2],
                    q.radius,
                    q.cos_theta_o,
                    q.sin_theta_o,
                    q.phi,
                ]
            };
            for f in 0..FIELDS {
                for q in &node.quads {
                    tree.flat.extend(fields(q)[f].to_array());
                }
            }
            tree.kids.extend((0..WIDTH).map(|k| node.child[k] | if node.leaf[k] { LEAF } else { 0 }));
        }
        tree.top = (0..LANE_FIELDS)
            .map(|i| {
                Top(std::array::from_fn(|node| tree.flat.get(node * LANE_FIELDS + i).copied().unwrap_or(0.0)))
            })
            .collect();
        tree
    }

    /// Whether it holds no emitter.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Makes the nodes, level by level (breadth first, so that the top levels are the
    /// first nodes): each node's children are a binary node's descendants [`LEVELS`]
    /// levels down, or the leaves above them (the root itself, for a single emitter).
    fn widen(&mut self, binary: &[BuildNode]) {
        let empty = NodeBounds {
            center: Vec3::ZERO,
            radius: 0.0,
            axis: Vec3::Z,
            cos_theta_o: 1.0,
            sin_theta_o: 0.0,
            phi: 0.0,
        };
        // Binary node, depth and trail so far of each node to make, in the order made.
        let mut queue = std::collections::VecDeque::from([(0usize, 0u32, 0u64)]);
        while let Some((at, depth, trail)) = queue.pop_front() {
            let mut kids = Vec::with_capacity(WIDTH);
            if binary[at].leaf {
                kids.push(at);
            } else {
                descendants(binary, at, LEVELS, &mut kids);
            }
            let nb: [NodeBounds; WIDTH] =
                std::array::from_fn(|k| kids.get(k).map_or(empty, |&c| NodeBounds::new(&binary[c].bounds)));
            let quads = std::array::from_fn(|h| {
                let four: [NodeBounds; 4] = std::array::from_fn(|j| nb[4 * h + j]);
                let lanes = |f: &dyn Fn(&NodeBounds) -> f32| Vec4::from_array(four.each_ref().map(f));
                Quad {
                    center: [lanes(&|b| b.center.x), lanes(&|b| b.center.y), lanes(&|b| b.center.z)],
                    radius: lanes(&|b| b.radius),
                    axis: [lanes(&|b| b.axis.x), lanes(&|b| b.axis.y), lanes(&|b| b.axis.z)],
                    cos_theta_o: lanes(&|b| b.cos_theta_o),
                    sin_theta_o: lanes(&|b| b.sin_theta_o),
                    phi: lanes(&|b| b.phi),
                }
            });
            let mut node = Node { quads, child: [0; WIDTH], leaf: [true; WIDTH] };
            if self.nodes.len() == TOP_NODES {
                self.top_levels = depth;
            }
            for (k, &c) in kids.iter().enumerate() {
                let t = trail | ((k as u64) << (LEVELS * depth));
                if binary[c].leaf {
                    let e = binary[c].index;
                    self.trail[e as usize] = t;
                    node.child[k] = e;
                } else {
                    // The nodes before it: those made, this one, and those waiting.
                    node.child[k] = (self.nodes.len() + 1 + queue.len()) as u32;
                    node.leaf[k] = false;
                    queue.push_back((c, depth + 1, t));
                }
            }
            self.nodes.push(node);
        }
    }

    /// An emitter for a receiver at `p` with unit normal `n` (or zero), chosen with `u`
    /// in [0, 1), and its probability; None when no emitter can light `p`.
    pub fn sample(&self, p: Vec3, n: Vec3, mut u: f32) -> Option<(usize, f32)> {
        let mut node = self.nodes.first()?;
        let mut pmf = 1.0f32;
        loop {
            let prob = node.probabilities(p, n)?;
            // The first child whose share reaches past u (the last one with any share,
            // where rounding leaves u beyond them all).
            let (mut k, mut below) = (0, 0.0);
            for (j, &pj) in prob.iter().enumerate() {
                if pj > 0.0 {
                    k = j;
                    if u < below + pj {
                        break;
                    }
                    below += pj;
                }
            }
            u = ((u - below) / prob[k]).clamp(0.0, crate::sampling::ONE_MINUS_EPS);
            pmf *= prob[k];
            if node.leaf[k] {
                return Some((node.child[k] as usize, pmf));
            }
            node = &self.nodes[node.child[k] as usize];
        }
    }

    /// The probability with which [`LightTree::sample`] chooses emitter `e` for a
    /// receiver at `p` with normal `n`: the same products along its trail.
    pub fn pmf(&self, p: Vec3, n: Vec3, e: usize) -> f32 {
        let (Some(mut node), Some(&trail)) = (self.nodes.first(), self.trail.get(e)) else { return 0.0 };
        let (mut pmf, mut depth) = (1.0f32, 0u32);
        loop {
            let Some(prob) = node.probabilities(p, n) else { return 0.0 };
            let k = (trail >> (LEVELS * depth) & (WIDTH as u64 - 1)) as usize;
            pmf *= prob[k];
            if pmf == 0.0 {
                return 0.0;
            }
            if node.leaf[k] {
                return pmf;
            }
            node = &self.nodes[node.child[k] as usize];
            depth += 1;
        }
    }
}

/// What [`LightTree::sample_lanes`] chose at each lane.
#[derive(Clone, Copy, Debug)]
pub struct LaneChoice {
    /// Lanes that chose an emitter.
    pub found: Wm,
    /// The emitter of each lane that found one.
    pub emitter: Wu,
    /// The probability of its choice.
    pub pmf: Wf,
}

/// [`cos_sub_clamped`] on the lanes.
#[inline(always)]
fn cos_sub_clamped_v<I: Isa>(sin_a: Vf<I>, cos_a: Vf<I>, sin_b: Vf<I>, cos_b: Vf<I>, one: Vf<I>) -> Vf<I> {
    cos_a.gt(cos_b).select(one, cos_a * cos_b + sin_a * sin_b)
}

/// [`sin_sub_clamped`] on the lanes.
#[inline(always)]
fn sin_sub_clamped_v<I: Isa>(sin_a: Vf<I>, cos_a: Vf<I>, sin_b: Vf<I>, cos_b: Vf<I>, zero: Vf<I>) -> Vf<I> {
    cos_a.gt(cos_b).select(zero, sin_a * cos_b - cos_a * sin_b)
}

/// A receiver of each lane, in registers.
#[derive(Clone, Copy)]
struct Receivers<I: Isa> {
    p: [Vf<I>; 3],
    n: [Vf<I>; 3],
    /// Lanes with a normal.
    has_n: Vm<I>,
}

impl LightTree {
    /// [`LightTree::sample`] for a receiver at each lane of `on` (points `p`, normals
    /// `n`, numbers `u`), the lanes going down side by side, each in its own node, in
    /// the instruction set that `how` names: the same choices and probabilities, bit
    /// for bit (each importance is the same operations in the same order as
    /// `Quad::importances`).
    #[inline]
    pub fn sample_lanes(&self, p: &W3, n: &W3, u: Wf, on: Wm, how: Gather) -> LaneChoice {
        #[cfg(target_arch = "x86_64")]
        match how {
            // SAFETY: `Gather::Avx512` is made only where the processor has AVX-512.
            Gather::Avx512 => return unsafe { self.descend_avx512(p, n, u, on) },
            // SAFETY: as above, for AVX2.
            Gather::Avx2 => return unsafe { self.descend_avx2(p, n, u, on) },
            Gather::Lanes => {}
        }
        let _ = how;
        self.descend(Portable, p, n, u, on)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2,fma")]
    #[inline(never)]
    unsafe fn descend_avx512(&self, p: &W3, n: &W3, u: Wf, on: Wm) -> LaneChoice {
        // SAFETY: this function runs only where the processor has AVX-512.
        self.descend(unsafe { Avx512::new_unchecked() }, p, n, u, on)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    #[inline(never)]
    unsafe fn descend_avx2(&self, p: &W3, n: &W3, u: Wf, on: Wm) -> LaneChoice {
        // SAFETY: this function runs only where the processor has AVX2.
        self.descend(unsafe { Avx2::new_unchecked() }, p, n, u, on)
    }

    /// [`LightTree::sample_lanes`]'s work, in the registers of `t`.
    #[inline(always)]
    fn descend<I: Token>(&self, t: I, p: &W3, n: &W3, u: Wf, on: Wm) -> LaneChoice {
        if self.nodes.is_empty() {
            return LaneChoice { found: Wm::FALSE, emitter: Wu::splat(0), pmf: Wf::splat(1.0) };
        }
        let (zero, one) = (t.splat(0.0), t.splat(1.0));
        let [nx, ny, nz] = [t.load(&n.x), t.load(&n.y), t.load(&n.z)];
        let receivers = Receivers {
            p: [t.load(&p.x), t.load(&p.y), t.load(&p.z)],
            n: [nx, ny, nz],
            has_n: !(nx.eq(zero) & ny.eq(zero) & nz.eq(zero)),
        };
        let (mut u, mut pmf) = (t.load(&u), one);
        let (mut found, mut emitter) = (t.load_m(&Wm::FALSE), t.splat_u(0));
        let mut live = t.load_m(&on);
        let mut at = t.splat_u(0);
        let mut level = 0;
        while live.any() {
            let children = self.children(t, at, level);
            // Each child by a call of its own, not a loop over the children: such a loop
            // is vectorized across the four children, with the lanes one by one.
            let w = [
                children[0].importance(t, &receivers),
                children[1].importance(t, &receivers),
                children[2].importance(t, &receivers),
                children[3].importance(t, &receivers),
            ];
            const { assert!(WIDTH == 4) };
            level += 1;
            // In the children's order, as `Node::probabilities` adds them.
            let total = w[0] + w[1] + w[2] + w[3];
            // No child can light the receiver: the lane chooses nothing.
            live = total.gt(zero) & live;
            let prob = [w[0] / total, w[1] / total, w[2] / total, w[3] / total];
            // `sample`'s walk over the children: the first whose share reaches past u.
            let (mut k, mut below, mut broke) = (t.splat_u(0), zero, t.load_m(&Wm::FALSE));
            for (j, &pj) in prob.iter().enumerate() {
                let positive = broke.andnot(pj.gt(zero));
                k = positive.select_u(t.splat_u(j as u32), k);
                let reaches = positive & u.lt(below + pj);
                broke = broke | reaches;
                below = reaches.andnot(positive).select(below + pj, below);
            }
            let mut pk = prob[0];
            for (j, &pj) in prob.iter().enumerate().skip(1) {
                pk = k.eq(t.splat_u(j as u32)).select(pj, pk);
            }
            let x = (u - below) / pk;
            let x = x.lt(zero).select(zero, x);
            let top = t.splat(crate::sampling::ONE_MINUS_EPS);
            u = x.gt(top).select(top, x);
            pmf = live.select(pmf * pk, pmf);
            let kid = t.gather_u(&self.kids, at * t.splat_u(WIDTH as u32) + k, live);
            let leaf = (kid & t.splat_u(LEAF)).eq(t.splat_u(LEAF));
            let next = kid & t.splat_u(!LEAF);
            let arrived = live & leaf;
            found = found | arrived;
            emitter = arrived.select_u(next, emitter);
            live = leaf.andnot(live);
            at = live.select_u(next, t.splat_u(0));
        }
        LaneChoice { found: found.wide(), emitter: emitter.wide(), pmf: pmf.wide() }
    }

    /// The bounds of the four children of each lane's node `at`, a node of `level`:
    /// the root's read once for all lanes, those of the top levels looked up in
    /// registers, the others read four children at a time from each lane's node.
    #[inline(always)]
    fn children<I: Token>(&self, t: I, at: Vu<I>, level: u32) -> [Child<I>; WIDTH] {
        const { assert!(WIDTH == 4) };
        let mut fields = [[t.splat(0.0); WIDTH]; FIELDS];
        if level == 0 {
            for (f, field) in fields.iter_mut().enumerate() {
                for (k, v) in field.iter_mut().enumerate() {
                    *v = t.splat(self.flat[f * WIDTH + k]);
                }
            }
        } else if level < self.top_levels {
            for (f, field) in fields.iter_mut().enumerate() {
                for (k, v) in field.iter_mut().enumerate() {
                    *v = t.lookup32(&self.top[f * WIDTH + k].0, at);
                }
            }
        } else if let Some(runs) = t.runs(&self.flat, at * t.splat_u(LANE_FIELDS as u32), LANE_FIELDS) {
            for (f, field) in fields.iter_mut().enumerate() {
                *field = runs.four(f * WIDTH);
            }
        }
        [0, 1, 2, 3].map(|k| Child {
            center: [fields[0][k], fields[1][k], fields[2][k]],
            axis: [fields[3][k], fields[4][k], fields[5][k]],
            radius: fields[6][k],
            cos_o: fields[7][k],
            sin_o: fields[8][k],
            phi: fields[9][k],
        })
    }
}

/// A child's bounds at each lane, as [`NodeBounds`].
#[derive(Clone, Copy)]
struct Child<I: Isa> {
    center: [Vf<I>; 3],
    axis: [Vf<I>; 3],
    radius: Vf<I>,
    cos_o: Vf<I>,
    sin_o: Vf<I>,
    phi: Vf<I>,
}

impl<I: Token> Child<I> {
    /// The importance of the child for the receivers `r`: [`Quad::importances`] on the
    /// lanes.
    #[inline(always)]
    fn importance(&self, t: I, r: &Receivers<I>) -> Vf<I> {
        let Child { center, axis, radius, cos_o, sin_o, phi } = *self;
        let (zero, one) = (t.splat(0.0), t.splat(1.0));
        let d = [r.p[0] - center[0], r.p[1] - center[1], r.p[2] - center[2]];
        let len2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let r2 = radius * radius;
        let outside = len2.gt(r2);
        let inv_len = one / len2.sqrt();
        let sin_b = radius * inv_len;
        let cos_b = (one - sin_b * sin_b).max(zero).sqrt();
        let cos_w = (axis[0] * d[0] + axis[1] * d[1] + axis[2] * d[2]) * inv_len;
        let sin_w = (one - cos_w * cos_w).max(zero).sqrt();
        let cos_x = cos_sub_clamped_v(sin_w, cos_w, sin_o, cos_o, one);
        let sin_x = sin_sub_clamped_v(sin_w, cos_w, sin_o, cos_o, zero);
        let cos_p = cos_o.le(t.splat(-1.0)).select(one, cos_sub_clamped_v(sin_x, cos_x, sin_b, cos_b, one));
        let far = phi * cos_p / len2;
        let cos_i = (r.n[0] * d[0] + r.n[1] * d[1] + r.n[2] * d[2]).abs() * inv_len;
        let sin_i = (one - cos_i * cos_i).max(zero).sqrt();
        let far = r.has_n.select(far * cos_sub_clamped_v(sin_i, cos_i, sin_b, cos_b, one), far);
        let far = cos_p.gt(zero).select(far, zero);
        let near = phi / r2.max(t.splat(f32::MIN_POSITIVE));
        let importance = outside.select(far, near);
        phi.eq(zero).select(zero, importance.max(zero))
    }
}

/// Binary node `at`'s descendants `levels` levels down, or the leaves above them, in
/// order, into `kids`.
fn descendants(binary: &[BuildNode], at: usize, levels: u32, kids: &mut Vec<usize>) {
    for c in [at + 1, binary[at].index as usize] {
        if binary[c].leaf || levels == 1 {
            kids.push(c);
        } else {
            descendants(binary, c, levels - 1, kids);
        }
    }
}

/// Builds the binary tree over `order` into `nodes` (a node's first child right after
/// it) and returns its bounds.
fn build(lights: &[LightBounds], order: &mut [u32], depth: u32, nodes: &mut Vec<BuildNode>) -> LightBounds {
    let at = nodes.len();
    if order.len() == 1 {
        let e = order[0];
        nodes.push(BuildNode { bounds: lights[e as usize], index: e, leaf: true });
        return lights[e as usize];
    }
    nodes.push(BuildNode { bounds: lights[order[0] as usize], index: 0, leaf: false });
    let mid = split(lights, order, depth);
    let (first, second) = order.split_at_mut(mid);
    let a = build(lights, first, depth + 1, nodes);
    let second_at = nodes.len() as u32;
    let b = build(lights, second, depth + 1, nodes);
    let bounds = a.union(&b);
    nodes[at] = BuildNode { bounds, index: second_at, leaf: false };
    bounds
}

/// Reorders `order` and returns where its two halves meet: the split of least cost
/// (power times emission measure times surface area, over 12 buckets of the centroids
/// on each axis, the axis's cost scaled by how thin the bounds are along it), or the
/// median of the longest axis where buckets cannot separate the emitters.
fn split(lights: &[LightBounds], order: &mut [u32], depth: u32) -> usize {
    let all = order.iter().fold(Aabb::EMPTY, |b, &e| b.union(lights[e as usize].bounds));
    let centroids = order.iter().fold(Aabb::EMPTY, |b, &e| b.grow(lights[e as usize].bounds.center()));
    let extent = (centroids.max - centroids.min).max(Vec3::ZERO);
    let longest = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let centre = |e: u32| lights[e as usize].bounds.center();
    let median = |order: &mut [u32], axis: usize| {
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| centre(a)[axis].total_cmp(&centre(b)[axis]));
        mid
    };
    if depth >= MAX_SAH_DEPTH || extent.max_element() <= 0.0 {
        return median(order, longest);
    }
    let cost = |b: &LightBounds| b.phi * emission_measure(b.cos_theta_o) * b.bounds.half_area();
    let bounds_extent = (all.max - all.min).max(Vec3::ZERO);
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let bucket = |e: u32| {
            let t = (centre(e)[axis] - centroids.min[axis]) / extent[axis];
            ((t * BUCKETS as f32) as usize).min(BUCKETS - 1)
        };
        let mut buckets: [Option<LightBounds>; BUCKETS] = [None; BUCKETS];
        for &e in order.iter() {
            let k = bucket(e);
            let lb = lights[e as usize];
            buckets[k] = Some(buckets[k].map_or(lb, |b| b.union(&lb)));
        }
        let thin = bounds_extent.max_element() / bounds_extent[axis].max(1e-12);
        for cut in 1..BUCKETS {
            let side = |range: std::ops::Range<usize>| {
                buckets[range]
                    .iter()
                    .flatten()
                    .fold(None, |acc: Option<LightBounds>, b| Some(acc.map_or(*b, |a| a.union(b))))
            };
            let (Some(lo), Some(hi)) = (side(0..cut), side(cut..BUCKETS)) else { continue };
            let c = thin * (cost(&lo) + cost(&hi));
            if best.is_none_or(|(bc, _, _)| c < bc) {
                best = Some((c, axis, cut));
            }
        }
    }
    let Some((_, axis, cut)) = best else { return median(order, longest) };
    let below = |e: &u32| {
        let t = (centre(*e)[axis] - centroids.min[axis]) / extent[axis];
        ((t * BUCKETS as f32) as usize).min(BUCKETS - 1) < cut
    };
    let mut mid = 0;
    for k in 0..order.len() {
        if below(&order[k]) {
            order.swap(k, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == order.len() { median(order, longest) } else { mid }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;

    /// Emitters of every kind the scenes make: small triangles facing several ways,
    /// spheres, zero power.
    fn emitters(rng: &mut Rng, n: usize) -> Vec<LightBounds> {
        (0..n)
            .map(|k| {
                let c = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 4.0 - 2.0;
                let size = 0.05 + 0.2 * rng.uniform();
                let bounds = Aabb { min: c - size, max: c + size };
                let phi = if k % 17 == 3 { 0.0 } else { 0.1 + 10.0 * rng.uniform() };
                if k % 3 == 0 {
                    LightBounds::new(bounds, phi, Vec3::Z, -1.0)
                } else {
                    let axis = crate::sampling::uniform_sphere(rng.uniform2());
                    LightBounds::new(bounds, phi, axis, 1.0)
                }
            })
            .collect()
    }

    /// The choice probabilities sum to the probability that `sample` chooses at all (one,
    /// unless it can go down into a node whose children both light nothing, as the
    /// importance of a union of bounds is not the largest of theirs; with only emitters
    /// that light every point, always one), `pmf` gives the probability that `sample`
    /// returned, and a histogram of 100,000 choices matches them (chi-square against the
    /// 0.1% quantile of its degrees of freedom, pooling emitters expected fewer than 5
    /// times; the failures are a cell of their own).
    #[test]
    fn choices_match_their_probabilities() {
        let mut rng = Rng::new(11, 0, 0);
        for (n, everywhere) in [(1usize, false), (2, false), (7, false), (60, false), (40, true)] {
            let mut lights = emitters(&mut rng, n);
            if everywhere {
                lights.iter_mut().for_each(|l| *l = LightBounds::new(l.bounds, l.phi + 0.1, l.axis, -1.0));
            }
            let tree = LightTree::new(&lights);
            for r in 0..6 {
                let p = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 6.0 - 3.0;
                let normal =
                    if r % 2 == 0 { crate::sampling::uniform_sphere(rng.uniform2()) } else { Vec3::ZERO };
                let pmf: Vec<f64> = (0..n).map(|e| tree.pmf(p, normal, e) as f64).collect();
                let sum: f64 = pmf.iter().sum();
                if sum == 0.0 {
                    assert!(tree.sample(p, normal, 0.5).is_none());
                    continue;
                }
                assert!(sum <= 1.0 + 1e-5, "{n} emitters: the choices sum to {sum}");
                if everywhere {
                    assert!((sum - 1.0).abs() < 1e-5, "{n} emitters: the choices sum to {sum}");
                }
                let draws = 100_000;
                let mut counts = vec![0.0f64; n];
                let mut failed = 0.0;
                for _ in 0..draws {
                    let Some((e, pe)) = tree.sample(p, normal, rng.uniform()) else {
                        failed += 1.0;
                        continue;
                    };
                    assert_eq!(pe, tree.pmf(p, normal, e), "emitter {e}");
                    assert!(pe > 0.0);
                    counts[e] += 1.0;
                }
                let (mut chi2, mut dof, mut pooled) =
                    (0.0, 0usize, (failed, (1.0 - sum).max(0.0) * draws as f64));
                for e in 0..n {
                    let expected = pmf[e] * draws as f64;
                    if expected < 5.0 {
                        pooled = (pooled.0 + counts[e], pooled.1 + expected);
                    } else {
                        chi2 += (counts[e] - expected).powi(2) / expected;
                        dof += 1;
                    }
                }
                if pooled.1 > 0.0 {
                    chi2 += (pooled.0 - pooled.1).powi(2) / pooled.1;
                    dof += 1;
                }
                // The 0.1% quantile of chi-square, by the Wilson-Hilferty approximation.
                let k = (dof.max(2) - 1) as f64;
                let z = 3.09;
                let limit = k * (1.0 - 2.0 / (9.0 * k) + z * (2.0 / (9.0 * k)).sqrt()).powi(3);
                assert!(chi2 < limit.max(10.8), "{n} emitters: chi-square {chi2} over {dof} cells");
            }
        }
    }

    /// The lanes' descent chooses what the single descent chooses, with the same
    /// probability bits, for every way of gathering this processor has: receivers with
    /// and without normals, inside the emitters' bounds and outside, lanes left out.
    #[test]
    fn lanes_choose_what_single_receivers_choose() {
        use crate::base::wide::{Gather, W, W3, Wf, Wm};
        let mut rng = Rng::new(17, 0, 0);
        let ways = Gather::available();
        for n in [1usize, 3, 40, 300] {
            let tree = LightTree::new(&emitters(&mut rng, n));
            for _ in 0..50 {
                let (mut p, mut nrm, mut u, mut on) = (W3::ZERO, W3::ZERO, Wf::splat(0.0), Wm::FALSE);
                for i in 0..W {
                    p.set(i, Vec3::new(rng.uniform(), rng.uniform(), rng.uniform()) * 6.0 - 3.0);
                    if rng.uniform() < 0.7 {
                        nrm.set(i, crate::sampling::uniform_sphere(rng.uniform2()));
                    }
                    u.0[i] = rng.uniform();
                    on.set(i, rng.uniform() < 0.9);
                }
                for &how in &ways {
                    let c = tree.sample_lanes(&p, &nrm, u, on, how);
                    for i in 0..W {
                        let want = if on.get(i) { tree.sample(p.get(i), nrm.get(i), u.0[i]) } else { None };
                        let got = c.found.get(i).then(|| (c.emitter.0[i] as usize, c.pmf.0[i]));
                        assert_eq!(
                            got.map(|(e, q)| (e, q.to_bits())),
                            want.map(|(e, q)| (e, q.to_bits())),
                            "{n} emitters, lane {i}, {how:?}"
                        );
                    }
                }
            }
        }
    }

    /// A one-sided emitter seen from behind lights nothing, from the front something;
    /// the tree's cones hold their emitters' normals.
    #[test]
    fn importance_culls_only_what_cannot_light() {
        let b = Aabb { min: Vec3::new(-0.1, -0.1, 0.0), max: Vec3::new(0.1, 0.1, 0.0) };
        let lb = LightBounds::new(b, 1.0, Vec3::Z, 1.0);
        assert!(lb.importance(Vec3::new(0.3, 0.2, 1.0), Vec3::ZERO) > 0.0);
        assert_eq!(lb.importance(Vec3::new(0.3, 0.2, -1.0), Vec3::ZERO), 0.0);
        let mut rng = Rng::new(2, 0, 0);
        for _ in 0..1000 {
            let (a, b) = (
                crate::sampling::uniform_sphere(rng.uniform2()),
                crate::sampling::uniform_sphere(rng.uniform2()),
            );
            let (ca, cb) = (rng.uniform() * 2.0 - 1.0, rng.uniform() * 2.0 - 1.0);
            let (w, cos_o) = cone_union(a, ca, b, cb);
            let inside = |axis: Vec3, cos: f32| {
                w.dot(axis).clamp(-1.0, 1.0).acos() + cos.acos() <= cos_o.acos() + 1e-3
            };
            assert!(
                cos_o <= -1.0 + 1e-6 || (inside(a, ca) && inside(b, cb)),
                "{a} {ca} {b} {cb}: {w} {cos_o}"
            );
        }
    }
}
