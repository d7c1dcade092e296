//! Errors of the simulator. Each names the view, level or file concerned.

use std::path::PathBuf;

/// Everything that can go wrong while storing, loading or combining renders.
#[derive(Debug, thiserror::Error)]
pub enum SimulatorError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A stored file is damaged, partial or of another format; it must be re-rendered.
    #[error("{path}: damaged or partial render store file: {message}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// An image holds NaN or Inf.
    #[error("view '{view}', {image}: non-finite value {value} in channel '{channel}' at pixel ({x}, {y})")]
    NonFinite {
        /// The view.
        view: String,
        /// Which image of the view (e.g. "level 3 alternative 1", "reference").
        image: String,
        /// The channel name.
        channel: &'static str,
        /// The value found.
        value: f32,
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
    },
    /// A count map asks for more samples than the store holds at a pixel.
    #[error("pixel ({x}, {y}) asks for {count} samples but the store holds at most {capacity} (use Overflow::Clamp or Overflow::BlendToReference to allow this)")]
    OverCapacity {
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
        /// The count asked for.
        count: u32,
        /// The most the store can compose.
        capacity: u32,
    },
    /// Images, maps or regions whose sizes do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A store whose configuration differs from the one asked for.
    #[error("{path}: store does not match the requested configuration: {message}")]
    Mismatch {
        /// The manifest.
        path: PathBuf,
        /// What differs.
        message: String,
    },
    /// A view's renders have more NaN or infinite samples than
    /// [`crate::render_store::MAX_INVALID_SAMPLE_FRACTION`] allows.
    #[error("view '{view}': {invalid} of {samples} samples ({fraction:.2e}) had NaN or infinite radiance, more than the allowed fraction {max:.0e}; the scene or the renderer is broken")]
    InvalidSamples {
        /// The view.
        view: String,
        /// Samples with non-finite radiance.
        invalid: u64,
        /// Samples rendered for the view.
        samples: u64,
        /// `invalid / samples`.
        fraction: f64,
        /// The allowed fraction.
        max: f64,
    },
    /// A dataset profile file that cannot be read as one, or whose values are out of range.
    #[error("dataset profile {path}: {message}")]
    Profile {
        /// The file.
        path: PathBuf,
        /// The field and what is wrong with it.
        message: String,
    },
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] dasr_render::RenderError),
}

/// Shorthand for results of this crate.
pub type Result<T, E = SimulatorError> = std::result::Result<T, E>;

impl SimulatorError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimulatorError::Io { path: path.into(), source }
    }
}
