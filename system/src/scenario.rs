//! Scenario files (TOML): the robots, the target formation, the landmarks,
//! the camera (path, aim, intrinsics, detector noise), the controller's
//! gains, the agents' limits, the world's physics and what counts as
//! converged. Unknown keys and bad values are errors that name the key.
//! A scenario describes the whole system; [`crate::nodes`] turns it into
//! each node's settings (the world's is [`Scenario::world_setup`]).
//!
//! The target is given as a shape on the floor; the target *image* (the
//! paper defines the target by an image) is made by the virtual camera as a
//! picture of the robots standing in that formation, from the target camera
//! (by default the run's camera at t = 0).

use std::f64::consts::PI;

use camera_node::step::Occlusion;
use controller_node::config::{
    AssignmentMode, FilterSection, GainsSection, GeofenceSection, LimitsSection, MethodName,
    OcclusionSection, SafetySection, SwitchingSection, UnitSection,
};
use controller_node::motion::{MotionKind, MotionSection};
use protocol::{LandmarkId, RobotId, RobotPose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use robot_agent::teleop::{Key, TeleopScript};
use serde::{Deserialize, Serialize};
use sim_world::motion::{Aim, IntrinsicsSpec, Motion};
use sim_world::setup::{check_non_negative, check_positive, CameraRigSpec};
use sim_world::travel::{ReferencePath, TravelSpec};
use sim_world::world::Chassis;
use sim_world::{ConvergenceSpec, PositioningSpec, WorldSetup, WorldSpec};

/// A scenario problem, naming the key.
pub type ScenarioError = protocol::ConfigError;

fn invalid(key: &'static str, problem: impl Into<String>) -> ScenarioError {
    ScenarioError::invalid(key, problem)
}

/// A seeded random layout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomLayout {
    /// `[[x_min, y_min], [x_max, y_max]]`, metres.
    pub area: [[f64; 2]; 2],
    /// Smallest distance between two robots' centres, metres.
    pub min_spacing_m: f64,
    /// Seed; the scenario's seed when absent.
    #[serde(default)]
    pub seed: Option<u64>,
}

/// `[robots]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotsSpec {
    /// Robot ids.
    pub ids: Vec<RobotId>,
    /// Initial `[x, y, heading]` per robot (metres, radians from +y).
    #[serde(default)]
    pub poses: Option<Vec<[f64; 3]>>,
    /// Or a seeded random layout.
    #[serde(default)]
    pub random: Option<RandomLayout>,
    /// Start poses, `[x, y, heading]` per robot on the landmark frame
    /// (metres from landmark `c0`, radians from `+y`): a trial starts
    /// there (the simulated world places the robots there), and
    /// `rendezvous start` drives the robots there from `poses` or
    /// `random` (real robots: from wherever they are).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Vec<[f64; 3]>>,
}

/// A target formation's shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// Robots evenly spaced along a square's perimeter from a corner.
    Square,
    /// Robots evenly spaced along an equilateral triangle's perimeter.
    Triangle,
    /// Robots evenly spaced on a segment.
    Line,
    /// Robots evenly spaced on a circle.
    Circle,
    /// Floor points given one by one.
    Custom,
}

/// Optional camera that takes the target image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct TargetCameraSpec {
    /// Path; the run camera's when absent.
    #[serde(default)]
    pub motion: Option<Motion>,
    /// Aim; the run camera's when absent.
    #[serde(default)]
    pub aim: Option<Aim>,
    /// Intrinsics; the run camera's when absent.
    #[serde(default)]
    pub intrinsics: Option<IntrinsicsSpec>,
    /// Time along its path at which the picture is taken, seconds.
    #[serde(default)]
    pub time_s: f64,
}

/// `[target]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetSpec {
    /// The shape.
    pub shape: Shape,
    /// Side (square, triangle), length (line) or diameter (circle), metres.
    #[serde(default)]
    pub size_m: Option<f64>,
    /// Centre on the floor, metres.
    #[serde(default)]
    pub centre: [f64; 2],
    /// Rotation of the shape, radians, counter-clockwise.
    #[serde(default)]
    pub rotation_rad: f64,
    /// Every robot's heading in the target, radians from +y.
    #[serde(default)]
    pub heading_rad: f64,
    /// Custom shape: `[x, y, heading]` per robot.
    #[serde(default)]
    pub points: Option<Vec<[f64; 3]>>,
    /// Pixel noise of the target image, standard deviation.
    #[serde(default)]
    pub noise_px: f64,
    /// The camera that takes the target image.
    #[serde(default)]
    pub camera: TargetCameraSpec,
    /// `[target.motion]`: the formation travels along a path once formed
    /// (the controller's `[motion]`, [`controller_node::motion`]), on the
    /// landmark frame (the floor frame less `landmarks.origin`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionSection>,
    /// A leader robot's id: driven by a person or a program (in a
    /// simulated run, `[teleop]`'s keys), never by the controller; the
    /// others keep their places around it (the controller's `[leader]`,
    /// [`controller_node::leader`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<RobotId>,
    /// `metric` (default): the formation has the target's size. `free`
    /// (several cameras only): scale-free control units (Aranda et al.,
    /// IEEE TCST 27(4), 2019): the formation's size is free, each unit
    /// rectifies by its landmarks' shape alone (their size is not given
    /// it), the robots rescale their units' vectors by the distances the
    /// units tell them, and the run converges on the shape (the error
    /// after the best similarity). The safety filter needs metres: off.
    #[serde(default, skip_serializing_if = "is_default_scale")]
    pub scale: TargetScale,
    /// With `scale = "free"`: the formation is never made smaller than
    /// this many times the target (a floor on each unit's fitted scale,
    /// `controller-node run --min-scale`); absent: no floor (the paper's
    /// method, whose formation shrinks while its shape is off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_scale: Option<f64>,
}

