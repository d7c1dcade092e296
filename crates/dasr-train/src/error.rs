//! Errors of the trainer: every one names the file or the phase it concerns.

use std::path::PathBuf;

/// A trainer error.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The dataset could not be read or is incomplete.
    #[error("dataset: {0}")]
    Dataset(#[from] dasr_simulator::SimulatorError),
    /// A network operation failed.
    #[error("network: {0}")]
    Network(#[from] dasr_nn::NnError),
    /// A baseline sampling map could not be made.
    #[error("baseline sampling map: {0}")]
    Baseline(#[from] dasr_baselines::BaselineError),
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A checkpoint or manifest is malformed or belongs to another run.
    #[error("{path}: {message}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// The profile or the data do not allow training.
    #[error("{0}")]
    Config(String),
    /// Training produced non-finite values too many times in a row.
    #[error("phase {phase}: {count} consecutive steps with a non-finite loss or gradient (last at iteration {iteration}); stopping")]
    Diverged {
        /// The phase.
        phase: String,
        /// Consecutive skipped steps.
        count: u32,
        /// The iteration of the last one.
        iteration: u64,
    },
    /// Plotting the loss curves failed.
    #[error("{path}: plotting failed: {message}")]
    Plot {
        /// The image file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

impl From<dasr_io::IoError> for TrainError {
    fn from(e: dasr_io::IoError) -> Self {
        TrainError::Io { path: e.path, source: e.source }
    }
}

/// Result with [`TrainError`].
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TrainError {
    let path = path.into();
    move |source| TrainError::Io { path, source }
}
