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
//! A store of one view rendered at 1, 2 and 4 spp (two alternatives each) and a 16-spp
//! reference, and an image composed from it at 1 to 7 spp per pixel:
//!
//! ```
//! use dasr_render::{showcase, PreparedScene, RenderSettings};
//! use dasr_simulator::{render_view, Overflow, Region, RenderSimulator, StoreLayout, ViewSpec};
//!
//! let scene = PreparedScene::new(&showcase::cornell_box())?;
//! let layout = StoreLayout { levels: 3, alternatives: 2, reference_spp: 16 };
//! let spec = ViewSpec { view: "doc/cornell".into(), config_key: "doc".into(), seed: 5 };
//! let store = render_view(&scene, RenderSettings::new(8, 8), layout, &spec, &|_, _| {})?;
//! let sim = RenderSimulator::new(&store);
//! // Any count up to 2^3 - 1 = 7 per pixel, from its binary decomposition (5 = 1 + 4 spp).
//! let counts: Vec<u32> = (0..64).map(|i| 1 + i % 7).collect();
//! let composed = sim.compose(&counts, Region::full(8, 8), &[0, 1, 0], Overflow::Error)?;
//! assert_eq!(composed.counts, counts);
//! // A pixel of 4 samples is exactly the stored 4-spp render's.
//! let four = store.uniform_render(4, 0).unwrap();
//! assert_eq!(composed.image.data[3], four.data[3]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

pub mod combine;
pub mod dataset;
pub mod error;
pub mod ground_truth;
pub mod planar;
pub mod render_store;
pub mod scene_views;
pub mod simulator;
pub mod store;

pub use combine::{bit, capacity, combine_two, compose_binary, levels_of};
pub use error::{Result, SimulatorError};
pub use planar::{PlanarImage, Region, CHANNELS, CHANNEL_NAMES, EMISSION_CHANNELS};
pub use render_store::{check_invalid_samples, image_seed, render_view, ViewSpec, MAX_INVALID_SAMPLE_FRACTION};
pub use simulator::{Overflow, RenderSimulator, SimulatedRender};
pub use store::{PowerOfTwoRenders, StoreLayout, StoredEmission, ViewManifest};
