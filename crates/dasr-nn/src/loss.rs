//! The training loss (Sec. 5): relative L1 plus relative L1 of Laplacian-of-Gaussian
//! responses (a modified HFEN), on log(1 + radiance):
//!
//! ```text
//! L = mean over pixels and channels of 0.5 |ĉ - c| / (|c| + ε) + 0.5 |g(ĉ) - g(c)| / (|c| + ε)
//! ```
//!
//! with ε = 0.01, c the log-space target, ĉ the log-space prediction and g an 11x11 Gaussian
//! (σ = 1.5) followed by an 11x11 LoG (σ = 1.5), both with zero padding ("same" size).
//! The LoG kernel is ((x² + y² - 2σ²) / σ⁴) G(x, y), G the normalised Gaussian, shifted to
//! sum to zero so that flat regions respond with zero. Both kernels are applied as sums of
//! separable terms (5 taps each side); the tests compare with the direct 2D kernels.

use rayon::prelude::*;

use dfdx::prelude::*;

use crate::error::{NnError, Result};
use crate::feature_map::Tensor4;

/// ε in the relative-L1 denominators.
pub const RELATIVE_EPSILON: f32 = 0.01;
/// Gaussian and LoG standard deviation, in pixels.
pub const SIGMA: f64 = 1.5;
/// Kernel radius (11x11 kernels).
pub const RADIUS: usize = 5;
const TAPS: usize = 2 * RADIUS + 1;

struct Filters {
    /// normalised 1D Gaussian
    g: [f32; TAPS],
    /// (x² - σ²) / σ⁴ g(x)
    a: [f32; TAPS],
    /// the constant that makes the LoG sum to zero
    shift: f32,
}

fn filters() -> Filters {
    let mut g = [0.0f64; TAPS];
    for (i, v) in g.iter_mut().enumerate() {
        let x = i as f64 - RADIUS as f64;
        *v = (-x * x / (2.0 * SIGMA * SIGMA)).exp();
    }
    let z: f64 = g.iter().sum();
    g.iter_mut().for_each(|v| *v /= z);
    let s4 = SIGMA.powi(4);
    let a: Vec<f64> = (0..TAPS)
        .map(|i| {
            let x = i as f64 - RADIUS as f64;
            (x * x - SIGMA * SIGMA) / s4 * g[i]
        })
        .collect();
    // sum of the 2D LoG = 2 * sum(a) * sum(g); shift by its mean
    let total = 2.0 * a.iter().sum::<f64>() * g.iter().sum::<f64>();
    let mut out = Filters { g: [0.0; TAPS], a: [0.0; TAPS], shift: (total / (TAPS * TAPS) as f64) as f32 };
    for i in 0..TAPS {
        out.g[i] = g[i] as f32;
        out.a[i] = a[i] as f32;
    }
    out
}

/// The direct 2D kernels (Gaussian, LoG), for tests and documentation.
pub fn kernels_2d() -> ([[f64; TAPS]; TAPS], [[f64; TAPS]; TAPS]) {
    let f = filters();
    let mut gk = [[0.0; TAPS]; TAPS];
    let mut lk = [[0.0; TAPS]; TAPS];
    for y in 0..TAPS {
        for x in 0..TAPS {
            gk[y][x] = f.g[y] as f64 * f.g[x] as f64;
            lk[y][x] = f.a[y] as f64 * f.g[x] as f64 + f.g[y] as f64 * f.a[x] as f64 - f.shift as f64;
        }
    }
    (gk, lk)
}

/// `out += scale * rows(fx) then cols(fy)` of one `h x w` plane, zero padding.
fn separable_add(
    src: &[f32],
    h: usize,
    w: usize,
    fx: &[f32; TAPS],
    fy: &[f32; TAPS],
    tmp: &mut Vec<f32>,
    out: &mut [f32],
) {
    tmp.clear();
    tmp.resize(h * w, 0.0);
    for y in 0..h {
        let s = &src[y * w..][..w];
        let t = &mut tmp[y * w..][..w];
        for (k, &f) in fx.iter().enumerate() {
            // t[x] += f * s[x + k - R]
            let off = k as isize - RADIUS as isize;
            let lo = (-off).max(0) as usize;
            let hi = (w as isize - off).clamp(0, w as isize) as usize;
            if lo >= hi {
                continue;
            }
            for (tv, sv) in t[lo..hi].iter_mut().zip(&s[(lo as isize + off) as usize..]) {
                *tv += f * sv;
            }
        }
    }
    for y in 0..h {
        let o = &mut out[y * w..][..w];
        for (k, &f) in fy.iter().enumerate() {
            let sy = y as isize + k as isize - RADIUS as isize;
            if sy < 0 || sy >= h as isize {
                continue;
            }
            for (ov, tv) in o.iter_mut().zip(&tmp[sy as usize * w..][..w]) {
                *ov += f * tv;
            }
        }
    }
}