/// `[target] scale`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TargetScale {
    /// The formation has the target's size.
    #[default]
    Metric,
    /// Its size is free (scale-free units).
    Free,
}

fn is_default_scale(s: &TargetScale) -> bool {
    *s == TargetScale::Metric
}

/// `[teleop]`: the keys a scripted person presses to drive the leader
/// (`target.leader`), a test's stand-in for `rendezvous teleop`
/// ([`robot_agent::teleop`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopSpec {
    /// `[time_s, key]` in order: key one of "up", "down", "left",
    /// "right", "stop".
    pub keys: Vec<(f64, Key)>,
    /// Linear step per key, m/s (default 0.01).
    #[serde(default = "default_linear_step")]
    pub linear_step_mps: f64,
    /// Turn-rate step per key, rad/s (default 0.05).
    #[serde(default = "default_angular_step")]
    pub angular_step_radps: f64,
}

fn default_linear_step() -> f64 {
    robot_agent::teleop::DEFAULT_LINEAR_STEP_MPS
}

fn default_angular_step() -> f64 {
    robot_agent::teleop::DEFAULT_ANGULAR_STEP_RADPS
}

/// `[landmarks]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandmarksSpec {
    /// Ids at the corners, counter-clockwise seen from above.
    #[serde(default = "default_landmark_ids")]
    pub ids: [LandmarkId; 4],
    /// `[|c0 c1|, |c1 c2|]`, metres.
    pub size_m: [f64; 2],
    /// Floor position of corner c0, metres.
    #[serde(default)]
    pub origin: [f64; 2],
}

fn default_landmark_ids() -> [LandmarkId; 4] {
    [100, 101, 102, 103]
}

/// `[camera]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Its id (`camera/<id>/points`); with several cameras, also its
    /// control unit's.
    #[serde(default = "default_camera_id")]
    pub id: String,
    /// Frames per second.
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Capture-to-controller delay, seconds.
    #[serde(default)]
    pub latency_s: f64,
    /// Pixel noise standard deviation.
    #[serde(default)]
    pub noise_px: f64,
    /// Per-detection dropout probability.
    #[serde(default)]
    pub dropout: f64,
    /// Probability that a whole frame of the virtual camera is lost
    /// (nothing detected in it), e.g. 0.3.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub frame_loss: f64,
    /// The camera's path.
    pub motion: Motion,
    /// Where it looks.
    pub aim: Aim,
    /// Its intrinsics over time.
    #[serde(default)]
    pub intrinsics: IntrinsicsSpec,
    /// `virtual`: the true projection of the markers' points (with
    /// `noise_px`); `rendered`: synthetic images through the ArUco detector
    /// (needs the `opencv` build).
    #[serde(default)]
    pub mode: CameraMode,
    /// Image synthesis for `mode = "rendered"`.
    #[serde(default)]
    pub render: RenderSpec,
    /// Robots hidden from the virtual camera for a while:
    /// `occlusions = [{ robot = 2, from_s = 30.0, to_s = 32.0 }]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub occlusions: Vec<Occlusion>,
}

fn default_camera_id() -> String {
    "cam0".to_string()
}

/// `[[cameras]]`: a further camera of a run with several (T-RO 2015),
/// each with its own control unit. It shares `[camera]`'s frame rate,
/// detector and mode; its field of view is its image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FurtherCameraSpec {
    /// Its id (`camera/<id>/points`, its unit's `robot/<r>/motion/<id>`).
    pub id: String,
    /// Its path.
    pub motion: Motion,
    /// Where it looks.
    pub aim: Aim,
    /// Its intrinsics over time.
    #[serde(default)]
    pub intrinsics: IntrinsicsSpec,
    /// The four landmarks its unit rectifies with; `[landmarks]` when
    /// absent (shared, where both cameras see them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub landmarks: Option<LandmarksSpec>,
}

/// How the simulated camera makes its observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CameraMode {
    /// Project the ground truth.
    #[default]
    Virtual,
    /// Render frames and detect their markers.
    Rendered,
}

/// `[camera.render]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSpec {
    /// Robot marker side (black square), metres.
    pub robot_marker_m: f64,
    /// Landmark marker side, metres.
    pub landmark_marker_m: f64,
    /// Gaussian blur, pixels.
    pub blur_px: f64,
    /// Pixel noise, grey levels.
    pub noise: f64,
    /// Brightness change amplitude in [0, 1).
    pub lighting: f64,
}

impl Default for RenderSpec {
    /// 8 cm robot markers, 10 cm landmark markers, sharp and clean.
    fn default() -> Self {
        Self {
            robot_marker_m: 0.08,
            landmark_marker_m: 0.10,
            blur_px: 0.0,
            noise: 0.0,
            lighting: 0.0,
        }
    }
}

