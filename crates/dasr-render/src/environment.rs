//! The environment light: radiance for rays that escape the scene, with
//! importance sampling for next-event estimation.
//!
//! Directions are world-space unit vectors with +Y up. Both kinds are
//! smooth, so a cheap analytic sampling distribution with an exact pdf is
//! enough: a constant environment is sampled uniformly over the sphere; a
//! sky by a mixture of uniform upper hemisphere, cosine-weighted upper
//! hemisphere (for a zenith brighter than the horizon) and uniform lower
//! hemisphere, weighted by each part's power.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::{Vec2, Vec3};

use crate::warp::{
    square_to_cosine_hemisphere, square_to_uniform_hemisphere, square_to_uniform_sphere, UNIFORM_HEMISPHERE_PDF,
    UNIFORM_SPHERE_PDF,
};

/// Radiance arriving from infinitely far away, for rays that miss everything.
#[derive(Clone, Debug, PartialEq)]
pub enum Environment {
    /// The same radiance from every direction.
    Constant(Vec3),
    /// A smooth sky: `zenith` straight up (+Y), `horizon` at the horizon,
    /// `ground` below it, blended by elevation.
    ///
    /// Above the horizon L = horizon + (zenith − horizon) · y for the
    /// direction's y = sin(elevation); below it L = ground.
    Sky {
        /// Radiance straight up.
        zenith: Vec3,
        /// Radiance at the horizon.
        horizon: Vec3,
        /// Radiance from below the horizon.
        ground: Vec3,
    },
}

/// Each part of the sky mixture keeps at least this probability, so the pdf
/// is positive wherever the radiance may be.
const SKY_MIN_PART_PROB: f32 = 0.02;

/// Non-negative, finite radiance.
#[inline]
fn sane(c: Vec3) -> Vec3 {
    if c.is_finite() {
        c.max(Vec3::ZERO)
    } else {
        Vec3::ZERO
    }
}

#[inline]
fn mean(c: Vec3) -> f32 {
    (c.x + c.y + c.z) * (1.0 / 3.0)
}

/// Probabilities of the sky mixture's parts: (uniform upper, cosine upper,
/// uniform lower), proportional to their power, each at least
/// [`SKY_MIN_PART_PROB`].
#[inline]
fn sky_mixture(zenith: Vec3, horizon: Vec3, ground: Vec3) -> [f32; 3] {
    let (z, h, g) = (mean(sane(zenith)), mean(sane(horizon)), mean(sane(ground)));
    // ∫ over the upper hemisphere of h dω = 2π h, of (z − h)·y dω = π (z − h).
    let w = [2.0 * PI * h, PI * (z - h).max(0.0), 2.0 * PI * g];
    let total = w[0] + w[1] + w[2];
    let mut p = if total > 0.0 && total.is_finite() { w.map(|x| x / total) } else { [0.5, 0.0, 0.5] };
    let p_min = SKY_MIN_PART_PROB;
    for x in &mut p {
        *x = p_min + (1.0 - 3.0 * p_min) * *x;
    }
    p
}

impl Environment {
    /// Radiance arriving along `-dir`, i.e. seen when looking in direction `dir`.
    #[inline]
    pub fn eval(&self, dir: Vec3) -> Vec3 {
        match self {
            Environment::Constant(c) => sane(*c),
            Environment::Sky { zenith, horizon, ground } => {
                let y = dir.y * dir.length_recip();
                if y > 0.0 {
                    sane(*horizon + (*zenith - *horizon) * y.min(1.0))
                } else {
                    sane(*ground)
                }
            }
        }
    }

    /// Draws a direction from two uniform numbers; returns (direction,
    /// radiance along it, solid-angle pdf). The pdf is always positive.
    #[inline]
    pub fn sample(&self, u: Vec2) -> (Vec3, Vec3, f32) {
        match self {
            Environment::Constant(c) => {
                let d = square_to_uniform_sphere(u);
                (d, sane(*c), UNIFORM_SPHERE_PDF)
            }
            Environment::Sky { zenith, horizon, ground } => {
                let p = sky_mixture(*zenith, *horizon, *ground);
                // Pick the part with u.x and reuse its remainder (stratification survives).
                let (part, ux) = if u.x < p[0] {
                    (0, u.x / p[0])
                } else if u.x < p[0] + p[1] {
                    (1, (u.x - p[0]) / p[1])
                } else {
                    (2, ((u.x - p[0] - p[1]) / p[2]).min(1.0))
                };
                let v = Vec2::new(ux.clamp(0.0, 1.0), u.y);
                // Local +z becomes world +Y (upper) or -Y (lower).
                let d = match part {
                    0 => {
                        let l = square_to_uniform_hemisphere(v);
                        Vec3::new(l.x, l.z, l.y)
                    }
                    1 => {
                        let l = square_to_cosine_hemisphere(v);
                        Vec3::new(l.x, l.z, l.y)
                    }
                    _ => {
                        let l = square_to_uniform_hemisphere(v);
                        Vec3::new(l.x, -l.z, l.y)
                    }
                };
                (d, self.eval(d), sky_pdf(p, d.y))
            }
        }
    }

    /// Solid-angle pdf with which [`Environment::sample`] draws `dir`.
    #[inline]
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match self {
            Environment::Constant(_) => UNIFORM_SPHERE_PDF,
            Environment::Sky { zenith, horizon, ground } => {
                let y = dir.y * dir.length_recip();
                sky_pdf(sky_mixture(*zenith, *horizon, *ground), y)
            }
        }
    }

    /// Radiance averaged over the sphere of directions (the environment's
    /// power per unit area over 4π), for choosing between lights.
    pub fn average_radiance(&self) -> Vec3 {
        match self {
            Environment::Constant(c) => sane(*c),
            Environment::Sky { zenith, horizon, ground } => {
                // Upper hemisphere mean is (horizon + zenith) / 2.
                (sane(*horizon) + sane(*zenith)) * 0.25 + sane(*ground) * 0.5
            }
        }
    }
}

/// The exact density of the sky mixture at elevation sine `y`. Directions
/// with y exactly 0 belong to the lower part, as in [`Environment::eval`].
#[inline]
fn sky_pdf(p: [f32; 3], y: f32) -> f32 {
    if y > 0.0 {
        p[0] * UNIFORM_HEMISPHERE_PDF + p[1] * y.min(1.0) * FRAC_1_PI
    } else {
        p[2] * UNIFORM_HEMISPHERE_PDF
    }
}
