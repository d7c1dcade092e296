//! dasr-nn: the networks of Deep Adaptive Sampling (Kuznetsov et al. 2018), on dfdx.
#![warn(missing_docs)]

pub mod allocator;
pub mod architecture;
pub mod conv;
mod conv_direct;
pub mod padding;
pub mod unet;
pub mod sampling_map;
pub mod renderer_gradient;
pub mod loss;
pub mod preprocess;
pub mod networks;
pub mod weights;
pub mod error;
pub mod feature_map;
pub mod params;
pub mod pool;
pub mod upsample;
pub mod concat;
pub(crate) mod parallel;

pub use conv::{ConvShape, Nonlinearity};
pub use error::{NnError, Result};
pub use feature_map::{FeatureMap, GradCell, Tensor4};
