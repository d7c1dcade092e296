//! The ray-traversal kernel: an 8-wide BVH with full-precision child boxes,
//! decompressed from obvhs' compressed wide BVH (CWBVH), and the
//! ray–triangle test.
//!
//! obvhs builds an excellent tree (PLOC + reinsertion, collapsed to 8-wide
//! nodes), but its CPU traversal dequantises every child box from bytes on
//! every visit. For incoherent single rays it measured faster to store the
//! eight child boxes as f32 planes (192 bytes a node), test all eight in one
//! auto-vectorised loop against the ray's precomputed `origin / direction`,
//! and visit children (inner nodes and leaves alike) nearest first; a leaf's
//! (at most three) triangles are tested together, 4-wide. The boxes are the CWBVH's own
//! (conservatively rounded) child boxes, so the tree is the same.
//!
//! Small groups skip the tree: a [`TriSoup`] tests all its triangles 8 at a
//! time. Rays from one origin share its per-triangle terms ([`SoupOrigin`]:
//! a pinhole camera's, computed once per render), and a pinhole camera's
//! rays through one film tile test only the triangles they can hit
//! ([`TileOrigin`]: the others are culled by an exact argument on the
//! computed values, see `can_hit`). Every path returns bit for bit the
//! closest hit of the full soup, ties included.

use std::mem::MaybeUninit;

use glam::{Vec3A, Vec4};
use obvhs::cwbvh::CwBvh;

/// A triangle laid out for intersection: `e1 = v0 - v1`, `e2 = v2 - v0`,
/// `ng = e1 × e2` (which is `-(v1 - v0) × (v2 - v0)`).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub(crate) struct IsectTri {
    v0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
    ng: Vec3A,
}

impl IsectTri {
    pub(crate) fn new(v0: glam::Vec3, v1: glam::Vec3, v2: glam::Vec3) -> Self {
        let (v0, v1, v2) = (Vec3A::from(v0), Vec3A::from(v1), Vec3A::from(v2));
        let e1 = v0 - v1;
        let e2 = v2 - v0;
        IsectTri { v0, e1, e2, ng: e1.cross(e2) }
    }

    /// The scalar reference for [`TriPack`] (tests compare the two).
    ///
    /// Möller–Trumbore with the division deferred to hits: `(t, u, v)` with
    /// the hit at `(1-u-v) v0 + u v1 + v v2` for t in (0, tmax), or `None`.
    /// Edges are inclusive.
    #[cfg_attr(not(test), allow(dead_code))]
    #[inline(always)]
    pub(crate) fn intersect(&self, origin: Vec3A, dir: Vec3A, tmax: f32) -> Option<(f32, f32, f32)> {
        let c = self.v0 - origin;
        let r = dir.cross(c);
        let det = self.ng.dot(dir);
        let sign = if det < 0.0 { -1.0 } else { 1.0 };
        let adet = det * sign;
        let u = r.dot(self.e2) * sign;
        let v = r.dot(self.e1) * sign;
        let t = self.ng.dot(c) * sign;
        if u >= 0.0 && v >= 0.0 && u + v <= adet && t > 0.0 && t < tmax * adet && adet > 0.0 {
            let inv = 1.0 / adet;
            let t = t * inv;
            // The scaled comparison can admit t == tmax after rounding.
            (t < tmax).then_some((t, u * inv, v * inv))
        } else {
            None
        }
    }
}

/// The triangles of one leaf (at most 4; the CWBVH leaves hold up to 3),
/// structure-of-arrays, tested together with 4-wide SIMD. Unused lanes are
/// all zero: their determinant is 0, so they never hit.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(16))]
struct TriPack {
    v0: [Vec4; 3],
    e1: [Vec4; 3],
    e2: [Vec4; 3],
    ng: [Vec4; 3],
    /// Triangle index of each lane (leaf order).
    prim: [u32; 4],
}

impl TriPack {
    fn new(tris: &[IsectTri], start: usize) -> TriPack {
        let mut p = TriPack::default();
        for (lane, t) in tris.iter().enumerate() {
            for a in 0..3 {
                p.v0[a][lane] = t.v0[a];
                p.e1[a][lane] = t.e1[a];
                p.e2[a][lane] = t.e2[a];
                p.ng[a][lane] = t.ng[a];
            }
            p.prim[lane] = (start + lane) as u32;
        }
        p
    }

    /// [`IsectTri::intersect`] on all lanes: the nearest hit `(t, triangle, u, v)`.
    #[inline(always)]
    fn intersect(&self, o: Vec3A, d: Vec3A, tmax: f32) -> Option<(f32, u32, f32, f32)> {
        let (mask, t, u, v, adet) = self.lanes(o, d, tmax);
        if mask == 0 {
            return None;
        }
        let inv = Vec4::ONE / adet;
        let t = t * inv;
        let mut best: Option<(f32, u32, f32, f32)> = None;
        let mut m = mask;
        while m != 0 {
            let lane = m.trailing_zeros() as usize;
            m &= m - 1;
            if t[lane] < best.map_or(tmax, |b| b.0) {
                best = Some((t[lane], self.prim[lane], u[lane] * inv[lane], v[lane] * inv[lane]));
            }
        }
        best
    }

    /// True when some lane is hit in (0, tmax).
    #[inline(always)]
    fn any_hit(&self, o: Vec3A, d: Vec3A, tmax: f32) -> bool {
        self.lanes(o, d, tmax).0 != 0
    }

    /// The lanes' Möller–Trumbore terms, sign-corrected but not yet divided
    /// by the determinant: (hit mask, t·|det|, u·|det|, v·|det|, |det|).
    #[inline(always)]
    fn lanes(&self, o: Vec3A, d: Vec3A, tmax: f32) -> (u32, Vec4, Vec4, Vec4, Vec4) {
        let (dx, dy, dz) = (Vec4::splat(d.x), Vec4::splat(d.y), Vec4::splat(d.z));
        let cx = self.v0[0] - Vec4::splat(o.x);
        let cy = self.v0[1] - Vec4::splat(o.y);
        let cz = self.v0[2] - Vec4::splat(o.z);
        let rx = dy * cz - dz * cy;
        let ry = dz * cx - dx * cz;
        let rz = dx * cy - dy * cx;
        let det = self.ng[0] * dx + self.ng[1] * dy + self.ng[2] * dz;
        let sign = Vec4::ONE.copysign(det);
        let adet = det * sign;
        let u = (rx * self.e2[0] + ry * self.e2[1] + rz * self.e2[2]) * sign;
        let v = (rx * self.e1[0] + ry * self.e1[1] + rz * self.e1[2]) * sign;
        let t = (self.ng[0] * cx + self.ng[1] * cy + self.ng[2] * cz) * sign;
        let zero = Vec4::ZERO;
        // `adet > 0`, the scalar reference's last test, is implied (see the
        // soup's `lanes_from`): at +0 or NaN, `0 < t < adet · tmax` fails.
        let hit = u.cmpge(zero) & v.cmpge(zero) & (u + v).cmple(adet) & t.cmpgt(zero) & t.cmplt(adet * tmax);
        (hit.bitmask(), t, u, v, adet)
    }
}

const LEAF: u32 = 1 << 31;
/// Traversal stack entries: at most 7 per level of an 8-wide tree, so any
/// tree up to 18 levels deep fits (obvhs' CWBVH validation caps depth at 32
/// levels; deeper subtrees than 18 would be skipped, never overrun). Left
/// uninitialised: zeroing it per ray cost more than a triangle test.
const STACK: usize = 128;
const START_MASK: u32 = LEAF - 1;

/// Eight child boxes as planes, and what each child is.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node8 {
    /// lo[axis][child], hi[axis][child]; empty slots are inverted boxes.
    lo: [[f32; 8]; 3],
    hi: [[f32; 8]; 3],
    /// Internal: node index. Leaf: `LEAF | pack index`.
    child: [u32; 8],
}

