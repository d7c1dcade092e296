//! The unidirectional path tracer: one function that turns (pixel, sample
//! index) into a radiance sample and its auxiliary features.
//!
//! Next-event estimation and BSDF sampling are combined with multiple
//! importance sampling (power heuristic); delta lobes skip light sampling and
//! count emission found by their sampled direction with weight 1. Opaque
//! BSDFs are two-sided (the frame is flipped to the side of `wo`), emission
//! is one-sided (front face only), dielectrics keep the authored frame.
//!
//! Depth convention (Mitsuba's `max_depth`): a path of `max_depth` segments
//! at most; 1 = emission seen directly, 2 = direct lighting, and so on.
//! Russian roulette starts after `rr_depth` segments.
//!
//! The kernel is monomorphised over the features in [`crate::features`]:
//! with `MOTION = false` no time is sampled and moving instances are never
//! visited, with `DOF = false` no lens sample is drawn, with `TEXTURES =
//! false` every material's BSDF is the one precomputed at preparation.

use glam::{BVec3A, Vec2, Vec3, Vec3A};

use crate::accel::{offset_origin, origin_offset, Hit, NO_LIGHT};
use crate::buffers::AuxSample;
use crate::bvh8::{SoupOrigin, TileOrigin};
use crate::camera::PreparedCamera;
use crate::materials::SurfaceBsdf;
use crate::render::{LightStrategy, PreparedScene};
use crate::sampler::SampleStream;

/// An orthonormal frame around a unit normal `n` (Duff et al. 2017).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    t: Vec3,
    b: Vec3,
    n: Vec3,
}

impl Frame {
    /// A frame whose z axis is the unit vector `n`.
    #[inline(always)]
    pub fn from_normal(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        Frame {
            t: Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
            b: Vec3::new(b, sign + n.y * n.y * a, -n.y),
            n,
        }
    }

    /// World to local coordinates.
    #[inline(always)]
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.t), v.dot(self.b), v.dot(self.n))
    }

    /// Local to world coordinates.
    #[inline(always)]
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.t * v.x + self.b * v.y + self.n * v.z
    }
}

/// Power heuristic with exponent 2 for the strategy with pdf `a` against `b`.
#[inline(always)]
pub fn power_heuristic(a: f32, b: f32) -> f32 {
    if a.is_infinite() {
        return 1.0;
    }
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

/// Weight of emission found by a BSDF-sampled ray (the environment, or an
/// emitter): 1 after a delta bounce or for an emitter light sampling cannot
/// pick; otherwise 0 when the strategy ignores BSDF hits, 1 when it has no
/// light sampling, and the power heuristic against `light_pdf()` for MIS.
#[inline(always)]
fn bsdf_hit_weight(
    prev_delta: bool,
    light_sampleable: bool,
    use_nee: bool,
    use_bsdf_hits: bool,
    prev_pdf: f32,
    light_pdf: impl FnOnce() -> f32,
) -> f32 {
    if prev_delta || !light_sampleable {
        1.0
    } else if !use_bsdf_hits {
        0.0
    } else if !use_nee {
        1.0
    } else {
        power_heuristic(prev_pdf, light_pdf())
    }
}

/// A next-event-estimation shadow ray waiting to be traced, and what it
/// adds once its visibility is known.
struct ShadowRay {
    origin: Vec3,
    dir: Vec3,
    tmax: f32,
    /// The light's contribution if unoccluded (zero unless `contributes`).
    contribution: Vec3,
    contributes: bool,
    /// Whether the result is the first hit's visibility feature.
    sets_visibility: bool,
}

impl ShadowRay {
    #[inline(always)]
    fn resolve(&self, visible: bool, l: &mut Vec3, aux: &mut AuxSample) {
        if self.sets_visibility {
            aux.visibility = if visible { 1.0 } else { 0.0 };
        }
        if self.contributes {
            // Added whether or not the light is visible, with a select rather
            // than a branch on the shadow ray (whose misprediction discarded
            // the next bounce's work). Adding +0 leaves `l` bit for bit: it
            // starts at +0 and only ever sums terms >= +0, so it is never -0.
            // (A SIMD select: glam's scalar one compiles to a branch.)
            *l += Vec3::from(Vec3A::select(BVec3A::splat(visible), self.contribution.into(), Vec3A::ZERO));
        }
    }
}

/// One sample's result.
#[derive(Clone, Copy, Debug, Default)]
pub struct PathSample {
    /// Radiance (may be non-finite; the caller counts and drops those).
    pub color: Vec3,
    /// Auxiliary features at the first hit.
    pub aux: AuxSample,
    /// Rays traced (camera, bounce and shadow rays).
    pub rays: u32,
}

/// Everything the kernel needs, fixed for one render.
pub(crate) struct PathTracer<'a> {
    pub scene: &'a PreparedScene,
    pub camera: PreparedCamera,
    /// [`SampleStream::seed_key`] of the render's seed.
    pub seed_key: u64,
    pub width: u32,
    pub max_depth: u32,
    pub rr_depth: u32,
    pub strategy: LightStrategy,
    /// The static triangles' origin terms for pinhole camera rays (see
    /// [`crate::accel::SceneAccel::origin_terms`]).
    pub camera_terms: Option<SoupOrigin>,
}

