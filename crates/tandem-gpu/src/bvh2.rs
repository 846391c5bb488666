//! The binary BVH layout of the GPU tracer ([`crate::GpuLayout::Bvh2`]).
//!
//! The hierarchy is obvhs's `Bvh2` built the way `tandem::accel` builds it for
//! [`tandem::accel::BvhKind::Bvh2`] (`build_bvh2_from_tris`: PLOC, reinsertion, leaves collapsed
//! to at most eight triangles, reinsertion again) with the [`Bvh`]'s own build preset, over the
//! [`Bvh`]'s hittable triangles. It is then laid out for the GPU ([`Bvh2Node`], 64 bytes): only
//! inner nodes are stored, each holding both children's exact float boxes and references, so one
//! load decides both children and a leaf needs no fetch of its own; the triangles are copied into
//! leaf order, so a leaf is a contiguous run of [`GpuTriangle`]s (48 bytes each) with its original
//! index inside, as for the CWBVH kernel.

use std::time::{Duration, Instant};

use obvhs::bvh2::Bvh2;
use tandem::accel::Bvh;

use crate::layout::{Bvh2Node, GpuTriangle, BVH2_MAX_LEAF, BVH2_REF_INDEX, BVH2_REF_SHIFT};

/// The binary BVH laid out for upload.
#[derive(Clone, Debug, Default)]
pub struct Bvh2Scene {
    /// Inner nodes; node 0 is the root. Empty when no triangle is hittable.
    pub nodes: Vec<Bvh2Node>,
    /// Triangles in leaf order.
    pub tris: Vec<GpuTriangle>,
    /// Inner nodes on the longest root-to-leaf path (the traversal stack needs one less).
    pub depth: usize,
    /// Time the build and the re-layout took.
    pub build: Duration,
}

/// Why a scene has no binary BVH layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Bvh2Error {
    /// More nodes or triangles than a child reference can address (2^28).
    #[error("the bvh2 layout can address fewer than 2^28 {what}; this scene needs {count}")]
    TooMany {
        /// "nodes" or "triangles".
        what: &'static str,
        /// How many there are.
        count: usize,
    },
}

fn reference(count: u32, index: usize) -> u32 {
    (count << BVH2_REF_SHIFT) | index as u32
}

/// Builds the binary BVH of `bvh`'s hittable triangles and lays it out for the GPU.
pub fn build(bvh: &Bvh) -> Result<Bvh2Scene, Bvh2Error> {
    let start = Instant::now();
    // The hittable triangles once each, with the caller's index of each.
    let (prims, verts) = bvh.hittable_triangles();
    if verts.is_empty() {
        return Ok(Bvh2Scene {
            build: start.elapsed(),
            ..Default::default()
        });
    }
    let b2 = tandem::accel::collapsed_bvh2(&verts, bvh.options().preset);
    let mut out = relayout(&b2, &verts, &prims)?;
    out.build = start.elapsed();
    Ok(out)
}