/// An 8-wide BVH over triangles stored in leaf order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Bvh8 {
    nodes: Vec<Node8>,
    packs: Vec<TriPack>,
}

/// A ray prepared for box tests: the near/far plane choice by octant and
/// `origin * inv_dir`, so each slab is one fused multiply-add.
struct BoxRay {
    inv: [f32; 3],
    oi: [f32; 3],
    neg: [bool; 3],
}

impl BoxRay {
    #[inline(always)]
    fn new(o: Vec3A, d: Vec3A) -> BoxRay {
        // One vector division; components too small to invert become ±1/ε
        // (as obvhs does) so no slab computes inf · 0.
        let tiny = d.abs().cmple(Vec3A::splat(f32::EPSILON));
        let inv = Vec3A::select(tiny, Vec3A::ONE.copysign(d) / f32::EPSILON, Vec3A::ONE / d);
        BoxRay { inv: inv.into(), oi: (o * inv).into(), neg: [inv.x < 0.0, inv.y < 0.0, inv.z < 0.0] }
    }
}

#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

impl Node8 {
    /// Entry distances of the eight children and the mask of those the ray
    /// overlaps within [0, tmax]. Portable reference version.
    #[allow(dead_code)]
    #[inline(always)]
    fn intersect_scalar(&self, r: &BoxRay, tmax: f32) -> ([f32; 8], u32) {
        let pick = |axis: usize| {
            if r.neg[axis] {
                (&self.hi[axis], &self.lo[axis])
            } else {
                (&self.lo[axis], &self.hi[axis])
            }
        };
        let (nx, fx) = pick(0);
        let (ny, fy) = pick(1);
        let (nz, fz) = pick(2);
        let mut tnear = [0.0f32; 8];
        let mut mask = 0u32;
        for i in 0..8 {
            let t0x = nx[i] * r.inv[0] - r.oi[0];
            let t0y = ny[i] * r.inv[1] - r.oi[1];
            let t0z = nz[i] * r.inv[2] - r.oi[2];
            let t1x = fx[i] * r.inv[0] - r.oi[0];
            let t1y = fy[i] * r.inv[1] - r.oi[1];
            let t1z = fz[i] * r.inv[2] - r.oi[2];
            let tn = fmax(fmax(t0x, t0y), fmax(t0z, 0.0));
            let tf = fmin(fmin(t1x, t1y), fmin(t1z, tmax));
            tnear[i] = tn;
            mask |= ((tn <= tf) as u32) << i;
        }
        (tnear, mask)
    }

    /// [`Node8::intersect_scalar`] with 8-wide AVX: one instruction per slab
    /// and axis for all eight children.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    #[inline(always)]
    fn intersect(&self, r: &BoxRay, tmax: f32) -> ([f32; 8], u32) {
        use std::arch::x86_64::*;
        let planes = |axis: usize| {
            if r.neg[axis] {
                (&self.hi[axis], &self.lo[axis])
            } else {
                (&self.lo[axis], &self.hi[axis])
            }
        };
        let (nx, fx) = planes(0);
        let (ny, fy) = planes(1);
        let (nz, fz) = planes(2);
        let mut tnear = [0.0f32; 8];
        // SAFETY: AVX is enabled at compile time (the cfg above); every load and
        // the store are unaligned-tolerant (`loadu`/`storeu`) on [f32; 8] arrays.
        let mask = unsafe {
            let slab = |planes: &[f32; 8], axis: usize| {
                _mm256_sub_ps(
                    _mm256_mul_ps(_mm256_loadu_ps(planes.as_ptr()), _mm256_set1_ps(r.inv[axis])),
                    _mm256_set1_ps(r.oi[axis]),
                )
            };
            let tn =
                _mm256_max_ps(_mm256_max_ps(slab(nx, 0), slab(ny, 1)), _mm256_max_ps(slab(nz, 2), _mm256_setzero_ps()));
            let tf = _mm256_min_ps(
                _mm256_min_ps(slab(fx, 0), slab(fy, 1)),
                _mm256_min_ps(slab(fz, 2), _mm256_set1_ps(tmax)),
            );
            _mm256_storeu_ps(tnear.as_mut_ptr(), tn);
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tn, tf)) as u32
        };
        (tnear, mask)
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    #[inline(always)]
    fn intersect(&self, r: &BoxRay, tmax: f32) -> ([f32; 8], u32) {
        self.intersect_scalar(r, tmax)
    }
}

impl Bvh8 {
    /// Decompresses a CWBVH; `tris` are in its primitive order.
    pub(crate) fn from_cwbvh(cw: &CwBvh, tris: &[IsectTri]) -> Bvh8 {
        let mut packs = Vec::new();
        let nodes = cw
            .nodes
            .iter()
            .map(|n| {
                let mut out = Node8 { lo: [[f32::INFINITY; 8]; 3], hi: [[f32::NEG_INFINITY; 8]; 3], child: [0; 8] };
                for c in 0..8 {
                    if n.is_child_empty(c) {
                        continue;
                    }
                    let b = n.child_aabb(c);
                    for a in 0..3 {
                        out.lo[a][c] = b.min[a];
                        out.hi[a][c] = b.max[a];
                    }
                    out.child[c] = if n.is_leaf(c) {
                        let (start, count) = n.child_primitives(c);
                        let (start, count) = (start as usize, (count as usize).min(4));
                        packs.push(TriPack::new(&tris[start..start + count], start));
                        assert!(packs.len() <= START_MASK as usize, "too many BVH leaves to encode");
                        LEAF | (packs.len() - 1) as u32
                    } else {
                        n.child_node_index(c)
                    };
                }
                out
            })
            .collect();
        Bvh8 { nodes, packs }
    }

    /// Closest hit in (0, tmax): `(t, triangle, u, v)`, triangle `u32::MAX` for a miss.
    ///
    /// Out of line (as is [`Bvh8::occluded`]): a traversal costs far more
    /// than a call, and inlined into the path kernel, whose small scenes
    /// take the soup instead, it made the kernel four times the code.
    #[inline(never)]
    pub(crate) fn closest(&self, o: Vec3A, d: Vec3A, tmax: f32) -> (f32, u32, f32, f32) {
        let mut best = (tmax, u32::MAX, 0.0f32, 0.0f32);
        if self.nodes.is_empty() {
            return best;
        }
        let ray = BoxRay::new(o, d);
        let mut stack = [const { MaybeUninit::<(u32, f32)>::uninit() }; STACK];
        stack[0] = MaybeUninit::new((0, 0.0));
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            // SAFETY: entries below `sp` have all been written.
            let (node, t_entry) = unsafe { stack[sp].assume_init() };
            if t_entry >= best.0 {
                continue;
            }
            if node & LEAF != 0 {
                if let Some(h) = self.packs[(node & START_MASK) as usize].intersect(o, d, best.0) {
                    best = h;
                }
                continue;
            }
            let n = &self.nodes[node as usize];
            let (tnear, mut mask) = n.intersect(&ray, best.0);
            let base = sp;
            while mask != 0 {
                let c = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if sp < stack.len() {
                    // Leaves and nodes alike, kept sorted by decreasing entry
                    // distance in [base, sp): the nearest is visited first.
                    let t = tnear[c];
                    let mut j = sp;
                    // SAFETY: j - 1 is in [base, sp), all written.
                    while j > base && unsafe { stack[j - 1].assume_init().1 } < t {
                        stack[j] = stack[j - 1];
                        j -= 1;
                    }
                    stack[j] = MaybeUninit::new((n.child[c], t));
                    sp += 1;
                }
            }
        }
        best
    }

    /// True when some triangle is hit in (0, tmax).
    #[inline(never)]
    pub(crate) fn occluded(&self, o: Vec3A, d: Vec3A, tmax: f32) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let ray = BoxRay::new(o, d);
        let mut stack = [const { MaybeUninit::<u32>::uninit() }; STACK];
        stack[0] = MaybeUninit::new(0);
        let mut sp = 1usize;
        while sp > 0 {
            sp -= 1;
            // SAFETY: entries below `sp` have all been written.
            let n = &self.nodes[unsafe { stack[sp].assume_init() } as usize];
            let (_, mut mask) = n.intersect(&ray, tmax);
            while mask != 0 {
                let c = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                let child = n.child[c];
                if child & LEAF != 0 {
                    if self.packs[(child & START_MASK) as usize].any_hit(o, d, tmax) {
                        return true;
                    }
                } else if sp < stack.len() {
                    stack[sp] = MaybeUninit::new(child);
                    sp += 1;
                }
            }
        }
        false
    }
}

