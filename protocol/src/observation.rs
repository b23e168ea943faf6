//! Observations of one image: robot marker centres (with an optional front
//! point giving the heading) and floor landmarks, all in pixel coordinates.
//!
//! The JSON form of [`ImageObservations`] is the observation-file format of
//! `controller-node solve` and the target-file format:
//!
//! ```json
//! {"image_size":[1280,960],
//!  "robots":[{"id":1,"pixel":[640.0,480.0],"front":[650.0,470.0]}],
//!  "landmarks":[{"id":100,"pixel":[100.0,100.0]}]}
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Identifier of a robot, as printed on its marker (after the marker-to-robot map).
pub type RobotId = u32;
/// Identifier of a floor landmark marker.
pub type LandmarkId = u32;

/// A point in image pixel coordinates: `u` to the right, `v` downwards, origin
/// at the top-left corner of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(from = "[f64; 2]", into = "[f64; 2]")]
#[cfg_attr(feature = "schema", schemars(with = "[f64; 2]"))]
pub struct PixelPoint {
    /// Column coordinate, pixels, to the right.
    pub u: f64,
    /// Row coordinate, pixels, downwards.
    pub v: f64,
}

impl PixelPoint {
    /// A pixel point from its column and row coordinates.
    pub const fn new(u: f64, v: f64) -> Self {
        Self { u, v }
    }

    /// True when both coordinates are finite numbers.
    pub fn is_finite(&self) -> bool {
        self.u.is_finite() && self.v.is_finite()
    }
}

impl From<[f64; 2]> for PixelPoint {
    fn from([u, v]: [f64; 2]) -> Self {
        Self { u, v }
    }
}

impl From<PixelPoint> for [f64; 2] {
    fn from(p: PixelPoint) -> Self {
        [p.u, p.v]
    }
}

/// Image size in pixels, `[width, height]` in JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(from = "[u32; 2]", into = "[u32; 2]")]
#[cfg_attr(feature = "schema", schemars(with = "[u32; 2]"))]
pub struct ImageSize {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl ImageSize {
    /// An image size from width and height in pixels.
    pub const fn new(width: u32, height: u32) -> Self {
        Self { width, height }
    }

    /// The image centre in pixel coordinates.
    pub fn centre(&self) -> PixelPoint {
        PixelPoint::new(f64::from(self.width) / 2.0, f64::from(self.height) / 2.0)
    }

    /// True when `p` lies inside the image (edges included).
    pub fn contains(&self, p: PixelPoint) -> bool {
        p.u >= 0.0 && p.v >= 0.0 && p.u <= f64::from(self.width) && p.v <= f64::from(self.height)
    }
}

impl From<[u32; 2]> for ImageSize {
    fn from([width, height]: [u32; 2]) -> Self {
        Self { width, height }
    }
}

impl From<ImageSize> for [u32; 2] {
    fn from(s: ImageSize) -> Self {
        [s.width, s.height]
    }
}

/// One robot seen in one image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct RobotObservation {
    /// The robot's id.
    pub id: RobotId,
    /// The marker centre, pixels.
    pub pixel: PixelPoint,
    /// A point ahead of the centre along the robot's heading, pixels, if seen.
    /// (Always written, as `null` when absent: the binary wire format has no
    /// optional fields.)
    #[serde(default)]
    pub front: Option<PixelPoint>,
}

/// One floor landmark seen in one image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct LandmarkObservation {
    /// The landmark's id.
    pub id: LandmarkId,
    /// The landmark's centre, pixels.
    pub pixel: PixelPoint,
}

/// Everything one image shows: the unit the camera publishes and the
/// controller consumes, and the content of an observation or target file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ImageObservations {
    /// Size of the image the points were measured in.
    pub image_size: ImageSize,
    /// Robots seen, in any order, each id at most once.
    pub robots: Vec<RobotObservation>,
    /// Landmarks seen, in any order, each id at most once.
    #[serde(default)]
    pub landmarks: Vec<LandmarkObservation>,
}

/// Why a set of observations is not usable as it stands.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ObservationError {
    /// A coordinate is NaN or infinite.
    #[error("{what} has a non-finite coordinate")]
    NonFinite {
        /// Which point, e.g. `robot 3 pixel`.
        what: String,
    },
    /// The same robot id appears twice.
    #[error("robot id {0} appears more than once")]
    DuplicateRobot(RobotId),
    /// The same landmark id appears twice.
    #[error("landmark id {0} appears more than once")]
    DuplicateLandmark(LandmarkId),
    /// The image has zero width or height.
    #[error("image size {width}x{height} is empty")]
    EmptyImage {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
}

/// The smallest id that occurs more than once, if any.
fn first_duplicate(ids: impl Iterator<Item = u32>) -> Option<u32> {
    let mut ids: Vec<u32> = ids.collect();
    ids.sort_unstable();
    ids.windows(2).find(|w| w[0] == w[1]).map(|w| w[0])
}

