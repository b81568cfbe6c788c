//! The memory layout of the hierarchy that the traversal kernels read: eight-wide
//! nodes whose children's boxes are stored axis by axis, leaves of four-lane triangle
//! packets in 32-byte blocks with one 32-bit primitive number per lane, leaf records
//! for leaves with other shapes, and the runs that turn primitive numbers back into
//! (shape, triangle). `bvh.rs` builds it and offers the queries; `traverse.rs` and
//! `packet.rs` walk it.

use super::isa::Isa;
use super::ray::{Aabb, Ray};
use super::shapes::{RayPre, intersect_box, intersect_sphere};
use glam::Vec3;

/// Children per node of the collapsed tree. Eight boxes fill one 256-bit register per
/// coordinate, and a shallower tree means fewer node visits: on the Cornell box (eight
/// leaves) one node instead of 2.6 per ray, 10% fewer instructions per render than
/// four-wide nodes, and the same speed within noise on the 1M-triangle benchmarks.
pub(super) const WIDTH: usize = 8;

/// A node with up to [`WIDTH`] children, its boxes stored axis by axis so that the slab
/// tests run side by side. Empty slots have inverted boxes (smallest corner +infinity,
/// largest -infinity), which every ray misses.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(super) struct WideNode {
    /// The children's box planes: row `axis` the smallest corners, row `3 + axis` the
    /// largest.
    pub(super) planes: [[f32; WIDTH]; 6],
    /// Each slot's child word: see [`LEAF`].
    pub(super) child: [u32; WIDTH],
}

/// Child word of a leaf (without it: an interior node, by index into `wide`).
pub(super) const LEAF: u32 = 1 << 31;
/// With [`LEAF`]: a leaf that needs its [`Leaf`] record, by index into `leaves`. Without
/// it, a leaf of one to four packets of triangles: its number of packets less one in
/// the bits from [`PACKETS`] on, the index of its first block below.
pub(super) const GENERAL: u32 = 1 << 30;
/// The position of a triangle leaf's packet count in its child word.
pub(super) const PACKETS: u32 = 28;
/// The index bits of a triangle leaf's child word.
pub(super) const BLOCK: u32 = (1 << PACKETS) - 1;

/// The first block and the number of packets of triangle leaf `word`.
#[inline(always)]
pub(super) fn triangle_leaf(word: u32) -> (usize, usize) {
    ((word & BLOCK) as usize, (word >> PACKETS & 3) as usize + 1)
}
/// The child word of an empty slot.
pub(super) const EMPTY: u32 = u32::MAX;

/// Leaf storage: a leaf of `k` packets (`L = 4 k` lanes) is `5 k` blocks, ten rows of
/// `L` values: the triangles' coordinates (row `3 * corner + axis`), then their
/// primitive numbers (as `f32` bits). Unused lanes have NaN corners and the number
/// `u32::MAX`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
pub(super) struct Block(pub(super) [f32; 8]);

/// The rows of a packet: nine of coordinates, one of primitive numbers.
pub(super) const ROWS: usize = 10;
/// The row of primitive numbers.
pub(super) const ID_ROW: usize = 9;

/// A leaf that a child word cannot describe alone: packets of four triangles, then other
/// shapes one by one.
#[derive(Clone, Copy, Debug)]
pub(super) struct Leaf {
    /// First block of its packets (five blocks each).
    pub(super) packets: u32,
    pub(super) packet_count: u32,
    /// First shape in [`Bvh::others`].
    pub(super) others: u32,
    pub(super) other_count: u32,
}

/// A leaf's shape other than a triangle (triangles come in packets).
#[derive(Clone, Copy, Debug)]
pub(super) enum Other {
    Sphere { center: Vec3, radius: f32 },
    Box(Aabb),
}

/// Intersects a sphere or a box.
#[inline(always)]
pub(super) fn intersect_other(other: &Other, ray: &Ray, pre: &RayPre) -> Option<f32> {
    match other {
        Other::Sphere { center, radius } => intersect_sphere(*center, *radius, ray),
        Other::Box(b) => intersect_box(b, ray, pre.inv_d),
    }
}

/// Consecutive primitive numbers from `first` on: one per shape from shape `shape` on,
/// or, with [`MESH`], one per triangle of mesh shape `shape & !MESH`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Run {
    pub(super) first: u32,
    pub(super) shape: u32,
}

pub(super) const MESH: u32 = 1 << 31;

/// The hierarchy over every shape of a [`Geometry`](super::Geometry).
#[derive(Clone, Debug)]
pub struct Bvh {
    /// The binary SAH tree collapsed to [`WIDTH`] children per node, which traversal
    /// uses (the binary tree is dropped once collapsed).
    pub(super) wide: Vec<WideNode>,
    /// The triangles of the leaves, in packets.
    pub(super) blocks: Vec<Block>,
    /// The leaves that need a record.
    pub(super) leaves: Vec<Leaf>,
    /// The other shapes of those leaves (spheres, boxes), contiguous per leaf.
    pub(super) others: Vec<Other>,
    /// Primitive numbers of `others`.
    pub(super) other_ids: Vec<u32>,
    /// Primitive numbers to shapes and triangles.
    pub(super) runs: Vec<Run>,
    /// Most nodes on a path from the root to a leaf.
    pub(super) depth: u32,
    /// Triangles in the packets.
    pub(super) triangles: usize,
    /// The kernels that traverse it.
    pub(super) isa: Isa,
}

impl Bvh {
    /// The same hierarchy traversed with the kernels of `isa`.
    ///
    /// # Panics
    /// If this machine does not run `isa`.
    pub fn with_isa(mut self, isa: Isa) -> Bvh {
        assert!(isa.is_available(), "this machine does not run {}", isa.name());
        self.isa = isa;
        self
    }

    /// The kernels it is traversed with.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Number of wide nodes (for statistics).
    pub fn node_count(&self) -> usize {
        self.wide.len()
    }

    /// Triangles in its leaves, and the lanes of their packets (for statistics).
    pub fn triangle_lanes(&self) -> (usize, usize) {
        (self.triangles, self.blocks.len() * 8 / ROWS)
    }

    /// Bytes the hierarchy holds: nodes, triangle packets, leaf records and other shapes.
    pub fn memory_bytes(&self) -> usize {
        use std::mem::size_of;
        self.wide.capacity() * size_of::<WideNode>()
            + self.blocks.capacity() * size_of::<Block>()
            + self.leaves.capacity() * size_of::<Leaf>()
            + self.others.capacity() * size_of::<Other>()
            + self.other_ids.capacity() * 4
            + self.runs.capacity() * size_of::<Run>()
    }

    /// The blocks as one run of values.
    #[inline(always)]
    pub(super) fn floats(&self) -> &[f32] {
        // SAFETY: a `Block` is eight `f32` and nothing else (`repr(C)`, 32 bytes).
        unsafe { std::slice::from_raw_parts(self.blocks.as_ptr() as *const f32, self.blocks.len() * 8) }
    }

    /// The shape and triangle of primitive number `id`.
    #[inline(always)]
    pub(super) fn decode(&self, id: u32) -> (u32, u32) {
        let k = self.runs.partition_point(|r| r.first <= id).saturating_sub(1);
        let r = self.runs[k];
        if r.shape & MESH != 0 { (r.shape & !MESH, id - r.first) } else { (r.shape + (id - r.first), 0) }
    }
}
