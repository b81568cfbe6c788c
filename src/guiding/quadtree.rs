//! Distributions over the sphere of directions as quadtrees over the unit square.
//!
//! A direction maps to the square by the cylindrical equal-area map (`z = 2 x - 1`,
//! `phi = 2 pi y`), whose Jacobian is constant: a cell's share of the square is its share
//! of the sphere, and a density over the square is `4 pi` times the density over solid
//! angle. A quadtree's node splits its square into four cells (quadrant `c`: `x` half
//! `c & 1`, `y` half `c >> 1`), each either a leaf or a node of its own; the density is
//! piecewise constant, at a point the product over the nodes on the way down of
//! `4 e_c / e` (the cell's energy over the node's).
//!
//! [`DirTree`] is a distribution to sample; [`DirSums`] is the same kind of tree whose
//! leaves add up the energy of a pass's records, with integer sums that any order of
//! additions leaves the same.

use crate::base::wide::{W, W3, Wf, Wm};
use crate::sampling::{ONE_MINUS_EPS, atan2_turns, atan2_turns_lanes, sin_cos_turn};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;
use std::sync::atomic::{AtomicU64, Ordering};

/// Nodes below the root, at most: cells of 4^-20 of the sphere.
pub const MAX_DEPTH: u32 = 20;
/// The share of a tree's energy above which a cell is split for the next pass (Müller et
/// al. use 1%; with the records' cosine, 2% measured 1% to 11% less error at equal
/// samples and smaller trees on the rooms of docs/integrators.md, 0.5% and 5% more).
pub const SPLIT_SHARE: f64 = 0.02;

/// The point of the unit square of direction `w` (unit length).
#[inline]
pub fn to_square(w: Vec3) -> Vec2 {
    let x = ((w.z + 1.0) * 0.5).clamp(0.0, ONE_MINUS_EPS);
    Vec2::new(x, atan2_turns(w.y, w.x).clamp(0.0, ONE_MINUS_EPS))
}

/// [`to_square`] of each lane, the same operations: the same bits.
#[inline(always)]
pub fn to_square_lanes(w: W3) -> (Wf, Wf) {
    let (zero, top) = (Wf::splat(0.0), Wf::splat(ONE_MINUS_EPS));
    let x = ((w.z + Wf::splat(1.0)) * Wf::splat(0.5)).max(zero).min(top);
    (x, atan2_turns_lanes(w.y, w.x).max(zero).min(top))
}

/// The direction of point `p` of the unit square.
#[inline]
pub fn to_direction(p: Vec2) -> Vec3 {
    let z = 2.0 * p.x - 1.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = sin_cos_turn(p.y);
    Vec3::new(r * c, r * s, z)
}

/// The quadrant of point `p` of a node's square, and `p` in that quadrant's square.
#[inline]
fn descend(p: Vec2) -> (usize, Vec2) {
    let (bx, by) = (p.x >= 0.5, p.y >= 0.5);
    let c = usize::from(bx) + 2 * usize::from(by);
    let q = Vec2::new(2.0 * p.x - f32::from(u8::from(bx)), 2.0 * p.y - f32::from(u8::from(by)));
    (c, q)
}

/// A node of a distribution: its cells' energies and, for each cell that is split, the
/// index of its node (0 for a leaf cell: the root is no one's child).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quad {
    pub(crate) energy: [f32; 4],
    pub(crate) child: [u32; 4],
}

/// A leaf cell of a distribution: its corner and side in the unit square, and its
/// entry of the alias table: the share of its slot it keeps, and the cell that takes
/// the rest.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cell {
    corner: Vec2,
    side: f32,
    /// The density (solid angle) in the cell, as [`DirTree::pdf`] computes it.
    density: f32,
    keep: f32,
    alias: u32,
}

/// Levels of the tree that [`DirTree::pdf`] looks up in a table, and the table's cells
/// across the square.
const START_LEVELS: usize = 4;
const GRID: usize = 1 << START_LEVELS;
/// A [`Start`] in a leaf: its density is the whole answer.
const LEAF_START: u32 = u32::MAX;

