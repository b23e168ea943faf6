//! The vocabulary every rendezvous node shares, and the wire between them.
//!
//! Files are named for who talks to whom, so the list shows the topology:
//! `camera_to_controller` (image points), `controller_to_agent` (velocity
//! commands, and a camera's control unit's motion vectors), `agent_to_world` (actuation, simulation only),
//! `agent_to_ros2` (a ROS 2 robot's Twist on its own Zenoh key),
//! `world_to_camera` (ground truth), `operator_to_controller` (the target),
//! `operator_to_agent` (the latched emergency stop),
//! `controller_to_operator` (status), `node_status` (every node's counters).
//! [`camera_model`] projects through a camera's pose and back; [`clock`]
//! is a run's clock, lockstep or real time; [`config_error`] the one shape
//! of a configuration problem; [`step`] the one shape of a node's pure
//! step (an input and the time in, its outputs back).
//! [`observation`] holds the observation types also used in files. [`codec`]
//! is the one encoder and decoder, [`keys`] the one key builder. With the
//! `node` feature, [`transport`] opens Zenoh sessions with the shared flags
//! and QoS, and [`shell`] is the scaffolding every node's loop shares;
//! without it this crate knows nothing about Zenoh.

pub mod agent_to_ros2;
pub mod agent_to_world;
pub mod camera_model;
pub mod camera_to_controller;
pub mod camera_to_operator;
pub mod clock;
pub mod codec;
pub mod config_error;
pub mod controller_to_agent;
pub mod controller_to_operator;
pub mod keys;
pub mod node_status;
pub mod observation;
pub mod operator_to_agent;
pub mod operator_to_controller;
#[cfg(feature = "node")]
pub mod shell;
pub mod step;
#[cfg(feature = "node")]
pub mod transport;
pub mod world_to_camera;

pub use agent_to_world::{Actuation, WheelSpeeds};
pub use camera_to_controller::ImagePoints;
pub use camera_to_operator::{CameraImage, ImageFormat};
pub use clock::Clock;
pub use codec::{decode, encode, DecodeError, Message, PROTOCOL_VERSION};
pub use config_error::ConfigError;
pub use controller_to_agent::{
    law, law_inverse, MotionGains, Neighbour, ScaleRef, UnitMotion, UnitStatus, VelocityCommand,
    MAX_NEIGHBOURS, MAX_SCALE_REFS,
};
pub use controller_to_operator::{
    CommandState, ControllerStatus, Counters, MotionPhase, MotionStatus, PositioningStatus,
    RobotStatus,
};
pub use keys::{Keys, Role};
pub use node_status::{
    AgentDetail, CameraDetail, ControllerDetail, NodeDetail, NodeStatus, RobotOdometry, WorldDetail,
};
pub use observation::{
    ImageObservations, ImageSize, LandmarkId, LandmarkObservation, ObservationError, PixelPoint,
    RobotId, RobotObservation,
};
pub use operator_to_agent::EmergencyStop;
pub use operator_to_controller::{LandmarkLayout, TargetImage};
pub use step::{Now, Outputs, Step};
pub use world_to_camera::{
    CameraPose, CameraView, Intrinsics, RobotPose, RobotState, UnknownCamera, WorldState,
};