/// Eight triangles, structure-of-arrays, for one 256-bit test. Unused
/// lanes are all zero (determinant 0: never hit).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct Pack8 {
    v0: [[f32; 8]; 3],
    e1: [[f32; 8]; 3],
    e2: [[f32; 8]; 3],
    ng: [[f32; 8]; 3],
}

/// The largest group that [`TriSoup`] tests by brute force instead of
/// traversing a BVH (measured on the Cornell box's 36 triangles).
pub(crate) const SOUP_MAX_TRIANGLES: usize = 64;

/// Every triangle of a small group, tested all at once 8 lanes at a time
/// (AVX2, 256-bit registers) instead of
/// traversing a tree: for a few dozen triangles that is a handful of
/// branch-free vector blocks, cheaper than a node visit plus the leaves
/// behind it. Triangle `i` (in the order given) is lane `i % 8` of pack
/// `i / 8`; per lane the arithmetic is [`IsectTri::intersect`]'s (up to
/// the order of the dot products' additions, so to rounding).
#[derive(Clone, Debug)]
pub(crate) struct TriSoup {
    packs: Vec<Pack8>,
    /// Number of triangles.
    len: usize,
    /// Packs tested 8 lanes wide: all, or all but a last one of at most 4
    /// triangles, tested 4 wide (the same arithmetic on half the lanes).
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    wide: usize,
    /// That 4-wide last pack twice, in lanes 0-3 and 4-7: a ray pair from
    /// one origin tests it in one 8-lane block, one ray per half.
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    doubled_tail: Option<Pack8>,
}

/// A soup's origin terms (`v0 - o` and `ng · (v0 - o)` of every pack) for
/// one ray origin, computed once for all the rays that leave from it (a
/// pinhole camera's): the same values [`TriSoup::closest`] computes per ray.
#[derive(Clone, Debug)]
pub(crate) struct SoupOrigin {
    o: Vec3A,
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    terms: Vec<OriginPack>,
}

/// One pack's origin terms: `c = v0 - o` per axis, then `ng · c`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct OriginPack {
    rows: [[f32; 8]; 4],
}

/// The triangles of a soup that pinhole camera rays through one tile of the
/// film can hit, with their [`SoupOrigin`] terms: the rest are culled for
/// the tile by an exact argument (see [`SoupOrigin::tile`]), so
/// [`TriSoup::closest_from_tile`] returns bit for bit what
/// [`TriSoup::closest_from`] does for every ray of the tile.
///
/// The kept triangles are stored in packs of 8 lanes like a soup's, but in
/// tie-break order: the soup resolves equally near hits by the lowest
/// (lane, pack) of triangle `i` = (`i % 8`, `i / 8`), and the kept ones,
/// sorted by that key, fill this layout's (lane, pack) positions in the
/// same lexicographic order, so the same rule picks the same triangle.
#[derive(Clone, Debug, Default)]
pub(crate) struct TileOrigin {
    /// The rays' origin.
    o: Vec3A,
    packs: Vec<Pack8>,
    terms: Vec<OriginPack>,
    /// The soup's triangle index of each lane (unused lanes: never hit).
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    ids: Vec<[u32; 8]>,
    /// Packs tested 8 wide (the last one may be 4 wide, as in a soup).
    #[cfg_attr(not(all(target_arch = "x86_64", target_feature = "avx2")), allow(dead_code))]
    wide: usize,
}

impl TileOrigin {
    /// The origin the terms are for.
    pub(crate) fn origin(&self) -> Vec3A {
        self.o
    }

    /// Number of triangles kept.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.ids.iter().flatten().filter(|&&i| i != u32::MAX).count()
    }
}

/// Whether the Möller–Trumbore test of a triangle (`ng`, `e1`, `e2`, with
/// origin terms `c = v0 - o` and `ng · c` as computed) can report a hit for
/// some unit direction in the cone spanned by `corners` (the unnormalised
/// directions through the corners of a film rectangle).
///
/// Exact in this sense: `false` only when every condition below holds for
/// the *computed* values of every such direction. The test's det, u·|det|
/// and v·|det| are `d · n` for fixed vectors n (`ng`, `c × e2`, `c × e1`),
/// linear in d, and the f32 rounding of each is bounded (for |d_i| <= 1)
/// by a few units in the last place of `|c|_1 |e|_1` or `|ng|_1` (the
/// bounds below are about three times the textbook dot-product bounds). A
/// linear function is smallest over the cone at a corner, so when the
/// corners' values clear the bound, the computed sign is certain:
/// - det has one sign s everywhere (else the triangle is kept), and
/// - `t = ng·c · s <= 0` (the `t > 0` test fails), or
/// - `u·s < 0` or `v·s < 0` everywhere (`min(u, v) >= 0` fails), or
/// - `(u + v - det)·s > 0` everywhere, with the rounding of the sum (`u + v
///   <= |det|` fails).
fn can_hit(ng: [f32; 3], e1: [f32; 3], e2: [f32; 3], c: [f32; 3], ng_c: f32, corners: &[[f64; 3]; 4]) -> bool {
    // Unit roundoff of f32.
    const U: f64 = (f32::EPSILON / 2.0) as f64;
    let wide = |v: [f32; 3]| v.map(f64::from);
    let (ng, e1, e2, c) = (wide(ng), wide(e1), wide(e2), wide(c));
    let l1 = |v: [f64; 3]| v[0].abs() + v[1].abs() + v[2].abs();
    let cross =
        |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let longest = corners.iter().map(|&d| dot(d, d).sqrt()).fold(0.0, f64::max);
    // +1 (-1) when `d · n` exceeds `bound` (is below -bound) for every unit
    // d in the cone, else 0. (A margin covers the f64 arithmetic and
    // directions a few ulps off unit length.)
    let sign = |n: [f64; 3], bound: f64| {
        let b = bound * longest * 1.001;
        let (lo, hi) = corners
            .iter()
            .map(|&d| dot(d, n))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
        if lo > b {
            1.0
        } else if hi < -b {
            -1.0
        } else {
            0.0
        }
    };
    let b_det = 8.0 * U * l1(ng);
    let s = sign(ng, b_det);
    if s == 0.0 || !ng_c.is_finite() {
        return true;
    }
    // `t > 0` needs ng·c non-zero with the sign of det.
    if ng_c == 0.0 || (ng_c > 0.0) != (s > 0.0) {
        return false;
    }
    let (n_u, n_v) = (cross(c, e2), cross(c, e1));
    let b_u = 16.0 * U * l1(c) * l1(e2);
    let b_v = 16.0 * U * l1(c) * l1(e1);
    if sign(n_u, b_u) == -s || sign(n_v, b_v) == -s {
        return false;
    }
    let n_w = [n_u[0] + n_v[0] - ng[0], n_u[1] + n_v[1] - ng[1], n_u[2] + n_v[2] - ng[2]];
    let b_w = b_u + b_v + b_det + 4.0 * U * l1(c) * (l1(e1) + l1(e2));
    sign(n_w, b_w) != s
}

