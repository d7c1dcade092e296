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

/// e^x for x <= 0 (clamped below at -87), in a form the compiler
/// vectorises: 2^(x log2 e) split into an integer part (put in the exponent
/// bits) and a fraction (a degree-5 polynomial). Relative error < 2e-7.
#[inline(always)]
pub fn exp_neg(x: f32) -> f32 {
    let t = (x.max(-87.0)) * std::f32::consts::LOG2_E;
    let i = t.floor();
    let f = t - i;
    // 2^f on [0, 1): minimax polynomial.
    let p = 1.0
        + f * (std::f32::consts::LN_2
            + f * (0.240_226_5 + f * (0.055_504_11 + f * (0.009_618_129 + f * (0.001_333_355 + f * 0.000_154_035_3)))));
    f32::from_bits(((i as i32 + 127) as u32) << 23) * p
}

/// Filters `C`-channel values with the guide. Returns the filtered values
/// and each pixel's normalised self-weight `w_pp / Σ_q w_pq` (the filter's
/// derivative with respect to its own input).
///
/// Loop order: for each output row, for each window offset (dx, dy), over
/// every pixel of the row at once — contiguous in x, so the feature
/// distance, the exponential and the accumulation vectorise. Each output is
/// accumulated in a fixed offset order, independent of the thread count.
pub fn cross_bilateral<const C: usize>(
    values: &[[f32; C]],
    guide: &Guide,
    sigma_spatial: f32,
) -> (Vec<[f32; C]>, Vec<f32>) {
    let (w, h) = (guide.width as usize, guide.height as usize);
    assert_eq!(values.len(), guide.features.len(), "one value per guide pixel");
    if sigma_spatial <= 0.0 {
        return (values.to_vec(), vec![1.0; values.len()]);
    }
    let r = (2.0 * sigma_spatial).ceil() as isize;
    // Planar features and values, so rows are contiguous slices.
    let m = w * h;
    let mut planes = vec![0.0f32; 7 * m];
    for (p, f) in guide.features.iter().enumerate() {
        for k in 0..7 {
            planes[k * m + p] = f[k];
        }
    }
    let mut vplanes = vec![0.0f32; C * m];
    for (p, v) in values.iter().enumerate() {
        for c in 0..C {
            vplanes[c * m + p] = v[c];
        }
    }
    let inv2s2 = 1.0 / (2.0 * sigma_spatial * sigma_spatial);
    let rows: Vec<(Vec<[f32; C]>, Vec<f32>)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut acc = vec![0.0f32; C * w];
            let mut wsum = vec![0.0f32; w];
            let mut d = vec![0.0f32; w];
            for dy in -r..=r {
                let yy = y as isize + dy;
                if yy < 0 || yy >= h as isize {
                    continue;
                }
                let yy = yy as usize;
                for dx in -r..=r {
                    let spatial = (-((dx * dx + dy * dy) as f32) * inv2s2).exp();
                    // Output pixels x whose neighbour x + dx is inside the row.
                    let (x0, x1) = ((-dx).max(0), w as isize - dx.max(0));
                    if x0 >= x1 {
                        continue;
                    }
                    let (x0, x1) = (x0 as usize, x1 as usize);
                    let n = x1 - x0;
                    let q0 = (x0 as isize + dx) as usize;
                    let dd = &mut d[x0..x1];
                    dd.fill(0.0);
                    for k in 0..7 {
                        let plane = &planes[k * m..(k + 1) * m];
                        let fp = &plane[y * w + x0..y * w + x1];
                        let fq = &plane[yy * w + q0..yy * w + q0 + n];
                        for i in 0..n {
                            let t = fp[i] - fq[i];
                            dd[i] += t * t;
                        }
                    }
                    for i in 0..n {
                        dd[i] = spatial * exp_neg(-0.5 * dd[i]);
                    }
                    let ws = &mut wsum[x0..x1];
                    for i in 0..n {
                        ws[i] += dd[i];
                    }
                    for c in 0..C {
                        let vq = &vplanes[c * m + yy * w + q0..c * m + yy * w + q0 + n];
                        let a = &mut acc[c * w + x0..c * w + x1];
                        for i in 0..n {
                            a[i] += dd[i] * vq[i];
                        }
                    }
                }
            }
            // The centre tap has weight 1, so wsum >= 1.
            let out = (0..w)
                .map(|x| {
                    let mut o = [0.0f32; C];
                    for c in 0..C {
                        o[c] = acc[c * w + x] / wsum[x];
                    }
                    o
                })
                .collect();
            let selfw = wsum.iter().map(|&s| 1.0 / s).collect();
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
