//! The whole system without a network, at the top of the house: the
//! scenario files ([`scenario`]), each node's settings and command line
//! built from a scenario once ([`nodes`]), the target image a simulation
//! takes ([`target`]), the in-process loop over the nodes' pure steps
//! ([`runner`]), run summaries from the nodes' typed reports
//! ([`summary`]), the noise sweep ([`sweep`]), the collision-avoidance
//! study over seeded random starts ([`study`]), the camera graph of a run
//! with several cameras ([`cameras`]) and its in-process run
//! ([`several`]). A lab's certificates,
//! access control and Zenoh configurations are the `lab` crate's.
//!
//! It depends on the node crates' pure cores only (no zenoh, no tokio):
//! the in-process run and a run over processes go through the same steps.

pub mod cameras;
pub mod nodes;
pub mod runner;
pub mod scenario;
pub mod several;
pub mod study;
pub mod summary;
pub mod sweep;
pub mod target;

pub use runner::{run_local, run_local_with, RunError, RunResult, Sample};
pub use scenario::{Scenario, ScenarioError};
pub use summary::Summary;
