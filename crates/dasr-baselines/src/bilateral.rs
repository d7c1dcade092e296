//! The cross-bilateral filter of SURE-based sampling: a Gaussian in image
//! space times Gaussians in the *guide* features (albedo, normal, log depth),
//! never in the filtered values themselves. Because the weights do not depend
//! on the values, the filter is linear in them and its derivative at a pixel
//! is its normalised self-weight, which is what makes SURE exact.
//!
//! Window: radius ⌈2 σ_s⌉ (σ_s = 0 is the identity). Depth is compared as
//! ln(1 + d), so its bandwidth is relative.

use glam::Vec3;
use rayon::prelude::*;

/// Bandwidths of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BilateralParams {
    /// Spatial standard deviation in pixels (0 = identity).
    pub sigma_spatial: f32,
    /// Standard deviation of albedo differences (RGB distance).
    pub sigma_albedo: f32,
    /// Standard deviation of normal differences.
    pub sigma_normal: f32,
    /// Standard deviation of ln(1 + depth) differences.
    pub sigma_depth: f32,
}

impl BilateralParams {
    /// Spatial bandwidth `sigma_spatial` with the default feature bandwidths.
    pub fn spatial(sigma_spatial: f32) -> Self {
        BilateralParams { sigma_spatial, sigma_albedo: 0.1, sigma_normal: 0.25, sigma_depth: 0.05 }
    }
}

/// The guide features of every pixel, pre-scaled for one set of bandwidths.
#[derive(Clone, Debug)]
pub struct Guide {
    width: u32,
    height: u32,
    features: Vec<[f32; 8]>,
}

impl Guide {
    /// Builds the guide from albedo, normal and depth (each one per pixel).
    pub fn new(width: u32, height: u32, albedo: &[Vec3], normal: &[Vec3], depth: &[f32], p: &BilateralParams) -> Self {
        let inv = |s: f32| if s > 0.0 { 1.0 / s } else { 0.0 };
        let (ia, inn, id) = (inv(p.sigma_albedo), inv(p.sigma_normal), inv(p.sigma_depth));
        let features = (0..albedo.len())
            .map(|i| {
                let (a, n) = (albedo[i] * ia, normal[i] * inn);
                [a.x, a.y, a.z, n.x, n.y, n.z, depth[i].max(0.0).ln_1p() * id, 0.0]
            })
            .collect();
        Guide { width, height, features }
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.height
    }
}

/// Filters `C`-channel values with the guide. Returns the filtered values
/// and each pixel's normalised self-weight `w_pp / Σ_q w_pq` (the filter's
/// derivative with respect to its own input).
pub fn cross_bilateral<const C: usize>(values: &[[f32; C]], guide: &Guide, sigma_spatial: f32) -> (Vec<[f32; C]>, Vec<f32>) {
    let (w, h) = (guide.width as i32, guide.height as i32);
    assert_eq!(values.len(), guide.features.len(), "one value per guide pixel");
    if sigma_spatial <= 0.0 {
        return (values.to_vec(), vec![1.0; values.len()]);
    }
    let r = (2.0 * sigma_spatial).ceil() as i32;
    let side = (2 * r + 1) as usize;
    let spatial: Vec<f32> = (0..side * side)
        .map(|k| {
            let (dx, dy) = ((k % side) as i32 - r, (k / side) as i32 - r);
            (-((dx * dx + dy * dy) as f32) / (2.0 * sigma_spatial * sigma_spatial)).exp()
        })
        .collect();
    let feats = &guide.features;
    let rows: Vec<(Vec<[f32; C]>, Vec<f32>)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut out = Vec::with_capacity(w as usize);
            let mut selfw = Vec::with_capacity(w as usize);
            for x in 0..w {
                let p = (y * w + x) as usize;
                let fp = feats[p];
                let mut acc = [0.0f32; C];
                let mut wsum = 0.0f32;
                for yy in (y - r).max(0)..=(y + r).min(h - 1) {
                    let srow = ((yy - y + r) as usize) * side;
                    for xx in (x - r).max(0)..=(x + r).min(w - 1) {
                        let q = (yy * w + xx) as usize;
                        let fq = &feats[q];
                        let mut d = 0.0f32;
                        for k in 0..7 {
                            let t = fp[k] - fq[k];
                            d += t * t;
                        }
                        let wt = spatial[srow + (xx - x + r) as usize] * (-0.5 * d).exp();
                        wsum += wt;
                        for c in 0..C {
                            acc[c] += wt * values[q][c];
                        }
                    }
                }
                // The centre tap has weight 1, so wsum >= 1.
                for a in acc.iter_mut() {
                    *a /= wsum;
                }
                out.push(acc);
                selfw.push(1.0 / wsum);
            }
            (out, selfw)
        })
        .collect();
    let mut out = Vec::with_capacity(values.len());
    let mut selfw = Vec::with_capacity(values.len());
    for (o, s) in rows {
        out.extend(o);
        selfw.extend(s);
    }
    (out, selfw)
}
