//! Each node's settings, built from a scenario once, and the command line
//! that starts each node with them. `rendezvous up` writes the files and
//! spawns the commands; the process tests spawn the very same commands;
//! the in-process runner builds the same nodes from the same settings.
//! Nowhere else is a node's argument list spelled out.
//!
//! | node | settings | file it reads |
//! |---|---|---|
//! | `sim-world run` | [`WorldSetup`] | `world.json` |
//! | `camera-node virtual` / `rendered` | [`CameraSettings`] | `camera.toml` (rendered) |
//! | `controller-node run` | [`ControllerFile`], command validity | `controller.toml`, `target.json` |
//! | `robot-agent` | [`AgentSettings`] per robot | none |

use std::path::{Path, PathBuf};

use camera_node::step::{Occlusion, Virtual};
use camera_node::{MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use controller_node::config::{
    AssignmentSection, ControllerFile, ControllerSettings, FilterSection, ModeName,
    RectificationSection, SafetySection,
};
use controller_node::leader::LeaderSection;
use controller_node::start::{StartPose, StartSection};
use protocol::{ImageObservations, LandmarkId, RobotId, Role};
use robot_agent::{AgentConfig, DiffDrive};
use safety::check_formation;
use sim_world::WorldSetup;

use crate::scenario::{CameraMode, Scenario, ScenarioError};
use crate::target::marker;

/// The clock of a run, as every node's `--clock` spells it.
pub use protocol::Clock;

/// The virtual camera's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualSettings {
    /// Detector noise, pixels.
    pub noise_px: f64,
    /// Per-detection dropout probability.
    pub dropout: f64,
    /// Probability that a whole frame is lost.
    pub frame_loss: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// The markers' geometry.
    pub marker: MarkerGeometry,
    /// Robots hidden for a while.
    pub occlusions: Vec<Occlusion>,
}

/// The rendered camera's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedSettings {
    /// Marker height above the floor, metres.
    pub marker_height_m: f64,
    /// Robot disk radius (drawn), metres.
    pub robot_radius_m: f64,
    /// Gaussian blur, pixels.
    pub blur_px: f64,
    /// Pixel noise, grey levels.
    pub noise: f64,
    /// Brightness change amplitude.
    pub lighting: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// The camera configuration file's text (`camera.toml`).
    pub camera_file: String,
}

/// The camera node's settings.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSettings {
    /// `camera-node virtual`.
    Virtual(VirtualSettings),
    /// `camera-node rendered` (OpenCV build).
    Rendered(RenderedSettings),
}

/// One robot agent's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentSettings {
    /// The robot.
    pub id: RobotId,
    /// Watchdog timeout, milliseconds.
    pub watchdog_ms: f64,
    /// Largest |v|, m/s.
    pub max_linear_mps: Option<f64>,
    /// Largest |omega|, rad/s.
    pub max_angular_radps: Option<f64>,
    /// Held stopped without an operator console (`[agent] require_operator`).
    pub require_operator: bool,
}

impl AgentSettings {
    /// The agent's configuration (a Khepera III).
    pub fn config(&self) -> AgentConfig {
        AgentConfig {
            robot_id: self.id,
            drive: DiffDrive::KHEPERA_III,
            max_linear_mps: self.max_linear_mps,
            max_angular_radps: self.max_angular_radps,
            watchdog_timeout_s: self.watchdog_ms / 1000.0,
            max_clock_ahead_s: robot_agent::agent::DEFAULT_MAX_CLOCK_AHEAD_S,
            require_operator: self.require_operator,
            motion_gains: robot_agent::combine::MotionGains::default(),
        }
    }
}

/// Every node's settings for one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSettings {
    /// The world's.
    pub world: WorldSetup,
    /// The camera's.
    pub camera: CameraSettings,
    /// The controller's file.
    pub controller: ControllerFile,
    /// How long a command stays valid, milliseconds (the controller's flag).
    pub command_valid_ms: f64,
    /// One per robot.
    pub agents: Vec<AgentSettings>,
    /// One agent process (a base station) for all the robots.
    pub base_station: bool,
    /// The agents' serial driver to emulated firmware (`[agent] driver =
    /// "serial-fake"`), with the robots' protocol; `None`: simulated robots.
    pub serial_fake: Option<robot_agent::serial::SerialProtocol>,
    /// The agents' ROS 2 bridge driver through the real bridge to
    /// CycloneDDS robots (`[agent] driver = "ros2-fake"`).
    pub ros2_fake: bool,
    /// The scripted person at a leader's keys (`[target] leader` with
    /// `[teleop]`): the leader and the keys (`rendezvous teleop --script`).
    pub teleop: Option<(RobotId, crate::scenario::TeleopSpec)>,
    /// Several cameras (`[[cameras]]`): each camera's id and its control
    /// unit's file (its own landmarks); then a camera node and a unit per
    /// camera replace the camera and the controller. Empty: one camera.
    pub units: Vec<(String, ControllerFile)>,
    /// Scale-free units (`[target] scale = "free"`, their files without
    /// the landmarks' size): the floor on the formation's size, times the
    /// template's (`[target] min_scale`, 0 for none).
    pub min_scale: f64,
    /// Scale-free units: the robots' markers' front offset, metres, from
    /// which they take metres for the agents' safety floor (`[marker]
    /// front_offset_m`); `None` for metric units.
    pub unit_marker_front_m: Option<f64>,
}

/// The markers of a rendered scenario's landmarks (4x4_50): `(lowest,
/// others)`, the four corners on 46-49 and, with several cameras, the
/// other cameras' corners (`Scenario::more_landmark_positions`) on 45, 44,
/// ... in that order, `(marker, landmark id)`. Robot `n` wears marker `n`,
/// so the robots' ids must be below `lowest`.
pub fn rendered_landmark_markers(scn: &Scenario) -> (u32, Vec<(u32, LandmarkId)>) {
    let more = scn.more_landmark_positions();
    let others: Vec<(u32, LandmarkId)> = more
        .iter()
        .enumerate()
        .map(|(k, (id, _))| (45u32.saturating_sub(k as u32), *id))
        .collect();
    (46u32.saturating_sub(more.len() as u32), others)
}

