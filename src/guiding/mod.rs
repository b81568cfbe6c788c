//! Path guiding: distributions of the light arriving at the scene's points, learned from
//! the render's own passes, for camera paths to sample their bounces from.
//!
//! The structure is the SD-tree of Müller, Gross and Novák (2017, "Practical Path
//! Guiding"): a binary tree over the scene's box, each split halving a region along the
//! next axis, whose leaves (the regions) hold quadtrees over the sphere of directions
//! ([`quadtree`]), one for each of the six ways a surface can face (the largest
//! component of its normal on the side a path arrives from, and that component's sign):
//! a region that holds a corner of a room keeps the floor's light apart from the
//! walls', and no surface's guide sends its bounces into the surface. During a pass, every non-delta bounce of a camera path records in the
//! region of its point, at the cell of its direction, the estimate `L cos / pdf` of the
//! light that came back along it (`cos` the bounce's to the surface): its share of the
//! integral over that cell of the radiance arriving there, weighted as a diffuse
//! reflection weights it ([`Guide::record`]). After the pass ([`Guide::refine`]), each
//! region's sums become the distribution its points sample in the next pass, regions
//! that took many records split in two (their distributions copied), and each region's
//! quadtree is cut anew where the energy is, for the next pass's sums.
//!
//! Records are added as fixed-point integers, atomically: the sums, and so every later
//! pass's image, are the same bits whatever order the threads add them in. A pass's
//! sampling depends only on the guide made after the passes before it, which is what
//! keeps each pass's estimate unbiased (the bounce's density is evaluated exactly, see
//! `integrator::guide`).

pub mod quadtree;
mod space;

use crate::geometry::Aabb;
use glam::Vec3;
use quadtree::{DirSums, DirTree, Quad};
use space::{Space, SpaceIndex};
use std::sync::atomic::{AtomicU64, Ordering};

/// Records above which a region splits, times the square root of the pass's samples
/// per pixel (Müller et al.'s rule, which lets the number of regions grow as the square
/// root of the records).
pub const SPLIT_RECORDS: f64 = 4000.0;
/// `auto` guides the camera paths of a scene where more than this share of the direct
/// light at the surfaces the camera sees is blocked (measured: docs/integrators.md).
pub const AUTO_BLOCKED_SHARE: f64 = 0.5;
/// ... and where the light its surfaces receive after one bounce is spread over their
/// directions more unevenly than this (`integrator::path::bounce_light_spread`;
/// measured: docs/integrators.md).
pub const AUTO_SPREAD: f64 = 8.0;
/// Fixed-point units per unit of a record's weight (relative to the scene's brightest
/// emitter), and the largest weight kept, so that a pass's sums cannot overflow.
const FIXED: f64 = (1u64 << 24) as f64;
const LARGEST: f64 = (1u64 << 40) as f64;

/// Whether camera paths are guided.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GuidingMode {
    /// Where a measured rule says it pays (see `World::guiding_pays`).
    #[default]
    Auto,
    /// Always, for the regular tracer.
    On,
    /// Never: bounces by the BSDF (and toward mirrors and glass).
    Off,
}

impl GuidingMode {
    /// Every choice.
    pub const ALL: [GuidingMode; 3] = [GuidingMode::Auto, GuidingMode::On, GuidingMode::Off];

    /// Its name, as the command line and the Python module spell it.
    pub fn name(self) -> &'static str {
        match self {
            GuidingMode::Auto => "auto",
            GuidingMode::On => "on",
            GuidingMode::Off => "off",
        }
    }
}

/// A name that is not a guiding mode's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown guiding mode `{0}`: use auto, on or off")]
pub struct UnknownGuidingMode(pub String);

impl std::str::FromStr for GuidingMode {
    type Err = UnknownGuidingMode;
    fn from_str(s: &str) -> Result<Self, UnknownGuidingMode> {
        GuidingMode::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| UnknownGuidingMode(s.to_string()))
    }
}

/// The ways a surface can face: the axis of its normal's largest component, twice for
/// the component's sign.
pub const FACINGS: usize = 6;

/// Which of the [`FACINGS`] a surface of normal `n` (on the side paths arrive from) has.
#[inline]
pub fn facing(n: Vec3) -> usize {
    let a = n.abs();
    let axis = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    2 * axis + usize::from(n[axis] < 0.0)
}

