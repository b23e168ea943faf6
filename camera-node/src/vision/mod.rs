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

/// Reads a camera configuration file (TOML), or the defaults without one;
/// errors name the file and the field.
pub fn load_config(path: Option<&std::path::Path>) -> anyhow::Result<crate::markers::MarkerConfig> {
    use anyhow::Context;
    match path {
        None => Ok(crate::markers::MarkerConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("read camera configuration {}", p.display()))?;
            crate::markers::MarkerConfig::from_toml(&text)
                .with_context(|| format!("camera configuration {}", p.display()))
        }
    }
}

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

/// A frame as JPEG bytes at `quality` (1-100), with its width and height.
pub fn encode_jpeg(frame: &Frame, quality: i32) -> Result<crate::jpeg::Jpeg, VisionError> {
    use opencv::core::{MatTraitConst, Vector, VectorToVec};
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, quality]);
    if !opencv::imgcodecs::imencode(".jpg", frame, &mut buf, &params)? {
        return Err(VisionError::OpenCv(opencv::Error::new(
            opencv::core::StsError,
            "JPEG encoding refused the frame",
        )));
    }
    Ok(crate::jpeg::Jpeg {
        width: frame.cols() as u32,
        height: frame.rows() as u32,
        data: buf.to_vec(),
    })
}