/// Where the density of a table cell's points is found: in `node`, from `density` on.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Start {
    node: u32,
    density: f32,
}

/// Where a density's descent is: done with the density, or at a node (its index, the
/// point in its square, the density of the levels above it).
#[derive(Clone, Copy)]
enum Descent {
    Done(f32),
    Below((usize, Vec2, f32)),
}

/// A node of a distribution as its density's descent reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
struct Step {
    prob: [f32; 4],
    child: [u32; 4],
}

/// A piecewise-constant distribution over directions, to sample and to evaluate.
#[derive(Clone, Debug, PartialEq)]
pub struct DirTree {
    /// The nodes, the root first, every node before its children.
    pub(crate) nodes: Vec<Quad>,
    /// Each node's cells' probabilities given the node (energy over the node's total)
    /// and children, side by side: one cache line a level of a descent.
    steps: Vec<Step>,
    /// The leaf cells of positive energy, with the alias table over them (Walker's
    /// method, Vose's construction): a cell is drawn in constant time, however deep.
    cells: Vec<Cell>,
    /// The first [`START_LEVELS`] of the tree as a [`GRID`] x [`GRID`] table.
    starts: Vec<Start>,
}

impl DirTree {
    /// The distribution of these nodes (each with a positive total energy, every split
    /// cell's energy positive).
    pub(crate) fn new(nodes: Vec<Quad>) -> DirTree {
        let probs: Vec<[f32; 4]> = nodes
            .iter()
            .map(|q| {
                let total = q.energy[0] + q.energy[1] + q.energy[2] + q.energy[3];
                q.energy.map(|e| e / total)
            })
            .collect();
        // The leaf cells, their probabilities (products of the shares down to them) and
        // densities (the same products as `pdf` takes, in its order).
        let mut leaves: Vec<Leaf> = Vec::new();
        let mut todo = vec![(0usize, Vec2::ZERO, 1.0f32, 1.0f64, 1.0 / (4.0 * PI))];
        while let Some((n, corner, side, p, density)) = todo.pop() {
            for (c, &prob) in probs[n].iter().enumerate() {
                let half = 0.5 * side;
                let at = corner + Vec2::new((c & 1) as f32, (c >> 1) as f32) * half;
                let (pc, dc) = (p * f64::from(prob), density * (4.0 * prob));
                match nodes[n].child[c] {
                    _ if !(pc > 0.0) => {}
                    0 => leaves.push(Leaf { corner: at, side: half, prob: pc, density: dc }),
                    k => todo.push((k as usize, at, half, pc, dc)),
                }
            }
        }
        let cells = alias_table(&leaves);
        let steps = probs.iter().zip(&nodes).map(|(&prob, q)| Step { prob, child: q.child }).collect();
        let mut tree = DirTree { nodes, steps, cells, starts: Vec::new() };
        tree.starts = (0..GRID * GRID).map(|i| tree.start_of(i % GRID, i / GRID)).collect();
        tree
    }

    /// Where [`DirTree::pdf`] goes on from for the points of the table's cell `(x, y)`:
    /// the node [`START_LEVELS`] down whose square it is, or the leaf above it, and the
    /// density so far, by the steps [`DirTree::density_below`] takes.
    fn start_of(&self, x: usize, y: usize) -> Start {
        let (mut node, mut density) = (0usize, 1.0 / (4.0 * PI));
        for level in 0..START_LEVELS {
            let shift = START_LEVELS - 1 - level;
            let c = (x >> shift & 1) + 2 * (y >> shift & 1);
            let prob = self.steps[node].prob[c];
            density *= 4.0 * prob;
            match self.steps[node].child[c] {
                _ if prob == 0.0 => return Start { node: LEAF_START, density: 0.0 },
                0 => return Start { node: LEAF_START, density },
                k => node = k as usize,
            }
        }
        Start { node: node as u32, density }
    }

