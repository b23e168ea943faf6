//! The vocabulary every rendezvous node shares: identifiers, pixel points,
//! the observations one image yields (robots and floor landmarks), ground
//! truth of a simulated world, and velocity commands.
//!
//! This crate is the only place that defines types crossing a process or file
//! boundary. It knows nothing about Zenoh, geometry or control.

pub mod observation;
pub mod world;

pub use observation::{
    ImageObservations, ImageSize, LandmarkId, LandmarkObservation, ObservationError, PixelPoint,
    RobotId, RobotObservation,
};
pub use world::{CameraPose, Intrinsics, RobotPose, VelocityCommand, WheelSpeeds};