/// The camera configuration (`camera-node rendered --camera-config`, TOML) a
/// rendered scenario's markers need: the scenario's landmark ids on markers
/// 46-49 (and the other cameras' on the markers below,
/// [`rendered_landmark_markers`]), robot `n` on marker `n`, the scenario's
/// marker sizes and front offset. Every camera of a run takes the same
/// file: each sees and reports every landmark in its image, and its unit
/// rectifies by its own four.
pub fn camera_file(scn: &Scenario) -> String {
    let ids = scn.landmarks.ids;
    let mut text = format!(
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
    );
    let (_, others) = rendered_landmark_markers(scn);
    if !others.is_empty() {
        let list = |f: &dyn Fn(&(u32, LandmarkId)) -> u32| {
            others
                .iter()
                .map(|o| f(o).to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        text.push_str(&format!(
            "# The other cameras' corners, reported by id.\n\
             more_marker_ids = [{}]\n\
             more_ids = [{}]\n",
            list(&|o| o.0),
            list(&|o| o.1)
        ));
    }
    text
}

/// The controller's configuration file for a scenario.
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
        safety: {
            let s = &scn.controller.safety;
            SafetySection {
                robot_radius_m: s.robot_radius_m.or(Some(scn.world.robot_radius_m)),
                max_speed_mps: s.max_speed_mps.or(scn.agent.max_linear_mps),
                max_turn_radps: s.max_turn_radps.or(scn.agent.max_angular_radps),
                ..s.clone()
            }
        },
        occlusion: scn.controller.occlusion.clone(),
        assignment: AssignmentSection {
            mode: scn.controller.assignment,
            ..AssignmentSection::default()
        },
        geofence: scn.controller.geofence.clone(),
        unit: scn.controller.unit.clone(),
        // A positioning run only drives the robots to their start poses.
        motion: scn.target.motion.clone().filter(|_| !scn.positioning),
        // ... the leader too.
        leader: scn
            .target
            .leader
            .filter(|_| !scn.positioning)
            .map(|robot| LeaderSection {
                robot,
                weight: None,
                window_s: None,
                gain_per_s: None,
                lookahead_m: None,
            }),
        start: scn
            .robots
            .start
            .as_ref()
            .filter(|_| scn.positioning)
            .map(|start| StartSection {
                poses: scn
                    .robots
                    .ids
                    .iter()
                    .zip(start)
                    .map(|(&id, &pose)| StartPose { id, pose })
                    .collect(),
                position_tolerance_m: None,
                heading_tolerance_deg: None,
            }),
        filter: {
            let f = &scn.controller.filter;
            FilterSection {
                max_speed_mps: f.max_speed_mps.or(scn.agent.max_linear_mps),
                max_turn_radps: f.max_turn_radps.or(scn.agent.max_angular_radps),
                ..f.clone()
            }
        },
    }
}

impl NodeSettings {
    /// Every node's settings for `scn`.
    pub fn from_scenario(scn: &Scenario) -> Result<Self, ScenarioError> {
        let camera = match scn.camera.mode {
            CameraMode::Virtual => CameraSettings::Virtual(VirtualSettings {
                noise_px: scn.camera.noise_px,
                dropout: scn.camera.dropout,
                frame_loss: scn.camera.frame_loss,
                seed: scn.seed,
                marker: marker(scn),
                occlusions: scn.camera.occlusions.clone(),
            }),
            CameraMode::Rendered => {
                let r = &scn.camera.render;
                CameraSettings::Rendered(RenderedSettings {
                    marker_height_m: scn.marker.height_m,
                    robot_radius_m: scn.world.robot_radius_m,
                    blur_px: r.blur_px,
                    noise: r.noise,
                    lighting: r.lighting,
                    seed: scn.seed,
                    camera_file: camera_file(scn),
                })
            }
        };
        let controller_file = controller_file(scn);
        let units = scn
            .unit_landmarks()
            .into_iter()
            .map(|(id, l)| {
                let mut file = controller_file.clone();
                file.rectification.landmark_ids = l.ids;
                file.rectification.size_m = Some(l.size_m);
                // A scale-free unit is told its landmarks' shape alone.
                if scn.target.scale == crate::scenario::TargetScale::Free {
                    file.rectification.size_m = None;
                    file.rectification.aspect_ratio = Some(l.size_m[0] / l.size_m[1]);
                }
                (id, file)
            })
            .collect();
        let settings = Self {
            units,
            min_scale: scn.target.min_scale.unwrap_or(0.0),
            unit_marker_front_m: (scn.target.scale == crate::scenario::TargetScale::Free)
                .then_some(scn.marker.front_offset_m),
            world: scn.world_setup()?,
            camera,
            controller: controller_file,
            command_valid_ms: scn.agent.command_valid_ms,
            agents: scn
                .robots
                .ids
                .iter()
                .map(|&id| AgentSettings {
                    id,
                    watchdog_ms: scn.agent.watchdog_ms,
                    max_linear_mps: scn.agent.max_linear_mps,
                    max_angular_radps: scn.agent.max_angular_radps,
                    require_operator: scn.agent.require_operator,
                })
                .collect(),
            base_station: scn.agent.base_station,
            ros2_fake: scn.agent.driver == crate::scenario::AgentDriver::Ros2Fake,
            teleop: scn
                .target
                .leader
                .zip(scn.teleop.clone())
                .filter(|_| !scn.positioning),
            serial_fake: match scn.agent.driver {
                crate::scenario::AgentDriver::Sim | crate::scenario::AgentDriver::Ros2Fake => None,
                crate::scenario::AgentDriver::SerialFake => Some(
                    scn.agent
                        .protocol
                        .unwrap_or(robot_agent::serial::SerialProtocol::Epuck),
                ),
            },
        };
        let controller = settings.controller_settings()?;
        // A formation the robots do not fit in is refused before anything
        // runs (with the filter off the user has chosen to risk contacts).
        if let Some(safety) = controller.control.safety {
            let places: Vec<(RobotId, [f64; 2])> = scn
                .target_poses()
                .iter()
                .map(|p| (p.id, [p.x_m, p.y_m]))
                .collect();
            check_formation(&safety, &places).map_err(|e| ScenarioError::Invalid {
                field: "target",
                problem: e.to_string(),
            })?;
        }
        // A path the robots cannot keep up with, likewise.
        if let Some(motion) = &controller.motion {
            let poses = scn.target_poses();
            let n = poses.len().max(1) as f64;
            let (cx, cy) = poses
                .iter()
                .fold((0.0, 0.0), |(x, y), p| (x + p.x_m / n, y + p.y_m / n));
            let reach = poses
                .iter()
                .fold(0.0f64, |m, p| m.max((p.x_m - cx).hypot(p.y_m - cy)));
            motion
                .check(reach, scn.agent.max_linear_mps, scn.agent.max_angular_radps)
                .map_err(|e| ScenarioError::Invalid {
                    field: "target.motion",
                    problem: e.to_string(),
                })?;
        }
        Ok(settings)
    }

    /// The camera's noise seed.
    fn camera_seed(&self) -> u64 {
        match &self.camera {
            CameraSettings::Virtual(v) => v.seed,
            CameraSettings::Rendered(r) => r.seed,
        }
    }

