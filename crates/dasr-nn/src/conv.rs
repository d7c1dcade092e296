//! 3x3 convolution with "same" zero padding, bias and an optional fused nonlinearity:
//! the shapes, the dispatch between kernels, the backward pass, the differentiable op on
//! [`FeatureMap`]s and a plain-loop reference.
//!
//! Kernels: direct convolution (`conv_direct`, AVX-512 or AVX2 + FMA, no im2col) where the
//! CPU has it and rows are at least 8 pixels wide, else banded im2col + `gemm`
//! (`conv_gemm`). All run in
//! parallel on rayon and are deterministic: every output value is produced by one work
//! item, and weight-gradient partial sums use a partition fixed by the shape (never by the
//! thread count), added in a fixed order. Backward: the input gradient is the forward
//! kernel applied to the output gradient with the kernel flipped and transposed.
//!
//! Weights are OIHW (`[cout][cin][3][3]`), activations NCHW.

/// The elementwise function applied after the convolution and bias.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Nonlinearity {
    /// No nonlinearity (the network's last convolution).
    Identity,
    /// max(0, x): the paper's choice.
    Relu,
    /// x for x > 0, slope * x otherwise (the public PyTorch copy uses slope 0.1).
    LeakyRelu(f32),
}

impl Nonlinearity {
    #[inline(always)]
    pub(crate) fn apply(self, v: f32) -> f32 {
        match self {
            Nonlinearity::Identity => v,
            Nonlinearity::Relu => v.max(0.0),
            Nonlinearity::LeakyRelu(s) => {
                if v > 0.0 {
                    v
                } else {
                    v * s
                }
            }
        }
    }

    /// Derivative expressed through the *output* value (valid because both activations keep
    /// the sign of their input).
    #[inline(always)]
    pub(crate) fn derivative_from_output(self, y: f32) -> f32 {
        match self {
            Nonlinearity::Identity => 1.0,
            Nonlinearity::Relu => {
                if y > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Nonlinearity::LeakyRelu(s) => {
                if y > 0.0 {
                    1.0
                } else {
                    s
                }
            }
        }
    }
}

/// Shape of a convolution: batch, input channels, output channels, height, width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    /// Batch size.
    pub n: usize,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Height.
    pub h: usize,
    /// Width.
    pub w: usize,
}

impl ConvShape {
    /// Multiply-adds x 2 of the forward pass.
    pub fn forward_flops(&self) -> f64 {
        2.0 * (self.n * self.h * self.w) as f64 * (9 * self.cin) as f64 * self.cout as f64
    }
    pub(crate) fn hw(&self) -> usize {
        self.h * self.w
    }
    pub(crate) fn k(&self) -> usize {
        9 * self.cin
    }
    /// Pixels per band: a multiple of 16 (the gemm micro-kernel's rows) whose im2col
    /// columns take about `band_bytes()` (fits in L2 next to gemm's packed panels).
    pub(crate) fn band(&self) -> usize {
        let target = crate::conv_gemm::band_bytes() / (4 * self.k());
        (target / 16 * 16).clamp(16, 512).min(self.hw().max(1))
    }
    pub(crate) fn bands_per_image(&self) -> usize {
        self.hw().div_ceil(self.band())
    }
}

/// `out = act(conv(x, weight) + bias)` or, with `accumulate`, `out += conv(x, weight)`
/// (then `bias` must be `None` and `act` Identity).
///
/// `x`: `n * cin * h * w`, `weight`: `cout * cin * 9`, `bias`: `cout`, `out`: `n * cout * h * w`.
/// Lengths are checked by the callers (the ops in this crate); here they are asserted.
pub fn conv3x3_forward(
    x: &[f32],
    s: ConvShape,
    weight: &[f32],
    bias: Option<&[f32]>,
    act: Nonlinearity,
    out: &mut [f32],
    accumulate: bool,
) {
    let hw = s.hw();
    let k = s.k();
    assert_eq!(x.len(), s.n * s.cin * hw);
    assert_eq!(weight.len(), s.cout * k);
    assert_eq!(out.len(), s.n * s.cout * hw);
    assert!(bias.is_none_or(|b| b.len() == s.cout));
    assert!(!accumulate || (bias.is_none() && act == Nonlinearity::Identity));
    if s.n == 0 || hw == 0 || s.cout == 0 {
        return;
    }
    if crate::conv_direct::use_for(&s) {
        return crate::conv_direct::forward(x, s, weight, bias, act, out, accumulate);
    }
    crate::conv_gemm::forward(x, s, weight, bias, act, out, accumulate)
}

