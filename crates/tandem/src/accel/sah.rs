//! A top-down binned surface-area-heuristic build of the binary BVH (Wald 2007, "On fast
//! Construction of SAH-based Bounding Volume Hierarchies"; the way Embree and pbrt build).
//!
//! The input is a list of references: a box and the primitive it stands for (a whole triangle,
//! or one piece of a pre-split triangle). Each node bins its references' centroids into
//! [`BINS`] slabs along each axis, sweeps the slab boundaries for the least
//! `A_left · N_left + A_right · N_right`, and partitions the references at the best boundary
//! (nodes of at most [`SWEEP`] references sort them per axis and sweep every boundary instead);
//! the recursion goes down to one reference per leaf, since the layouts decide their own leaves
//! from the finished tree (`wide::Wide8::from_bvh2`'s bottom-up cost, obvhs's leaf collapse).
//! References whose centroids coincide are split in half by count. Subtrees of more than
//! [`PARALLEL`] references are built on two rayon tasks, and the binning of nodes with more than
//! [`PARALLEL_BINNING`] references runs over chunks in parallel.
//!
//! The result is an obvhs [`Bvh2`] (children of a node adjacent, one primitive per leaf), so
//! every layout derives from it as it does from obvhs's own PLOC build. Node indices are
//! assigned by position, not by the order tasks finish: a subtree of `k` references occupies
//! `2k − 1` consecutive nodes, so the tree is the same whatever the thread count.
//!
//! Why this builder exists: on the generated city (large wall and ground triangles among
//! thousands of small window boxes) the path tracer's rays visited about 12 wide nodes each in
//! the PLOC tree and traced at half Embree's rate; see `docs/performance.md`.

// Bins are indexed by axis and slab together; iterators would hide that.
#![allow(clippy::needless_range_loop)]

use obvhs::aabb::Aabb;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::Bvh2;

use glam::Vec3A;

/// Centroid slabs per axis.
pub(crate) const BINS: usize = 32;
/// Subtrees larger than this are built on two tasks.
const PARALLEL: usize = 4096;
/// Nodes larger than this bin their references in parallel chunks.
const PARALLEL_BINNING: usize = 1 << 16;

/// One reference: a box and the index the leaf reports (into the caller's primitive list).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Reference {
    pub(crate) min: Vec3A,
    pub(crate) max: Vec3A,
    pub(crate) index: u32,
}

impl Reference {
    #[inline(always)]
    fn centroid(&self) -> Vec3A {
        (self.min + self.max) * 0.5
    }
}

/// Bounds of a set of references: their boxes and their centroids.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    boxes: Aabb,
    centroids: Aabb,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        boxes: Aabb::INVALID,
        centroids: Aabb::INVALID,
    };

    #[inline(always)]
    fn add(&mut self, r: &Reference) {
        self.boxes.min = self.boxes.min.min(r.min);
        self.boxes.max = self.boxes.max.max(r.max);
        let c = r.centroid();
        self.centroids.min = self.centroids.min.min(c);
        self.centroids.max = self.centroids.max.max(c);
    }

    #[inline(always)]
    fn union(&self, o: &Bounds) -> Bounds {
        Bounds {
            boxes: self.boxes.union(&o.boxes),
            centroids: self.centroids.union(&o.centroids),
        }
    }
}

/// Per axis and slab: the bounds and count of the references whose centroid falls in it.
#[derive(Clone, Copy)]
struct Bins {
    bounds: [[Bounds; BINS]; 3],
    count: [[u32; BINS]; 3],
}

impl Bins {
    fn new() -> Bins {
        Bins {
            bounds: [[Bounds::EMPTY; BINS]; 3],
            count: [[0; BINS]; 3],
        }
    }

    fn merge(&mut self, o: &Bins) {
        for a in 0..3 {
            for b in 0..BINS {
                self.bounds[a][b] = self.bounds[a][b].union(&o.bounds[a][b]);
                self.count[a][b] += o.count[a][b];
            }
        }
    }
}

/// Maps centroids to slabs of a node's centroid bounds.
#[derive(Clone, Copy)]
struct Binner {
    lo: Vec3A,
    scale: Vec3A,
}

impl Binner {
    fn new(centroids: &Aabb) -> Binner {
        let extent = centroids.max - centroids.min;
        // Slightly fewer than BINS slabs per extent, so the largest centroid lands in the last.
        let k = BINS as f32 * (1.0 - 1e-6);
        let scale = Vec3A::select(extent.cmpgt(Vec3A::ZERO), k / extent, Vec3A::ZERO);
        Binner {
            lo: centroids.min,
            scale,
        }
    }

