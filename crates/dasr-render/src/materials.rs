//! Materials: a BSDF plus emission, and the per-shading-point
//! [`SurfaceBsdf`] that the integrator evaluates, samples and asks for pdfs.
//!
//! BSDFs are evaluated and sampled in the local shading frame (z = shading
//! normal); directions `wo`, `wi` point away from the surface and are unit
//! length. Conventions, shared by every lobe:
//! - [`SurfaceBsdf::eval`] returns f(wo, wi) · |cos θi| (zero for delta lobes);
//! - [`SurfaceBsdf::sample`] returns `weight = f · |cos θi| / pdf`;
//! - [`SurfaceBsdf::pdf`] is the solid-angle density of `sample` over its
//!   non-delta part (the exact mixture over lobes), zero for delta lobes. A
//!   delta sample carries `delta = true` and, as its `pdf`, the discrete
//!   probability of the lobe chosen (1 for a mirror).
//!
//! Transport mode: we trace **radiance** from the camera, so refraction
//! scales by 1 / η'² where η' is the relative index of the crossing (η
//! entering, 1/η leaving), as pbrt-v4 does in radiance mode; `eval`, `pdf` and
//! `sample` agree on it. Diffuse, conductor and glossy surfaces are
//! two-sided: a `wo` below the surface mirrors the frame (the integrator
//! normally flips it first). A dielectric's frame z points outside, and
//! `wo.z < 0` means the ray is inside.
//!
//! Equivalents in Mitsuba 3 (for comparing converged images with an
//! independent renderer; GGX everywhere with `sample_visible = true` and
//! Smith's separable masking, as here):
//! - `Diffuse` = `diffuse`.
//! - `Conductor` = `roughconductor` (or `conductor` at alpha 0) with
//!   `material = "none"` and `specular_reflectance = f0` — identical for
//!   F0 = 1; otherwise Mitsuba lacks Schlick's brightening towards grazing.
//! - `Dielectric` = `dielectric` / `roughdielectric` with `int_ior = eta`,
//!   `ext_ior = 1`, `specular_transmittance = tint` (also applied per
//!   crossing, and the same 1/η'² radiance scaling).
//! - `Glossy` at alpha 0 = `plastic` with `nonlinear = true`,
//!   `int_ior = eta`; rough = `roughplastic` with `nonlinear = true`, up to
//!   the base's transmittance (smooth Fresnel here, tabulated rough
//!   transmittance there).

// Comparisons like `!(pdf > 0.0)` are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};

use crate::microfacet::Ggx;
use crate::textures::{Texture, TextureId};
use crate::warp::cosine_hemisphere_pdf;

mod lobes;

use lobes::{
    conductor_eval, conductor_pdf, conductor_sample, dielectric_eval, dielectric_pdf, dielectric_sample,
    diffuse_sample, mirror_sample, rough_dielectric, smooth_dielectric_sample, Plastic,
};

/// Index into [`crate::Scene::materials`].
pub type MaterialId = u32;

/// Where a material's reflectance comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Albedo {
    /// The same RGB everywhere.
    Constant(Vec3),
    /// Looked up in [`crate::Scene::textures`] at the hit's texture coordinates.
    Texture(TextureId),
}

/// The scattering part of a material.
#[derive(Clone, Debug, PartialEq)]
pub enum Bsdf {
    /// Lambertian diffuse reflection.
    Diffuse {
        /// Reflectance in [0, 1].
        albedo: Albedo,
    },
    /// A rough (GGX) metal; `albedo` is the Schlick F0 tint. Roughness 0 is a mirror.
    Conductor {
        /// Normal-incidence reflectance.
        albedo: Albedo,
        /// GGX alpha (perceptual roughness squared), 0 = perfect mirror.
        roughness: f32,
    },
    /// Glass: refraction and Fresnel reflection. Roughness 0 is smooth (delta).
    Dielectric {
        /// Index of refraction of the inside (outside is 1).
        ior: f32,
        /// GGX alpha, 0 = smooth.
        roughness: f32,
        /// Transmission tint, 1 = clear.
        tint: Vec3,
    },
    /// Glossy plastic: a diffuse base under a dielectric GGX coating.
    Glossy {
        /// Diffuse base reflectance.
        albedo: Albedo,
        /// GGX alpha of the coating.
        roughness: f32,
        /// Index of refraction of the coating.
        ior: f32,
    },
}

