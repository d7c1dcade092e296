//! The lobes behind [`super::SurfaceBsdf`]: Lambertian, GGX conductor,
//! smooth and rough dielectric (Walter et al. 2007), and plastic. Each is a
//! set of free functions (or a small struct) over local-frame directions;
//! `SurfaceBsdf` dispatches to them. Conventions are those of the parent
//! module: `eval` is f·|cos θi|, `pdf` the solid-angle density of `sample`,
//! sample weights f·|cos θi| / pdf.

// Comparisons like `!(pdf > 0.0)` are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use glam::{Vec2, Vec3};

use super::{mirror, sane_eta, BsdfSample, COS_EPS, ETA_MATCHED, GLOSSY_MIN_SPECULAR_PROB};
use crate::microfacet::{
    fresnel_dielectric, fresnel_diffuse_reflectance, fresnel_schlick, reflect, refract, Ggx, FRESNEL_DIFFUSE_MAX_ETA,
};
use crate::warp::{cosine_hemisphere_pdf, square_to_cosine_hemisphere};

// --- Lambertian ------------------------------------------------------------

#[inline(always)]
pub(super) fn diffuse_sample(albedo: Vec3, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
    if wo.z <= COS_EPS {
        return None;
    }
    let wi = square_to_cosine_hemisphere(u);
    if wi.z <= COS_EPS {
        return None;
    }
    Some(BsdfSample { wi, weight: albedo, pdf: cosine_hemisphere_pdf(wi.z), delta: false })
}

// --- Conductor ---------------------------------------------------------------

#[inline]
pub(super) fn mirror_sample(f0: Vec3, wo: Vec3) -> Option<BsdfSample> {
    if wo.z <= COS_EPS {
        return None;
    }
    Some(BsdfSample { wi: mirror(wo), weight: fresnel_schlick(f0, wo.z), pdf: 1.0, delta: true })
}

#[inline]
pub(super) fn conductor_eval(g: Ggx, f0: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
    if wo.z <= COS_EPS || wi.z <= COS_EPS {
        return Vec3::ZERO;
    }
    let h = (wo + wi).normalize();
    // D G2 F / (4 cos_o cos_i), times cos_i.
    fresnel_schlick(f0, wo.dot(h)) * (g.d(h) * g.g2(wo, wi) / (4.0 * wo.z))
}

#[inline]
pub(super) fn conductor_pdf(g: Ggx, wo: Vec3, wi: Vec3) -> f32 {
    if wo.z <= COS_EPS || wi.z <= COS_EPS {
        return 0.0;
    }
    let h = (wo + wi).normalize();
    // pdf_visible(wo, h) / (4 wo·h); the wo·h cancels.
    g.g1(wo) * g.d(h) / (4.0 * wo.z)
}

#[inline]
pub(super) fn conductor_sample(g: Ggx, f0: Vec3, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
    if wo.z <= COS_EPS {
        return None;
    }
    let h = g.sample_visible(wo, u);
    let wi = reflect(wo, h);
    let wo_h = wo.dot(h);
    if wi.z <= COS_EPS || wo_h <= 0.0 {
        return None;
    }
    let g1 = g.g1(wo);
    let pdf = g1 * g.d(h) / (4.0 * wo.z);
    if !(pdf > 0.0 && pdf.is_finite()) {
        return None;
    }
    let weight = fresnel_schlick(f0, wo_h) * g.g1(wi);
    Some(BsdfSample { wi, weight, pdf, delta: false })
}

// --- Dielectric --------------------------------------------------------------

/// The rough distribution and sane η of a dielectric, or `None` when it is
/// smooth (alpha 0 or η index-matched).
#[inline]
pub(super) fn rough_dielectric(eta: f32, alpha: f32) -> Option<(Ggx, f32)> {
    let eta = sane_eta(eta);
    if (eta - 1.0).abs() < ETA_MATCHED {
        return None;
    }
    Ggx::new(alpha).map(|g| (g, eta))
}

#[inline]
pub(super) fn smooth_dielectric_sample(eta: f32, tint: Vec3, wo: Vec3, uc: f32) -> Option<BsdfSample> {
    let cos_o = wo.z;
    if cos_o.abs() <= COS_EPS {
        return None;
    }
    let r = fresnel_dielectric(cos_o, eta);
    let reflection = BsdfSample { wi: mirror(wo), weight: Vec3::ONE, pdf: r, delta: true };
    if uc < r {
        return Some(reflection);
    }
    match refract(wo, Vec3::Z, eta) {
        Some((wi, etap)) if wi.z.abs() > COS_EPS => Some(BsdfSample {
            wi,
            // (1 - R) tint / η'² over the probability (1 - R).
            weight: tint / (etap * etap),
            pdf: 1.0 - r,
            delta: true,
        }),
        // Total internal reflection has r = 1 and never gets here; a
        // transmitted direction at the horizon carries nothing.
        _ => None,
    }
}