    /// Several cameras: the units' safety filter's settings, when it is
    /// on (then the units tell each robot of its neighbours, and each
    /// agent filters its own command by the same settings).
    pub fn units_safety(&self) -> Option<safety::SafetyConfig> {
        let (_, f) = self.units.first()?;
        let v = f.validate().ok()?;
        match (v.metric, self.unit_marker_front_m) {
            (true, _) => v.control.safety,
            // Scale-free units take their metres from the markers.
            (false, Some(_)) => v.marker_safety,
            (false, None) => None,
        }
    }

    /// The controller's validated settings.
    pub fn controller_settings(&self) -> Result<ControllerSettings, ScenarioError> {
        self.controller
            .validate()
            .map_err(|e| ScenarioError::Invalid {
                field: "controller",
                problem: e.to_string(),
            })
    }

    /// The virtual camera as the camera node runs it, with its occlusion
    /// windows (none for the rendered camera).
    pub fn virtual_world_camera(&self) -> Option<Virtual> {
        let occlusions = match &self.camera {
            CameraSettings::Virtual(v) => v.occlusions.clone(),
            CameraSettings::Rendered(_) => return None,
        };
        self.virtual_camera()
            .map(|c| Virtual::with_occlusions(c, occlusions))
    }

    /// Camera `k` of several (`[[cameras]]`, `k` = 0 for `[camera]`): the
    /// virtual camera as its node runs it, its noise seeded with the
    /// scenario's seed plus `k` (as `rendezvous up` starts it).
    pub fn virtual_world_camera_seeded(&self, k: u64) -> Option<Virtual> {
        let CameraSettings::Virtual(v) = &self.camera else {
            return None;
        };
        let camera = VirtualCamera::new(
            VirtualCameraConfig {
                noise_sigma_px: v.noise_px,
                dropout_probability: v.dropout,
                frame_loss_probability: v.frame_loss,
                marker: v.marker,
            },
            v.seed + k,
        );
        Some(Virtual::with_occlusions(camera, v.occlusions.clone()))
    }

    /// The virtual camera these settings describe (none for the rendered one).
    pub fn virtual_camera(&self) -> Option<VirtualCamera> {
        match &self.camera {
            CameraSettings::Virtual(v) => Some(VirtualCamera::new(
                VirtualCameraConfig {
                    noise_sigma_px: v.noise_px,
                    dropout_probability: v.dropout,
                    frame_loss_probability: v.frame_loss,
                    marker: v.marker,
                },
                v.seed,
            )),
            CameraSettings::Rendered(_) => None,
        }
    }

    /// Writes the files the nodes read.
    pub fn write_files(
        &self,
        files: &NodeFiles,
        target: &ImageObservations,
    ) -> std::io::Result<()> {
        std::fs::write(&files.world, json(&self.world)?)?;
        std::fs::write(&files.target, json(target)?)?;
        let controller = toml::to_string(&self.controller).map_err(std::io::Error::other)?;
        std::fs::write(&files.controller, controller)?;
        for (id, file) in &self.units {
            let text = toml::to_string(file).map_err(std::io::Error::other)?;
            std::fs::write(files.unit(id), text)?;
        }
        if let Some(s) = self.units_safety() {
            let text = toml::to_string(&s).map_err(std::io::Error::other)?;
            std::fs::write(files.agent_safety(), text)?;
        }
        if let CameraSettings::Rendered(r) = &self.camera {
            std::fs::write(&files.camera, &r.camera_file)?;
        }
        if self.ros2_fake {
            std::fs::write(files.dds_config(), LOOPBACK_DDS)?;
        }
        if let Some((_, spec)) = &self.teleop {
            let text = toml::to_string(spec).map_err(std::io::Error::other)?;
            std::fs::write(files.teleop(), text)?;
        }
        Ok(())
    }

