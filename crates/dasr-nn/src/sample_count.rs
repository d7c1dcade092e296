//! The per-pixel sample count as a denoiser input channel.
//!
//! A denoiser that cannot see how many samples each pixel holds must guess how far to
//! trust it; under an adaptive map the count differs from pixel to pixel. An architecture
//! with `IN = CHANNELS + 1` ([`crate::Architecture::IN`]) takes, after the 11 buffers, the
//! channel [`spp_feature`]`(s) = log2(s) / `[`SPP_FEATURE_SCALE`] of the total count `s`
//! (initial sample included, s >= 1): 0 at 1 spp, 1 at 64 spp.
//!
//! In stages 2 and 3 the count is the sampling map's output, so the map's gradient has a
//! second path beside the renderer gradient: through this channel, `d feature / d s =
//! 1 / (s ln 2 · SPP_FEATURE_SCALE)` at the rounded count (rounding passed through, as in
//! the renderer gradient). [`with_spp_channel`] builds that input with both paths taped.

use dfdx::prelude::*;

use crate::concat::concat_taped;
use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap, Tensor4};
use crate::preprocess::CHANNELS;

/// Index of the sample-count channel in a denoiser input that has one.
pub const SPP_CHANNEL: usize = CHANNELS;

/// log2 of the count this channel maps to 1 (64 spp).
pub const SPP_FEATURE_SCALE: f32 = 6.0;

/// The channel's value for a total count `s` (clamped to s >= 1).
pub fn spp_feature(s: f32) -> f32 {
    s.max(1.0).log2() / SPP_FEATURE_SCALE
}

/// Appends the sample-count channel to raw buffers `n x 11 x h x w`: `totals[i * h * w + p]`
/// is pixel p's total count in image i.
pub fn append_spp_channel(buffers: &[f32], n: usize, h: usize, w: usize, totals: &[u32]) -> Result<Vec<f32>> {
    let hw = h * w;
    if buffers.len() != n * CHANNELS * hw || totals.len() != n * hw {
        return Err(NnError::shape(
            "buffers and sample counts",
            format!("{n} x {CHANNELS} x {h} x {w} and {n} x {h} x {w}"),
            &[buffers.len(), totals.len()],
        ));
    }
    let mut out = Vec::with_capacity(n * (CHANNELS + 1) * hw);
    for i in 0..n {
        out.extend_from_slice(&buffers[i * CHANNELS * hw..][..CHANNELS * hw]);
        out.extend(totals[i * hw..][..hw].iter().map(|&s| spp_feature(s as f32)));
    }
    Ok(out)
}

/// [`spp_feature`]`(1 + a)` of a map of additional samples `a` (`n x 1 x h x w`), with
/// gradient `1 / ((1 + a) ln 2 · SPP_FEATURE_SCALE)`.
pub fn spp_feature_of_additional<T: Tape<f32, Cpu>>(additional: FeatureMap<T>) -> Result<FeatureMap<T>> {
    let [_, c, _, _] = additional.shape();
    if c != 1 {
        return Err(NnError::shape("additional samples", "N x 1 x H x W", &additional.shape()));
    }
    let shape = additional.shape();
    let (data, _, grad, tape) = additional.into_parts();
    let out: Vec<f32> = data.iter().map(|&a| spp_feature(1.0 + a)).collect();
    let scale = 1.0 / (std::f32::consts::LN_2 * SPP_FEATURE_SCALE);
    let wants = grad.is_some();
    let len = data.len();
    Ok(unary_op(grad, tape, out, shape, wants, move |dy, dx| {
        if let Some(dx) = dx {
            dx.accumulate(len, |d| {
                for ((d, g), &a) in d.iter_mut().zip(dy).zip(data.iter()) {
                    // s >= 1: the clamp of spp_feature is inactive for a >= 0
                    if a >= 0.0 {
                        *d += g * scale / (1.0 + a);
                    }
                }
            })
        }
    }))
}

/// The denoiser input of stages 2 and 3: the rendered buffers `n x 11 x h x w` (taped, by
/// the renderer gradient) and the sample-count channel of `additional` (`n x 1 x h x w`,
/// the same samples tensor, taped by the sampling map), so the loss reaches the map
/// through both.
pub fn with_spp_channel<T: Tape<f32, Cpu>>(image: Tensor4<T>, additional: Tensor4<T>) -> Result<Tensor4<T>> {
    let dev = image.device().clone();
    let a = FeatureMap::from_tensor(image, true);
    let s = spp_feature_of_additional(FeatureMap::from_tensor(additional, true))?;
    concat_taped(a, s)?.into_tensor(&dev)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::*;

    #[test]
    fn the_feature_is_0_at_1_spp_and_1_at_64() {
        assert_eq!(spp_feature(1.0), 0.0);
        assert!((spp_feature(64.0) - 1.0).abs() < 1e-6);
        assert_eq!(spp_feature(0.0), 0.0);
        let b = vec![0.5f32; 2 * 11 * 4];
        let x = append_spp_channel(&b, 2, 2, 2, &[1, 2, 4, 8, 16, 32, 64, 1]).unwrap();
        assert_eq!(x.len(), 2 * 12 * 4);
        assert_eq!(&x[44..48], &[0.0, 1.0 / 6.0, 2.0 / 6.0, 3.0 / 6.0]);
        assert!(append_spp_channel(&b, 2, 2, 2, &[1; 7]).is_err());
    }

    #[test]
    fn the_feature_gradient_matches_finite_differences() {
        let (n, h, w) = (2, 3, 4);
        let x: Vec<f32> = values(n * h * w, 9).iter().map(|v| (v + 1.0) * 20.0).collect();
        let r = |i: usize| ((i * 7) % 5) as f32 - 2.0;
        let (y, _, dx) = grad_through(x.clone(), [n, 1, h, w], r, |f| spp_feature_of_additional(f).unwrap());
        let f = |v: &[f64]| -> Vec<f64> { v.iter().map(|a| (1.0 + a).log2() / 6.0).collect() };
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        assert_close(&y, &f(&x64), 1e-6, "y");
        let r64: Vec<f64> = (0..y.len()).map(|i| r(i) as f64).collect();
        assert_close(&dx, &fd_grad(&x, &r64, f), 1e-4, "dx");
    }

    #[test]
    fn both_inputs_of_the_taped_channel_receive_their_gradients() {
        let dev = Cpu::default();
        let (n, h, w) = (1, 2, 3);
        let img: Tensor4 = dev.tensor_from_vec(values(n * 11 * h * w, 1), (n, 11, h, w));
        let add: Tensor4 = dev.tensor_from_vec(vec![0.0, 1.0, 3.0, 7.0, 15.0, 63.0], (n, 1, h, w));
        let y = with_spp_channel(img.leaky_trace(), add.leaky_trace()).unwrap();
        assert_eq!(*y.shape(), (n, 12, h, w));
        let g = y.sum().backward();
        assert!(g.get(&img).as_vec().iter().all(|&v| v == 1.0));
        let ga = g.get(&add).as_vec();
        for (a, d) in [0.0f32, 1.0, 3.0, 7.0, 15.0, 63.0].iter().zip(&ga) {
            let want = 1.0 / ((1.0 + a) * std::f32::consts::LN_2 * 6.0);
            assert!((d - want).abs() < 1e-6, "{d} vs {want}");
        }
    }
}
