//! Ray–scene intersection: a wide BVH (built by obvhs as a CWBVH, traversed by
//! the private `bvh8` kernel) per group of triangles, and a small top level over moving
//! instances.
//!
//! obvhs knows neither instance transforms nor motion, so this module adds
//! them on top:
//! - every **static** instance is baked into world space and all of them share
//!   one CWBVH (the fastest case, and the only one a static scene uses: no
//!   instance-space transforms in its hot loop);
//! - every **moving** instance keeps its own object-space CWBVH; the top level
//!   tests the instance's world bounds swept over the shutter and moves the
//!   ray into instance space at the ray's time (the motion is a world-space
//!   translation, so the instance-space ray is `T0^-1 (o - t·Δ)`, `T0^-1 d`).
//!
//! Triangles are stored in BVH leaf order with precomputed edges and
//! geometric normal (the Möller–Trumbore layout of madmann91's `bvh`), so a
//! leaf's triangles are contiguous in memory. Shading data (normals, uvs,
//! material, light index) lives in a separate array touched only at the
//! closest hit. Degenerate (zero-area) triangles can never be hit and are
//! dropped at build time.
//!
//! A group of at most `SOUP_MAX_TRIANGLES` triangles (the
//! Cornell box's whole static world) skips its tree: every triangle is tested
//! 8 at a time with SIMD, which measured 13% faster per sample on that box
//! than traversing (branch-free; the tree's node visits and leaf tests cost
//! mispredictions). Pinhole camera rays test only the triangles their film
//! tile can hit (`SceneAccel::tile_terms`), with the same results.
//!
//! Self-intersection is avoided by the caller offsetting ray origins along
//! the geometric normal with [`offset_origin`], a scale-aware offset.

use std::time::Duration;

use glam::{Affine3A, Mat3, Vec2, Vec3, Vec3A};
use obvhs::{aabb::Aabb, cwbvh::builder::build_cwbvh_from_tris, triangle::Triangle, BvhBuildParams};

use crate::bvh8::{Bvh8, IsectTri, SoupOrigin, TileOrigin, TriSoup};

use crate::error::{RenderError, Result};
use crate::integrator::Frame;
use crate::materials::MaterialId;
use crate::scene::Scene;

/// Light index of a triangle that is not sampled by next-event estimation.
pub const NO_LIGHT: u32 = u32::MAX;

// ---------------------------------------------------------------------------
// Triangles
// ---------------------------------------------------------------------------

/// Per-triangle data needed only at the closest hit.
#[derive(Clone, Copy, Debug)]
struct ShadeTri {
    /// Unit geometric normal `(v1 - v0) × (v2 - v0)`, normalised: the
    /// authored front side.
    ng: Vec3,
    /// Vertex shading normals (all zero when the mesh has none).
    n: [Vec3; 3],
    uv: [Vec2; 3],
    material: MaterialId,
    light: u32,
    /// The shading normal is the geometric normal everywhere (no vertex
    /// normals, or all of them parallel to `ng`): skip interpolation.
    flat: bool,
    /// `Frame::from_normal(ng)` and `Frame::from_normal(-ng)`, precomputed
    /// for flat triangles (what the integrator would compute per hit, bit
    /// for bit: the same function of the same normal).
    frames: [Frame; 2],
}

/// The shading inputs at a ray hit, in world space.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Hit position.
    pub p: Vec3,
    /// Unit geometric normal on the authored front side (the side emission leaves from).
    pub ng: Vec3,
    /// Unit shading normal, on the same side as `ng`.
    pub ns: Vec3,
    /// Interpolated texture coordinates.
    pub uv: Vec2,
    /// The material (after instance overrides).
    pub material: MaterialId,
    /// Index into the light sampler's triangle lights, or [`NO_LIGHT`].
    pub light: u32,
}

/// A closest hit: the distance along the ray and where to find the triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the (unit-direction) ray.
    pub t: f32,
    /// 0 for the static group, 1 + i for moving instance i.
    pub group: u32,
    /// Triangle index within the group (BVH order).
    pub prim: u32,
    /// Barycentric coordinate of v1.
    pub u: f32,
    /// Barycentric coordinate of v2.
    pub v: f32,
}

