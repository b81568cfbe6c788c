//! A bounding volume hierarchy built with the binned surface area heuristic.
//!
//! The binary tree (`sah.rs`) is collapsed into eight-wide nodes (`WIDTH`) whose
//! children's boxes are tested side by side. A leaf of at most sixteen triangles is one
//! to four packets of four, its coordinates stored axis by axis in 32-byte blocks right
//! after one another, with one 32-bit primitive number per lane: a node's child word
//! says where the leaf starts and how many packets it has, so that no leaf record is
//! read on the way. Primitive numbers count triangles in shape order (every shape one
//! number, a mesh one per triangle); the closest hit's is turned into (shape, triangle)
//! once, at the end. Leaves with spheres, boxes or more triangles than two packets go
//! through a `Leaf` record.
//!
//! The layout is `layout.rs`. The traversal kernels (`traverse.rs`) are compiled for each [`Isa`]; `intersect` and
//! `occluded` call the one chosen when the hierarchy was built.

use super::collapse::Plan;
use super::hybrid::{self, PACKET_RAYS};
use super::isa::Isa;
use super::layout::{
    BLOCK, Block, EMPTY, GENERAL, ID_ROW, LEAF, Leaf, MESH, Other, PACKETS, ROWS, Run, WIDTH, WideNode,
};
use super::ray::Ray;
use super::sah::{self, MAX_LEAF, Node, PACKET};
use super::shapes::{Geometry, Hit, Prim};
use super::{packet, traverse};
use glam::Vec3;

pub use super::layout::Bvh;

/// Scenes of at most this many shapes get one shape per leaf. Their tree stays in
/// cache, and visiting the nearest leaves first culls the rest: on the Cornell box (14
/// shapes) that is 9% faster than full packets. With 1,000 triangles and more, full
/// packets are faster, as they halve the nodes and the memory traffic.
const SINGLE_SHAPE_LEAVES: usize = 128;

/// The bits of `live` that name rays of a packet (the others are ignored).
const ALL_RAYS: u32 = ((1u64 << PACKET_RAYS) - 1) as u32;

impl Bvh {
    /// Builds the hierarchy over all shapes of `geo`, each triangle of a mesh on its
    /// own, in shape order (so that a mesh and the same triangles as shapes give the
    /// same tree). It is traversed with [`Isa::selected`].
    pub fn build(geo: &Geometry) -> Bvh {
        let (first_ids, runs) = numbering(geo);
        let single = first_ids.last().map_or(0, |&(_, end)| end as usize) <= SINGLE_SHAPE_LEAVES;
        let (nodes, refs) = sah::build_binary(geo, &first_ids, single);
        // The wide tree over the binary one (nothing for a scene without shapes).
        let mut part = Part::default();
        if !refs.is_empty() {
            let plan = Plan::new(&nodes, single);
            let wide = Collapse { geo, first_ids: &first_ids, refs: &refs, bin: &nodes, plan: &plan };
            let root = wide.node(0, &mut part);
            debug_assert_eq!(root, 0);
        }
        let mut bvh = Bvh {
            wide: part.wide,
            blocks: part.blocks,
            leaves: part.leaves,
            others: part.others,
            other_ids: part.other_ids,
            runs,
            depth: part.depth,
            triangles: part.triangles,
            isa: Isa::selected(),
        };
        bvh.wide.shrink_to_fit();
        bvh.blocks.shrink_to_fit();
        assert!(
            bvh.blocks.len() <= BLOCK as usize && bvh.leaves.len() < GENERAL as usize - 1,
            "scene too large"
        );
        bvh
    }

    /// The nearest hit along the ray, if any. Of hits at the same distance, the one
    /// of the lowest shape (and triangle) number.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        match self.isa {
            // SAFETY: `isa` is only ever set to variants this machine runs.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { traverse::closest_avx512(self, ray) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { traverse::closest_avx2(self, ray) },
            _ => traverse::closest_baseline(self, ray),
        }
    }

    /// Whether anything blocks the ray before its `t_max`.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        match self.isa {
            // SAFETY: as in `intersect`.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { traverse::occluded_avx512(self, ray) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { traverse::occluded_avx2(self, ray) },
            _ => traverse::occluded_baseline(self, ray),
        }
    }
}

