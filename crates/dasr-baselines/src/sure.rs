//! SURE-based adaptive sampling (Li, Wu and Chuang 2012), from a 1-spp (or
//! few-spp) render.
//!
//! 1. Filter the colour with cross-bilateral filters of several spatial
//!    bandwidths (guided by albedo, normal and depth).
//! 2. For each filter F, Stein's unbiased risk estimate of its per-pixel MSE,
//!    per channel: `SURE = (F(y) − y)² + 2 σ² ∂F/∂y − σ²`, with σ² the
//!    variance of the pixel's mean (from its 4x4 patch at 1 spp, from its own
//!    samples at 2 or more) and ∂F/∂y the filter's normalised self-weight.
//! 3. Per pixel keep the filter with the smallest estimate; its estimated
//!    *relative* error, `Σ_c max(SURE_c, 0) / (F_c² + ε)`, is the density.
//! 4. Smooth that noisy density with another cross-bilateral filter, then
//!    distribute the budget (see [`crate::budget`]).

use glam::Vec3;

use crate::bilateral::{cross_bilateral, BilateralParams, Guide};
use crate::budget::distribute;
use crate::error::Result;
use crate::input::InitialRender;
use crate::variance::RELATIVE_EPSILON;

/// Relative errors below this are rounding noise and count as zero (f32
/// rounding of a filtered constant gives relative errors near 1e-14).
pub const ROUNDING_FLOOR: f32 = 1e-9;

/// Parameters of the SURE sampler.
#[derive(Clone, Debug, PartialEq)]
pub struct SureConfig {
    /// Spatial bandwidths of the candidate filters, in pixels.
    pub spatial_sigmas: Vec<f32>,
    /// Feature bandwidths of the candidate filters (their spatial one is ignored).
    pub features: BilateralParams,
    /// The filter that smooths the density map.
    pub smoothing: BilateralParams,
}

/// The tuned setting: filters of 1, 2 and 4 pixels, feature bandwidths twice
/// [`BilateralParams::spatial`]'s (albedo 0.2, normal 0.5, ln-depth 0.1), the map smoothed
/// over 4 pixels. Chosen on the validation views from a grid of 27 settings (filter sets
/// {0.5-2, 1-4, 1-8}, smoothing {1, 2, 4}, feature bandwidths x{0.5, 1, 2}) by the loss of
/// the stage-1 denoiser, which was trained on random maps and so favours no strategy
/// (the probe `crates/dasr-train/examples/baseline_tuning.rs`, at commit 5139f2d): 0.0716 against 0.0810
/// for the first setting (smoothing 2, default features) and 0.0686 for uniform.
impl Default for SureConfig {
    fn default() -> Self {
        let f = BilateralParams::spatial(0.0);
        let features = BilateralParams {
            sigma_spatial: 0.0,
            sigma_albedo: 2.0 * f.sigma_albedo,
            sigma_normal: 2.0 * f.sigma_normal,
            sigma_depth: 2.0 * f.sigma_depth,
        };
        SureConfig {
            spatial_sigmas: vec![1.0, 2.0, 4.0],
            features,
            smoothing: BilateralParams { sigma_spatial: 4.0, ..features },
        }
    }
}

/// SURE's per-pixel result.
#[derive(Clone, Debug)]
pub struct SureEstimate {
    /// The best filter's output at each pixel.
    pub filtered: Vec<Vec3>,
    /// The best filter's SURE per channel (may be slightly negative: it is
    /// an unbiased estimate, not a bound).
    pub sure: Vec<Vec3>,
    /// Index into `spatial_sigmas` of the best filter.
    pub best: Vec<u8>,
}

/// SURE of one filter output `f` with self-weights `s`, input `y`, noise variance `var`.
pub fn sure(f: Vec3, y: Vec3, self_weight: f32, var: Vec3) -> Vec3 {
    (f - y) * (f - y) + 2.0 * var * self_weight - var
}

/// Steps 1–3: the best filter per pixel and its SURE.
pub fn sure_estimate(input: &InitialRender, cfg: &SureConfig) -> SureEstimate {
    let guide = Guide::new(input.width, input.height, &input.albedo, &input.normal, &input.depth, &cfg.features);
    let var = input.variance_of_mean();
    let values: Vec<[f32; 3]> = input.color.iter().map(|c| c.to_array()).collect();
    let m = input.pixels();
    let mut best =
        SureEstimate { filtered: vec![Vec3::ZERO; m], sure: vec![Vec3::splat(f32::INFINITY); m], best: vec![0; m] };
    let mut best_total = vec![f32::INFINITY; m];
    for (k, &sigma) in cfg.spatial_sigmas.iter().enumerate() {
        let (filtered, selfw) = cross_bilateral(&values, &guide, sigma);
        for p in 0..m {
            let f = Vec3::from_array(filtered[p]);
            let s = sure(f, input.color[p], selfw[p], var[p]);
            let total = s.x + s.y + s.z;
            if total < best_total[p] {
                best_total[p] = total;
                best.filtered[p] = f;
                best.sure[p] = s;
                best.best[p] = k as u8;
            }
        }
    }
    best
}

/// Step 3–4: the smoothed relative-error density.
pub fn sure_density(input: &InitialRender, cfg: &SureConfig) -> Vec<f32> {
    let est = sure_estimate(input, cfg);
    let raw: Vec<[f32; 1]> = est
        .sure
        .iter()
        .zip(&est.filtered)
        .map(|(s, f)| {
            let rel = s.max(Vec3::ZERO) / (*f * *f + Vec3::splat(RELATIVE_EPSILON));
            let d = rel.x + rel.y + rel.z;
            // Below ROUNDING_FLOOR the estimate is f32 rounding of (F(y) − y)²
            // on a noise-free image, not error.
            [if d.is_finite() && d > ROUNDING_FLOOR { d } else { 0.0 }]
        })
        .collect();
    let guide = Guide::new(input.width, input.height, &input.albedo, &input.normal, &input.depth, &cfg.smoothing);
    let (smooth, _) = cross_bilateral(&raw, &guide, cfg.smoothing.sigma_spatial);
    smooth.into_iter().map(|[d]| d.max(0.0)).collect()
}

/// The SURE sampler: `budget` additional spp on average. A noise-free input
/// (zero estimated error everywhere) gives the uniform map.
pub fn sure_map(input: &InitialRender, budget: u32, cfg: &SureConfig, cap: Option<u32>) -> Result<Vec<u32>> {
    distribute(&sure_density(input, cfg), budget as u64 * input.pixels() as u64, cap)
}
