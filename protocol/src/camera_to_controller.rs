//! Camera -> controller: the image points of one frame.

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::ImageObservations;

/// One frame's observations from one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ImagePoints {
    /// Which camera.
    pub camera_id: String,
    /// Frame sequence number, increasing.
    pub frame: u64,
    /// Capture time, seconds on the system's clock (UNIX time for real
    /// cameras and real-time simulation; simulated time in lockstep).
    pub capture_time_s: f64,
    /// Image size, robots (centre and front point) and landmarks.
    pub observations: ImageObservations,
}

impl Message for ImagePoints {
    const KIND: u8 = 1;
    const NAME: &'static str = "ImagePoints";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite("ImagePoints", [self.capture_time_s])?;
        self.observations
            .validate()
            .map_err(|e| DecodeError::Invalid {
                message: Self::NAME,
                reason: e.to_string(),
            })
    }
}
