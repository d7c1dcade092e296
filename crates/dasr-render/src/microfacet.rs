//! The GGX (Trowbridge–Reitz) microfacet distribution and Fresnel terms
//! shared by the conductor, rough dielectric and glossy BSDFs.
//!
//! All directions are in the local shading frame (z = macro-surface normal)
//! and unit length. Masking–shadowing is Smith's *separable* form
//! G1(wo)·G1(wi), as in Mitsuba 3 and pbrt-v3, so converged images agree with
//! Mitsuba 3 (pbrt-v4's height-correlated form is a few percent brighter on
//! rough lobes; it is kept as [`Ggx::g2_height_correlated`]). Normals are
//! drawn from the distribution of *visible* normals (Heitz 2018, "Sampling
//! the GGX Distribution of Visible Normals"), which makes sample weights
//! F·G1(wi) ≤ 1.

// Comparisons like `!(x > 0.0)` are deliberate: they also reject NaN.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::f32::consts::{FRAC_1_PI, PI};
use std::sync::OnceLock;

use glam::{Vec2, Vec3};

/// The smallest alpha used for a rough lobe. Below it the lobe's peak
/// (1 / (π α²)) and its pdf stop being representable robustly in f32
/// alongside grazing cosines; an alpha of exactly 0 is a delta lobe instead.
pub const MIN_ALPHA: f32 = 1e-3;

/// An isotropic GGX distribution of microfacet normals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    /// Roughness alpha in [`MIN_ALPHA`], 1].
    pub alpha: f32,
}

impl Ggx {
    /// The rough distribution for `alpha`, or `None` when `alpha` is zero,
    /// negative or NaN (a smooth, delta surface). Positive alphas are clamped
    /// to [`MIN_ALPHA`], 1].
    #[inline]
    pub fn new(alpha: f32) -> Option<Ggx> {
        if alpha > 0.0 {
            Some(Ggx { alpha: alpha.clamp(MIN_ALPHA, 1.0) })
        } else {
            None
        }
    }

    /// Normal distribution D(h) for a unit microfacet normal `h` (zero below the horizon).
    #[inline]
    pub fn d(&self, h: Vec3) -> f32 {
        if h.z <= 0.0 {
            return 0.0;
        }
        let a2 = self.alpha * self.alpha;
        // D = 1 / (π α² (sin²θ/α² + cos²θ)²), which never divides by cos θ.
        let t = (h.x * h.x + h.y * h.y) / a2 + h.z * h.z;
        FRAC_1_PI / (a2 * t * t)
    }

    /// Smith's Λ(w); infinite at the horizon.
    #[inline]
    pub fn lambda(&self, w: Vec3) -> f32 {
        let z2 = w.z * w.z;
        let a2t2 = self.alpha * self.alpha * (w.x * w.x + w.y * w.y) / z2;
        if a2t2 < f32::MAX {
            // (sqrt(1 + x) - 1) / 2 without cancellation for small x.
            a2t2 / (2.0 * ((1.0 + a2t2).sqrt() + 1.0))
        } else {
            f32::INFINITY
        }
    }

    /// Smith masking G1(w) = 1 / (1 + Λ(w)), in the form
    /// 2|cos θ| / (|cos θ| + sqrt(cos²θ + α² sin²θ)): one division, no
    /// division by cos θ, and exactly 0 at the horizon.
    #[inline]
    pub fn g1(&self, w: Vec3) -> f32 {
        let z = w.z.abs();
        let a2 = self.alpha * self.alpha;
        let denom = z + (z * z + a2 * (w.x * w.x + w.y * w.y)).sqrt();
        if denom > 0.0 {
            2.0 * z / denom
        } else {
            0.0
        }
    }

    /// Separable masking–shadowing G2(wo, wi) = G1(wo) · G1(wi), used by
    /// every BSDF here.
    #[inline]
    pub fn g2(&self, wo: Vec3, wi: Vec3) -> f32 {
        self.g1(wo) * self.g1(wi)
    }