/// What a region knows of one facing's light.
#[derive(Clone, Debug, Default)]
struct Facing {
    /// What its points sample in this pass: None until records have reached it.
    dist: Option<DirTree>,
    /// This pass's sums (a clone has the cells, with the sums at zero).
    sums: DirSums,
}

/// A surface point's place in a [`Guide`] ([`Guide::spot`]): found once per bounce, for
/// the distribution it samples and the record it makes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Spot {
    region: u32,
    facing: u8,
}

/// A leaf of the tree over space.
#[derive(Debug, Default)]
struct Region {
    facings: [Facing; FACINGS],
    /// This pass's records.
    records: AtomicU64,
}

impl Clone for Region {
    /// The same distributions and cells, no records.
    fn clone(&self) -> Region {
        Region { facings: self.facings.clone(), records: AtomicU64::new(0) }
    }
}

/// The learned distributions of a render (see the module's documentation). A clone has
/// the distributions and cells, and none of the sums of a pass in progress.
#[derive(Clone, Debug)]
pub struct Guide {
    bounds: Aabb,
    /// The weight of a record that is one fixed-point unit, times [`FIXED`].
    unit: f32,
    space: Vec<Space>,
    /// Where a point's walk down `space` starts.
    index: SpaceIndex,
    regions: Vec<Region>,
    /// Passes learned from.
    passes: u32,
}

impl Guide {
    /// A guide over the box `bounds` that knows nothing yet, for a scene whose brightest
    /// emitted radiance is about `brightest` (the scale of the records' weights).
    pub fn new(bounds: Aabb, brightest: f32) -> Guide {
        // A cube about the box: splits then halve regions into near cubes. A box that
        // is empty or not finite (a scene without shapes) gets a unit cube.
        let finite = bounds.min.is_finite() && bounds.max.is_finite() && bounds.min.cmple(bounds.max).all();
        let bounds = if finite { bounds } else { Aabb { min: Vec3::ZERO, max: Vec3::ONE } };
        let size = (bounds.max - bounds.min).max_element().max(1e-6);
        let centre = (bounds.min + bounds.max) * 0.5;
        let half = Vec3::splat(0.5 * size * 1.001);
        let bounds = Aabb { min: centre - half, max: centre + half };
        let space = vec![Space::Region(0)];
        Guide {
            index: SpaceIndex::new(&bounds, &space),
            bounds,
            unit: if brightest > 0.0 && brightest.is_finite() { brightest } else { 1.0 },
            space,
            regions: vec![Region::default()],
            passes: 0,
        }
    }

    /// Passes the guide has learned from.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// The number of regions.
    pub fn regions(&self) -> usize {
        self.regions.len()
    }

    /// Where point `p` of a surface whose normal on the side the path arrived from is
    /// `n` stands in the guide: its region and facing.
    #[inline]
    pub fn spot(&self, p: Vec3, n: Vec3) -> Spot {
        Spot { region: self.index.region(&self.space, p), facing: facing(n) as u8 }
    }

    /// The distribution that bounces from `spot` sample, if its region has learned one.
    #[inline]
    pub fn at(&self, spot: Spot) -> Option<&DirTree> {
        self.regions[spot.region as usize].facings[spot.facing as usize].dist.as_ref()
    }

    /// Records a bounce from `spot` in direction `w` along which light of estimate
    /// `weight` (the radiance that came back, times the direction's cosine to the
    /// surface, over the density the direction was drawn with) arrived. Any thread may
    /// record while others do.
    pub fn record(&self, spot: Spot, w: Vec3, weight: f32) {
        let region = &self.regions[spot.region as usize];
        region.records.fetch_add(1, Ordering::Relaxed);
        let q = (weight as f64 / self.unit as f64 * FIXED).min(LARGEST);
        if q >= 0.5 {
            region.facings[spot.facing as usize].sums.add(w, (q + 0.5) as u64);
        }
    }

    /// Forgets what was recorded since the last [`Guide::refine`] (a pass that was
    /// discarded).
    pub fn forget_pass(&mut self) {
        for r in &mut self.regions {
            *r = r.clone();
        }
    }