    /// The command line of every node of `roles`, connected as `launch` says.
    pub fn commands(
        &self,
        files: &NodeFiles,
        launch: &Launch,
        roles: &[NodeRole],
    ) -> Vec<NodeCommand> {
        let clock = launch.clock.as_arg().to_string();
        let mut out = Vec::new();
        let mut push = |name: String, role: Role, program: &'static str, mut args: Vec<String>| {
            args.extend(launch.connection.args(&name));
            out.push(NodeCommand {
                name,
                role,
                program,
                args,
            });
        };
        // The scripted person first: listening before the world's first
        // frame, it answers every one (a real lab's person runs
        // `rendezvous teleop` instead).
        if let (Some((robot, _)), true) = (&self.teleop, roles.contains(&NodeRole::World)) {
            push(
                "teleop".into(),
                Role::Operator,
                "rendezvous",
                strings([
                    "teleop",
                    "--robot",
                    &robot.to_string(),
                    "--script",
                    &path(&files.teleop()),
                    "--clock",
                    &clock,
                    "--valid-ms",
                    &self.command_valid_ms.to_string(),
                ]),
            );
        }
        if roles.contains(&NodeRole::World) {
            push(
                "world".into(),
                Role::World,
                "sim-world",
                strings([
                    "run",
                    "--setup",
                    &path(&files.world),
                    "--clock",
                    &clock,
                    "--speed",
                    &launch.speed.to_string(),
                    "--summary-out",
                    &path(&files.world_report),
                ]),
            );
        }
        if roles.contains(&NodeRole::Camera) {
            let mut a = match &self.camera {
                CameraSettings::Virtual(v) => strings([
                    "virtual",
                    "--noise-px",
                    &v.noise_px.to_string(),
                    "--dropout",
                    &v.dropout.to_string(),
                    "--seed",
                    &v.seed.to_string(),
                    "--marker-height-m",
                    &v.marker.height_m.to_string(),
                    "--front-offset-m",
                    &v.marker.front_offset_m.to_string(),
                    "--frame-loss",
                    &v.frame_loss.to_string(),
                ])
                .into_iter()
                .chain(
                    v.occlusions
                        .iter()
                        .flat_map(|o| ["--occlude".to_string(), o.to_string()]),
                )
                .collect(),
                CameraSettings::Rendered(r) => strings([
                    "rendered",
                    "--camera-config",
                    &path(&files.camera),
                    "--marker-height-m",
                    &r.marker_height_m.to_string(),
                    "--robot-radius-m",
                    &r.robot_radius_m.to_string(),
                    "--blur-px",
                    &r.blur_px.to_string(),
                    "--noise",
                    &r.noise.to_string(),
                    "--lighting",
                    &r.lighting.to_string(),
                    "--seed",
                    &r.seed.to_string(),
                ]),
            };
            if launch.clock == Clock::Lockstep {
                a.push("--lockstep".into());
            }
            if self.units.is_empty() {
                push("camera".into(), Role::Camera, "camera-node", a.clone());
            }
            // Several cameras: one node each, its noise its own.
            for (k, (id, _)) in self.units.iter().enumerate() {
                let mut a = a.clone();
                a.extend(strings(["--camera-id", id]));
                if let Some(i) = a.iter().position(|x| x == "--seed") {
                    a[i + 1] = (self.camera_seed() + k as u64).to_string();
                }
                push(format!("camera-{id}"), Role::Camera, "camera-node", a);
            }
        }
        if roles.contains(&NodeRole::Controller) {
            for (id, file) in &self.units {
                push(
                    format!("unit-{id}"),
                    Role::Controller,
                    "controller-node",
                    strings([
                        "run",
                        "--camera",
                        id,
                        "--target",
                        &path(&files.target),
                        "--settings",
                        &path(&files.unit(id)),
                        "--clock",
                        &clock,
                        "--command-valid-ms",
                        &self.command_valid_ms.to_string(),
                    ])
                    .into_iter()
                    .chain(scale_free_args(
                        file,
                        self.min_scale,
                        self.units_safety().and(self.unit_marker_front_m),
                    ))
                    .collect(),
                );
            }
        }
        if roles.contains(&NodeRole::Controller) && self.units.is_empty() {
            push(
                "controller".into(),
                Role::Controller,
                "controller-node",
                strings([
                    "run",
                    "--target",
                    &path(&files.target),
                    "--settings",
                    &path(&files.controller),
                    "--clock",
                    &clock,
                    "--command-valid-ms",
                    &self.command_valid_ms.to_string(),
                ]),
            );
        }
        if roles.contains(&NodeRole::Agents) {
            // A base station: the first agent's command line for every
            // robot (they share the scenario's [agent] settings).
            let ids: Vec<String> = self.agents.iter().map(|a| a.id.to_string()).collect();
            let served = if self.base_station {
                &self.agents[..self.agents.len().min(1)]
            } else {
                &self.agents[..]
            };
            for a in served {
                let (flag, ids, name) = if self.base_station {
                    ("--ids", ids.join(","), BASE_STATION.to_string())
                } else {
                    ("--id", a.id.to_string(), format!("agent-{}", a.id))
                };
                let mut args = strings([flag, &ids]);
                match self.serial_fake {
                    None if self.ros2_fake => args.extend(strings([
                        "--driver",
                        "ros2-bridge",
                        "--topic",
                        ROS2_FAKE_CMD_VEL,
                        "--odom-topic",
                        ROS2_FAKE_ODOM,
                        "--ros-namespace",
                        &ros2_fake_namespace(&launch.connection.namespace),
                    ])),
                    None => args.extend(strings(["--driver", "sim"])),
                    Some(protocol) => args.extend(strings([
                        "--driver",
                        "serial",
                        "--port",
                        &path(&files.serial_link("{id}")),
                        "--protocol",
                        protocol_name(protocol),
                    ])),
                }
                args.extend(strings([
                    "--clock",
                    &clock,
                    "--watchdog-ms",
                    &a.watchdog_ms.to_string(),
                ]));
                if let Some(v) = a.max_linear_mps {
                    args.extend(strings(["--max-linear-mps", &v.to_string()]));
                }
                if let Some(v) = a.max_angular_radps {
                    args.extend(strings(["--max-angular-radps", &v.to_string()]));
                }
                if a.require_operator {
                    args.push("--require-operator".into());
                }
                // Several cameras in lockstep: the units each frame waits
                // for.
                if launch.clock == Clock::Lockstep && !self.units.is_empty() {
                    let units: Vec<&str> = self.units.iter().map(|(id, _)| id.as_str()).collect();
                    args.extend(strings(["--lockstep-units", &units.join(",")]));
                }
                // Several cameras with the safety filter: each agent runs
                // it on its own command, by the units' settings.
                if !self.units.is_empty() && self.units_safety().is_some() {
                    args.extend(strings(["--safety", &path(&files.agent_safety())]));
                }
                push(name, Role::Agent, "robot-agent", args);
            }
            // Each emulated robot, with its agent's identity (it puts
            // the robot's actuation, as the agent of a simulated robot).
            if let Some(protocol) = self.serial_fake {
                for a in &self.agents {
                    let mut args = strings([
                        FAKE_FIRMWARE,
                        "--id",
                        &a.id.to_string(),
                        "--link",
                        &path(&files.serial_link(&a.id.to_string())),
                        "--protocol",
                        protocol_name(protocol),
                    ]);
                    args.extend(launch.connection.args(&format!("agent-{}", a.id)));
                    out.push(NodeCommand {
                        name: format!("firmware-{}", a.id),
                        role: Role::Agent,
                        program: "robot-agent",
                        args,
                    });
                }
            }
            if self.ros2_fake {
                out.extend(self.ros2_fake_commands(files, launch));
            }
        }
        out
    }

    /// The ROS 2 demo's peers (`[agent] driver = "ros2-fake"`): the real
    /// bridge, a client of the run's router; the CycloneDDS robots (one
    /// participant, a ROS 2 node per robot); and the simulated robots'
    /// wheels from their odometry, with the first agent's identity. DDS on
    /// the loopback interface only, in a domain of the run's namespace.
    fn ros2_fake_commands(&self, files: &NodeFiles, launch: &Launch) -> Vec<NodeCommand> {
        let c = &launch.connection;
        let ns = ros2_fake_namespace(&c.namespace);
        let domain = ros2_fake_domain(&c.namespace).to_string();
        let ids: Vec<String> = self.agents.iter().map(|a| a.id.to_string()).collect();
        let ids = ids.join(",");
        let dds = path(&files.dds_config());
        let mut bridge = strings([
            "--connect",
            &c.endpoint,
            "--namespace",
            &ns,
            "--domain",
            &domain,
            "--dds-config",
            &dds,
        ]);
        let mut robots = strings(["--domain", &domain, "--robots", &ids, "--dds-config", &dds]);
        if c.exit_with_parent {
            bridge.push("--exit-with-parent".into());
            robots.push("--exit-with-parent".into());
        }
        let mut wheels = strings([
            crate::nodes::FAKE_ROS2_WHEELS,
            "--ids",
            &ids,
            "--ros-namespace",
            &ns,
            "--odom-topic",
            ROS2_FAKE_ODOM,
        ]);
        let first = self.agents.first().map_or(0, |a| a.id);
        wheels.extend(c.args(&format!("agent-{first}")));
        vec![
            NodeCommand {
                name: "ros2-bridge".into(),
                role: Role::Agent,
                program: ROS2_BRIDGE,
                args: bridge,
            },
            NodeCommand {
                name: "ros2-robots".into(),
                role: Role::Agent,
                program: ROS2_FAKE_ROBOT,
                args: robots,
            },
            NodeCommand {
                name: "ros2-wheels".into(),
                role: Role::Agent,
                program: "robot-agent",
                args: wheels,
            },
        ]
    }
}