    /// A direction drawn from the distribution with the uniform numbers `u`, and the
    /// density of its cell: a leaf cell by the alias table (`u.x` picks a slot and,
    /// rescaled, the position across the cell), then a uniform point in it. The density
    /// is [`DirTree::pdf`]'s of the direction (the same bits), but within f32 rounding
    /// of a cell's edge, where the direction maps back to the neighbour's.
    pub fn sample(&self, u: Vec2) -> (Vec3, f32) {
        let (slot, frac) = self.slot(u.x);
        let (cell, v) = self.drawn_cell(slot, frac);
        self.point_in(cell, Vec2::new(v, u.y))
    }

    /// The alias table's slot that `u` picks, and `u`'s place across the slot.
    #[inline(always)]
    fn slot(&self, u: f32) -> (usize, f32) {
        let n = self.cells.len();
        let x = u * n as f32;
        let slot = (x as usize).min(n - 1);
        (slot, (x - slot as f32).clamp(0.0, ONE_MINUS_EPS))
    }

    /// The cell that slot `slot` gives at `frac` (its own or its alias), and `frac`
    /// rescaled across that cell's share of the slot.
    #[inline(always)]
    fn drawn_cell(&self, slot: usize, frac: f32) -> (usize, f32) {
        let s = &self.cells[slot];
        if frac < s.keep {
            (slot, frac / s.keep)
        } else {
            (s.alias as usize, (frac - s.keep) / (1.0 - s.keep))
        }
    }

    /// The direction at `v` across cell `cell` (in the cell's square), and its density.
    #[inline(always)]
    fn point_in(&self, cell: usize, v: Vec2) -> (Vec3, f32) {
        let cell = &self.cells[cell];
        let v = v.clamp(Vec2::ZERO, Vec2::splat(ONE_MINUS_EPS));
        let p = (cell.corner + v * cell.side).clamp(Vec2::ZERO, Vec2::splat(ONE_MINUS_EPS));
        (to_direction(p), cell.density)
    }

    /// The density (solid angle) with which [`DirTree::sample`] draws direction `w`.
    pub fn pdf(&self, w: Vec3) -> f32 {
        self.pdf_at(to_square(w))
    }

    /// [`DirTree::pdf`] of the direction of point `p` of the unit square.
    #[inline]
    pub fn pdf_at(&self, p: Vec2) -> f32 {
        let mut at = match self.start(p) {
            Descent::Done(density) => return density,
            Descent::Below(at) => at,
        };
        loop {
            match self.step(at) {
                Descent::Done(density) => return density,
                Descent::Below(next) => at = next,
            }
        }
    }

    /// Where [`DirTree::pdf_at`]'s descent to point `p` starts: the first levels from
    /// the table, then the node where it ends, `p` in that node's square.
    #[inline(always)]
    fn start(&self, p: Vec2) -> Descent {
        // Truncation is the floor here (`p` is in [0, 1)), without a library call.
        let (gx, gy) =
            (((p.x * GRID as f32) as usize).min(GRID - 1), ((p.y * GRID as f32) as usize).min(GRID - 1));
        let s = self.starts[gy * GRID + gx];
        if s.node == LEAF_START {
            return Descent::Done(s.density);
        }
        Descent::Below((s.node as usize, p * GRID as f32 - Vec2::new(gx as f32, gy as f32), s.density))
    }

    /// One level of the descent at `(node, p, density)`: point `p` of the node's square,
    /// `density` that of the levels above it.
    #[inline(always)]
    fn step(&self, (node, p, density): (usize, Vec2, f32)) -> Descent {
        let step = &self.steps[node];
        let (c, inner) = descend(p);
        let prob = step.prob[c];
        let density = density * (4.0 * prob);
        // A cell without energy may still be split (the cut follows the last pass's
        // energy): nothing below it is ever drawn.
        match step.child[c] {
            _ if prob == 0.0 => Descent::Done(0.0),
            0 => Descent::Done(density),
            k => Descent::Below((k as usize, inner, density)),
        }
    }

