//! The sampling map's regression target under [`crate::profile::MapObjective::DenoiserError`]:
//! logits whose Eq. 1 map spends the additional samples where the denoiser's error is.
//!
//! `cargo xtask oracle-map` measured, on the test views with the shipped denoiser, that maps
//! built from the denoiser's own per-pixel relative error on a uniform 4-spp render (another
//! draw), box-blurred by 2 pixels, to the power 1, mixed with a quarter of uniform, reach
//! 0.80 of uniform sampling's rMSE, where the map trained end to end through the renderer
//! gradient reached 0.91. The network sees only the 1-spp input, as before; in training the
//! target is computed from the simulator's uniform render of the same patch, the live
//! denoiser and the reference:
//!
//! ```text
//! e(p) = mean_c (D(p, c) - I_ref(p, c))^2 / (I_ref(p, c)^2 + 0.01)      (Table 1's metric)
//! r(p) = blur(e)(p)^power / mean_q blur(e)(q)^power                    (1 where the mean is 0)
//! t(p) = log(uniform + (1 - uniform) r(p))                              (Eq. 1 of t gives that map)
//! x(p) = B tanh((t(p) - mean_q t(q)) / B)                               (the network's own centring and bound)
//! ```
//!
//! It knows nothing about networks: images in, logits out.

use dasr_nn::networks::LOGIT_BOUND;

/// Per-pixel relative squared error of `prediction` (linear RGB, planar `3 x h x w`) against
/// `reference`, averaged over the channels.
pub fn per_pixel_error(prediction: &[f32], reference: &[f32], hw: usize) -> Vec<f32> {
    (0..hw)
        .map(|i| {
            (0..3)
                .map(|c| {
                    let (a, b) = (prediction[c * hw + i] as f64, reference[c * hw + i] as f64);
                    (a - b) * (a - b) / (b * b + 0.01)
                })
                .sum::<f64>() as f32
                / 3.0
        })
        .collect()
}

/// Box blur of radius `r` (clamped at the borders: each pixel averages the window's pixels
/// inside the image).
pub fn box_blur(v: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    if r == 0 {
        return v.to_vec();
    }
    let mut rows = vec![0.0f32; v.len()];
    for y in 0..h {
        for x in 0..w {
            let (lo, hi) = (x.saturating_sub(r), (x + r + 1).min(w));
            rows[y * w + x] = v[y * w + lo..y * w + hi].iter().sum::<f32>() / (hi - lo) as f32;
        }
    }
    let mut out = vec![0.0f32; v.len()];
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(r), (y + r + 1).min(h));
        for x in 0..w {
            out[y * w + x] = (lo..hi).map(|yy| rows[yy * w + x]).sum::<f32>() / (hi - lo) as f32;
        }
    }
    out
}

/// The target logits of one image (`h x w`) from its per-pixel error (module docs).
pub fn target_logits(error: &[f32], w: usize, h: usize, power: f32, uniform: f32, blur: usize) -> Vec<f32> {
    let shaped: Vec<f64> =
        box_blur(error, w, h, blur).iter().map(|&e| (e.max(0.0) as f64).powf(power as f64)).collect();
    let mean = shaped.iter().sum::<f64>() / shaped.len().max(1) as f64;
    let u = uniform as f64;
    let t: Vec<f64> = shaped
        .iter()
        .map(|&s| {
            let r = if mean > 0.0 && mean.is_finite() { s / mean } else { 1.0 };
            (u + (1.0 - u) * r).max(1e-12).ln()
        })
        .collect();
    let centre = t.iter().sum::<f64>() / t.len().max(1) as f64;
    let b = LOGIT_BOUND as f64;
    t.iter().map(|&v| (b * ((v - centre) / b).tanh()) as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_is_centred_bounded_and_follows_the_error() {
        let (w, h) = (8, 6);
        let error: Vec<f32> = (0..w * h).map(|i| if i % w < 3 { 0.5 } else { 0.01 }).collect();
        let t = target_logits(&error, w, h, 1.0, 0.25, 0);
        let mean = t.iter().map(|&v| v as f64).sum::<f64>() / t.len() as f64;
        assert!(mean.abs() < 0.05, "{mean}");
        assert!(t.iter().all(|v| v.abs() < LOGIT_BOUND));
        assert!(t[0] > t[w - 1], "more error, larger logit");
        // Eq. 1 of the unbounded t gives u + (1 - u) e / mean(e); the bound is B tanh(. / B)
        // of the centred value.
        let small: Vec<f32> = (0..w * h).map(|i| if i == 0 { 0.02 } else { 0.01 }).collect();
        let t = target_logits(&small, w, h, 1.0, 0.25, 0);
        let m = small.iter().map(|&v| v as f64).sum::<f64>() / small.len() as f64;
        let raw: Vec<f64> = small.iter().map(|&e| (0.25 + 0.75 * e as f64 / m).ln()).collect();
        let c = raw.iter().sum::<f64>() / raw.len() as f64;
        let b = LOGIT_BOUND as f64;
        for (got, r) in t.iter().zip(&raw) {
            let want = b * ((r - c) / b).tanh();
            assert!((*got as f64 - want).abs() < 1e-5, "{got} {want}");
        }
    }

    #[test]
    fn no_error_anywhere_or_equal_error_gives_the_uniform_map() {
        for e in [0.0f32, 0.3] {
            let t = target_logits(&[e; 20], 5, 4, 1.0, 0.25, 2);
            assert!(t.iter().all(|&v| v.abs() < 1e-6 && v.is_finite()), "{t:?}");
        }
        // A huge firefly stays finite and bounded.
        let mut e = vec![0.0f32; 16];
        e[5] = 1e30;
        let t = target_logits(&e, 4, 4, 1.0, 0.0, 0);
        assert!(t.iter().all(|v| v.is_finite() && v.abs() <= LOGIT_BOUND), "{t:?}");
    }

    #[test]
    fn blur_preserves_constants_and_spreads_a_peak() {
        assert_eq!(box_blur(&[2.0; 12], 4, 3, 1), vec![2.0; 12]);
        let mut v = vec![0.0f32; 25];
        v[12] = 9.0;
        let b = box_blur(&v, 5, 5, 1);
        assert!((b[12] - 1.0).abs() < 1e-6 && (b[6] - 1.0).abs() < 1e-6 && b[0] == 0.0, "{b:?}");
        let e = per_pixel_error(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6], 2);
        assert!((e[0] - 100.0 / 3.0).abs() < 1e-3 && e[1] == 0.0, "{e:?}");
    }
}