/// `out = constant * box-sum over the 11x11 window` (the LoG's zero-sum shift), zero padding.
fn box_add(src: &[f32], h: usize, w: usize, c: f32, tmp: &mut Vec<f32>, out: &mut [f32]) {
    let ones = [1.0f32; TAPS];
    let mut o2 = vec![0.0; h * w];
    separable_add(src, h, w, &ones, &ones, tmp, &mut o2);
    for (o, v) in out.iter_mut().zip(&o2) {
        *o -= c * v;
    }
}

/// g = LoG ∘ Gauss (`adjoint = false`) or its adjoint Gauss ∘ LoG (all filters are even,
/// so each stage is self-adjoint), on `planes` planes of `h x w`.
fn hfen_filter(src: &[f32], planes: usize, h: usize, w: usize, adjoint: bool) -> Vec<f32> {
    let f = filters();
    let mut out = vec![0.0f32; src.len()];
    if out.is_empty() {
        return out;
    }
    out.par_chunks_mut(h * w).enumerate().for_each(|(p, o)| {
        let s = &src[p * h * w..][..h * w];
        let mut tmp = Vec::new();
        let gauss = |x: &[f32], o: &mut [f32], tmp: &mut Vec<f32>| separable_add(x, h, w, &f.g, &f.g, tmp, o);
        let log = |x: &[f32], o: &mut [f32], tmp: &mut Vec<f32>| {
            separable_add(x, h, w, &f.a, &f.g, tmp, o);
            separable_add(x, h, w, &f.g, &f.a, tmp, o);
            box_add(x, h, w, f.shift, tmp, o);
        };
        let mut mid = vec![0.0f32; h * w];
        if adjoint {
            log(s, &mut mid, &mut tmp);
            gauss(&mid, o, &mut tmp);
        } else {
            gauss(s, &mut mid, &mut tmp);
            log(&mid, o, &mut tmp);
        }
    });
    let _ = planes;
    out
}

/// Value and gradient (with respect to the prediction) of the loss on flat NCHW slices.
pub fn loss_and_gradient(prediction: &[f32], target: &[f32], shape: [usize; 4]) -> (f64, Vec<f32>) {
    let [n, c, h, w] = shape;
    let k = prediction.len().max(1) as f64;
    let gp = hfen_filter(prediction, n * c, h, w, false);
    let gt = hfen_filter(target, n * c, h, w, false);
    let half = (0.5 / k) as f32;
    let mut l1 = vec![0.0f32; prediction.len()];
    let mut lg = vec![0.0f32; prediction.len()];
    // Partial sums over fixed chunks, added in order: independent of the thread count.
    let value_det: f64 = {
        let parts: Vec<f64> = prediction
            .par_chunks(1 << 14)
            .zip(target.par_chunks(1 << 14))
            .zip(gp.par_chunks(1 << 14).zip(gt.par_chunks(1 << 14)))
            .map(|((p, t), (a, b))| {
                p.iter()
                    .zip(t)
                    .zip(a.iter().zip(b))
                    .map(|((p, t), (a, b))| {
                        let wgt = 1.0 / (t.abs() + RELATIVE_EPSILON) as f64;
                        0.5 * (((p - t).abs() as f64) + ((a - b).abs() as f64)) * wgt
                    })
                    .sum::<f64>()
            })
            .collect();
        parts.iter().sum::<f64>() / k
    };
    l1.par_iter_mut().zip(lg.par_iter_mut()).enumerate().for_each(|(i, (a, b))| {
        let wgt = 1.0 / (target[i].abs() + RELATIVE_EPSILON);
        *a = half * wgt * sign(prediction[i] - target[i]);
        *b = half * wgt * sign(gp[i] - gt[i]);
    });
    let back = hfen_filter(&lg, n * c, h, w, true);
    for (a, b) in l1.iter_mut().zip(&back) {
        *a += b;
    }
    (value_det, l1)
}