/// The kernel that maps an output gradient to an input gradient: `wt[ci][co][2-ky][2-kx] =
/// w[co][ci][ky][kx]`.
pub(crate) fn flip_transpose(weight: &[f32], cin: usize, cout: usize) -> Vec<f32> {
    let mut wt = vec![0.0; weight.len()];
    for co in 0..cout {
        for ci in 0..cin {
            for t in 0..9 {
                wt[(ci * cout + co) * 9 + (8 - t)] = weight[(co * cin + ci) * 9 + t];
            }
        }
    }
    wt
}

/// Backward pass of [`conv3x3_forward`] (non-accumulating form).
///
/// `y` is the forward output (needed for the nonlinearity's derivative), `dy` its gradient.
/// Adds into `dx` (when given), `dw` and `db`.
#[allow(clippy::too_many_arguments)]
pub fn conv3x3_backward(
    x: &[f32],
    y: &[f32],
    dy: &[f32],
    s: ConvShape,
    weight: &[f32],
    act: Nonlinearity,
    dx: Option<&mut [f32]>,
    dw: &mut [f32],
    db: &mut [f32],
) {
    let hw = s.hw();
    let k = s.k();
    assert_eq!(y.len(), s.n * s.cout * hw);
    assert_eq!(dy.len(), y.len());
    assert_eq!(dw.len(), s.cout * k);
    assert_eq!(db.len(), s.cout);
    if s.n == 0 || hw == 0 || s.cout == 0 {
        return;
    }
    // Gradient before the nonlinearity.
    let pre: std::borrow::Cow<[f32]> = if act == Nonlinearity::Identity {
        std::borrow::Cow::Borrowed(dy)
    } else {
        let mut g = vec![0.0; dy.len()];
        crate::parallel::par_for_each_mut(&mut g, |i, v| *v = dy[i] * act.derivative_from_output(y[i]));
        std::borrow::Cow::Owned(g)
    };
    let dpre: &[f32] = &pre;

    if let Some(dx) = dx {
        let wt = flip_transpose(weight, s.cin, s.cout);
        let sx = ConvShape { n: s.n, cin: s.cout, cout: s.cin, h: s.h, w: s.w };
        conv3x3_forward(dpre, sx, &wt, None, Nonlinearity::Identity, dx, true);
    }
    if crate::conv_direct::use_for(&s) {
        return crate::conv_direct::weight_grad(x, dpre, s, dw, db);
    }
    crate::conv_gemm::weight_grad(x, dpre, s, dw, db);
}

