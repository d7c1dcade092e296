//! `dasr-simulator`: the render simulator of Deep Adaptive Sampling
//! (Sec. 4.1, Eq. 2).
//!
//! Training needs images at any per-pixel sample count thousands of times per
//! run; rendering them live is impractical. So each view is rendered once at
//! 2^0 … 2^K spp with several independent alternatives per level, plus a
//! high-spp reference ([`PowerOfTwoRenders`], stored on disk with a manifest
//! and checksums), and any integer count map s(p) is composed from them by its
//! binary decomposition ([`RenderSimulator`]).
//!
//! - **Input**: [`PlanarImage`]s of per-pixel means (colour and the eight
//!   auxiliary channels), produced from `dasr-render`'s buffers; count maps.
//! - **Output**: composed images `I_s` and the ground truth `I_∞`, in the
//!   planar layout the networks consume; stored views and datasets on disk.
//! - **Does not know** about networks, sampling maps or losses: it composes
//!   the counts it is given.
//!
//! ```
//! use dasr_simulator::{combine_two, PlanarImage};
//! // Two disjoint renders: 1 sample of value 1 and 3 samples averaging 5.
//! let mut a = PlanarImage::zeros(1, 1);
//! a.data.fill(1.0);
//! let mut b = PlanarImage::zeros(1, 1);
//! b.data.fill(5.0);
//! let c = combine_two(&a, &[1], &b, &[3]).unwrap();
//! assert_eq!(c.data[0], 4.0); // (1·1 + 3·5) / 4
//! ```
#![warn(missing_docs)]

pub mod combine;
pub mod dataset;
pub mod error;
pub mod ground_truth;
pub mod planar;
pub mod render_store;
pub mod simulator;
pub mod store;

pub use combine::{bit, capacity, combine_two, compose_binary, levels_of};
pub use error::{Result, SimulatorError};
pub use planar::{PlanarImage, Region, CHANNELS, CHANNEL_NAMES};
pub use render_store::{check_invalid_samples, image_seed, render_view, ViewSpec, MAX_INVALID_SAMPLE_FRACTION};
pub use simulator::{Overflow, RenderSimulator, SimulatedRender};
pub use store::{PowerOfTwoRenders, StoreLayout, ViewManifest};