/// Lays out `b2` (leaves index `b2.primitive_indices`, which index `verts` and `prims`).
fn relayout(b2: &Bvh2, verts: &[[glam::Vec3; 3]], prims: &[u32]) -> Result<Bvh2Scene, Bvh2Error> {
    let mut out = Bvh2Scene::default();
    // (obvhs node whose children this GPU node holds, GPU node index, its depth).
    let mut todo: Vec<(usize, usize, usize)> = Vec::new();
    let root = &b2.nodes[0];
    out.nodes.push(Bvh2Node::default());
    if root.is_leaf() {
        // A one-leaf scene: a root whose children are both that leaf (the triangles are tested
        // twice, which changes no answer: a second equal t is not nearer).
        let mut depth = 1;
        let r = leaf(
            &mut out,
            b2,
            verts,
            prims,
            root.first_index,
            root.prim_count,
            2,
            &mut depth,
        )?;
        let (lo, hi) = (root.aabb.min.to_array(), root.aabb.max.to_array());
        out.nodes[0] = Bvh2Node {
            left_min: lo,
            left: r,
            left_max: hi,
            right: r,
            right_min: lo,
            pad0: 0,
            right_max: hi,
            pad1: 0,
        };
        out.depth = depth;
        return Ok(out);
    }
    todo.push((0, 0, 1));
    let mut depth = 1;
    while let Some((n, g, d)) = todo.pop() {
        depth = depth.max(d);
        let first = b2.nodes[n].first_index as usize;
        let mut refs = [0u32; 2];
        for (k, r) in refs.iter_mut().enumerate() {
            let c = &b2.nodes[first + k];
            *r = if c.is_leaf() {
                leaf(
                    &mut out,
                    b2,
                    verts,
                    prims,
                    c.first_index,
                    c.prim_count,
                    d + 1,
                    &mut depth,
                )?
            } else {
                let gi = out.nodes.len();
                out.nodes.push(Bvh2Node::default());
                todo.push((first + k, gi, d + 1));
                check(out.nodes.len(), "nodes")?;
                reference(0, gi)
            };
        }
        let (l, r) = (&b2.nodes[first].aabb, &b2.nodes[first + 1].aabb);
        out.nodes[g] = Bvh2Node {
            left_min: l.min.to_array(),
            left: refs[0],
            left_max: l.max.to_array(),
            right: refs[1],
            right_min: r.min.to_array(),
            pad0: 0,
            right_max: r.max.to_array(),
            pad1: 0,
        };
        // Push order: the left child's subtree is laid out next (processed first).
        let len = todo.len();
        if len >= 2 && todo[len - 1].0 == first + 1 && todo[len - 2].0 == first {
            todo.swap(len - 1, len - 2);
        }
    }
    out.depth = depth;
    Ok(out)
}

fn check(count: usize, what: &'static str) -> Result<(), Bvh2Error> {
    if count > BVH2_REF_INDEX as usize {
        return Err(Bvh2Error::TooMany { what, count });
    }
    Ok(())
}

