//! Any node -> operator: liveness detail and message counters, published
//! about once a second and once more on shutdown. What each role reports
//! beyond the common counters is typed ([`NodeDetail`]), so that a reader
//! (the launcher's summary, a dashboard) matches fields, not strings.

use serde::{Deserialize, Serialize};

use crate::codec::{DecodeError, Message};
use crate::controller_to_operator::Counters;
use crate::keys::Role;

/// A node's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct NodeStatus {
    /// Who reports.
    pub role: Role,
    /// Its id within the role.
    pub id: String,
    /// Message counters.
    pub counters: Counters,
    /// What this role counts besides messages.
    pub detail: NodeDetail,
    /// Last problem seen, if any.
    pub problem: Option<String>,
    /// True in the last report before the node exits.
    pub final_report: bool,
}

/// Role-specific counters of a [`NodeStatus`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum NodeDetail {
    /// The simulated world.
    World(WorldDetail),
    /// A camera node.
    Camera(CameraDetail),
    /// The controller.
    Controller(ControllerDetail),
    /// A robot agent (one per robot, also in a base station).
    Agent(AgentDetail),
    /// An operator tool (recorder, launcher): nothing beyond the counters.
    Operator,
}

/// The world's counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct WorldDetail {
    /// Frames published.
    pub frames: u64,
    /// Lockstep frames whose answers did not all arrive in time.
    pub lockstep_timeouts: u64,
    /// Actuation whose payload names another robot than its key (refused).
    pub actuation_mismatched: u64,
}

/// A camera's counts (the detection figures are zero for the virtual camera).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CameraDetail {
    /// Frames detected.
    pub frames_detected: u64,
    /// Mean detection time, microseconds.
    pub detect_us_mean: u64,
    /// Mean render time, microseconds (rendered camera).
    pub render_us_mean: u64,
    /// Markers decoded.
    pub markers: u64,
    /// Markers with no role.
    pub unknown_markers: u64,
    /// Ids seen twice in one frame.
    pub duplicate_markers: u64,
    /// Times the live source was lost (capture).
    pub camera_lost: u64,
    /// World states refused because their image was larger than the
    /// rendered camera's cap.
    pub oversize_frames: u64,
}

/// The controller's counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ControllerDetail {
    /// Frames answered.
    pub frames: u64,
    /// Frames the control law could not use (every robot stopped).
    pub frame_errors: u64,
    /// Robots whose agent is offline now.
    pub offline_agents: u64,
    /// Stalls begun (step 1 without progress for `switching.stall_s`).
    pub stalls: u64,
    /// A stall is going on now.
    pub stalled: bool,
}

/// A robot agent's counts (the agent's own validation, see
/// `robot_agent::agent`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct AgentDetail {
    /// Commands accepted.
    pub accepted: u64,
    /// Refused: stale on arrival.
    pub stale: u64,
    /// Refused: sequence not above the last accepted one.
    pub out_of_order: u64,
    /// Refused: sequence more than `robot_agent::agent::MAX_SEQUENCE_JUMP`
    /// past the last accepted one.
    pub sequence_jumps: u64,
    /// Refused: non-finite numbers or non-positive validity.
    pub invalid: u64,
    /// Refused: for another robot.
    pub wrong_robot: u64,
    /// Stops because commands stopped coming or expired.
    pub watchdog_stops: u64,
    /// Refused: stamped too far ahead of the robot's clock (the
    /// controller's clock and the robot's disagree).
    pub ahead: u64,
    /// The last command's stamp minus the robot's UNIX clock at its
    /// arrival, microseconds (the clocks' offset less the latency); `None`
    /// before any command.
    pub clock_offset_us: Option<i64>,
    /// The operator's emergency stop (or, with `require_operator`, the
    /// loss of every operator console) holds the robot stopped until a
    /// resume.
    pub estopped: bool,
    /// The robot's own odometry, its latest message (a ROS 2 robot with
    /// `--odom-topic`): `None` before any, or without.
    pub odometry: Option<RobotOdometry>,
    /// Odometry messages that did not decode (counted and dropped).
    pub odometry_invalid: u64,
}

/// A robot's own report of its motion (`nav_msgs/msg/Odometry`): its pose
/// in its odometry frame (where it started, as its wheels count it; not the
/// camera's floor frame) and its measured body velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RobotOdometry {
    /// Position, metres, in the odometry frame.
    pub x_m: f64,
    /// Position, metres.
    pub y_m: f64,
    /// Heading about `z`, radians, from the orientation quaternion.
    pub yaw_rad: f64,
    /// Forward speed, m/s (`twist.linear.x`).
    pub linear_mps: f64,
    /// Turn rate, rad/s (`twist.angular.z`).
    pub angular_radps: f64,
    /// The message's own stamp, seconds since the UNIX epoch.
    pub stamp_s: f64,
    /// Messages received so far (decoded).
    pub messages: u64,
}

impl AgentDetail {
    /// Every refused command.
    pub fn rejections(&self) -> u64 {
        self.stale
            + self.ahead
            + self.out_of_order
            + self.sequence_jumps
            + self.invalid
            + self.wrong_robot
    }
}

impl Message for NodeStatus {
    const KIND: u8 = 7;
    const NAME: &'static str = "NodeStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        let fits = matches!(
            (self.role, &self.detail),
            (Role::World, NodeDetail::World(_))
                | (Role::Camera, NodeDetail::Camera(_))
                | (Role::Controller, NodeDetail::Controller(_))
                | (Role::Agent, NodeDetail::Agent(_))
                | (Role::Operator, NodeDetail::Operator)
        );
        if fits {
            Ok(())
        } else {
            Err(DecodeError::Invalid {
                message: Self::NAME,
                reason: format!("role {} with another role's detail", self.role),
            })
        }
    }
}