/// Plain-loop reference forward, in f64, for tests.
pub fn reference_conv3x3(x: &[f64], s: ConvShape, weight: &[f64], bias: &[f64], act: Nonlinearity) -> Vec<f64> {
    let mut out = vec![0.0; s.n * s.cout * s.h * s.w];
    for i in 0..s.n {
        for co in 0..s.cout {
            for y in 0..s.h {
                for xx in 0..s.w {
                    let mut acc = bias[co];
                    for ci in 0..s.cin {
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let sy = y as isize + ky as isize - 1;
                                let sx = xx as isize + kx as isize - 1;
                                if sy >= 0 && sy < s.h as isize && sx >= 0 && sx < s.w as isize {
                                    acc += weight[((co * s.cin + ci) * 3 + ky) * 3 + kx]
                                        * x[((i * s.cin + ci) * s.h + sy as usize) * s.w + sx as usize];
                                }
                            }
                        }
                    }
                    let v = match act {
                        Nonlinearity::Identity => acc,
                        Nonlinearity::Relu => acc.max(0.0),
                        Nonlinearity::LeakyRelu(sl) => {
                            if acc > 0.0 {
                                acc
                            } else {
                                acc * sl as f64
                            }
                        }
                    };
                    out[((i * s.cout + co) * s.h + y) * s.w + xx] = v;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn rand_vec(rng: &mut rand_pcg::Pcg64, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(-scale..scale)).collect()
    }

    /// Forward against the reference loop, backward against f64 finite differences of it.
    fn check(s: ConvShape, act: Nonlinearity, fd_probes: usize) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let hw = s.h * s.w;
        let x = rand_vec(&mut rng, s.n * s.cin * hw, 1.0);
        let w = rand_vec(&mut rng, s.cout * s.cin * 9, 0.5);
        let b = rand_vec(&mut rng, s.cout, 0.5);
        let r = rand_vec(&mut rng, s.n * s.cout * hw, 1.0);
        let f64v = |v: &[f32]| v.iter().map(|&a| a as f64).collect::<Vec<f64>>();
        let (x64, w64, b64, r64) = (f64v(&x), f64v(&w), f64v(&b), f64v(&r));

        let mut y = vec![0.0; s.n * s.cout * hw];
        conv3x3_forward(&x, s, &w, Some(&b), act, &mut y, false);
        let yref = reference_conv3x3(&x64, s, &w64, &b64, act);
        for (i, (a, e)) in y.iter().zip(&yref).enumerate() {
            assert!((*a as f64 - e).abs() < 1e-4 * (1.0 + e.abs()) * (s.cin as f64).sqrt(), "y[{i}] {a} vs {e}");
        }

        let mut dx = vec![0.0; x.len()];
        let mut dw = vec![0.0; w.len()];
        let mut db = vec![0.0; b.len()];
        conv3x3_backward(&x, &y, &r, s, &w, act, Some(&mut dx), &mut dw, &mut db);
        let loss = |x: &[f64], w: &[f64], b: &[f64]| -> f64 {
            reference_conv3x3(x, s, w, b, act).iter().zip(&r64).map(|(a, b)| a * b).sum()
        };
        let h = 1e-6;
        let fd = |v: &mut Vec<f64>, i: usize, which: u8| -> f64 {
            let orig = v[i];
            v[i] = orig + h;
            let lp = match which {
                0 => loss(v, &w64, &b64),
                1 => loss(&x64, v, &b64),
                _ => loss(&x64, &w64, v),
            };
            v[i] = orig - h;
            let lm = match which {
                0 => loss(v, &w64, &b64),
                1 => loss(&x64, v, &b64),
                _ => loss(&x64, &w64, v),
            };
            v[i] = orig;
            (lp - lm) / (2.0 * h)
        };
        let tol = |e: f64| 2e-3 * (1.0 + e.abs());
        let (mut xv, mut wv, mut bv) = (x64.clone(), w64.clone(), b64.clone());
        for p in 0..fd_probes {
            let i = (p * 7919) % x.len();
            let e = fd(&mut xv, i, 0);
            assert!((dx[i] as f64 - e).abs() < tol(e), "dx[{i}] {} vs {e}", dx[i]);
            let i = (p * 104729) % w.len();
            let e = fd(&mut wv, i, 1);
            assert!((dw[i] as f64 - e).abs() < tol(e), "dw[{i}] {} vs {e}", dw[i]);
            let i = p % b.len();
            let e = fd(&mut bv, i, 2);
            assert!((db[i] as f64 - e).abs() < tol(e), "db[{i}] {} vs {e}", db[i]);
        }
    }

    #[test]
    fn small_odd_shape_all_nonlinearities() {
        let s = ConvShape { n: 2, cin: 3, cout: 4, h: 5, w: 7 };
        check(s, Nonlinearity::Identity, 12);
        check(s, Nonlinearity::Relu, 12);
        check(s, Nonlinearity::LeakyRelu(0.1), 12);
    }

    #[test]
    fn many_bands_with_partial_rows() {
        // k = 2700 -> 32-pixel bands that start mid-row.
        let s = ConvShape { n: 1, cin: 300, cout: 3, h: 9, w: 11 };
        check(s, Nonlinearity::Relu, 6);
    }

    #[test]
    fn single_pixel_and_single_row() {
        check(ConvShape { n: 1, cin: 2, cout: 2, h: 1, w: 1 }, Nonlinearity::Identity, 4);
        check(ConvShape { n: 3, cin: 2, cout: 5, h: 1, w: 9 }, Nonlinearity::Relu, 4);
    }

    #[test]
    fn bit_identical_on_one_and_two_threads() {
        let s = ConvShape { n: 3, cin: 8, cout: 6, h: 33, w: 70 };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let x = rand_vec(&mut rng, s.n * s.cin * s.h * s.w, 1.0);
        let w = rand_vec(&mut rng, s.cout * s.cin * 9, 0.5);
        let b = rand_vec(&mut rng, s.cout, 0.5);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut y = vec![0.0; s.n * s.cout * s.h * s.w];
                conv3x3_forward(&x, s, &w, Some(&b), Nonlinearity::Relu, &mut y, false);
                let dy: Vec<f32> = y.iter().map(|v| v * 0.5 - 0.1).collect();
                let mut dx = vec![0.0; x.len()];
                let mut dw = vec![0.0; w.len()];
                let mut db = vec![0.0; b.len()];
                conv3x3_backward(&x, &y, &dy, s, &w, Nonlinearity::Relu, Some(&mut dx), &mut dw, &mut db);
                (y, dx, dw, db)
            })
        };
        let a = run(1);
        let b2 = run(2);
        let c = run(3);
        assert!(a == b2 && a == c);
    }
}