    /// The number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the tree has no node (never, for a tree made by this module).
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }
}

/// [`DirTree::sample`] of each lane of `on` from its distribution `trees[i]` with the
/// numbers `(ux, uy)`: the directions and their densities (lanes without a
/// distribution left at zero), the same bits. Each step loads for every lane before
/// the next step uses the loads, so that the lanes' cache misses overlap (the tables
/// of a render's distributions are megabytes).
#[inline(always)]
pub fn sample_lanes(trees: &[Option<&DirTree>; W], on: Wm, ux: Wf, uy: Wf) -> (W3, Wf) {
    let (mut cell, mut v) = ([0usize; W], [0f32; W]);
    for i in on.lanes() {
        if let Some(t) = trees[i] {
            (cell[i], v[i]) = t.slot(ux.0[i]);
        }
    }
    for i in on.lanes() {
        if let Some(t) = trees[i] {
            (cell[i], v[i]) = t.drawn_cell(cell[i], v[i]);
        }
    }
    let (mut w, mut density) = (W3::ZERO, Wf::splat(0.0));
    for i in on.lanes() {
        if let Some(t) = trees[i] {
            let (wi, d) = t.point_in(cell[i], Vec2::new(v[i], uy.0[i]));
            w.set(i, wi);
            density.0[i] = d;
        }
    }
    (w, density)
}

/// [`DirTree::pdf_at`] of each lane of `on` at its point `(x, y)` of the square in its
/// distribution `trees[i]` (zero where it has none), the same bits. The lanes go down
/// their trees a level at a time, each level loading for every lane before the next
/// uses the loads, so that the lanes' cache misses overlap where one lane's descent
/// would wait on each of its own.
#[inline(always)]
pub fn pdf_lanes(trees: &[Option<&DirTree>; W], on: Wm, x: Wf, y: Wf) -> Wf {
    let mut density = Wf::splat(0.0);
    let (mut here, mut open) = ([(0, Vec2::ZERO, 0.0); W], 0u32);
    for i in on.lanes() {
        let Some(t) = trees[i] else { continue };
        match t.start(Vec2::new(x.0[i], y.0[i])) {
            Descent::Done(d) => density.0[i] = d,
            Descent::Below(at) => (here[i], open) = (at, open | 1 << i),
        }
    }
    // Every lane still below one level further, until none is.
    while open != 0 {
        let mut lanes = open;
        while lanes != 0 {
            let i = lanes.trailing_zeros() as usize;
            lanes &= lanes - 1;
            let Some(t) = trees[i] else { continue };
            match t.step(here[i]) {
                Descent::Done(d) => (density.0[i], open) = (d, open & !(1 << i)),
                Descent::Below(at) => here[i] = at,
            }
        }
    }
    density
}

/// A leaf cell as the tree gives it.
struct Leaf {
    corner: Vec2,
    side: f32,
    prob: f64,
    density: f32,
}

/// The alias table of the leaf cells (probabilities summing to one, up to rounding):
/// each slot keeps its own cell with probability `keep` and gives the rest to `alias`,
/// so that every cell is drawn with its probability.
fn alias_table(leaves: &[Leaf]) -> Vec<Cell> {
    let n = leaves.len();
    let total: f64 = leaves.iter().map(|l| l.prob).sum();
    let mut scaled: Vec<f64> = leaves.iter().map(|l| l.prob / total * n as f64).collect();
    let mut cells: Vec<Cell> = leaves
        .iter()
        .enumerate()
        .map(|(i, l)| Cell { corner: l.corner, side: l.side, density: l.density, keep: 1.0, alias: i as u32 })
        .collect();
    let (mut small, mut large): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| scaled[i] < 1.0);
    while let (Some(&s), Some(&l)) = (small.last(), large.last()) {
        small.pop();
        cells[s].keep = scaled[s] as f32;
        cells[s].alias = l as u32;
        scaled[l] -= 1.0 - scaled[s];
        if scaled[l] < 1.0 {
            large.pop();
            small.push(l);
        }
    }
    // What is left keeps its slot whole (rounding leaves some a hair from one).
    for i in small.into_iter().chain(large) {
        cells[i].keep = 1.0;
    }
    cells
}