/// A surface's BSDF and emitted radiance. Emission is one-sided (front face).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name used in error messages and scene files.
    pub name: String,
    /// How the surface scatters light.
    pub bsdf: Bsdf,
    /// Emitted radiance (zero for non-emitters).
    pub emission: Vec3,
}

// ---------------------------------------------------------------------------
// Looking up textures: scene material -> SurfaceBsdf at a shading point
// ---------------------------------------------------------------------------

/// Colour returned for a texture id that does not exist in the scene, so a
/// broken reference is visible instead of a panic (loaders reject it earlier).
pub const MISSING_TEXTURE_COLOUR: Vec3 = Vec3::new(1.0, 0.0, 1.0);

impl Albedo {
    /// The reflectance at texture coordinates `uv`, clamped to [0, 1] with
    /// NaN mapped to 0 so a BSDF never creates energy.
    #[inline]
    pub fn eval(&self, uv: Vec2, textures: &[Texture]) -> Vec3 {
        let c = match self {
            Albedo::Constant(c) => *c,
            Albedo::Texture(id) => match textures.get(*id) {
                Some(t) => t.eval(uv),
                None => MISSING_TEXTURE_COLOUR,
            },
        };
        c.max(Vec3::ZERO).min(Vec3::ONE)
    }

    /// Whether the albedo needs a texture lookup (false for constants).
    pub fn is_textured(&self) -> bool {
        matches!(self, Albedo::Texture(_))
    }
}

/// A usable index of refraction: non-finite or non-positive values become 1
/// (an index-matched, invisible interface).
#[inline]
fn sane_eta(eta: f32) -> f32 {
    if eta > 0.0 && eta.is_finite() {
        eta
    } else {
        1.0
    }
}

/// Roughness as stored in a material -> alpha of a [`SurfaceBsdf`]: zero,
/// negative or NaN is smooth (0), anything else is clamped to [MIN_ALPHA, 1].
#[inline]
fn sane_alpha(roughness: f32) -> f32 {
    Ggx::new(roughness).map_or(0.0, |g| g.alpha)
}

impl Bsdf {
    /// The BSDF at one shading point with textures looked up at `uv`.
    #[inline]
    pub fn at(&self, uv: Vec2, textures: &[Texture]) -> SurfaceBsdf {
        match self {
            Bsdf::Diffuse { albedo } => SurfaceBsdf::Diffuse { albedo: albedo.eval(uv, textures) },
            Bsdf::Conductor { albedo, roughness } => {
                SurfaceBsdf::Conductor { f0: albedo.eval(uv, textures), alpha: sane_alpha(*roughness) }
            }
            Bsdf::Dielectric { ior, roughness, tint } => SurfaceBsdf::Dielectric {
                eta: sane_eta(*ior),
                alpha: sane_alpha(*roughness),
                tint: tint.max(Vec3::ZERO).min(Vec3::ONE),
            },
            Bsdf::Glossy { albedo, roughness, ior } => SurfaceBsdf::Glossy {
                albedo: albedo.eval(uv, textures),
                alpha: sane_alpha(*roughness),
                eta: sane_eta(*ior),
            },
        }
    }

    /// Whether evaluating this BSDF needs a texture lookup.
    pub fn is_textured(&self) -> bool {
        match self {
            Bsdf::Diffuse { albedo } | Bsdf::Conductor { albedo, .. } | Bsdf::Glossy { albedo, .. } => {
                albedo.is_textured()
            }
            Bsdf::Dielectric { .. } => false,
        }
    }

    /// Whether any lobe is specular or glossy (conductor, dielectric, glossy).
    pub fn is_glossy_or_specular(&self) -> bool {
        !matches!(self, Bsdf::Diffuse { .. })
    }

    /// Whether light can pass through the surface (dielectrics).
    pub fn is_transmissive(&self) -> bool {
        matches!(self, Bsdf::Dielectric { .. })
    }
}

// ---------------------------------------------------------------------------
// SurfaceBsdf: the BSDF at one shading point
// ---------------------------------------------------------------------------