    /// The slab of centroid `c` along `axis`.
    #[inline(always)]
    fn bin(&self, c: Vec3A, axis: usize) -> usize {
        (((c[axis] - self.lo[axis]) * self.scale[axis]).max(0.0) as usize).min(BINS - 1)
    }

    #[inline(always)]
    fn bins(&self, c: Vec3A) -> [usize; 3] {
        [self.bin(c, 0), self.bin(c, 1), self.bin(c, 2)]
    }

    fn fill(&self, refs: &[Reference], bins: &mut Bins) {
        for r in refs {
            let b = self.bins(r.centroid());
            for a in 0..3 {
                bins.bounds[a][b[a]].add(r);
                bins.count[a][b[a]] += 1;
            }
        }
    }
}

/// A chosen split: the axis, the first slab of the right side, and both sides' bounds.
struct Split {
    axis: usize,
    bin: usize,
    left: Bounds,
    right: Bounds,
}

/// The best slab boundary over all axes, or `None` where no boundary has references on both
/// sides (all centroids in one slab of every axis).
fn best_split(bins: &Bins) -> Option<Split> {
    let mut best: Option<(f32, usize, usize)> = None;
    for a in 0..3 {
        // Right-to-left prefix areas and counts.
        let mut right_cost = [0.0f32; BINS];
        let mut acc = Aabb::INVALID;
        let mut n = 0u32;
        for b in (1..BINS).rev() {
            acc = acc.union(&bins.bounds[a][b].boxes);
            n += bins.count[a][b];
            right_cost[b] = if n == 0 {
                0.0
            } else {
                acc.half_area() * n as f32
            };
        }
        let mut acc = Aabb::INVALID;
        let mut n_left = 0u32;
        let total: u32 = bins.count[a].iter().sum();
        for b in 1..BINS {
            acc = acc.union(&bins.bounds[a][b - 1].boxes);
            n_left += bins.count[a][b - 1];
            if n_left == 0 || n_left == total {
                continue;
            }
            let cost = acc.half_area() * n_left as f32 + right_cost[b];
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, a, b));
            }
        }
    }
    let (_, axis, bin) = best?;
    let mut left = Bounds::EMPTY;
    let mut right = Bounds::EMPTY;
    for b in 0..BINS {
        if b < bin {
            left = left.union(&bins.bounds[axis][b]);
        } else {
            right = right.union(&bins.bounds[axis][b]);
        }
    }
    Some(Split {
        axis,
        bin,
        left,
        right,
    })
}

/// Bounds of a slice of references.
fn bounds_of(refs: &[Reference]) -> Bounds {
    let mut b = Bounds::EMPTY;
    for r in refs {
        b.add(r);
    }
    b
}

/// Builds the binary tree over `refs` (reordered in place into leaf order). Leaf `i` of the
/// result reports `refs[i].index` through `primitive_indices`.
pub(crate) fn build(refs: &mut [Reference]) -> Bvh2 {
    let n = refs.len();
    let mut bvh = Bvh2::zeroed(n);
    if n == 0 {
        bvh.nodes.clear();
        return bvh;
    }
    let root = bounds_of_parallel(refs);
    let (first, rest) = bvh.nodes.split_at_mut(1);
    let depth = subtree(refs, 0, root, &mut first[0], rest, 1);
    bvh.primitive_indices = refs.iter().map(|r| r.index).collect();
    bvh.max_depth = obvhs::bvh2::DEFAULT_MAX_STACK_DEPTH.max(depth + 1);
    bvh
}

fn bounds_of_parallel(refs: &[Reference]) -> Bounds {
    use rayon::prelude::*;
    if refs.len() <= PARALLEL_BINNING {
        return bounds_of(refs);
    }
    refs.par_chunks(PARALLEL_BINNING)
        .map(bounds_of)
        .reduce(|| Bounds::EMPTY, |a, b| a.union(&b))
}

/// Builds the subtree over `refs`, whose first reference sits at `offset` of the whole list:
/// writes its root into `node` and its descendants (`2 · refs.len() − 2` nodes) into `below`,
/// whose first element has the node index `below_index`. Returns the subtree's depth.
fn subtree(
    refs: &mut [Reference],
    offset: usize,
    bounds: Bounds,
    node: &mut Bvh2Node,
    below: &mut [Bvh2Node],
    below_index: usize,
) -> usize {
    let n = refs.len();
    debug_assert_eq!(below.len(), 2 * n - 2);
    if n == 1 {
        *node = Bvh2Node::new(bounds.boxes, 1, offset as u32);
        return 1;
    }
    *node = Bvh2Node::new(bounds.boxes, 0, below_index as u32);
    let (mid, left, right) = split(refs, &bounds);
    let (kids, rest) = below.split_at_mut(2);
    let (left_node, right_node) = kids.split_at_mut(1);
    let (left_below, right_below) = rest.split_at_mut(2 * mid - 2);
    let (left_refs, right_refs) = refs.split_at_mut(mid);
    let left_below_index = below_index + 2;
    let right_below_index = left_below_index + left_below.len();
    let mut left_task = || {
        subtree(
            left_refs,
            offset,
            left,
            &mut left_node[0],
            left_below,
            left_below_index,
        )
    };
    let mut right_task = || {
        subtree(
            right_refs,
            offset + mid,
            right,
            &mut right_node[0],
            right_below,
            right_below_index,
        )
    };
    let (dl, dr) = if n > PARALLEL {
        rayon::join(left_task, right_task)
    } else {
        (left_task(), right_task())
    };
    1 + dl.max(dr)
}

