//! The image metrics of the evaluation, each defined once here: the paper's relative MSE
//! (Sec. 6), its variant on images clipped to [0, 1] (as the public copy of the authors'
//! code computes it), PSNR, SMAPE and SSIM.
//!
//! Every metric takes the estimate `x` first and the reference `y` second (rMSE and SMAPE
//! are not symmetric in the two) and refuses images holding NaN or Inf, so a table never
//! shows a silent NaN. Sums are in f64.

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use dasr::RgbImage;

/// ε of the relative MSE, (x − y)² / (y² + ε): the paper's 0.01.
pub const RMSE_EPSILON: f64 = 0.01;
/// ε of SMAPE, |x − y| / (|x| + |y| + ε).
pub const SMAPE_EPSILON: f64 = 0.01;
/// Side of SSIM's Gaussian window.
pub const SSIM_WINDOW: usize = 11;
/// σ of SSIM's Gaussian window.
pub const SSIM_SIGMA: f64 = 1.5;

fn check_pair(x: &RgbImage, y: &RgbImage) -> Result<()> {
    if (x.width, x.height) != (y.width, y.height) || x.data.len() != y.data.len() {
        return Err(EvalError::Shape(format!(
            "estimate is {}x{}, reference is {}x{}",
            x.width, x.height, y.width, y.height
        )));
    }
    if x.data.is_empty() {
        return Err(EvalError::Shape("metrics of an empty image".into()));
    }
    x.check_finite("estimate")?;
    Ok(y.check_finite("reference")?)
}

fn mean_over(x: &RgbImage, y: &RgbImage, f: impl Fn(f64, f64) -> f64) -> Result<f64> {
    check_pair(x, y)?;
    let s: f64 = x.data.iter().zip(&y.data).map(|(&a, &b)| f(a as f64, b as f64)).sum();
    Ok(s / x.data.len() as f64)
}

/// The paper's relative MSE: the mean over pixels and channels of (x − y)² / (y² + 0.01),
/// on linear (unclipped) values.
pub fn rmse(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    mean_over(x, y, |a, b| (a - b) * (a - b) / (b * b + RMSE_EPSILON))
}

/// The relative MSE of a denoiser split into bias and variance, from its outputs `a` and
/// `b` on two independent renders of the same view: per pixel and channel, the variance
/// part is `(a − b)² / 2` and the bias part `((a + b) / 2 − y)² − (a − b)² / 4`, each weighted
/// by `1 / (y² + 0.01)` as in [`rmse`]. Both are unbiased estimates over the renders' noise,
/// and `bias + variance` is exactly the mean of `rmse(a, y)` and `rmse(b, y)`. A denoiser
/// whose error is mostly bias (over-smoothing) gains little from more samples; one whose error
/// is mostly variance gains from every sample. The reference's own noise adds its squared
/// error to the bias part of every denoiser alike.
pub fn rmse_bias_variance(a: &RgbImage, b: &RgbImage, y: &RgbImage) -> Result<(f64, f64)> {
    check_pair(a, y)?;
    check_pair(b, y)?;
    let n = y.data.len() as f64;
    let (mut bias, mut var) = (0.0f64, 0.0f64);
    for ((&a, &b), &y) in a.data.iter().zip(&b.data).zip(&y.data) {
        let (a, b, y) = (a as f64, b as f64, y as f64);
        let w = 1.0 / (y * y + RMSE_EPSILON);
        let d = a - b;
        let m = 0.5 * (a + b) - y;
        bias += (m * m - 0.25 * d * d) * w;
        var += 0.5 * d * d * w;
    }
    Ok((bias / n, var / n))
}

/// The relative MSE after clipping both images to [0, 1], as the public copy of the
/// authors' code computes it.
pub fn rmse_clipped(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    mean_over(x, y, |a, b| {
        let (a, b) = (a.clamp(0.0, 1.0), b.clamp(0.0, 1.0));
        (a - b) * (a - b) / (b * b + RMSE_EPSILON)
    })
}

/// Mean squared error after clipping both images to [0, 1].
pub fn mse_clipped(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    mean_over(x, y, |a, b| {
        let d = a.clamp(0.0, 1.0) - b.clamp(0.0, 1.0);
        d * d
    })
}