impl Bvh {
    /// The nearest hits of eight rays, as [`Bvh::intersect`] finds them one by one.
    /// Coherent rays (camera rays through a block of neighbouring pixels) are traced
    /// together: the packet visits each node once for all of them and tests each
    /// triangle against the eight side by side.
    #[inline]
    pub fn intersect8(&self, rays: &[Ray; 8]) -> [Option<Hit>; 8] {
        match self.isa {
            // SAFETY: as in `intersect`.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { packet::closest8_avx512(self, rays) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { packet::closest8_avx2(self, rays) },
            _ => packet::closest8_baseline(self, rays),
        }
    }
}

impl Bvh {
    /// The nearest hits of the rays of `rays` that `live` marks (bit `l` for `rays[l]`;
    /// the others get None; bits past the last ray are ignored), as [`Bvh::intersect`]
    /// finds them one by one. The rays walk the tree as one packet while they agree on
    /// where to go, and alone after that (`hybrid.rs`): for rays from nearly one point,
    /// such as one pixel's samples.
    #[inline]
    pub fn intersect16(&self, rays: &[Ray; PACKET_RAYS], live: u32) -> [Option<Hit>; PACKET_RAYS] {
        let live = live & ALL_RAYS;
        match self.isa {
            // SAFETY: as in `intersect`.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { hybrid::closest16_avx512(self, rays, live) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { hybrid::closest16_avx2(self, rays, live) },
            _ => hybrid::closest16_baseline(self, rays, live),
        }
    }

    /// Which of the rays of `rays` that `live` marks something blocks before their
    /// `t_max`, as bits, as [`Bvh::occluded`] finds them one by one (see
    /// [`Bvh::intersect16`]).
    #[inline]
    pub fn occluded16(&self, rays: &[Ray; PACKET_RAYS], live: u32) -> u32 {
        let live = live & ALL_RAYS;
        match self.isa {
            // SAFETY: as in `intersect`.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { hybrid::occluded16_avx512(self, rays, live) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { hybrid::occluded16_avx2(self, rays, live) },
            _ => hybrid::occluded16_baseline(self, rays, live),
        }
    }
}

/// Each shape's first primitive number and the one after its last, and the runs that
/// map numbers back to shapes.
fn numbering(geo: &Geometry) -> (Vec<(u32, u32)>, Vec<Run>) {
    let mut ids = Vec::with_capacity(geo.prims.len());
    let mut runs: Vec<Run> = Vec::new();
    let (mut next, mut contiguous) = (0u32, false);
    for (i, p) in geo.prims.iter().enumerate() {
        let count = match p {
            Prim::Mesh(m) => {
                let n = geo.meshes[*m as usize].len() as u32;
                if n > 0 {
                    runs.push(Run { first: next, shape: i as u32 | MESH });
                }
                contiguous = false;
                n
            }
            _ => {
                if !contiguous {
                    runs.push(Run { first: next, shape: i as u32 });
                }
                contiguous = true;
                1
            }
        };
        let end = next.checked_add(count).expect("at most 2^32 - 1 primitives");
        ids.push((next, end));
        next = end;
    }
    (ids, runs)
}

/// Appends a leaf of `lanes` lanes (a multiple of 4) holding `tris` (corners, primitive
/// number).
fn push_packet(blocks: &mut Vec<Block>, tris: &[([Vec3; 3], u32)], lanes: usize) {
    let at = blocks.len() * 8;
    blocks.resize(blocks.len() + ROWS * lanes / 8, Block([0.0; 8]));
    let mut set = |row: usize, lane: usize, v: f32| {
        let f = at + row * lanes + lane;
        blocks[f / 8].0[f % 8] = v;
    };
    for lane in 0..lanes {
        let (p, id) = tris.get(lane).copied().unwrap_or(([Vec3::NAN; 3], u32::MAX));
        for (c, corner) in p.iter().enumerate() {
            for axis in 0..3 {
                set(3 * c + axis, lane, corner[axis]);
            }
        }
        set(ID_ROW, lane, f32::from_bits(id));
    }
}

/// A tree over at least this many primitives is collapsed in parallel: the subtree of
/// each of the root's children is a task (one level only, as each level of pieces costs
/// a copy of what they hold).
const PARALLEL_COLLAPSE: u32 = 32 * 1024;

