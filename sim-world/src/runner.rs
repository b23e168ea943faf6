//! The in-process runner: world -> virtual camera -> control core -> agents
//! -> world, for one scenario, with no network. It is the reference the
//! distributed system must match. Deterministic: the same scenario gives
//! bit-identical trajectories.

use std::collections::VecDeque;

use camera_node::{MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use controller_node::config::{ControllerFile, ModeName, RectificationSection};
use controller_node::control::{FormationController, Target};
use controller_node::error::GeometryError;
use protocol::{
    CameraPose, ImageObservations, Intrinsics, LandmarkId, RobotId, RobotPose, VelocityCommand,
};
use robot_agent::{Agent, AgentConfig, DiffDrive};
use serde::Serialize;
use thiserror::Error;

use crate::motion::CameraRig;
use crate::scenario::{Scenario, ScenarioError};
use crate::simulation::Simulation;

/// Mixed into the scenario seed for the target image's own noise generator.
const TARGET_IMAGE_SEED: u64 = 0x7A26_E7A2;

/// Why a scenario cannot run.
#[derive(Debug, Error)]
pub enum RunError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The target image cannot serve as a target.
    #[error("target image: {0}")]
    Target(GeometryError),
    /// The scenario asks for the rendered camera, which runs over processes.
    #[error("camera.mode = \"rendered\" runs through image processing over processes (`rendezvous up`); run-local projects the ground truth: remove camera.mode to use it")]
    RenderedNeedsProcesses,
    /// Something of the target formation is not in the target image.
    #[error("target image: {0} is not visible from the target camera; move the target camera or the formation")]
    TargetNotVisible(String),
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
    /// The step in force (None when the frame was unusable).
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

/// What a run reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Formation and headings held within the convergence bounds for the
    /// hold time (and, for a run that goes on after that, ended within them).
    pub converged: bool,
    /// When they first started to hold, seconds.
    pub convergence_time_s: Option<f64>,
    /// Ground-truth formation error at the end, percent of the target RMS radius.
    pub final_formation_error_percent: f64,
    /// Ground-truth inter-robot distance error at the end, percent.
    pub final_distance_error_percent: f64,
    /// Ground-truth relative heading error at the end, degrees.
    pub final_heading_error_deg: f64,
    /// Robot-robot contacts.
    pub collisions: u64,
    /// Robot-wall contacts.
    pub wall_hits: u64,
    /// Simulated time, seconds.
    pub sim_time_s: f64,
    /// Wall-clock time, seconds (filled in by the caller that has a clock).
    pub wall_time_s: Option<f64>,
    /// Controller updates.
    pub cycles: u64,
    /// Frames the controller could not use (every robot stopped).
    pub controller_errors: u64,
    /// Commands the agents refused.
    pub agent_rejections: u64,
    /// Watchdog stops.
    pub watchdog_stops: u64,
    /// Final true poses.
    pub final_poses: Vec<RobotPose>,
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
}

/// The controller's configuration file for a scenario (what `rendezvous up`
/// writes as `controller.toml`).
pub fn controller_file(scn: &Scenario) -> ControllerFile {
    ControllerFile {
        rectification: RectificationSection {
            mode: ModeName::Landmarks,
            method: scn.controller.method,
            landmark_ids: scn.landmarks.ids,
            aspect_ratio: None,
            size_m: Some(scn.landmarks.size_m),
            mirrored: false,
        },
        gains: scn.controller.gains.clone(),
        limits: scn.controller.limits.clone(),
        switching: scn.controller.switching.clone(),
    }
}

/// The controller's settings for a scenario.
pub fn controller_settings(
    scn: &Scenario,
) -> Result<controller_node::config::ControllerSettings, ScenarioError> {
    controller_file(scn)
        .validate()
        .map_err(|e| ScenarioError::Invalid {
            key: "controller",
            problem: e.to_string(),
        })
}

/// The scenario's marker geometry.
pub fn marker(scn: &Scenario) -> MarkerGeometry {
    MarkerGeometry {
        height_m: scn.marker.height_m,
        front_offset_m: scn.marker.front_offset_m,
    }
}

