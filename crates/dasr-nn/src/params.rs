//! Flat parameter storage shared by the conv layers of one forward pass.
//!
//! A network keeps all its parameters in one dfdx tensor (so dfdx's Adam updates them as
//! one vector). A forward pass copies them once into a [`ParamSnapshot`]; each conv layer
//! reads its weights and bias at fixed offsets and, when taped, adds its gradients into
//! the snapshot's gradient cell, which is handed to dfdx's `Gradients` at the end of the
//! backward pass.

use std::sync::Arc;

use crate::feature_map::GradCell;

/// One forward pass's view of a network's parameters.
#[derive(Clone, Debug)]
pub struct ParamSnapshot {
    pub(crate) values: Arc<Vec<f32>>,
    pub(crate) grad: Option<GradCell>,
}

impl ParamSnapshot {
    /// Wraps parameter values; with `trace` set, conv layers accumulate gradients.
    pub fn new(values: Vec<f32>, trace: bool) -> Self {
        Self { values: Arc::new(values), grad: trace.then(GradCell::default) }
    }

    /// The parameter values.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// The accumulated gradient (empty if none flowed back yet).
    pub fn take_grad(&self) -> Vec<f32> {
        self.grad.as_ref().map(GradCell::take).unwrap_or_default()
    }
}

/// Where one 3x3 conv layer's parameters live in the flat vector.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConvLayer {
    /// Standard name prefix, e.g. `enc0.conv0` (weights are `<name>.weight`, `<name>.bias`).
    pub name: String,
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Offset of the OIHW weight (`cout * cin * 9` values).
    pub weight_offset: usize,
    /// Offset of the bias (`cout` values).
    pub bias_offset: usize,
}

impl ConvLayer {
    /// Number of weight values.
    pub fn weight_len(&self) -> usize {
        self.cout * self.cin * 9
    }
}