/// One triangle with its shading data, in the space its BVH is built in.
#[derive(Clone, Copy, Debug)]
pub struct BuildTri {
    /// Positions.
    pub p: [Vec3; 3],
    /// Shading normals (zero when absent).
    pub n: [Vec3; 3],
    /// Texture coordinates.
    pub uv: [Vec2; 3],
    /// Material.
    pub material: MaterialId,
    /// Light index or [`NO_LIGHT`].
    pub light: u32,
}

// ---------------------------------------------------------------------------
// One BVH over a group of triangles
// ---------------------------------------------------------------------------

/// A CWBVH over triangles in one space, with data in leaf order.
#[derive(Clone, Debug)]
struct TriangleBvh {
    bvh: Bvh8,
    /// A group small enough to test every triangle (the BVH's leaf order)
    /// instead of traversing: chosen once here, so the hot loop only
    /// branches on it predictably.
    soup: Option<TriSoup>,
    shade: Vec<ShadeTri>,
    bounds: Aabb,
}

impl TriangleBvh {
    /// Builds from triangles, dropping degenerate ones. `None` when nothing is left.
    fn build(tris: &[BuildTri]) -> Option<TriangleBvh> {
        let kept: Vec<&BuildTri> = tris
            .iter()
            .filter(|t| {
                let area2 = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).length();
                area2 > 0.0 && area2.is_finite()
            })
            .collect();
        if kept.is_empty() {
            return None;
        }
        let obvhs_tris: Vec<Triangle> =
            kept.iter().map(|t| Triangle { v0: t.p[0].into(), v1: t.p[1].into(), v2: t.p[2].into() }).collect();
        // Measured on the Cornell box: slow_build (spatial pre-splits) and 1-2
        // triangles per leaf were no faster than this.
        let bvh = build_cwbvh_from_tris(&obvhs_tris, BvhBuildParams::medium_build(), &mut Duration::default());
        let mut isect = Vec::with_capacity(bvh.primitive_indices.len());
        let mut shade = Vec::with_capacity(bvh.primitive_indices.len());
        let mut bounds = Aabb::INVALID;
        for &i in &bvh.primitive_indices {
            let t = kept[i as usize];
            isect.push(IsectTri::new(t.p[0], t.p[1], t.p[2]));
            let ng = (t.p[1] - t.p[0]).cross(t.p[2] - t.p[0]).normalize();
            let flat = t.n.iter().all(|n| *n == Vec3::ZERO)
                || t.n.iter().all(|n| n.normalize_or_zero().dot(ng).abs() > 1.0 - 1e-6);
            let frames = [Frame::from_normal(ng), Frame::from_normal(-ng)];
            shade.push(ShadeTri { ng, n: t.n, uv: t.uv, material: t.material, light: t.light, flat, frames });
            for p in t.p {
                bounds.extend(p.into());
            }
        }
        Some(TriangleBvh { bvh: Bvh8::from_cwbvh(&bvh, &isect), soup: TriSoup::new(&isect), shade, bounds })
    }

    #[inline(always)]
    fn closest(&self, origin: Vec3A, dir: Vec3A, tmax: f32) -> (f32, u32, f32, f32) {
        match &self.soup {
            Some(s) => s.closest(origin, dir, tmax),
            None => self.bvh.closest(origin, dir, tmax),
        }
    }

    /// `(closest(o, d, inf), occluded(o, ds, tmax_s))`, in one pass for a soup.
    #[inline(always)]
    fn closest_and_occluded(&self, o: Vec3A, d: Vec3A, ds: Vec3A, tmax_s: f32) -> ((f32, u32, f32, f32), bool) {
        match &self.soup {
            Some(s) => s.closest_and_occluded(o, d, ds, tmax_s),
            None => (self.bvh.closest(o, d, f32::INFINITY), self.bvh.occluded(o, ds, tmax_s)),
        }
    }

    #[inline(always)]
    fn occluded(&self, origin: Vec3A, dir: Vec3A, tmax: f32) -> bool {
        match &self.soup {
            Some(s) => s.occluded(origin, dir, tmax),
            None => self.bvh.occluded(origin, dir, tmax),
        }
    }
}