impl ImageObservations {
    /// Checks what the geometry relies on: a non-empty image, finite
    /// coordinates and unique ids. Positions outside the image are allowed
    /// (a detector may report sub-pixel positions at the border).
    pub fn validate(&self) -> Result<(), ObservationError> {
        if self.image_size.width == 0 || self.image_size.height == 0 {
            return Err(ObservationError::EmptyImage {
                width: self.image_size.width,
                height: self.image_size.height,
            });
        }
        for r in &self.robots {
            if !r.pixel.is_finite() {
                return Err(ObservationError::NonFinite {
                    what: format!("robot {} pixel", r.id),
                });
            }
            if let Some(f) = r.front {
                if !f.is_finite() {
                    return Err(ObservationError::NonFinite {
                        what: format!("robot {} front", r.id),
                    });
                }
            }
        }
        for l in &self.landmarks {
            if !l.pixel.is_finite() {
                return Err(ObservationError::NonFinite {
                    what: format!("landmark {} pixel", l.id),
                });
            }
        }
        // Unique ids: sorted, a duplicate is a neighbour (O(N log N)).
        if let Some(id) = first_duplicate(self.robots.iter().map(|r| r.id)) {
            return Err(ObservationError::DuplicateRobot(id));
        }
        if let Some(id) = first_duplicate(self.landmarks.iter().map(|l| l.id)) {
            return Err(ObservationError::DuplicateLandmark(id));
        }
        Ok(())
    }

    /// The robot with id `id`, if seen.
    pub fn robot(&self, id: RobotId) -> Option<&RobotObservation> {
        self.robots.iter().find(|r| r.id == id)
    }

    /// The landmark with id `id`, if seen.
    pub fn landmark(&self, id: LandmarkId) -> Option<&LandmarkObservation> {
        self.landmarks.iter().find(|l| l.id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_matches_documented_format() {
        let text = r#"{"image_size":[1280,960],"robots":[{"id":1,"pixel":[640.0,480.0],"front":[650.0,470.0]},{"id":2,"pixel":[1.5,2.5]}],"landmarks":[{"id":100,"pixel":[100.0,100.0]}]}"#;
        let obs: ImageObservations = serde_json::from_str(text).expect("documented format parses");
        let text = text.replace(
            r#""pixel":[1.5,2.5]}"#,
            r#""pixel":[1.5,2.5],"front":null}"#,
        );
        assert_eq!(obs.image_size, ImageSize::new(1280, 960));
        assert_eq!(obs.robots[0].front, Some(PixelPoint::new(650.0, 470.0)));
        assert_eq!(obs.robots[1].front, None);
        assert_eq!(obs.landmarks[0].pixel, PixelPoint::new(100.0, 100.0));
        assert_eq!(serde_json::to_string(&obs).expect("serialises"), text);
    }

    #[test]
    fn validate_names_the_problem() {
        let mut obs = ImageObservations {
            image_size: ImageSize::new(10, 10),
            robots: vec![
                RobotObservation {
                    id: 1,
                    pixel: PixelPoint::new(1.0, 1.0),
                    front: None,
                },
                RobotObservation {
                    id: 1,
                    pixel: PixelPoint::new(2.0, 1.0),
                    front: None,
                },
            ],
            landmarks: vec![],
        };
        assert_eq!(obs.validate(), Err(ObservationError::DuplicateRobot(1)));
        obs.robots[1].id = 2;
        obs.robots[1].front = Some(PixelPoint::new(f64::NAN, 0.0));
        assert_eq!(
            obs.validate(),
            Err(ObservationError::NonFinite {
                what: "robot 2 front".into()
            })
        );
        obs.robots[1].front = None;
        assert_eq!(obs.validate(), Ok(()));
        obs.image_size = ImageSize::new(0, 10);
        assert!(matches!(
            obs.validate(),
            Err(ObservationError::EmptyImage { .. })
        ));
    }

    /// Many robots validate, and a duplicate among them is still found, in
    /// any position (the check sorts the ids: O(N log N), not a pairwise
    /// scan; `benches/validate.rs` measures it).
    #[test]
    fn duplicates_are_found_among_many() {
        let robot = |id: u32| RobotObservation {
            id,
            pixel: PixelPoint::new(f64::from(id), 1.0),
            front: None,
        };
        let mut obs = ImageObservations {
            image_size: ImageSize::new(10, 10),
            robots: (0..50_000).rev().map(robot).collect(),
            landmarks: (0..4)
                .map(|id| LandmarkObservation {
                    id,
                    pixel: PixelPoint::new(0.0, 0.0),
                })
                .collect(),
        };
        assert_eq!(obs.validate(), Ok(()));
        obs.robots.push(robot(12_345));
        assert_eq!(
            obs.validate(),
            Err(ObservationError::DuplicateRobot(12_345))
        );
        obs.robots.pop();
        obs.landmarks[3].id = 1;
        assert_eq!(obs.validate(), Err(ObservationError::DuplicateLandmark(1)));
    }

    #[test]
    fn unknown_fields_are_rejected() {
        let text = r#"{"image_size":[1,1],"robots":[{"id":1,"pixel":[0,0],"colour":"red"}]}"#;
        let err = serde_json::from_str::<ImageObservations>(text).expect_err("unknown field");
        assert!(err.to_string().contains("colour"), "{err}");
    }
}