/// A piece of the wide tree: its nodes, leaves and shapes, with indices from 0. Pieces
/// made in parallel are appended in order, which gives the arrays one piece made by
/// one thread would.
#[derive(Default)]
struct Part {
    wide: Vec<WideNode>,
    blocks: Vec<Block>,
    leaves: Vec<Leaf>,
    others: Vec<Other>,
    other_ids: Vec<u32>,
    triangles: usize,
    /// Most wide nodes on a path from the piece's root to a leaf.
    depth: u32,
}

impl Part {
    /// Makes room for `pieces`.
    fn reserve(&mut self, pieces: &[(Part, u32)]) {
        let sum = |f: fn(&Part) -> usize| pieces.iter().map(|(p, _)| f(p)).sum::<usize>();
        self.wide.reserve(sum(|p| p.wide.len()));
        self.blocks.reserve(sum(|p| p.blocks.len()));
        self.leaves.reserve(sum(|p| p.leaves.len()));
        self.others.reserve(sum(|p| p.others.len()));
        self.other_ids.reserve(sum(|p| p.other_ids.len()));
    }

    /// Appends `p`, shifting the indices in its child words and leaf records; returns
    /// `word` (a child word of `p`'s) shifted alike.
    fn append(&mut self, p: Part, word: u32) -> u32 {
        let (nodes, blocks, leaves, others) = (
            self.wide.len() as u32,
            self.blocks.len() as u32,
            self.leaves.len() as u32,
            self.others.len() as u32,
        );
        let shift = |w: u32| match w {
            EMPTY => EMPTY,
            w if w & LEAF == 0 => w + nodes,
            w if w & GENERAL != 0 => w + leaves,
            w => w + blocks,
        };
        self.wide.extend(p.wide.into_iter().map(|mut n| {
            n.child = n.child.map(shift);
            n
        }));
        self.blocks.extend(p.blocks);
        self.leaves.extend(p.leaves.into_iter().map(|l| Leaf {
            packets: l.packets + blocks,
            others: l.others + others,
            ..l
        }));
        self.others.extend(p.others);
        self.other_ids.extend(p.other_ids);
        self.triangles += p.triangles;
        self.depth = self.depth.max(p.depth);
        shift(word)
    }
}

/// What the collapse of the binary tree reads.
struct Collapse<'a> {
    geo: &'a Geometry,
    /// Each shape's first primitive number.
    first_ids: &'a [(u32, u32)],
    /// The primitives in leaf order.
    refs: &'a [sah::Ref],
    bin: &'a [Node],
    plan: &'a Plan,
}

