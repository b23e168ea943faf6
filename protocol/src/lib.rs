//! The vocabulary every rendezvous node shares: identifiers, pixel points and
//! the observations one image yields (robots and floor landmarks).
//!
//! This crate is the only place that defines types crossing a process or file
//! boundary. It knows nothing about Zenoh, geometry or control.

pub mod observation;

pub use observation::{
    ImageObservations, ImageSize, LandmarkId, LandmarkObservation, ObservationError, PixelPoint,
    RobotId, RobotObservation,
};
