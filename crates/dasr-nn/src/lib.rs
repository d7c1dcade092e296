//! dasr-nn: the networks of Deep Adaptive Sampling (Kuznetsov et al. 2018), on dfdx.
#![warn(missing_docs)]

pub mod conv;
pub mod error;
pub mod feature_map;
pub(crate) mod parallel;

pub use conv::{ConvShape, Nonlinearity};
pub use error::{NnError, Result};
pub use feature_map::{FeatureMap, GradCell, Tensor4};
