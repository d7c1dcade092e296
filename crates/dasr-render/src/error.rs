//! The one error type of the renderer. Every variant names the file (or scene
//! element) and what was wrong with it, so a user can fix the input.

use std::path::PathBuf;

/// Everything that can go wrong while loading, preparing or rendering a scene.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An OBJ or MTL file is malformed (tobj's message and the file).
    #[error("{path}: malformed OBJ/MTL: {message}")]
    Obj {
        /// The OBJ (or MTL) file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// A scene description file is malformed.
    #[error("{path}: malformed scene file: {message}")]
    SceneFile {
        /// The scene file.
        path: PathBuf,
        /// What was wrong (with the line and column where known).
        message: String,
    },
    /// A texture referenced by a material is missing or unreadable.
    #[error("{path}: texture could not be loaded: {message}")]
    Texture {
        /// The texture file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// Geometry that cannot be rendered (NaN/Inf vertices, out-of-range indices, ...).
    #[error("mesh '{mesh}': {message}")]
    InvalidMesh {
        /// The mesh's name.
        mesh: String,
        /// What was wrong.
        message: String,
    },
    /// A scene that is structurally invalid (bad references, bad parameters).
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// Render settings or a sample-count map that do not fit the image.
    #[error("invalid render request: {0}")]
    InvalidRequest(String),
    /// An image file (EXR/PNG) is malformed or has unexpected channels.
    #[error("{path}: {message}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = RenderError> = std::result::Result<T, E>;

impl RenderError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        RenderError::Io { path: path.into(), source }
    }
}
