//! `FeatureMap`: an NCHW activation inside a network, carrying dfdx's tape.
//!
//! dfdx tensors cannot lend their data without a copy, so activations between this crate's
//! ops live in a `FeatureMap`: shared data, a gradient cell that consumers accumulate into
//! and the producer drains, and the dfdx tape that orders the backward closures. Only the
//! network's boundaries convert to and from dfdx tensors (one copy each).

use std::sync::{Arc, Mutex};

use dfdx::prelude::*;

use crate::error::{NnError, Result};

/// Runtime NCHW shape used for activations.
pub type Nchw = (usize, usize, usize, usize);

/// A dfdx activation tensor with runtime NCHW dimensions.
pub type Tensor4<T = NoneTape> = Tensor<Nchw, f32, Cpu, T>;

/// A gradient buffer shared between the backward closures of an activation's producer and
/// its consumers. Empty until the first consumer contributes.
#[derive(Clone, Default, Debug)]
pub struct GradCell(Arc<Mutex<Vec<f32>>>);

impl GradCell {
    /// Adds a contribution: `f` receives the buffer (zeroed on first use, `len` values).
    pub fn accumulate(&self, len: usize, f: impl FnOnce(&mut [f32])) {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if g.is_empty() {
            g.resize(len, 0.0);
        }
        f(&mut g[..]);
    }