/// The real `zenoh-bridge-ros2dds` (`tests/ros2dds-bridge`, built by
/// `scripts/ros2-fake.sh`).
pub const ROS2_BRIDGE: &str = "ros2dds-bridge";
/// The CycloneDDS robots (`tests/python/ros2_robot.py` in its venv, a
/// wrapper written by `scripts/ros2-fake.sh`).
pub const ROS2_FAKE_ROBOT: &str = "ros2-fake-robot";
/// `robot-agent fake-ros2-wheels` (`robot_agent::ros2_fake_node::SUBCOMMAND`).
pub const FAKE_ROS2_WHEELS: &str = "fake-ros2-wheels";
/// The demo robots' velocity topic.
pub const ROS2_FAKE_CMD_VEL: &str = "/robot{id}/cmd_vel";
/// The demo robots' odometry topic.
pub const ROS2_FAKE_ODOM: &str = "/robot{id}/odom";

/// CycloneDDS on the loopback interface only: no multicast, the one
/// unicast peer 127.0.0.1.
pub const LOOPBACK_DDS: &str = r#"<CycloneDDS><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces><AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>
"#;

/// The ROS namespace of the demo's bridge for Zenoh namespace `ns`: a ROS
/// name (letters, digits, `_`; no segment starting with a digit).
pub fn ros2_fake_namespace(ns: &str) -> String {
    let body: String = ns
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    format!("/rdv_{body}")
}

/// The demo's ROS domain for Zenoh namespace `ns`: 100 to 199 (away from
/// the default 0 of a lab's real ROS 2 graph), the same for every node.
pub fn ros2_fake_domain(ns: &str) -> u32 {
    // FNV-1a: stable across builds and platforms.
    let hash = ns.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    100 + (hash % 100) as u32
}

/// `robot-agent fake-firmware` (`robot_agent::firmware_node::SUBCOMMAND`,
/// a module of the agent's `node` feature, which this crate's library
/// does not need).
pub const FAKE_FIRMWARE: &str = "fake-firmware";

/// A serial protocol's name on the agent's command line.
fn protocol_name(p: robot_agent::serial::SerialProtocol) -> &'static str {
    match p {
        robot_agent::serial::SerialProtocol::Epuck => "epuck",
        robot_agent::serial::SerialProtocol::Khepera3 => "khepera3",
    }
}

/// The node name of a base station's agent process.
pub const BASE_STATION: &str = "base-station";

/// Pretty JSON of a node file.
fn json<T: serde::Serialize>(v: &T) -> std::io::Result<String> {
    serde_json::to_string_pretty(v).map_err(std::io::Error::other)
}

/// A unit's flags for the scale-free mode (the floor on the size, the
/// markers' front offset when the agents keep the safety floor): none
/// for a unit told its landmarks' size.
fn scale_free_args(
    file: &ControllerFile,
    min_scale: f64,
    marker_front_m: Option<f64>,
) -> Vec<String> {
    if file.rectification.size_m.is_some() {
        return vec![];
    }
    let mut args = strings(["--scale-free"]);
    if min_scale > 0.0 {
        args.extend(strings(["--min-scale", &min_scale.to_string()]));
    }
    if let Some(m) = marker_front_m {
        args.extend(strings(["--marker-front-m", &m.to_string()]));
    }
    args
}

fn strings<const N: usize>(a: [&str; N]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

fn path(p: &Path) -> String {
    p.display().to_string()
}

/// Where the node files of a run are.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeFiles {
    /// `world.json`: the world's setup.
    pub world: PathBuf,
    /// `world-report.json`: what the world writes at the end.
    pub world_report: PathBuf,
    /// `target.json`: the target image.
    pub target: PathBuf,
    /// `controller.toml`.
    pub controller: PathBuf,
    /// `camera.toml` (rendered camera).
    pub camera: PathBuf,
    /// The run's folder (the emulated serial robots' links).
    pub dir: PathBuf,
}

impl NodeFiles {
    /// The files in `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            world: dir.join("world.json"),
            world_report: dir.join("world-report.json"),
            target: dir.join("target.json"),
            controller: dir.join("controller.toml"),
            camera: dir.join("camera.toml"),
            dir: dir.to_path_buf(),
        }
    }

    /// `controller-<id>.toml`: camera `id`'s control unit's settings.
    pub fn unit(&self, id: &str) -> PathBuf {
        self.dir.join(format!("controller-{id}.toml"))
    }

    /// `agent-safety.toml`: several cameras, the agents' safety filter's
    /// settings (`robot-agent --safety`).
    pub fn agent_safety(&self) -> PathBuf {
        self.dir.join("agent-safety.toml")
    }

    /// `teleop.toml`: a scripted person's keys (`rendezvous teleop --script`).
    pub fn teleop(&self) -> PathBuf {
        self.dir.join("teleop.toml")
    }

    /// CycloneDDS's configuration of the ROS 2 demo.
    pub fn dds_config(&self) -> PathBuf {
        self.dir.join("cyclonedds.xml")
    }

    /// Where emulated robot `id`'s serial port is linked (`{id}` for a
    /// base station's pattern).
    pub fn serial_link(&self, id: &str) -> PathBuf {
        self.dir.join(format!("robot{id}.tty"))
    }
}

/// A group of nodes `rendezvous up --only` can start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeRole {
    /// The simulated world.
    World,
    /// The camera.
    Camera,
    /// The controller.
    Controller,
    /// One agent per robot.
    Agents,
}

impl NodeRole {
    /// Every group, in start order.
    pub const ALL: [NodeRole; 4] = [
        NodeRole::World,
        NodeRole::Camera,
        NodeRole::Controller,
        NodeRole::Agents,
    ];

    /// The group named `name` (`world`, `camera`, `controller`, `agents`).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            NodeRole::World => "world",
            NodeRole::Camera => "camera",
            NodeRole::Controller => "controller",
            NodeRole::Agents => "agents",
        }
    }
}

/// How a node reaches the others: a client of one router.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connection {
    /// The router's endpoint.
    pub endpoint: String,
    /// The key namespace.
    pub namespace: String,
    /// The node exits (stopping its robot) when its standard input closes.
    pub exit_with_parent: bool,
    /// A lab folder (`rendezvous lab init`): each node connects with its
    /// own client configuration, `<lab>/clients/<node>.json5`.
    pub lab: Option<PathBuf>,
    /// The nodes link to one another directly (Zenoh peers listening on
    /// loopback), the router kept for discovery: a message crosses one
    /// socket instead of two. Same-machine runs only; never with a lab
    /// (its access control is the router's).
    pub peer_links: bool,
}

