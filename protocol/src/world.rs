//! Ground truth of a simulated world and camera: robot poses, the camera's
//! pose and intrinsics, and the velocity command and wheel actuation that
//! flow to robots.

use serde::{Deserialize, Serialize};

use crate::observation::{ImageSize, RobotId};

/// A robot's pose on the floor: position in metres and heading in the
/// paper's convention (radians from the floor's `+y` axis, counter-clockwise
/// seen from above; the robot moves along `(-sin, cos)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
pub struct CameraPose {
    /// Optical centre, world metres.
    pub position_m: [f64; 3],
    /// Rotation taking world directions to camera directions, rows first.
    pub world_to_camera: [[f64; 3]; 3],
}

/// A pinhole camera's intrinsics with optional radial distortion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

/// A velocity command for one robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// The robot it is for.
    pub robot_id: RobotId,
    /// Increases by one per command sent to this robot.
    pub sequence: u64,
    /// Sequence number of the camera frame it answers.
    pub frame: u64,
    /// When it was issued, seconds on the system's clock.
    pub stamp_s: f64,
    /// How long after `stamp_s` it may be applied, seconds.
    pub valid_for_s: f64,
    /// Linear speed, m/s (rectified units/s without a metric layout).
    pub linear_mps: f64,
    /// Angular speed, rad/s, counter-clockwise seen from above.
    pub angular_radps: f64,
}

/// Wheel speeds of a differential-drive robot (simulation actuation).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Left wheel, rad/s, positive forwards.
    pub left_radps: f64,
    /// Right wheel, rad/s, positive forwards.
    pub right_radps: f64,
}

impl WheelSpeeds {
    /// Both wheels still.
    pub const STOP: Self = Self {
        left_radps: 0.0,
        right_radps: 0.0,
    };
}
