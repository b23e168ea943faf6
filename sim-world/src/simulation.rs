//! The simulation's clockwork shared by the in-process runner and the world
//! node: the world, the camera rig, the frame schedule and the convergence
//! tracking, stepped one world step at a time. Who computes the commands
//! (the controller in-process, or nodes over Zenoh) is the caller's affair.

use protocol::{CameraPose, Intrinsics, LandmarkId, RobotPose, RobotState, WorldState};
use robot_agent::DiffDrive;

use crate::metrics::{distance_error_percent, heading_error_deg, rigid_error_percent};
use crate::motion::CameraRig;
use crate::runner::Summary;
use crate::scenario::{Scenario, ScenarioError};
use crate::world::{World, WorldConfig};

/// A camera frame that is due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Frame number, from 0.
    pub tick: u64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// The camera's pose then.
    pub camera: CameraPose,
    /// Its intrinsics then.
    pub intrinsics: Intrinsics,
}

/// A scenario's world, camera and schedule in motion.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Scenario,
    world: World,
    rig: CameraRig,
    target: Vec<RobotPose>,
    landmarks: [(LandmarkId, [f64; 2]); 4],
    step: u64,
    steps: u64,
    frame: u64,
    next_frame_s: f64,
    holding_since: Option<f64>,
    converged_at: Option<f64>,
    formation_error: f64,
    heading_error: f64,
    poses: Vec<RobotPose>,
}

impl Simulation {
    /// Sets the scenario's world up at t = 0.
    pub fn new(scenario: &Scenario) -> Result<Self, ScenarioError> {
        scenario.validate()?;
        let initial = scenario.initial_poses()?;
        let world = World::new(
            WorldConfig {
                dt_s: scenario.dt_s,
                drive: DiffDrive::KHEPERA_III,
                robot_radius_m: scenario.world.robot_radius_m,
                actuator_lag_s: scenario.world.actuator_lag_s,
                boundary: scenario.world.boundary,
            },
            &initial,
        );
        let rig = CameraRig::new(
            scenario.camera.motion.clone(),
            scenario.camera.aim.clone(),
            scenario.camera.intrinsics.clone(),
        );
        Ok(Self {
            target: scenario.target_poses(),
            landmarks: scenario.landmark_positions(),
            steps: (scenario.duration_s / scenario.dt_s).round() as u64,
            scenario: scenario.clone(),
            world,
            rig,
            step: 0,
            frame: 0,
            next_frame_s: 0.0,
            holding_since: None,
            converged_at: None,
            formation_error: f64::NAN,
            heading_error: f64::NAN,
            poses: initial,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.scenario.dt_s
    }

    /// The robots' true poses now.
    pub fn poses(&self) -> &[RobotPose] {
        &self.poses
    }

    /// The target formation's floor poses.
    pub fn target(&self) -> &[RobotPose] {
        &self.target
    }

    /// The landmarks.
    pub fn landmarks(&self) -> &[(LandmarkId, [f64; 2]); 4] {
        &self.landmarks
    }

    /// The world (to set wheels).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Ground-truth formation error now, percent (after [`Simulation::check_end`]).
    pub fn formation_error_percent(&self) -> f64 {
        self.formation_error
    }

    /// Ground-truth relative heading error now, degrees (after [`Simulation::check_end`]).
    pub fn heading_error_deg(&self) -> f64 {
        self.heading_error
    }

    /// Measures the formation now, tracks convergence, and tells whether the
    /// run ends here (time limit, or converged when it stops at that).
    pub fn check_end(&mut self) -> bool {
        let t = self.time_s();
        self.formation_error = rigid_error_percent(&self.poses, &self.target);
        self.heading_error = heading_error_deg(&self.poses, &self.target);
        let conv = &self.scenario.convergence;
        if self.formation_error < conv.formation_error_percent
            && self.heading_error < conv.heading_error_deg
        {
            let since = *self.holding_since.get_or_insert(t);
            if self.converged_at.is_none() && t - since >= conv.hold_s - 1e-9 {
                self.converged_at = Some(since);
            }
        } else {
            self.holding_since = None;
        }
        self.step >= self.steps || (conv.stop_when_converged && self.converged_at.is_some())
    }

    /// The camera frame due now, if one is; each is handed out once.
    pub fn take_frame(&mut self) -> Option<Frame> {
        let t = self.time_s();
        if t < self.next_frame_s - 1e-9 {
            return None;
        }
        let frame = Frame {
            tick: self.frame,
            time_s: t,
            camera: self.rig.pose(t),
            intrinsics: self.rig.intrinsics(t),
        };
        self.frame += 1;
        self.next_frame_s = self.frame as f64 / self.scenario.camera.fps;
        Some(frame)
    }

    /// Advances the world by one step.
    pub fn step(&mut self) {
        self.world.step();
        self.step += 1;
        self.poses.clear();
        self.poses.extend(self.world.poses());
    }

    /// The ground truth message for a frame.
    pub fn world_state(&self, frame: &Frame, lockstep: bool) -> WorldState {
        WorldState {
            tick: frame.tick,
            time_s: frame.time_s,
            robots: self
                .world
                .poses()
                .zip(self.world.velocities())
                .map(|(pose, (v, w))| RobotState {
                    pose,
                    linear_mps: v,
                    angular_radps: w,
                })
                .collect(),
            camera: frame.camera,
            intrinsics: frame.intrinsics,
            landmarks: self.landmarks.to_vec(),
            lockstep,
        }
    }

    /// The run's summary so far. `cycles`, `controller_errors`,
    /// `agent_rejections` and `watchdog_stops` come from whoever ran the
    /// controller and the agents.
    pub fn summary(
        &self,
        cycles: u64,
        controller_errors: u64,
        agent_rejections: u64,
        watchdog_stops: u64,
    ) -> Summary {
        let conv = &self.scenario.convergence;
        let formation = rigid_error_percent(&self.poses, &self.target);
        let heading = heading_error_deg(&self.poses, &self.target);
        // A run that goes on after converging must also end within the bounds.
        let converged = self.converged_at.is_some()
            && (conv.stop_when_converged
                || (formation < conv.formation_error_percent && heading < conv.heading_error_deg));
        Summary {
            scenario: self.scenario.name.clone(),
            converged,
            convergence_time_s: self.converged_at,
            final_formation_error_percent: formation,
            final_distance_error_percent: distance_error_percent(&self.poses, &self.target),
            final_heading_error_deg: heading,
            collisions: self.world.collisions(),
            wall_hits: self.world.wall_hits(),
            sim_time_s: self.time_s(),
            wall_time_s: None,
            cycles,
            controller_errors,
            agent_rejections,
            watchdog_stops,
            final_poses: self.poses.clone(),
        }
    }
}