/// Slab test of a ray against a box: true when they overlap within (0, tmax).
#[inline(always)]
fn ray_hits_box(b: &Aabb, origin: Vec3A, inv_dir: Vec3A, tmax: f32) -> bool {
    let t0 = (b.min - origin) * inv_dir;
    let t1 = (b.max - origin) * inv_dir;
    let tnear = t0.min(t1).max_element().max(0.0);
    let tfar = t0.max(t1).min_element().min(tmax);
    tnear <= tfar
}

// ---------------------------------------------------------------------------
// The scene's acceleration structure
// ---------------------------------------------------------------------------

/// A moving instance: its object-space BVH and the transform at t = 0.
#[derive(Clone, Debug)]
struct MovingInstance {
    bvh: TriangleBvh,
    to_object: Affine3A,
    normal_to_world: Mat3,
    translation: Vec3A,
    /// World bounds swept over t in [0, 1].
    swept: Aabb,
}

/// The acceleration structure of a whole scene.
#[derive(Clone, Debug)]
pub struct SceneAccel {
    static_group: Option<TriangleBvh>,
    moving: Vec<MovingInstance>,
    bounds: Aabb,
}

/// Assigns a light index to every emissive triangle. Called once per
/// triangle of each instance in scene order; returns [`NO_LIGHT`] for
/// triangles that next-event estimation does not sample.
pub type LightIndexer<'a> = dyn FnMut(usize, usize, &BuildTri, bool) -> u32 + 'a;

impl SceneAccel {
    /// Builds the BVHs. `light_index(instance, triangle, world_tri, moving)`
    /// returns the light index to store with each triangle.
    pub fn build(scene: &Scene, light_index: &mut LightIndexer<'_>) -> Result<SceneAccel> {
        let mut static_tris = Vec::new();
        let mut moving = Vec::new();
        for (ii, inst) in scene.instances.iter().enumerate() {
            let mesh = scene.meshes.get(inst.mesh).ok_or_else(|| {
                RenderError::InvalidScene(format!(
                    "instance {ii} refers to mesh {} but the scene has {} meshes",
                    inst.mesh,
                    scene.meshes.len()
                ))
            })?;
            if !inst.transform.is_finite() {
                return Err(RenderError::InvalidScene(format!("instance {ii}: transform is not finite")));
            }
            if inst.transform.matrix3.determinant() == 0.0 {
                return Err(RenderError::InvalidScene(format!("instance {ii}: transform is singular")));
            }
            let motion = inst.motion.filter(|m| m.translation != Vec3::ZERO);
            if let Some(m) = motion {
                if !m.translation.is_finite() {
                    return Err(RenderError::InvalidScene(format!("instance {ii}: motion is not finite")));
                }
            }
            if let Some(mat) = inst.material_override {
                if mat as usize >= scene.materials.len() {
                    return Err(RenderError::InvalidScene(format!(
                        "instance {ii}: material override {mat} out of range ({} materials)",
                        scene.materials.len()
                    )));
                }
            }
            let object_tris = mesh_triangles(mesh, inst.material_override, scene.materials.len())?;
            let xf = inst.transform;
            let nxf = Mat3::from(xf.matrix3).inverse().transpose();
            match motion {
                None => {
                    for (ti, t) in object_tris.iter().enumerate() {
                        let mut w = *t;
                        w.p = t.p.map(|p| xf.transform_point3(p));
                        w.n = t.n.map(|n| (nxf * n).normalize_or_zero());
                        w.light = light_index(ii, ti, &w, false);
                        static_tris.push(w);
                    }
                }
                Some(m) => {
                    let mut tris = object_tris;
                    for (ti, t) in tris.iter_mut().enumerate() {
                        let mut w = *t;
                        w.p = t.p.map(|p| xf.transform_point3(p));
                        t.light = light_index(ii, ti, &w, true);
                    }
                    if let Some(bvh) = TriangleBvh::build(&tris) {
                        let mut swept = Aabb::INVALID;
                        for c in 0..8 {
                            let corner = Vec3A::select(
                                glam::BVec3A::new(c & 1 != 0, c & 2 != 0, c & 4 != 0),
                                bvh.bounds.max,
                                bvh.bounds.min,
                            );
                            let wp = xf.transform_point3a(corner);
                            swept.extend(wp);
                            swept.extend(wp + Vec3A::from(m.translation));
                        }
                        moving.push(MovingInstance {
                            bvh,
                            to_object: xf.inverse(),
                            normal_to_world: nxf,
                            translation: m.translation.into(),
                            swept,
                        });
                    }
                }
            }
        }
        let static_group = TriangleBvh::build(&static_tris);
        let mut bounds = static_group.as_ref().map_or(Aabb::INVALID, |g| g.bounds);
        for m in &moving {
            bounds = bounds.union(&m.swept);
        }
        Ok(SceneAccel { static_group, moving, bounds })
    }