impl SoupOrigin {
    /// The triangles of `soup` (whose terms these are) that rays from this
    /// origin with unit directions in the cone spanned by `corners` can hit
    /// (see [`can_hit`]), laid out for [`TriSoup::closest_from_tile`].
    pub(crate) fn tile(&self, soup: &TriSoup, corners: &[[f64; 3]; 4]) -> TileOrigin {
        let row = |a: &[[f32; 8]; 3], lane: usize| [a[0][lane], a[1][lane], a[2][lane]];
        let mut kept: Vec<(u32, usize, usize)> = Vec::new();
        for (pi, (p, q)) in soup.packs.iter().zip(&self.terms).enumerate() {
            for lane in 0..8 {
                let i = pi * 8 + lane;
                if i >= soup.len {
                    break;
                }
                let c = [q.rows[0][lane], q.rows[1][lane], q.rows[2][lane]];
                if can_hit(row(&p.ng, lane), row(&p.e1, lane), row(&p.e2, lane), c, q.rows[3][lane], corners) {
                    // The soup's tie-break key: (lane, pack).
                    kept.push((((lane as u32) << 16) | pi as u32, pi, lane));
                }
            }
        }
        kept.sort_unstable_by_key(|k| k.0);
        let n = kept.len();
        let packs_n = n.div_ceil(8);
        let zero = Pack8 { v0: [[0.0; 8]; 3], e1: [[0.0; 8]; 3], e2: [[0.0; 8]; 3], ng: [[0.0; 8]; 3] };
        let mut out = TileOrigin {
            o: self.o,
            packs: vec![zero; packs_n],
            terms: vec![OriginPack { rows: [[0.0; 8]; 4] }; packs_n],
            ids: vec![[u32::MAX; 8]; packs_n],
            wide: packs_n,
        };
        if n == 0 {
            return out;
        }
        // Lanes below `full` have a triangle in every pack, the others in
        // all but the last.
        let full = n - 8 * (packs_n - 1);
        let mut slots = (0..8).flat_map(|lane| (0..packs_n).map(move |pack| (lane, pack)));
        for &(_, pi, lane) in &kept {
            let (nl, np) = slots.by_ref().find(|&(l, p)| p + 1 < packs_n || l < full).expect("a free slot");
            let (src, dst) = (&soup.packs[pi], &mut out.packs[np]);
            for a in 0..3 {
                dst.v0[a][nl] = src.v0[a][lane];
                dst.e1[a][nl] = src.e1[a][lane];
                dst.e2[a][nl] = src.e2[a][lane];
                dst.ng[a][nl] = src.ng[a][lane];
            }
            for r in 0..4 {
                out.terms[np].rows[r][nl] = self.terms[pi].rows[r][lane];
            }
            out.ids[np][nl] = (pi * 8 + lane) as u32;
        }
        if full <= 4 {
            out.wide = packs_n - 1;
        }
        out
    }
}

