//! dasr-train: the staged end-to-end trainer of *Deep Adaptive Sampling for Low Sample
//! Count Rendering* (Sec. 5), the per-strategy denoisers of the baselines, and the export
//! of trained weights with their manifests.
//!
//! **Job.** Stage 1 trains the denoiser on inputs the render simulator composes from
//! random smooth sampling maps; stage 2 trains the sampling-map network through the
//! frozen denoiser and the renderer gradient; stage 3 alternates between the two; then a
//! denoiser is fine-tuned for each baseline strategy (uniform, variance, SURE) on that
//! strategy's inputs. Adam, mini-batches of random patches, flips and 90° rotations.
//!
//! **Inputs and outputs.** In: a [`TrainProfile`], the training and validation views of a
//! simulator dataset (`dasr_simulator::Dataset`), a run directory. Out: a checkpoint that
//! a killed run resumes from bit-identically, intermediate weights, `losses.csv` and
//! `losses.png`; [`export_models`] copies the final networks to `models/<profile>/` with a
//! manifest each.
//!
//! **What it does not know.** Nothing of scenes, rays or the path tracer: training sees
//! only stored power-of-two renders, and the renderer enters as the simulator's combiner.
//! It does not evaluate methods on the test set (that is `dasr-eval`).
#![warn(missing_docs)]

pub mod adam;
pub mod augment;
pub mod checkpoint;
pub mod curves;
pub mod data;
pub mod error;
pub mod error_target;
pub mod export;
pub mod profile;
pub mod selection;
pub mod trainer;

pub use augment::{ColourPermutation, Dihedral};
pub use checkpoint::{LossRecord, PhaseResult, RunState, Selection};
pub use error::{Result, TrainError};
pub use export::{check_export_target, export_models, ModelManifest, MODEL_FILES};
pub use profile::{ArchitectureChoice, MapObjective, SelectionMetric, Stage1ValidationMaps, TrainProfile};
pub use trainer::{train, Progress, RunOutcome, TrainOptions, PHASES};