/// The target image: the virtual camera's picture of the robots standing in
/// the target formation, from the target camera.
pub fn target_image(scn: &Scenario) -> Result<ImageObservations, RunError> {
    let view = target_view(scn);
    let config = VirtualCameraConfig {
        noise_sigma_px: scn.target.noise_px,
        dropout_probability: 0.0,
        marker: marker(scn),
    };
    let mut cam = VirtualCamera::new(config, scn.seed ^ TARGET_IMAGE_SEED);
    let obs = cam.observe(
        &view.camera,
        &view.intrinsics,
        &view.robots,
        &view.landmarks,
    );
    check_target_image(scn, &obs)?;
    Ok(obs)
}

/// What the target camera sees: the robots standing in the target
/// formation, through the target camera's pose and intrinsics.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetView {
    /// The target camera's pose.
    pub camera: CameraPose,
    /// Its intrinsics.
    pub intrinsics: Intrinsics,
    /// The robots in the target formation.
    pub robots: Vec<RobotPose>,
    /// The landmarks.
    pub landmarks: Vec<(LandmarkId, [f64; 2])>,
}

/// The target camera's view of the target formation.
pub fn target_view(scn: &Scenario) -> TargetView {
    let tc = &scn.target.camera;
    let rig = CameraRig::new(
        tc.motion
            .clone()
            .unwrap_or_else(|| scn.camera.motion.clone()),
        tc.aim.clone().unwrap_or_else(|| scn.camera.aim.clone()),
        tc.intrinsics
            .clone()
            .unwrap_or_else(|| scn.camera.intrinsics.clone()),
    );
    TargetView {
        camera: rig.pose(tc.time_s),
        intrinsics: rig.intrinsics(tc.time_s),
        robots: scn.target_poses(),
        landmarks: scn.landmark_positions().to_vec(),
    }
}

/// The camera configuration (`camera-node --config`, TOML) a rendered
/// scenario's markers need: the scenario's landmark ids on markers 46-49,
/// robot `n` on marker `n`, the scenario's marker sizes and front offset.
pub fn camera_file(scn: &Scenario) -> String {
    let ids = scn.landmarks.ids;
    format!(
        "# Camera configuration for scenario {name} (see camera-node/src/markers.rs).\n\
         [markers]\n\
         dictionary = \"4x4_50\"\n\
         robot_size_m = {robot}\n\
         landmark_size_m = {landmark}\n\
         front_offset_m = {front}\n\
         \n\
         [landmarks]\n\
         marker_ids = [46, 47, 48, 49]   # counter-clockwise seen from above\n\
         ids = [{a}, {b}, {c}, {d}]\n",
        name = scn.name,
        robot = scn.camera.render.robot_marker_m,
        landmark = scn.camera.render.landmark_marker_m,
        front = scn.marker.front_offset_m,
        a = ids[0],
        b = ids[1],
        c = ids[2],
        d = ids[3],
    )
}

/// Checks that a target image shows every robot with its heading and every
/// landmark.
pub fn check_target_image(scn: &Scenario, obs: &ImageObservations) -> Result<(), RunError> {
    let poses = scn.target_poses();
    for p in &poses {
        match obs.robot(p.id) {
            None => return Err(RunError::TargetNotVisible(format!("robot {}", p.id))),
            Some(r) if r.front.is_none() => {
                return Err(RunError::TargetNotVisible(format!(
                    "robot {}'s heading",
                    p.id
                )))
            }
            Some(_) => {}
        }
    }
    for (id, _) in scn.landmark_positions() {
        if obs.landmark(id).is_none() {
            return Err(RunError::TargetNotVisible(format!("landmark {id}")));
        }
    }
    Ok(())
}

fn entries(h: &controller_node::geometry::SimilarityHomography) -> [f64; 4] {
    [h.h11, h.h12, h.h13, h.h23]
}

/// Runs a scenario in-process.
pub fn run_local(scn: &Scenario) -> Result<RunResult, RunError> {
    if scn.camera.mode == crate::scenario::CameraMode::Rendered {
        return Err(RunError::RenderedNeedsProcesses);
    }
    let mut camera = VirtualCamera::new(
        VirtualCameraConfig {
            noise_sigma_px: scn.camera.noise_px,
            dropout_probability: scn.camera.dropout,
            marker: marker(scn),
        },
        scn.seed,
    );
    run_local_with(scn, &target_image(scn)?, &mut |frame, poses, landmarks| {
        camera.observe(&frame.camera, &frame.intrinsics, poses, landmarks)
    })
}

