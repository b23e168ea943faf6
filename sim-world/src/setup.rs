//! What the world node needs to run, and nothing more: the robots' initial
//! and target floor poses (the target only for the ground-truth measures),
//! the landmarks, the camera's path and frame schedule, the physics and
//! what counts as converged. A scenario (the `system` crate) builds one;
//! `rendezvous up` writes it as `world.json` for `sim-world run --setup`.
//! Gains, detector noise and agent limits are other nodes' settings and do
//! not appear here.

use protocol::{LandmarkId, RobotPose};
use serde::{Deserialize, Serialize};

use crate::motion::{Aim, FocalSchedule, IntrinsicsSpec, Motion};
use crate::travel::TravelSpec;
use crate::world::Chassis;

/// A setup problem, naming the field.
pub type SetupError = protocol::ConfigError;

fn invalid(field: &'static str, problem: impl Into<String>) -> SetupError {
    SetupError::Invalid {
        field,
        problem: problem.into(),
    }
}

/// Checks that `v` is a positive finite number.
pub fn check_positive(field: &'static str, v: f64) -> Result<(), SetupError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(
            field,
            format!("must be a positive number, got {v}"),
        ))
    }
}

/// Checks that `v` is zero or a positive finite number.
pub fn check_non_negative(field: &'static str, v: f64) -> Result<(), SetupError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("must be zero or positive, got {v}")))
    }
}

/// `[world]` of a scenario: the physics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldSpec {
    /// Robot disk radius, metres.
    pub robot_radius_m: f64,
    /// Actuator lag time constant, seconds.
    pub actuator_lag_s: Option<f64>,
    /// Walls `[[x_min, y_min], [x_max, y_max]]`.
    pub boundary: Option<[[f64; 2]; 2]>,
}

impl Default for WorldSpec {
    /// Khepera III disks (6.5 cm), no lag, no walls.
    fn default() -> Self {
        Self {
            robot_radius_m: 0.065,
            actuator_lag_s: None,
            boundary: None,
        }
    }
}

/// `[convergence]`: when a run counts as converged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConvergenceSpec {
    /// Ground-truth formation error below this, percent of the target's RMS radius.
    pub formation_error_percent: f64,
    /// Relative headings within this, degrees.
    pub heading_error_deg: f64,
    /// Both held for this long, seconds.
    pub hold_s: f64,
    /// Stop the run once converged (else run for the whole duration).
    pub stop_when_converged: bool,
    /// Identical robots (the controller's free assignment): every measure
    /// pairs the robots with the places that fit them best
    /// ([`crate::metrics::matched_target`]), not by id.
    pub unlabelled: bool,
    /// The formation's size is free (scale-free units, Aranda et al.,
    /// IEEE TCST 2019): the formation error is the shape's, after the
    /// best similarity ([`crate::metrics::similarity_error_percent`]).
    pub any_size: bool,
}

impl Default for ConvergenceSpec {
    fn default() -> Self {
        Self {
            formation_error_percent: 0.5,
            heading_error_deg: 1.0,
            hold_s: 2.0,
            stop_when_converged: true,
            unlabelled: false,
            any_size: false,
        }
    }
}

/// The camera as the world moves it: its path, aim, intrinsics over time,
/// and when frames are taken and handed on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraRigSpec {
    /// Frames per second.
    pub fps: f64,
    /// Capture-to-controller delay, seconds: in lockstep the world applies
    /// a frame's answers this long after the frame (real time has its own).
    pub latency_s: f64,
    /// The path.
    pub motion: Motion,
    /// Where it looks.
    pub aim: Aim,
    /// Its intrinsics over time.
    pub intrinsics: IntrinsicsSpec,
}