impl Connection {
    /// The connection flags every node binary takes, for the node named
    /// `node` (`world`, `camera`, `controller`, `agent-3`, `recorder`).
    pub fn args(&self, node: &str) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(lab) = &self.lab {
            a.push("--config".to_string());
            a.push(path(&lab.join("clients").join(format!("{node}.json5"))));
        }
        // A peer listens where `ConnectArgs` puts it by default:
        // tcp/127.0.0.1, a port of its own.
        let mode = if self.peer_links { "peer" } else { "client" };
        a.extend(strings([
            "--mode",
            mode,
            "--connect",
            &self.endpoint,
            "--namespace",
            &self.namespace,
        ]));
        if self.exit_with_parent {
            a.push("--exit-with-parent".into());
        }
        a
    }
}

/// `rendezvous record`: the recorder of a run, writing `out` (MCAP), the
/// robots drawn at `robot_radius_m`, connected as `recorder`.
pub fn recorder_command(out: &Path, robot_radius_m: f64, connection: &Connection) -> NodeCommand {
    let mut args = strings(["record", "--out"]);
    args.push(path(out));
    args.extend(strings(["--robot-radius-m", &robot_radius_m.to_string()]));
    args.extend(connection.args("recorder"));
    NodeCommand {
        name: "recorder".into(),
        role: Role::Operator,
        program: "rendezvous",
        args,
    }
}

/// `rendezvous view`: the live view of a run on 127.0.0.1:`port`, the
/// robots drawn at `robot_radius_m`, connected as the `operator` (it is
/// an operator's console).
pub fn view_command(port: u16, robot_radius_m: f64, connection: &Connection) -> NodeCommand {
    let mut args = strings(["view", "--port", &port.to_string()]);
    args.extend(strings(["--robot-radius-m", &robot_radius_m.to_string()]));
    args.extend(connection.args("operator"));
    NodeCommand {
        name: "view".into(),
        role: Role::Operator,
        program: "rendezvous",
        args,
    }
}

/// How a run's nodes are started.
#[derive(Debug, Clone, PartialEq)]
pub struct Launch {
    /// The clock.
    pub clock: Clock,
    /// Real time: simulated seconds per wall second.
    pub speed: f64,
    /// The connection.
    pub connection: Connection,
}

/// One node's command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeCommand {
    /// Its name in logs (`world`, `camera`, `controller`, `agent-3`).
    pub name: String,
    /// Its role.
    pub role: Role,
    /// The binary.
    pub program: &'static str,
    /// Its arguments.
    pub args: Vec<String>,
}