    /// True when some instance moves (rays need a time).
    pub fn has_motion(&self) -> bool {
        !self.moving.is_empty()
    }

    /// True when there is nothing to hit.
    pub fn is_empty(&self) -> bool {
        self.static_group.is_none() && self.moving.is_empty()
    }

    /// World bounds of all geometry over the shutter (min > max when empty).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.bounds.min.into(), self.bounds.max.into())
    }

    /// Number of triangles in the BVHs.
    pub fn triangle_count(&self) -> usize {
        self.static_group.as_ref().map_or(0, |g| g.shade.len())
            + self.moving.iter().map(|m| m.bvh.shade.len()).sum::<usize>()
    }

    /// The closest hit along `origin + t dir`, t in (0, tmax), at shutter
    /// time `time`. With `MOTION = false` moving instances are ignored (the
    /// renderer only does that for scenes that have none).
    #[inline(always)]
    pub fn intersect<const MOTION: bool>(&self, origin: Vec3, dir: Vec3, tmax: f32, time: f32) -> Option<Hit> {
        self.intersect_with::<MOTION>(origin, dir, tmax, time, |g, o, d, tmax| g.closest(o, d, tmax))
    }

    /// The origin terms of the static group's triangles for rays from
    /// `origin` (a pinhole camera's), when it is a small group tested by
    /// brute force; `None` otherwise. [`SceneAccel::tile_terms`] narrows
    /// them to one tile of the film.
    pub(crate) fn origin_terms(&self, origin: Vec3) -> Option<SoupOrigin> {
        Some(self.static_group.as_ref()?.soup.as_ref()?.origin_terms(origin.into()))
    }

    /// The static triangles that rays from the origin of `terms` with unit
    /// directions in the cone spanned by `corners` can hit (all others
    /// provably cannot), for [`SceneAccel::intersect_from_tile`].
    pub(crate) fn tile_terms(&self, terms: &SoupOrigin, corners: &[[f64; 3]; 4]) -> Option<TileOrigin> {
        Some(terms.tile(self.static_group.as_ref()?.soup.as_ref()?, corners))
    }

    /// `self.intersect(origin, dir, inf, time)`, bit for bit, for a ray from
    /// the origin of the terms `tile` was made from (a pinhole camera's)
    /// with a unit direction in its cone (see [`SceneAccel::tile_terms`]):
    /// only the tile's triangles are tested, with their origin terms looked
    /// up instead of computed.
    #[inline(always)]
    pub(crate) fn intersect_from_tile<const MOTION: bool>(
        &self,
        tile: &TileOrigin,
        origin: Vec3,
        dir: Vec3,
        time: f32,
    ) -> Option<Hit> {
        debug_assert_eq!(tile.origin(), Vec3A::from(origin));
        self.intersect_with::<MOTION>(origin, dir, f32::INFINITY, time, |g, o, d, tmax| match &g.soup {
            Some(s) => s.closest_from_tile(tile, o, d),
            None => g.closest(o, d, tmax),
        })
    }

    /// [`SceneAccel::intersect`] with the static group's closest hit from `static_closest`.
    #[inline(always)]
    fn intersect_with<const MOTION: bool>(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        time: f32,
        static_closest: impl FnOnce(&TriangleBvh, Vec3A, Vec3A, f32) -> (f32, u32, f32, f32),
    ) -> Option<Hit> {
        let (o, d) = (Vec3A::from(origin), Vec3A::from(dir));
        let mut best = Hit { t: tmax, group: u32::MAX, prim: 0, u: 0.0, v: 0.0 };
        if let Some(g) = &self.static_group {
            let (t, prim, u, v) = static_closest(g, o, d, tmax);
            if prim != u32::MAX {
                best = Hit { t, group: 0, prim, u, v };
            }
        }
        if MOTION && !self.moving.is_empty() {
            let inv = d.recip();
            for (i, m) in self.moving.iter().enumerate() {
                if !ray_hits_box(&m.swept, o, inv, best.t) {
                    continue;
                }
                let (lo, ld) = m.to_local(o, d, time);
                let (t, prim, u, v) = m.bvh.closest(lo, ld, best.t);
                if prim != u32::MAX {
                    best = Hit { t, group: 1 + i as u32, prim, u, v };
                }
            }
        }
        (best.group != u32::MAX).then_some(best)
    }

    /// `(self.intersect(origin, dir, inf, time), self.occluded(origin,
    /// shadow_dir, shadow_tmax, time))`, bit for bit, for two rays from one
    /// origin: a small static group tests both in one pass over its
    /// triangles, sharing the origin's terms.
    #[inline(always)]
    pub fn intersect_and_occluded<const MOTION: bool>(
        &self,
        origin: Vec3,
        dir: Vec3,
        shadow_dir: Vec3,
        shadow_tmax: f32,
        time: f32,
    ) -> (Option<Hit>, bool) {
        match &self.static_group {
            Some(g) if !MOTION || self.moving.is_empty() => {
                let ((t, prim, u, v), blocked) =
                    g.closest_and_occluded(Vec3A::from(origin), Vec3A::from(dir), Vec3A::from(shadow_dir), shadow_tmax);
                ((prim != u32::MAX).then_some(Hit { t, group: 0, prim, u, v }), blocked)
            }
            _ => (
                self.intersect::<MOTION>(origin, dir, f32::INFINITY, time),
                self.occluded::<MOTION>(origin, shadow_dir, shadow_tmax, time),
            ),
        }
    }

    /// True when something blocks `origin + t dir` for t in (0, tmax).
    #[inline(always)]
    pub fn occluded<const MOTION: bool>(&self, origin: Vec3, dir: Vec3, tmax: f32, time: f32) -> bool {
        let (o, d) = (Vec3A::from(origin), Vec3A::from(dir));
        if let Some(g) = &self.static_group {
            if g.occluded(o, d, tmax) {
                return true;
            }
        }
        if MOTION && !self.moving.is_empty() {
            let inv = d.recip();
            for m in &self.moving {
                if !ray_hits_box(&m.swept, o, inv, tmax) {
                    continue;
                }
                let (lo, ld) = m.to_local(o, d, time);
                if m.bvh.occluded(lo, ld, tmax) {
                    return true;
                }
            }
        }
        false
    }

    /// The shading frame of a hit on a flat static triangle, around `ng`
    /// (`back = false`) or `-ng` (`back = true`): exactly
    /// `Frame::from_normal(±ns)` of [`SceneAccel::surface`]'s `ns`, looked up
    /// instead of computed. `None` for other hits.
    #[inline(always)]
    pub fn flat_frame(&self, hit: &Hit, back: bool) -> Option<Frame> {
        if hit.group != 0 {
            return None;
        }
        let shade = &self.static_group.as_ref()?.shade[hit.prim as usize];
        shade.flat.then(|| shade.frames[back as usize])
    }

    /// World-space shading inputs at a hit of the ray `origin + t dir` at `time`.
    #[inline(always)]
    pub fn surface(&self, hit: &Hit, origin: Vec3, dir: Vec3, time: f32) -> SurfacePoint {
        let p = origin + dir * hit.t;
        let (shade, xf) = if hit.group == 0 {
            (&self.static_group.as_ref().expect("hit in the static group").shade[hit.prim as usize], None)
        } else {
            let m = &self.moving[hit.group as usize - 1];
            (&m.bvh.shade[hit.prim as usize], Some((m, time)))
        };
        let w = 1.0 - hit.u - hit.v;
        let mut ng = shade.ng;
        if let Some((m, _)) = xf {
            ng = (m.normal_to_world * ng).normalize_or_zero();
        }
        let uv = shade.uv[0] * w + shade.uv[1] * hit.u + shade.uv[2] * hit.v;
        if shade.flat {
            return SurfacePoint { p, ng, ns: ng, uv, material: shade.material, light: shade.light };
        }
        let mut ns = shade.n[0] * w + shade.n[1] * hit.u + shade.n[2] * hit.v;
        if let Some((m, _)) = xf {
            ns = m.normal_to_world * ns;
        }
        let ns = ns.normalize_or_zero();
        let ns = if ns == Vec3::ZERO || !ns.is_finite() {
            ng
        } else if ns.dot(ng) < 0.0 {
            -ns
        } else {
            ns
        };
        SurfacePoint { p, ng, ns, uv, material: shade.material, light: shade.light }
    }
}

