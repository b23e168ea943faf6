//! The in-process runner: the world, the camera, the controller and the
//! agents of one scenario in one process, with no network. It builds every
//! node from the same settings as `rendezvous up` ([`crate::nodes`]) and
//! calls the same pure steps the node processes call (`WorldNode`,
//! `CameraNode`, `ControllerNode`, `AgentNode`), in the order a lockstep
//! run over processes delivers the messages:
//!
//! world frame k -> camera -> controller -> every agent -> world, then the
//! world steps to frame k + 1.
//!
//! So a lockstep run over processes ends where this run ends, by
//! construction; a test checks it bit for bit. Deterministic: the same
//! scenario gives bit-identical trajectories.

use camera_node::step::{CameraNode, WorldCamera};
use controller_node::step::{ControllerNode, NodeConfig, TargetError};
use protocol::Clock;
use protocol::{CameraPose, ImageObservations, NodeStatus, RobotId, RobotPose, TargetImage};
use robot_agent::{AgentNode, Clocks};
use serde::Serialize;
use sim_world::WorldNode;
use thiserror::Error;

use crate::nodes::NodeSettings;
use crate::scenario::{Scenario, ScenarioError};
use crate::summary::Summary;
use crate::target::{target_image, TargetNotVisible};

/// Why a scenario cannot run.
#[derive(Debug, Error)]
pub enum RunError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The target image cannot serve as a target.
    #[error(transparent)]
    Target(#[from] TargetError),
    /// Something of the target formation is not in the target image.
    #[error(transparent)]
    TargetNotVisible(#[from] TargetNotVisible),
    /// The scenario asks for the rendered camera, which needs a rendering
    /// camera (the OpenCV build's `rendezvous local`).
    #[error("camera.mode = \"rendered\" needs the OpenCV build's rendered camera (`rendezvous local` built with --all-features); remove camera.mode to project the ground truth")]
    RenderedNeedsCamera,
}

/// One camera frame's record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sample {
    /// Simulated time of the capture, seconds.
    pub t_s: f64,
    /// True robot poses.
    pub poses: Vec<RobotPose>,
    /// True camera pose.
    pub camera: CameraPose,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// The step in force (None when the frame was unusable or not seen).
    pub step: Option<u8>,
    /// Current robots' homography `(h11, h12, h13, h23)`.
    pub homography: Option<[f64; 4]>,
    /// Target homography `H^d` `(h11, h12, h13, h23)`.
    pub target_homography: Option<[f64; 4]>,
    /// Commands sent: `(id, v, omega)`.
    pub commands: Vec<(RobotId, f64, f64)>,
    /// Robots' image points `(id, u, v)`.
    pub image_points: Vec<(RobotId, f64, f64)>,
    /// Ground-truth formation error, percent.
    pub formation_error_percent: f64,
    /// Ground-truth relative heading error, degrees.
    pub heading_error_deg: f64,
}

/// A run's outcome.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The summary.
    pub summary: Summary,
    /// One sample per camera frame.
    pub trajectory: Vec<Sample>,
    /// The target image's observations.
    pub target_image: ImageObservations,
    /// Every node's final status, as the processes would publish it.
    pub reports: Vec<NodeStatus>,
}

/// Runs a scenario in-process with the virtual camera.
pub fn run_local(scn: &Scenario) -> Result<RunResult, RunError> {
    let settings = NodeSettings::from_scenario(scn)?;
    let camera = settings
        .virtual_world_camera()
        .ok_or(RunError::RenderedNeedsCamera)?;
    run_local_with(scn, &target_image(scn)?, camera)
}

/// Runs a scenario in-process with any world-driven camera (the rendered
/// camera, say) and target image.
pub fn run_local_with<C: WorldCamera>(
    scn: &Scenario,
    target: &ImageObservations,
    camera: C,
) -> Result<RunResult, RunError> {
    run_local_keeping(scn, target, camera).map(|(r, _)| r)
}