impl NodeCommand {
    /// The command as one shell line, with `program` at `bin_dir`.
    pub fn shell_line(&self, bin_dir: &Path) -> String {
        let mut out = bin_dir.join(self.program).display().to_string();
        for a in &self.args {
            out.push(' ');
            if a.contains(' ') {
                out.push_str(&format!("'{a}'"));
            } else {
                out.push_str(a);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    fn scenario(name: &str) -> Scenario {
        let path = format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        Scenario::parse(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
    }

    /// `program args...` parsed by that binary's own parser.
    fn parse<P: Parser>(c: &NodeCommand) -> P {
        P::try_parse_from(std::iter::once(c.program.to_string()).chain(c.args.iter().cloned()))
            .unwrap_or_else(|e| panic!("{} {:?}: {e}", c.program, c.args))
    }

    /// Scale-free units (`[target] scale = "free"`): each unit's file has
    /// its landmarks' shape (aspect ratio) and no size, each unit's line
    /// says `--scale-free` and the markers' front offset (its metres for
    /// the agents' floor), each agent keeps the floor, and the world
    /// measures the shape at any size. A scale-free scenario with one
    /// camera is refused by name.
    #[test]
    fn scale_free_units_are_told_no_size() {
        let text = std::fs::read_to_string(format!(
            "{}/../scenarios/two-cameras-scale-free.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        let floored = text.replace("scale = \"free\"\n", "scale = \"free\"\nmin_scale = 0.6\n");
        let scn = Scenario::parse(&floored).expect("parses");
        assert_eq!(
            NodeSettings::from_scenario(&scn)
                .expect("settings")
                .min_scale,
            0.6
        );
        let settings = NodeSettings::from_scenario(&scn).expect("settings");
        for (_, f) in &settings.units {
            assert_eq!(f.rectification.size_m, None);
            assert_eq!(f.rectification.aspect_ratio, Some(0.5 / 0.8));
            assert_eq!(f.validate().expect("valid").control.safety, None);
        }
        // The agents keep the safety floor, in metres from the markers.
        let floor = settings.units_safety().expect("the agents' floor");
        assert_eq!(floor.max_speed_mps, 0.03, "the agents' cap");
        assert_eq!(settings.unit_marker_front_m, Some(0.05));
        assert!(settings.world.convergence.any_size);
        let files = NodeFiles::in_dir(Path::new("/runs/free"));
        let launch = Launch {
            clock: Clock::Lockstep,
            speed: 1.0,
            connection: Connection {
                peer_links: false,
                endpoint: "tcp/127.0.0.1:7447".into(),
                namespace: "rendezvous/free".into(),
                exit_with_parent: true,
                lab: None,
            },
        };
        let plan = settings.commands(&files, &launch, &NodeRole::ALL);
        let mut units = 0;
        for c in &plan {
            match c.program {
                "controller-node" => {
                    let controller_node::cli::Command::Run {
                        scale_free,
                        min_scale,
                        marker_front_m,
                        ..
                    } = parse::<controller_node::cli::Cli>(c).command
                    else {
                        panic!("not run: {:?}", c.args);
                    };
                    assert!(scale_free, "{:?}", c.args);
                    assert_eq!(min_scale, Some(scn.target.min_scale.expect("set")));
                    assert_eq!(marker_front_m, Some(0.05));
                    units += 1;
                }
                "robot-agent" => assert_eq!(
                    parse::<robot_agent::cli::Cli>(c).safety.as_deref(),
                    Some(files.agent_safety().as_path())
                ),
                _ => {}
            }
        }
        assert_eq!(units, 2);
        // Without the floor, no --min-scale.
        let bare = NodeSettings::from_scenario(&scenario("two-cameras-scale-free.toml")).unwrap();
        for c in bare.commands(&files, &launch, &NodeRole::ALL) {
            if c.program == "controller-node" {
                assert!(c.args.contains(&"--scale-free".to_string()));
                assert!(!c.args.contains(&"--min-scale".to_string()));
            }
        }
        let bad = text.replace("scale = \"free\"\n", "scale = \"free\"\nmin_scale = -1.0\n");
        let e = Scenario::parse(&bad).expect_err("negative").to_string();
        assert!(e.contains("target.min_scale"), "{e}");
        let metric = text.replace("scale = \"free\"\n", "min_scale = 0.5\n");
        let e = Scenario::parse(&metric).expect_err("metric").to_string();
        assert!(
            e.contains("target.min_scale") && e.contains("free size"),
            "{e}"
        );
        // The filter off: no floor, no markers, no agents' file.
        let off = format!("{text}\n[controller.safety]\nenabled = false\n");
        let off = NodeSettings::from_scenario(&Scenario::parse(&off).unwrap()).unwrap();
        assert!(off.units_safety().is_none());
        for c in off.commands(&files, &launch, &NodeRole::ALL) {
            assert!(
                !c.args.contains(&"--marker-front-m".to_string()),
                "{:?}",
                c.args
            );
            assert!(!c.args.contains(&"--safety".to_string()), "{:?}", c.args);
        }
        let start = text.find("[[cameras]]").unwrap();
        let end = text.find("[convergence]").unwrap();
        let one = format!("{}{}", &text[..start], &text[end..]);
        let e = Scenario::parse(&one).expect_err("one camera").to_string();
        assert!(
            e.contains("target.scale") && e.contains("several cameras"),
            "{e}"
        );
        // A dwell time reaches each unit's file; with one camera it is
        // refused by name.
        let dwell = format!("{text}\n[controller.unit]\ndwell_s = 5.0\n");
        let settings = NodeSettings::from_scenario(&Scenario::parse(&dwell).unwrap()).unwrap();
        for (_, f) in &settings.units {
            assert_eq!(f.validate().expect("valid").unit_dwell_s, 5.0);
        }
        let one = format!(
            "{}\n[controller.unit]\ndwell_s = 5.0\n",
            std::fs::read_to_string(format!(
                "{}/../scenarios/fig5.toml",
                env!("CARGO_MANIFEST_DIR")
            ))
            .unwrap()
        );
        let e = Scenario::parse(&one).expect_err("one camera").to_string();
        assert!(e.contains("controller.unit.dwell_s"), "{e}");
        // The metric scenario's units still get their landmarks' size.
        let metric = NodeSettings::from_scenario(&scenario("two-cameras.toml")).expect("settings");
        assert!(metric
            .units
            .iter()
            .all(|(_, f)| f.rectification.size_m.is_some()));
        assert!(!metric.world.convergence.any_size);
    }

    /// Several cameras: a camera node and a control unit per camera, each
    /// by its id, the cameras' noise seeds their own, each unit's file
    /// with its camera's landmarks; no centralised controller, no camera
    /// without an id. The lines parse with the binaries' own parsers.
    #[test]
    fn several_cameras_have_a_camera_node_and_a_unit_each() {
        let scn = scenario("two-cameras.toml");
        let settings = NodeSettings::from_scenario(&scn).expect("settings");
        let ids: Vec<&str> = settings.units.iter().map(|(id, _)| id.as_str()).collect();
        assert_eq!(ids, ["left", "right"]);
        assert_eq!(
            settings.units[0].1.rectification.landmark_ids,
            [100, 101, 102, 103]
        );
        assert_eq!(
            settings.units[1].1.rectification.landmark_ids,
            [110, 111, 112, 113]
        );
        assert_eq!(settings.units[1].1.rectification.size_m, Some([0.5, 0.8]));
        let files = NodeFiles::in_dir(Path::new("/runs/run 2"));
        let launch = Launch {
            clock: Clock::Realtime,
            speed: 1.0,
            connection: Connection {
                peer_links: false,
                endpoint: "tcp/127.0.0.1:7447".into(),
                namespace: "rendezvous/t8".into(),
                exit_with_parent: true,
                lab: None,
            },
        };
        let plan = settings.commands(&files, &launch, &NodeRole::ALL);
        let names: Vec<&str> = plan.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "world",
                "camera-left",
                "camera-right",
                "unit-left",
                "unit-right",
                "agent-1",
                "agent-2",
                "agent-3",
                "agent-4"
            ]
        );
        let mut seeds = Vec::new();
        for c in &plan {
            match c.program {
                "camera-node" => {
                    let camera_node::cli::Command::Virtual {
                        camera_id, seed, ..
                    } = parse::<camera_node::cli::Cli>(c).command
                    else {
                        panic!("not virtual: {:?}", c.args);
                    };
                    assert_eq!(c.name, format!("camera-{camera_id}"));
                    seeds.push(seed);
                }
                "controller-node" => {
                    let controller_node::cli::Command::Run {
                        camera,
                        settings: file,
                        ..
                    } = parse::<controller_node::cli::Cli>(c).command
                    else {
                        panic!("not run: {:?}", c.args);
                    };
                    let camera = camera.expect("a unit");
                    assert_eq!(c.name, format!("unit-{camera}"));
                    assert_eq!(file, Some(files.unit(&camera)));
                }
                _ => {}
            }
        }
        assert_eq!(seeds, [scn.seed, scn.seed + 1]);
        // Real time: the agents wait for no unit. Lockstep: each agent
        // waits for both units' views of every frame.
        let units_of = |plan: &[NodeCommand]| -> Vec<Vec<String>> {
            plan.iter()
                .filter(|c| c.program == "robot-agent")
                .map(|c| parse::<robot_agent::cli::Cli>(c).lockstep_units)
                .collect()
        };
        assert!(units_of(&plan).iter().all(Vec::is_empty));
        let lockstep = Launch {
            clock: Clock::Lockstep,
            ..launch
        };
        let plan = settings.commands(&files, &lockstep, &NodeRole::ALL);
        assert_eq!(units_of(&plan), vec![vec!["left", "right"]; 4]);
        // The units' filter is on (metric landmarks, `[safety]` left at
        // its default): each agent filters its own command by the first
        // unit's settings.
        let resolved = settings.units_safety().expect("on");
        assert_eq!(resolved.max_speed_mps, 0.03, "the agents' cap");
        let file = files.agent_safety();
        for c in plan.iter().filter(|c| c.program == "robot-agent") {
            assert_eq!(
                parse::<robot_agent::cli::Cli>(c).safety.as_deref(),
                Some(file.as_path())
            );
        }
        // The world knows both cameras and both sets of landmarks.
        let ids: Vec<&str> = settings
            .world
            .cameras
            .iter()
            .map(|c| c.id.as_str())
            .collect();
        assert_eq!(ids, ["left", "right"]);
        let more: Vec<u32> = settings.world.more_landmarks.iter().map(|l| l.0).collect();
        assert_eq!(more, [110, 111, 112, 113]);
        // What several cameras do not do yet is refused by name.
        let text = std::fs::read_to_string(format!(
            "{}/../scenarios/two-cameras.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        // The rendered camera: every camera's file maps both sets of
        // landmarks, the other camera's on the markers below 46; a robot
        // numbered onto one of those markers is refused with the bound.
        let rendered = text.replacen(
            "[camera]\n",
            "[camera]\nmode = \"rendered\"\nrender = { robot_marker_m = 0.08, landmark_marker_m = 0.10 }\n",
            1,
        );
        let scn = Scenario::parse(&rendered).expect("rendered, two cameras");
        assert_eq!(
            rendered_landmark_markers(&scn),
            (42, vec![(45, 110), (44, 111), (43, 112), (42, 113)])
        );
        let config = camera_node::markers::MarkerConfig::from_toml(&camera_file(&scn))
            .expect("a valid camera file");
        for (marker, landmark) in [(46, 100), (49, 103), (45, 110), (42, 113)] {
            assert_eq!(
                config.role(marker),
                Some(camera_node::MarkerRole::Landmark(landmark))
            );
        }
        assert_eq!(config.role(41), Some(camera_node::MarkerRole::Robot(41)));
        let e = Scenario::parse(&rendered.replace("ids = [1, 2, 3, 4]", "ids = [1, 2, 3, 42]"))
            .expect_err("robot 42 has no marker")
            .to_string();
        assert!(e.contains("robots.ids") && e.contains("below 42"), "{e}");
        {
            let (extra, field) = ("[agent]\nbase_station = true", "agent.base_station");
            let (section, line) = extra.split_once('\n').unwrap();
            let changed =
                text.replacen(&format!("{section}\n"), &format!("{section}\n{line}\n"), 1);
            let e = Scenario::parse(&changed).expect_err(field).to_string();
            assert!(e.contains(field) && e.contains("several cameras"), "{e}");
        }
        let same = text.replace("id = \"right\"", "id = \"left\"");
        let e = Scenario::parse(&same)
            .expect_err("one id twice")
            .to_string();
        assert!(e.contains("cameras.id"), "{e}");
    }

    /// Every command line the launcher builds (both clocks, per-robot
    /// agents and a base station, a lab or none, the virtual and the
    /// rendered camera) parses with its binary's own clap parser, and says
    /// what the settings say.
    #[test]
    fn every_node_command_line_parses_with_its_binarys_own_parser() {
        let files = NodeFiles::in_dir(Path::new("/runs/run 1"));
        let (mut parsed, mut expected) = (0, 0);
        for (name, base_station, clock, lab) in [
            ("fig5.toml", false, Clock::Lockstep, None),
            (
                "fig6.toml",
                true,
                Clock::Realtime,
                Some(PathBuf::from("/labs/lab 1")),
            ),
            ("fig5-rendered.toml", false, Clock::Realtime, None),
        ] {
            let mut settings = NodeSettings::from_scenario(&scenario(name)).expect("settings");
            settings.base_station = base_station;
            expected += 3 + if base_station {
                1
            } else {
                settings.agents.len()
            };
            let launch = Launch {
                clock,
                speed: 2.5,
                connection: Connection {
                    peer_links: false,
                    endpoint: "unixsock-stream//tmp/r 1.sock".into(),
                    namespace: "rendezvous/t7".into(),
                    exit_with_parent: true,
                    lab: lab.clone(),
                },
            };
            let config = |node: &str| {
                lab.as_ref()
                    .map(|l| l.join(format!("clients/{node}.json5")))
            };
            for c in settings.commands(&files, &launch, &NodeRole::ALL) {
                match c.program {
                    "sim-world" => {
                        let sim_world::cli::Command::Run {
                            setup,
                            clock: k,
                            speed,
                            summary_out,
                            exit_with_parent,
                            connect,
                            ..
                        } = parse::<sim_world::cli::Cli>(&c).command;
                        assert_eq!((setup, k, speed), (files.world.clone(), clock, 2.5));
                        assert_eq!(summary_out, Some(files.world_report.clone()));
                        assert!(exit_with_parent);
                        assert_eq!(connect.namespace, "rendezvous/t7");
                        assert_eq!(
                            connect.connect,
                            vec!["unixsock-stream//tmp/r 1.sock".to_string()]
                        );
                        assert_eq!(connect.zenoh_config, config("world"));
                    }
                    "controller-node" => {
                        let controller_node::cli::Command::Run {
                            target,
                            settings: file,
                            clock: k,
                            command_valid_ms,
                            connect,
                            ..
                        } = parse::<controller_node::cli::Cli>(&c).command
                        else {
                            panic!("not run: {:?}", c.args);
                        };
                        assert_eq!(
                            (target, file, k),
                            (files.target.clone(), Some(files.controller.clone()), clock)
                        );
                        assert_eq!(command_valid_ms, settings.command_valid_ms);
                        assert_eq!(connect.zenoh_config, config("controller"));
                    }
                    "camera-node" => {
                        let has_rendered = camera_node::cli::Cli::command()
                            .find_subcommand("rendered")
                            .is_some();
                        match &settings.camera {
                            CameraSettings::Virtual(v) => {
                                let camera_node::cli::Command::Virtual {
                                    noise_px,
                                    dropout,
                                    seed,
                                    lockstep,
                                    connect,
                                    ..
                                } = parse::<camera_node::cli::Cli>(&c).command
                                else {
                                    panic!("not virtual: {:?}", c.args);
                                };
                                assert_eq!(
                                    (noise_px, dropout, seed),
                                    (v.noise_px, v.dropout, v.seed)
                                );
                                assert_eq!(lockstep, clock == Clock::Lockstep);
                                assert_eq!(connect.zenoh_config, config("camera"));
                            }
                            // The OpenCV build's subcommand (the test
                            // command builds every feature).
                            CameraSettings::Rendered(_) if !has_rendered => continue,
                            CameraSettings::Rendered(r) => {
                                let cli = parse::<camera_node::cli::Cli>(&c);
                                assert!(
                                    format!("{cli:?}")
                                        .contains(&format!("blur_px: {:?}", r.blur_px)),
                                    "{cli:?}"
                                );
                                assert!(
                                    format!("{cli:?}").contains(&format!("{:?}", files.camera)),
                                    "{cli:?}"
                                );
                            }
                        }
                    }
                    "robot-agent" => {
                        let cli = parse::<robot_agent::cli::Cli>(&c);
                        let want: Vec<RobotId> = match base_station {
                            true => settings.agents.iter().map(|a| a.id).collect(),
                            false => vec![c
                                .name
                                .trim_start_matches("agent-")
                                .parse()
                                .expect("agent-<id>")],
                        };
                        assert_eq!(cli.robots(), want);
                        let a = settings
                            .agents
                            .iter()
                            .find(|a| a.id == want[0])
                            .expect("its settings");
                        assert_eq!((cli.clock, cli.watchdog_ms), (clock, a.watchdog_ms));
                        assert_eq!(cli.max_linear_mps, a.max_linear_mps);
                        assert_eq!(cli.require_operator, a.require_operator);
                        assert_eq!(cli.connect.zenoh_config, config(&c.name));
                    }
                    other => panic!("unknown program {other}"),
                }
                parsed += 1;
            }
        }
        assert_eq!(parsed, expected);
    }
}
