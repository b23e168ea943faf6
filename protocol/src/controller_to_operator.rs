//! Controller -> operator: what the control law did with the last frame.

use serde::{Deserialize, Serialize};

use crate::codec::{DecodeError, Message};
use crate::observation::RobotId;

/// Why a robot got the command it got (on the wire: the discriminant,
/// 0..=10 in this order).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "kebab-case")]
pub enum CommandState {
    /// Driven by the control law.
    Active,
    /// Not seen in this frame: stopped.
    Missing,
    /// Seen without a front point in step 2: stopped.
    NoHeading,
    /// Its image point does not map onto the floor: stopped.
    OffFloor,
    /// The frame was unusable: stopped.
    Halted,
    /// Its agent is offline: left out of the formation, stopped.
    Offline,
    /// Driven, but the safety filter has held it back for several frames
    /// (a deadlock, e.g. two robots facing each other): its velocity is
    /// turned by a fixed bias until it gets past.
    Deadlock,
    /// Not seen for less than the controller's `hold_s`: its place is
    /// predicted from its commands and it keeps its last command.
    Predicted,
    /// Seen outside the geofence (the controller's `[geofence]`): stopped
    /// until it is seen inside again.
    OutOfArena,
    /// The operator's emergency stop is latched: stopped until a resume.
    EStopped,
    /// The formation's leader (the controller's `[leader]`): a person or
    /// another program drives it; the controller never commands it.
    Leader,
}

/// One robot's line of the status.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RobotStatus {
    /// Robot id.
    pub id: RobotId,
    /// What the law did with it.
    pub status: CommandState,
    /// Commanded linear speed.
    pub linear_mps: f64,
    /// Commanded angular speed.
    pub angular_radps: f64,
    /// `rho_m`, if computed.
    pub rho: Option<f64>,
    /// `alpha_m`, if computed.
    pub alpha: Option<f64>,
    /// Its desired point in the image, pixels, if computed.
    pub desired_px: Option<[f64; 2]>,
    /// Its desired point on the controller's floor frame (the rectified
    /// frame: metres when the landmarks' size is known), if computed.
    pub desired_floor: Option<[f64; 2]>,
    /// Where the controller has it on that frame (the filtered estimate
    /// when filtering), when seen in this image.
    pub floor: Option<[f64; 2]>,
    /// Its heading on that frame, radians, when seen with a heading.
    pub heading_rad: Option<f64>,
    /// The safety filter holds it back (its speed under a fifth of what
    /// the law asks), for this robot: the one nearest in its barrier.
    pub held_by: Option<RobotId>,
}

/// Where a travelling formation is (the controller's `[motion]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "kebab-case")]
pub enum MotionPhase {
    /// Before the motion's start: forming at the path's start.
    Forming,
    /// Following the path.
    Moving,
    /// At the path's end: forming and aligning there.
    Done,
}

/// A travelling formation's reference in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct MotionStatus {
    /// The phase.
    pub phase: MotionPhase,
    /// Seconds since the motion's start (negative before it).
    pub path_time_s: f64,
    /// The formation's reference centre on the landmark frame (`c0` at the
    /// origin, `x` toward `c1`), metres.
    pub centre_m: [f64; 2],
    /// Its turn since the start, radians, counter-clockwise.
    pub rotation_rad: f64,
}

/// Robots driven to their start poses before a trial (the controller's
/// `[start]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct PositioningStatus {
    /// Every robot with a start pose is within both tolerances (latched:
    /// from then on each is held still).
    pub done: bool,
    /// How many robots are not yet within both tolerances.
    pub remaining: u32,
    /// The largest distance of a robot seen from its start pose, metres.
    pub worst_distance_m: f64,
    /// The largest heading error of a robot seen, degrees.
    pub worst_heading_deg: f64,
}

/// Message counters of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Counters {
    /// Messages received.
    pub received: u64,
    /// Messages that did not decode (dropped).
    pub invalid: u64,
    /// Messages dropped for another reason (stale, out of order, not ours).
    pub dropped: u64,
    /// Messages sent.
    pub sent: u64,
}

/// The controller's status after one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ControllerStatus {
    /// The frame it answers.
    pub frame: u64,
    /// That frame's capture time.
    pub capture_time_s: f64,
    /// 1 or 2; 0 when the frame was unusable and every robot was stopped.
    pub step: u8,
    /// Robots' homography `(h11, h12, h13, h23)`.
    pub homography: Option<[f64; 4]>,
    /// Target homography `H^d`.
    pub target_homography: Option<[f64; 4]>,
    /// `s`.
    pub scale: Option<f64>,
    /// `theta`, radians.
    pub rotation: Option<f64>,
    /// Formation error, percent of the target's RMS radius.
    pub formation_error_percent: Option<f64>,
    /// The paper's inter-robot distance error, percent.
    pub distance_error_percent: Option<f64>,
    /// Per robot.
    pub robots: Vec<RobotStatus>,
    /// Target robots not seen.
    pub missing: Vec<RobotId>,
    /// Seen robots not in the target.
    pub unknown: Vec<RobotId>,
    /// Robots whose agent is not alive (excluded from the formation).
    pub offline: Vec<RobotId>,
    /// Why the frame was unusable, if it was.
    pub error: Option<String>,
    /// Step 1 has stalled: the formation error has not fallen by 10 % for
    /// this long, seconds (at least the controller's `switching.stall_s`);
    /// the robots held back say by whom in `robots[].held_by`.
    pub stalled_s: Option<f64>,
    /// The operator's emergency stop is latched: every robot is commanded
    /// to stop (and every agent holds its robot stopped) until a resume.
    pub estopped: bool,
    /// A travelling formation's phase and reference (None: it only forms).
    pub motion: Option<MotionStatus>,
    /// Driving the robots to their start poses (None: a trial).
    pub positioning: Option<PositioningStatus>,
    /// Message counters.
    pub counters: Counters,
}

impl Message for ControllerStatus {
    const KIND: u8 = 6;
    const NAME: &'static str = "ControllerStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}
