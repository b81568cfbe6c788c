//! The guide's tree over space, and the table that starts its descent.
//!
//! The tree halves the guide's box at the middle of one axis per split. A point's
//! region is found by walking down from the root, one comparison with a midpoint (and
//! one dependent load) per level, and the levels' directions are data, not patterns a
//! branch predictor learns. [`SpaceIndex`] does the first levels at once: along each
//! axis the midpoints of the first [`GRID_LEVELS`] splits, computed by the same
//! operations the walk uses, are searched without branches (the search compares with
//! the same midpoints in the same order as the walk, so it ends in the same cell), and a
//! table over the grid of those cells gives the deepest node that holds the whole cell.
//! Below it the walk goes on as before, from that node's box: the same region, bits and
//! all, as the walk from the root.

use crate::geometry::Aabb;
use glam::Vec3;

/// Splits along each axis that the table resolves.
pub const GRID_LEVELS: u32 = 4;
/// Cells of the table along each axis.
const GRID: usize = 1 << GRID_LEVELS;

/// A node of the tree over space.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Space {
    /// A region, by index.
    Region(u32),
    /// Split at the middle along `axis`: the lower half is node `first`, the upper
    /// `first + 1`.
    Split { axis: u8, first: u32 },
}

/// Where the walk down the tree over space starts, by grid cell (see the module's
/// documentation).
#[derive(Clone, Debug)]
pub(super) struct SpaceIndex {
    /// Along each axis, the box's sides and the midpoints between them, in grid order.
    planes: [[f32; GRID + 1]; 3],
    /// Per grid cell (x fastest), the node to start from.
    start: Vec<u32>,
    /// Per node that starts some cell's walk, its box as the walk computes it.
    lo: Vec<Vec3>,
    hi: Vec<Vec3>,
}

impl SpaceIndex {
    /// The index of tree `space` (root first, children after their parents) over `bounds`.
    pub fn new(bounds: &Aabb, space: &[Space]) -> SpaceIndex {
        let mut planes = [[0f32; GRID + 1]; 3];
        for (a, pl) in planes.iter_mut().enumerate() {
            pl[0] = bounds.min[a];
            pl[GRID] = bounds.max[a];
            fill_midpoints(pl, 0, GRID);
        }
        let mut index = SpaceIndex {
            planes,
            start: vec![0; GRID * GRID * GRID],
            lo: vec![Vec3::ZERO; space.len()],
            hi: vec![Vec3::ZERO; space.len()],
        };
        // Each entry: a node, its box, and its grid cells (from, to) along each axis.
        let mut stack = vec![(0usize, bounds.min, bounds.max, [0usize; 3], [GRID; 3])];
        while let Some((node, lo, hi, from, to)) = stack.pop() {
            match space[node] {
                Space::Split { axis, first } if to[axis as usize] - from[axis as usize] > 1 => {
                    let a = axis as usize;
                    let (mid, m) = (0.5 * (lo[a] + hi[a]), (from[a] + to[a]) / 2);
                    let (mut lower_hi, mut upper_lo, mut lower_to, mut upper_from) = (hi, lo, to, from);
                    (lower_hi[a], upper_lo[a], lower_to[a], upper_from[a]) = (mid, mid, m, m);
                    stack.push((first as usize, lo, lower_hi, from, lower_to));
                    stack.push((first as usize + 1, upper_lo, hi, upper_from, to));
                }
                _ => {
                    (index.lo[node], index.hi[node]) = (lo, hi);
                    for z in from[2]..to[2] {
                        for y in from[1]..to[1] {
                            let row = (z * GRID + y) * GRID;
                            index.start[row + from[0]..row + to[0]].fill(node as u32);
                        }
                    }
                }
            }
        }
        index
    }

    /// The region of point `p` in tree `space` (the one the index was made of).
    #[inline]
    pub fn region(&self, space: &[Space], p: Vec3) -> u32 {
        let cell = |a: usize| {
            let pl = &self.planes[a];
            let mut i = 0;
            let mut step = GRID / 2;
            while step > 0 {
                // The walk's test: below the midpoint goes to the lower half.
                i += step * usize::from(!(p[a] < pl[i + step]));
                step /= 2;
            }
            i
        };
        let node = self.start[(cell(2) * GRID + cell(1)) * GRID + cell(0)] as usize;
        walk(space, node, self.lo[node], self.hi[node], p)
    }
}

