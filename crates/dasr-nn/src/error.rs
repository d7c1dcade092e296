//! The crate's error type: every variant names the tensor or file and what was expected.

use std::path::PathBuf;

/// Everything that can go wrong in `dasr-nn`.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A tensor had the wrong shape for the operation.
    #[error("tensor `{tensor}`: expected shape {expected}, got {got:?}")]
    Shape {
        /// Which tensor (argument name or parameter name).
        tensor: String,
        /// Human-readable description of the expected shape.
        expected: String,
        /// The shape that was supplied.
        got: Vec<usize>,
    },
    /// A value was out of its allowed range.
    #[error("`{what}`: {message}")]
    InvalidArgument {
        /// Which argument.
        what: String,
        /// What was wrong with it.
        message: String,
    },
    /// The sampling-map budget cannot be met under the per-pixel cap.
    #[error("sampling map: budget of {budget} samples exceeds the cap {cap} x {pixels} pixels")]
    BudgetExceedsCapacity {
        /// Requested total of additional samples.
        budget: u64,
        /// Per-pixel cap.
        cap: u32,
        /// Number of pixels.
        pixels: usize,
    },
    /// The caller-provided renderer returned an image of the wrong size.
    #[error("renderer returned {got} values for `{tensor}`, expected {expected}")]
    RendererOutput {
        /// Name of the image.
        tensor: String,
        /// Expected number of values.
        expected: usize,
        /// Returned number of values.
        got: usize,
    },
    /// A weights file could not be read or written.
    #[error("weights file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A weights file is not a valid safetensors file (for example truncated).
    #[error("weights file {path}: not a valid safetensors file: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A weights file does not match the network it is loaded into.
    #[error("weights file {path}: {message}")]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// What did not match (names the tensor or metadata key).
        message: String,
    },
    /// A weights file's content (tensor data or metadata) does not match the checksum in
    /// its metadata.
    #[error("weights file {path} is damaged or edited: checksum expected {expected}, found {found}")]
    Damaged {
        /// The file.
        path: PathBuf,
        /// The checksum stored in the file's metadata.
        expected: String,
        /// The checksum of the content as read.
        found: String,
    },
    /// A weights file holds a NaN or infinite value.
    #[error("weights file {path}: tensor `{tensor}` holds a non-finite value at index {index}")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// The tensor.
        tensor: String,
        /// Flat index of the first bad value.
        index: usize,
    },
    /// An error from the dfdx device.
    #[error("dfdx device error: {0}")]
    Device(String),
}

impl NnError {
    pub(crate) fn shape(tensor: &str, expected: impl Into<String>, got: &[usize]) -> Self {
        NnError::Shape { tensor: tensor.to_string(), expected: expected.into(), got: got.to_vec() }
    }
    pub(crate) fn invalid(what: &str, message: impl Into<String>) -> Self {
        NnError::InvalidArgument { what: what.to_string(), message: message.into() }
    }
}

impl From<dfdx::tensor::CpuError> for NnError {
    fn from(e: dfdx::tensor::CpuError) -> Self {
        NnError::Device(e.to_string())
    }
}

/// Result alias for this crate.
pub type Result<T, E = NnError> = std::result::Result<T, E>;