fn default_fps() -> f64 {
    10.0
}

/// `[marker]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerSpec {
    /// Marker height above the floor, metres.
    pub height_m: f64,
    /// Front point distance ahead of the centre, metres.
    pub front_offset_m: f64,
}

impl Default for MarkerSpec {
    fn default() -> Self {
        Self {
            height_m: 0.0,
            front_offset_m: 0.05,
        }
    }
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerSpec {
    /// Rectification route.
    pub method: MethodName,
    /// `"fixed"` (each robot its own place, the paper's) or `"free"`
    /// (identical robots: places re-assigned to the least sum of squared
    /// distances; the world's measures then pair robots and places the
    /// same way, `[convergence] unlabelled`).
    pub assignment: AssignmentMode,
    /// Gains.
    pub gains: GainsSection,
    /// Limits applied by the controller (the agents clamp too).
    pub limits: LimitsSection,
    /// Step switching.
    pub switching: SwitchingSection,
    /// `[controller.safety]`: the collision-avoidance filter (on by
    /// default; the robot radius defaults to the world's, the speed bound
    /// to the agents' `max_linear_mps`).
    pub safety: SafetySection,
    /// `[controller.occlusion]`: how long a robot not seen keeps its command.
    pub occlusion: OcclusionSection,
    /// `[controller.filter]`: temporal filtering of the measurements (on
    /// by default; the speed caps it predicts with are the agents').
    pub filter: FilterSection,
    /// `[controller.geofence]`: a robot seen outside the arena is stopped
    /// (off by default).
    pub geofence: GeofenceSection,
    /// `[controller.unit]`: several cameras, each unit's own settings
    /// (`dwell_s`: the least time between two changes of the robots it
    /// drives).
    pub unit: UnitSection,
}

/// `[agent]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSpec {
    /// Watchdog timeout, milliseconds.
    pub watchdog_ms: f64,
    /// How long a command stays valid, milliseconds.
    pub command_valid_ms: f64,
    /// Largest |v|, m/s.
    pub max_linear_mps: Option<f64>,
    /// Largest |omega|, rad/s.
    pub max_angular_radps: Option<f64>,
    /// One agent process for all the robots (`robot-agent --ids`), as a
    /// base station serves robots that share a radio or a serial link.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub base_station: bool,
    /// A dead-man option (`robot-agent --require-operator`): every robot
    /// is held stopped while no operator console (`rendezvous up`,
    /// `rendezvous view`) is alive, and the stop latches when the last one
    /// goes, until `rendezvous resume`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub require_operator: bool,
    /// Where the agents' wheel speeds go: `sim` (the simulated world),
    /// `serial-fake` (the real serial driver, to emulated robot firmware
    /// on pseudo-terminals that moves the simulated robots; real time) or
    /// `ros2-fake` (the real ROS 2 bridge driver, through the real
    /// `zenoh-bridge-ros2dds` to CycloneDDS robots whose odometry moves
    /// the simulated robots; real time; `scripts/ros2-fake.sh` builds them).
    #[serde(skip_serializing_if = "AgentDriver::is_sim")]
    pub driver: AgentDriver,
    /// The `serial-fake` robots' protocol: `epuck` (default) or `khepera3`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub protocol: Option<robot_agent::serial::SerialProtocol>,
}

/// `[agent] driver`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AgentDriver {
    /// The agents drive the simulated robots directly.
    #[default]
    Sim,
    /// The agents' serial driver, to `robot-agent fake-firmware` processes.
    SerialFake,
    /// The agents' ROS 2 bridge driver, through `ros2dds-bridge` to
    /// `ros2-fake-robot` (CycloneDDS) and back by `robot-agent
    /// fake-ros2-wheels`.
    Ros2Fake,
}

impl AgentDriver {
    fn is_sim(&self) -> bool {
        *self == AgentDriver::Sim
    }
}

impl Default for AgentSpec {
    /// 250 ms watchdog, 500 ms validity, 3 cm/s (the paper's cap).
    fn default() -> Self {
        Self {
            watchdog_ms: 250.0,
            command_valid_ms: 500.0,
            max_linear_mps: Some(0.03),
            max_angular_radps: None,
            base_station: false,
            require_operator: false,
            driver: AgentDriver::Sim,
            protocol: None,
        }
    }
}

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for run directories.
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// Longest simulated time, seconds.
    pub duration_s: f64,
    /// World integration step, seconds.
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Master seed (layout, camera noise).
    #[serde(default)]
    pub seed: u64,
    /// `[robots]`.
    pub robots: RobotsSpec,
    /// `[target]`.
    pub target: TargetSpec,
    /// `[landmarks]`.
    pub landmarks: LandmarksSpec,
    /// `[camera]`.
    pub camera: CameraSpec,
    /// `[[cameras]]`: further cameras; with any, every camera (the first
    /// `[camera]`, with `[landmarks]`) has a control unit of its own and
    /// the robots sum the units' vectors (T-RO 2015).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<FurtherCameraSpec>,
    /// `[marker]`.
    #[serde(default)]
    pub marker: MarkerSpec,
    /// `[controller]`.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// `[agent]`.
    #[serde(default)]
    pub agent: AgentSpec,
    /// `[world]`.
    #[serde(default)]
    pub world: WorldSpec,
    /// `[convergence]`.
    #[serde(default)]
    pub convergence: ConvergenceSpec,
    /// `[teleop]`: the scripted keys that drive `target.leader`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub teleop: Option<TeleopSpec>,
    /// Not a trial: the robots are driven from `robots.poses` (or
    /// `random`) to `robots.start` (`rendezvous start`), and the run ends
    /// once every one is there ([`POSITIONED_M`], [`POSITIONED_DEG`]).
    #[serde(skip)]
    pub positioning: bool,
}