    /// Learns from the pass recorded since the last call, one of `spp` samples per
    /// pixel: each region's sums become its distribution (regions that took no energy
    /// keep theirs), regions of many records split, and every region's cells are cut
    /// anew for the next pass.
    pub fn refine(&mut self, spp: u64) {
        let limit = SPLIT_RECORDS * (spp.max(1) as f64).sqrt();
        let mut regions = std::mem::take(&mut self.regions);
        for f in regions.iter_mut().flat_map(|r| &mut r.facings) {
            if let Some(tree) = f.sums.distribution() {
                f.sums = DirSums::recut(&tree);
                f.dist = Some(tree);
            }
        }
        // Splits, breadth first so that node numbers follow the tree's levels.
        let mut depth_of = vec![0u32; self.space.len()];
        let mut k = 0;
        while k < self.space.len() {
            if let Space::Split { first, .. } = self.space[k] {
                depth_of[first as usize] = depth_of[k] + 1;
                depth_of[first as usize + 1] = depth_of[k] + 1;
            }
            k += 1;
        }
        let mut k = 0;
        while k < self.space.len() {
            if let Space::Region(r) = self.space[k] {
                let records = *regions[r as usize].records.get_mut() as f64;
                // Halving a region halves its records, as far as the split can tell.
                let depth = depth_of[k];
                if records > limit && depth < 60 {
                    let upper = regions[r as usize].clone();
                    *regions[r as usize].records.get_mut() = (records / 2.0) as u64;
                    upper.records.store((records / 2.0) as u64, Ordering::Relaxed);
                    regions.push(upper);
                    let first = self.space.len() as u32;
                    self.space.push(Space::Region(r));
                    self.space.push(Space::Region(regions.len() as u32 - 1));
                    depth_of.extend([depth + 1, depth + 1]);
                    self.space[k] = Space::Split { axis: (depth % 3) as u8, first };
                    continue;
                }
            }
            k += 1;
        }
        for r in &mut regions {
            *r.records.get_mut() = 0;
        }
        self.regions = regions;
        self.index = SpaceIndex::new(&self.bounds, &self.space);
        self.passes += 1;
    }

    /// The guide as bytes, for a checkpoint (taken between passes: no sums).
    pub fn encode(&self, w: &mut Vec<u8>) {
        let put = |w: &mut Vec<u8>, v: u32| w.extend_from_slice(&v.to_le_bytes());
        for v in self.bounds.min.to_array().into_iter().chain(self.bounds.max.to_array()) {
            put(w, v.to_bits());
        }
        put(w, self.unit.to_bits());
        put(w, self.passes);
        put(w, self.space.len() as u32);
        for s in &self.space {
            match *s {
                Space::Region(r) => (put(w, 3), put(w, r)),
                Space::Split { axis, first } => (put(w, axis as u32), put(w, first)),
            };
        }
        put(w, self.regions.len() as u32);
        for f in self.regions.iter().flat_map(|r| &r.facings) {
            let cells = f.sums.cells();
            put(w, cells.len() as u32);
            cells.iter().flatten().for_each(|&c| put(w, c));
            let nodes = f.dist.as_ref().map_or(&[][..], |d| &d.nodes[..]);
            put(w, nodes.len() as u32);
            for q in nodes {
                q.energy.iter().for_each(|e| put(w, e.to_bits()));
                q.child.iter().for_each(|&c| put(w, c));
            }
        }
    }

    /// The guide of [`Guide::encode`]'s bytes at the start of `data`, and the bytes
    /// after it; an error naming what is wrong otherwise.
    pub fn decode(data: &[u8]) -> Result<(Guide, &[u8]), String> {
        let mut r = Words { data };
        let mut f = [0f32; 7];
        for v in &mut f {
            *v = f32::from_bits(r.u32("the guide's box")?);
        }
        let bounds = Aabb { min: Vec3::new(f[0], f[1], f[2]), max: Vec3::new(f[3], f[4], f[5]) };
        let passes = r.u32("the guide's passes")?;
        let n_space = r.count("the guide's space nodes", 8)?;
        let mut space = Vec::with_capacity(n_space);
        for _ in 0..n_space {
            let (kind, index) = (r.u32("a space node")?, r.u32("a space node")?);
            space.push(match kind {
                3 => Space::Region(index),
                0..=2 => Space::Split { axis: kind as u8, first: index },
                _ => return Err(format!("a space node of kind {kind}")),
            });
        }
        let n_regions = r.count("the guide's regions", 8 * FACINGS)?;
        let mut regions = Vec::with_capacity(n_regions);
        for _ in 0..n_regions {
            let mut facings: [Facing; FACINGS] = Default::default();
            for f in &mut facings {
                *f = Self::decode_facing(&mut r)?;
            }
            regions.push(Region { facings, records: AtomicU64::new(0) });
        }
        check(&bounds, f[6], &space, regions.len())?;
        let index = SpaceIndex::new(&bounds, &space);
        Ok((Guide { bounds, unit: f[6], space, index, regions, passes }, r.data))
    }