/// The log-space prediction above which [`relative_mse_and_gradient`] reads the prediction
/// as this value: `exp(16) − 1 ≈ 8.9e6` keeps the square and its gradient finite in f64 and
/// f32 for any input (a prediction of 1e6 in log space would overflow `exp`).
pub const RELATIVE_MSE_LOG_BOUND: f32 = 16.0;

/// Value and gradient of the test metric itself, the relative MSE on linear values
/// (`dasr_eval::metrics::rmse`): the mean over elements of `(x̂ − x)² / (x² + 0.01)` with
/// `x̂ = exp(p) − 1` and `x = exp(t) − 1` from log-space prediction `p` and target `t`.
/// The gradient with respect to `p` is `2 (x̂ − x) exp(p) / ((x² + 0.01) · len)`; past
/// [`RELATIVE_MSE_LOG_BOUND`] the prediction is read as the bound (value) and the gradient
/// is the bound's.
///
/// The paper's relative L1 in log space is a robust loss: its minimiser is a median, so a
/// denoiser trained on it alone leaves a sparse bright sample where it fell (or drops it)
/// rather than spreading its energy, which the squared metric punishes.
pub fn relative_mse_and_gradient(prediction: &[f32], target: &[f32]) -> (f64, Vec<f32>) {
    let k = prediction.len().max(1) as f64;
    let term = |p: f32, t: f32| -> (f64, f32) {
        let e = (p.min(RELATIVE_MSE_LOG_BOUND) as f64).exp();
        let (xh, x) = (e - 1.0, (t as f64).exp_m1());
        let w = 1.0 / (x * x + RELATIVE_EPSILON as f64);
        let d = xh - x;
        (d * d * w, (2.0 * d * w * e / k) as f32)
    };
    // one pass per fixed chunk; partial sums added in order, independent of the thread count
    let parts: Vec<(f64, Vec<f32>)> = prediction
        .par_chunks(1 << 14)
        .zip(target.par_chunks(1 << 14))
        .map(|(p, t)| {
            let mut sum = 0.0f64;
            let g = p
                .iter()
                .zip(t)
                .map(|(&p, &t)| {
                    let (v, g) = term(p, t);
                    sum += v;
                    g
                })
                .collect();
            (sum, g)
        })
        .collect();
    let value = parts.iter().map(|(v, _)| v).sum::<f64>() / k;
    let grad = parts.into_iter().flat_map(|(_, g)| g).collect();
    (value, grad)
}

/// [`loss_and_gradient`] plus `relative_mse_weight` times [`relative_mse_and_gradient`].
pub fn weighted_loss_and_gradient(
    prediction: &[f32],
    target: &[f32],
    shape: [usize; 4],
    relative_mse_weight: f32,
) -> (f64, Vec<f32>) {
    let (mut value, mut grad) = loss_and_gradient(prediction, target, shape);
    if relative_mse_weight != 0.0 {
        let (v, g) = relative_mse_and_gradient(prediction, target);
        value += relative_mse_weight as f64 * v;
        grad.par_iter_mut().zip(g.par_iter()).for_each(|(a, b)| *a += relative_mse_weight * b);
    }
    (value, grad)
}

fn sign(v: f32) -> f32 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The loss as a dfdx op: `prediction_log` (with tape) against `target_log`, both
/// `N x C x H x W` in log(1 + radiance) space. Returns a scalar tensor.
pub fn denoising_loss<T: Tape<f32, Cpu>>(
    prediction_log: Tensor4<T>,
    target_log: &Tensor4,
) -> Result<Tensor<(), f32, Cpu, T>> {
    weighted_denoising_loss(prediction_log, target_log, 0.0)
}