/// A quadtree whose leaf cells add up records' energies in fixed point, so that the
/// sums do not depend on the order records arrive in.
#[derive(Debug)]
pub struct DirSums {
    /// Each node's children, as in [`Quad`]: apart from the sums, so that a record's
    /// descent reads four nodes a cache line.
    child: Vec<[u32; 4]>,
    /// Each node's cells' sums.
    sum: Vec<[AtomicU64; 4]>,
}

impl Clone for DirSums {
    /// The same cells, with the sums at zero.
    fn clone(&self) -> DirSums {
        DirSums::of_cells(self.cells())
    }
}

impl DirSums {
    /// A tree of one node (four cells), its sums at zero.
    pub fn new() -> DirSums {
        DirSums::of_cells(vec![[0; 4]])
    }

    /// A tree of the given nodes' children (as [`DirSums::cells`] gives them), sums at
    /// zero; None unless every child index points below its node and within the list.
    pub fn from_cells(cells: Vec<[u32; 4]>) -> Option<DirSums> {
        let n = cells.len() as u32;
        let ok = n > 0
            && cells.iter().enumerate().all(|(i, c)| c.iter().all(|&k| k == 0 || (k > i as u32 && k < n)));
        ok.then(|| DirSums::of_cells(cells))
    }

    fn of_cells(cells: Vec<[u32; 4]>) -> DirSums {
        DirSums { sum: cells.iter().map(|_| Default::default()).collect(), child: cells }
    }

    /// Each node's children.
    pub fn cells(&self) -> Vec<[u32; 4]> {
        self.child.clone()
    }

    /// Adds `amount` to the leaf cell of direction `w`.
    pub fn add(&self, w: Vec3, amount: u64) {
        let mut p = to_square(w);
        let mut node = 0usize;
        loop {
            let (c, inner) = descend(p);
            match self.child[node][c] {
                0 => {
                    self.sum[node][c].fetch_add(amount, Ordering::Relaxed);
                    return;
                }
                k => (node, p) = (k as usize, inner),
            }
        }
    }

    /// Every cell's sum, its sub-cells' for a split one, in fixed point.
    fn totals(&self) -> Vec<[u64; 4]> {
        let mut out: Vec<[u64; 4]> =
            self.sum.iter().map(|q| q.each_ref().map(|s| s.load(Ordering::Relaxed))).collect();
        // Children come after their parents: the last nodes are complete first.
        for i in (0..self.child.len()).rev() {
            for c in 0..4 {
                let k = self.child[i][c] as usize;
                if k != 0 {
                    out[i][c] = out[k].iter().fold(0u64, |a, &b| a.saturating_add(b));
                }
            }
        }
        out
    }

    /// The distribution of the sums, each fixed-point unit `unit`; None when they are
    /// all zero.
    pub fn distribution(&self) -> Option<DirTree> {
        let totals = self.totals();
        if totals[0].iter().all(|&s| s == 0) {
            return None;
        }
        let nodes = self
            .child
            .iter()
            .zip(&totals)
            .map(|(&child, t)| Quad { energy: t.map(|s| s as f32), child })
            .collect();
        Some(DirTree::new(nodes))
    }

