//! A Gaussian blur of the sampling network's logits, as a differentiable op.
//!
//! The render simulator's denoiser is trained (stage 1) on smooth random maps, and a map
//! that changes from pixel to pixel gives it noise of a structure it has not seen: on the
//! validation views, stepping the uniform map's logits against the renderer gradient
//! *raises* the denoiser's loss unless the step is smoothed (`dasr-train`'s `oracle_map`
//! example). The blur makes every map the network can produce smooth on the scale `sigma`.
//!
//! Separable, truncated at 3 sigma, renormalised at the image border by the weights that
//! fall inside it: `y_i = sum_j k(i - j) x_j / Z_i`. The backward pass is the adjoint,
//! `dx_j = sum_i k(i - j) g_i / Z_i`.

use dfdx::prelude::*;
use rayon::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::Tensor4;

pub(crate) fn kernel(sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as usize;
    (0..=2 * r).map(|i| (-((i as f32 - r as f32).powi(2)) / (2.0 * sigma * sigma)).exp()).collect()
}

/// One pass along the rows (`horizontal`) or the columns of every plane; `adjoint` applies
/// the transpose of the normalised blur.
fn blur_pass(x: &[f32], planes: usize, h: usize, w: usize, k: &[f32], horizontal: bool, adjoint: bool) -> Vec<f32> {
    let r = k.len() / 2;
    let len = if horizontal { w } else { h };
    // Z_i: the kernel weights inside the image at position i along the pass
    let z: Vec<f32> = (0..len)
        .map(|i| (0..k.len()).filter(|&t| (i + t).checked_sub(r).is_some_and(|j| j < len)).map(|t| k[t]).sum())
        .collect();
    let tap = |i: usize, t: usize| (i + t).checked_sub(r).filter(|&j| j < len);
    let mut out = vec![0.0; x.len()];
    if w == 0 || h == 0 {
        return out;
    }
    // every output row of every plane in parallel (a map is one plane); each value sums its
    // taps in the order t = 0.. in both directions, so the result does not depend on it
    out.par_chunks_mut(w).take(planes * h).enumerate().for_each(|(row, o)| {
        let (p, y) = (row / h, row % h);
        let plane = &x[p * h * w..(p + 1) * h * w];
        if horizontal {
            let src = &plane[y * w..][..w];
            for (i, o) in o.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (t, &kt) in k.iter().enumerate() {
                    if let Some(j) = tap(i, t) {
                        // forward: y_i = sum_j k x_j / Z_i; adjoint: dx_i = sum_j k g_j / Z_j
                        acc += kt * if adjoint { src[j] / z[j] } else { src[j] };
                    }
                }
                *o = if adjoint { acc } else { acc / z[i] };
            }
        } else {
            for (t, &kt) in k.iter().enumerate() {
                if let Some(j) = tap(y, t) {
                    for (o, &v) in o.iter_mut().zip(&plane[j * w..][..w]) {
                        *o += kt * if adjoint { v / z[j] } else { v };
                    }
                }
            }
            if !adjoint {
                for o in o.iter_mut() {
                    *o /= z[y];
                }
            }
        }
    });
    out
}

pub(crate) fn blur(x: &[f32], planes: usize, h: usize, w: usize, k: &[f32], adjoint: bool) -> Vec<f32> {
    if adjoint {
        // (V H)^T = H^T V^T
        let t = blur_pass(x, planes, h, w, k, false, true);
        blur_pass(&t, planes, h, w, k, true, true)
    } else {
        let t = blur_pass(x, planes, h, w, k, true, false);
        blur_pass(&t, planes, h, w, k, false, false)
    }
}

