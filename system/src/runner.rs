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
//! scenario gives bit-identical trajectories. A scenario with several
//! cameras runs in [`crate::several`].

use camera_node::step::{CameraInput, CameraNode, WorldCamera};
use controller_node::step::{
    ControllerInput, ControllerMessage, ControllerNode, NodeConfig, TargetError,
};
use protocol::step::{Now, Step};
use protocol::Clock;
use protocol::{
    CameraPose, ImageObservations, NodeStatus, RobotId, RobotPose, TargetImage, WorldState,
};
use robot_agent::teleop::{Teleop, TeleopConfig, TeleopScript};
use robot_agent::{AgentInput, AgentNode};
use serde::Serialize;
use sim_world::{Advance, WorldInput, WorldNode};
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
    /// The scenario has several cameras (`[[cameras]]`) and one camera
    /// was handed in: several cameras run with one camera each
    /// ([`run_local`], [`run_several_keeping`]).
    #[error("[[cameras]]: several cameras run in-process with one camera each (`rendezvous local SCENARIO`); this run was handed one camera")]
    SeveralCameras,
    /// Cameras for several were handed in for a scenario of one camera
    /// ([`run_local_with`] takes it).
    #[error("the scenario has one camera (no [[cameras]]); run it with one camera")]
    OneCamera,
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

/// A frame's robots' image points `(id, u, v)`, for its sample.
pub(crate) fn image_points(points: &protocol::ImagePoints) -> Vec<(RobotId, f64, f64)> {
    points
        .observations
        .robots
        .iter()
        .map(|r| (r.id, r.pixel.u, r.pixel.v))
        .collect()
}

impl Sample {
    /// The record of frame `state` at `t_s`, before the nodes answer it.
    pub(crate) fn of(world: &WorldNode, t_s: f64, state: &WorldState) -> Self {
        let sim = world.simulation();
        Self {
            t_s,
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
        }
    }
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
    /// Several cameras: the camera graph over the run and `V(t)` (as
    /// `rendezvous up` writes it to the summary's `cameras`).
    pub cameras: Option<crate::cameras::CamerasSummary>,
}

