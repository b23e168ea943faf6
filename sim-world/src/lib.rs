//! The simulated world and nothing else: unicycle robots ([`world`]), the
//! flying camera's motion and intrinsics ([`motion`]; with several
//! cameras, drones that keep their robots in view, [`keep`]), the world node's
//! setup ([`setup`]), ground-truth measures ([`metrics`], and of a
//! travelling formation [`travel`], of a leader's followers [`leader`]), the clockwork
//! ([`simulation`]) and the world node's pure step ([`step`]); with the
//! `node` feature, its Zenoh shell ([`node`]). It knows the wire
//! vocabulary (`protocol`) and no other node: the in-process loop that
//! joins the world to the camera, controller and agents is
//! `system::runner`.
//!
//! Everything but the shell is pure: time advances by the setup's step
//! and all randomness is seeded, so runs are reproducible bit for bit.

#[cfg(feature = "node")]
pub mod cli;
pub mod keep;
pub mod leader;
pub mod metrics;
pub mod motion;
#[cfg(feature = "node")]
pub mod node;
pub mod setup;
pub mod simulation;
pub mod step;
pub mod travel;
pub mod world;

pub use setup::{ConvergenceSpec, NamedCamera, PositioningSpec, SetupError, WorldSetup, WorldSpec};
pub use simulation::GroundTruth;
pub use step::{Advance, Clock, WorldInput, WorldNode, WorldReport};
