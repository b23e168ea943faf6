//! The real camera path, built on OpenCV (cargo feature `opencv`): frame
//! sources ([`capture`]), ArUco detection ([`detect`]), synthetic frames of
//! the simulated world ([`render`]) and printable marker sheets
//! ([`sheets`]). OpenCV types do not leave these modules except as the
//! opaque [`Frame`].

pub mod capture;
pub mod detect;
pub mod render;
pub mod sheets;

use thiserror::Error;

/// An image as OpenCV holds it (grey or BGR, 8 bits).
pub type Frame = opencv::core::Mat;

/// A vision failure, with what to do about it where we know.
#[derive(Debug, Error)]
pub enum VisionError {
    /// OpenCV itself failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// An image or video file could not be used.
    #[error("{path}: {problem}")]
    File {
        /// The file.
        path: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A frame source could not be opened or stopped delivering.
    #[error("camera {source_name}: {problem}")]
    Source {
        /// The source as given.
        source_name: String,
        /// What happened.
        problem: String,
    },
    /// A frame with no pixels.
    #[error("empty frame")]
    EmptyFrame,
    /// A frame of a format the detector does not take.
    #[error("unsupported frame format: {0}")]
    Format(String),
    /// Rendering was asked for something it does not model.
    #[error("render: {0}")]
    Render(String),
}
