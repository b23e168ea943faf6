//! Camera -> whoever watches (the recorder, the live view): the pixels of
//! a frame, compressed, at a rate the camera node limits. Nothing in the
//! control loop reads them; they are published with drop-on-congestion.

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};

/// How the pixels are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    /// JPEG (baseline).
    Jpeg,
    /// PNG.
    Png,
}

impl ImageFormat {
    /// The name Foxglove's `CompressedImage.format` takes.
    pub fn as_str(self) -> &'static str {
        match self {
            ImageFormat::Jpeg => "jpeg",
            ImageFormat::Png => "png",
        }
    }
}

/// One frame's pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CameraImage {
    /// Which camera.
    pub camera_id: String,
    /// The frame number of the image points measured in it.
    pub frame: u64,
    /// Capture time, as in those image points.
    pub capture_time_s: f64,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Compression.
    pub format: ImageFormat,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

impl Message for CameraImage {
    const KIND: u8 = 8;
    const NAME: &'static str = "CameraImage";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite("CameraImage", [self.capture_time_s])?;
        if self.width == 0 || self.height == 0 || self.data.is_empty() {
            return Err(DecodeError::Invalid {
                message: Self::NAME,
                reason: "an empty image".into(),
            });
        }
        Ok(())
    }
}