/// Cosines this close to zero graze the horizon: no scattering there, so
/// nothing divides by a vanishing cosine.
const COS_EPS: f32 = 1e-7;

/// A relative index this close to 1 is index-matched: the interface is
/// treated as a smooth pass-through (the rough transmission half-vector
/// degenerates at η = 1).
const ETA_MATCHED: f32 = 1e-3;

/// The lowest probability of picking the specular lobe of a glossy surface,
/// so highlights are found by BSDF sampling even over bright bases.
const GLOSSY_MIN_SPECULAR_PROB: f32 = 0.25;

/// A BSDF at one shading point with textures already looked up.
///
/// Local frame: z = shading normal. For `Diffuse`, `Conductor` and `Glossy`
/// the integrator flips the frame so that `wo.z > 0` (they are two-sided and
/// mirror the frame themselves otherwise); for `Dielectric` the frame's z is
/// the normal on the *outside* of the object and `wo.z < 0` means the ray is
/// inside.
///
/// ```
/// use dasr_render::{Albedo, Bsdf, SurfaceBsdf};
/// use glam::{Vec2, Vec3};
///
/// // Look the material up at a shading point, then sample a bounce.
/// let plastic = Bsdf::Glossy { albedo: Albedo::Constant(Vec3::splat(0.8)), roughness: 0.2, ior: 1.5 };
/// let bsdf: SurfaceBsdf = plastic.at(Vec2::ZERO, &[]);
/// let wo = Vec3::new(0.6, 0.0, 0.8); // local frame: z is the shading normal
/// let s = bsdf.sample(wo, Vec2::new(0.3, 0.7), 0.5).expect("wo is above the surface");
/// // The weight is f·|cos θi| / pdf, and pdf() reproduces the sample's pdf.
/// let expected = bsdf.eval(wo, s.wi) / bsdf.pdf(wo, s.wi);
/// assert!((s.weight - expected).abs().max_element() < 1e-4);
/// assert!((s.pdf - bsdf.pdf(wo, s.wi)).abs() < 1e-4 * s.pdf);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SurfaceBsdf {
    /// Lambertian reflection, f = albedo / π.
    Diffuse {
        /// Reflectance in [0, 1].
        albedo: Vec3,
    },
    /// GGX conductor with Schlick Fresnel; `alpha == 0` is a perfect mirror.
    Conductor {
        /// Normal-incidence reflectance (Schlick F0).
        f0: Vec3,
        /// GGX alpha; 0 (or negative/NaN) is a delta mirror, positive values
        /// are clamped to [[`crate::microfacet::MIN_ALPHA`], 1].
        alpha: f32,
    },
    /// Glass: exact dielectric Fresnel, refraction with the 1/η'² radiance
    /// factor; smooth (delta) when `alpha == 0` or `eta` ≈ 1, GGX otherwise
    /// (Walter et al. 2007).
    Dielectric {
        /// Relative index of refraction, inside over outside.
        eta: f32,
        /// GGX alpha, 0 = smooth.
        alpha: f32,
        /// Multiplies every transmission event (each crossing of the surface).
        tint: Vec3,
    },
    /// Plastic: a Lambertian base under a GGX dielectric coating.
    ///
    /// The model (Mitsuba's `plastic`/`roughplastic` with `nonlinear = true`,
    /// except that the base is seen through the *smooth* Fresnel
    /// transmittance rather than tabulated rough transmittances):
    /// `f = D·G2·F(wo·h) / (4 cos θo cos θi)
    ///    + (1 − F(cos θo)) · (1 − F(cos θi)) · a / (1 − a·R_int) / (π η²)`,
    /// with F the exact dielectric Fresnel of `eta`, a the albedo and R_int
    /// the coating's internal diffuse reflectance (light bouncing between
    /// base and coating). It is reciprocal, and a white smooth coating
    /// (`alpha == 0`) conserves energy exactly. Rough coatings lose energy
    /// where the rough lobe reflects less than the smooth F(cos θo) that the
    /// base is weighted by: under 5% up to θo = 45°, but up to ~25% at
    /// grazing angles (alpha 0.5, θo = 80°). It never creates energy.
    /// `eta` is clamped to [1, 4].
    Glossy {
        /// Base (diffuse) reflectance.
        albedo: Vec3,
        /// GGX alpha of the coating; 0 is a delta (mirror) coating.
        alpha: f32,
        /// Index of refraction of the coating.
        eta: f32,
    },
}