/// [`denoising_loss`] plus `relative_mse_weight` times the relative MSE on linear values
/// ([`relative_mse_and_gradient`]), as one op.
pub fn weighted_denoising_loss<T: Tape<f32, Cpu>>(
    prediction_log: Tensor4<T>,
    target_log: &Tensor4,
    relative_mse_weight: f32,
) -> Result<Tensor<(), f32, Cpu, T>> {
    if !relative_mse_weight.is_finite() || relative_mse_weight < 0.0 {
        return Err(NnError::InvalidArgument {
            what: "relative_mse_weight".into(),
            message: format!("{relative_mse_weight} must be finite and >= 0"),
        });
    }
    let shape = *prediction_log.shape();
    if *target_log.shape() != shape {
        let (a, b, c, d) = *target_log.shape();
        return Err(NnError::shape("loss target", format!("{shape:?}"), &[a, b, c, d]));
    }
    let dev = prediction_log.device().clone();
    let (p, mut tape) = prediction_log.split_tape();
    let (pv, tv) = (p.as_vec(), target_log.as_vec());
    let (value, grad) = weighted_loss_and_gradient(&pv, &tv, [shape.0, shape.1, shape.2, shape.3], relative_mse_weight);
    let out = dev.tensor(value as f32);
    if T::OWNS_TAPE {
        let (pg, og) = (p.ghost(), out.ghost());
        tape.add_backward_op(move |grads| {
            let g = grads.get_or_alloc_mut(&og)?[0];
            let d = grads.get_or_alloc_mut(&pg)?;
            for (a, b) in d.iter_mut().zip(&grad) {
                *a += g * b;
            }
            Ok(())
        });
    }
    Ok(out.put_tape(tape))
}

