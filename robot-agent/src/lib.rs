//! The robot agent: the thin, safe layer between velocity commands and one
//! robot. Pure state machine ([`agent`]), the node's pure step ([`step`]:
//! commands and ticks in, wheel speeds out) and, with the `node` feature,
//! its Zenoh shell ([`node`]); drivers behind a trait ([`driver`]); the
//! differential-drive model is in [`drive`]; a serial robot's port and its
//! stop guard, a process that stops the robot if the agent dies, are
//! `serial_link` and `guard` (feature `node`); a serial robot's firmware
//! emulated at its wire format is [`firmware`] (`firmware_node`, `robot-agent
//! fake-firmware`, behind a pseudo-terminal); the simulated robots' wheels
//! from ROS 2 robots' odometry, for the ROS 2 demo, are `ros2_fake_node`
//! (`robot-agent fake-ros2-wheels`); the sum of several cameras' control
//! units' motion vectors and the law that drives by it is [`combine`],
//! and the safety filter on the command that sum makes is [`avoid`].
//!
//! The agent rejects non-finite, stale and out-of-order commands, clamps to
//! the robot's limits keeping the path's curvature, and stops the robot when
//! no valid command arrived within the watchdog timeout. Time is always
//! passed in, never read.

pub mod agent;
pub mod avoid;
#[cfg(feature = "node")]
pub mod cli;
pub mod combine;
pub mod drive;
pub mod driver;
pub mod firmware;
#[cfg(feature = "node")]
pub mod firmware_node;
#[cfg(feature = "node")]
pub mod guard;
#[cfg(feature = "node")]
pub mod node;
#[cfg(feature = "node")]
pub mod ros2_fake_node;
pub mod serial;
#[cfg(feature = "node")]
pub mod serial_link;
pub mod step;
pub mod teleop;

pub use agent::{
    Agent, AgentConfig, AgentCounters, Clocks, ConfigError, Rejection, MAX_WATCHDOG_S,
};
pub use drive::DiffDrive;
pub use driver::{DriverError, RobotDriver, SimDriver};
pub use step::{AgentInput, AgentNode, Clock, LinkChange};