impl Collapse<'_> {
    /// Makes the wide node of binary node `b` (interior, unless the whole tree is one
    /// leaf) and the subtree below it into `part`; returns its index there.
    fn node(&self, b: usize, part: &mut Part) -> u32 {
        let me = part.wide.len();
        part.wide.push(WideNode {
            planes: [
                [f32::INFINITY; WIDTH],
                [f32::INFINITY; WIDTH],
                [f32::INFINITY; WIDTH],
                [f32::NEG_INFINITY; WIDTH],
                [f32::NEG_INFINITY; WIDTH],
                [f32::NEG_INFINITY; WIDTH],
            ],
            child: [EMPTY; WIDTH],
        });
        // The root of a tree that is one leaf is a node with that leaf alone.
        let kids = if self.plan.leaf(b).is_some() { vec![b] } else { self.plan.children(self.bin, b) };
        for (slot, &k) in kids.iter().enumerate() {
            let n = &self.bin[k];
            for axis in 0..3 {
                part.wide[me].planes[axis][slot] = n.min[axis];
                part.wide[me].planes[3 + axis][slot] = n.max[axis];
            }
        }
        let depth = part.depth;
        part.depth = 0;
        if b == 0 && self.plan.count(b) >= PARALLEL_COLLAPSE {
            use rayon::prelude::*;
            let pieces: Vec<(Part, u32)> = kids
                .par_iter()
                .map(|&k| {
                    let mut p = Part::default();
                    let word = self.child(k, &mut p);
                    (p, word)
                })
                .collect();
            part.reserve(&pieces);
            for (slot, (p, word)) in pieces.into_iter().enumerate() {
                part.wide[me].child[slot] = part.append(p, word);
            }
        } else {
            for (slot, &k) in kids.iter().enumerate() {
                part.wide[me].child[slot] = self.child(k, part);
            }
        }
        part.depth = depth.max(part.depth + 1);
        me as u32
    }

    /// Makes child `k` of a wide node into `part`: a leaf, or a wide node and its
    /// subtree; returns its child word.
    fn child(&self, k: usize, part: &mut Part) -> u32 {
        match self.plan.leaf(k) {
            Some((first, count)) => self.leaf(first, count, part),
            None => self.node(k, part),
        }
    }

    /// Makes a leaf of primitives `first..first + count` (in leaf order); returns its
    /// child word.
    fn leaf(&self, first: u32, count: u32, part: &mut Part) -> u32 {
        let mut tris = Vec::with_capacity(count as usize);
        let (first_other, first_block) = (part.others.len(), part.blocks.len());
        for r in &self.refs[first as usize..(first + count) as usize] {
            let (index, tri) = (r.index(), r.tri());
            let id = self.first_ids[index as usize].0 + tri;
            match self.geo.prims[index as usize] {
                Prim::Triangle(_) | Prim::Mesh(_) => {
                    let p = self.geo.triangle_corners(index as usize, tri).unwrap_or([Vec3::NAN; 3]);
                    tris.push((p, id));
                }
                Prim::Sphere { center, radius } => {
                    part.others.push(Other::Sphere { center, radius });
                    part.other_ids.push(id);
                }
                Prim::Box(b) => {
                    part.others.push(Other::Box(b));
                    part.other_ids.push(id);
                }
            }
        }
        part.triangles += tris.len();
        if part.others.len() == first_other && tris.len() <= MAX_LEAF {
            let packets = tris.len().div_ceil(PACKET);
            push_packet(&mut part.blocks, &tris, packets * PACKET);
            return LEAF | ((packets as u32 - 1) << PACKETS) | first_block as u32;
        }
        for chunk in tris.chunks(PACKET) {
            push_packet(&mut part.blocks, chunk, PACKET);
        }
        part.leaves.push(Leaf {
            packets: first_block as u32,
            packet_count: tris.len().div_ceil(PACKET) as u32,
            others: first_other as u32,
            other_count: (part.others.len() - first_other) as u32,
        });
        LEAF | GENERAL | (part.leaves.len() - 1) as u32
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::super::layout::triangle_leaf;
    use super::super::shapes::RayPre;
    use super::*;
    use crate::geometry::Aabb;
    use crate::geometry::MeshShape;
    use crate::mesh::MeshData;
    use std::sync::Arc;

    /// A small PCG-like stream of numbers in [0, 1).
    pub(in crate::geometry) fn stream(seed: u64) -> impl FnMut() -> f32 {
        let mut s = seed;
        move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    fn v3(rnd: &mut impl FnMut() -> f32) -> Vec3 {
        Vec3::new(rnd(), rnd(), rnd())
    }

    /// Spheres, boxes and triangles scattered in a 10-unit cube.
    pub(in crate::geometry) fn random_geometry(n: usize) -> Geometry {
        let mut rnd = stream(12345);
        let mut prims = Vec::new();
        for k in 0..n {
            let c = v3(&mut rnd) * 10.0;
            prims.push(match k % 3 {
                0 => Prim::Sphere { center: c, radius: 0.2 * rnd() + 0.01 },
                1 => Prim::Box(Aabb { min: c, max: c + v3(&mut rnd) * 0.5 + 0.01 }),
                _ => Prim::Triangle([c, c + v3(&mut rnd), c + v3(&mut rnd)]),
            });
        }
        Geometry::from_prims(prims)
    }

    /// A lumpy sphere of `rings` x `segments` quads about `c` as mesh data.
    fn lumpy_sphere(c: Vec3, r: f32, rings: u32, segments: u32) -> MeshData {
        let mut m = MeshData::default();
        for i in 0..=rings {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..=segments {
                let ph = 2.0 * std::f32::consts::PI * j as f32 / segments as f32;
                let d = Vec3::new(th.sin() * ph.cos(), th.cos(), th.sin() * ph.sin());
                m.positions.push(c + d * r * (1.0 + 0.1 * (7.0 * th).sin() * (5.0 * ph).cos()));
            }
        }
        for i in 0..rings {
            for j in 0..segments {
                let a = i * (segments + 1) + j;
                m.triangles.push([a, a + 1, a + segments + 1]);
                m.triangles.push([a + 1, a + segments + 2, a + segments + 1]);
            }
        }
        m
    }

    /// Meshes between triangles, spheres and boxes, so that primitive numbers cross
    /// every kind of run.
    pub(in crate::geometry) fn mixed_geometry() -> Geometry {
        let mut rnd = stream(777);
        let mut prims = Vec::new();
        let mut meshes = Vec::new();
        for k in 0..40 {
            let c = v3(&mut rnd) * 10.0;
            prims.push(match k % 5 {
                0 | 3 => {
                    let data = lumpy_sphere(c, 0.5 + rnd(), 4 + k % 7, 5 + k % 4);
                    meshes.push(MeshShape::new(Arc::new(data), Vec3::new(0.1, 0.0, -0.2), false));
                    Prim::Mesh(meshes.len() as u32 - 1)
                }
                1 => Prim::Sphere { center: c, radius: 0.3 * rnd() + 0.05 },
                2 => Prim::Box(Aabb { min: c, max: c + v3(&mut rnd) + 0.05 }),
                _ => Prim::Triangle([c, c + v3(&mut rnd) * 2.0, c + v3(&mut rnd) * 2.0]),
            });
        }
        // An empty mesh too: it takes a shape number and no primitive number.
        meshes.push(MeshShape::new(Arc::new(MeshData::default()), Vec3::ZERO, false));
        prims.insert(7, Prim::Mesh(meshes.len() as u32 - 1));
        let mut geo = Geometry::from_prims(prims);
        geo.meshes = meshes;
        geo
    }

    /// The nearest hit by testing every shape; ties go to the lowest shape number, and
    /// within a mesh to the lowest triangle.
    pub(in crate::geometry) fn brute_force(geo: &Geometry, ray: &Ray) -> Option<Hit> {
        let pre = RayPre::new(ray);
        let mut best: Option<Hit> = None;
        for i in 0..geo.prims.len() as u32 {
            let r = Ray { t_max: best.map_or(ray.t_max, |h| h.t), ..*ray };
            if let Some(h) = geo.intersect(i, &r, &pre) {
                best = Some(h);
            }
        }
        best
    }

    /// A hit as bits, for exact comparisons.
    pub(in crate::geometry) fn bits(h: Option<Hit>) -> Option<(u32, u32, u32, u32, u32)> {
        h.map(|h| (h.t.to_bits(), h.prim, h.tri, h.b.x.to_bits(), h.b.y.to_bits()))
    }

    /// Rays from around the geometry's box in every direction, some of them bounded.
    pub(in crate::geometry) fn rays(geo: &Geometry, n: usize, seed: u64) -> Vec<Ray> {
        let bounds = geo.scene_bounds();
        let mut rnd = stream(seed);
        (0..n)
            .map(|k| {
                let u = v3(&mut rnd) * 1.2 - 0.1;
                let o = bounds.min + u * (bounds.max - bounds.min);
                // Half of them aimed at a shape.
                let aim = geo.bounds((rnd() * geo.prims.len() as f32) as usize % geo.prims.len());
                let to = aim.center() + (v3(&mut rnd) - 0.5) * (aim.max - aim.min);
                let d = if k % 2 == 0 { to - o } else { v3(&mut rnd) * 2.0 - 1.0 };
                let d = d.normalize_or(Vec3::X);
                let t_max = if k % 4 == 3 { rnd() * 10.0 } else { f32::INFINITY };
                Ray { o, d, t_max }
            })
            .collect()
    }

    fn check_against_brute_force(geo: &Geometry, n: usize) -> usize {
        let bvh = Bvh::build(geo);
        let mut hits = 0;
        for ray in rays(geo, n, 99) {
            let brute = brute_force(geo, &ray);
            assert_eq!(bits(bvh.intersect(&ray)), bits(brute), "{ray:?}");
            assert_eq!(bvh.occluded(&ray), brute.is_some(), "{ray:?}");
            hits += brute.is_some() as usize;
        }
        assert!(hits > n / 10, "only {hits} of {n} rays hit: the test shows little");
        hits
    }

    /// Both leaf layouts: single shapes (small scenes) and full packets, with spheres
    /// and boxes in records beside the triangles.
    #[test]
    fn bvh_finds_the_same_nearest_hit_as_brute_force() {
        for n in [SINGLE_SHAPE_LEAVES / 2, 3000] {
            check_against_brute_force(&random_geometry(n), 3000);
        }
    }

    /// Mesh triangles come back as (shape, triangle), across runs of shapes and meshes.
    #[test]
    fn mesh_hits_name_their_shape_and_triangle() {
        let geo = mixed_geometry();
        check_against_brute_force(&geo, 4000);
        let bvh = Bvh::build(&geo);
        let (ids, _) = numbering(&geo);
        for (shape, &(first, end)) in ids.iter().enumerate() {
            for id in first..end {
                let tri = id - first;
                assert_eq!(bvh.decode(id), (shape as u32, tri));
            }
        }
    }

    /// Leaves of every fill from one to sixteen triangles (one to four packets). Each
    /// cluster's triangles share the centre of their boxes, so that it becomes one leaf
    /// whatever the costs.
    #[test]
    fn leaves_of_every_fill_find_their_hits() {
        let mut rnd = stream(4242);
        let mut q = move || (rnd() * 64.0).floor() / 64.0;
        let mut prims = Vec::new();
        for cluster in 0..480 {
            let c = Vec3::new(q(), q(), q()) * 6400.0;
            for _ in 0..cluster % 16 + 1 {
                let d = Vec3::new(q(), q(), q()) + 0.25;
                let e = d * (Vec3::new(q(), q(), q()) * 2.0 - 1.0);
                prims.push(Prim::Triangle([c + d, c - d, c + e]));
            }
        }
        let geo = Geometry::from_prims(prims);
        let bvh = Bvh::build(&geo);
        let mut fills = [0usize; 17];
        for n in &bvh.wide {
            for &c in n.child.iter().filter(|&&c| c & LEAF != 0 && c != EMPTY) {
                assert_eq!(c & GENERAL, 0, "a leaf of at most sixteen triangles has no record");
                let (block, packets) = triangle_leaf(c);
                let (lanes, at) = (4 * packets, 8 * block);
                let used = (0..lanes)
                    .filter(|&l| {
                        let f = at + ID_ROW * lanes + l;
                        bvh.blocks[f / 8].0[f % 8].to_bits() != u32::MAX
                    })
                    .count();
                fills[used] += 1;
            }
        }
        assert!(fills[1..].iter().all(|&f| f >= 20), "fills {fills:?}");
        check_against_brute_force(&geo, 4000);
    }

    /// Coincident triangles make leaves of more than two packets; a chain of triangles
    /// halving in size, and the larger traversal stack.
    #[test]
    fn crowded_and_deep_trees_find_their_hits() {
        let mut rnd = stream(5);
        let mut q = move || (rnd() * 64.0).floor() / 64.0;
        let mut prims = Vec::new();
        // Triangles whose boxes share their centre: leaves of up to 16.
        for _ in 0..60 {
            let c = Vec3::new(1.0, 2.0, 3.0);
            let d = Vec3::new(q(), q(), q()) + 0.25;
            let e = d * (Vec3::new(q(), q(), q()) * 2.0 - 1.0);
            prims.push(Prim::Triangle([c + d, c - d, c + e]));
        }
        // (Not smaller: triangles of a few units of the last place are hit by rays that
        // pass by their boxes, as far as the watertight test's rounding goes.)
        for k in 0..12 {
            let s = 0.5f32.powi(k);
            let c = Vec3::splat(5.0) + Vec3::new(s, s * 0.5, s * 0.25);
            prims.push(Prim::Triangle([c, c + Vec3::X * s * 0.1, c + Vec3::Y * s * 0.1]));
        }
        let geo = Geometry::from_prims(prims);
        let bvh = Bvh::build(&geo);
        assert!(!bvh.leaves.is_empty(), "no leaf record");
        assert!(bvh.depth >= 2, "depth {}", bvh.depth);
        // The stack for trees of any depth, on this one.
        let deep = Bvh { depth: sah::MAX_DEPTH as u32 + 1, ..bvh.clone() };
        let mut hits = 0;
        for ray in rays(&geo, 3000, 7) {
            let brute = brute_force(&geo, &ray);
            for b in [&bvh, &deep] {
                assert_eq!(bits(b.intersect(&ray)), bits(brute), "{ray:?}");
                assert_eq!(b.occluded(&ray), brute.is_some(), "{ray:?}");
            }
            hits += brute.is_some() as usize;
        }
        assert!(hits > 100, "{hits}");
    }

    /// Of hits at the same distance, the lowest shape number wins, whatever the order
    /// of the leaves.
    #[test]
    fn ties_go_to_the_lowest_shape_number() {
        let tri = [Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)];
        for n in [5usize, 200] {
            let mut prims: Vec<Prim> = (0..n)
                .map(|k| {
                    let c = Vec3::new(k as f32 * 3.0 + 10.0, 0.0, 0.0);
                    Prim::Sphere { center: c, radius: 1.0 }
                })
                .collect();
            // The same triangle three times, and a box face in its plane.
            for at in [n / 2, 1, n - 1] {
                prims.insert(at, Prim::Triangle(tri));
            }
            prims.push(Prim::Box(Aabb { min: Vec3::new(-0.5, -0.5, -1.0), max: Vec3::new(0.5, 0.5, 0.0) }));
            let geo = Geometry::from_prims(prims);
            let bvh = Bvh::build(&geo);
            let ray = Ray::new(Vec3::new(0.1, 0.0, 2.0), -Vec3::Z);
            let hit = bvh.intersect(&ray).expect("hit");
            assert_eq!((hit.t, hit.prim), (2.0, 1));
            assert_eq!(bits(Some(hit)), bits(brute_force(&geo, &ray)));
        }
    }

    /// The hierarchy of a mesh large enough to be built and collapsed in parallel is
    /// the same, bit for bit, whatever the number of threads.
    #[test]
    fn hierarchy_does_not_depend_on_threads() {
        let data = lumpy_sphere(Vec3::ZERO, 1.0, 160, 160);
        assert!(data.triangles.len() > 32 * 1024);
        let mut geo =
            Geometry::from_prims(vec![Prim::Mesh(0), Prim::Sphere { center: Vec3::X, radius: 0.1 }]);
        geo.meshes = vec![MeshShape::new(Arc::new(data), Vec3::ZERO, false)];
        let built = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
            pool.install(|| Bvh::build(&geo))
        };
        let bits = |bvh: &Bvh| {
            let nodes: Vec<u32> = bvh
                .wide
                .iter()
                .flat_map(|n| n.planes.iter().flatten().map(|f| f.to_bits()).chain(n.child))
                .collect();
            let blocks: Vec<u32> = bvh.floats().iter().map(|f| f.to_bits()).collect();
            (nodes, blocks, bvh.leaves.len(), bvh.others.len(), bvh.depth, bvh.triangles)
        };
        let one = bits(&built(1));
        for threads in [2, 3] {
            assert!(bits(&built(threads)) == one, "{threads} threads build another hierarchy");
        }
    }

    /// The whole hierarchy of a 100,000-triangle mesh, nodes and packets, stays under
    /// 64 bytes per triangle (Embree's BVH8 with four-triangle leaves takes about 64).
    #[test]
    fn memory_per_triangle_is_bounded() {
        let data = lumpy_sphere(Vec3::ZERO, 1.0, 224, 224);
        let n = data.triangles.len();
        assert!(n > 100_000);
        let mut geo = Geometry::from_prims(vec![Prim::Mesh(0)]);
        geo.meshes = vec![MeshShape::new(Arc::new(data), Vec3::ZERO, false)];
        let bvh = Bvh::build(&geo);
        let per = bvh.memory_bytes() as f64 / n as f64;
        assert!(per < 64.0, "{per:.1} bytes per triangle");
        let (used, lanes) = bvh.triangle_lanes();
        assert_eq!(used, n);
        assert!(used as f64 > 0.8 * lanes as f64, "{used} of {lanes} lanes used");
    }
}
