//! The simulated world: unicycle robots ([`world`]), the flying camera's
//! motion and intrinsics ([`motion`]), scenario files ([`scenario`]),
//! ground-truth measures ([`metrics`]) and the in-process runner
//! ([`runner`]) that closes the loop world -> virtual camera -> controller ->
//! agents -> world without a network.
//!
//! Everything here is pure: time advances by the scenario's step and all
//! randomness is seeded, so runs are reproducible bit for bit.

pub mod metrics;
pub mod motion;
pub mod node;
pub mod runner;
pub mod scenario;
pub mod simulation;
pub mod world;

pub use runner::{run_local, RunError, RunResult, Sample, Summary};
pub use scenario::{Scenario, ScenarioError};