/// The generalised half vector of Walter et al. for (wo, wi), oriented to
/// +z, with the crossing's η' (1 for reflection), or `None` for
/// configurations that carry no energy (back-facing microfacets).
#[inline]
pub(super) fn dielectric_half_vector(eta: f32, wo: Vec3, wi: Vec3) -> Option<(Vec3, f32, bool)> {
    let (cos_o, cos_i) = (wo.z, wi.z);
    if cos_o.abs() <= COS_EPS || cos_i.abs() <= COS_EPS {
        return None;
    }
    let reflection = cos_o * cos_i > 0.0;
    let etap = if reflection {
        1.0
    } else if cos_o > 0.0 {
        eta
    } else {
        1.0 / eta
    };
    let wm = wi * etap + wo;
    let len2 = wm.length_squared();
    if !(len2 > 1e-20) {
        return None;
    }
    let mut wm = wm * len2.sqrt().recip();
    if wm.z < 0.0 {
        wm = -wm;
    }
    if wm.dot(wi) * cos_i <= 0.0 || wm.dot(wo) * cos_o <= 0.0 {
        return None;
    }
    Some((wm, etap, reflection))
}

#[inline]
pub(super) fn dielectric_eval(g: Ggx, eta: f32, tint: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
    let Some((wm, etap, reflection)) = dielectric_half_vector(eta, wo, wi) else {
        return Vec3::ZERO;
    };
    let wo_m = wo.dot(wm);
    let f = fresnel_dielectric(wo_m, eta);
    let dg = g.d(wm) * g.g2(wo, wi);
    if reflection {
        // D G2 F / (4 |cos_o cos_i|), times |cos_i|.
        return Vec3::splat(dg * f / (4.0 * wo.z.abs()));
    }
    let wi_m = wi.dot(wm);
    let denom = (wi_m + wo_m / etap) * (wi_m + wo_m / etap);
    if !(denom > 0.0) {
        return Vec3::ZERO;
    }
    // D (1 - F) G2 |wi·m wo·m| / (|cos_o cos_i| denom), times |cos_i|, / η'².
    let ft = dg * (1.0 - f) * (wi_m * wo_m / (denom * wo.z)).abs() / (etap * etap);
    if ft.is_finite() {
        tint * ft
    } else {
        Vec3::ZERO
    }
}

#[inline]
pub(super) fn dielectric_pdf(g: Ggx, eta: f32, wo: Vec3, wi: Vec3) -> f32 {
    let Some((wm, etap, reflection)) = dielectric_half_vector(eta, wo, wi) else {
        return 0.0;
    };
    let wo_m = wo.dot(wm);
    let r = fresnel_dielectric(wo_m, eta);
    if reflection {
        return g.g1(wo) * g.d(wm) / (4.0 * wo.z.abs()) * r;
    }
    let wi_m = wi.dot(wm);
    let denom = (wi_m + wo_m / etap) * (wi_m + wo_m / etap);
    if !(denom > 0.0) {
        return 0.0;
    }
    let pdf = g.pdf_visible(wo, wm) * (wi_m.abs() / denom) * (1.0 - r);
    if pdf.is_finite() {
        pdf
    } else {
        0.0
    }
}

#[inline]
pub(super) fn dielectric_sample(g: Ggx, eta: f32, tint: Vec3, wo: Vec3, u: Vec2, uc: f32) -> Option<BsdfSample> {
    let cos_o = wo.z;
    if cos_o.abs() <= COS_EPS {
        return None;
    }
    let wm = g.sample_visible(wo, u);
    let wo_m = wo.dot(wm);
    if wo_m * cos_o <= 0.0 {
        return None;
    }
    let r = fresnel_dielectric(wo_m, eta);
    let g1 = g.g1(wo);
    let d = g.d(wm);
    let (wi, weight, pdf) = if uc < r {
        let wi = reflect(wo, wm);
        if wi.z * cos_o <= 0.0 || wi.z.abs() <= COS_EPS {
            return None;
        }
        let pdf = g1 * d / (4.0 * cos_o.abs()) * r;
        (wi, Vec3::splat(g.g1(wi)), pdf)
    } else {
        let (wi, etap) = refract(wo, wm, eta)?;
        if wi.z * cos_o >= 0.0 || wi.z.abs() <= COS_EPS {
            return None;
        }
        let wi_m = wi.dot(wm);
        let denom = (wi_m + wo_m / etap) * (wi_m + wo_m / etap);
        if !(denom > 0.0) {
            return None;
        }
        // pdf_visible(wo, wm) = G1(wo) |wo·wm| D(wm) / |cos θo|.
        let pdf = g1 * wo_m.abs() * d / cos_o.abs() * (wi_m.abs() / denom) * (1.0 - r);
        (wi, tint * (g.g1(wi) / (etap * etap)), pdf)
    };
    if !(pdf > 0.0 && pdf.is_finite() && weight.is_finite()) {
        return None;
    }
    Some(BsdfSample { wi, weight, pdf, delta: false })
}