/// Partitions `refs` (at least two) by the best binned split; returns the size of the left
/// part (at least one, at most `n − 1`) and the bounds of both parts.
fn split(refs: &mut [Reference], bounds: &Bounds) -> (usize, Bounds, Bounds) {
    let n = refs.len();
    if n <= SWEEP {
        return sweep(refs);
    }
    let binner = Binner::new(&bounds.centroids);
    let bins = if n > PARALLEL_BINNING {
        use rayon::prelude::*;
        refs.par_chunks(PARALLEL_BINNING)
            .map(|c| {
                let mut b = Bins::new();
                binner.fill(c, &mut b);
                b
            })
            .reduce(Bins::new, |mut a, b| {
                a.merge(&b);
                a
            })
    } else {
        let mut b = Bins::new();
        binner.fill(refs, &mut b);
        b
    };
    if let Some(s) = best_split(&bins) {
        // Two-pointer partition: references whose slab is left of `s.bin` first.
        let (mut i, mut j) = (0usize, n);
        while i < j {
            if binner.bin(refs[i].centroid(), s.axis) < s.bin {
                i += 1;
            } else {
                j -= 1;
                refs.swap(i, j);
            }
        }
        debug_assert!(i > 0 && i < n);
        return (i, s.left, s.right);
    }
    // Every centroid in one slab of every axis (coincident centroids): halve by count.
    let mid = n / 2;
    (mid, bounds_of(&refs[..mid]), bounds_of(&refs[mid..]))
}

/// Nodes of at most this many references are split by the exact sweep ([`sweep`]) instead of
/// bins: about as fast there (the bins' 6 KB would be cleared for a handful of references), and
/// exact.
const SWEEP: usize = 32;

