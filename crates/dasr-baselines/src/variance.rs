//! Variance-based adaptive sampling (Lee, Redner and Uselton 1985) at low
//! sample counts: with one sample per pixel there is no per-pixel variance,
//! so it is estimated over the 4x4 patch around each pixel, as the paper does.
//!
//! The patch of pixel (x, y) is columns x−1 … x+2 and rows y−1 … y+2 (an even
//! window cannot be centred; it is clipped at the image border). The
//! variance is the unbiased sample variance of the patch's values, computed
//! in two passes in f64 so that fireflies do not cancel it away.
//!
//! Choice of density (documented, configurable, measured): by default the map
//! is proportional to the *absolute* variance of *luminance*. On 24
//! procedural test scenes at 128x128 (1 spp + 3 adaptive, no denoiser;
//! the probe `crates/dasr-baselines/examples/compare_maps.rs 24 128`, at commit 5139f2d)
//! the geometric mean of per-scene rMSE relative to uniform was 0.564 for
//! absolute luminance, 0.656 relative RGB, 0.659 absolute RGB and 0.673
//! relative luminance, and absolute luminance also had the lowest mean rMSE
//! (0.32 against 0.44–0.75): relative variance spends the budget in dark
//! regions and leaves fireflies in bright ones under-sampled. The ranking
//! with each method's own denoiser is re-checked by `reproduce-table1`.

use glam::Vec3;
use rayon::prelude::*;

use crate::budget::distribute;
use crate::error::Result;
use crate::input::{luminance, InitialRender};

/// ε of relative variance (the rMSE's ε).
pub const RELATIVE_EPSILON: f32 = 0.01;

/// Unbiased variance over each pixel's 4x4 patch, one channel.
pub fn patch_variance(values: &[f32], width: u32, height: u32) -> Vec<f32> {
    let (w, h) = (width as i64, height as i64);
    (0..values.len())
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i as i64 % w, i as i64 / w);
            let (x0, x1, y0, y1) = ((x - 1).max(0), (x + 2).min(w - 1), (y - 1).max(0), (y + 2).min(h - 1));
            let mut n = 0.0f64;
            let mut sum = 0.0f64;
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    sum += values[(yy * w + xx) as usize] as f64;
                    n += 1.0;
                }
            }
            if n < 2.0 {
                return 0.0;
            }
            let mean = sum / n;
            let mut ss = 0.0f64;
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    let d = values[(yy * w + xx) as usize] as f64 - mean;
                    ss += d * d;
                }
            }
            (ss / (n - 1.0)) as f32
        })
        .collect()
}

/// 4x4-patch variance of each colour channel.
pub fn patch_variance3(color: &[Vec3], width: u32, height: u32) -> Vec<Vec3> {
    let ch = |k: usize| patch_variance(&color.iter().map(|c| c[k]).collect::<Vec<_>>(), width, height);
    let (r, g, b) = (ch(0), ch(1), ch(2));
    (0..color.len()).map(|i| Vec3::new(r[i], g[i], b[i])).collect()
}

/// How the variance sampler turns variance into density.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VarianceConfig {
    /// Divide by `mean² + ε` (relative variance) rather than use it as is.
    pub relative: bool,
    /// Sum the three channels' variances rather than use luminance.
    pub per_channel: bool,
}

/// Relative, per-channel variance: on the validation views the stage-1 denoiser's loss
/// was 0.0940 with it, 0.0941 relative luminance, 0.1012 absolute luminance (the first
/// setting; its maps gave one pixel up to 201 additional samples against 73) and 0.0686
/// with uniform (the probe `crates/dasr-train/examples/baseline_tuning.rs`, at commit 5139f2d).
impl Default for VarianceConfig {
    fn default() -> Self {
        VarianceConfig { relative: true, per_channel: true }
    }
}

/// The density of the variance sampler at every pixel (before normalisation).
pub fn variance_density(input: &InitialRender, cfg: VarianceConfig) -> Vec<f32> {
    let (w, h) = (input.width, input.height);
    let lum = input.luminance();
    let mean_lum: Vec<f32> = if input.spp >= 2 { lum.clone() } else { box4(&lum, w, h) };
    let var: Vec<f32> = if cfg.per_channel {
        input.variance_of_mean().iter().map(|v| v.x + v.y + v.z).collect()
    } else if input.spp >= 2 {
        input.sample_variance.iter().map(|&v| luminance(v).max(0.0) / input.spp as f32).collect()
    } else {
        patch_variance(&lum, w, h)
    };
    var.iter()
        .zip(&mean_lum)
        .map(|(&v, &m)| if cfg.relative { v / (m * m + RELATIVE_EPSILON) } else { v })
        .map(|d| if d.is_finite() { d.max(0.0) } else { 0.0 })
        .collect()
}

/// Mean over the same 4x4 patch as [`patch_variance`].
fn box4(values: &[f32], width: u32, height: u32) -> Vec<f32> {
    let (w, h) = (width as i64, height as i64);
    (0..values.len())
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i as i64 % w, i as i64 / w);
            let (mut sum, mut n) = (0.0f64, 0.0f64);
            for yy in (y - 1).max(0)..=(y + 2).min(h - 1) {
                for xx in (x - 1).max(0)..=(x + 2).min(w - 1) {
                    sum += values[(yy * w + xx) as usize] as f64;
                    n += 1.0;
                }
            }
            (sum / n) as f32
        })
        .collect()
}

/// The variance sampler: `budget` additional spp on average, distributed in
/// proportion to [`variance_density`]. Zero variance everywhere gives the
/// uniform map.
pub fn variance_map(input: &InitialRender, budget: u32, cfg: VarianceConfig, cap: Option<u32>) -> Result<Vec<u32>> {
    let density = variance_density(input, cfg);
    distribute(&density, budget as u64 * input.pixels() as u64, cap)
}
