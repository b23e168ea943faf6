//! Operator -> controller: the target, a reference image's observations and
//! the landmark layout. Served by the controller's queryable on `<ns>/target`
//! and replaced at run time by a put there.

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::{ImageObservations, LandmarkId};

/// Four floor landmarks at the corners of a rectangle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct LandmarkLayout {
    /// Ids at the corners, counter-clockwise seen from above.
    pub ids: [LandmarkId; 4],
    /// `[|c0 c1|, |c1 c2|]` in metres, if known.
    pub size_m: Option<[f64; 2]>,
    /// `|c0 c1| / |c1 c2|`, used when the size is unknown.
    pub aspect_ratio: f64,
}

/// The desired formation, defined by an image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct TargetImage {
    /// The reference image's observations (robots with front points, landmarks).
    pub observations: ImageObservations,
    /// The landmark layout, if it differs from the controller's configuration.
    pub layout: Option<LandmarkLayout>,
}

impl Message for TargetImage {
    const KIND: u8 = 5;
    const NAME: &'static str = "TargetImage";
    fn validate(&self) -> Result<(), DecodeError> {
        self.observations
            .validate()
            .map_err(|e| DecodeError::Invalid {
                message: Self::NAME,
                reason: e.to_string(),
            })?;
        if let Some(l) = &self.layout {
            all_finite(
                Self::NAME,
                l.size_m.into_iter().flatten().chain([l.aspect_ratio]),
            )?;
        }
        Ok(())
    }
}