    /// Height-correlated masking–shadowing 1 / (1 + Λ(wo) + Λ(wi)) (pbrt-v4).
    #[inline]
    pub fn g2_height_correlated(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Samples a microfacet normal (always in the upper hemisphere) from the
    /// distribution of normals visible from `wo`. A `wo` below the surface is
    /// mirrored through the origin first, as pbrt-v4 does, so the density is
    /// [`Ggx::pdf_visible`] for either side.
    #[inline]
    pub fn sample_visible(&self, wo: Vec3, u: Vec2) -> Vec3 {
        let a = self.alpha;
        let mut vh = Vec3::new(a * wo.x, a * wo.y, wo.z).normalize_or(Vec3::Z);
        if vh.z < 0.0 {
            vh = -vh;
        }
        // Orthonormal basis around the stretched view direction.
        let len2 = vh.x * vh.x + vh.y * vh.y;
        let t1 = if len2 > 0.0 { Vec3::new(-vh.y, vh.x, 0.0) * len2.sqrt().recip() } else { Vec3::X };
        let t2 = vh.cross(t1);
        // Uniform point on the projected hemisphere (a half disk warped by vh.z).
        let r = u.x.sqrt();
        let (s, c) = (2.0 * PI * u.y).sin_cos();
        let p1 = r * c;
        let mut p2 = r * s;
        let blend = 0.5 * (1.0 + vh.z);
        p2 = (1.0 - blend) * (1.0 - p1 * p1).max(0.0).sqrt() + blend * p2;
        let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
        // Unstretch.
        Vec3::new(a * nh.x, a * nh.y, nh.z.max(0.0)).normalize_or(Vec3::Z)
    }

    /// Solid-angle density of [`Ggx::sample_visible`]:
    /// G1(wo) · max(0, wo'·h) · D(h) / |wo.z|, with wo' = wo mirrored to
    /// the upper hemisphere as in sampling (back-facing normals are never drawn).
    #[inline]
    pub fn pdf_visible(&self, wo: Vec3, h: Vec3) -> f32 {
        let cos_o = wo.z.abs();
        let wo_h = if wo.z < 0.0 { -wo.dot(h) } else { wo.dot(h) };
        if cos_o == 0.0 || wo_h <= 0.0 {
            return 0.0;
        }
        self.g1(wo) * wo_h * self.d(h) / cos_o
    }
}

/// Schlick's approximation of conductor Fresnel reflectance with tint `f0`.
#[inline]
pub fn fresnel_schlick(f0: Vec3, cos_theta: f32) -> Vec3 {
    let m = (1.0 - cos_theta.abs()).clamp(0.0, 1.0);
    let m2 = m * m;
    f0 + (Vec3::ONE - f0) * (m2 * m2 * m)
}

/// Exact unpolarised Fresnel reflectance of a dielectric interface with
/// relative index `eta` (inside over outside). A negative `cos_theta_i`
/// means the incident direction is inside, and `eta` is inverted. Returns 1
/// under total internal reflection.
#[inline]
pub fn fresnel_dielectric(cos_theta_i: f32, eta: f32) -> f32 {
    let mut cos_i = cos_theta_i.clamp(-1.0, 1.0);
    let mut eta = eta;
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
    }
    // cos²θt = 1 − sin²θi / η² = (η² − 1 + cos²θi) / η², in the form with
    // the least cancellation near the critical angle.
    let cos2_t = (eta * eta - 1.0 + cos_i * cos_i) / (eta * eta);
    if !(cos2_t > 0.0) {
        return 1.0;
    }
    let cos_t = cos2_t.sqrt();
    // r_parl = a / b and r_perp = c / d, summed over one division.
    let (a, b) = (eta * cos_i - cos_t, eta * cos_i + cos_t);
    let (c, d) = (cos_i - eta * cos_t, cos_i + eta * cos_t);
    let (b2, d2) = (b * b, d * d);
    let f = 0.5 * (a * a * d2 + c * c * b2) / (b2 * d2);
    if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// Largest relative index tabulated by [`fresnel_diffuse_reflectance`];
/// larger indices use its value.
pub const FRESNEL_DIFFUSE_MAX_ETA: f32 = 4.0;

const FDR_TABLE_SIZE: usize = 256;

/// F̄(η) on η = 1 ..= [`FRESNEL_DIFFUSE_MAX_ETA`], built on first use by a
/// 4096-point midpoint rule (f64 accumulation); linear interpolation in
/// the table is accurate to about 1e-4.
fn fdr_table() -> &'static [f32; FDR_TABLE_SIZE] {
    static TABLE: OnceLock<[f32; FDR_TABLE_SIZE]> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [0.0f32; FDR_TABLE_SIZE];
        const N: usize = 4096;
        for (i, v) in t.iter_mut().enumerate() {
            let eta = 1.0 + (FRESNEL_DIFFUSE_MAX_ETA - 1.0) * i as f32 / (FDR_TABLE_SIZE - 1) as f32;
            let mut sum = 0.0f64;
            for k in 0..N {
                let mu = (k as f32 + 0.5) / N as f32;
                sum += 2.0 * mu as f64 * fresnel_dielectric(mu, eta) as f64;
            }
            *v = (sum / N as f64) as f32;
        }
        t
    })
}

/// Diffuse Fresnel reflectance F̄(η) = ∫₀¹ 2μ F(μ, η) dμ: the fraction of
/// uniform (cosine-weighted) light arriving from the side of index 1 that
/// the interface reflects. For η < 1 it uses the identity
/// F̄(η) = 1 − η² (1 − F̄(1/η)), so the internal diffuse reflectance of a
/// coating of index η is `fresnel_diffuse_reflectance(1 / η)`.
pub fn fresnel_diffuse_reflectance(eta: f32) -> f32 {
    if !(eta > 0.0) {
        return 0.0;
    }
    let lookup = |eta: f32| {
        let x = ((eta.min(FRESNEL_DIFFUSE_MAX_ETA) - 1.0) / (FRESNEL_DIFFUSE_MAX_ETA - 1.0)
            * (FDR_TABLE_SIZE - 1) as f32)
            .max(0.0);
        let i = (x as usize).min(FDR_TABLE_SIZE - 2);
        let t = fdr_table();
        t[i] + (t[i + 1] - t[i]) * (x - i as f32)
    };
    if eta >= 1.0 {
        lookup(eta)
    } else {
        (1.0 - eta * eta * (1.0 - lookup(1.0 / eta))).clamp(0.0, 1.0)
    }
}

/// Mirror reflection of `w` about the unit normal `n`.
#[inline]
pub fn reflect(w: Vec3, n: Vec3) -> Vec3 {
    2.0 * w.dot(n) * n - w
}

/// Refraction of `w` (pointing away from the surface) through the interface
/// with unit normal `n` and relative index `eta` (the side `n` points into
/// has index 1). Returns the transmitted direction and the relative index
/// `etap` of the crossing (eta when entering, 1/eta when leaving), or `None`
/// under total internal reflection.
#[inline]
pub fn refract(w: Vec3, n: Vec3, eta: f32) -> Option<(Vec3, f32)> {
    let mut cos_i = n.dot(w);
    let mut eta = eta;
    let mut n = n;
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
        n = -n;
    }
    let sin2_i = (1.0 - cos_i * cos_i).max(0.0);
    let sin2_t = sin2_i / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-w / eta + (cos_i / eta - cos_t) * n, eta))
}
