//! `dasr`: deep adaptive sampling as a library (Kuznetsov, Kalantari, Ramamoorthi, *Deep
//! Adaptive Sampling for Low Sample Count Rendering*, EGSR 2018). Load a models directory
//! once, hand it a 1-spp render, get a map of where the additional samples go, hand it the
//! adaptive render, get the denoised image.
//!
//! - **Input**: a models directory ([`Models::load`]: `models/default/` ships one; every
//!   weight file's manifest is checked against it, the networks are checked to belong
//!   together, `inference.json` says how the denoiser is run), and per render either a
//!   `dasr_render` scene ([`AdaptiveRenderer`]) or your renderer's own buffers
//!   ([`FrameBuffers`]: colour, albedo, normal, depth, visibility, as per-pixel means).
//! - **Output**: the sampling map (additional samples per pixel, exactly the budget on
//!   average) and the denoised linear RGB image ([`RgbImage`]).
//! - **Does not know** how the networks were trained or how they are evaluated: no
//!   training, datasets, metrics or plotting here (that is `dasr-train` and `dasr-eval`).
//!   Errors are typed ([`DasrError`]), name the file or buffer, and a wrong-sized buffer or
//!   a NaN is refused, never a panic.
//! - **Speed**: each network op allocates its output; a renderer that calls the networks
//!   every frame should call [`keep_freed_memory`] once at start-up (it tells glibc to keep
//!   freed blocks in the heap, process-wide), or every pass pays for fresh zeroed pages — a
//!   quarter of the denoiser's time at 512² on 2 cores.
//!
//! With a scene of `dasr_render` (here the Cornell box at 32 x 32, 1 + 3 spp):
//!
//! ```
//! use dasr::{AdaptiveRenderer, Models};
//! use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
//!
//! let models = Models::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/default").as_ref())?;
//! let scene = PreparedScene::new(&showcase::cornell_box())?;
//! let renderer = Renderer::new(&scene, RenderSettings::new(32, 32).seed(1));
//! let out = AdaptiveRenderer::new(&models).render(&renderer)?;
//! assert_eq!(out.additional.iter().sum::<u32>(), 3 * 32 * 32); // 3 more spp on average
//! assert_eq!((out.denoised.width, out.denoised.height), (32, 32));
//! # Ok::<(), dasr::DasrError>(())
//! ```
//!
//! With a renderer of your own, between its two passes:
//!
//! ```
//! use dasr::{Budget, FrameBuffers, Models};
//!
//! let models = Models::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/default").as_ref())?;
//! let (w, h) = (24u32, 16u32);
//! let n = (w * h) as usize;
//! // Your first pass: 1 spp per pixel, means of each buffer (here a flat grey wall).
//! let (colour, albedo, normal) = (vec![[0.3f32; 3]; n], vec![[0.6f32; 3]; n], vec![[0.0, 0.0, 1.0]; n]);
//! let (depth, visibility) = (vec![2.0f32; n], vec![1.0f32; n]);
//! let frame = FrameBuffers { width: w, height: h, colour: &colour, albedo: &albedo, normal: &normal,
//!                            depth: &depth, visibility: &visibility, emission: None };
//! let additional = models.sampling_map(&frame.to_planar()?, &Budget::default())?;
//! // ... your second pass renders additional[p] more samples in pixel p; then the means
//! // over all 1 + additional[p] samples, and the count, go to the denoiser:
//! let spp: Vec<u32> = additional.iter().map(|a| 1 + a).collect();
//! let image = models.denoise(&frame.to_planar()?, &spp, frame.emission_planes()?.as_deref())?;
//! assert!(image.data.iter().all(|v| v.is_finite()));
//! // A buffer of the wrong size is an error that names it.
//! let short = FrameBuffers { depth: &depth[1..], ..frame };
//! assert!(short.to_planar().unwrap_err().to_string().contains("'depth'"));
//! # Ok::<(), dasr::DasrError>(())
//! ```
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod adaptive;
pub mod error;
pub mod frame;
pub mod image;
pub mod manifest;
pub mod models;
pub mod networks;
pub mod self_ensemble;
pub mod tiling;

pub use adaptive::{complete, emission_planes, network_input, AdaptiveRender, AdaptiveRenderer, Budget, PhaseTimes};
pub use dasr_nn::allocator::keep_freed_memory;
pub use dasr_simulator::PlanarImage;
pub use error::{DasrError, Result};
pub use frame::FrameBuffers;
pub use image::RgbImage;
pub use manifest::{ModelManifest, PhaseResult, Selection};
pub use models::{denoiser_file, Method, MethodDenoiser, Models, SAMPLING_MAP_FILE};
pub use networks::{AnyDenoiser, AnySamplingMap};
pub use self_ensemble::{EmissionHandling, InferenceConfig, SelfEnsemble, INFERENCE_FILE};
pub use tiling::Tiling;