    /// One facing's cells and distribution, as [`Guide::encode`] wrote them.
    fn decode_facing(r: &mut Words) -> Result<Facing, String> {
        let n_cells = r.count("a region's cells", 16)?;
        let cells = (0..n_cells).map(|_| r.quad("a region's cells")).collect::<Result<Vec<_>, _>>()?;
        let sums = DirSums::from_cells(cells).ok_or("a region's cells do not form a tree")?;
        let n_nodes = r.count("a region's distribution", 32)?;
        let mut nodes = Vec::with_capacity(n_nodes);
        for _ in 0..n_nodes {
            let energy = r.quad("a distribution node")?.map(f32::from_bits);
            let child = r.quad("a distribution node")?;
            nodes.push(Quad { energy, child });
        }
        if !nodes.is_empty() && !valid_distribution(&nodes) {
            return Err("a region's distribution is not a tree of positive energy".into());
        }
        let dist = (!nodes.is_empty()).then(|| DirTree::new(nodes));
        Ok(Facing { dist, sums })
    }
}

/// Whether decoded parts make a guide: the space tree a tree (every split's children
/// and every region in range, children after their parents, each of the `regions` in
/// one leaf), the box finite and the unit positive.
fn check(bounds: &Aabb, unit: f32, space: &[Space], regions: usize) -> Result<(), String> {
    let n = space.len();
    let mut seen = vec![false; regions];
    for (i, s) in space.iter().enumerate() {
        match *s {
            Space::Split { first, .. } if (first as usize) > i && (first as usize) + 1 < n => {}
            Space::Region(r) if (r as usize) < seen.len() && !seen[r as usize] => seen[r as usize] = true,
            _ => return Err(format!("space node {i} is not part of a tree")),
        }
    }
    let finite = bounds.min.is_finite() && bounds.max.is_finite() && unit > 0.0;
    if n == 0 || !finite || seen.iter().any(|s| !s) {
        return Err("the guide's space tree or box is incomplete".into());
    }
    Ok(())
}

/// Whether a decoded distribution can be sampled and evaluated: energies finite and not
/// negative, the root's total positive, children below their nodes, and every split
/// cell of positive energy split into a node of positive total (nodes below cells of
/// no energy, which the cut may keep, are never reached).
fn valid_distribution(nodes: &[Quad]) -> bool {
    let n = nodes.len() as u32;
    let total = |q: &Quad| q.energy.iter().sum::<f32>();
    let finite =
        nodes.iter().all(|q| q.energy.iter().all(|e| e.is_finite() && *e >= 0.0) && total(q).is_finite());
    finite
        && nodes.first().is_some_and(|root| total(root) > 0.0)
        && nodes.iter().enumerate().all(|(i, q)| {
            (0..4).all(|c| {
                let k = q.child[c];
                k == 0 || (k > i as u32 && k < n && (q.energy[c] == 0.0 || total(&nodes[k as usize]) > 0.0))
            })
        })
}

/// Little-endian words read off the front of a byte slice.
struct Words<'a> {
    data: &'a [u8],
}