/// A positioning run ends when every robot is this close to its start
/// pose (the world's ground truth), metres ...
pub const POSITIONED_M: f64 = 0.02;
/// ... and its heading this close, degrees.
pub const POSITIONED_DEG: f64 = 5.0;

fn default_dt() -> f64 {
    0.01
}

/// Evenly spaced points along a closed polygon's perimeter, from vertex 0.
pub(crate) fn along_perimeter(vertices: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    let m = vertices.len();
    let edge = |i: usize| (vertices[i], vertices[(i + 1) % m]);
    let len = |(a, b): ((f64, f64), (f64, f64))| (b.0 - a.0).hypot(b.1 - a.1);
    let total: f64 = (0..m).map(|i| len(edge(i))).sum();
    (0..n)
        .map(|k| {
            let mut s = total * k as f64 / n as f64;
            for i in 0..m {
                let (a, b) = edge(i);
                let l = len((a, b));
                if s <= l + 1e-12 || i == m - 1 {
                    let f = (s / l).min(1.0);
                    return (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
                }
                s -= l;
            }
            vertices[0]
        })
        .collect()
}

impl Scenario {
    /// A team of `n` robots spread at random over a `side_m` square (at
    /// least `min_spacing_m` apart, half a metre from the sides) driving
    /// to a circle three quarters of its side across, seen by a static
    /// camera 1.5 sides above, for `duration_s` whether or not it
    /// converges: the benchmarks' large teams. Settings the scenario's
    /// own validation refuses come back as its error, not a panic.
    pub fn spread_team(
        n: usize,
        side_m: f64,
        min_spacing_m: f64,
        duration_s: f64,
    ) -> Result<Self, ScenarioError> {
        let ids: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
        let (c, far) = (side_m / 2.0, side_m - 0.5);
        let text = format!(
            r#"
name = "bench-{n}"
duration_s = {duration_s:?}
dt_s = 0.01
seed = 1
[robots]
ids = [{ids}]
random = {{ area = [[0.5, 0.5], [{far:?}, {far:?}]], min_spacing_m = {min_spacing_m:?} }}
[target]
shape = "circle"
size_m = {size:?}
centre = [{c:?}, {c:?}]
[landmarks]
size_m = [{side_m:?}, {side_m:?}]
[camera]
fps = 10.0
motion = {{ kind = "static", position = [{c:?}, {y:?}, {h:?}] }}
aim = {{ kind = "look-at", point = [{c:?}, {c:?}, 0.0] }}
intrinsics = {{ focal_mm = 4.0 }}
[convergence]
stop_when_converged = false
"#,
            ids = ids.join(", "),
            size = 0.75 * side_m,
            y = c - 1.0,
            h = 1.5 * side_m,
        );
        Self::parse(&text)
    }

    /// Parses and validates TOML text.
    pub fn parse(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Syntax(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every value that parsing cannot.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        check_positive("duration_s", self.duration_s)?;
        let r = &self.camera.render;
        check_positive("camera.render.robot_marker_m", r.robot_marker_m)?;
        check_positive("camera.render.landmark_marker_m", r.landmark_marker_m)?;
        for (field, v) in [
            ("camera.render.blur_px", r.blur_px),
            ("camera.render.noise", r.noise),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(field, "must be zero or positive"));
            }
        }
        if !(0.0..1.0).contains(&r.lighting) {
            return Err(invalid("camera.render.lighting", "must be in [0, 1)"));
        }
        check_positive("dt_s", self.dt_s)?;
        let n = self.robots.ids.len();
        if n < 2 {
            return Err(invalid("robots.ids", "at least two robots are needed"));
        }
        let mut ids = self.robots.ids.clone();
        ids.sort_unstable();
        ids.dedup();
        if ids.len() != n {
            return Err(invalid("robots.ids", "ids must be distinct"));
        }
        match (&self.robots.poses, &self.robots.random) {
            (Some(p), None) if p.len() == n => {
                if p.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(invalid("robots.poses", "values must be finite"));
                }
            }
            (Some(p), None) => {
                return Err(invalid(
                    "robots.poses",
                    format!(
                        "{} poses for {n} ids; give one [x, y, heading] per id",
                        p.len()
                    ),
                ))
            }
            (None, Some(r)) => {
                check_positive("robots.random.min_spacing_m", r.min_spacing_m)?;
                let [[x0, y0], [x1, y1]] = r.area;
                if !(x1 > x0 && y1 > y0) {
                    return Err(invalid(
                        "robots.random.area",
                        "give [[x_min, y_min], [x_max, y_max]] with max > min",
                    ));
                }
            }
            _ => {
                return Err(invalid(
                    "robots",
                    "give exactly one of `poses` and `random`",
                ))
            }
        }
        if let Some(start) = &self.robots.start {
            if start.len() != n {
                return Err(invalid(
                    "robots.start",
                    format!(
                        "{} poses for {n} ids; give one [x, y, heading] per id (landmark frame)",
                        start.len()
                    ),
                ));
            }
            if start.iter().flatten().any(|v| !v.is_finite()) {
                return Err(invalid("robots.start", "values must be finite"));
            }
            let across = 2.0 * self.world.robot_radius_m;
            for (a, p) in start.iter().enumerate() {
                for (b, q) in start.iter().enumerate().skip(a + 1) {
                    let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                    if d < across {
                        return Err(invalid(
                            "robots.start",
                            format!(
                                "robots {} and {} would stand {d:.3} m apart, closer than their \
                                 diameter {across:.3} m: move them apart",
                                self.robots.ids[a], self.robots.ids[b]
                            ),
                        ));
                    }
                }
            }
        }
        match (self.target.leader, &self.teleop) {
            (Some(l), _) if !self.robots.ids.contains(&l) => {
                return Err(invalid(
                    "target.leader",
                    format!("robot {l} is not in robots.ids; give one of their ids"),
                ))
            }
            (Some(_), _) if self.target.motion.is_some() => {
                return Err(invalid(
                    "target.leader",
                    "the formation follows either a path ([target.motion]) or a leader robot: \
                     remove one of them",
                ))
            }
            (None, Some(_)) => {
                return Err(invalid(
                    "teleop",
                    "the keys drive the leader: give target.leader, or remove [teleop]",
                ))
            }
            (_, Some(t)) => {
                check_positive("teleop.linear_step_mps", t.linear_step_mps)?;
                check_positive("teleop.angular_step_radps", t.angular_step_radps)?;
                if let Err(e) = TeleopScript::new(&t.keys) {
                    return Err(invalid("teleop.keys", e.to_string()));
                }
            }
            _ => {}
        }
        if self.positioning && self.robots.start.is_none() {
            return Err(invalid(
                "robots.start",
                "missing: give the start poses to drive the robots to, one [x, y, heading] per id",
            ));
        }
        let t = &self.target;
        match t.shape {
            Shape::Custom => match &t.points {
                Some(p) if p.len() == n => {}
                Some(p) => {
                    return Err(invalid(
                        "target.points",
                        format!("{} points for {n} robots", p.len()),
                    ))
                }
                None => {
                    return Err(invalid(
                        "target.points",
                        "a custom shape needs `points` = [[x, y, heading], ...]",
                    ))
                }
            },
            _ => {
                if t.points.is_some() {
                    return Err(invalid("target.points", "only for shape = \"custom\""));
                }
                check_positive("target.size_m", t.size_m.unwrap_or(f64::NAN))?;
            }
        }
        check_non_negative("target.noise_px", t.noise_px)?;
        check_positive("landmarks.size_m", self.landmarks.size_m[0])?;
        check_positive("landmarks.size_m", self.landmarks.size_m[1])?;
        let mut lids = self.landmarks.ids.to_vec();
        lids.sort_unstable();
        lids.dedup();
        if lids.len() != 4 {
            return Err(invalid("landmarks.ids", "the four ids must differ"));
        }
        let c = &self.camera;
        check_non_negative("camera.noise_px", c.noise_px)?;
        if !(0.0..1.0).contains(&c.dropout) {
            return Err(invalid(
                "camera.dropout",
                format!("must be in [0, 1), got {}", c.dropout),
            ));
        }
        if !(0.0..1.0).contains(&c.frame_loss) {
            return Err(invalid(
                "camera.frame_loss",
                format!("must be in [0, 1), got {}", c.frame_loss),
            ));
        }
        if c.frame_loss > 0.0 && c.mode == CameraMode::Rendered {
            return Err(invalid(
                "camera.frame_loss",
                "frame loss is drawn by the virtual camera; the rendered camera loses what its detector misses",
            ));
        }
        for o in &c.occlusions {
            if !self.robots.ids.contains(&o.robot) {
                return Err(invalid(
                    "camera.occlusions",
                    format!("robot {} is not in robots.ids", o.robot),
                ));
            }
            if !(o.from_s.is_finite() && o.to_s.is_finite() && o.from_s < o.to_s) {
                return Err(invalid(
                    "camera.occlusions",
                    format!("robot {}: from_s must be before to_s", o.robot),
                ));
            }
        }
        if !c.occlusions.is_empty() && c.mode == CameraMode::Rendered {
            return Err(invalid(
                "camera.occlusions",
                "the rendered camera hides robots behind each other by itself; occlusion windows are for the virtual camera",
            ));
        }
        self.validate_cameras()?;
        if c.mode == CameraMode::Rendered {
            // Robot n wears marker n (4x4_50); the landmarks take 46-49,
            // and with several cameras the others' corners the markers
            // below (`nodes::camera_file`).
            let lowest = crate::nodes::rendered_landmark_markers(self).0;
            if let Some(id) = self.robots.ids.iter().find(|id| **id >= lowest) {
                return Err(invalid(
                    "robots.ids",
                    format!(
                        "the rendered camera draws robot n with ArUco marker n of the 4x4_50 dictionary, and markers {lowest}-49 are the landmarks'; robot {id} has no marker: number the robots below {lowest}"
                    ),
                ));
            }
        }
        check_non_negative("marker.height_m", self.marker.height_m)?;
        check_positive("marker.front_offset_m", self.marker.front_offset_m)?;
        check_positive("agent.watchdog_ms", self.agent.watchdog_ms)?;
        check_positive("agent.command_valid_ms", self.agent.command_valid_ms)?;
        // The world's part: time, camera path and intrinsics, physics,
        // convergence (the same checks as the world node's).
        self.world_setup()?.validate()?;
        Ok(())
    }

    /// `[[cameras]]`: ids distinct from each other and from `[camera]`'s,
    /// each set of landmarks four distinct ids, a landmark in two sets at
    /// one place; what several cameras do not do yet refused by name.
    fn validate_cameras(&self) -> Result<(), ScenarioError> {
        if let Some(m) = self.target.min_scale {
            if self.target.scale != TargetScale::Free {
                return Err(invalid(
                    "target.min_scale",
                    "a floor on the size is for a formation of free size: add scale = \"free\" or remove min_scale",
                ));
            }
            if !(m.is_finite() && m >= 0.0) {
                return Err(invalid(
                    "target.min_scale",
                    format!("{m}: give a ratio of at least 0 (0.6: no smaller than 0.6 times the target)"),
                ));
            }
        }
        if self.cameras.is_empty() {
            if self.controller.unit.dwell_s.is_some() {
                return Err(invalid(
                    "controller.unit.dwell_s",
                    "a dwell time is a control unit's, with several cameras ([[cameras]]): remove it",
                ));
            }
            if self.target.scale == TargetScale::Free {
                return Err(invalid(
                    "target.scale",
                    "a formation of free size takes several cameras' scale-free units ([[cameras]]); one camera's controller keeps the target's size: remove scale = \"free\"",
                ));
            }
            return Ok(());
        }
        if self.cameras.iter().any(|c| c.id == self.camera.id) {
            return Err(invalid(
                "cameras.id",
                format!(
                    "{} is also [camera]'s id; give each camera its own",
                    self.camera.id
                ),
            ));
        }
        let mut placed: Vec<(LandmarkId, [f64; 2])> = self.landmark_positions().to_vec();
        for c in &self.cameras {
            let Some(l) = &c.landmarks else { continue };
            check_positive("cameras.landmarks.size_m", l.size_m[0])?;
            check_positive("cameras.landmarks.size_m", l.size_m[1])?;
            let mut ids = l.ids.to_vec();
            ids.sort_unstable();
            ids.dedup();
            if ids.len() != 4 {
                return Err(invalid(
                    "cameras.landmarks.ids",
                    format!("camera {}: the four ids must differ", c.id),
                ));
            }
            for (id, p) in corners(l) {
                match placed.iter().find(|q| q.0 == id) {
                    Some(q) if q.1 != p => {
                        return Err(invalid(
                            "cameras.landmarks",
                            format!(
                                "camera {}: landmark {id} at {p:?} is elsewhere ({:?}) in another set; give a set its own ids",
                                c.id, q.1
                            ),
                        ))
                    }
                    Some(_) => {}
                    None => placed.push((id, p)),
                }
            }
        }
        let refuse = |field: &'static str, what: &str| {
            Err(invalid(
                field,
                format!("{what} with several cameras is not supported yet; remove [[cameras]] or this setting"),
            ))
        };
        if !self.camera.occlusions.is_empty() {
            return refuse("camera.occlusions", "occlusion windows");
        }
        if self.positioning {
            return refuse("robots.start", "a positioning run (`rendezvous start`)");
        }
        if self.target.motion.is_some() {
            return refuse("target.motion", "a travelling formation");
        }
        if self.target.leader.is_some() {
            return refuse("target.leader", "a leader");
        }
        if self.agent.base_station {
            return refuse("agent.base_station", "a base station");
        }
        if self.agent.driver != AgentDriver::Sim {
            return refuse("agent.driver", "a robot driver other than `sim`");
        }
        if self.controller.assignment == AssignmentMode::Free {
            return refuse("controller.assignment", "free assignment");
        }
        Ok(())
    }

    /// This scenario as a positioning run (`rendezvous start`): the
    /// robots from `robots.poses` (or `random`) to `robots.start`.
    pub fn for_positioning(mut self) -> Result<Self, ScenarioError> {
        self.positioning = true;
        self.validate()?;
        Ok(self)
    }

    /// The robots' start poses on the floor (`robots.start` shifted by
    /// the landmarks' origin), when given.
    pub fn start_poses(&self) -> Option<Vec<RobotPose>> {
        let [x0, y0] = self.landmarks.origin;
        self.robots.start.as_ref().map(|start| {
            self.robots
                .ids
                .iter()
                .zip(start)
                .map(|(&id, q)| RobotPose {
                    id,
                    x_m: x0 + q[0],
                    y_m: y0 + q[1],
                    heading_rad: q[2],
                })
                .collect()
        })
    }

    /// The robots' initial poses: a trial's at `robots.start` when given,
    /// else (and in a positioning run) `robots.poses` or `random`.
    pub fn initial_poses(&self) -> Result<Vec<RobotPose>, ScenarioError> {
        if let (Some(start), false) = (self.start_poses(), self.positioning) {
            return Ok(start);
        }
        let ids = &self.robots.ids;
        if let Some(p) = &self.robots.poses {
            return Ok(ids
                .iter()
                .zip(p)
                .map(|(&id, q)| RobotPose {
                    id,
                    x_m: q[0],
                    y_m: q[1],
                    heading_rad: q[2],
                })
                .collect());
        }
        let r = self
            .robots
            .random
            .as_ref()
            .ok_or_else(|| invalid("robots", "no poses"))?;
        let mut rng = ChaCha8Rng::seed_from_u64(r.seed.unwrap_or(self.seed));
        let [[x0, y0], [x1, y1]] = r.area;
        let mut out: Vec<RobotPose> = Vec::with_capacity(ids.len());
        let mut tries = 0;
        while out.len() < ids.len() {
            tries += 1;
            if tries > 100_000 {
                return Err(invalid(
                    "robots.random",
                    format!("cannot place {} robots {} m apart in the area; enlarge it or reduce min_spacing_m", ids.len(), r.min_spacing_m),
                ));
            }
            let (x, y) = (rng.random_range(x0..x1), rng.random_range(y0..y1));
            if out
                .iter()
                .all(|p| (p.x_m - x).hypot(p.y_m - y) >= r.min_spacing_m)
            {
                out.push(RobotPose {
                    id: ids[out.len()],
                    x_m: x,
                    y_m: y,
                    heading_rad: rng.random_range(-PI..PI),
                });
            }
        }
        Ok(out)
    }

    /// The target formation on the floor: each robot's pose, in id order.
    pub fn target_poses(&self) -> Vec<RobotPose> {
        let t = &self.target;
        let n = self.robots.ids.len();
        let s = t.size_m.unwrap_or(0.0);
        let local: Vec<(f64, f64, f64)> = match t.shape {
            Shape::Custom => {
                return self
                    .robots
                    .ids
                    .iter()
                    .zip(t.points.as_deref().unwrap_or(&[]))
                    .map(|(&id, p)| RobotPose {
                        id,
                        x_m: p[0],
                        y_m: p[1],
                        heading_rad: p[2],
                    })
                    .collect()
            }
            Shape::Square => {
                let h = s / 2.0;
                along_perimeter(&[(-h, -h), (h, -h), (h, h), (-h, h)], n)
            }
            Shape::Triangle => {
                let h = s * 3f64.sqrt() / 2.0;
                along_perimeter(
                    &[
                        (-s / 2.0, -h / 3.0),
                        (s / 2.0, -h / 3.0),
                        (0.0, 2.0 * h / 3.0),
                    ],
                    n,
                )
            }
            Shape::Line => (0..n)
                .map(|k| (-s / 2.0 + s * k as f64 / (n.max(2) - 1) as f64, 0.0))
                .collect(),
            Shape::Circle => (0..n)
                .map(|k| {
                    let a = 2.0 * PI * k as f64 / n as f64;
                    (s / 2.0 * a.cos(), s / 2.0 * a.sin())
                })
                .collect(),
        }
        .into_iter()
        .map(|(x, y)| (x, y, t.heading_rad))
        .collect();
        let (c, sn) = (t.rotation_rad.cos(), t.rotation_rad.sin());
        self.robots
            .ids
            .iter()
            .zip(local)
            .map(|(&id, (x, y, h))| RobotPose {
                id,
                x_m: t.centre[0] + c * x - sn * y,
                y_m: t.centre[1] + sn * x + c * y,
                heading_rad: h,
            })
            .collect()
    }

    /// What the world node runs from: the world's part of the scenario.
    pub fn world_setup(&self) -> Result<WorldSetup, ScenarioError> {
        Ok(WorldSetup {
            name: self.name.clone(),
            duration_s: self.duration_s,
            dt_s: self.dt_s,
            robots: self.initial_poses()?,
            target: match (self.positioning, self.start_poses()) {
                (true, Some(start)) => start,
                _ => self.target_poses(),
            },
            landmarks: self.landmark_positions(),
            camera: CameraRigSpec {
                fps: self.camera.fps,
                latency_s: self.camera.latency_s,
                motion: self.camera.motion.clone(),
                aim: self.camera.aim.clone(),
                intrinsics: self.camera.intrinsics.clone(),
            },
            chassis: Chassis::KHEPERA_III,
            world: self.world.clone(),
            convergence: ConvergenceSpec {
                unlabelled: self.convergence.unlabelled
                    || self.controller.assignment == AssignmentMode::Free,
                any_size: self.convergence.any_size || self.target.scale == TargetScale::Free,
                ..self.convergence.clone()
            },
            travel: match self.positioning {
                true => None,
                false => self.target.motion.as_ref().map(travel_of),
            },
            positioning: self.positioning.then_some(PositioningSpec {
                position_m: POSITIONED_M,
                heading_deg: POSITIONED_DEG,
            }),
            leader: self.target.leader.filter(|_| !self.positioning),
            cameras: self.camera_units(),
            more_landmarks: self.more_landmark_positions(),
        })
    }

    /// Several cameras: every camera as the world moves it, the first
    /// `[camera]`'s; empty for one camera.
    pub fn camera_units(&self) -> Vec<sim_world::NamedCamera> {
        if self.cameras.is_empty() {
            return vec![];
        }
        // A keep-shared drone keeps its unit's landmarks in view too.
        let marks = |l: &LandmarksSpec| corners(l).iter().map(|c| c.1).collect::<Vec<_>>();
        let first = sim_world::NamedCamera {
            id: self.camera.id.clone(),
            motion: self.camera.motion.clone(),
            aim: self.camera.aim.clone(),
            intrinsics: self.camera.intrinsics.clone(),
            keep_in_view: marks(&self.landmarks),
        };
        std::iter::once(first)
            .chain(self.cameras.iter().map(|c| sim_world::NamedCamera {
                id: c.id.clone(),
                motion: c.motion.clone(),
                aim: c.aim.clone(),
                intrinsics: c.intrinsics.clone(),
                keep_in_view: marks(c.landmarks.as_ref().unwrap_or(&self.landmarks)),
            }))
            .collect()
    }

    /// Each camera's id and the landmarks its unit rectifies with (the
    /// first camera's `[landmarks]`); empty for one camera.
    pub fn unit_landmarks(&self) -> Vec<(String, LandmarksSpec)> {
        if self.cameras.is_empty() {
            return vec![];
        }
        std::iter::once((self.camera.id.clone(), self.landmarks.clone()))
            .chain(self.cameras.iter().map(|c| {
                let l = c
                    .landmarks
                    .clone()
                    .unwrap_or_else(|| self.landmarks.clone());
                (c.id.clone(), l)
            }))
            .collect()
    }

    /// The further cameras' own landmarks on the floor (those not
    /// `[landmarks]`'s), each once.
    pub fn more_landmark_positions(&self) -> Vec<(LandmarkId, [f64; 2])> {
        let mut out: Vec<(LandmarkId, [f64; 2])> = Vec::new();
        let main = self.landmarks.ids;
        for c in &self.cameras {
            if let Some(l) = c.landmarks.as_ref().filter(|l| l.ids != main) {
                for p in corners(l) {
                    if !out.iter().any(|q| q.0 == p.0) {
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    /// The landmarks on the floor, `(id, [x, y])`, counter-clockwise.
    pub fn landmark_positions(&self) -> [(LandmarkId, [f64; 2]); 4] {
        corners(&self.landmarks)
    }
}

/// A landmark rectangle's corners on the floor, `(id, [x, y])`,
/// counter-clockwise.
pub fn corners(l: &LandmarksSpec) -> [(LandmarkId, [f64; 2]); 4] {
    let [w, h] = l.size_m;
    let [x, y] = l.origin;
    let ids = l.ids;
    [
        (ids[0], [x, y]),
        (ids[1], [x + w, y]),
        (ids[2], [x + w, y + h]),
        (ids[3], [x, y + h]),
    ]
}

impl Scenario {}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The world's ground truth of `[target.motion]` (its own arithmetic of
/// the same path, `sim_world::travel`).
fn travel_of(m: &MotionSection) -> TravelSpec {
    let path = match m.kind {
        MotionKind::Circle => ReferencePath::Circle {
            centre: m.centre.unwrap_or_default(),
            radius_m: m.radius_m.unwrap_or(f64::NAN),
            speed_mps: m.speed_mps.unwrap_or(f64::NAN),
            laps: m.laps.unwrap_or(1.0),
            start_angle_rad: m.start_angle_rad,
            clockwise: m.clockwise,
        },
        MotionKind::Lemniscate => ReferencePath::Lemniscate {
            centre: m.centre.unwrap_or_default(),
            half_width_m: m.radius_m.unwrap_or(f64::NAN),
            speed_mps: m.speed_mps.unwrap_or(f64::NAN),
            laps: m.laps.unwrap_or(1.0),
        },
        MotionKind::Leader => ReferencePath::Leader {
            start: m.start.unwrap_or_default(),
            profile: m.profile.clone().unwrap_or_default(),
        },
        MotionKind::Path => ReferencePath::Path {
            waypoints: m.waypoints.clone().unwrap_or_default(),
            speed_mps: m.speed_mps.unwrap_or(f64::NAN),
            turn_rate_radps: m
                .turn_rate_radps
                .unwrap_or(controller_node::motion::DEFAULT_TURN_RATE),
            ramp_s: m.ramp_s.unwrap_or(controller_node::motion::DEFAULT_RAMP_S),
            dwell_s: m
                .dwell_s
                .unwrap_or(controller_node::motion::DEFAULT_DWELL_S),
        },
    };
    TravelSpec {
        path,
        start_s: m.start_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perimeter_points_of_a_triangle_with_six_robots() {
        let p = along_perimeter(&[(0.0, 0.0), (1.0, 0.0), (0.5, 0.75f64.sqrt())], 6);
        let want = [
            (0.0, 0.0),
            (0.5, 0.0),
            (1.0, 0.0),
            (0.75, 0.75f64.sqrt() / 2.0),
            (0.5, 0.75f64.sqrt()),
            (0.25, 0.75f64.sqrt() / 2.0),
        ];
        for (a, b) in p.iter().zip(want) {
            assert!(
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
                "{a:?} vs {b:?}"
            );
        }
    }
}