// ---------------------------------------------------------------------------------------
// The differentiable op on feature maps.

use crate::error::{NnError, Result};
use crate::feature_map::{unary_op, FeatureMap};
use crate::params::{ConvLayer, ParamSnapshot};
use dfdx::prelude::{Cpu, Tape};

/// `act(conv3x3(x) + bias)` with the layer's parameters from `params`; differentiable in
/// `x` (when it carries a gradient cell) and in the parameters (when `params` is traced).
pub fn conv3x3<T: Tape<f32, Cpu>>(
    x: FeatureMap<T>,
    params: &ParamSnapshot,
    layer: &ConvLayer,
    act: Nonlinearity,
) -> Result<FeatureMap<T>> {
    let [n, cin, h, w] = x.shape;
    if cin != layer.cin {
        return Err(NnError::shape(&format!("{} input", layer.name), format!("N x {} x H x W", layer.cin), &x.shape));
    }
    let wl = layer.weight_len();
    if layer.weight_offset + wl > params.values.len() || layer.bias_offset + layer.cout > params.values.len() {
        return Err(NnError::invalid(&layer.name, "parameter offsets outside the parameter vector"));
    }
    let s = ConvShape { n, cin, cout: layer.cout, h, w };
    let (xdata, _, xgrad, tape) = x.into_parts();
    let weight = &params.values[layer.weight_offset..layer.weight_offset + wl];
    let bias = &params.values[layer.bias_offset..layer.bias_offset + layer.cout];
    let mut out = vec![0.0; n * layer.cout * h * w];
    conv3x3_forward(&xdata, s, weight, Some(bias), act, &mut out, false);
    if !T::OWNS_TAPE || (xgrad.is_none() && params.grad.is_none()) {
        return Ok(unary_op(xgrad, tape, out, [n, layer.cout, h, w], false, |_, _| {}));
    }
    let y = std::sync::Arc::new(out);
    let y2 = y.clone();
    let pvals = params.values.clone();
    let pgrad = params.grad.clone();
    let (wo, bo, cout) = (layer.weight_offset, layer.bias_offset, layer.cout);
    let wants = xgrad.is_some() || params.grad.is_some();
    let mut fm = unary_op(xgrad, tape, Vec::new(), [n, cout, h, w], wants, move |dy, dx| {
        let weight = &pvals[wo..wo + wl];
        let mut dw = vec![0.0; wl];
        let mut db = vec![0.0; cout];
        match dx {
            Some(dx) => dx.accumulate(n * cin * h * w, |d| {
                conv3x3_backward(&xdata, &y2, dy, s, weight, act, Some(d), &mut dw, &mut db)
            }),
            None => conv3x3_backward(&xdata, &y2, dy, s, weight, act, None, &mut dw, &mut db),
        }
        if let Some(pg) = pgrad {
            pg.accumulate(pvals.len(), |g| {
                for (a, b) in g[wo..wo + wl].iter_mut().zip(&dw) {
                    *a += b;
                }
                for (a, b) in g[bo..bo + cout].iter_mut().zip(&db) {
                    *a += b;
                }
            });
        }
    });
    fm.data = y;
    Ok(fm)
}