/// Everything the world node runs from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSetup {
    /// The run's name (the scenario's).
    pub name: String,
    /// Longest simulated time, seconds.
    pub duration_s: f64,
    /// Integration step, seconds.
    pub dt_s: f64,
    /// The robots at t = 0, in id order of the run.
    pub robots: Vec<RobotPose>,
    /// The target formation on the floor, paired with `robots` by index
    /// (for the ground-truth measures only).
    pub target: Vec<RobotPose>,
    /// The landmarks, counter-clockwise.
    pub landmarks: [(LandmarkId, [f64; 2]); 4],
    /// The camera.
    pub camera: CameraRigSpec,
    /// The robots' chassis.
    pub chassis: Chassis,
    /// The physics.
    pub world: WorldSpec,
    /// What counts as converged.
    pub convergence: ConvergenceSpec,
    /// A travelling formation's path, for its measures (and convergence
    /// counts only after its end).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub travel: Option<TravelSpec>,
    /// Not a trial: the robots are driven to `target`'s poses themselves
    /// (absolute, on the floor), and the run converges once every robot
    /// is within these bounds of its own, at rest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub positioning: Option<PositioningSpec>,
    /// A leader robot's id (driven by a person or a script, not by the
    /// controller), for its followers' measures ([`crate::leader`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<protocol::RobotId>,
    /// Several cameras (a scenario's `[[cameras]]`): every camera, the
    /// first one `camera`'s path with its id; each frame carries each
    /// one's pose ([`protocol::WorldState::views`]). Empty: one camera.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<NamedCamera>,
    /// The further cameras' own landmarks, beside `landmarks`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub more_landmarks: Vec<(LandmarkId, [f64; 2])>,
}

/// One camera of several: its id and its path (the frame schedule is the
/// first camera's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedCamera {
    /// The camera's id (`camera/<id>/points`).
    pub id: String,
    /// The path.
    pub motion: Motion,
    /// Where it looks.
    pub aim: Aim,
    /// Its intrinsics over time.
    pub intrinsics: IntrinsicsSpec,
    /// Floor points a keep-shared camera keeps in view beside its robots:
    /// its unit's landmarks, without which it cannot rectify its image.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub keep_in_view: Vec<[f64; 2]>,
}

/// When a positioning run has arrived.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositioningSpec {
    /// Every robot's centre within this of its pose, metres ...
    pub position_m: f64,
    /// ... and its heading within this, degrees.
    pub heading_deg: f64,
}