/// A direction drawn by [`SurfaceBsdf::sample`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    /// The sampled incident direction (unit, local frame).
    pub wi: Vec3,
    /// f · |cos θi| / pdf.
    pub weight: Vec3,
    /// Solid-angle pdf of `wi` (the mixture over lobes), or for a delta
    /// sample the discrete probability of the delta lobe chosen.
    pub pdf: f32,
    /// Whether `wi` came from a delta lobe (no MIS with light sampling).
    pub delta: bool,
}

#[inline]
fn flip_z(w: Vec3) -> Vec3 {
    Vec3::new(w.x, w.y, -w.z)
}

/// Mirror direction of `wo` about the shading normal.
#[inline]
fn mirror(wo: Vec3) -> Vec3 {
    Vec3::new(-wo.x, -wo.y, wo.z)
}

/// Two-sided reflection: mirrors both directions when `wo` is below.
#[inline]
fn two_sided(wo: Vec3, wi: Vec3) -> (Vec3, Vec3) {
    if wo.z < 0.0 {
        (flip_z(wo), flip_z(wi))
    } else {
        (wo, wi)
    }
}

/// Lambertian f · cos θi, two-sided.
#[inline(always)]
fn diffuse_eval(albedo: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
    let (wo, wi) = two_sided(wo, wi);
    if wo.z > COS_EPS && wi.z > COS_EPS {
        albedo * (wi.z * std::f32::consts::FRAC_1_PI)
    } else {
        Vec3::ZERO
    }
}

/// Lambertian sampling density, two-sided.
#[inline(always)]
fn diffuse_pdf(wo: Vec3, wi: Vec3) -> f32 {
    let (wo, wi) = two_sided(wo, wi);
    if wo.z > COS_EPS && wi.z > COS_EPS {
        cosine_hemisphere_pdf(wi.z)
    } else {
        0.0
    }
}

/// Samples a two-sided reflective lobe: `sample_up` sees `wo` mirrored
/// above the surface, and its direction is mirrored back.
#[inline(always)]
fn two_sided_sample(wo: Vec3, sample_up: impl FnOnce(Vec3) -> Option<BsdfSample>) -> Option<BsdfSample> {
    let below = wo.z < 0.0;
    let wo_up = if below { flip_z(wo) } else { wo };
    sample_up(wo_up).map(|mut s| {
        if below {
            s.wi = flip_z(s.wi);
        }
        s
    })
}