/// log(1 + max(x, 0)): the space the denoiser and the loss work in.
pub fn to_log_space(linear: &[f32]) -> Vec<f32> {
    linear.iter().map(|&v| v.max(0.0).ln_1p()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::feature_map::testing::values;

    #[allow(clippy::needless_range_loop)]
    fn reference_loss(p: &[f64], t: &[f64], [n, c, h, w]: [usize; 4]) -> f64 {
        let (gk, lk) = kernels_2d();
        let conv = |x: &[f64], k: &[[f64; TAPS]; TAPS]| -> Vec<f64> {
            let mut o = vec![0.0; x.len()];
            for pl in 0..n * c {
                for y in 0..h {
                    for xx in 0..w {
                        let mut acc = 0.0;
                        for ky in 0..TAPS {
                            for kx in 0..TAPS {
                                let sy = y as isize + ky as isize - RADIUS as isize;
                                let sx = xx as isize + kx as isize - RADIUS as isize;
                                if sy >= 0 && sy < h as isize && sx >= 0 && sx < w as isize {
                                    acc += k[ky][kx] * x[pl * h * w + sy as usize * w + sx as usize];
                                }
                            }
                        }
                        o[pl * h * w + y * w + xx] = acc;
                    }
                }
            }
            o
        };
        let g = |x: &[f64]| conv(&conv(x, &gk), &lk);
        let (gp, gt) = (g(p), g(t));
        let e = RELATIVE_EPSILON as f64;
        (0..p.len()).map(|i| 0.5 * ((p[i] - t[i]).abs() + (gp[i] - gt[i]).abs()) / (t[i].abs() + e)).sum::<f64>()
            / p.len() as f64
    }

    #[test]
    fn kernels_are_normalised() {
        let (gk, lk) = kernels_2d();
        let gs: f64 = gk.iter().flatten().sum();
        let ls: f64 = lk.iter().flatten().sum();
        assert!((gs - 1.0).abs() < 1e-6 && ls.abs() < 1e-6, "{gs} {ls}");
        assert!(lk[RADIUS][RADIUS] < 0.0);
    }

    #[test]
    fn value_and_gradient_match_reference() {
        let shape = [2, 2, 7, 13];
        let len = 2 * 2 * 7 * 13;
        let t: Vec<f32> = values(len, 1).iter().map(|v| v.abs() * 2.0).collect();
        let p: Vec<f32> = values(len, 2).iter().zip(&t).map(|(v, t)| t + 0.7 * v).collect();
        let (v, g) = loss_and_gradient(&p, &t, shape);
        let f64v = |x: &[f32]| x.iter().map(|&a| a as f64).collect::<Vec<_>>();
        let (p64, t64) = (f64v(&p), f64v(&t));
        let r = reference_loss(&p64, &t64, shape);
        assert!((v - r).abs() < 1e-5 * r, "{v} vs {r}");
        let mut pv = p64.clone();
        let h = 1e-6;
        for i in (0..len).step_by(7) {
            let o = pv[i];
            pv[i] = o + h;
            let lp = reference_loss(&pv, &t64, shape);
            pv[i] = o - h;
            let lm = reference_loss(&pv, &t64, shape);
            pv[i] = o;
            let fd = (lp - lm) / (2.0 * h);
            assert!((g[i] as f64 - fd).abs() < 1e-3 * fd.abs() + 1e-6, "grad[{i}]: {} vs {fd}", g[i]);
        }
    }

    #[test]
    fn relative_mse_is_the_metric_and_its_gradient_matches_finite_differences() {
        let p: Vec<f32> = values(48, 5).iter().map(|v| (v.abs() * 2.0) as f32).collect();
        let t: Vec<f32> = values(48, 6).iter().map(|v| (v.abs() * 2.0) as f32).collect();
        let metric = |p: &[f64]| -> f64 {
            p.iter()
                .zip(&t)
                .map(|(&p, &t)| {
                    let (xh, x) = (p.exp_m1(), (t as f64).exp_m1());
                    (xh - x) * (xh - x) / (x * x + 0.01)
                })
                .sum::<f64>()
                / p.len() as f64
        };
        let (v, g) = relative_mse_and_gradient(&p, &t);
        let p64: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        assert!((v - metric(&p64)).abs() < 1e-6 * v, "{v} vs {}", metric(&p64));
        let h = 1e-6;
        for i in 0..p.len() {
            let mut q = p64.clone();
            q[i] += h;
            let lp = metric(&q);
            q[i] -= 2.0 * h;
            let fd = (lp - metric(&q)) / (2.0 * h);
            assert!((g[i] as f64 - fd).abs() < 1e-3 * fd.abs() + 1e-7, "grad[{i}]: {} vs {fd}", g[i]);
        }
    }

    #[test]
    fn weighted_loss_adds_the_weighted_metric_and_rejects_bad_weights() {
        let dev = Cpu::default();
        let shape = (1, 3, 8, 8);
        let pv: Vec<f32> = values(192, 7).iter().map(|v| v.abs() as f32).collect();
        let tv: Vec<f32> = values(192, 8).iter().map(|v| v.abs() as f32).collect();
        let t: Tensor4 = dev.tensor_from_vec(tv.clone(), shape);
        let p: Tensor4 = dev.tensor_from_vec(pv.clone(), shape);
        let base = denoising_loss(p.clone(), &t).unwrap().array() as f64;
        let weighted = weighted_denoising_loss(p.clone(), &t, 2.5).unwrap().array() as f64;
        let (m, _) = relative_mse_and_gradient(&pv, &tv);
        assert!((weighted - base - 2.5 * m).abs() < 1e-5 * weighted, "{weighted} vs {base} + 2.5 x {m}");
        let g0 = weighted_denoising_loss(p.leaky_trace(), &t, 2.5).unwrap().backward().get(&p).as_vec();
        let (_, gm) = relative_mse_and_gradient(&pv, &tv);
        let (_, gb) = loss_and_gradient(&pv, &tv, [1, 3, 8, 8]);
        for i in 0..pv.len() {
            assert!((g0[i] - gb[i] - 2.5 * gm[i]).abs() < 1e-5 * (1.0 + g0[i].abs()), "grad[{i}]");
        }
        for bad in [-1.0, f32::NAN, f32::INFINITY] {
            assert!(weighted_denoising_loss(p.clone(), &t, bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn finite_for_zero_and_huge_inputs() {
        let dev = Cpu::default();
        for (pv, tv) in [(0.0f32, 0.0f32), (1e6, 1e6), (1e6, 0.0), (0.0, 1e6)] {
            let p: Tensor4 = dev.tensor_from_vec(vec![pv; 3 * 16 * 16], (1, 3, 16, 16));
            let t: Tensor4 = dev.tensor_from_vec(to_log_space(&vec![tv; 3 * 16 * 16]), (1, 3, 16, 16));
            let l = weighted_denoising_loss(p.leaky_trace(), &t, 1.0).unwrap();
            assert!(l.array().is_finite());
            let g = l.backward().get(&p).as_vec();
            assert!(g.iter().all(|v| v.is_finite()));
        }
    }
}
