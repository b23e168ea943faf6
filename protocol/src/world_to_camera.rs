//! World -> camera (and anyone watching): the simulated world's ground truth
//! each tick: robot poses and velocities, the camera's pose and intrinsics
//! (each camera's, in a scenario with several), the landmarks' floor
//! positions.

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::{ImageSize, LandmarkId, RobotId};

/// A robot's pose on the floor: position in metres and heading in the
/// paper's convention (radians from the floor's `+y` axis, counter-clockwise
/// seen from above; the robot moves along `(-sin, cos)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RobotPose {
    /// Robot id.
    pub id: RobotId,
    /// Floor `x`, metres.
    pub x_m: f64,
    /// Floor `y`, metres.
    pub y_m: f64,
    /// Heading, radians, from `+y`, counter-clockwise.
    pub heading_rad: f64,
}

/// A camera's pose in the world (`Z` up, floor at `Z = 0`). Camera axes:
/// `x` right in the image, `y` down, `z` along the optical axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CameraPose {
    /// Optical centre, world metres.
    pub position_m: [f64; 3],
    /// Rotation taking world directions to camera directions, rows first.
    pub world_to_camera: [[f64; 3]; 3],
}

/// A pinhole camera's intrinsics with optional radial distortion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Intrinsics {
    /// Focal length in pixels (focal length / pixel pitch).
    pub focal_px: f64,
    /// Principal point `[u, v]`, pixels.
    pub principal_point: [f64; 2],
    /// Image size.
    pub image_size: ImageSize,
    /// First radial distortion coefficient `k1` on normalized coordinates
    /// (`x_d = x (1 + k1 r^2)`); 0 for none.
    pub radial_k1: f64,
}

/// A robot's true state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RobotState {
    /// Its pose.
    pub pose: RobotPose,
    /// Actual linear speed, m/s.
    pub linear_mps: f64,
    /// Actual angular speed, rad/s.
    pub angular_radps: f64,
}

/// The world's ground truth at one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct WorldState {
    /// Tick number: one per camera frame.
    pub tick: u64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// Every robot.
    pub robots: Vec<RobotState>,
    /// The camera's pose.
    pub camera: CameraPose,
    /// The camera's intrinsics.
    pub intrinsics: Intrinsics,
    /// Floor landmarks `(id, [x, y])`, metres.
    pub landmarks: Vec<(LandmarkId, [f64; 2])>,
    /// True when the world waits for every agent's answer before stepping.
    pub lockstep: bool,
    /// A scenario with several cameras (`[[cameras]]`): every camera, by
    /// id, the first one also in `camera` and `intrinsics`. Empty for one
    /// camera. A camera node takes its own ([`WorldState::seen_by`]).
    pub views: Vec<CameraView>,
}

/// One camera of several: its id (`camera/<id>/points`), pose and
/// intrinsics at the tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CameraView {
    /// The camera's id.
    pub id: String,
    /// Its pose.
    pub camera: CameraPose,
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
}

/// A camera node's id is none of the world's cameras.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("camera {id} is none of the world's cameras ({known}); start it with one of their ids")]
pub struct UnknownCamera {
    /// The node's id.
    pub id: String,
    /// The world's, comma-separated.
    pub known: String,
}

impl WorldState {
    /// The state as camera `id` sees it: with several cameras, its own
    /// pose and intrinsics in `camera` and `intrinsics` (and `views` kept);
    /// with one, the state unchanged whatever the id.
    pub fn seen_by(&self, id: &str) -> Result<std::borrow::Cow<'_, WorldState>, UnknownCamera> {
        if self.views.is_empty() {
            return Ok(std::borrow::Cow::Borrowed(self));
        }
        let view = self
            .views
            .iter()
            .find(|v| v.id == id)
            .ok_or_else(|| UnknownCamera {
                id: id.to_string(),
                known: self
                    .views
                    .iter()
                    .map(|v| v.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        let mut own = self.clone();
        own.camera = view.camera;
        own.intrinsics = view.intrinsics;
        Ok(std::borrow::Cow::Owned(own))
    }
}

impl Message for WorldState {
    const KIND: u8 = 4;
    const NAME: &'static str = "WorldState";
    fn validate(&self) -> Result<(), DecodeError> {
        let robots = self.robots.iter().flat_map(|r| {
            [
                r.pose.x_m,
                r.pose.y_m,
                r.pose.heading_rad,
                r.linear_mps,
                r.angular_radps,
            ]
        });
        let cam = self
            .camera
            .position_m
            .into_iter()
            .chain(self.camera.world_to_camera.into_iter().flatten());
        let intr = [
            self.intrinsics.focal_px,
            self.intrinsics.principal_point[0],
            self.intrinsics.principal_point[1],
            self.intrinsics.radial_k1,
        ];
        let lms = self.landmarks.iter().flat_map(|(_, p)| *p);
        let views = self.views.iter().flat_map(|v| {
            v.camera
                .position_m
                .into_iter()
                .chain(v.camera.world_to_camera.into_iter().flatten())
                .chain([
                    v.intrinsics.focal_px,
                    v.intrinsics.principal_point[0],
                    v.intrinsics.principal_point[1],
                    v.intrinsics.radial_k1,
                ])
        });
        all_finite(
            "WorldState",
            robots
                .chain(cam)
                .chain(intr)
                .chain(lms)
                .chain(views)
                .chain([self.time_s]),
        )
    }
}
