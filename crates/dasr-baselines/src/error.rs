//! Errors of the baseline samplers; each names the buffer or parameter.

/// What can go wrong while computing a sampling map.
#[derive(Debug, thiserror::Error)]
pub enum BaselineError {
    /// An input buffer holds NaN or Inf.
    #[error("input buffer '{buffer}' has a non-finite value {value} at pixel ({x}, {y})")]
    NonFinite {
        /// The buffer's name (colour, albedo, normal, depth, colour squares).
        buffer: &'static str,
        /// The value.
        value: f32,
        /// Pixel column.
        x: u32,
        /// Pixel row.
        y: u32,
    },
    /// Sizes that do not fit together.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A budget that cannot be met (e.g. more than the cap allows).
    #[error("invalid budget: {0}")]
    Budget(String),
}

/// Shorthand for results of this crate.
pub type Result<T, E = BaselineError> = std::result::Result<T, E>;
