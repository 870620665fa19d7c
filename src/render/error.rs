//! Errors a render can fail with.

use std::path::PathBuf;

/// Why a render (or writing its output) failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Width or height is zero.
    #[error("image size {width}x{height} is empty")]
    EmptySize {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
    },
    /// The image is larger than the renderer accepts, or its buffers cannot be allocated.
    #[error("image size {width}x{height} is too large: {reason}")]
    TooLarge {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// What limit was hit.
        reason: String,
    },
    /// The Lipschitz bound is not a finite number above zero.
    #[error("Lipschitz bound {0} is invalid: it must be finite and greater than 0")]
    BadLipschitz(f64),
    /// The field's bounds box is not finite or has `lo > hi` on some axis.
    #[error("bounds box {lo:?} .. {hi:?} is invalid: corners must be finite with lo <= hi")]
    BadBounds {
        /// Low corner as given.
        lo: [f64; 3],
        /// High corner as given.
        hi: [f64; 3],
    },
    /// A scene setting (camera, light, colour) is not finite.
    #[error("invalid scene: {0}")]
    BadScene(String),
    /// A render option is out of range.
    #[error("invalid render option: {0}")]
    BadOption(String),
    /// Reading or writing a file failed.
    #[error("I/O error on {path}: {source}")]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Encoding a PNG failed.
    #[error("PNG encoding of {path} failed: {message}")]
    Encode {
        /// The file concerned.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
}
