//! `dasr-baselines`: the sampling strategies Deep Adaptive Sampling is
//! compared with (Sec. 6) — uniform, 4x4-patch variance (Lee, Redner,
//! Uselton 1985) and SURE with cross-bilateral filters (Li, Wu, Chuang 2012)
//! — and the equal-quality uniform search.
//!
//! - **Input**: the initial uniform render ([`InitialRender`], from
//!   `dasr-render`'s buffers: colour, albedo, normal, depth, per-pixel sum of
//!   squares) and a budget n of additional spp.
//! - **Output**: an integer map of additional samples whose total is exactly
//!   n × pixels ([`budget`] documents the rounding).
//! - **Does not know** about networks or the simulator: the filters here only
//!   make maps; every method's final image comes from a denoiser elsewhere.
//!
//! ```
//! use dasr_baselines::{InitialRender, SamplingStrategy, VarianceConfig};
//! use dasr_render::RenderBuffers;
//! use glam::Vec3;
//!
//! // A 1-spp render whose right half is noisy.
//! let mut b = RenderBuffers::new(8, 4);
//! for i in 0..b.len() {
//!     let noisy = i % 8 >= 4 && i % 2 == 0;
//!     let c = Vec3::splat(if noisy { 2.0 } else { 0.5 });
//!     b.spp[i] = 1;
//!     b.color_sum[i] = c;
//!     b.color_sq_sum[i] = c * c;
//!     b.depth_sum[i] = 1.0;
//! }
//! let input = InitialRender::from_buffers(&b).unwrap();
//! let map = SamplingStrategy::Variance(VarianceConfig::default()).map(&input, 3, None).unwrap();
//! assert_eq!(map.iter().sum::<u32>(), 3 * 32); // exactly the budget
//! assert!(map[7] > map[0]); // more samples where the variance is
//! ```
#![warn(missing_docs)]

pub mod bilateral;
pub mod budget;
pub mod equal_quality;
pub mod error;
pub mod input;
pub mod strategy;
pub mod sure;
pub mod variance;

pub use bilateral::{cross_bilateral, BilateralParams, Guide};
pub use budget::distribute;
pub use equal_quality::{equal_quality_spp, equal_quality_uniform, EqualQuality};
pub use error::{BaselineError, Result};
pub use input::{luminance, InitialRender};
pub use strategy::SamplingStrategy;
pub use sure::{sure, sure_density, sure_estimate, sure_map, SureConfig, SureEstimate};
pub use variance::{patch_variance, variance_density, variance_map, VarianceConfig};
