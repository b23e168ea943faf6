//! The controller: the paper's homography-based formation control as a pure
//! library (no I/O, no clock reads), plus the offline `solve` command's file
//! handling.
//!
//! Pipeline per image: [`rectify`] the pixel points onto the floor frame,
//! fit the robots' homography ([`formation`]), derive the target homography
//! and each robot's desired point, and apply the two-step control law
//! ([`control`]: estimate with [`filter`], law, [`safety`], commands), with
//! the robots' [`kinematics`] below both.
//!
//! Several cameras with partial views, each a control unit: [`multicam`]
//! (the unit's vectors and the camera graph's conditions) and [`unit`]
//! (one camera's unit as a pure step: its frame in, its vectors out).
//!
//! The node is a pure step ([`step`]: a frame in, commands and status out)
//! and, with the `node` feature, a thin Zenoh shell ([`node`]; a camera's
//! control unit's, `unit_node`).

#[cfg(feature = "node")]
pub mod cli;
pub mod config;
pub mod control;
pub mod error;
pub mod filter;
pub mod formation;
pub mod geometry;
pub mod kinematics;
pub mod leader;
pub mod motion;
pub mod multicam;
#[cfg(feature = "node")]
pub mod node;
pub mod order;
pub mod rectify;
/// The safety filter (the `safety` crate, shared with the agents).
pub use ::safety;
pub mod solve;
pub mod spread;
pub mod start;
pub mod step;
pub mod unit;
#[cfg(feature = "node")]
pub mod unit_node;
