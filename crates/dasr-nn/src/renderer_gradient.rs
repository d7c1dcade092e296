//! The renderer gradient (Sec. 4.2, Eq. 8): a differentiable stand-in for the renderer.
//!
//! Forward: the caller's renderer (the simulator's combiner, in training) renders an image
//! for the total per-pixel sample counts s = 1 + additional (the initial sample counts).
//! Backward, with I_inf the converged reference:
//!
//! ```text
//! dL/ds(p) = sum_c dL/dI_c(p) * (I_inf,c(p) - I_s,c(p)) / s(p)          s(p) >= 1
//! ```
//!
//! This crate knows nothing of scenes or the simulator: the renderer is any closure.

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::Tensor4;
use crate::sampling_map::SamplingMap;

/// Renders a batch for the given total samples per pixel (`n * h * w`, each >= 1) and returns
/// `n * c * h * w` values, NCHW. The first channels are the colour that the gradient flows
/// through; any further channels (auxiliary buffers) pass through without gradient.
pub trait Renderer {
    /// Renders the batch.
    fn render(&mut self, total_samples: &[u32]) -> Vec<f32>;
}

impl<F: FnMut(&[u32]) -> Vec<f32>> Renderer for F {
    fn render(&mut self, total_samples: &[u32]) -> Vec<f32> {
        self(total_samples)
    }
}

/// Renders the image for `map` through `renderer`, as a differentiable function of the
/// `additional` sample tensor returned by [`crate::sampling_map::sampling_map`].
///
/// `converged` is I_inf, `n x c x h x w`; the renderer must return `n x (c + aux) x h x w`
/// values (`out_channels = c + aux`); gradient flows through the first `c` channels.
pub fn renderer_gradient<T: Tape<f32, Cpu>>(
    additional: Tensor4<T>,
    map: &SamplingMap,
    converged: &Tensor4,
    out_channels: usize,
    renderer: &mut dyn Renderer,
) -> Result<Tensor4<T>> {
    renderer_gradient_clipped(additional, map, converged, out_channels, renderer, f32::INFINITY)
}

