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
    /// A weight file that does not exist.
    #[error("weight file {} not found; run `cargo xtask train` or pass --weights DIR", path.display())]
    MissingWeights {
        /// The path looked at.
        path: PathBuf,
    },
    /// A weight file whose architecture is not one this crate can load.
    #[error("{}: metadata `architecture` is `{found}`, expected one of {expected:?}", path.display())]
    UnknownArchitecture {
        /// The weight file.
        path: PathBuf,
        /// The architecture it names.
        found: String,
        /// The names this crate loads.
        expected: Vec<&'static str>,
    },
    /// A file that is not what it should be.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// Two networks of one directory that were not trained together (another dataset key,
    /// or a sampling map and Ours' denoiser from different selections or runs).
    #[error("{} and {} do not belong together: {message}", first.display(), second.display())]
    NotTrainedTogether {
        /// One manifest.
        first: PathBuf,
        /// The other.
        second: PathBuf,
        /// What differs, with both sides.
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
