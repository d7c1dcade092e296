//! dasr-train: the staged end-to-end trainer of *Deep Adaptive Sampling for Low Sample
//! Count Rendering* (Sec. 5), the per-strategy denoisers of the baselines, and the export
//! of trained weights with their manifests.
//!
//! **Job.** Stage 1 trains the denoiser on inputs the render simulator composes from
//! random smooth sampling maps at several budgets, with the per-pixel sample count as an
//! input; stage 2 trains the sampling-map network with the denoiser frozen, either through
//! the renderer gradient (Sec. 4.2) or by regressing the map onto the denoiser's error on
//! whole views ([`MapObjective`]); stage 3 alternates between the two; then a denoiser is
//! fine-tuned for each baseline strategy (uniform, variance, SURE) on that strategy's inputs.
//! Adam, mini-batches of random patches, flips, 90° rotations and colour permutations; every
//! phase after stage 1 selects its networks on the validation views ([`SelectionMetric`]).
//!
//! **Inputs and outputs.** In: a [`TrainProfile`], the training and validation views of a
//! simulator dataset (`dasr_simulator::dataset`), a run directory. Out: a checkpoint that
//! a killed run resumes from bit-identically, intermediate weights, `losses.csv` and
//! `losses.png`; [`export_models`] copies the final networks to a models directory with a
//! manifest each (`dasr::ModelManifest`, the type `dasr::Models::load` checks).
//!
//! **What it does not know.** Nothing of scenes, rays or the path tracer: training sees
//! only stored power-of-two renders, and the renderer enters as the simulator's combiner.
//! It does not evaluate methods on the test set (that is `dasr-eval`).
//!
//! Train the `tiny` profile for a few steps on the `tiny` dataset, export, and load the
//! networks as a renderer would:
//!
//! ```
//! use dasr_simulator::dataset::{Dataset, DatasetProfile, Shard, Split};
//! use dasr_train::{export_models, train, RunOutcome, TrainOptions, TrainProfile};
//!
//! let tmp = std::env::temp_dir().join(format!("dasr-train-doc-{}", std::process::id()));
//! let dataset = Dataset::new(&tmp.join("data"), DatasetProfile::tiny())?;
//! dataset.build(Shard::ALL, &|_| {})?;
//! let (views, validation) = (dataset.load_split(Split::Train)?, dataset.load_split(Split::Validation)?);
//! let profile = TrainProfile {
//!     stage1_iterations: 3, stage2_iterations: 2, stage3_iterations: 2, baseline_iterations: 1,
//!     validation_every: 2, ..TrainProfile::tiny()
//! };
//! let opts = TrainOptions { run_dir: tmp.join("run"), stop_after: None, progress: None,
//!                           extra_dataset_keys: vec![] };
//! assert!(matches!(train(&profile, &views, &validation, &dataset.key(), &opts)?, RunOutcome::Finished(_)));
//! export_models(&tmp.join("run"), &tmp.join("models"), None)?;
//! let models = dasr::Models::load(&tmp.join("models"))?; // manifests checked against the files
//! assert_eq!(models.dataset_key(), Some(dataset.key().as_str()));
//! # std::fs::remove_dir_all(&tmp)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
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
pub mod profiles;
pub mod selection;
pub mod trainer;

pub use augment::{ColourPermutation, Dihedral};
pub use checkpoint::{LossRecord, PhaseResult, RunState, Selection};
pub use error::{Result, TrainError};
pub use export::{check_export_target, export_models, ModelManifest, MODEL_FILES};
pub use profile::{ArchitectureChoice, MapObjective, SelectionMetric, Stage1ValidationMaps, TrainProfile};
pub use profiles::{LoadedTraining, ProfileLibrary};
pub use trainer::{train, Progress, RunOutcome, TrainOptions, PHASES};
