//! Which binary nodes become the wide tree's nodes and leaves: the choice of least SAH
//! cost, found bottom-up by dynamic programming (after Ylitie, Karras and Laine, 2017).
//!
//! For each binary node `n` and `i` from 1 to [`WIDTH`], `cost[n][i - 1]` is the least
//! cost of `n`'s subtree given as at most `i` children of a wide node: `n` itself as one
//! child (a leaf, or a wide node whose children come from its subtree), or its two
//! children's subtrees sharing the `i`. A wide node costs [`NODE_COST`] times its area,
//! a leaf its packets times their cost and its area (the binary build's costs). So
//! leaves may hold more shapes than the binary build left in them, and nodes fill up:
//! on the 1M-triangle benchmark scene, three times fewer wide nodes have only two
//! children than when each node opens its largest child until it has eight.

use super::layout::WIDTH;
use super::sah::{MAX_LEAF, Node, leaf_cost};

/// Relative cost of visiting a wide node (a packet of triangles costs
/// [`super::sah::PACKET_COST`]). 2 rather than 1 (the binary build's node) gives 10%
/// fewer nodes and was 4% faster on the 1M-triangle benchmark scene.
const NODE_COST: f32 = 2.0;

/// The chosen wide tree, over the binary nodes.
pub(super) struct Plan {
    cost: Vec<[f32; WIDTH]>,
    /// `pick[n][0]`: 0 when `n` is a leaf, else how many of its wide node's children
    /// come from its left subtree. `pick[n][i - 1]` for `i > 1`: 0 when `i - 1`
    /// children do as well, else how many come from the left.
    pick: Vec<[u8; WIDTH]>,
    /// First primitive of each subtree (in leaf order) and their number.
    range: Vec<(u32, u32)>,
}

impl Plan {
    /// The plan for binary tree `bin` (root first, left children after their parent).
    /// With `single`, leaves stay the binary build's (one shape each).
    pub(super) fn new(bin: &[Node], single: bool) -> Plan {
        let n = bin.len();
        let mut plan =
            Plan { cost: vec![[0.0; WIDTH]; n], pick: vec![[0; WIDTH]; n], range: vec![(0, 0); n] };
        // Children come after their parents: bottom-up is back to front.
        for b in (0..n).rev() {
            let node = &bin[b];
            let area = node.area();
            if !node.is_interior() {
                plan.range[b] = (node.a, node.b);
                plan.cost[b] = [area * leaf_cost(node.b, single); WIDTH];
                continue;
            }
            let (l, r) = (b + 1, node.a as usize);
            let count = plan.range[l].1 + plan.range[r].1;
            plan.range[b] = (plan.range[l].0, count);
            // split[j - 1]: the least cost of the two subtrees as j children, and how
            // many of them come from the left.
            let mut split = [(f32::INFINITY, 0u8); WIDTH];
            for j in 2..=WIDTH {
                for k in 1..j {
                    let c = plan.cost[l][k - 1] + plan.cost[r][j - k - 1];
                    if c < split[j - 1].0 {
                        split[j - 1] = (c, k as u8);
                    }
                }
            }
            let as_node = NODE_COST * area + split[WIDTH - 1].0;
            let as_leaf = if !single && count as usize <= MAX_LEAF {
                area * leaf_cost(count, false)
            } else {
                f32::INFINITY
            };
            let (cost, pick) = if as_leaf <= as_node { (as_leaf, 0) } else { (as_node, split[WIDTH - 1].1) };
            plan.cost[b][0] = cost;
            plan.pick[b][0] = pick;
            for i in 2..=WIDTH {
                let fewer = plan.cost[b][i - 2];
                let (c, k) = split[i - 1];
                (plan.cost[b][i - 1], plan.pick[b][i - 1]) = if c < fewer { (c, k) } else { (fewer, 0) };
            }
        }
        plan
    }

    /// Whether binary node `b` becomes a leaf, and of which primitives (first, count).
    pub(super) fn leaf(&self, b: usize) -> Option<(u32, u32)> {
        (self.pick[b][0] == 0).then_some(self.range[b])
    }

    /// The number of primitives under binary node `b`.
    pub(super) fn count(&self, b: usize) -> u32 {
        self.range[b].1
    }

    /// The binary nodes that become the children of the wide node made of binary
    /// interior node `b` (not a leaf), in order.
    pub(super) fn children(&self, bin: &[Node], b: usize) -> Vec<usize> {
        let mut out = Vec::with_capacity(WIDTH);
        let k = self.pick[b][0] as usize;
        self.roots(bin, b + 1, k, &mut out);
        self.roots(bin, bin[b].a as usize, WIDTH - k, &mut out);
        out
    }

    /// Appends the at most `i` binary nodes that stand for `b`'s subtree.
    fn roots(&self, bin: &[Node], b: usize, i: usize, out: &mut Vec<usize>) {
        if i == 1 || !bin[b].is_interior() {
            out.push(b);
            return;
        }
        match self.pick[b][i - 1] as usize {
            0 => self.roots(bin, b, i - 1, out),
            k => {
                self.roots(bin, b + 1, k, out);
                self.roots(bin, bin[b].a as usize, i - k, out);
            }
        }
    }
}