    /// Takes the accumulated gradient out (empty when nothing flowed back).
    pub fn take(&self) -> Vec<f32> {
        std::mem::take(&mut *self.0.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

/// An NCHW activation: data, shape, an optional gradient cell (present when taped) and the tape.
#[derive(Debug)]
pub struct FeatureMap<T> {
    pub(crate) data: Arc<Vec<f32>>,
    pub(crate) shape: [usize; 4],
    pub(crate) grad: Option<GradCell>,
    pub(crate) tape: T,
}

impl<T: Tape<f32, Cpu>> FeatureMap<T> {
    /// Builds a feature map from raw NCHW data (no gradient flows into `data`).
    pub fn from_vec(data: Vec<f32>, shape: [usize; 4], tape: T) -> Result<Self> {
        if data.len() != shape.iter().product::<usize>() {
            return Err(NnError::shape("feature map data", format!("{shape:?}"), &[data.len()]));
        }
        let grad = if T::OWNS_TAPE { Some(GradCell::default()) } else { None };
        Ok(Self { data: Arc::new(data), shape, grad, tape })
    }

    /// Builds a feature map of constants: no gradient is computed for it.
    pub fn constant(data: Vec<f32>, shape: [usize; 4]) -> Result<Self> {
        if data.len() != shape.iter().product::<usize>() {
            return Err(NnError::shape("feature map data", format!("{shape:?}"), &[data.len()]));
        }
        Ok(Self { data: Arc::new(data), shape, grad: None, tape: T::default() })
    }

    /// Wraps a dfdx tensor (one copy). When the tape is owned and `need_grad` is set, the
    /// gradient that reaches this feature map is added to the tensor's gradient; without
    /// `need_grad` no op computes a gradient for it (saves the first layer's input gradient).
    pub fn from_tensor(t: Tensor4<T>, need_grad: bool) -> Self {
        let (n, c, h, w) = *t.shape();
        let (t, mut tape) = t.split_tape();
        let data = t.as_vec();
        let grad = if T::OWNS_TAPE && need_grad { Some(GradCell::default()) } else { None };
        if let Some(cell) = grad.clone() {
            let ghost = t.ghost();
            tape.add_backward_op(move |grads| {
                let g = cell.take();
                if !g.is_empty() {
                    let dst = grads.get_or_alloc_mut(&ghost)?;
                    for (d, s) in dst.iter_mut().zip(g.iter()) {
                        *d += s;
                    }
                }
                Ok(())
            });
        }
        Self { data: Arc::new(data), shape: [n, c, h, w], grad, tape }
    }

    /// Converts back to a dfdx tensor (one copy unless the data is unshared); gradients of the
    /// tensor flow back into this feature map.
    pub fn into_tensor(self, dev: &Cpu) -> Result<Tensor4<T>> {
        let [n, c, h, w] = self.shape;
        let data = Arc::try_unwrap(self.data).unwrap_or_else(|a| (*a).clone());
        let t: Tensor4 = dev.try_tensor_from_vec(data, (n, c, h, w))?;
        let mut tape = self.tape;
        if let Some(cell) = self.grad {
            let ghost = t.ghost();
            let len = n * c * h * w;
            tape.add_backward_op(move |grads| {
                let g = grads.get_or_alloc_mut(&ghost)?;
                cell.accumulate(len, |dst| {
                    for (d, s) in dst.iter_mut().zip(g.iter()) {
                        *d += s;
                    }
                });
                Ok(())
            });
        }
        Ok(t.put_tape(tape))
    }

    /// The NCHW shape.
    pub fn shape(&self) -> [usize; 4] {
        self.shape
    }

    /// The data, NCHW order.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// A second handle on the same data and gradient cell, without the tape: for skip
    /// connections, whose gradient is accumulated by the consumer's backward.
    pub fn branch(&self) -> FeatureMap<NoneTape> {
        FeatureMap { data: self.data.clone(), shape: self.shape, grad: self.grad.clone(), tape: NoneTape }
    }

    /// A second handle on the same data and gradient cell with an empty tape of its own, for
    /// an activation with several taped consumers (the kernel heads of the denoiser). dfdx
    /// orders backward ops by creation across merged tapes, so every consumer's tape must be
    /// merged into the loss's; each consumer accumulates into the shared cell before the
    /// producer drains it.
    pub fn fork(&self) -> FeatureMap<T> {
        FeatureMap { data: self.data.clone(), shape: self.shape, grad: self.grad.clone(), tape: T::default() }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the map holds no values.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub(crate) fn into_parts(self) -> (Arc<Vec<f32>>, [usize; 4], Option<GradCell>, T) {
        (self.data, self.shape, self.grad, self.tape)
    }
}

/// Builds the output of a one-input op and registers its backward.
///
/// The output gets a gradient cell when the tape is owned and `wants_grad` (something upstream
/// needs a gradient: the input, a second input or parameters). `backward(dy, dx_cell)` runs
/// when a gradient reached the output; `dx_cell` is the input's cell if it has one.
pub(crate) fn unary_op<T: Tape<f32, Cpu>>(
    input_grad: Option<GradCell>,
    mut tape: T,
    out: Vec<f32>,
    out_shape: [usize; 4],
    wants_grad: bool,
    backward: impl FnOnce(&[f32], Option<&GradCell>) + 'static,
) -> FeatureMap<T> {
    let out_grad = if T::OWNS_TAPE && wants_grad { Some(GradCell::default()) } else { None };
    if let Some(og) = out_grad.clone() {
        tape.add_backward_op(move |_| {
            let dy = og.take();
            if !dy.is_empty() {
                backward(&dy, input_grad.as_ref());
            }
            Ok(())
        });
    }
    FeatureMap { data: Arc::new(out), shape: out_shape, grad: out_grad, tape }
}

/// Test helpers shared by the op modules.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// Runs `op` on `x` through a dfdx tape and returns `(y, dL/dx)` for `L = sum(y * r)`,
    /// with `r` generated from the output shape.
    pub(crate) fn grad_through(
        x: Vec<f32>,
        shape: [usize; 4],
        r: impl Fn(usize) -> f32,
        op: impl FnOnce(FeatureMap<OwnedTape<f32, Cpu>>) -> FeatureMap<OwnedTape<f32, Cpu>>,
    ) -> (Vec<f32>, [usize; 4], Vec<f32>) {
        let dev = Cpu::default();
        let [n, c, h, w] = shape;
        let xt: Tensor4 = dev.tensor_from_vec(x, (n, c, h, w));
        let f = FeatureMap::from_tensor(xt.leaky_trace(), true);
        let y = op(f);
        let ys = y.shape();
        let yt = y.into_tensor(&dev).unwrap();
        let rv: Vec<f32> = (0..ys.iter().product::<usize>()).map(r).collect();
        let rt: Tensor4 = dev.tensor_from_vec(rv, (ys[0], ys[1], ys[2], ys[3]));
        let yv = yt.retaped::<NoneTape>().as_vec();
        let loss = (yt * rt).sum();
        let g = loss.backward();
        (yv, ys, g.get(&xt).as_vec())
    }

    /// Deterministic pseudo-random values in [-1, 1).
    pub(crate) fn values(n: usize, seed: u64) -> Vec<f32> {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
            })
            .collect()
    }

    /// Central finite difference in f64 of `L(x) = sum(f(x) * r)`.
    pub(crate) fn fd_grad(x: &[f32], r: &[f64], f: impl Fn(&[f64]) -> Vec<f64>) -> Vec<f64> {
        let mut xv: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        let h = 1e-6;
        let loss = |xv: &[f64]| f(xv).iter().zip(r).map(|(a, b)| a * b).sum::<f64>();
        (0..x.len())
            .map(|i| {
                let o = xv[i];
                xv[i] = o + h;
                let lp = loss(&xv);
                xv[i] = o - h;
                let lm = loss(&xv);
                xv[i] = o;
                (lp - lm) / (2.0 * h)
            })
            .collect()
    }

    pub(crate) fn assert_close(a: &[f32], b: &[f64], tol: f64, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}: length");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((*x as f64 - y).abs() <= tol * (1.0 + y.abs()), "{what}[{i}]: {x} vs {y}");
        }
    }
}