impl Words<'_> {
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let Some((head, rest)) = self.data.split_first_chunk::<4>() else {
            return Err(format!("ends in {what}"));
        };
        self.data = rest;
        Ok(u32::from_le_bytes(*head))
    }

    /// A count of items of `bytes` bytes each, no more than the bytes left hold.
    fn count(&mut self, what: &str, bytes: usize) -> Result<usize, String> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(bytes) > self.data.len() {
            return Err(format!("{what}: {n} do not fit in the bytes left"));
        }
        Ok(n)
    }

    fn quad(&mut self, what: &str) -> Result<[u32; 4], String> {
        Ok([self.u32(what)?, self.u32(what)?, self.u32(what)?, self.u32(what)?])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;
    use crate::sampling::uniform_sphere;

    fn unit_box() -> Aabb {
        Aabb { min: Vec3::ZERO, max: Vec3::ONE }
    }

    /// Records light from +z in the lower half of the box and from -x in the upper.
    fn train(guide: &mut Guide, rng: &mut Rng, n: usize) {
        for _ in 0..n {
            let p = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform());
            let w = uniform_sphere(rng.uniform2());
            let lit = if p.x < 0.5 { w.z > 0.8 } else { w.x < -0.8 };
            guide.record(guide.spot(p, Vec3::Z), w, if lit { 4.0 } else { 0.01 });
        }
    }

    #[test]
    fn regions_learn_where_their_light_comes_from() {
        let mut guide = Guide::new(unit_box(), 1.0);
        assert!(guide.at(guide.spot(Vec3::splat(0.5), Vec3::Z)).is_none(), "nothing learned yet");
        let mut rng = Rng::new(3, 3, 3);
        for pass in 0..4u64 {
            train(&mut guide, &mut rng, 40_000 << pass);
            guide.refine(1 << pass);
        }
        assert!(guide.regions() > 4, "{} regions", guide.regions());
        let low = guide.at(guide.spot(Vec3::new(0.2, 0.5, 0.5), Vec3::Z)).expect("learned");
        let high = guide.at(guide.spot(Vec3::new(0.8, 0.5, 0.5), Vec3::Z)).expect("learned");
        assert!(
            guide.at(guide.spot(Vec3::new(0.2, 0.5, 0.5), -Vec3::Z)).is_none(),
            "nothing learned facing down"
        );
        assert!(low.pdf(Vec3::Z) > 10.0 * low.pdf(-Vec3::X), "lower half lit from +z");
        assert!(high.pdf(-Vec3::X) > 10.0 * high.pdf(Vec3::Z), "upper half lit from -x");
    }

    /// The same records in any order give the same guide, and a discarded pass leaves
    /// no trace.
    #[test]
    fn order_and_discarded_passes_do_not_matter() {
        let records: Vec<(Vec3, Vec3, f32)> = {
            let mut rng = Rng::new(8, 1, 2);
            (0..30_000)
                .map(|_| {
                    let p = Vec3::new(rng.uniform(), rng.uniform(), rng.uniform());
                    (p, uniform_sphere(rng.uniform2()), rng.uniform() * 3.0)
                })
                .collect()
        };
        let mut a = Guide::new(unit_box(), 2.0);
        let mut b = Guide::new(unit_box(), 2.0);
        records.iter().for_each(|&(p, w, x)| a.record(a.spot(p, w), w, x));
        records.iter().step_by(3).for_each(|&(p, w, x)| b.record(b.spot(p, w), w, x));
        b.forget_pass();
        records.iter().rev().for_each(|&(p, w, x)| b.record(b.spot(p, w), w, x));
        a.refine(4);
        b.refine(4);
        let (mut ea, mut eb) = (Vec::new(), Vec::new());
        a.encode(&mut ea);
        b.encode(&mut eb);
        assert_eq!(ea, eb);
    }

    /// A scene without shapes has an empty box: its guide is still one that a
    /// checkpoint can hold.
    #[test]
    fn an_empty_box_gives_a_valid_guide() {
        let mut guide = Guide::new(Aabb::EMPTY, 0.0);
        guide.record(guide.spot(Vec3::ZERO, Vec3::Z), Vec3::Z, 1.0);
        guide.refine(1);
        let mut bytes = Vec::new();
        guide.encode(&mut bytes);
        assert!(Guide::decode(&bytes).is_ok());
    }

    #[test]
    fn encoding_round_trips_and_damage_is_an_error() {
        let mut guide = Guide::new(unit_box(), 1.0);
        let mut rng = Rng::new(4, 4, 4);
        for pass in 0..3u64 {
            train(&mut guide, &mut rng, 20_000 << pass);
            guide.refine(1 << pass);
        }
        let mut bytes = Vec::new();
        guide.encode(&mut bytes);
        bytes.extend_from_slice(b"rest");
        let (back, rest) = Guide::decode(&bytes).expect("decodes");
        assert_eq!(rest, b"rest");
        let mut again = Vec::new();
        back.encode(&mut again);
        assert_eq!(again[..], bytes[..bytes.len() - 4]);
        for cut in [0, 3, 40, bytes.len() / 2, bytes.len() - 5] {
            assert!(Guide::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        // A space node pointing at itself.
        let mut bad = bytes.clone();
        let at = 4 * 9 + 4;
        bad[at..at + 4].copy_from_slice(&0u32.to_le_bytes());
        bad[at + 4..at + 8].copy_from_slice(&0u32.to_le_bytes());
        assert!(Guide::decode(&bad).is_err());
    }
}