#[cfg(test)]
mod path_tests {
    use super::*;
    use crate::feature_map::testing::values;

    /// Every direct kernel this CPU has (AVX-512, AVX2) against the portable gemm path.
    #[test]
    fn direct_kernels_match_the_gemm_path() {
        for isa in crate::conv_direct::supported() {
            direct_kernel_matches_the_gemm_path(isa);
        }
    }

    fn direct_kernel_matches_the_gemm_path(isa: crate::conv_direct::Isa) {
        for s in [
            ConvShape { n: 2, cin: 5, cout: 7, h: 9, w: 37 },
            ConvShape { n: 1, cin: 3, cout: 13, h: 6, w: 70 },
            ConvShape { n: 1, cin: 4, cout: 6, h: 5, w: 16 },
            ConvShape { n: 1, cin: 2, cout: 5, h: 3, w: 9 },
            ConvShape { n: 3, cin: 8, cout: 1, h: 4, w: 4 },
            ConvShape { n: 1, cin: 2, cout: 3, h: 20, w: 1 },
        ] {
            let hw = s.h * s.w;
            let x = values(s.n * s.cin * hw, 1);
            let w = values(s.cout * s.cin * 9, 2);
            let b = values(s.cout, 3);
            for act in [Nonlinearity::Identity, Nonlinearity::Relu, Nonlinearity::LeakyRelu(0.1)] {
                let mut y1 = vec![0.0; s.n * s.cout * hw];
                let mut y2 = y1.clone();
                crate::conv_direct::forward_with(isa, &x, s, &w, Some(&b), act, &mut y1, false);
                crate::conv_gemm::forward(&x, s, &w, Some(&b), act, &mut y2, false);
                for (a, e) in y1.iter().zip(&y2) {
                    assert!((a - e).abs() < 1e-4 * (1.0 + e.abs()), "{isa:?} {s:?} {act:?}: {a} vs {e}");
                }
            }
            // accumulating into an existing output (the input gradient's second term)
            let mut y1 = values(s.n * s.cout * hw, 5);
            let mut y2 = y1.clone();
            crate::conv_direct::forward_with(isa, &x, s, &w, None, Nonlinearity::Identity, &mut y1, true);
            crate::conv_gemm::forward(&x, s, &w, None, Nonlinearity::Identity, &mut y2, true);
            for (a, e) in y1.iter().zip(&y2) {
                assert!((a - e).abs() < 1e-4 * (1.0 + e.abs()), "{isa:?} {s:?} accumulate: {a} vs {e}");
            }
            let dy = values(s.n * s.cout * hw, 4);
            let (mut w1, mut b1) = (vec![0.0; w.len()], vec![0.0; b.len()]);
            let (mut w2, mut b2) = (w1.clone(), b1.clone());
            crate::conv_direct::weight_grad_with(isa, &x, &dy, s, &mut w1, &mut b1);
            crate::conv_gemm::weight_grad(&x, &dy, s, &mut w2, &mut b2);
            for (a, e) in w1.iter().zip(&w2).chain(b1.iter().zip(&b2)) {
                assert!((a - e).abs() < 1e-4 * (1.0 + e.abs()), "{isa:?} {s:?} dw: {a} vs {e}");
            }
        }
    }
}