/// The exact SAH split of a small node: per axis, the references sorted by centroid and every
/// boundary between them evaluated. Reorders `refs` into the chosen order.
fn sweep(refs: &mut [Reference]) -> (usize, Bounds, Bounds) {
    let n = refs.len();
    debug_assert!((2..=SWEEP).contains(&n));
    let mut best = (f32::INFINITY, 0usize, n / 2);
    let mut orders = [[0u8; SWEEP]; 3];
    for (a, order) in orders.iter_mut().enumerate() {
        let order = &mut order[..n];
        for (i, o) in order.iter_mut().enumerate() {
            *o = i as u8;
        }
        order.sort_unstable_by(|&x, &y| {
            refs[x as usize].centroid()[a].total_cmp(&refs[y as usize].centroid()[a])
        });
        let mut right = [0.0f32; SWEEP];
        let mut acc = Aabb::INVALID;
        for k in (1..n).rev() {
            let r = &refs[order[k] as usize];
            acc.min = acc.min.min(r.min);
            acc.max = acc.max.max(r.max);
            right[k] = acc.half_area() * (n - k) as f32;
        }
        let mut acc = Aabb::INVALID;
        for k in 1..n {
            let r = &refs[order[k - 1] as usize];
            acc.min = acc.min.min(r.min);
            acc.max = acc.max.max(r.max);
            let cost = acc.half_area() * k as f32 + right[k];
            if cost < best.0 {
                best = (cost, a, k);
            }
        }
    }
    let (_, axis, mid) = best;
    let mut sorted = [refs[0]; SWEEP];
    for (k, &i) in orders[axis][..n].iter().enumerate() {
        sorted[k] = refs[i as usize];
    }
    refs.copy_from_slice(&sorted[..n]);
    (mid, bounds_of(&refs[..mid]), bounds_of(&refs[mid..]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refs_of(boxes: &[(Vec3A, Vec3A)]) -> Vec<Reference> {
        boxes
            .iter()
            .enumerate()
            .map(|(i, &(min, max))| Reference {
                min,
                max,
                index: i as u32,
            })
            .collect()
    }

    /// Every leaf holds one reference, every reference is in one leaf, and every node's box is
    /// the union of its children's.
    fn check(bvh: &Bvh2, refs: &[Reference]) {
        let n = refs.len();
        assert_eq!(bvh.nodes.len(), 2 * n - 1);
        let mut seen = vec![false; n];
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let node = &bvh.nodes[i];
            if node.is_leaf() {
                assert_eq!(node.prim_count, 1);
                let p = bvh.primitive_indices[node.first_index as usize] as usize;
                assert!(!seen[p]);
                seen[p] = true;
                let r = &refs[p];
                assert_eq!(r.index as usize, p);
                assert_eq!(node.aabb().min, r.min);
                assert_eq!(node.aabb().max, r.max);
            } else {
                let (l, r) = (node.first_index as usize, node.first_index as usize + 1);
                let u = bvh.nodes[l].aabb().union(bvh.nodes[r].aabb());
                assert_eq!(u.min, node.aabb().min);
                assert_eq!(u.max, node.aabb().max);
                stack.push(l);
                stack.push(r);
            }
        }
        assert!(seen.iter().all(|&s| s));
    }

    #[test]
    fn builds_a_valid_tree_over_scattered_and_coincident_boxes() {
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut boxes = Vec::new();
        for _ in 0..70_000 {
            let c = Vec3A::new(next(), next(), next()) * 100.0;
            let e = Vec3A::new(next(), next(), next());
            boxes.push((c - e, c + e));
        }
        // A thousand boxes with one centroid, and flat ones.
        for i in 0..1000 {
            let e = Vec3A::splat(1.0 + i as f32);
            boxes.push((Vec3A::splat(5.0) - e, Vec3A::splat(5.0) + e));
        }
        for i in 0..100 {
            let x = i as f32;
            boxes.push((Vec3A::new(x, 0.0, 0.0), Vec3A::new(x + 1.0, 0.0, 1.0)));
        }
        let mut refs = refs_of(&boxes);
        let original = refs.clone();
        let bvh = build(&mut refs);
        check(&bvh, &original);
        // The same tree on one thread (positions do not depend on task scheduling; 71,100
        // references take the parallel binning and the parallel subtrees).
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let mut again = refs_of(&boxes);
        let bvh2 = one.install(|| build(&mut again));
        assert_eq!(bvh.primitive_indices, bvh2.primitive_indices);
        for (a, b) in bvh.nodes.iter().zip(&bvh2.nodes) {
            assert_eq!(
                (a.aabb(), a.prim_count, a.first_index),
                (b.aabb(), b.prim_count, b.first_index)
            );
        }
    }

    #[test]
    fn huge_and_flat_extents_build_valid_trees() {
        // Boxes near f32::MAX (their extents overflow to infinity, so areas are infinite or
        // NaN), all flat in one axis, and more than the sweep's node size with one centroid.
        let mut boxes = Vec::new();
        for i in 0..200 {
            let x = (i as f32 - 100.0) * 3.0e36;
            boxes.push((
                Vec3A::new(x, -3.0e38, 0.0),
                Vec3A::new(x + 1.0e36, 3.0e38, 0.0),
            ));
        }
        for i in 0..100 {
            boxes.push((Vec3A::splat(-1.0 - i as f32), Vec3A::splat(1.0 + i as f32)));
        }
        let mut refs = refs_of(&boxes);
        let bvh = build(&mut refs);
        check(&bvh, &refs_of(&boxes));
    }

    #[test]
    fn one_and_two_references() {
        let mut one = refs_of(&[(Vec3A::ZERO, Vec3A::ONE)]);
        let bvh = build(&mut one);
        assert_eq!(bvh.nodes.len(), 1);
        assert!(bvh.nodes[0].is_leaf());
        let mut two = refs_of(&[(Vec3A::ZERO, Vec3A::ONE), (Vec3A::ZERO, Vec3A::ONE)]);
        let bvh = build(&mut two);
        check(
            &bvh,
            &refs_of(&[(Vec3A::ZERO, Vec3A::ONE), (Vec3A::ZERO, Vec3A::ONE)]),
        );
    }

    #[test]
    fn separates_two_clusters_at_the_root() {
        let mut boxes = Vec::new();
        for i in 0..64 {
            let x = if i % 2 == 0 { 0.0 } else { 1000.0 } + (i / 2) as f32 * 0.01;
            boxes.push((Vec3A::new(x, 0.0, 0.0), Vec3A::new(x + 0.005, 0.01, 0.01)));
        }
        let mut refs = refs_of(&boxes);
        let bvh = build(&mut refs);
        let root = &bvh.nodes[0];
        let l = bvh.nodes[root.first_index as usize].aabb();
        let r = bvh.nodes[root.first_index as usize + 1].aabb();
        // Each child holds one cluster: neither box spans the gap.
        assert!(l.max.x - l.min.x < 1.0 && r.max.x - r.min.x < 1.0);
    }
}