    /// The cells for the next pass's sums, cut where `tree`'s energy is: every cell with
    /// more than [`SPLIT_SHARE`] of the whole is split, down to [`MAX_DEPTH`] (a leaf
    /// cell's energy shared evenly by its quarters), and the rest are leaves.
    pub fn recut(tree: &DirTree) -> DirSums {
        let q = &tree.nodes[0];
        let whole: f64 = q.energy.iter().map(|&e| e as f64).sum();
        // Each pending node: its index in `cells`, the tree's node (if it has one) and
        // the energies of its cells, its depth.
        let mut cells: Vec<[u32; 4]> = vec![[0; 4]];
        let mut todo = vec![(0usize, Some(0usize), q.energy.map(f64::from), 1u32)];
        while let Some((at, old, energy, depth)) = todo.pop() {
            for c in 0..4 {
                if depth >= MAX_DEPTH || !(energy[c] > SPLIT_SHARE * whole) {
                    continue;
                }
                let below = old.map(|o| tree.nodes[o].child[c]).filter(|&k| k != 0).map(|k| k as usize);
                let quarters = match below {
                    Some(k) => tree.nodes[k].energy.map(f64::from),
                    None => [energy[c] / 4.0; 4],
                };
                let index = cells.len();
                cells.push([0; 4]);
                cells[at][c] = index as u32;
                todo.push((index, below, quarters, depth + 1));
            }
        }
        DirSums::of_cells(cells)
    }
}