impl TriSoup {
    /// A soup of `tris`, or `None` when brute force is not available (no
    /// AVX2 in this build) or the group is too large to pay off.
    pub(crate) fn new(tris: &[IsectTri]) -> Option<TriSoup> {
        if !cfg!(all(target_arch = "x86_64", target_feature = "avx2")) || tris.len() > SOUP_MAX_TRIANGLES {
            return None;
        }
        let mut packs = Vec::new();
        for chunk in tris.chunks(8) {
            let mut p = Pack8 { v0: [[0.0; 8]; 3], e1: [[0.0; 8]; 3], e2: [[0.0; 8]; 3], ng: [[0.0; 8]; 3] };
            for (lane, t) in chunk.iter().enumerate() {
                for a in 0..3 {
                    p.v0[a][lane] = t.v0[a];
                    p.e1[a][lane] = t.e1[a];
                    p.e2[a][lane] = t.e2[a];
                    p.ng[a][lane] = t.ng[a];
                }
            }
            packs.push(p);
        }
        let wide = if tris.len() % 8 != 0 && tris.len() % 8 <= 4 { packs.len() - 1 } else { packs.len() };
        let doubled_tail = packs.get(wide).map(|p| {
            let mut q = *p;
            for rows in [&mut q.v0, &mut q.e1, &mut q.e2, &mut q.ng] {
                for row in rows.iter_mut() {
                    row.copy_within(0..4, 4);
                }
            }
            q
        });
        Some(TriSoup { packs, len: tris.len(), wide, doubled_tail })
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod soup_simd {
    use std::arch::x86_64::*;

    use glam::Vec3A;

    use super::{OriginPack, Pack8, SoupOrigin, TileOrigin, TriSoup};

    /// A float vector of 8 lanes (AVX) or 4 (SSE: a soup's last pack when
    /// it holds at most 4 triangles, whose other lanes would be padding).
    /// Each lane's arithmetic is the same IEEE single-precision operations
    /// at either width, so the results are bit for bit the same.
    trait Lanes: Copy {
        /// The first lanes of a pack's row.
        fn load(a: &[f32; 8]) -> Self;
        fn splat(x: f32) -> Self;
        fn zero() -> Self;
        fn add(self, b: Self) -> Self;
        fn sub(self, b: Self) -> Self;
        fn mul(self, b: Self) -> Self;
        fn div(self, b: Self) -> Self;
        fn min(self, b: Self) -> Self;
        fn and(self, b: Self) -> Self;
        fn or(self, b: Self) -> Self;
        fn xor(self, b: Self) -> Self;
        fn ge(self, b: Self) -> Self;
        fn le(self, b: Self) -> Self;
        fn gt(self, b: Self) -> Self;
        fn lt(self, b: Self) -> Self;
        /// The value in the low lanes of an 8-lane vector, the other lanes zero.
        fn widen(self) -> __m256;
        /// The low lanes of an 8-lane vector.
        fn narrow(x: __m256) -> Self;
    }

    macro_rules! lanes_impl {
        ($t:ty, $load:ident, $set1:ident, $zero:ident, $add:ident, $sub:ident, $mul:ident, $div:ident, $min:ident,
         $and:ident, $or:ident, $xor:ident, $cmp:ident, |$w:ident| $widen:expr, |$n:ident| $narrow:expr) => {
            // SAFETY (every method): AVX2 is enabled at compile time (the
            // module's cfg); `load` reads the first lanes of a [f32; 8] row
            // inside a 32-byte-aligned `Pack8`, aligned for either width.
            impl Lanes for $t {
                #[inline(always)]
                fn load(a: &[f32; 8]) -> Self {
                    unsafe { $load(a.as_ptr()) }
                }
                #[inline(always)]
                fn splat(x: f32) -> Self {
                    unsafe { $set1(x) }
                }
                #[inline(always)]
                fn zero() -> Self {
                    unsafe { $zero() }
                }
                #[inline(always)]
                fn add(self, b: Self) -> Self {
                    unsafe { $add(self, b) }
                }
                #[inline(always)]
                fn sub(self, b: Self) -> Self {
                    unsafe { $sub(self, b) }
                }
                #[inline(always)]
                fn mul(self, b: Self) -> Self {
                    unsafe { $mul(self, b) }
                }
                #[inline(always)]
                fn div(self, b: Self) -> Self {
                    unsafe { $div(self, b) }
                }
                #[inline(always)]
                fn min(self, b: Self) -> Self {
                    unsafe { $min(self, b) }
                }
                #[inline(always)]
                fn and(self, b: Self) -> Self {
                    unsafe { $and(self, b) }
                }
                #[inline(always)]
                fn or(self, b: Self) -> Self {
                    unsafe { $or(self, b) }
                }
                #[inline(always)]
                fn xor(self, b: Self) -> Self {
                    unsafe { $xor(self, b) }
                }
                #[inline(always)]
                fn ge(self, b: Self) -> Self {
                    unsafe { $cmp::<_CMP_GE_OQ>(self, b) }
                }
                #[inline(always)]
                fn le(self, b: Self) -> Self {
                    unsafe { $cmp::<_CMP_LE_OQ>(self, b) }
                }
                #[inline(always)]
                fn gt(self, b: Self) -> Self {
                    unsafe { $cmp::<_CMP_GT_OQ>(self, b) }
                }
                #[inline(always)]
                fn lt(self, b: Self) -> Self {
                    unsafe { $cmp::<_CMP_LT_OQ>(self, b) }
                }
                #[inline(always)]
                fn widen(self) -> __m256 {
                    let $w = self;
                    $widen
                }
                #[inline(always)]
                fn narrow(x: __m256) -> Self {
                    let $n = x;
                    $narrow
                }
            }
        };
    }

    lanes_impl!(
        __m256,
        _mm256_load_ps,
        _mm256_set1_ps,
        _mm256_setzero_ps,
        _mm256_add_ps,
        _mm256_sub_ps,
        _mm256_mul_ps,
        _mm256_div_ps,
        _mm256_min_ps,
        _mm256_and_ps,
        _mm256_or_ps,
        _mm256_xor_ps,
        _mm256_cmp_ps,
        |x| x,
        |x| x
    );
    lanes_impl!(
        __m128,
        _mm_load_ps,
        _mm_set1_ps,
        _mm_setzero_ps,
        _mm_add_ps,
        _mm_sub_ps,
        _mm_mul_ps,
        _mm_div_ps,
        _mm_min_ps,
        _mm_and_ps,
        _mm_or_ps,
        _mm_xor_ps,
        _mm_cmp_ps,
        |x| unsafe { _mm256_set_m128(_mm_setzero_ps(), x) },
        |x| unsafe { _mm256_castps256_ps128(x) }
    );

    /// The ray's components, broadcast once for all packs.
    #[derive(Clone, Copy)]
    struct Ray<V> {
        o: [V; 3],
        d: [V; 3],
    }

    impl<V: Lanes> Ray<V> {
        #[inline(always)]
        fn new(o: Vec3A, d: Vec3A) -> Ray<V> {
            Ray { o: [V::splat(o.x), V::splat(o.y), V::splat(o.z)], d: [V::splat(d.x), V::splat(d.y), V::splat(d.z)] }
        }
    }

    /// One pack's Möller–Trumbore terms, sign-corrected, not divided:
    /// (hit mask, t·|det|, u·|det|, v·|det|, |det|) — `TriPack::lanes` 8-wide.
    /// The mask is all-ones in lanes that hit.
    ///
    /// With `UNBOUNDED` (a closest-hit query with tmax = +inf, whose lanes
    /// go to [`Nearest::update`]) the mask leaves out `t < |det| · tmax`:
    /// update's `t / |det| < nearest <= +inf` rejects the same lanes. Where
    /// the mask holds t > 0, and the test fails only for |det| = +0 or NaN
    /// (then t / |det| is +inf or NaN) or t = +inf (then t / |det| = +inf).
    #[inline(always)]
    fn lanes<V: Lanes, const UNBOUNDED: bool>(p: &Pack8, r: &Ray<V>, tmax: V) -> (V, V, V, V, V) {
        let (c, t) = origin_terms(p, &r.o);
        lanes_from::<V, UNBOUNDED>(p, c, t, &r.d, tmax)
    }

    /// The direction-independent terms of [`lanes`] for one origin:
    /// `c = v0 - o` and `ng · c` (so two rays from one origin share them).
    #[inline(always)]
    fn origin_terms<V: Lanes>(p: &Pack8, o: &[V; 3]) -> ([V; 3], V) {
        let cx = V::load(&p.v0[0]).sub(o[0]);
        let cy = V::load(&p.v0[1]).sub(o[1]);
        let cz = V::load(&p.v0[2]).sub(o[2]);
        let (ngx, ngy, ngz) = (V::load(&p.ng[0]), V::load(&p.ng[1]), V::load(&p.ng[2]));
        ([cx, cy, cz], ngx.mul(cx).add(ngy.mul(cy)).add(ngz.mul(cz)))
    }

    /// The rest of [`lanes`] from [`origin_terms`]' `c` and `ng · c`.
    #[inline(always)]
    fn lanes_from<V: Lanes, const UNBOUNDED: bool>(
        p: &Pack8,
        [cx, cy, cz]: [V; 3],
        ng_c: V,
        &[dx, dy, dz]: &[V; 3],
        tmax: V,
    ) -> (V, V, V, V, V) {
        let rx = dy.mul(cz).sub(dz.mul(cy));
        let ry = dz.mul(cx).sub(dx.mul(cz));
        let rz = dx.mul(cy).sub(dy.mul(cx));
        let (ngx, ngy, ngz) = (V::load(&p.ng[0]), V::load(&p.ng[1]), V::load(&p.ng[2]));
        let det = ngx.mul(dx).add(ngy.mul(dy)).add(ngz.mul(dz));
        // Multiplying by copysign(1, det) is flipping the sign bit: exact.
        let sign = det.and(V::splat(-0.0));
        let adet = det.xor(sign);
        let dot = |a: &[[f32; 8]; 3]| rx.mul(V::load(&a[0])).add(ry.mul(V::load(&a[1]))).add(rz.mul(V::load(&a[2])));
        let u = dot(&p.e2).xor(sign);
        let v = dot(&p.e1).xor(sign);
        let t = ng_c.xor(sign);
        let zero = V::zero();
        // No separate `|det| > 0` test (the scalar reference's last one): it
        // is implied. |det| is +0, positive or NaN; at +0 (a ray parallel to
        // the plane) `|det| · tmax` is ±0 or NaN, and at NaN it is NaN, so
        // `0 < t < |det| · tmax` fails, for tmax = +inf too (0 · inf = NaN).
        // And `min(u, v) >= 0` for `u >= 0 && v >= 0`: the same for non-NaN
        // values (±0 alike), and a NaN in u or v fails `u + v <= |det|`.
        let m = u.min(v).ge(zero).and(u.add(v).le(adet)).and(t.gt(zero));
        let m = if UNBOUNDED { m } else { m.and(t.lt(adet.mul(tmax))) };
        (m, t, u, v, adet)
    }

    /// The per-lane nearest hit so far of a closest-hit query.
    struct Nearest {
        tmax: f32,
        t: __m256,
        u: __m256,
        v: __m256,
        i: __m256i,
    }

    impl Nearest {
        #[inline(always)]
        fn new(tmax: f32) -> Nearest {
            // SAFETY: AVX is enabled at compile time (the module's cfg).
            unsafe {
                Nearest {
                    tmax,
                    t: _mm256_set1_ps(tmax),
                    u: _mm256_setzero_ps(),
                    v: _mm256_setzero_ps(),
                    i: _mm256_setzero_si256(),
                }
            }
        }

        /// Takes pack `pi`'s lanes (from [`lanes`]) that are strictly nearer.
        #[inline(always)]
        fn update<V: Lanes>(&mut self, pi: usize, lanes: (V, V, V, V, V)) {
            // SAFETY: AVX2 is enabled at compile time (the module's cfg).
            let ids = unsafe {
                _mm256_add_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7), _mm256_set1_epi32(8 * pi as i32))
            };
            self.update_ids(ids, lanes);
        }

        /// [`Nearest::update`] for lanes whose triangle indices are `ids`.
        #[inline(always)]
        fn update_ids<V: Lanes>(&mut self, ids: __m256i, (m, t, u, v, adet): (V, V, V, V, V)) {
            // No early-out for a pack without hits: that branch is
            // unpredictable, the division is not on the critical path.
            let inv = V::splat(1.0).div(adet);
            let t = t.mul(inv);
            // Strictly nearer: on ties the earlier pack keeps the lane.
            // (A 4-lane pack's other lanes get a zero mask: no hit.)
            let m = m.and(t.lt(V::narrow(self.t))).widen();
            let (t, u, v) = (t.widen(), u.mul(inv).widen(), v.mul(inv).widen());
            // SAFETY: AVX2 is enabled at compile time (the module's cfg).
            unsafe {
                self.t = _mm256_blendv_ps(self.t, t, m);
                self.u = _mm256_blendv_ps(self.u, u, m);
                self.v = _mm256_blendv_ps(self.v, v, m);
                self.i =
                    _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(self.i), _mm256_castsi256_ps(ids), m));
            }
        }

        /// `(t, triangle, u, v)` of the nearest lane, triangle `u32::MAX` for a miss.
        #[inline(always)]
        fn finish(self) -> (f32, u32, f32, f32) {
            // SAFETY: AVX is enabled at compile time (the module's cfg); the
            // stores write whole [f32; 8] / [u32; 8] arrays.
            unsafe {
                // The lanes that hit are those below tmax: an update only ever
                // lowers a lane's t, strictly, from tmax (and never to NaN).
                if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(self.t, _mm256_set1_ps(self.tmax))) == 0 {
                    return (self.tmax, u32::MAX, 0.0, 0.0);
                }
                // Horizontal minimum in every lane, on the bit patterns
                // (shorter latency than float minima): hits have 0 <= t <
                // tmax, never -0 or NaN (t·|det| > 0 times 1 / |det| > 0),
                // the other lanes hold tmax, so the minimum is a hit's (and
                // only hits equal it), and non-negative floats order (and
                // compare equal) exactly as their bits.
                let x = _mm256_castps_si256(self.t);
                let x = _mm256_min_epu32(x, _mm256_permute2x128_si256::<1>(x, x));
                let x = _mm256_min_epu32(x, _mm256_shuffle_epi32::<0b01_00_11_10>(x));
                let x = _mm256_min_epu32(x, _mm256_shuffle_epi32::<0b10_11_00_01>(x));
                let eq = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_castps_si256(self.t), x));
                let at_min = _mm256_movemask_ps(eq);
                // Of equally near hits the lowest lane wins (each lane keeps its
                // earliest pack): a pure function of the ray, like the rest.
                let lane = at_min.trailing_zeros() as usize;
                let mut ts = [0.0f32; 8];
                let mut us = [0.0f32; 8];
                let mut vs = [0.0f32; 8];
                let mut ids = [0u32; 8];
                _mm256_storeu_ps(ts.as_mut_ptr(), self.t);
                _mm256_storeu_ps(us.as_mut_ptr(), self.u);
                _mm256_storeu_ps(vs.as_mut_ptr(), self.v);
                _mm256_storeu_si256(ids.as_mut_ptr().cast(), self.i);
                (ts[lane], ids[lane], us[lane], vs[lane])
            }
        }
    }

    impl TriSoup {
        /// The packs tested 8 lanes wide, and the last pack if it is tested
        /// 4 wide (at most 4 triangles).
        #[inline(always)]
        fn split(&self) -> (&[Pack8], Option<&Pack8>) {
            let (wide, narrow) = self.packs.split_at(self.wide);
            (wide, narrow.first())
        }

        /// The origin terms of every pack for rays from `o`.
        pub(crate) fn origin_terms(&self, o: Vec3A) -> SoupOrigin {
            let r = Ray::<__m256>::new(o, o);
            let terms = self
                .packs
                .iter()
                .map(|p| {
                    let ([cx, cy, cz], ng_c) = origin_terms(p, &r.o);
                    let mut q = OriginPack { rows: [[0.0; 8]; 4] };
                    for (row, x) in q.rows.iter_mut().zip([cx, cy, cz, ng_c]) {
                        // SAFETY: AVX is enabled at compile time (the module's
                        // cfg); the store writes a whole [f32; 8].
                        unsafe { _mm256_storeu_ps(row.as_mut_ptr(), x) };
                    }
                    q
                })
                .collect();
            SoupOrigin { o, terms }
        }

        /// [`TriSoup::closest`]`(origin.o, d, inf)`, bit for bit, with the
        /// origin terms looked up: the 4-wide last pack takes the first 4
        /// lanes of terms computed 8 wide, the same per-lane operations. (The
        /// reference for [`TriSoup::closest_from_tile`], which the renderer
        /// uses.)
        #[cfg(test)]
        #[inline(always)]
        pub(crate) fn closest_from(&self, origin: &SoupOrigin, d: Vec3A) -> (f32, u32, f32, f32) {
            #[inline(always)]
            fn terms<V: Lanes>(q: &OriginPack) -> ([V; 3], V) {
                ([V::load(&q.rows[0]), V::load(&q.rows[1]), V::load(&q.rows[2])], V::load(&q.rows[3]))
            }
            let (wide, narrow) = self.split();
            let r = Ray::<__m256>::new(origin.o, d);
            let vtmax = <__m256 as Lanes>::splat(f32::INFINITY);
            let mut near = Nearest::new(f32::INFINITY);
            for (pi, (p, q)) in wide.iter().zip(&origin.terms).enumerate() {
                let (c, ng_c) = terms(q);
                near.update(pi, lanes_from::<_, true>(p, c, ng_c, &r.d, vtmax));
            }
            if let (Some(p), Some(q)) = (narrow, origin.terms.get(wide.len())) {
                let r = Ray::<__m128>::new(origin.o, d);
                let (c, ng_c) = terms(q);
                near.update(
                    wide.len(),
                    lanes_from::<_, true>(p, c, ng_c, &r.d, <__m128 as Lanes>::splat(f32::INFINITY)),
                );
            }
            near.finish()
        }

        /// `closest_from(terms, d)` (the [`SoupOrigin`] `tile` was made from),
        /// so [`TriSoup::closest`]`(origin, d, inf)`, bit for bit, for a unit
        /// `d` in the cone `tile` was made for (from [`SoupOrigin::tile`]):
        /// the culled triangles cannot hit, the kept ones are tested with the
        /// same per-lane arithmetic, and ties go to the same triangle.
        #[inline(always)]
        pub(crate) fn closest_from_tile(&self, tile: &TileOrigin, origin: Vec3A, d: Vec3A) -> (f32, u32, f32, f32) {
            #[inline(always)]
            fn terms<V: Lanes>(q: &OriginPack) -> ([V; 3], V) {
                ([V::load(&q.rows[0]), V::load(&q.rows[1]), V::load(&q.rows[2])], V::load(&q.rows[3]))
            }
            #[inline(always)]
            fn ids(a: &[u32; 8]) -> __m256i {
                // SAFETY: AVX is enabled at compile time (the module's cfg);
                // an unaligned load of a whole [u32; 8].
                unsafe { _mm256_loadu_si256(a.as_ptr().cast()) }
            }
            let (wide, narrow) = tile.packs.split_at(tile.wide);
            let r = Ray::<__m256>::new(origin, d);
            let vtmax = <__m256 as Lanes>::splat(f32::INFINITY);
            let mut near = Nearest::new(f32::INFINITY);
            for ((p, q), i) in wide.iter().zip(&tile.terms).zip(&tile.ids) {
                let (c, ng_c) = terms(q);
                near.update_ids(ids(i), lanes_from::<_, true>(p, c, ng_c, &r.d, vtmax));
            }
            if let (Some(p), Some(q), Some(i)) = (narrow.first(), tile.terms.get(tile.wide), tile.ids.get(tile.wide)) {
                let r = Ray::<__m128>::new(origin, d);
                let (c, ng_c) = terms(q);
                near.update_ids(
                    ids(i),
                    lanes_from::<_, true>(p, c, ng_c, &r.d, <__m128 as Lanes>::splat(f32::INFINITY)),
                );
            }
            near.finish()
        }

        /// Closest hit in (0, tmax): `(t, triangle, u, v)`, triangle `u32::MAX`
        /// for a miss.
        #[inline(always)]
        pub(crate) fn closest(&self, o: Vec3A, d: Vec3A, tmax: f32) -> (f32, u32, f32, f32) {
            // Camera and bounce rays are unbounded.
            if tmax == f32::INFINITY {
                self.closest_impl::<true>(o, d, tmax)
            } else {
                self.closest_impl::<false>(o, d, tmax)
            }
        }

        #[inline(always)]
        fn closest_impl<const UNBOUNDED: bool>(&self, o: Vec3A, d: Vec3A, tmax: f32) -> (f32, u32, f32, f32) {
            let (wide, narrow) = self.split();
            let r = Ray::<__m256>::new(o, d);
            let vtmax = <__m256 as Lanes>::splat(tmax);
            let mut near = Nearest::new(tmax);
            for (pi, p) in wide.iter().enumerate() {
                near.update(pi, lanes::<_, UNBOUNDED>(p, &r, vtmax));
            }
            if let Some(p) = narrow {
                let r = Ray::<__m128>::new(o, d);
                near.update(wide.len(), lanes::<_, UNBOUNDED>(p, &r, <__m128 as Lanes>::splat(tmax)));
            }
            near.finish()
        }

        /// `(self.closest(o, d, inf), self.occluded(o, ds, tmax_s))` in one
        /// pass: the two rays share their origin's terms (`v0 - o` and
        /// `ng · (v0 - o)`), computed once. Each result is bit for bit the
        /// separate query's (the same operations on the same values).
        #[inline(always)]
        pub(crate) fn closest_and_occluded(
            &self,
            o: Vec3A,
            d: Vec3A,
            ds: Vec3A,
            tmax_s: f32,
        ) -> ((f32, u32, f32, f32), bool) {
            #[inline(always)]
            fn both<V: Lanes>(
                p: &Pack8,
                pi: usize,
                r: &Ray<V>,
                rs: &Ray<V>,
                vtmax_s: V,
                near: &mut Nearest,
                blocked: V,
            ) -> V {
                let (c, ng_c) = origin_terms(p, &r.o);
                near.update(pi, lanes_from::<V, true>(p, c, ng_c, &r.d, V::splat(f32::INFINITY)));
                blocked.or(lanes_from::<V, false>(p, c, ng_c, &rs.d, vtmax_s).0)
            }
            let (wide, narrow) = self.split();
            let (r, rs) = (Ray::<__m256>::new(o, d), Ray::<__m256>::new(o, ds));
            let vtmax_s = <__m256 as Lanes>::splat(tmax_s);
            let mut near = Nearest::new(f32::INFINITY);
            let mut blocked = <__m256 as Lanes>::zero();
            for (pi, p) in wide.iter().enumerate() {
                blocked = both(p, pi, &r, &rs, vtmax_s, &mut near, blocked);
            }
            if let (Some(_), Some(p)) = (narrow, &self.doubled_tail) {
                // The 4-wide last pack for both rays in one 8-lane block:
                // lanes 0-3 the ray, 4-7 the shadow ray, each lane the same
                // operations on the same values as a 4-wide test of its ray.
                // The ray's lanes get the bounded mask with tmax = +inf,
                // which leaves out only lanes the update rejects anyway
                // (see `lanes`); the update sees them alone.
                // SAFETY: AVX is enabled at compile time (the module's cfg).
                let (dirs, tmax, low) = unsafe {
                    let half = |a: f32, b: f32| _mm256_set_m128(_mm_set1_ps(b), _mm_set1_ps(a));
                    let low = _mm256_castsi256_ps(_mm256_setr_epi32(-1, -1, -1, -1, 0, 0, 0, 0));
                    ([half(d.x, ds.x), half(d.y, ds.y), half(d.z, ds.z)], half(f32::INFINITY, tmax_s), low)
                };
                let (c, ng_c) = origin_terms(p, &r.o);
                let (m, t, u, v, adet) = lanes_from::<__m256, false>(p, c, ng_c, &dirs, tmax);
                near.update(wide.len(), (m.and(low), t, u, v, adet));
                // SAFETY: as above.
                blocked = blocked.or(unsafe { _mm256_andnot_ps(low, m) });
            }
            // SAFETY: AVX is enabled at compile time (the module's cfg).
            (near.finish(), unsafe { _mm256_movemask_ps(blocked) } != 0)
        }

        /// True when some triangle is hit in (0, tmax).
        #[inline(always)]
        pub(crate) fn occluded(&self, o: Vec3A, d: Vec3A, tmax: f32) -> bool {
            let (wide, narrow) = self.split();
            let r = Ray::<__m256>::new(o, d);
            let vtmax = <__m256 as Lanes>::splat(tmax);
            // One branch at the end rather than an unpredictable one per pack.
            let mut m = wide.iter().fold(<__m256 as Lanes>::zero(), |m, p| m.or(lanes::<_, false>(p, &r, vtmax).0));
            if let Some(p) = narrow {
                let r = Ray::<__m128>::new(o, d);
                m = m.or(lanes::<_, false>(p, &r, <__m128 as Lanes>::splat(tmax)).0.widen());
            }
            // SAFETY: AVX is enabled at compile time (the module's cfg).
            unsafe { _mm256_movemask_ps(m) != 0 }
        }
    }
}