/// The region of `p` in tree `space`, walking down from node `node`, whose box is
/// `lo`..`hi` (each level's midpoint computed from the box as the levels above left it).
#[inline(always)]
fn walk(space: &[Space], node: usize, lo: Vec3, hi: Vec3, p: Vec3) -> u32 {
    let (mut node, mut lo, mut hi) = (node, lo, hi);
    loop {
        match space[node] {
            Space::Region(r) => return r,
            Space::Split { axis, first } => {
                let a = axis as usize;
                let mid = 0.5 * (lo[a] + hi[a]);
                if p[a] < mid {
                    hi[a] = mid;
                    node = first as usize;
                } else {
                    lo[a] = mid;
                    node = first as usize + 1;
                }
            }
        }
    }
}

/// The midpoints of `pl` strictly between `from` and `to` (a power of two apart), each
/// the middle of its neighbours one level up, as the walk computes them.
fn fill_midpoints(pl: &mut [f32; GRID + 1], from: usize, to: usize) {
    if to - from < 2 {
        return;
    }
    let m = (from + to) / 2;
    pl[m] = 0.5 * (pl[from] + pl[to]);
    fill_midpoints(pl, from, m);
    fill_midpoints(pl, m, to);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The walk from the root, as the guide did it before the index.
    fn walk_from_root(bounds: &Aabb, space: &[Space], p: Vec3) -> u32 {
        walk(space, 0, bounds.min, bounds.max, p)
    }

    /// A tree split `levels` deep everywhere near `focus`, with axes in any order.
    fn tree(levels: u32, focus: Vec3, bounds: &Aabb) -> Vec<Space> {
        let mut space = vec![Space::Region(0)];
        let mut regions = 1u32;
        let mut stack = vec![(0usize, bounds.min, bounds.max, 0u32)];
        while let Some((node, lo, hi, depth)) = stack.pop() {
            let near = (0..3).all(|a| focus[a] >= lo[a] - 0.3 && focus[a] <= hi[a] + 0.3);
            if depth >= levels || !near {
                continue;
            }
            // Not the guide's cycle of axes: the index must not depend on it.
            let a = ((depth * 7 + node as u32) % 3) as usize;
            let first = space.len() as u32;
            let Space::Region(r) = space[node] else { unreachable!() };
            space.push(Space::Region(r));
            space.push(Space::Region(regions));
            regions += 1;
            space[node] = Space::Split { axis: a as u8, first };
            let mid = 0.5 * (lo[a] + hi[a]);
            let (mut lower_hi, mut upper_lo) = (hi, lo);
            (lower_hi[a], upper_lo[a]) = (mid, mid);
            stack.push((first as usize, lo, lower_hi, depth + 1));
            stack.push((first as usize + 1, upper_lo, hi, depth + 1));
        }
        space
    }

    #[test]
    fn the_index_finds_the_walks_region() {
        let bounds = Aabb { min: Vec3::new(-1.3, -0.7, 2.1), max: Vec3::new(0.9, 1.7, 4.3) };
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        for (levels, focus) in
            [(0, Vec3::ZERO), (5, Vec3::new(0.2, 0.4, 3.0)), (30, Vec3::new(-1.0, 1.5, 2.2))]
        {
            let space = tree(levels, focus, &bounds);
            let index = SpaceIndex::new(&bounds, &space);
            let size = bounds.max - bounds.min;
            for _ in 0..20_000 {
                // Points inside, outside, and on the midpoints themselves.
                let u = Vec3::new(next(), next(), next()) * 1.2 - Vec3::splat(0.1);
                let mut p = bounds.min + u * size;
                if next() < 0.3 {
                    let a = (next() * 3.0) as usize % 3;
                    p[a] = index.planes[a][(next() * GRID as f32) as usize % (GRID + 1)];
                }
                assert_eq!(index.region(&space, p), walk_from_root(&bounds, &space, p), "{p}");
            }
            for p in [Vec3::NAN, Vec3::INFINITY, Vec3::NEG_INFINITY, Vec3::new(f32::NAN, 0.0, 3.0)] {
                assert_eq!(index.region(&space, p), walk_from_root(&bounds, &space, p));
            }
        }
    }
}