/// [`renderer_gradient`] with fireflies clipped in the backward pass: the rendered value
/// enters Eq. 8 as `min(I_s, firefly_ratio * I_inf)`, so a pixel whose estimate is more
/// than `firefly_ratio` times its converged value reads as converged rather than as
/// "far too bright: add samples". The forward image is unchanged.
///
/// Why: Eq. 8 is exact in expectation for the image, but the loss works in log space and
/// path-tracing noise is heavy-tailed, and there every firefly asks for more samples where
/// more samples raise the expected log-space loss. Measured along a line of maps on the
/// validation views (`dasr-train`'s `oracle_map` example), the paper's estimate of
/// the loss's slope stays negative where the true loss has turned up; with
/// `firefly_ratio = 2` it turns positive close to the true minimum and is about twice the
/// true slope near the uniform map (the factor Stein's lemma gives for Gaussian noise,
/// which the softmax of Eq. 1 cancels). `f32::INFINITY` is the paper's gradient.
pub fn renderer_gradient_clipped<T: Tape<f32, Cpu>>(
    additional: Tensor4<T>,
    map: &SamplingMap,
    converged: &Tensor4,
    out_channels: usize,
    renderer: &mut dyn Renderer,
    firefly_ratio: f32,
) -> Result<Tensor4<T>> {
    if firefly_ratio.is_nan() || firefly_ratio < 1.0 {
        return Err(NnError::invalid("firefly_ratio", format!("must be >= 1 (or infinite), got {firefly_ratio}")));
    }
    let (n, one, h, w) = *additional.shape();
    if one != 1 || [n, h, w] != map.shape {
        return Err(NnError::shape(
            "renderer_gradient samples",
            format!("{} x 1 x {} x {}", map.shape[0], map.shape[1], map.shape[2]),
            &[n, one, h, w],
        ));
    }
    let (cn, c, ch, cw) = *converged.shape();
    if (cn, ch, cw) != (n, h, w) || out_channels < c {
        return Err(NnError::shape(
            "renderer_gradient converged image",
            format!("{n} x C x {h} x {w} with C <= {out_channels}"),
            &[cn, c, ch, cw],
        ));
    }
    let total = map.total_samples();
    let image = renderer.render(&total);
    let hw = h * w;
    if image.len() != n * out_channels * hw {
        return Err(NnError::RendererOutput {
            tensor: "rendered image I_s".into(),
            expected: n * out_channels * hw,
            got: image.len(),
        });
    }
    let dev = additional.device().clone();
    let (s, mut tape) = additional.split_tape();
    let out: Tensor4 = dev.try_tensor_from_vec(image.clone(), (n, out_channels, h, w))?;
    if T::OWNS_TAPE {
        let reference = converged.as_vec();
        let (sg, og) = (s.ghost(), out.ghost());
        tape.add_backward_op(move |grads| {
            let g = grads.get_or_alloc_mut(&og)?.to_vec();
            let ds = grads.get_or_alloc_mut(&sg)?;
            for i in 0..n {
                for p in 0..hw {
                    let mut acc = 0.0f32;
                    for ch in 0..c {
                        let o = (i * out_channels + ch) * hw + p;
                        let r = reference[(i * c + ch) * hw + p];
                        let rendered =
                            if firefly_ratio.is_finite() { image[o].min(firefly_ratio * r) } else { image[o] };
                        acc += g[o] * (r - rendered);
                    }
                    ds[i * hw + p] += acc / total[i * hw + p].max(1) as f32;
                }
            }
            Ok(())
        });
    }
    Ok(out.put_tape(tape))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A synthetic Monte Carlo renderer: pixel p has mean mu[p]; one sample is
    /// mu * Exp(1) (heavy-tailed, like path tracing). Given s samples the pixel's estimate
    /// is their mean.
    fn sample(rng: &mut rand_pcg::Pcg64, mu: f64) -> f64 {
        -mu * (1.0 - rng.gen::<f64>()).ln()
    }

    #[test]
    fn gradient_predicts_the_expected_change_of_loss() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let m = 400;
        let mu: Vec<f64> = (0..m).map(|_| rng.gen_range(0.2..2.0)).collect();
        let add: Vec<u32> = (0..m).map(|_| rng.gen_range(3..15)).collect();
        let map = SamplingMap { shape: [1, 20, 20], additional: add.clone() };
        // Current estimates I_s from s = 1 + additional samples.
        let cur: Vec<f64> = (0..m)
            .map(|p| (0..add[p] + 1).map(|_| sample(&mut rng, mu[p])).sum::<f64>() / (add[p] + 1) as f64)
            .collect();

        let dev = Cpu::default();
        let s: Tensor4 = dev.tensor_from_vec(add.iter().map(|&v| v as f32).collect(), (1, 1, 20, 20));
        let reference: Tensor4 = dev.tensor_from_vec(mu.iter().map(|&v| v as f32).collect(), (1, 1, 20, 20));
        let image: Vec<f32> = cur.iter().map(|&v| v as f32).collect();
        let mut renderer = |t: &[u32]| {
            assert!(t.iter().zip(&add).all(|(a, b)| *a == b + 1));
            image.clone()
        };
        let img = renderer_gradient(s.leaky_trace(), &map, &reference, 1, &mut renderer).unwrap();
        // L = sum_p |I(p) - mu(p)|: the gradient is sign(I - mu) (mu - I_s) / s = -|I_s - mu| / s.
        let sign: Tensor4 =
            dev.tensor_from_vec(cur.iter().zip(&mu).map(|(a, b)| (a - b).signum() as f32).collect(), (1, 1, 20, 20));
        let grad = (img * sign).sum().backward().get(&s).as_vec();

        // Monte Carlo over many draws of one more sample at each pixel: the expected change
        // of L, and of its linearisation sum_p dL/dI(p) * (I_{s+1}(p) - I_s(p)), which is
        // what Eq. 8 models to first order.
        let draws = 4000;
        let (mut pred_far, mut actual_far, mut pred_all, mut linear_all) = (0.0, 0.0, 0.0, 0.0);
        let (mut agree, mut counted) = (0, 0);
        for p in 0..m {
            let st = (add[p] + 1) as f64;
            let l0 = (cur[p] - mu[p]).abs();
            let sgn = (cur[p] - mu[p]).signum();
            let (mut dl, mut dlin) = (0.0, 0.0);
            for _ in 0..draws {
                let next = (st * cur[p] + sample(&mut rng, mu[p])) / (st + 1.0);
                dl += (next - mu[p]).abs() - l0;
                dlin += sgn * (next - cur[p]);
            }
            let (dl, dlin) = (dl / draws as f64, dlin / draws as f64);
            let g = grad[p] as f64;
            assert!(g.is_finite() && g <= 0.0);
            pred_all += g * st / (st + 1.0); // one added sample changes I by 1/(s+1) of the gap
            linear_all += dlin;
            // Far from converged (deviation above two noise widths of the added sample),
            // the loss change is first order and Eq. 8 predicts it.
            if l0 > 2.0 * mu[p] / (st + 1.0) {
                counted += 1;
                agree += usize::from(g.signum() == dl.signum());
                pred_far += g * st / (st + 1.0);
                actual_far += dl;
            }
        }
        assert!(counted > m / 4, "{counted} pixels far from converged");
        assert!(agree as f64 > 0.95 * counted as f64, "sign agrees at {agree} of {counted} pixels");
        let r_lin = pred_all / linear_all;
        assert!((0.9..1.1).contains(&r_lin), "linearised: predicted {pred_all} vs Monte Carlo {linear_all}");
        let r_far = pred_far / actual_far;
        assert!((0.7..1.4).contains(&r_far), "L1 far from converged: predicted {pred_far} vs Monte Carlo {actual_far}");
    }

    #[test]
    fn clipping_only_changes_fireflies() {
        let dev = Cpu::default();
        let map = SamplingMap { shape: [1, 1, 3], additional: vec![1, 1, 1] };
        let s: Tensor4 = dev.tensor_from_vec(vec![1.0; 3], (1, 1, 1, 3));
        let reference: Tensor4 = dev.tensor_from_vec(vec![1.0, 1.0, 1.0], (1, 1, 1, 3));
        // below, a little above, and far above (a firefly: 10x) the converged value
        let mut renderer = |_: &[u32]| vec![0.5f32, 1.5, 10.0];
        let grad = |ratio: f32, r: &mut dyn Renderer| {
            let img = renderer_gradient_clipped(s.leaky_trace(), &map, &reference, 1, r, ratio).unwrap();
            img.sum().backward().get(&s).as_vec()
        };
        let paper = grad(f32::INFINITY, &mut renderer);
        let clipped = grad(2.0, &mut renderer);
        // (I_inf - I_s) / s with s = 2
        assert_eq!(paper, vec![0.25, -0.25, -4.5]);
        assert_eq!(clipped, vec![0.25, -0.25, -0.5], "the firefly reads as 2 I_inf");
        assert!(renderer_gradient_clipped(s.clone(), &map, &reference, 1, &mut renderer, 0.5).is_err());
    }

    #[test]
    fn zero_samples_and_aux_channels_are_safe() {
        let dev = Cpu::default();
        let map = SamplingMap { shape: [1, 2, 2], additional: vec![0; 4] };
        let s: Tensor4 = dev.zeros_like(&(1, 1, 2, 2));
        let reference: Tensor4 = dev.ones_like(&(1, 3, 2, 2));
        let mut renderer = |_: &[u32]| vec![0.5f32; 5 * 4];
        let img = renderer_gradient(s.leaky_trace(), &map, &reference, 5, &mut renderer).unwrap();
        let g = img.sum().backward().get(&s).as_vec();
        // three colour channels, each (1 - 0.5) / 1; the two aux channels add nothing
        assert!(g.iter().all(|&v| (v - 1.5).abs() < 1e-6), "{g:?}");
        let mut bad = |_: &[u32]| vec![0.0f32; 3];
        assert!(matches!(
            renderer_gradient(s.clone(), &map, &reference, 5, &mut bad),
            Err(NnError::RendererOutput { .. })
        ));
    }
}