impl Default for DirSums {
    fn default() -> DirSums {
        DirSums::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::Rng;
    use crate::sampling::uniform_sphere;

    /// A tree trained on directions around two lobes, with a few sums in between.
    fn trained() -> DirTree {
        let mut sums = DirSums::new();
        let mut rng = Rng::new(5, 3, 1);
        let lobes = [Vec3::new(0.3, 0.5, 0.81).normalize(), Vec3::new(-0.7, 0.1, -0.7).normalize()];
        for round in 0..4 {
            for _ in 0..20_000 {
                let w = uniform_sphere(rng.uniform2());
                let near = lobes.iter().map(|l| w.dot(*l)).fold(-1.0f32, f32::max);
                sums.add(w, if near > 0.9 { 1000 } else { 1 + (rng.uniform() * 3.0) as u64 });
            }
            let tree = sums.distribution().expect("energy recorded");
            if round < 3 {
                sums = DirSums::recut(&tree);
            } else {
                return tree;
            }
        }
        unreachable!()
    }

    #[test]
    fn square_map_round_trips() {
        let mut rng = Rng::new(1, 2, 3);
        for _ in 0..10_000 {
            let w = uniform_sphere(rng.uniform2());
            let back = to_direction(to_square(w));
            assert!((back - w).length() < 2e-5, "{w} -> {back}");
        }
    }

    /// The density integrates to one over the sphere, and the tree refined where its
    /// energy is has split near the lobes.
    #[test]
    fn density_integrates_to_one() {
        let tree = trained();
        assert!(tree.len() > 20, "{} nodes", tree.len());
        let mut rng = Rng::new(7, 7, 7);
        let n = 2_000_000;
        let sum: f64 = (0..n).map(|_| tree.pdf(uniform_sphere(rng.uniform2())) as f64).sum();
        let integral = sum * 4.0 * std::f64::consts::PI / n as f64;
        assert!((integral - 1.0).abs() < 0.01, "integral {integral}");
    }

    /// The lanes' lockstep descent is `pdf_at` of each lane's own tree, bit for bit;
    /// lanes without a tree or outside the mask give zero.
    #[test]
    fn lanes_look_up_what_single_lookups_do() {
        // A trained tree, and a chain twelve levels deep (below the table's four),
        // through a different quadrant at each level, with an empty cell on the way.
        let chain: Vec<Quad> = (0..12u32)
            .map(|k| {
                let c = (k % 4) as usize;
                let mut q = Quad { energy: [1.0, 2.0, 0.0, 3.0], child: [0; 4] };
                q.energy[c] = 20.0;
                if k < 11 {
                    q.child[c] = k + 1;
                }
                q
            })
            .collect();
        let (a, b) = (trained(), DirTree::new(chain));
        let mut rng = Rng::new(9, 1, 4);
        for round in 0..200 {
            let trees: [Option<&DirTree>; W] = std::array::from_fn(|i| match (i + round) % 4 {
                0 => None,
                1 => Some(&b),
                _ => Some(&a),
            });
            // Points where the trained tree is deep (its own samples), and anywhere.
            let points: [Vec2; W] = std::array::from_fn(|i| match i % 3 {
                0 => to_square(a.sample(rng.uniform2()).0),
                1 => to_square(b.sample(rng.uniform2()).0),
                _ => rng.uniform2(),
            });
            let (x, y) = (Wf(points.map(|p| p.x)), Wf(points.map(|p| p.y)));
            let on = Wm(std::array::from_fn(|i| if (i + round) % 5 == 0 { 0 } else { u32::MAX }));
            let got = pdf_lanes(&trees, on, x, y);
            for (i, tree) in trees.iter().enumerate() {
                let want = match tree {
                    Some(t) if on.get(i) => t.pdf_at(Vec2::new(x.0[i], y.0[i])),
                    _ => 0.0,
                };
                assert_eq!(got.0[i].to_bits(), want.to_bits(), "lane {i} of round {round}");
            }
        }
    }

    /// Samples follow the density: a chi-square test over 64 x 64 bins of the square.
    #[test]
    fn samples_follow_the_density() {
        let tree = trained();
        const B: usize = 64;
        let n = 1_000_000usize;
        let mut counts = vec![0f64; B * B];
        let mut off_edge = 0usize;
        let mut rng = Rng::new(2, 9, 4);
        for _ in 0..n {
            let (w, density) = tree.sample(rng.uniform2());
            assert!((w.length() - 1.0).abs() < 1e-4);
            // The cell's density is the direction's, but where f32 rounding carries a
            // point on a cell's edge over to the neighbour.
            off_edge += usize::from(density != tree.pdf(w));
            let p = to_square(w);
            counts[(p.y * B as f32) as usize * B + (p.x * B as f32) as usize] += 1.0;
        }
        // Expected counts by integrating the density over each bin (the bins are finer
        // than most cells, so a few points per bin suffice; 8 x 8 of them).
        let mut chi2 = 0.0;
        let mut dof = 0;
        for by in 0..B {
            for bx in 0..B {
                let mut e = 0.0f64;
                for j in 0..8 {
                    for i in 0..8 {
                        let p = Vec2::new(
                            (bx as f32 + (i as f32 + 0.5) / 8.0) / B as f32,
                            (by as f32 + (j as f32 + 0.5) / 8.0) / B as f32,
                        );
                        e += tree.pdf(to_direction(p)) as f64 * 4.0 * std::f64::consts::PI;
                    }
                }
                let expected = e / 64.0 / (B * B) as f64 * n as f64;
                if expected > 5.0 {
                    let d = counts[by * B + bx] - expected;
                    chi2 += d * d / expected;
                    dof += 1;
                }
            }
        }
        assert!(off_edge <= n / 100_000, "{off_edge} samples of another cell's density");
        // For large dof, chi2 / dof stays near 1; 1.15 is far beyond the 1e-4 tail.
        assert!(dof > 1000 && chi2 / (dof as f64) < 1.15, "chi2 {chi2} over {dof} bins");
    }

    #[test]
    fn sums_are_kept_where_they_fall_and_cut_where_the_energy_is() {
        let sums = DirSums::new();
        assert!(sums.distribution().is_none(), "no energy, no distribution");
        let w = Vec3::new(0.0, 0.0, 1.0);
        sums.add(w, 1000);
        let tree = sums.distribution().expect("energy");
        assert!(tree.pdf(w) > 4.0 / (4.0 * PI) * 0.99, "all in one quadrant");
        let cut = DirSums::recut(&tree);
        // One cell holds everything: it splits, and so do its quarters (a quarter each
        // of its energy) and theirs (1/16), but not the next (1/64, under 2%).
        assert_eq!(cut.cells().len(), 1 + 1 + 4 + 16);
        assert!(DirSums::from_cells(cut.cells()).is_some());
        assert!(DirSums::from_cells(vec![[0, 0, 0, 0], [1, 0, 0, 0]]).is_none(), "a loop");
        assert!(DirSums::from_cells(vec![[5, 0, 0, 0]]).is_none(), "out of range");
    }
}