#[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
impl TriSoup {
    // Never constructed without AVX2 (`TriSoup::new` returns `None`).
    #[inline(always)]
    pub(crate) fn closest(&self, _o: Vec3A, _d: Vec3A, tmax: f32) -> (f32, u32, f32, f32) {
        (tmax, u32::MAX, 0.0, 0.0)
    }

    pub(crate) fn origin_terms(&self, o: Vec3A) -> SoupOrigin {
        SoupOrigin { o, terms: Vec::new() }
    }

    #[inline(always)]
    pub(crate) fn closest_from_tile(&self, _tile: &TileOrigin, origin: Vec3A, d: Vec3A) -> (f32, u32, f32, f32) {
        self.closest(origin, d, f32::INFINITY)
    }

    #[inline(always)]
    pub(crate) fn occluded(&self, _o: Vec3A, _d: Vec3A, _tmax: f32) -> bool {
        false
    }

    #[inline(always)]
    pub(crate) fn closest_and_occluded(
        &self,
        o: Vec3A,
        d: Vec3A,
        ds: Vec3A,
        tmax_s: f32,
    ) -> ((f32, u32, f32, f32), bool) {
        (self.closest(o, d, f32::INFINITY), self.occluded(o, ds, tmax_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangle_pack_matches_the_scalar_test() {
        let mut rng = crate::sampler::SampleStream::new(12, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        let mut hits = 0;
        for _ in 0..2000 {
            let count = 1 + (r().abs() * 2.99) as usize;
            let tris: Vec<IsectTri> = (0..count)
                .map(|_| {
                    let c = glam::Vec3::new(r(), r(), r());
                    IsectTri::new(c, c + glam::Vec3::new(r(), r(), r()), c + glam::Vec3::new(r(), r(), r()))
                })
                .collect();
            let pack = TriPack::new(&tris, 10);
            let o = Vec3A::new(r(), r(), r()) * 3.0;
            // Aim near the first triangle so about half the rays hit something.
            let d = (tris[0].v0 - tris[0].e1 * 0.3 + tris[0].e2 * 0.3 + Vec3A::new(r(), r(), r()) * 0.3 - o)
                .normalize_or(Vec3A::X);
            let tmax = 1.0 + 3.0 * r().abs();
            let scalar = tris
                .iter()
                .enumerate()
                .filter_map(|(i, t)| t.intersect(o, d, tmax).map(|h| (h.0, 10 + i as u32)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let packed = pack.intersect(o, d, tmax);
            assert_eq!(scalar.is_some(), packed.is_some());
            assert_eq!(pack.any_hit(o, d, tmax), scalar.is_some());
            if let (Some(s), Some(p)) = (scalar, packed) {
                hits += 1;
                assert_eq!(s.1, p.1);
                assert!((s.0 - p.0).abs() <= 1e-6 * s.0.max(1.0));
            }
        }
        assert!(hits > 50);
    }

    #[test]
    fn simd_box_test_matches_the_scalar_reference() {
        let mut rng = crate::sampler::SampleStream::new(11, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        for _ in 0..500 {
            let mut n = Node8 { lo: [[f32::INFINITY; 8]; 3], hi: [[f32::NEG_INFINITY; 8]; 3], child: [0; 8] };
            for c in 0..7 {
                for a in 0..3 {
                    let (x, y) = (r() * 3.0, r() * 3.0);
                    n.lo[a][c] = x.min(y);
                    n.hi[a][c] = x.max(y);
                }
            }
            let o = Vec3A::new(r(), r(), r()) * 4.0;
            let d = Vec3A::new(r(), r(), r()).normalize_or(Vec3A::X);
            let ray = BoxRay::new(o, d);
            let tmax = 2.0 + r();
            let (ta, ma) = n.intersect(&ray, tmax);
            let (tb, mb) = n.intersect_scalar(&ray, tmax);
            assert_eq!(ma, mb);
            for c in 0..8 {
                if ma & (1 << c) != 0 {
                    assert_eq!(ta[c], tb[c]);
                }
            }
        }
    }
    /// `count` random triangles, each with a corner `c` in [-1, 1]^3 (`r` draws in [-1, 1])
    /// and the other two at `c` plus up to `edge` per axis; with more than 3, the last
    /// repeats the second, an exact tie.
    fn random_soup(r: &mut impl FnMut() -> f32, count: usize, edge: f32) -> Vec<IsectTri> {
        let mut tris: Vec<IsectTri> = (0..count)
            .map(|_| {
                let c = glam::Vec3::new(r(), r(), r());
                let e1 = glam::Vec3::new(r(), r(), r()) * edge;
                let e2 = glam::Vec3::new(r(), r(), r()) * edge;
                IsectTri::new(c, c + e1, c + e2)
            })
            .collect();
        if count > 3 {
            tris[count - 1] = tris[1];
        }
        tris
    }

    #[test]
    fn fused_ray_pair_equals_the_two_queries_bit_for_bit() {
        let mut rng = crate::sampler::SampleStream::new(15, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        let (mut hits, mut blocked) = (0, 0);
        for round in 0..400 {
            // Every tail size: 4-wide last packs of 1-4 triangles included.
            let count = 1 + round % SOUP_MAX_TRIANGLES;
            let tris = random_soup(&mut r, count, 0.8);
            let Some(soup) = TriSoup::new(&tris) else { return };
            for _ in 0..30 {
                let o = Vec3A::new(r(), r(), r()) * 2.0;
                let d = Vec3A::new(r(), r(), r()).normalize_or(Vec3A::X);
                let ds = Vec3A::new(r(), r(), r()).normalize_or(Vec3A::Y);
                let tmax_s = 0.2 + 3.0 * r().abs();
                let (h, b) = soup.closest_and_occluded(o, d, ds, tmax_s);
                let (h2, b2) = (soup.closest(o, d, f32::INFINITY), soup.occluded(o, ds, tmax_s));
                let bits = |h: (f32, u32, f32, f32)| (h.0.to_bits(), h.1, h.2.to_bits(), h.3.to_bits());
                assert_eq!((bits(h), b), (bits(h2), b2), "round {round}");
                hits += usize::from(h.1 != u32::MAX);
                blocked += usize::from(b);
            }
        }
        assert!(hits > 500 && blocked > 500, "{hits} hits, {blocked} blocked");
    }

    #[test]
    fn tile_culling_keeps_every_hit_bit_for_bit() {
        let mut rng = crate::sampler::SampleStream::new(14, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        let (mut kept, mut total, mut hits) = (0, 0, 0);
        for round in 0..300 {
            let count = 1 + round % SOUP_MAX_TRIANGLES;
            // With a duplicate: an exact tie, which must go to the same copy.
            let tris = random_soup(&mut r, count, 0.7);
            let Some(soup) = TriSoup::new(&tris) else { return };
            let o = Vec3A::new(r(), r(), r()) * 3.0;
            let terms = soup.origin_terms(o);
            // A cone of half-width w around an axis towards the triangles.
            let axis = (Vec3A::new(r(), r(), r()) * 0.5 - o).normalize();
            let frame = crate::integrator::Frame::from_normal(axis.into());
            let (a, b) = (Vec3A::from(frame.to_world(glam::Vec3::X)), Vec3A::from(frame.to_world(glam::Vec3::Y)));
            let w = 0.005 + 0.05 * r().abs();
            let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .map(|(i, j): (f32, f32)| (axis + a * (i * w) + b * (j * w)).to_array().map(f64::from));
            let tile = terms.tile(&soup, &corners);
            kept += tile.len();
            total += count;
            for _ in 0..60 {
                // Strictly inside the cone (the renderer pads its tiles).
                let (x, y) = (r() * 0.999, r() * 0.999);
                let d = (axis + a * (x * w) + b * (y * w)).normalize();
                let full = soup.closest_from(&terms, d);
                let got = soup.closest_from_tile(&tile, o, d);
                let bits = |h: (f32, u32, f32, f32)| (h.0.to_bits(), h.1, h.2.to_bits(), h.3.to_bits());
                assert_eq!(bits(full), bits(got), "round {round}: {full:?} vs {got:?}");
                hits += usize::from(full.1 != u32::MAX);
            }
        }
        assert!(hits > 2000, "{hits}");
        // Most triangles are culled for a narrow cone.
        assert!(kept * 2 < total, "{kept} of {total} kept");
    }

    #[test]
    fn triangle_soup_matches_the_scalar_test() {
        let mut rng = crate::sampler::SampleStream::new(13, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        let mut hits = 0;
        for round in 0..400 {
            let count = 1 + round % SOUP_MAX_TRIANGLES;
            // With a duplicate: an exact tie, which either copy may win.
            let tris = random_soup(&mut r, count, 1.0);
            let Some(soup) = TriSoup::new(&tris) else { return };
            for _ in 0..20 {
                let o = Vec3A::new(r(), r(), r()) * 3.0;
                let d = (Vec3A::new(r(), r(), r()) - o).normalize_or(Vec3A::X);
                let tmax = if r() > 0.5 { f32::INFINITY } else { 1.0 + 3.0 * r().abs() };
                let mut scalar: Option<(f32, u32, f32, f32)> = None;
                for (i, t) in tris.iter().enumerate() {
                    if let Some((th, u, v)) = t.intersect(o, d, tmax) {
                        if scalar.is_none_or(|s| th < s.0) {
                            scalar = Some((th, i as u32, u, v));
                        }
                    }
                }
                let got = soup.closest(o, d, tmax);
                assert_eq!(soup.occluded(o, d, tmax), scalar.is_some());
                match scalar {
                    Some(s) => {
                        hits += 1;
                        // Equal up to the rounding of glam's dot products' order.
                        let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * a.abs().max(1.0);
                        assert!(close(s.0, got.0) && close(s.2, got.2) && close(s.3, got.3), "{s:?} vs {got:?}");
                        let dup = |i: u32| count > 3 && (i == 1 || i as usize == count - 1);
                        assert!(s.1 == got.1 || (dup(s.1) && dup(got.1)), "{s:?} vs {got:?}");
                    }
                    None => assert_eq!(got.1, u32::MAX),
                }
            }
        }
        assert!(hits > 500, "{hits}");
    }
}