impl MovingInstance {
    #[inline(always)]
    fn to_local(&self, o: Vec3A, d: Vec3A, time: f32) -> (Vec3A, Vec3A) {
        let o_t = o - self.translation * time;
        (self.to_object.transform_point3a(o_t), self.to_object.transform_vector3a(d))
    }
}

/// The object-space triangles of a mesh, checked: indices in range, finite
/// positions, normals and uvs of the right length, materials in range.
fn mesh_triangles(
    mesh: &crate::mesh::TriangleMesh,
    material_override: Option<MaterialId>,
    material_count: usize,
) -> Result<Vec<BuildTri>> {
    let bad = |message: String| RenderError::InvalidMesh { mesh: mesh.name.clone(), message };
    let nv = mesh.positions.len();
    if !mesh.normals.is_empty() && mesh.normals.len() != nv {
        return Err(bad(format!("{} normals for {nv} positions", mesh.normals.len())));
    }
    if !mesh.uvs.is_empty() && mesh.uvs.len() != nv {
        return Err(bad(format!("{} uvs for {nv} positions", mesh.uvs.len())));
    }
    if mesh.material_ids.len() != mesh.indices.len() {
        return Err(bad(format!("{} material ids for {} triangles", mesh.material_ids.len(), mesh.indices.len())));
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(bad(format!("vertex {i} has a non-finite position {}", mesh.positions[i])));
    }
    let mut out = Vec::with_capacity(mesh.indices.len());
    for (ti, idx) in mesh.indices.iter().enumerate() {
        if let Some(&bad_index) = idx.iter().find(|&&i| i as usize >= nv) {
            return Err(bad(format!("triangle {ti} uses vertex {bad_index} but there are {nv} vertices")));
        }
        let material = material_override.unwrap_or(mesh.material_ids[ti]);
        if material as usize >= material_count {
            return Err(bad(format!("triangle {ti} uses material {material} but there are {material_count}")));
        }
        let i = idx.map(|i| i as usize);
        let n = if mesh.normals.is_empty() {
            [Vec3::ZERO; 3]
        } else {
            i.map(|k| {
                let n = mesh.normals[k];
                if n.is_finite() {
                    n
                } else {
                    Vec3::ZERO
                }
            })
        };
        let uv = if mesh.uvs.is_empty() {
            [Vec2::ZERO; 3]
        } else {
            i.map(|k| {
                let t = mesh.uvs[k];
                if t.is_finite() {
                    t
                } else {
                    Vec2::ZERO
                }
            })
        };
        out.push(BuildTri { p: i.map(|k| mesh.positions[k]), n, uv, material, light: NO_LIGHT });
    }
    Ok(out)
}

