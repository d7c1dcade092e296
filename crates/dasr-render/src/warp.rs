//! Warps from the unit square to disks, hemispheres and spheres, with their
//! densities. BSDFs, the environment light and the thin-lens camera all draw
//! directions or points from two uniform numbers through these, so each warp
//! and its pdf live in one place and are tested once.

use std::f32::consts::{FRAC_1_PI, FRAC_PI_4, PI};

use glam::{Vec2, Vec3, Vec4};

/// Density of [`square_to_uniform_sphere`] with respect to solid angle: 1 / (4π).
pub const UNIFORM_SPHERE_PDF: f32 = 0.25 * FRAC_1_PI;

/// Density of [`square_to_uniform_hemisphere`] with respect to solid angle: 1 / (2π).
pub const UNIFORM_HEMISPHERE_PDF: f32 = 0.5 * FRAC_1_PI;

/// Shirley–Chiu concentric map of [0,1)² onto the unit disk (area-preserving,
/// low distortion, so stratification survives).
#[inline]
pub fn square_to_concentric_disk(u: Vec2) -> Vec2 {
    concentric_disk_and_radius(u).0
}

/// The concentric map's point and its (signed) radius.
#[inline(always)]
fn concentric_disk_and_radius(u: Vec2) -> (Vec2, f32) {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return (Vec2::ZERO, 0.0);
    }
    // θ = φ or π/2 − φ with |φ| ≤ π/4; cos(π/2 − φ) = sin φ, so one
    // short polynomial pair replaces a libm call.
    // Which case applies is a coin flip per sample: selects, not branches
    // (a mispredicted branch here cost more than the rest of the map). The
    // values are exactly those of `if wide { (o.x, o.y / o.x) } else { (o.y,
    // o.x / o.y) }` and `if wide { (r c, r s) } else { (r s, r c) }`.
    // (SIMD selects: glam's scalar `Vec2::select` compiles to branches.)
    let wide = Vec4::splat(o.x.abs()).cmpgt(Vec4::splat(o.y.abs()));
    let nd = Vec4::select(wide, Vec4::new(o.y, o.x, 0.0, 0.0), Vec4::new(o.x, o.y, 0.0, 0.0));
    let (r, ratio) = (nd.y, nd.x / nd.y);
    let (s, c) = sin_cos_quarter(FRAC_PI_4 * ratio);
    let d = Vec4::select(wide, Vec4::new(r * c, r * s, 0.0, 0.0), Vec4::new(r * s, r * c, 0.0, 0.0));
    (Vec2::new(d.x, d.y), r)
}

/// `(sin x, cos x)` for |x| ≤ π/4 by Taylor polynomials of degree 9 and 10,
/// whose truncation errors there (< 2e-9 and < 2e-10) are far below f32
/// rounding; tested against `f32::sin_cos`. Horner steps are fused
/// multiply-adds (one rounding each, half the latency).
#[inline(always)]
pub fn sin_cos_quarter(x: f32) -> (f32, f32) {
    let x2 = x * x;
    let s = (1.0 / 362_880.0f32).mul_add(x2, -1.0 / 5040.0).mul_add(x2, 1.0 / 120.0).mul_add(x2, -1.0 / 6.0);
    let s = (s * x2).mul_add(x, x);
    let c = (-1.0 / 3_628_800.0f32)
        .mul_add(x2, 1.0 / 40_320.0)
        .mul_add(x2, -1.0 / 720.0)
        .mul_add(x2, 1.0 / 24.0)
        .mul_add(x2, -0.5)
        .mul_add(x2, 1.0);
    (s, c)
}

/// Cosine-weighted direction on the hemisphere around +z (Malley's method).
/// The height comes from the disk radius (x² + y² = r² up to rounding), so
/// its square root runs alongside the angle's polynomials.
#[inline(always)]
pub fn square_to_cosine_hemisphere(u: Vec2) -> Vec3 {
    let (d, r) = concentric_disk_and_radius(u);
    let z = (1.0 - r * r).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Solid-angle density of [`square_to_cosine_hemisphere`] for a direction
/// with the given cosine to +z (zero below the horizon).
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * FRAC_1_PI
}

/// Uniform direction on the unit sphere.
#[inline]
pub fn square_to_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

/// Uniform direction on the hemisphere around +z.
#[inline]
pub fn square_to_uniform_hemisphere(u: Vec2) -> Vec3 {
    let z = u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

#[cfg(test)]
mod tests {
    use std::f32::consts::FRAC_PI_2;

    use super::*;

    #[test]
    fn quarter_sin_cos_matches_libm() {
        for i in 0..=20_000 {
            let x = FRAC_PI_4 * (i as f32 / 10_000.0 - 1.0);
            let (s, c) = sin_cos_quarter(x);
            let (rs, rc) = x.sin_cos();
            assert!((s - rs).abs() <= 2.5e-7 && (c - rc).abs() <= 2.5e-7, "{x}: {s} {c} vs {rs} {rc}");
        }
    }

    #[test]
    fn cosine_hemisphere_directions_are_unit() {
        for i in 0..100 {
            for j in 0..100 {
                let w = square_to_cosine_hemisphere(Vec2::new(i as f32 / 100.0, j as f32 / 100.0 + 1e-3));
                assert!((w.length() - 1.0).abs() < 1e-6 && w.z >= 0.0, "{w}");
            }
        }
    }

    #[test]
    fn concentric_disk_matches_the_trigonometric_map() {
        for i in 0..200 {
            for j in 0..200 {
                let u = Vec2::new(i as f32 / 200.0 + 1e-3, j as f32 / 200.0 + 2e-3);
                let o = 2.0 * u - Vec2::ONE;
                let (r, theta) = if o.x.abs() > o.y.abs() {
                    (o.x, FRAC_PI_4 * (o.y / o.x))
                } else {
                    (o.y, FRAC_PI_2 - FRAC_PI_4 * (o.x / o.y))
                };
                let (s, c) = theta.sin_cos();
                let d = square_to_concentric_disk(u);
                assert!((d - Vec2::new(r * c, r * s)).length() < 1e-6, "{u}: {d}");
            }
        }
    }
}
