//! `dasr-eval`: the evaluation of Deep Adaptive Sampling (Sec. 6) — the image metrics,
//! every method of Table 1 run end to end with the real renderer, the tables, the figures
//! and the report.
//!
//! - **Input**: trained networks (`models/<profile>/`, loaded by the `dasr` library as [`Models`]), the dataset's test views
//!   (their scenes and stored references, from `dasr-simulator`), and `dasr-render` for
//!   the initial and the adaptive samples.
//! - **Output**: per-view [`ViewResult`]s (cached as JSON so a run resumes), Table 1 as
//!   Markdown and CSV beside the paper's numbers, the figures of Figs. 5–8 and 10 as PNG,
//!   and an `index.md` report.
//! - **Does not know** how the networks are trained or how the dataset is built: it reads
//!   weight files and stored views and never writes either. It does not know of the render
//!   simulator's composition either: every image it scores comes from the real renderer.
//!
//! ```
//! use dasr_eval::metrics::{rmse, rmse_clipped};
//! use dasr_eval::RgbImage;
//! let reference = RgbImage::new(2, 1, vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0]).unwrap();
//! let estimate = RgbImage::new(2, 1, vec![3.0, 1.0, 1.0, 1.0, 1.0, 1.0]).unwrap();
//! // (3 - 1)^2 / (1 + 0.01) in one value out of six.
//! assert!((rmse(&estimate, &reference).unwrap() - 4.0 / 1.01 / 6.0).abs() < 1e-12);
//! // Clipped to [0, 1], the two images are equal.
//! assert_eq!(rmse_clipped(&estimate, &reference).unwrap(), 0.0);
//! ```
#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod error;
pub mod figures;
pub mod method;
pub mod metrics;
pub mod paired;
pub mod report;
pub mod table;
pub mod view;

pub use dasr::{AnyDenoiser, AnySamplingMap, MethodDenoiser, ModelManifest, Models, RgbImage};
pub use dasr::{InferenceConfig, SelfEnsemble};
pub use error::{EvalError, Result};
pub use method::{
    eq_uniform, render_initial, run_batches, run_method, EqUniform, InitialSamples, Method, MethodConfig, MethodOutput,
    PhaseTimes,
};
pub use metrics::Metrics;
pub use paired::PairedComparison;
pub use table::{one_denoiser_note, Table1, PAPER_TABLE1};
pub use view::{evaluate_view, ViewImages, ViewResult};