/// What a camera model sees of one frame: the frame (pose, intrinsics,
/// time), the robots' true poses and the landmarks.
pub type ObserveFn<'a> = dyn FnMut(&crate::simulation::Frame, &[RobotPose], &[(LandmarkId, [f64; 2])]) -> ImageObservations
    + 'a;

/// Runs a scenario in-process with any camera model and target image (the
/// rendered camera's detector, say).
pub fn run_local_with(
    scn: &Scenario,
    target_obs: &ImageObservations,
    camera: &mut ObserveFn<'_>,
) -> Result<RunResult, RunError> {
    let mut sim = Simulation::new(scn)?;
    let settings = controller_settings(scn)?;
    let target = Target::new(target_obs, &settings.rectification).map_err(RunError::Target)?;
    let mut controller = FormationController::new(settings.control, settings.rectification, target);
    let drive = DiffDrive::KHEPERA_III;
    let mut agents: Vec<Agent> = sim
        .poses()
        .iter()
        .map(|p| {
            Agent::new(AgentConfig {
                robot_id: p.id,
                drive,
                max_linear_mps: scn.agent.max_linear_mps,
                max_angular_radps: scn.agent.max_angular_radps,
                watchdog_timeout_s: scn.agent.watchdog_ms / 1000.0,
            })
        })
        .collect();
    let mut sequence = vec![0u64; agents.len()];
    let landmarks = *sim.landmarks();
    let valid_for = scn.agent.command_valid_ms / 1000.0;

    let mut pending: VecDeque<(f64, u64, usize, ImageObservations)> = VecDeque::new();
    let mut trajectory: Vec<Sample> = Vec::new();
    let mut cycles = 0;
    let mut controller_errors = 0;

    while !sim.check_end() {
        let t = sim.time_s();
        // Camera frames, delivered after the latency.
        if let Some(frame) = sim.take_frame() {
            let obs = camera(&frame, sim.poses(), &landmarks);
            trajectory.push(Sample {
                t_s: t,
                poses: sim.poses().to_vec(),
                camera: frame.camera,
                focal_px: frame.intrinsics.focal_px,
                step: None,
                homography: None,
                target_homography: None,
                commands: Vec::new(),
                image_points: obs
                    .robots
                    .iter()
                    .map(|r| (r.id, r.pixel.u, r.pixel.v))
                    .collect(),
                formation_error_percent: sim.formation_error_percent(),
                heading_error_deg: sim.heading_error_deg(),
            });
            pending.push_back((
                t + scn.camera.latency_s,
                frame.tick,
                trajectory.len() - 1,
                obs,
            ));
        }
        while pending.front().is_some_and(|p| p.0 <= t + 1e-9) {
            let Some((_, frame_seq, sample, obs)) = pending.pop_front() else {
                break;
            };
            cycles += 1;
            let out = match controller.update(&obs) {
                Ok(out) => out,
                Err(_) => {
                    controller_errors += 1;
                    controller.output()
                }
            };
            let s = &mut trajectory[sample];
            s.step = out
                .step
                .map(|x| x.number())
                .filter(|_| out.homography.is_some());
            s.homography = out.homography.map(|h| entries(&h.h));
            s.target_homography = out.target_homography.map(|h| entries(&h));
            for c in &out.commands {
                let Some(i) = agents.iter().position(|a| a.config().robot_id == c.id) else {
                    continue;
                };
                sequence[i] += 1;
                let cmd = VelocityCommand {
                    robot_id: c.id,
                    sequence: sequence[i],
                    frame: frame_seq,
                    stamp_s: t,
                    valid_for_s: valid_for,
                    linear_mps: c.linear,
                    angular_radps: c.angular,
                };
                s.commands.push((c.id, c.linear, c.angular));
                // A refusal is counted by the agent; nothing else to do here.
                let _ = agents[i].on_command(&cmd, t);
            }
        }
        for (i, a) in agents.iter_mut().enumerate() {
            let wheels = a.tick(t);
            sim.world_mut().set_wheels_at(i, wheels);
        }
        sim.step();
    }
    let rejections = agents
        .iter()
        .map(|a| {
            let c = a.counters();
            c.wrong_robot + c.invalid + c.stale + c.out_of_order
        })
        .sum();
    let watchdog = agents.iter().map(|a| a.counters().watchdog_stops).sum();
    let summary = sim.summary(cycles, controller_errors, rejections, watchdog);
    Ok(RunResult {
        summary,
        trajectory,
        target_image: target_obs.clone(),
    })
}