/// Appends a leaf's triangles and returns its reference. A leaf of more than
/// [`BVH2_MAX_LEAF`] triangles becomes inner nodes over halves of it, all with the leaf's box.
#[allow(clippy::too_many_arguments)]
fn leaf(
    out: &mut Bvh2Scene,
    b2: &Bvh2,
    verts: &[[glam::Vec3; 3]],
    prims: &[u32],
    first: u32,
    count: u32,
    depth: usize,
    max_depth: &mut usize,
) -> Result<u32, Bvh2Error> {
    if count > BVH2_MAX_LEAF {
        let gi = out.nodes.len();
        out.nodes.push(Bvh2Node::default());
        check(out.nodes.len(), "nodes")?;
        *max_depth = (*max_depth).max(depth);
        let half = count / 2;
        let l = leaf(out, b2, verts, prims, first, half, depth + 1, max_depth)?;
        let r = leaf(
            out,
            b2,
            verts,
            prims,
            first + half,
            count - half,
            depth + 1,
            max_depth,
        )?;
        // The box of the whole leaf, for both halves.
        let mut lo = glam::Vec3::splat(f32::INFINITY);
        let mut hi = glam::Vec3::splat(f32::NEG_INFINITY);
        for k in first..first + count {
            for p in verts[b2.primitive_indices[k as usize] as usize] {
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        out.nodes[gi] = Bvh2Node {
            left_min: lo.to_array(),
            left: l,
            left_max: hi.to_array(),
            right: r,
            right_min: lo.to_array(),
            pad0: 0,
            right_max: hi.to_array(),
            pad1: 0,
        };
        return Ok(reference(0, gi));
    }
    let start = out.tris.len();
    for k in first..first + count {
        let p = b2.primitive_indices[k as usize] as usize;
        out.tris.push(GpuTriangle::new(&verts[p], prims[p]));
    }
    check(out.tris.len(), "triangles")?;
    Ok(reference(count, start))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use tandem::accel::BvhKind;

    fn grid(n: usize) -> Vec<[Vec3; 3]> {
        let mut tris = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let p = |x: usize, y: usize| Vec3::new(x as f32, y as f32, (x * y % 3) as f32);
                tris.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                tris.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        tris
    }

    /// Walks the layout: every triangle once, every node reached once, boxes contain their
    /// subtrees, depth as reported.
    fn validate(s: &Bvh2Scene, tris: &[[Vec3; 3]]) {
        let mut tri_seen = vec![0u32; s.tris.len()];
        let mut node_seen = vec![0u32; s.nodes.len()];
        let mut todo = vec![(0u32, 1usize)];
        let mut depth = 0;
        while let Some((n, d)) = todo.pop() {
            depth = depth.max(d);
            node_seen[n as usize] += 1;
            let node = &s.nodes[n as usize];
            // A one-leaf scene's root holds that leaf twice: walk it once.
            let children = if n == 0 && node.left == node.right {
                1
            } else {
                2
            };
            for (r, lo, hi) in [
                (node.left, node.left_min, node.left_max),
                (node.right, node.right_min, node.right_max),
            ]
            .into_iter()
            .take(children)
            {
                let (lo, hi) = (Vec3::from_array(lo), Vec3::from_array(hi));
                let count = r >> BVH2_REF_SHIFT;
                let index = r & BVH2_REF_INDEX;
                if count == 0 {
                    todo.push((index, d + 1));
                    // The child's own children lie inside this box.
                    let c = &s.nodes[index as usize];
                    for (a, b) in [(c.left_min, c.left_max), (c.right_min, c.right_max)] {
                        assert!(
                            Vec3::from_array(a).cmpge(lo).all()
                                && Vec3::from_array(b).cmple(hi).all()
                        );
                    }
                } else {
                    for k in index..index + count {
                        tri_seen[k as usize] += 1;
                        let t = &s.tris[k as usize];
                        assert_eq!(tris[t.prim as usize][0], Vec3::from_array(t.v0));
                        for v in [t.v0, t.v1, t.v2] {
                            let v = Vec3::from_array(v);
                            assert!(
                                v.cmpge(lo).all() && v.cmple(hi).all(),
                                "{v} outside {lo} {hi}"
                            );
                        }
                    }
                }
            }
        }
        assert!(node_seen.iter().all(|&c| c == 1), "every node reached once");
        assert!(tri_seen.iter().all(|&c| c == 1), "every triangle once");
        assert_eq!(depth, s.depth);
    }

    #[test]
    fn layout_holds_every_triangle_once() {
        for n in [1, 3, 40] {
            let tris = grid(n);
            let bvh = Bvh::build(&tris, BvhKind::Cwbvh);
            let s = build(&bvh).expect("builds");
            assert_eq!(s.tris.len(), tris.len());
            validate(&s, &tris);
        }
    }

    #[test]
    fn single_triangle_and_empty_scene() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let bvh = Bvh::build(&[tri], BvhKind::Cwbvh);
        let s = build(&bvh).expect("builds");
        assert_eq!(s.nodes.len(), 1);
        assert_eq!(s.nodes[0].left, s.nodes[0].right);
        assert_eq!(s.nodes[0].left, 1 << BVH2_REF_SHIFT);
        let empty = build(&Bvh::build(&[], BvhKind::Cwbvh)).expect("builds");
        assert!(empty.nodes.is_empty() && empty.tris.is_empty());
    }

    /// A leaf larger than a reference can count is split under inner nodes.
    #[test]
    fn big_leaves_are_split() {
        // 40 triangles in one leaf: a fake Bvh2 with a leaf root.
        let tris = grid(5);
        let verts: Vec<[Vec3; 3]> = tris[..40].to_vec();
        let prims: Vec<u32> = (0..40).collect();
        let mut b2 = Bvh2::default();
        let mut aabb = obvhs::aabb::Aabb::empty();
        for t in &verts {
            for p in t {
                aabb.extend((*p).into());
            }
        }
        b2.nodes.push(obvhs::bvh2::node::Bvh2Node::new(aabb, 40, 0));
        b2.primitive_indices = (0..40).collect();
        let s = relayout(&b2, &verts, &prims).expect("lays out");
        assert!(s.nodes.len() > 1);
        validate(&s, &verts);
    }
}