impl SurfaceBsdf {
    /// f(wo, wi) · |cos θi|; zero for delta lobes.
    ///
    /// Diffuse (the common case) is inlined into the caller, every other
    /// lobe is one out-of-line call: the path kernel keeps its registers.
    #[inline(always)]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        match *self {
            SurfaceBsdf::Diffuse { albedo } => diffuse_eval(albedo, wo, wi),
            _ => self.eval_other(wo, wi),
        }
    }

    #[inline(never)]
    fn eval_other(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        match *self {
            SurfaceBsdf::Diffuse { albedo } => diffuse_eval(albedo, wo, wi),
            SurfaceBsdf::Conductor { f0, alpha } => match Ggx::new(alpha) {
                Some(g) => {
                    let (wo, wi) = two_sided(wo, wi);
                    conductor_eval(g, f0, wo, wi)
                }
                None => Vec3::ZERO,
            },
            SurfaceBsdf::Dielectric { eta, alpha, tint } => match rough_dielectric(eta, alpha) {
                Some((g, eta)) => dielectric_eval(g, eta, tint, wo, wi),
                None => Vec3::ZERO,
            },
            SurfaceBsdf::Glossy { albedo, alpha, eta } => {
                let (wo, wi) = two_sided(wo, wi);
                Plastic::new(albedo, alpha, eta).eval(wo, wi)
            }
        }
    }

    /// Solid-angle pdf with which [`SurfaceBsdf::sample`] draws `wi`; zero
    /// for delta lobes.
    #[inline(always)]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match *self {
            SurfaceBsdf::Diffuse { .. } => diffuse_pdf(wo, wi),
            _ => self.pdf_other(wo, wi),
        }
    }

    #[inline(never)]
    fn pdf_other(&self, wo: Vec3, wi: Vec3) -> f32 {
        match *self {
            SurfaceBsdf::Diffuse { .. } => diffuse_pdf(wo, wi),
            SurfaceBsdf::Conductor { alpha, .. } => match Ggx::new(alpha) {
                Some(g) => {
                    let (wo, wi) = two_sided(wo, wi);
                    conductor_pdf(g, wo, wi)
                }
                None => 0.0,
            },
            SurfaceBsdf::Dielectric { eta, alpha, .. } => match rough_dielectric(eta, alpha) {
                Some((g, eta)) => dielectric_pdf(g, eta, wo, wi),
                None => 0.0,
            },
            SurfaceBsdf::Glossy { albedo, alpha, eta } => {
                let (wo, wi) = two_sided(wo, wi);
                Plastic::new(albedo, alpha, eta).pdf(wo, wi)
            }
        }
    }

    /// Draws an incident direction for `wo` from two uniform numbers `u`
    /// (the direction) and one `uc` (the lobe choice). `None` when no
    /// direction carries energy (grazing `wo`, a sample below the surface).
    #[inline(always)]
    pub fn sample(&self, wo: Vec3, u: Vec2, uc: f32) -> Option<BsdfSample> {
        match *self {
            SurfaceBsdf::Diffuse { albedo } => two_sided_sample(wo, |wo_up| diffuse_sample(albedo, wo_up, u)),
            _ => self.sample_other(wo, u, uc),
        }
    }

    #[inline(never)]
    fn sample_other(&self, wo: Vec3, u: Vec2, uc: f32) -> Option<BsdfSample> {
        match *self {
            SurfaceBsdf::Dielectric { eta, alpha, tint } => match rough_dielectric(eta, alpha) {
                Some((g, eta)) => dielectric_sample(g, eta, tint, wo, u, uc),
                None => smooth_dielectric_sample(sane_eta(eta), tint, wo, uc),
            },
            _ => two_sided_sample(wo, |wo_up| match *self {
                SurfaceBsdf::Diffuse { albedo } => diffuse_sample(albedo, wo_up, u),
                SurfaceBsdf::Conductor { f0, alpha } => match Ggx::new(alpha) {
                    Some(g) => conductor_sample(g, f0, wo_up, u),
                    None => mirror_sample(f0, wo_up),
                },
                SurfaceBsdf::Glossy { albedo, alpha, eta } => Plastic::new(albedo, alpha, eta).sample(wo_up, u, uc),
                SurfaceBsdf::Dielectric { .. } => None,
            }),
        }
    }

    /// Whether every lobe is delta (smooth glass, mirror): light sampling is
    /// pointless at such a vertex.
    #[inline]
    pub fn is_delta(&self) -> bool {
        match *self {
            SurfaceBsdf::Diffuse { .. } | SurfaceBsdf::Glossy { .. } => false,
            SurfaceBsdf::Conductor { alpha, .. } => Ggx::new(alpha).is_none(),
            SurfaceBsdf::Dielectric { eta, alpha, .. } => rough_dielectric(eta, alpha).is_none(),
        }
    }

    /// The reflectance reported in the albedo auxiliary buffer: the diffuse
    /// albedo, the conductor's F0, or a dielectric's transmission tint.
    #[inline]
    pub fn albedo(&self) -> Vec3 {
        match *self {
            SurfaceBsdf::Diffuse { albedo } | SurfaceBsdf::Glossy { albedo, .. } => albedo,
            SurfaceBsdf::Conductor { f0, .. } => f0,
            SurfaceBsdf::Dielectric { tint, .. } => tint,
        }
    }

    /// Whether light passes through (dielectrics): the frame must not be
    /// flipped to the side of `wo`.
    #[inline]
    pub fn is_transmissive(&self) -> bool {
        matches!(self, SurfaceBsdf::Dielectric { .. })
    }
}