/// Blurs every plane of `x` (`N x C x H x W`) with a Gaussian of standard deviation
/// `sigma` pixels; `sigma == 0` returns `x` unchanged.
pub fn gaussian_smooth<T: Tape<f32, Cpu>>(x: Tensor4<T>, sigma: f32) -> Result<Tensor4<T>> {
    if !(sigma.is_finite() && sigma >= 0.0) {
        return Err(NnError::invalid("smoothing sigma", format!("must be finite and >= 0, got {sigma}")));
    }
    if sigma == 0.0 {
        return Ok(x);
    }
    let (n, c, h, w) = *x.shape();
    let k = kernel(sigma);
    let dev = x.device().clone();
    let (x, mut tape) = x.split_tape();
    let y: Tensor4 = dev.try_tensor_from_vec(blur(&x.as_vec(), n * c, h, w, &k, false), (n, c, h, w))?;
    if T::OWNS_TAPE {
        let (xg, yg) = (x.ghost(), y.ghost());
        tape.add_backward_op(move |grads| {
            let g = grads.get_or_alloc_mut(&yg)?.to_vec();
            let dx = grads.get_or_alloc_mut(&xg)?;
            for (a, b) in dx.iter_mut().zip(blur(&g, n * c, h, w, &k, true)) {
                *a += b;
            }
            Ok(())
        });
    }
    Ok(y.put_tape(tape))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_stays_constant_and_mass_moves_locally() {
        let dev = Cpu::default();
        let x: Tensor4 = dev.tensor_from_vec(vec![2.5; 2 * 9 * 7], (2, 1, 9, 7));
        let y = gaussian_smooth(x, 1.5).unwrap().as_vec();
        assert!(y.iter().all(|v| (v - 2.5).abs() < 1e-5), "{y:?}");
        let mut v = vec![0.0; 15 * 15];
        v[7 * 15 + 7] = 1.0;
        let y = gaussian_smooth(dev.tensor_from_vec(v, (1, 1, 15, 15)), 1.0).unwrap().as_vec();
        assert!((y.iter().sum::<f32>() - 1.0).abs() < 1e-5, "interior blur keeps the total");
        assert!(y[7 * 15 + 7] > y[7 * 15 + 8] && y[7 * 15 + 8] > y[7 * 15 + 10] && y[0] == 0.0);
        assert!((y[6 * 15 + 7] - y[7 * 15 + 6]).abs() < 1e-7, "isotropic");
    }

    /// The backward pass against finite differences of sum(y * r), borders included.
    #[test]
    fn gradient_matches_finite_differences() {
        let dev = Cpu::default();
        let (h, w) = (6, 5);
        let xv: Vec<f32> = (0..2 * h * w).map(|i| ((i * 37) % 11) as f32 * 0.3 - 1.0).collect();
        let r: Vec<f32> = (0..2 * h * w).map(|i| ((i * 13) % 7) as f32 - 3.0).collect();
        let x: Tensor4 = dev.tensor_from_vec(xv.clone(), (2, 1, h, w));
        let rt: Tensor4 = dev.tensor_from_vec(r.clone(), (2, 1, h, w));
        let g = (gaussian_smooth(x.leaky_trace(), 1.2).unwrap() * rt).sum().backward().get(&x).as_vec();
        let loss = |v: &[f32]| -> f64 {
            let y = gaussian_smooth(dev.tensor_from_vec(v.to_vec(), (2, 1, h, w)), 1.2).unwrap().as_vec();
            y.iter().zip(&r).map(|(a, b)| *a as f64 * *b as f64).sum()
        };
        for j in 0..xv.len() {
            let mut p = xv.clone();
            p[j] += 1e-2;
            let lp = loss(&p);
            p[j] -= 2e-2;
            let fd = (lp - loss(&p)) / 2e-2;
            assert!((g[j] as f64 - fd).abs() < 1e-3 * (1.0 + fd.abs()), "x[{j}]: {} vs {fd}", g[j]);
        }
    }

    #[test]
    fn bad_sigma_is_an_error_and_zero_is_identity() {
        let dev = Cpu::default();
        let x: Tensor4 = dev.tensor_from_vec(vec![1.0, 2.0, 3.0, 4.0], (1, 1, 2, 2));
        assert!(gaussian_smooth(x.clone(), f32::NAN).is_err());
        assert_eq!(gaussian_smooth(x, 0.0).unwrap().as_vec(), vec![1.0, 2.0, 3.0, 4.0]);
    }
}
