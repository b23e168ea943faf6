//! A run's summary: the world's ground truth and what the nodes counted,
//! read from their typed final reports (the same [`NodeStatus`] messages a
//! run over processes publishes), never by field name.

use protocol::{NodeDetail, NodeStatus, Role};
use serde::{Deserialize, Serialize};
use sim_world::GroundTruth;

/// What a run reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The world's ground truth (flattened into the summary's JSON).
    #[serde(flatten)]
    pub ground_truth: GroundTruth,
    /// Frames the controller answered.
    pub cycles: u64,
    /// Frames the controller could not use (every robot stopped).
    pub controller_errors: u64,
    /// Step 1 stalled at the end (the formation error not falling for the
    /// controller's `switching.stall_s`; its status said who held whom).
    pub stalled: bool,
    /// Stalls begun over the run.
    pub stalls: u64,
    /// Commands the agents refused.
    pub agent_rejections: u64,
    /// Watchdog stops.
    pub watchdog_stops: u64,
    /// Odometry messages the agents read from their robots (ROS 2 robots
    /// with `--odom-topic`), decoded.
    #[serde(default)]
    pub odometry_messages: u64,
    /// Odometry messages that did not decode.
    #[serde(default)]
    pub odometry_invalid: u64,
    /// Frames the world published.
    pub frames: u64,
    /// Lockstep frames whose answers did not all come in time.
    pub lockstep_timeouts: u64,
    /// Wall-clock time, seconds (filled in by the caller that has a clock).
    pub wall_time_s: Option<f64>,
}

impl Summary {
    /// The summary of a run from its ground truth and its nodes' reports
    /// (the latest one per node).
    pub fn new(ground_truth: GroundTruth, reports: &[NodeStatus]) -> Self {
        let mut s = Self {
            ground_truth,
            cycles: 0,
            controller_errors: 0,
            stalled: false,
            stalls: 0,
            agent_rejections: 0,
            watchdog_stops: 0,
            odometry_messages: 0,
            odometry_invalid: 0,
            frames: 0,
            lockstep_timeouts: 0,
            wall_time_s: None,
        };
        for r in reports {
            match (r.role, r.detail) {
                (Role::Controller, NodeDetail::Controller(c)) => {
                    s.cycles += c.frames;
                    s.controller_errors += c.frame_errors;
                    s.stalled |= c.stalled;
                    s.stalls += c.stalls;
                }
                (Role::Agent, NodeDetail::Agent(a)) => {
                    s.agent_rejections += a.rejections();
                    s.watchdog_stops += a.watchdog_stops;
                    s.odometry_messages += a.odometry.map_or(0, |o| o.messages);
                    s.odometry_invalid += a.odometry_invalid;
                }
                (Role::World, NodeDetail::World(w)) => {
                    s.frames += w.frames;
                    s.lockstep_timeouts += w.lockstep_timeouts;
                }
                _ => {}
            }
        }
        s
    }

    /// Converged, per the ground truth.
    pub fn converged(&self) -> bool {
        self.ground_truth.converged
    }
}