/// The distance [`offset_origin`] moves a ray origin at `p`.
#[inline(always)]
pub fn origin_offset(p: Vec3) -> f32 {
    2.0e-5 * (1.0 + p.abs().max_element())
}

/// Moves a ray origin off a surface at `p` with unit geometric normal `ng`
/// to the side of `dir`, by an amount that grows with the coordinates'
/// magnitude (f32 rounding error in the hit point grows the same way).
#[inline(always)]
pub fn offset_origin(p: Vec3, ng: Vec3, dir: Vec3) -> Vec3 {
    let eps = origin_offset(p);
    if ng.dot(dir) >= 0.0 {
        p + ng * eps
    } else {
        p - ng * eps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::materials::{Albedo, Bsdf, Material};
    use crate::mesh::TriangleMesh;
    use crate::scene::{Instance, Motion};

    fn quad_scene(motion: Option<Motion>) -> Scene {
        let mut scene = Scene::default();
        scene.add_material(Material {
            name: "m".into(),
            bsdf: Bsdf::Diffuse { albedo: Albedo::Constant(Vec3::ONE) },
            emission: Vec3::ZERO,
        });
        let mesh = scene.add_mesh(TriangleMesh {
            name: "quad".into(),
            positions: vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(-1.0, 1.0, 0.0),
            ],
            normals: vec![],
            uvs: vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)],
            indices: vec![[0, 1, 2], [0, 2, 3]],
            material_ids: vec![0, 0],
        });
        let mut inst = Instance::new(mesh, Affine3A::from_translation(Vec3::new(0.0, 0.0, -2.0)));
        inst.motion = motion;
        scene.add_instance(inst);
        scene
    }

    fn build(scene: &Scene) -> SceneAccel {
        SceneAccel::build(scene, &mut |_, _, _, _| NO_LIGHT).unwrap()
    }

    #[test]
    fn barycentrics_reconstruct_the_hit_point() {
        let t = IsectTri::new(Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 3.0, 0.0));
        let o = Vec3A::new(0.5, 0.7, 1.0);
        let d = Vec3A::new(0.1, 0.2, -1.0).normalize();
        let (th, u, v) = t.intersect(o, d, f32::INFINITY).unwrap();
        let p = o + d * th;
        let q =
            Vec3A::new(0.0, 0.0, 0.0) * (1.0 - u - v) + Vec3A::new(2.0, 0.0, 0.0) * u + Vec3A::new(0.0, 3.0, 0.0) * v;
        assert!((p - q).length() < 1e-5, "{p} vs {q}");
    }

    #[test]
    fn static_quad_hit_and_miss() {
        let acc = build(&quad_scene(None));
        let h = acc.intersect::<false>(Vec3::new(0.3, 0.2, 0.0), Vec3::NEG_Z, f32::INFINITY, 0.0).unwrap();
        assert!((h.t - 2.0).abs() < 1e-5);
        let s = acc.surface(&h, Vec3::new(0.3, 0.2, 0.0), Vec3::NEG_Z, 0.0);
        assert!((s.ng - Vec3::Z).length() < 1e-6 && (s.ns - Vec3::Z).length() < 1e-6);
        assert!((s.uv - Vec2::new(0.65, 0.6)).length() < 1e-5, "{}", s.uv);
        assert!(acc.intersect::<false>(Vec3::new(1.3, 0.2, 0.0), Vec3::NEG_Z, f32::INFINITY, 0.0).is_none());
        assert!(acc.intersect::<false>(Vec3::new(0.3, 0.2, 0.0), Vec3::NEG_Z, 1.5, 0.0).is_none());
        assert!(acc.occluded::<false>(Vec3::new(0.3, 0.2, 0.0), Vec3::NEG_Z, 2.5, 0.0));
        assert!(!acc.occluded::<false>(Vec3::new(0.3, 0.2, 0.0), Vec3::NEG_Z, 1.9, 0.0));
        assert!(!acc.occluded::<false>(Vec3::new(0.3, 0.2, 0.0), Vec3::Z, 10.0, 0.0));
    }

    #[test]
    fn a_single_triangle_is_found() {
        let mut s = quad_scene(None);
        s.meshes[0].indices.truncate(1);
        s.meshes[0].material_ids.truncate(1);
        let acc = build(&s);
        assert_eq!(acc.triangle_count(), 1);
        assert!(acc.intersect::<false>(Vec3::new(0.5, -0.5, 0.0), Vec3::NEG_Z, f32::INFINITY, 0.0).is_some());
        assert!(acc.intersect::<false>(Vec3::new(-0.5, 0.5, 0.0), Vec3::NEG_Z, f32::INFINITY, 0.0).is_none());
        assert!(acc.occluded::<false>(Vec3::new(0.5, -0.5, 0.0), Vec3::NEG_Z, 5.0, 0.0));
    }

    #[test]
    fn moving_quad_is_where_its_time_puts_it() {
        let acc = build(&quad_scene(Some(Motion { translation: Vec3::new(4.0, 0.0, 0.0) })));
        assert!(acc.has_motion());
        let o = Vec3::new(3.0, 0.0, 0.0);
        assert!(acc.intersect::<true>(o, Vec3::NEG_Z, f32::INFINITY, 0.0).is_none());
        let h = acc.intersect::<true>(o, Vec3::NEG_Z, f32::INFINITY, 0.75).unwrap();
        assert!((h.t - 2.0).abs() < 1e-5);
        let s = acc.surface(&h, o, Vec3::NEG_Z, 0.75);
        assert!((s.p - Vec3::new(3.0, 0.0, -2.0)).length() < 1e-5);
        assert!((s.ng - Vec3::Z).length() < 1e-5);
        assert!(acc.occluded::<true>(o, Vec3::NEG_Z, 3.0, 1.0));
        assert!(!acc.occluded::<true>(o, Vec3::NEG_Z, 3.0, 0.0));
    }

    #[test]
    fn bad_meshes_are_errors_and_degenerate_triangles_vanish() {
        let mut s = quad_scene(None);
        s.meshes[0].positions[1] = Vec3::NAN;
        assert!(matches!(try_build(&s), Err(RenderError::InvalidMesh { .. })));
        let mut s = quad_scene(None);
        s.meshes[0].indices[0] = [0, 1, 9];
        assert!(try_build(&s).is_err());
        let mut s = quad_scene(None);
        s.meshes[0].material_ids[0] = 3;
        assert!(try_build(&s).is_err());
        let mut s = quad_scene(None);
        s.instances[0].mesh = 5;
        assert!(try_build(&s).is_err());
        let mut s = quad_scene(None);
        s.meshes[0].indices = vec![[0, 1, 1], [0, 0, 0]];
        let acc = build(&s);
        assert!(acc.is_empty());
        assert!(acc.intersect::<true>(Vec3::ZERO, Vec3::NEG_Z, f32::INFINITY, 0.0).is_none());
    }

    fn try_build(scene: &Scene) -> Result<SceneAccel> {
        SceneAccel::build(scene, &mut |_, _, _, _| NO_LIGHT)
    }

    #[test]
    fn many_triangles_agree_with_brute_force() {
        // A deterministic soup of triangles: the BVH's closest hit equals a linear scan.
        let mut rng = crate::sampler::SampleStream::new(3, 0, 0);
        let mut r = || rng.next_f32() * 2.0 - 1.0;
        let mut positions = Vec::new();
        let mut indices = Vec::new();
        for i in 0..300u32 {
            let c = Vec3::new(r(), r(), r()) * 3.0;
            for _ in 0..3 {
                positions.push(c + Vec3::new(r(), r(), r()) * 0.3);
            }
            indices.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let mut scene = quad_scene(None);
        scene.meshes[0] = TriangleMesh {
            name: "soup".into(),
            material_ids: vec![0; indices.len()],
            positions: positions.clone(),
            normals: vec![],
            uvs: vec![],
            indices: indices.clone(),
        };
        scene.instances[0].transform = Affine3A::IDENTITY;
        let acc = build(&scene);
        let tris: Vec<IsectTri> = indices
            .iter()
            .map(|i| IsectTri::new(positions[i[0] as usize], positions[i[1] as usize], positions[i[2] as usize]))
            .collect();
        let mut hits = 0;
        for _ in 0..2000 {
            let o = Vec3::new(r(), r(), r()) * 4.0;
            let d = Vec3::new(r(), r(), r()).normalize_or(Vec3::X);
            let brute = tris
                .iter()
                .map(|t| t.intersect(o.into(), d.into(), f32::INFINITY).map_or(f32::INFINITY, |h| h.0))
                .fold(f32::INFINITY, f32::min);
            let got = acc.intersect::<false>(o, d, f32::INFINITY, 0.0).map_or(f32::INFINITY, |h| h.t);
            assert_eq!(brute.is_finite(), got.is_finite());
            if brute.is_finite() {
                hits += 1;
                assert!((brute - got).abs() < 1e-4, "{brute} vs {got}");
            }
            assert_eq!(acc.occluded::<false>(o, d, f32::INFINITY, 0.0), brute.is_finite());
        }
        assert!(hits > 100);
    }
}
