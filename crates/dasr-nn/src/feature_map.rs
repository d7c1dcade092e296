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

    /// Wraps a dfdx tensor (one copy). When the tape is owned and `need_grad` is set, the
    /// gradient that reaches this feature map is added to the tensor's gradient.
    pub fn from_tensor(t: Tensor4<T>, need_grad: bool) -> Self {
        let (n, c, h, w) = *t.shape();
        let (t, mut tape) = t.split_tape();
        let data = t.as_vec();
        let grad = if T::OWNS_TAPE { Some(GradCell::default()) } else { None };
        if let (true, Some(cell)) = (need_grad, grad.clone()) {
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