/// The highest PSNR reported: identical images would give +∞, which no table can average
/// and JSON cannot hold, so MSE is floored at 1e-10.
pub const PSNR_MAX_DB: f64 = 100.0;

/// PSNR in dB of the [0, 1]-clipped images (peak 1): 10 log10(1 / MSE), at most
/// [`PSNR_MAX_DB`].
pub fn psnr(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    let mse = mse_clipped(x, y)?;
    Ok(-10.0 * mse.max(1e-10).log10())
}

/// Symmetric mean absolute percentage error: the mean of |x − y| / (|x| + |y| + 0.01) over
/// pixels and channels, on linear values (in [0, 1)).
pub fn smape(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    mean_over(x, y, |a, b| (a - b).abs() / (a.abs() + b.abs() + SMAPE_EPSILON))
}

/// The normalised 11-tap Gaussian of σ = 1.5.
fn gaussian_window() -> [f64; SSIM_WINDOW] {
    let mut g = [0.0; SSIM_WINDOW];
    let c = (SSIM_WINDOW / 2) as f64;
    for (i, v) in g.iter_mut().enumerate() {
        let d = i as f64 - c;
        *v = (-d * d / (2.0 * SSIM_SIGMA * SSIM_SIGMA)).exp();
    }
    let s: f64 = g.iter().sum();
    g.map(|v| v / s)
}

/// Separable Gaussian filter over the valid region: `(w - 10) x (h - 10)` outputs.
fn filter_valid(v: &[f64], w: usize, h: usize, g: &[f64; SSIM_WINDOW]) -> Vec<f64> {
    let (ow, oh) = (w + 1 - SSIM_WINDOW, h + 1 - SSIM_WINDOW);
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        for x in 0..ow {
            rows[y * ow + x] = (0..SSIM_WINDOW).map(|k| g[k] * v[y * w + x + k]).sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            out[y * ow + x] = (0..SSIM_WINDOW).map(|k| g[k] * rows[(y + k) * ow + x]).sum();
        }
    }
    out
}