impl WorldSetup {
    /// Parses and validates a `world.json`.
    pub fn parse_json(text: &str) -> Result<Self, SetupError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let setup: WorldSetup = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| SetupError::Syntax(format!("{}: {}", e.path(), e.inner())))?;
        setup.validate()?;
        Ok(setup)
    }

    /// Checks every value that parsing cannot.
    pub fn validate(&self) -> Result<(), SetupError> {
        check_positive("duration_s", self.duration_s)?;
        check_positive("dt_s", self.dt_s)?;
        if self.robots.len() < 2 {
            return Err(invalid("robots", "at least two robots are needed"));
        }
        if self.target.len() != self.robots.len() {
            return Err(invalid(
                "target",
                format!(
                    "{} target poses for {} robots; give one per robot",
                    self.target.len(),
                    self.robots.len()
                ),
            ));
        }
        let mut ids: Vec<_> = self.robots.iter().map(|r| r.id).collect();
        ids.sort_unstable();
        ids.dedup();
        if ids.len() != self.robots.len() {
            return Err(invalid("robots", "robot ids must be distinct"));
        }
        let mut camera_ids: Vec<&str> = self.cameras.iter().map(|c| c.id.as_str()).collect();
        camera_ids.sort_unstable();
        camera_ids.dedup();
        if camera_ids.len() != self.cameras.len() {
            return Err(invalid("cameras", "camera ids must be distinct"));
        }
        if let Some(c) = self
            .cameras
            .iter()
            .find(|c| c.id == "0" || !protocol::keys::valid_chunk(&c.id))
        {
            return Err(invalid(
                "cameras",
                format!(
                    "camera id {:?}: use letters, digits, `-`, `_` or `.` (and not `0`, the centralised controller's)",
                    c.id
                ),
            ));
        }
        // Keep-shared drones (T-RO 2015, Algorithm 1): several cameras,
        // looking straight down.
        let keeping = self
            .cameras
            .iter()
            .map(|c| (c.id.as_str(), &c.motion, &c.aim));
        let first = std::iter::once(("the first", &self.camera.motion, &self.camera.aim));
        for (id, motion, aim) in first.chain(keeping) {
            let Motion::KeepShared {
                min_height_m,
                image_radius_px,
                gain_per_s,
                ..
            } = motion
            else {
                continue;
            };
            if self.cameras.is_empty() {
                return Err(invalid(
                    "camera.motion",
                    "kind = \"keep-shared\" keeps the robots a camera shares with others: it needs [[cameras]]; give the one camera another path (e.g. static)",
                ));
            }
            check_positive("motion.min_height_m", *min_height_m)?;
            check_positive("motion.image_radius_px", *image_radius_px)?;
            check_positive("motion.gain_per_s", *gain_per_s)?;
            if !matches!(aim, Aim::Explicit { tilt_rad, .. } if *tilt_rad == 0.0) {
                return Err(invalid(
                    "cameras.aim",
                    format!("camera {id}: a keep-shared camera looks straight down; give aim = {{ kind = \"explicit\", yaw_rad = 0.0, tilt_rad = 0.0, roll_rad = ... }}"),
                ));
            }
        }
        let mut landmark_ids: Vec<LandmarkId> = self
            .landmarks
            .iter()
            .chain(&self.more_landmarks)
            .map(|l| l.0)
            .collect();
        landmark_ids.sort_unstable();
        landmark_ids.dedup();
        if landmark_ids.len() != 4 + self.more_landmarks.len() {
            return Err(invalid("landmarks", "landmark ids must be distinct"));
        }
        if let Some(l) = self.leader {
            if !self.robots.iter().any(|r| r.id == l) {
                return Err(invalid(
                    "leader",
                    format!("robot {l} is not one of the robots; give one of their ids"),
                ));
            }
        }
        let finite =
            |p: &RobotPose| p.x_m.is_finite() && p.y_m.is_finite() && p.heading_rad.is_finite();
        if !self.robots.iter().chain(&self.target).all(finite) {
            return Err(invalid("robots", "poses must be finite"));
        }
        let c = &self.camera;
        check_positive("camera.fps", c.fps)?;
        check_non_negative("camera.latency_s", c.latency_s)?;
        check_positive(
            "camera.intrinsics.pixel_pitch_um",
            c.intrinsics.pixel_pitch_um,
        )?;
        if let FocalSchedule::Timed(p) = &c.intrinsics.focal_mm {
            if p.is_empty()
                || p.windows(2).any(|w| w[1][0] < w[0][0])
                || p.iter().any(|x| !(x[1] > 0.0))
            {
                return Err(invalid(
                    "camera.intrinsics.focal_mm",
                    "give [[t_s, f_mm], ...] with times increasing and f > 0",
                ));
            }
        } else {
            check_positive("camera.intrinsics.focal_mm", c.intrinsics.focal_mm.at(0.0))?;
        }
        if let Motion::Waypoints { points } = &c.motion {
            if points.is_empty() || points.windows(2).any(|w| !(w[1][0] > w[0][0])) {
                return Err(invalid(
                    "camera.motion.points",
                    "give [[t_s, x, y, z], ...] with times strictly increasing",
                ));
            }
        }
        check_positive("chassis.wheel_base_m", self.chassis.wheel_base_m)?;
        check_positive("chassis.wheel_radius_m", self.chassis.wheel_radius_m)?;
        check_positive("chassis.max_wheel_radps", self.chassis.max_wheel_radps)?;
        check_positive("world.robot_radius_m", self.world.robot_radius_m)?;
        if let Some(l) = self.world.actuator_lag_s {
            check_positive("world.actuator_lag_s", l)?;
        }
        let conv = &self.convergence;
        check_positive(
            "convergence.formation_error_percent",
            conv.formation_error_percent,
        )?;
        check_positive("convergence.heading_error_deg", conv.heading_error_deg)?;
        check_non_negative("convergence.hold_s", conv.hold_s)?;
        Ok(())
    }
}