impl PathTracer<'_> {
    /// The triangles pinhole camera rays through pixels `x0..x1` × `y0..y1`
    /// can hit (from [`PathTracer::camera_terms`]), for [`PathTracer::sample`].
    pub(crate) fn camera_tile(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<TileOrigin> {
        let terms = self.camera_terms.as_ref()?;
        self.scene.accel.tile_terms(terms, &self.camera.tile_corners(x0, y0, x1, y1))
    }

    /// Sample `k` of pixel (`px`, `py`): its radiance and features.
    /// `camera_tile` is [`PathTracer::camera_tile`] of a tile holding the
    /// pixel (or `None`: every camera ray is tested against the whole scene).
    #[inline(always)]
    pub(crate) fn sample<const MOTION: bool, const DOF: bool, const TEXTURES: bool>(
        &self,
        px: u32,
        py: u32,
        k: u32,
        camera_tile: Option<&TileOrigin>,
    ) -> PathSample {
        let scene = self.scene;
        let accel = &scene.accel;
        let lights = &scene.lights;
        let mut rng = SampleStream::from_seed_key(self.seed_key, py * self.width + px, k);
        let u_film = rng.next_2d();
        let (mut o, mut d) = if DOF {
            let u_lens = rng.next_2d();
            self.camera.thin_lens_ray(px, py, u_film, u_lens)
        } else {
            self.camera.pinhole_ray(px, py, u_film)
        };
        let time = if MOTION { self.camera.time(rng.next_f32()) } else { 0.0 };

        let mut out = PathSample::default();
        if self.max_depth == 0 {
            return out;
        }
        let mut beta = Vec3::ONE;
        let mut l = Vec3::ZERO;
        let mut prev_delta = true;
        let mut prev_pdf = 0.0f32;
        let mut prev_p = o;
        let mut depth = 1u32;
        let use_nee = self.strategy != LightStrategy::BsdfOnly;
        let use_bsdf_hits = self.strategy != LightStrategy::LightOnly;

        // The closest hit of (o, d) when it was found together with a shadow ray.
        let mut next_hit: Option<Option<Hit>> = None;
        loop {
            out.rays += 1;
            let hit = match (next_hit.take(), camera_tile) {
                (Some(h), _) => h,
                // A pinhole camera ray: every one leaves from the same point,
                // through the tile.
                (None, Some(tile)) if !DOF && depth == 1 => accel.intersect_from_tile::<MOTION>(tile, o, d, time),
                (None, _) => accel.intersect::<MOTION>(o, d, f32::INFINITY, time),
            };
            let Some(hit) = hit else {
                if let Some(env) = &scene.environment {
                    let le = env.eval(d);
                    let w = bsdf_hit_weight(prev_delta, true, use_nee, use_bsdf_hits, prev_pdf, || {
                        lights.environment_pdf(d)
                    });
                    l += beta * le * w;
                    if depth == 1 {
                        out.aux.albedo = le.clamp(Vec3::ZERO, Vec3::ONE);
                    }
                }
                if depth == 1 {
                    out.aux.visibility = 1.0;
                }
                break;
            };
            let sp = accel.surface(&hit, o, d, time);
            let mat = &scene.materials[sp.material as usize];
            let wo_world = -d;
            let front = sp.ng.dot(wo_world) > 0.0;

            if mat.emissive && front {
                let w = bsdf_hit_weight(prev_delta, sp.light != NO_LIGHT, use_nee, use_bsdf_hits, prev_pdf, || {
                    lights.triangle_pdf(sp.light, prev_p, sp.p, d)
                });
                l += beta * mat.emission * w;
            }

            let bsdf: SurfaceBsdf = if TEXTURES {
                match mat.constant {
                    Some(b) => b,
                    None => mat.bsdf.at(sp.uv, &scene.textures),
                }
            } else {
                // Without textures every material was precomputed.
                mat.constant.unwrap_or_else(|| mat.bsdf.at(Vec2::ZERO, &scene.textures))
            };
            if depth == 1 {
                out.aux.albedo = bsdf.albedo();
                out.aux.normal = if sp.ns.dot(wo_world) >= 0.0 { sp.ns } else { -sp.ns };
                out.aux.depth = hit.t;
                if mat.emissive && front {
                    out.aux.visibility = 1.0;
                    out.aux.emission = mat.emission;
                }
            }
            // The last vertex needs no frame: only its emission counted.
            if depth >= self.max_depth {
                break;
            }
            let back = !(front || bsdf.is_transmissive());
            let (ns, ng) = if !back { (sp.ns, sp.ng) } else { (-sp.ns, -sp.ng) };
            let frame = match accel.flat_frame(&hit, back) {
                Some(f) => f,
                None => Frame::from_normal(ns),
            };
            let wo = frame.to_local(wo_world);
            let delta = bsdf.is_delta();

            // Next-event estimation (and the first hit's visibility feature).
            // The shadow ray is traced after BSDF sampling, together with the
            // next bounce's ray when they leave from the same point (one pass
            // over a small group's triangles for both); its contribution is
            // still added before anything the next vertex adds.
            let mut shadow: Option<ShadowRay> = None;
            if !delta && !lights.is_empty() {
                let u_select = rng.next_f32();
                let u_light = rng.next_2d();
                if let Some(ls) = lights.sample(sp.p, u_select, u_light) {
                    let wi = frame.to_local(ls.wi);
                    let f = if use_nee { bsdf.eval(wo, wi) } else { Vec3::ZERO };
                    let contributes = f != Vec3::ZERO;
                    if contributes || depth == 1 {
                        let origin = offset_origin(sp.p, ng, ls.wi);
                        let tmax = if ls.dist.is_finite() {
                            (ls.dist - origin_offset(sp.p)) * (1.0 - 2e-4)
                        } else {
                            f32::INFINITY
                        };
                        out.rays += 1;
                        let contribution = if contributes {
                            let w = if self.strategy == LightStrategy::Mis {
                                power_heuristic(ls.pdf, bsdf.pdf(wo, wi))
                            } else {
                                1.0
                            };
                            beta * f * ls.radiance * (w / ls.pdf)
                        } else {
                            Vec3::ZERO
                        };
                        shadow = Some(ShadowRay {
                            origin,
                            dir: ls.wi,
                            tmax,
                            contribution,
                            contributes,
                            sets_visibility: depth == 1 && !(mat.emissive && front),
                        });
                    }
                }
            }
            // Traces a pending shadow ray alone and adds what it found.
            macro_rules! finish_shadow {
                () => {
                    if let Some(s) = &shadow {
                        let visible = !accel.occluded::<MOTION>(s.origin, s.dir, s.tmax, time);
                        s.resolve(visible, &mut l, &mut out.aux);
                    }
                };
            }

            // BSDF sampling.
            let u_bsdf = rng.next_2d();
            let u_lobe = rng.next_f32();
            let Some(bs) = bsdf.sample(wo, u_bsdf, u_lobe) else {
                finish_shadow!();
                break;
            };
            // NaN-safe: a NaN pdf ends the path too.
            if bs.pdf.is_nan() || bs.pdf <= 0.0 {
                finish_shadow!();
                break;
            }
            beta *= bs.weight;
            if beta == Vec3::ZERO || !beta.is_finite() {
                finish_shadow!();
                if !beta.is_finite() {
                    l = Vec3::NAN;
                }
                break;
            }
            // Unit in an orthonormal frame (to rounding): no renormalisation.
            let wi_world = frame.to_world(bs.wi);
            prev_delta = bs.delta;
            prev_pdf = bs.pdf;
            prev_p = sp.p;

            if depth >= self.rr_depth {
                let q = beta.max_element().min(1.0);
                if q < 1.0 {
                    if rng.next_f32() >= q {
                        finish_shadow!();
                        break;
                    }
                    beta /= q;
                }
            }
            o = offset_origin(sp.p, ng, wi_world);
            d = wi_world;
            depth += 1;
            if let Some(s) = &shadow {
                // Bitwise equal origins (the same side of the surface): the
                // fused query returns exactly the two separate results.
                if s.origin.to_array().map(f32::to_bits) == o.to_array().map(f32::to_bits) {
                    let (h, blocked) = accel.intersect_and_occluded::<MOTION>(o, d, s.dir, s.tmax, time);
                    next_hit = Some(h);
                    s.resolve(!blocked, &mut l, &mut out.aux);
                } else {
                    finish_shadow!();
                }
            }
        }
        out.color = l;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_orthonormal_and_round_trips() {
        for n in
            [Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(0.3, -0.5, 0.2).normalize(), Vec3::new(0.0, 0.0, -0.999).normalize()]
        {
            let f = Frame::from_normal(n);
            assert!((f.t.length() - 1.0).abs() < 1e-5 && (f.b.length() - 1.0).abs() < 1e-5);
            assert!(f.t.dot(f.b).abs() < 1e-5 && f.t.dot(n).abs() < 1e-5 && f.b.dot(n).abs() < 1e-5);
            let v = Vec3::new(0.2, 0.7, -0.4);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
            assert!((f.to_local(n) - Vec3::Z).length() < 1e-5);
        }
    }

    #[test]
    fn power_heuristic_limits() {
        assert_eq!(power_heuristic(f32::INFINITY, 3.0), 1.0);
        assert_eq!(power_heuristic(0.0, 0.0), 0.0);
        assert!((power_heuristic(1.0, 1.0) - 0.5).abs() < 1e-6);
        assert!((power_heuristic(2.0, 1.0) + power_heuristic(1.0, 2.0) - 1.0).abs() < 1e-6);
    }
}