/// SSIM (Wang et al. 2004) of the [0, 1]-clipped images: Gaussian window 11x11 with
/// σ = 1.5, C1 = 0.01², C2 = 0.03², over the valid region (windows wholly inside the
/// image), averaged over positions and then over the three channels. Images must be at
/// least 11x11.
pub fn ssim(x: &RgbImage, y: &RgbImage) -> Result<f64> {
    check_pair(x, y)?;
    let (w, h) = (x.width as usize, x.height as usize);
    if w < SSIM_WINDOW || h < SSIM_WINDOW {
        return Err(EvalError::Shape(format!("SSIM needs at least {SSIM_WINDOW}x{SSIM_WINDOW} pixels, got {w}x{h}")));
    }
    let (c1, c2) = (0.01f64 * 0.01, 0.03f64 * 0.03);
    let g = gaussian_window();
    let mut total = 0.0;
    for c in 0..3 {
        let a: Vec<f64> = x.plane(c).iter().map(|v| v.clamp(0.0, 1.0) as f64).collect();
        let b: Vec<f64> = y.plane(c).iter().map(|v| v.clamp(0.0, 1.0) as f64).collect();
        let prod = |p: &[f64], q: &[f64]| -> Vec<f64> { p.iter().zip(q).map(|(u, v)| u * v).collect() };
        let (mu_a, mu_b) = (filter_valid(&a, w, h, &g), filter_valid(&b, w, h, &g));
        let (aa, bb, ab) = (
            filter_valid(&prod(&a, &a), w, h, &g),
            filter_valid(&prod(&b, &b), w, h, &g),
            filter_valid(&prod(&a, &b), w, h, &g),
        );
        let mut s = 0.0;
        for i in 0..mu_a.len() {
            let (ma, mb) = (mu_a[i], mu_b[i]);
            let va = aa[i] - ma * ma;
            let vb = bb[i] - mb * mb;
            let cov = ab[i] - ma * mb;
            s += ((2.0 * ma * mb + c1) * (2.0 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
        }
        total += s / mu_a.len() as f64;
    }
    Ok(total / 3.0)
}

/// Per-pixel relative squared error (x − y)² / (y² + 0.01), averaged over the channels:
/// the error map whose mean is [`rmse`].
pub fn rmse_map(x: &RgbImage, y: &RgbImage) -> Result<Vec<f32>> {
    check_pair(x, y)?;
    let m = x.pixels();
    Ok((0..m)
        .map(|i| {
            let s: f64 = (0..3)
                .map(|c| {
                    let (a, b) = (x.data[c * m + i] as f64, y.data[c * m + i] as f64);
                    (a - b) * (a - b) / (b * b + RMSE_EPSILON)
                })
                .sum();
            (s / 3.0) as f32
        })
        .collect())
}

/// Every metric of one image against its reference.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// The paper's relative MSE (unclipped).
    pub rmse: f64,
    /// Relative MSE of the [0, 1]-clipped images.
    pub rmse_clipped: f64,
    /// PSNR in dB of the clipped images.
    pub psnr: f64,
    /// SMAPE.
    pub smape: f64,
    /// SSIM of the clipped images.
    pub ssim: f64,
}

impl Metrics {
    /// All metrics of estimate `x` against reference `y`.
    pub fn compute(x: &RgbImage, y: &RgbImage) -> Result<Metrics> {
        Ok(Metrics {
            rmse: rmse(x, y)?,
            rmse_clipped: rmse_clipped(x, y)?,
            psnr: psnr(x, y)?,
            smape: smape(x, y)?,
            ssim: ssim(x, y)?,
        })
    }

    /// The means of each metric over several images (PSNR averaged in dB, as papers do).
    pub fn mean(all: &[Metrics]) -> Option<Metrics> {
        if all.is_empty() {
            return None;
        }
        let n = all.len() as f64;
        let f = |g: fn(&Metrics) -> f64| all.iter().map(g).sum::<f64>() / n;
        Some(Metrics {
            rmse: f(|m| m.rmse),
            rmse_clipped: f(|m| m.rmse_clipped),
            psnr: f(|m| m.psnr),
            smape: f(|m| m.smape),
            ssim: f(|m| m.ssim),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn img(w: u32, h: u32, f: impl Fn(usize, usize) -> f32) -> RgbImage {
        let m = (w * h) as usize;
        RgbImage::new(w, h, (0..3 * m).map(|i| f(i / m, i % m)).collect()).unwrap()
    }

    fn constant(w: u32, h: u32, v: f32) -> RgbImage {
        img(w, h, |_, _| v)
    }

    /// A deterministic pseudo-random image in [0, scale).
    fn noise(w: u32, h: u32, seed: u64, scale: f32) -> RgbImage {
        img(w, h, |c, i| {
            let mut z = seed ^ ((c as u64) << 40) ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z >> 40) as f32 / (1u64 << 24) as f32) * scale
        })
    }

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b}");
    }

    #[test]
    fn bias_and_variance_add_up_to_the_mean_rmse_and_separate_a_shift_from_noise() {
        let y = constant(64, 64, 0.5);
        // a shifted denoiser with independent noise on each render: bias c², variance σ²
        let (c, sigma) = (0.1f32, 0.2f32);
        let gauss = |seed: u64| {
            let (u1, u2) = (noise(64, 64, seed, 1.0), noise(64, 64, seed + 1, 1.0));
            let v: Vec<f32> = u1
                .data
                .iter()
                .zip(&u2.data)
                .map(|(&a, &b)| {
                    let r = (-2.0 * (a.max(1e-7) as f64).ln()).sqrt() * (std::f64::consts::TAU * b as f64).cos();
                    0.5 + c + sigma * r as f32
                })
                .collect();
            RgbImage::new(64, 64, v).unwrap()
        };
        let (a, b) = (gauss(11), gauss(23));
        let (bias, var) = rmse_bias_variance(&a, &b, &y).unwrap();
        let mean = 0.5 * (rmse(&a, &y).unwrap() + rmse(&b, &y).unwrap());
        close(bias + var, mean, 1e-12 * mean.max(1.0));
        let w = 1.0 / (0.25 + RMSE_EPSILON);
        // 12 288 samples per estimate: a few per cent of statistical error
        close(var, (sigma * sigma) as f64 * w, 0.05 * (sigma * sigma) as f64 * w);
        close(bias, (c * c) as f64 * w, 0.25 * (c * c) as f64 * w);
        // identical outputs have no variance; a denoiser equal to the reference has neither
        assert_eq!(rmse_bias_variance(&a, &a, &y).unwrap().1, 0.0);
        assert_eq!(rmse_bias_variance(&y, &y, &y).unwrap(), (0.0, 0.0));
        assert!(rmse_bias_variance(&a, &constant(32, 64, 0.5), &y).is_err());
    }

    #[test]
    fn rmse_known_values() {
        // (0 - 1)^2 / (1 + 0.01) everywhere.
        close(rmse(&constant(4, 3, 0.0), &constant(4, 3, 1.0)).unwrap(), 1.0 / 1.01, 1e-12);
        // Reference 0: (2 - 0)^2 / 0.01 = 400.
        close(rmse(&constant(4, 3, 2.0), &constant(4, 3, 0.0)).unwrap(), 400.0, 1e-9);
        // Half of the values differ: the mean is half of one difference's error.
        let x = img(2, 1, |_, i| if i == 0 { 1.5 } else { 1.0 });
        close(rmse(&x, &constant(2, 1, 1.0)).unwrap(), 0.5 * 0.25 / 1.01, 1e-9);
    }

    #[test]
    fn rmse_is_relative_and_not_symmetric() {
        let (a, b) = (constant(3, 3, 0.5), constant(3, 3, 2.0));
        assert!(rmse(&a, &b).unwrap() < rmse(&b, &a).unwrap());
        // Scaling both images scales the error only through ε: nearly invariant for bright images.
        let (a10, b10) = (constant(3, 3, 50.0), constant(3, 3, 200.0));
        close(rmse(&a10, &b10).unwrap(), rmse(&constant(3, 3, 0.5), &constant(3, 3, 2.0)).unwrap(), 0.02);
    }

    #[test]
    fn clipped_rmse_ignores_differences_above_one() {
        let (x, y) = (constant(3, 3, 5.0), constant(3, 3, 2.0));
        assert!(rmse(&x, &y).unwrap() > 1.0);
        assert_eq!(rmse_clipped(&x, &y).unwrap(), 0.0);
        // Negative values clip to 0.
        close(rmse_clipped(&constant(3, 3, -1.0), &constant(3, 3, 0.5)).unwrap(), 0.25 / 0.26, 1e-12);
    }

    #[test]
    fn psnr_known_values() {
        // MSE 0.01 -> 20 dB; 0.0001 -> 40 dB.
        close(psnr(&constant(5, 5, 0.1), &constant(5, 5, 0.0)).unwrap(), 20.0, 1e-6); // 0.1 in f32
        close(psnr(&constant(5, 5, 0.51), &constant(5, 5, 0.5)).unwrap(), 40.0, 1e-4);
        assert_eq!(psnr(&constant(5, 5, 0.3), &constant(5, 5, 0.3)).unwrap(), PSNR_MAX_DB);
        // Clipped: values above 1 equal 1.
        assert_eq!(psnr(&constant(5, 5, 3.0), &constant(5, 5, 1.0)).unwrap(), PSNR_MAX_DB);
    }

    #[test]
    fn smape_known_values_and_symmetry() {
        // |1 - 3| / (1 + 3 + 0.01)
        close(smape(&constant(2, 2, 1.0), &constant(2, 2, 3.0)).unwrap(), 2.0 / 4.01, 1e-12);
        let (a, b) = (noise(6, 5, 1, 2.0), noise(6, 5, 2, 2.0));
        close(smape(&a, &b).unwrap(), smape(&b, &a).unwrap(), 1e-12);
        assert_eq!(smape(&a, &a).unwrap(), 0.0);
    }

    #[test]
    fn ssim_of_identical_images_is_one() {
        let a = noise(16, 13, 3, 1.0);
        close(ssim(&a, &a).unwrap(), 1.0, 1e-12);
    }

    #[test]
    fn ssim_of_constant_images_is_the_luminance_term() {
        // No variance: SSIM = (2 μx μy + C1) / (μx² + μy² + C1) exactly.
        let (mx, my) = (0.2f64, 0.6f64);
        let c1 = 1e-4;
        let want = (2.0 * mx * my + c1) / (mx * mx + my * my + c1);
        close(ssim(&constant(12, 11, 0.2), &constant(12, 11, 0.6)).unwrap(), want, 1e-6);
    }

    #[test]
    fn ssim_window_is_gaussian_and_normalised() {
        let g = gaussian_window();
        close(g.iter().sum::<f64>(), 1.0, 1e-15);
        // Ratio of the centre to its neighbour: exp(1 / (2 σ²)).
        close(g[5] / g[4], (1.0f64 / (2.0 * 2.25)).exp(), 1e-12);
        assert_eq!(g[0], g[10]);
    }

    #[test]
    fn ssim_drops_with_noise_and_is_symmetric() {
        let clean = img(24, 24, |c, i| ((i % 24) as f32 / 24.0) * (0.5 + 0.2 * c as f32));
        let noisy = img(24, 24, |c, i| clean.data[c * 576 + i] + (noise(24, 24, 9, 0.4).data[c * 576 + i] - 0.2));
        let very = img(24, 24, |c, i| clean.data[c * 576 + i] + (noise(24, 24, 9, 1.0).data[c * 576 + i] - 0.5));
        let (s1, s2) = (ssim(&noisy, &clean).unwrap(), ssim(&very, &clean).unwrap());
        assert!(s1 < 0.99 && s2 < s1, "{s1} {s2}");
        close(ssim(&noisy, &clean).unwrap(), ssim(&clean, &noisy).unwrap(), 1e-12);
    }

    #[test]
    fn ssim_refuses_small_images() {
        assert!(matches!(ssim(&constant(10, 20, 0.1), &constant(10, 20, 0.1)), Err(EvalError::Shape(_))));
    }

    #[test]
    fn non_finite_values_are_errors_naming_the_pixel() {
        let mut x = constant(4, 3, 0.5);
        x.data[4 * 3 + 5] = f32::NAN; // channel 1, pixel (1, 1)
        let y = constant(4, 3, 0.5);
        for r in [rmse(&x, &y), rmse_clipped(&x, &y), psnr(&x, &y), smape(&x, &y)] {
            match r {
                Err(EvalError::Dasr(dasr::DasrError::NonFinite { buffer, channel: 1, x: 1, y: 1, .. })) => {
                    assert_eq!(buffer, "estimate")
                }
                other => panic!("expected NonFinite, got {other:?}"),
            }
        }
        let mut y = constant(4, 3, 0.5);
        y.data[0] = f32::INFINITY;
        assert!(
            matches!(rmse(&constant(4, 3, 0.5), &y), Err(EvalError::Dasr(dasr::DasrError::NonFinite { ref buffer, .. })) if buffer == "reference")
        );
    }

    #[test]
    fn sizes_must_match() {
        assert!(matches!(rmse(&constant(4, 3, 0.5), &constant(3, 4, 0.5)), Err(EvalError::Shape(_))));
    }

    #[test]
    fn error_map_mean_is_rmse() {
        let (a, b) = (noise(7, 5, 4, 3.0), noise(7, 5, 5, 3.0));
        let map = rmse_map(&a, &b).unwrap();
        close(map.iter().map(|&v| v as f64).sum::<f64>() / map.len() as f64, rmse(&a, &b).unwrap(), 1e-5);
    }

    proptest! {
        #[test]
        fn metrics_are_in_range(seed_a in 0u64..1000, seed_b in 0u64..1000, scale in 0.01f32..4.0) {
            let (a, b) = (noise(12, 12, seed_a, scale), noise(12, 12, seed_b + 1000, scale));
            let m = Metrics::compute(&a, &b).unwrap();
            prop_assert!(m.rmse >= 0.0 && m.rmse_clipped >= 0.0 && m.rmse_clipped.is_finite());
            prop_assert!((0.0..1.0).contains(&m.smape));
            prop_assert!(m.ssim <= 1.0 + 1e-12 && m.ssim >= -1.0);
            prop_assert!(m.psnr > 0.0);
            // Clipping to [0, 1] never increases the error of a reference inside [0, 1].
            let bc = b.clipped();
            prop_assert!(rmse_clipped(&a, &bc).unwrap() <= rmse(&a, &bc).unwrap() + 1e-12);
            // Identity.
            prop_assert_eq!(rmse(&a, &a).unwrap(), 0.0);
            prop_assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-9);
        }
    }
}