// --- Glossy (plastic) ----------------------------------------------------------

/// A glossy coating's index is kept in [1, FRESNEL_DIFFUSE_MAX_ETA]: a
/// coating optically thinner than the outside (η < 1) would reflect more
/// than the smooth Fresnel the base is weighted by (total internal
/// reflection at tilted microfacets) and so create energy, and above the
/// table's range the internal reflectance is unknown.
const GLOSSY_ETA_MIN: f32 = 1.0;

/// The two lobes of a glossy surface, with the per-point constants of the
/// base computed once per call.
pub(super) struct Plastic {
    ggx: Option<Ggx>,
    eta: f32,
    /// albedo / (1 − albedo · R_int) / η²: the base seen through the
    /// coating, summed over internal bounces.
    base: Vec3,
    /// Probability-free estimate of the base's directional albedo factor
    /// (1 − R_int) · a / (1 − a · R_int) for the mean albedo a.
    base_albedo: f32,
}

impl Plastic {
    #[inline]
    pub(super) fn new(albedo: Vec3, alpha: f32, eta: f32) -> Plastic {
        let eta = sane_eta(eta).clamp(GLOSSY_ETA_MIN, FRESNEL_DIFFUSE_MAX_ETA);
        let r_int = fresnel_diffuse_reflectance(1.0 / eta);
        let base = albedo / ((Vec3::ONE - albedo * r_int) * (eta * eta));
        let a = (albedo.x + albedo.y + albedo.z) * (1.0 / 3.0);
        let base_albedo = (1.0 - r_int) * a / (1.0 - a * r_int);
        Plastic { ggx: Ggx::new(alpha), eta, base, base_albedo }
    }

    /// Probability of sampling the coating rather than the base, given the
    /// Fresnel reflectance `fo` = F(cos θo): the estimated share
    /// fo : (1 − fo) · base albedo, at least [`GLOSSY_MIN_SPECULAR_PROB`]
    /// while the coating reflects anything.
    #[inline]
    fn specular_prob(&self, fo: f32) -> f32 {
        // Below this the coating is index-matched in all but rounding.
        if fo < 1e-6 {
            return 0.0;
        }
        let wd = (1.0 - fo) * self.base_albedo;
        if wd <= 0.0 {
            1.0
        } else {
            (fo / (fo + wd)).max(GLOSSY_MIN_SPECULAR_PROB)
        }
    }

    /// f · cos θi and the mixture pdf together, sharing the Fresnel term
    /// at θo and the half vector.
    #[inline]
    fn eval_pdf(&self, wo: Vec3, wi: Vec3, fo: f32) -> (Vec3, f32) {
        if wo.z <= COS_EPS || wi.z <= COS_EPS {
            return (Vec3::ZERO, 0.0);
        }
        let eta = self.eta;
        let ps = self.specular_prob(fo);
        let t = (1.0 - fo) * (1.0 - fresnel_dielectric(wi.z, eta));
        let mut f = self.base * (t * wi.z * std::f32::consts::FRAC_1_PI);
        let mut pdf = (1.0 - ps) * cosine_hemisphere_pdf(wi.z);
        if let Some(g) = self.ggx {
            let h = (wo + wi).normalize();
            let d = g.d(h);
            let g1o = g.g1(wo);
            let inv_4o = 1.0 / (4.0 * wo.z);
            f += Vec3::splat(d * g1o * g.g1(wi) * fresnel_dielectric(wo.dot(h), eta) * inv_4o);
            pdf += ps * g1o * d * inv_4o;
        }
        (f, pdf)
    }

    #[inline]
    pub(super) fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        self.eval_pdf(wo, wi, fresnel_dielectric(wo.z, self.eta)).0
    }

    #[inline]
    pub(super) fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        self.eval_pdf(wo, wi, fresnel_dielectric(wo.z, self.eta)).1
    }

    #[inline]
    pub(super) fn sample(&self, wo: Vec3, u: Vec2, uc: f32) -> Option<BsdfSample> {
        if wo.z <= COS_EPS {
            return None;
        }
        let fo = fresnel_dielectric(wo.z, self.eta);
        let ps = self.specular_prob(fo);
        let wi = if uc < ps {
            match self.ggx {
                Some(g) => reflect(wo, g.sample_visible(wo, u)),
                None => {
                    return Some(BsdfSample { wi: mirror(wo), weight: Vec3::splat(fo / ps), pdf: ps, delta: true });
                }
            }
        } else {
            square_to_cosine_hemisphere(u)
        };
        if wi.z <= COS_EPS {
            return None;
        }
        // One-sample MIS over the lobes: the full f over the full mixture pdf.
        let (f, pdf) = self.eval_pdf(wo, wi, fo);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let weight = f / pdf;
        if !weight.is_finite() {
            return None;
        }
        Some(BsdfSample { wi, weight, pdf, delta: false })
    }
}
