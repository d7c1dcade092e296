//! Errors of the adaptive renderer; each names the file or buffer and what was wrong.

use std::path::PathBuf;

/// What can go wrong loading a models directory or running its networks.
#[derive(Debug, thiserror::Error)]
pub enum DasrError {
    /// A buffer holds NaN or Inf.
    #[error("buffer '{buffer}' has a non-finite value {value} in channel {channel} at pixel ({x}, {y})")]
    NonFinite {
        /// Which buffer (e.g. `initial render`, `denoiser output`).
        buffer: String,
        /// Channel index.
        channel: usize,
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
        /// The value.
        value: f32,
    },
    /// Buffers whose sizes do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A weight file that does not exist.
    #[error("weight file {} not found; run `cargo xtask train` or pass --weights DIR", path.display())]
    MissingWeights {
        /// The path looked at.
        path: PathBuf,
    },
    /// A weight file whose architecture is not one this crate can load, or not the role
    /// it sits in (a denoiser where the sampling map belongs).
    #[error("{}: metadata `architecture` is `{found}`, expected one of {expected:?}", path.display())]
    UnknownArchitecture {
        /// The weight file.
        path: PathBuf,
        /// The architecture it names.
        found: String,
        /// The names this crate loads in that role.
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
    /// Two networks of one directory that were not trained together.
    #[error("{} and {} do not belong together: {message}", first.display(), second.display())]
    NotTrainedTogether {
        /// One file.
        first: PathBuf,
        /// The other.
        second: PathBuf,
        /// What differs, with both sides.
        message: String,
    },
    /// Reading a file.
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
}

impl DasrError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DasrError::Io { path: path.into(), source }
    }

    /// The first non-finite value of `data` (planes of `width x height`), if any.
    pub fn first_non_finite(buffer: &str, data: &[f32], width: u32, height: u32) -> Result<()> {
        let m = (width as usize * height as usize).max(1);
        Self::first_non_finite_with(buffer, data.len(), width, height, |c, p| data[c * m + p])
    }

    /// [`DasrError::first_non_finite`] of `len` planar values that are never held: value `j`
    /// is `value(channel, pixel)` with `channel = j / (width · height)`, `pixel` the rest
    /// (a render's means read straight from its sums, say).
    pub fn first_non_finite_with(
        buffer: &str,
        len: usize,
        width: u32,
        height: u32,
        value: impl Fn(usize, usize) -> f32,
    ) -> Result<()> {
        let m = (width as usize * height as usize).max(1);
        if let Some((i, v)) = (0..len).map(|i| (i, value(i / m, i % m))).find(|(_, v)| !v.is_finite()) {
            let p = i % m;
            let w = width.max(1) as usize;
            return Err(DasrError::NonFinite {
                buffer: buffer.to_string(),
                channel: i / m,
                x: (p % w) as u32,
                y: (p / w) as u32,
                value: v,
            });
        }
        Ok(())
    }
}

/// Shorthand for results of this crate.
pub type Result<T, E = DasrError> = std::result::Result<T, E>;
