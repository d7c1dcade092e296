//! `dasr-render`: a deterministic, physically based unidirectional path
//! tracer that produces colour, auxiliary buffers and per-pixel sample
//! statistics for any integer sample-count map.
//!
//! - **Input**: a [`Scene`] (meshes, materials, textures, instances with
//!   optional linear motion, a camera, an environment), built in code, loaded
//!   from a scene file, or made by the procedural generator; [`RenderSettings`]
//!   and a per-pixel sample-count map.
//! - **Output**: [`RenderBuffers`] of per-pixel *sums* (colour, squared
//!   colour, albedo, normal, depth, visibility) and sample counts, written to
//!   EXR/PNG on request.
//! - **Invariant**: the k-th sample of a pixel is a pure function of
//!   (scene, seed, pixel, k), so output is bit-identical on any thread count
//!   and a render can be continued with more samples.
//! - **Does not know** about sampling maps, networks, the render simulator
//!   or training: it renders the counts it is given.
//!
//! ```
//! use dasr_render::{showcase, PreparedScene, RenderSettings, Renderer};
//!
//! let scene = PreparedScene::new(&showcase::cornell_box())?;
//! let renderer = Renderer::new(&scene, RenderSettings::new(16, 16).seed(3));
//! let mut buffers = renderer.render_uniform(1)?; // 1 spp with auxiliary buffers
//! // Continue each pixel's sample sequence: 2 more samples in the left half, none elsewhere.
//! let more: Vec<u32> = (0..16 * 16).map(|i| if i % 16 < 8 { 2 } else { 0 }).collect();
//! renderer.render_more(&mut buffers, &more)?;
//! assert_eq!((buffers.spp[0], buffers.spp[15]), (3, 1));
//! // The same counts in one go give the same sums: the k-th sample of a pixel is fixed.
//! let counts: Vec<u32> = more.iter().map(|m| m + 1).collect();
//! assert_eq!(renderer.render_counts(&counts)?.color_sum, buffers.color_sum);
//! assert!(buffers.mean_color().iter().all(|c| c.is_finite() && c.min_element() >= 0.0));
//! # Ok::<(), dasr_render::RenderError>(())
//! ```
#![warn(missing_docs)]

pub mod accel;
pub mod buffers;
mod bvh8;
pub mod camera;
pub mod environment;
pub mod error;
pub mod features;
pub mod integrator;
pub mod lights;
pub mod materials;
pub mod mesh;
pub mod mesh_validation;
pub mod microfacet;
pub mod mitsuba_export;
pub mod obj;
pub mod output;
pub mod procedural;
pub mod render;
pub mod sampler;
pub mod scene;
pub mod scene_builder;
pub mod scene_file;
pub mod shapes;
pub mod showcase;
pub mod textures;
pub mod value_rules;
pub mod warp;

pub use buffers::{AuxSample, RenderBuffers};
pub use camera::Camera;
pub use environment::Environment;
pub use error::{RenderError, Result};
pub use features::SceneFeatures;
pub use materials::{Albedo, Bsdf, BsdfSample, Material, MaterialId, SurfaceBsdf};
pub use mesh::TriangleMesh;
pub use mesh_validation::SceneSummary;
pub use render::{Kernel, LightStrategy, PreparedScene, RenderSettings, RenderStats, Renderer};
pub use scene::{Instance, Motion, Scene};
pub use textures::{ImageTexture, Texture, TextureId};

/// Identifies the renderer's output distribution. Bump it whenever a change
/// alters what a render of the same scene and seed produces (sampler,
/// integrator, materials), so stored datasets keyed by it are re-rendered.
pub const RENDERER_VERSION: &str = "dasr-render 0.1.0/2";