/// [`run_local_with`], also handing the camera back (for its own counts).
pub fn run_local_keeping<C: WorldCamera>(
    scn: &Scenario,
    target: &ImageObservations,
    camera: C,
) -> Result<(RunResult, C), RunError> {
    let settings = NodeSettings::from_scenario(scn)?;
    let mut world = WorldNode::new(&settings.world, Clock::Lockstep)?;
    let mut camera = CameraNode::new("cam0", camera);
    let mut controller = ControllerNode::new(NodeConfig {
        settings: settings.controller_settings()?,
        target: TargetImage {
            observations: target.clone(),
            layout: None,
        },
        command_valid_s: settings.command_valid_ms / 1000.0,
    })?;
    let mut agents: Vec<AgentNode> = settings
        .agents
        .iter()
        // One process has no operator console to lose: `require_operator`
        // is for the agents' processes.
        .map(|a| {
            let config = robot_agent::AgentConfig {
                require_operator: false,
                ..a.config()
            };
            AgentNode::new(config, Clock::Lockstep)
        })
        .collect();
    let agent_of: std::collections::HashMap<RobotId, usize> = agents
        .iter()
        .enumerate()
        .map(|(i, a)| (a.robot(), i))
        .collect();
    // Every node is alive from the start, as the world waits for at start-up.
    world.on_liveliness(protocol::Role::Camera, camera.id(), true);
    world.on_liveliness(protocol::Role::Controller, "0", true);
    for a in &agents {
        world.on_liveliness(protocol::Role::Agent, &a.robot().to_string(), true);
        controller.on_agent(a.robot(), true);
    }
    let mut trajectory: Vec<Sample> = Vec::new();

    // The world node's shell loop, with function calls for messages.
    while !world.finished() {
        let t = world.simulation().time_s();
        if let Some(state) = world.begin_frame() {
            let sim = world.simulation();
            let mut sample = Sample {
                t_s: t,
                poses: sim.poses().to_vec(),
                camera: state.camera,
                focal_px: state.intrinsics.focal_px,
                step: None,
                homography: None,
                target_homography: None,
                commands: Vec::new(),
                image_points: Vec::new(),
                formation_error_percent: sim.formation_error_percent(),
                heading_error_deg: sim.heading_error_deg(),
            };
            // Lockstep frames carry the world's time; no clock is read.
            if let Some(points) = camera.on_world_state(&state, state.time_s) {
                sample.image_points = points
                    .observations
                    .robots
                    .iter()
                    .map(|r| (r.id, r.pixel.u, r.pixel.v))
                    .collect();
                let (commands, status) = controller.on_frame(&points, points.capture_time_s);
                sample.step = (status.step > 0).then_some(status.step);
                sample.homography = status.homography;
                sample.target_homography = status.target_homography;
                for cmd in &commands {
                    sample
                        .commands
                        .push((cmd.robot_id, cmd.linear_mps, cmd.angular_radps));
                    let Some(agent) = agent_of.get(&cmd.robot_id).map(|&i| &mut agents[i]) else {
                        continue;
                    };
                    if let Some(actuation) = agent.on_command(cmd, Clocks::same(cmd.stamp_s)) {
                        world.on_actuation(cmd.robot_id, &actuation, t);
                    }
                }
            }
            trajectory.push(sample);
        }
        // A frame the camera dropped is never answered: over processes the
        // world would wait out its timeout, then stop the robots.
        if world.awaiting() {
            world.on_answer_timeout();
        }
        world.step(t);
    }
    let mut reports = vec![
        world.status(None, true),
        camera.status(true),
        controller.status(true),
    ];
    reports.extend(agents.iter().map(|a| a.status(true)));
    let result = RunResult {
        summary: Summary::new(world.ground_truth(), &reports),
        trajectory,
        target_image: target.clone(),
        reports,
    };
    Ok((result, camera.into_camera()))
}
