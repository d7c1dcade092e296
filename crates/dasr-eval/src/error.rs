//! Errors of the evaluation; each names the file, image or view and what was wrong.

use std::path::PathBuf;

/// What can go wrong while evaluating.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// An image holds NaN or Inf (a metric never returns NaN: it refuses).
    #[error("image '{image}' has a non-finite value {value} in channel {channel} at pixel ({x}, {y})")]
    NonFinite {
        /// Which image (e.g. `estimate`, `reference`, or a view and method).
        image: String,
        /// Channel index.
        channel: usize,
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
        /// The value.
        value: f32,
    },
    /// Sizes that do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A file that is not what it should be.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// Reading or writing a file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// From the adaptive renderer (models directory, networks).
    #[error(transparent)]
    Dasr(#[from] dasr::DasrError),
    /// From the networks.
    #[error(transparent)]
    Nn(#[from] dasr_nn::NnError),
    /// From the renderer.
    #[error(transparent)]
    Render(#[from] dasr_render::RenderError),
    /// From the baseline samplers.
    #[error(transparent)]
    Baseline(#[from] dasr_baselines::BaselineError),
    /// From the simulator or dataset.
    #[error(transparent)]
    Simulator(#[from] dasr_simulator::SimulatorError),
    /// Drawing a figure.
    #[error("figure {}: {message}", path.display())]
    Figure {
        /// The figure file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

impl EvalError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        EvalError::Io { path: path.into(), source }
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