/// Runs a scenario in-process with the virtual camera.
pub fn run_local(scn: &Scenario) -> Result<RunResult, RunError> {
    let settings = NodeSettings::from_scenario(scn)?;
    if !settings.units.is_empty() {
        return crate::several::run_several(&settings, &target_image(scn)?);
    }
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

/// A scenario with several cameras in-process through any world-driven
/// camera (the rendered one, say): `camera(k)` makes camera `k`'s, in the
/// order of the scenario's cameras (`[camera]`, then `[[cameras]]`), each
/// fed its own view of the world. Also hands the cameras back.
pub fn run_several_keeping<C: WorldCamera>(
    scn: &Scenario,
    target: &ImageObservations,
    camera: impl FnMut(usize) -> Result<C, RunError>,
) -> Result<(RunResult, Vec<C>), RunError> {
    let settings = NodeSettings::from_scenario(scn)?;
    if settings.units.is_empty() {
        return Err(RunError::OneCamera);
    }
    crate::several::run_several_with(&settings, target, camera)
}

/// [`run_local_with`], also handing the camera back (for its own counts).
pub fn run_local_keeping<C: WorldCamera>(
    scn: &Scenario,
    target: &ImageObservations,
    camera: C,
) -> Result<(RunResult, C), RunError> {
    if !scn.cameras.is_empty() {
        return Err(RunError::SeveralCameras);
    }
    let settings = NodeSettings::from_scenario(scn)?;
    let mut nodes = Nodes::new(&settings, target, camera)?;
    nodes.teleop = scripted_teleop(scn, &settings, &nodes.agent_of);
    let trajectory = drive(&mut nodes);
    let reports = nodes.reports();
    let result = RunResult {
        summary: Summary::new(nodes.world.ground_truth(), &reports),
        trajectory,
        target_image: target.clone(),
        reports,
        cameras: None,
    };
    Ok((result, nodes.camera.into_camera()))
}

/// The nodes of an in-process run, as the world's tick driver ([`drive`])
/// sees them.
pub(crate) trait Lockstep {
    /// The world.
    fn world(&mut self) -> &mut WorldNode;
    /// One frame's trip through the other nodes, back to the world.
    fn deliver(&mut self, state: Box<WorldState>, sample: &mut Sample);
}

/// The world's tick driver, as its shell runs it, with function calls for
/// messages: one sample per frame. A frame not answered (a camera that
/// made none) is given up on: over processes the world would wait out its
/// timeout, then stop the robots that did not answer.
pub(crate) fn drive(nodes: &mut impl Lockstep) -> Vec<Sample> {
    let mut trajectory = Vec::new();
    loop {
        let t = nodes.world().simulation().time_s();
        match nodes.world().advance(t) {
            Advance::Finished => break,
            Advance::Frame(state) => {
                let mut sample = Sample::of(nodes.world(), t, &state);
                nodes.deliver(state, &mut sample);
                trajectory.push(sample);
            }
            Advance::Await => nodes.world().on_answer_timeout(),
            Advance::Stepped => {}
        }
    }
    trajectory
}

impl<C: WorldCamera> Lockstep for Nodes<C> {
    fn world(&mut self) -> &mut WorldNode {
        &mut self.world
    }

    fn deliver(&mut self, state: Box<WorldState>, sample: &mut Sample) {
        Nodes::deliver(self, state, sample)
    }
}

/// Every robot's agent, in lockstep. One process has no operator console
/// to lose: `require_operator` is for the agents' processes.
pub(crate) fn lockstep_agents(settings: &NodeSettings) -> Vec<AgentNode> {
    settings
        .agents
        .iter()
        .map(|a| {
            let config = robot_agent::AgentConfig {
                require_operator: false,
                ..a.config()
            };
            AgentNode::new(config, Clock::Lockstep)
        })
        .collect()
}

/// Every node of one run, in one process.
struct Nodes<C> {
    world: WorldNode,
    camera: CameraNode<C>,
    controller: ControllerNode,
    agents: Vec<AgentNode>,
    agent_of: std::collections::HashMap<RobotId, usize>,
    // The scripted person at the leader's keys, and its agent.
    teleop: Option<(Teleop, TeleopScript, usize)>,
}

/// The scripted teleop of a scenario with a leader and `[teleop]` keys:
/// its commands go to the leader's agent, valid as long as the
/// controller's.
fn scripted_teleop(
    scn: &Scenario,
    settings: &NodeSettings,
    agent_of: &std::collections::HashMap<RobotId, usize>,
) -> Option<(Teleop, TeleopScript, usize)> {
    let (robot, spec) = (scn.target.leader?, scn.teleop.as_ref()?);
    let script = TeleopScript::new(&spec.keys).ok()?;
    let config = TeleopConfig {
        linear_step_mps: spec.linear_step_mps,
        angular_step_radps: spec.angular_step_radps,
        ..TeleopConfig::new(robot, settings.command_valid_ms / 1000.0)
    };
    Some((Teleop::new(config), script, *agent_of.get(&robot)?))
}

impl<C: WorldCamera> Nodes<C> {
    /// The nodes of `settings`, every one alive from the start (as the
    /// world waits for at start-up).
    fn new(
        settings: &NodeSettings,
        target: &ImageObservations,
        camera: C,
    ) -> Result<Self, RunError> {
        let mut world = WorldNode::new(&settings.world, Clock::Lockstep)?;
        let camera = CameraNode::new("cam0", camera);
        let mut controller = ControllerNode::new(NodeConfig {
            settings: settings.controller_settings()?,
            target: TargetImage {
                observations: target.clone(),
                layout: None,
            },
            command_valid_s: settings.command_valid_ms / 1000.0,
        })?;
        let agents = lockstep_agents(settings);
        let agent_of = agents
            .iter()
            .enumerate()
            .map(|(i, a)| (a.robot(), i))
            .collect();
        world.on_liveliness(protocol::Role::Camera, camera.id(), true);
        world.on_liveliness(protocol::Role::Controller, "0", true);
        for a in &agents {
            world.on_liveliness(protocol::Role::Agent, &a.robot().to_string(), true);
            controller.on_agent(a.robot(), true);
        }
        Ok(Self {
            world,
            camera,
            controller,
            agents,
            agent_of,
            teleop: None,
        })
    }

    /// One frame's trip, as a lockstep run over processes delivers it: the
    /// camera, the controller, every agent, their wheel speeds to the
    /// world. Lockstep messages carry their own time; no clock is read.
    fn deliver(&mut self, state: Box<WorldState>, sample: &mut Sample) {
        let now = Now::same(state.time_s);
        // The person at the leader's keys, one command per frame.
        if let Some((teleop, script, i)) = &mut self.teleop {
            script.play(state.time_s, teleop);
            let cmd = teleop.command_for(state.time_s, state.tick);
            let robot = cmd.robot_id;
            sample
                .commands
                .push((robot, cmd.linear_mps, cmd.angular_radps));
            for actuation in self.agents[*i].step(now, AgentInput::Command(cmd)).messages {
                self.world
                    .step(now, WorldInput::Actuation { robot, actuation });
            }
        }
        let Some(points) = self
            .camera
            .step(now, CameraInput::World(state))
            .messages
            .pop()
        else {
            return;
        };
        sample.image_points = image_points(&points);
        let now = Now::same(points.capture_time_s);
        for m in self
            .controller
            .step(now, ControllerInput::Frame(points))
            .messages
        {
            let cmd = match m {
                ControllerMessage::Frame(status) => {
                    sample.step = (status.step > 0).then_some(status.step);
                    sample.homography = status.homography;
                    sample.target_homography = status.target_homography;
                    continue;
                }
                ControllerMessage::Command(cmd) => cmd,
            };
            sample
                .commands
                .push((cmd.robot_id, cmd.linear_mps, cmd.angular_radps));
            let robot = cmd.robot_id;
            let Some(&i) = self.agent_of.get(&robot) else {
                continue;
            };
            let now = Now::same(cmd.stamp_s);
            for actuation in self.agents[i].step(now, AgentInput::Command(cmd)).messages {
                self.world
                    .step(now, WorldInput::Actuation { robot, actuation });
            }
        }
    }

    /// Every node's final status, as the processes would publish it.
    fn reports(&self) -> Vec<NodeStatus> {
        let mut reports = vec![
            self.world.status(None, true),
            self.camera.status(true),
            self.controller.status(true),
        ];
        reports.extend(self.agents.iter().map(|a| a.status(true)));
        reports
    }
}
