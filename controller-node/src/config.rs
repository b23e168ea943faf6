//! The controller's configuration file (`controller.toml`): landmark layout,
//! gains, limits and switching, parsed strictly and validated with errors
//! that name the field and the fix.
//!
//! ```toml
//! [rectification]
//! mode = "landmarks"              # or "none": camera parallel to the floor
//! method = "four-point"           # or "stratified" (the paper's route)
//! landmark_ids = [100, 101, 102, 103]   # counter-clockwise seen from above
//! aspect_ratio = 1.0              # |c0 c1| / |c1 c2| when size_m is absent
//! size_m = [0.8, 0.8]             # optional: |c0 c1|, |c1 c2| in metres
//! mirrored = false                # mode = "none" only: image is mirrored
//!
//! [gains]
//! k_v = 0.1                       # 1/s
//! k_w = 1.0                       # 1/s
//!
//! [limits]                        # omit a key for no limit
//! max_linear = 0.03               # m/s with size_m, else rectified units/s
//! max_angular = 1.0               # rad/s
//!
//! [switching]
//! enter_fraction = 0.004          # of the target's RMS radius
//! exit_fraction = 0.015
//! heading_pair = [1, 2]           # optional: step 2's reference robots
//! stall_s = 20.0                  # no progress this long in step 1: a stall
//!
//! [assignment]                    # optional
//! mode = "fixed"                  # or "free": identical robots, places re-assigned
//! hysteresis = 0.1                # free: a new assignment must lower the cost by this
//!
//! [motion]                        # optional: the formation travels (crate::motion)
//! kind = "circle"
//! centre = [0.4, 0.4]
//! radius_m = 0.2
//! speed_mps = 0.02
//!
//! [start]                         # optional: drive the robots to start poses (crate::start)
//! poses = [{ id = 1, pose = [0.2, 0.2, 0.0] }]   # landmark frame, m; heading from +y, rad
//!
//! [leader]                        # optional: robot 1 is driven by a person (crate::leader)
//! robot = 1
//!
//! [geofence]                      # optional: a robot seen outside is stopped
//! enabled = true
//! margin_m = 0.2                  # past the landmark rectangle, or:
//! arena_m = [-0.2, 1.0, -0.2, 1.0]  # [x_min, x_max, y_min, y_max]
//! ```

use serde::{Deserialize, Serialize};

pub use crate::control::AssignmentMode;
use crate::control::{ControlConfig, Gains, Limits, Switching};
use crate::filter::FilterConfig;
use crate::leader::{Leader, LeaderSection};
use crate::motion::{MotionSection, TargetMotion};
use crate::rectify::{Orientation, RectangleLayout, RectangleMethod, RectificationMode};
use crate::safety::SafetyConfig;
use crate::start::{StartPoses, StartSection};
use protocol::{LandmarkId, RobotId};

/// A configuration problem: the field and what to do about it.
pub use protocol::ConfigError;

/// How images are rectified.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ModeName {
    /// Four landmarks at the corners of a rectangle.
    #[default]
    Landmarks,
    /// No rectification: the camera is parallel to the floor.
    None,
}

/// Which rectification route to use with landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum MethodName {
    /// 4-point homography onto the canonical rectangle.
    #[default]
    FourPoint,
    /// The paper's stratified method.
    Stratified,
}

/// `[rectification]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RectificationSection {
    /// `landmarks` or `none`.
    pub mode: ModeName,
    /// `four-point` or `stratified`.
    pub method: MethodName,
    /// Landmark ids at the rectangle's corners, counter-clockwise seen from above.
    pub landmark_ids: [LandmarkId; 4],
    /// `|c0 c1| / |c1 c2|`; 1 for a square. Ignored when `size_m` is given.
    pub aspect_ratio: Option<f64>,
    /// `[|c0 c1|, |c1 c2|]` in metres; rectified units become metres.
    pub size_m: Option<[f64; 2]>,
    /// With `mode = "none"`: the image is mirrored.
    pub mirrored: bool,
}

impl Default for RectificationSection {
    fn default() -> Self {
        Self {
            mode: ModeName::Landmarks,
            method: MethodName::FourPoint,
            landmark_ids: [100, 101, 102, 103],
            aspect_ratio: None,
            size_m: None,
            mirrored: false,
        }
    }
}

/// `[gains]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GainsSection {
    /// `k_v`, 1/s.
    pub k_v: f64,
    /// `k_w`, 1/s.
    pub k_w: f64,
}

impl Default for GainsSection {
    fn default() -> Self {
        let g = Gains::default();
        Self {
            k_v: g.k_v,
            k_w: g.k_w,
        }
    }
}

/// `[limits]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsSection {
    /// Largest |v|.
    pub max_linear: Option<f64>,
    /// Largest |omega|, rad/s.
    pub max_angular: Option<f64>,
}

/// `[switching]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwitchingSection {
    /// Fraction of the target RMS radius to enter step 2.
    pub enter_fraction: f64,
    /// Fraction of the target RMS radius to go back to step 1.
    pub exit_fraction: f64,
    /// Step 2's reference pair.
    pub heading_pair: Option<[RobotId; 2]>,
    /// Step 1 has stalled (reported, the run goes on) when the formation
    /// error has not fallen by 10 % for this long, seconds (default 20).
    pub stall_s: f64,
}

impl Default for SwitchingSection {
    fn default() -> Self {
        let s = Switching::default();
        Self {
            enter_fraction: s.enter_fraction,
            exit_fraction: s.exit_fraction,
            heading_pair: None,
            stall_s: s.stall_s,
        }
    }
}

/// `[safety]`: the collision-avoidance filter (`crate::safety`). Every
/// key may be left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// On or off; left out: on when the landmark rectangle's size is known
    /// (the filter works in metres), else off.
    pub enabled: Option<bool>,
    /// A robot's radius, metres (default 0.065, a Khepera III).
    pub robot_radius_m: Option<f64>,
    /// Extra distance kept between two robots' rims, metres (default
    /// 0.005, the least the filter keeps anyway, `clearance_m / 2`; raise
    /// it for noisier tracking, at a cost in time, docs/SIMULATION.md).
    pub margin_m: Option<f64>,
    /// How far ahead of its centre a robot's point is taken, metres
    /// (default 0.0125).
    pub projection_m: Option<f64>,
    /// The barrier gain (default 1000).
    pub barrier_gain: Option<f64>,
    /// Largest linear speed, m/s, as the agents cap it (default:
    /// `limits.max_linear`, else 0.2).
    pub max_speed_mps: Option<f64>,
    /// Largest turn rate, rad/s, as the agents cap it (default:
    /// `limits.max_angular`, else none).
    pub max_turn_radps: Option<f64>,
    /// The arena `[x_min, x_max, y_min, y_max]` in the floor frame, metres;
    /// giving it turns the boundary on.
    pub arena_m: Option<[f64; 4]>,
    /// Keep the robots inside the arena (`arena_m`, or the landmark
    /// rectangle `[0, width, 0, height]`). Off by default: the desired
    /// formation's place is free, and a boundary at the landmarks stopped
    /// 7 of 60 random starts from converging.
    pub boundary: Option<bool>,
    /// The clockwise turn given to a deadlocked robot's velocity, radians
    /// (default 0.5).
    pub deadlock_bias_rad: Option<f64>,
    /// How much more a robot's deviation weighs the farther it has to go:
    /// weights `1 + k rho_i / max rho` (default 100; 0: all the same).
    pub priority_gain: Option<f64>,
    /// How far beyond the robots' distance a robot with less to go gives
    /// way to one sliding round it, metres (default 0.03; 0: never).
    pub give_way_m: Option<f64>,
    /// The least gap between two robots' rims at their places, metres
    /// (default 0.01): a formation whose two places are closer than
    /// `2 robot_radius_m + clearance_m` is refused; the filter never lets
    /// two centres closer than `2 robot_radius_m + clearance_m / 2`.
    pub clearance_m: Option<f64>,
    /// Within this distance of their places, metres, two robots' margin
    /// and look-ahead fade out, so that formations denser than the margin
    /// arrive (default 0.1; 0: never).
    pub settle_m: Option<f64>,
    /// A robot held back this many frames asks the settled robot holding
    /// it to drive off its path for as many frames (default 20; 0: never).
    pub make_way_frames: Option<u32>,
    /// A held robot counts as held until it has moved freely this many
    /// frames in a row (default 3; 1: any free frame ends it).
    pub release_frames: Option<u32>,
    /// A deadlock that lasts turns its bias the other way every this many
    /// frames (default 50; 0: always clockwise).
    pub deadlock_flip_frames: Option<u32>,
    /// The linear gain of the centres' barrier, 1/s: two centres may
    /// close as fast as `max(barrier_gain g^3, centre_gain g)`, `g` their
    /// squared distance's excess over the kept one (default 1; 0: the
    /// cube alone, under which robots a centimetre apart creep).
    pub centre_gain: Option<f64>,
    /// Spread a dense formation's places while the robots reach them, so
    /// that a robot fits between any two neighbours, and close them in as
    /// the robots arrive (default true; fixed assignment only).
    pub spread: Option<bool>,
    /// The farthest robot's distance from its spread place below which
    /// the places close in with it, metres (default 0.5).
    pub spread_close_m: Option<f64>,
    /// Without a centimetre of progress of the farthest robot for this
    /// long, seconds, the places close in at once (default 30).
    pub spread_stall_s: Option<f64>,
    /// Reach a place its neighbours would wall in first, its walls
    /// waiting a little outside (default true; fixed assignment only).
    pub order: Option<bool>,
    /// Within this distance of its place, metres, an enclosed place's
    /// robot has arrived and its walls go on (default 0.1).
    pub order_there_m: Option<f64>,
    /// While the formation is stalled (the error not falling for
    /// `switching.stall_s`), the margin and look-ahead fade within this
    /// distance of the robots' places, metres (default 0.2; at most
    /// `settle_m`: never).
    pub stalled_settle_m: Option<f64>,
}

/// `[filter]`: temporal filtering of the landmarks and the robots
/// (`crate::filter`). Every key may be left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSection {
    /// On or off (default on).
    pub enabled: Option<bool>,
    /// The detector's pixel noise, standard deviation per coordinate;
    /// left out: estimated online from the landmarks.
    pub pixel_sigma_px: Option<f64>,
    /// Error of the executed motion, fraction of the commanded (default 0.3).
    pub motion_fraction: Option<f64>,
    /// Position random walk, floor units (m) per square-root second
    /// (default 0.002).
    pub position_walk: Option<f64>,
    /// Heading random walk, rad per square-root second (default 0.01).
    pub heading_walk_rad: Option<f64>,
    /// The landmarks' image acceleration, px/s² (how briskly the camera
    /// moves; default 50).
    pub landmark_accel_px_s2: Option<f64>,
    /// Squared Mahalanobis distance that restarts a track (default 25).
    pub gate: Option<f64>,
    /// The agents' speed cap, m/s, the commands are predicted with
    /// (default: the safety filter's, else `limits.max_linear`).
    pub max_speed_mps: Option<f64>,
    /// The agents' turn-rate cap, rad/s (default: the safety filter's,
    /// else `limits.max_angular`).
    pub max_turn_radps: Option<f64>,
}

impl FilterSection {
    /// The filter's settings (None when off); the speed caps the agents
    /// apply come from `limits` and the safety section.
    fn config(
        &self,
        limits: &Limits,
        safety: Option<&SafetyConfig>,
    ) -> Result<Option<FilterConfig>, ConfigError> {
        if self.enabled == Some(false) {
            return Ok(None);
        }
        let d = FilterConfig::default();
        let c = FilterConfig {
            pixel_sigma_px: self.pixel_sigma_px,
            motion_fraction: self.motion_fraction.unwrap_or(d.motion_fraction),
            position_walk: self.position_walk.unwrap_or(d.position_walk),
            heading_walk_rad: self.heading_walk_rad.unwrap_or(d.heading_walk_rad),
            landmark_accel_px_s2: self.landmark_accel_px_s2.unwrap_or(d.landmark_accel_px_s2),
            gate: self.gate.unwrap_or(d.gate),
            max_linear: self
                .max_speed_mps
                .or(safety.map(|s| s.max_speed_mps))
                .or(limits.max_linear),
            max_angular: self
                .max_turn_radps
                .or(safety.and_then(|s| s.max_turn_radps))
                .or(limits.max_angular),
            ..d
        };
        c.validate().map_err(|e| ConfigError::Invalid {
            field: match e.field {
                "pixel_sigma_px" => "filter.pixel_sigma_px",
                "motion_fraction" => "filter.motion_fraction",
                "position_walk" => "filter.position_walk",
                "heading_walk_rad" => "filter.heading_walk_rad",
                "landmark_accel_px_s2" => "filter.landmark_accel_px_s2",
                "gate" => "filter.gate",
                "max_linear" => "filter.max_speed_mps",
                "max_angular" => "filter.max_turn_radps",
                _ => "filter",
            },
            problem: e.problem,
        })?;
        Ok(Some(c))
    }
}

/// `[occlusion]`: robots not seen for a while.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OcclusionSection {
    /// A robot not seen keeps its last command this long, seconds, its
    /// place predicted from it; then it is stopped (0: stopped at once).
    pub hold_s: f64,
}

impl Default for OcclusionSection {
    fn default() -> Self {
        Self { hold_s: 1.0 }
    }
}

/// `[assignment]`: which robot takes which place.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssignmentSection {
    /// `"fixed"` (the paper's labelled robots: each robot its own place,
    /// the default) or `"free"` (identical robots: the places re-assigned
    /// to the robots, least sum of squared distances).
    pub mode: AssignmentMode,
    /// A new assignment is taken only when it lowers the cost by this
    /// fraction (default 0.1: no chattering between near ties).
    pub hysteresis: f64,
}

impl Default for AssignmentSection {
    fn default() -> Self {
        Self {
            mode: AssignmentMode::Fixed,
            hysteresis: 0.1,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerFile {
    /// `[rectification]`.
    pub rectification: RectificationSection,
    /// `[gains]`.
    pub gains: GainsSection,
    /// `[limits]`.
    pub limits: LimitsSection,
    /// `[switching]`.
    pub switching: SwitchingSection,
    /// `[safety]`.
    #[serde(skip_serializing_if = "is_default")]
    pub safety: SafetySection,
    /// `[occlusion]`.
    pub occlusion: OcclusionSection,
    /// `[filter]`.
    #[serde(skip_serializing_if = "is_default")]
    pub filter: FilterSection,
    /// `[assignment]`.
    #[serde(skip_serializing_if = "is_default")]
    pub assignment: AssignmentSection,
    /// `[geofence]`.
    #[serde(skip_serializing_if = "is_default")]
    pub geofence: GeofenceSection,
    /// `[motion]`: the formation travels along a path once formed
    /// ([`crate::motion`]); absent: it only forms (the paper).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionSection>,
    /// `[start]`: the controller only drives the robots to these start
    /// poses and holds them there ([`crate::start`]); absent: a trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<StartSection>,
    /// `[leader]`: one robot of the formation is driven by a person or
    /// another program, the others follow it ([`crate::leader`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<LeaderSection>,
    /// `[unit]`: a camera's control unit's own settings (several cameras,
    /// `controller-node run --camera ID`).
    #[serde(default, skip_serializing_if = "is_default")]
    pub unit: UnitSection,
}

/// `[unit]`: what only a control unit reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct UnitSection {
    /// The least time, seconds, between two changes of the robots the
    /// unit drives (`controller_node::unit::UnitConfig::dwell_s`); default
    /// 0: each frame's view.
    pub dwell_s: Option<f64>,
}

/// `[geofence]`: a robot the controller sees outside the arena is stopped
/// and reported `out-of-arena` until it is seen inside again. Independent
/// of the safety filter's boundary (`[safety] boundary`), which steers
/// robots away from the edge; this one stops them past it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct GeofenceSection {
    /// On (default off).
    pub enabled: bool,
    /// The arena `[x_min, x_max, y_min, y_max]` on the floor frame
    /// (metres when the landmarks' size is known); default `[safety]
    /// arena_m` when given, else the landmark rectangle grown by
    /// `margin_m` on every side.
    pub arena_m: Option<[f64; 4]>,
    /// How far past the landmark rectangle a robot may go (default 0.2).
    pub margin_m: Option<f64>,
}

/// The default [`GeofenceSection::margin_m`].
pub const DEFAULT_GEOFENCE_MARGIN_M: f64 = 0.2;

impl GeofenceSection {
    /// The arena, when on; `safety_arena` is `[safety] arena_m`, `size` the
    /// landmark rectangle's.
    fn arena(
        &self,
        safety_arena: Option<[f64; 4]>,
        size: [f64; 2],
    ) -> Result<Option<[f64; 4]>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        let margin = self.margin_m.unwrap_or(DEFAULT_GEOFENCE_MARGIN_M);
        if !(margin >= 0.0 && margin.is_finite()) {
            return Err(ConfigError::Invalid {
                field: "geofence.margin_m",
                problem: format!("{margin}: give zero or a positive distance, e.g. 0.2"),
            });
        }
        let [w, h] = size;
        let arena =
            self.arena_m
                .or(safety_arena)
                .unwrap_or([-margin, w + margin, -margin, h + margin]);
        let [x0, x1, y0, y1] = arena;
        if !(arena.iter().all(|v| v.is_finite()) && x0 < x1 && y0 < y1) {
            return Err(ConfigError::Invalid {
                field: "geofence.arena_m",
                problem: format!(
                    "{arena:?}: give [x_min, x_max, y_min, y_max], finite, each minimum below its maximum"
                ),
            });
        }
        Ok(Some(arena))
    }
}

/// A section given on the landmark frame in metres (`[motion]`,
/// `[start]`) needs the landmark rectangle's size.
fn in_metres(metric: bool, section: &'static str, what: &str) -> Result<(), ConfigError> {
    if metric {
        return Ok(());
    }
    Err(ConfigError::Invalid {
        field: section,
        problem: format!(
            "{what} given in metres on the landmark frame: give rectification.size_m \
             (the landmark rectangle's size) with mode = \"landmarks\", or remove [{section}]"
        ),
    })
}

fn is_default<T: Default + PartialEq>(s: &T) -> bool {
    *s == T::default()
}

/// A validated configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerSettings {
    /// The control law's configuration.
    pub control: ControlConfig,
    /// How images are rectified.
    pub rectification: RectificationMode,
    /// True when rectified units are metres.
    pub metric: bool,
    /// The formation's travel, when it has one.
    pub motion: Option<TargetMotion>,
    /// Start poses: the controller drives the robots there instead of a
    /// trial.
    pub start: Option<StartPoses>,
    /// The formation's leader, when it has one.
    pub leader: Option<Leader>,
    /// A control unit's dwell time, seconds (`[unit] dwell_s`, 0 for
    /// none).
    pub unit_dwell_s: f64,
    /// The safety filter's settings as if the floor were in metres (on
    /// unless `[safety] enabled = false`): a scale-free unit that takes
    /// its metres from the robots' markers lists each robot's neighbours
    /// within their reach, for the agents' floor.
    pub marker_safety: Option<SafetyConfig>,
}

fn positive(field: &'static str, v: f64, fix: &str) -> Result<f64, ConfigError> {
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(ConfigError::Invalid {
            field,
            problem: format!("must be a positive number, got {v}; {fix}"),
        })
    }
}

impl ControllerFile {
    /// The safety filter's settings: None when it is off.
    fn safety_config(
        &self,
        metric: bool,
        size_m: Option<[f64; 2]>,
        limits: &Limits,
    ) -> Result<Option<SafetyConfig>, ConfigError> {
        let s = &self.safety;
        match (s.enabled, metric) {
            (Some(false), _) | (None, false) => return Ok(None),
            (Some(true), false) => {
                return Err(ConfigError::Invalid {
                    field: "safety.enabled",
                    problem: "the filter works in metres: give rectification.size_m \
                              (the landmark rectangle's size), or set enabled = false"
                        .into(),
                })
            }
            (_, true) => {}
        }
        let d = SafetyConfig::default();
        let [w, h] = size_m.unwrap_or([1.0, 1.0]);
        let config = SafetyConfig {
            robot_radius_m: s.robot_radius_m.unwrap_or(d.robot_radius_m),
            margin_m: s.margin_m.unwrap_or(d.margin_m),
            projection_m: s.projection_m.unwrap_or(d.projection_m),
            barrier_gain: s.barrier_gain.unwrap_or(d.barrier_gain),
            max_speed_mps: s
                .max_speed_mps
                .or(limits.max_linear)
                .unwrap_or(d.max_speed_mps),
            deadlock_bias_rad: s.deadlock_bias_rad.unwrap_or(d.deadlock_bias_rad),
            priority_gain: s.priority_gain.unwrap_or(d.priority_gain),
            give_way_m: s.give_way_m.unwrap_or(d.give_way_m),
            clearance_m: s.clearance_m.unwrap_or(d.clearance_m),
            settle_m: s.settle_m.unwrap_or(d.settle_m),
            make_way_frames: s.make_way_frames.unwrap_or(d.make_way_frames),
            release_frames: s.release_frames.unwrap_or(d.release_frames),
            deadlock_flip_frames: s.deadlock_flip_frames.unwrap_or(d.deadlock_flip_frames),
            centre_gain: s.centre_gain.unwrap_or(d.centre_gain),
            spread: s.spread.unwrap_or(d.spread),
            spread_close_m: s.spread_close_m.unwrap_or(d.spread_close_m),
            spread_stall_s: s.spread_stall_s.unwrap_or(d.spread_stall_s),
            order: s.order.unwrap_or(d.order),
            order_there_m: s.order_there_m.unwrap_or(d.order_there_m),
            stalled_settle_m: s.stalled_settle_m.unwrap_or(d.stalled_settle_m),
            max_turn_radps: s.max_turn_radps.or(limits.max_angular),
            // The desired formation's place on the floor is free (the
            // fitted similarity), so a boundary can stand between the
            // robots and it: only on request.
            arena_m: match (s.boundary, s.arena_m) {
                (Some(false), _) | (None, None) => None,
                (_, Some(a)) => Some(a),
                (Some(true), None) => Some([0.0, w, 0.0, h]),
            },
            ..d
        };
        config.validate().map_err(|e| ConfigError::Invalid {
            field: "safety",
            problem: e.to_string(),
        })?;
        Ok(Some(config))
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Syntax(e.to_string()))
    }

    /// Checks every value and builds the settings.
    pub fn validate(&self) -> Result<ControllerSettings, ConfigError> {
        let r = &self.rectification;
        let mut ids = r.landmark_ids.to_vec();
        ids.sort_unstable();
        ids.dedup();
        if ids.len() != 4 {
            return Err(ConfigError::Invalid {
                field: "rectification.landmark_ids",
                problem: "the four ids must differ".into(),
            });
        }
        let (layout, metric) = match (r.size_m, r.aspect_ratio) {
            (Some([w, h]), aspect) => {
                let w = positive(
                    "rectification.size_m",
                    w,
                    "give [width c0-c1, height c1-c2] in metres",
                )?;
                let h = positive(
                    "rectification.size_m",
                    h,
                    "give [width c0-c1, height c1-c2] in metres",
                )?;
                if let Some(a) = aspect {
                    if (a - w / h).abs() > 1e-6 * (w / h) {
                        return Err(ConfigError::Invalid {
                            field: "rectification.aspect_ratio",
                            problem: format!(
                                "{a} contradicts size_m ({}); remove one of them",
                                w / h
                            ),
                        });
                    }
                }
                (
                    RectangleLayout {
                        ids: r.landmark_ids,
                        width: w,
                        height: h,
                    },
                    true,
                )
            }
            (None, aspect) => {
                let a = positive(
                    "rectification.aspect_ratio",
                    aspect.unwrap_or(1.0),
                    "it is |c0 c1| / |c1 c2|, 1 for a square",
                )?;
                (RectangleLayout::with_aspect_ratio(r.landmark_ids, a), false)
            }
        };
        let rectification = match r.mode {
            ModeName::Landmarks => RectificationMode::Rectangle {
                layout,
                method: match r.method {
                    MethodName::FourPoint => RectangleMethod::FourPoint,
                    MethodName::Stratified => RectangleMethod::Stratified,
                },
            },
            ModeName::None => RectificationMode::ParallelCamera {
                orientation: if r.mirrored {
                    Orientation::Mirrored
                } else {
                    Orientation::Direct
                },
            },
        };
        let metric = metric && r.mode == ModeName::Landmarks;
        let gains = Gains {
            k_v: positive("gains.k_v", self.gains.k_v, "the paper uses k_v > 0")?,
            k_w: positive("gains.k_w", self.gains.k_w, "the paper uses k_w > 0")?,
        };
        let limits = Limits {
            max_linear: self
                .limits
                .max_linear
                .map(|v| positive("limits.max_linear", v, "omit the key for no limit"))
                .transpose()?,
            max_angular: self
                .limits
                .max_angular
                .map(|v| positive("limits.max_angular", v, "omit the key for no limit"))
                .transpose()?,
        };
        let s = &self.switching;
        let enter = positive(
            "switching.enter_fraction",
            s.enter_fraction,
            "e.g. 0.004 (0.4% of the formation's RMS radius)",
        )?;
        let exit = positive("switching.exit_fraction", s.exit_fraction, "e.g. 0.015")?;
        if exit < enter {
            return Err(ConfigError::Invalid {
                field: "switching.exit_fraction",
                problem: format!("{exit} is below enter_fraction {enter}; it must be at least as large (hysteresis)"),
            });
        }
        if let Some([a, b]) = s.heading_pair {
            if a == b {
                return Err(ConfigError::Invalid {
                    field: "switching.heading_pair",
                    problem: "the two robots must differ".into(),
                });
            }
        }
        let safety = self.safety_config(metric, r.size_m, &limits)?;
        // In metres whatever the landmarks: for a scale-free unit that
        // takes its metres from the robots' markers.
        let marker_safety = self.safety_config(true, r.size_m, &limits)?;
        let geofence = self.geofence.arena(
            self.safety.arena_m,
            r.size_m
                .unwrap_or([1.0, 1.0 / r.aspect_ratio.unwrap_or(1.0)]),
        )?;
        let hold_s = self.occlusion.hold_s;
        if !(hold_s >= 0.0 && hold_s.is_finite()) {
            return Err(ConfigError::Invalid {
                field: "occlusion.hold_s",
                problem: format!("must be zero or a positive number of seconds, got {hold_s}"),
            });
        }
        let start = self.start_config(metric, safety.as_ref())?;
        Ok(ControllerSettings {
            control: ControlConfig {
                gains,
                limits,
                switching: Switching {
                    enter_fraction: enter,
                    exit_fraction: exit,
                    stall_s: positive("switching.stall_s", s.stall_s, "e.g. 20 (seconds)")?,
                },
                heading_pair: s.heading_pair.map(|[a, b]| (a, b)),
                geofence,
                filter: self.filter.config(&limits, safety.as_ref())?,
                safety,
                hold_s,
                assignment: match self.assignment.mode {
                    AssignmentMode::Fixed => None,
                    AssignmentMode::Free => {
                        let h = self.assignment.hysteresis;
                        if !(0.0..1.0).contains(&h) {
                            return Err(ConfigError::Invalid {
                                field: "assignment.hysteresis",
                                problem: format!(
                                    "{h}: give a fraction from 0 to below 1, e.g. 0.1"
                                ),
                            });
                        }
                        Some(h)
                    }
                },
            },
            rectification,
            metric,
            motion: self.motion_config(metric)?,
            start,
            leader: self.leader_config()?,
            marker_safety,
            unit_dwell_s: match self.unit.dwell_s {
                None => 0.0,
                Some(d) if d >= 0.0 && d.is_finite() => d,
                Some(d) => {
                    return Err(ConfigError::Invalid {
                        field: "unit.dwell_s",
                        problem: format!("{d}: give the seconds, 0 or more (0: each frame's view)"),
                    })
                }
            },
        })
    }

    /// `[leader]` validated: not with a path (the formation follows one
    /// or the other) nor with the free assignment (the followers keep
    /// their own places).
    fn leader_config(&self) -> Result<Option<Leader>, ConfigError> {
        let Some(l) = &self.leader else {
            return Ok(None);
        };
        if self.motion.is_some() {
            return Err(ConfigError::Invalid {
                field: "leader",
                problem: "the formation follows either a path ([motion]) or a leader robot \
                          ([leader]): remove one of them"
                    .into(),
            });
        }
        if self.assignment.mode == AssignmentMode::Free {
            return Err(ConfigError::Invalid {
                field: "assignment.mode",
                problem: "the followers of a leader keep their own places: use mode = \"fixed\" \
                          with [leader], or remove [leader]"
                    .into(),
            });
        }
        l.validate().map(Some)
    }

    /// `[start]` validated: metres on the landmark frame, no two poses
    /// closer than two robot radii and the clearance.
    fn start_config(
        &self,
        metric: bool,
        safety: Option<&SafetyConfig>,
    ) -> Result<Option<StartPoses>, ConfigError> {
        let Some(s) = &self.start else {
            return Ok(None);
        };
        in_metres(metric, "start", "start poses are")?;
        let d = SafetyConfig::default();
        let radius = self.safety.robot_radius_m.unwrap_or(d.robot_radius_m);
        let clearance = safety.map_or(d.clearance_m, |c| c.clearance_m);
        s.validate(2.0 * radius + clearance).map(Some)
    }

    /// `[motion]` validated: it needs the landmark rectangle in metres.
    fn motion_config(&self, metric: bool) -> Result<Option<TargetMotion>, ConfigError> {
        let Some(m) = &self.motion else {
            return Ok(None);
        };
        in_metres(metric, "motion", "a path is")?;
        if self.assignment.mode == AssignmentMode::Free {
            return Err(ConfigError::Invalid {
                field: "assignment.mode",
                problem: "a travelling formation keeps each robot its own place: \
                          use mode = \"fixed\" with [motion], or remove [motion]"
                    .into(),
            });
        }
        m.validate().map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_a_unit_square() {
        let s = ControllerFile::parse("")
            .expect("empty file")
            .validate()
            .expect("valid");
        // The file holds a hidden robot's command 1 s and filters the
        // measurements; the library's default (the paper's law) stops it
        // at once and takes every frame on its own.
        assert_eq!(
            s.control,
            ControlConfig {
                hold_s: 1.0,
                filter: Some(crate::filter::FilterConfig::default()),
                ..ControlConfig::default()
            }
        );
        let off = ControllerFile::parse("[filter]\nenabled = false\n").unwrap();
        assert_eq!(off.validate().unwrap().control.filter, None);
        let e = ControllerFile::parse("[filter]\ngate = -1.0\n")
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("filter.gate"), "{e}");
        assert!(!s.metric);
        match s.rectification {
            RectificationMode::Rectangle { layout, method } => {
                assert_eq!(layout.ids, [100, 101, 102, 103]);
                assert_eq!((layout.width, layout.height), (1.0, 1.0));
                assert_eq!(method, RectangleMethod::FourPoint);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn errors_name_the_field() {
        let e = ControllerFile::parse("[gains]\nk_v = -1.0\n")
            .expect("parses")
            .validate()
            .expect_err("bad");
        assert!(e.to_string().starts_with("gains.k_v:"), "{e}");
        let e = ControllerFile::parse("[gains]\nkv = 1.0\n").expect_err("unknown key");
        assert!(e.to_string().contains("kv"), "{e}");
        let e = ControllerFile::parse("[rectification]\nsize_m = [1.0, 0.5]\naspect_ratio = 1.0\n")
            .expect("parses")
            .validate()
            .expect_err("contradiction");
        assert!(
            e.to_string().starts_with("rectification.aspect_ratio:"),
            "{e}"
        );
        let e = ControllerFile::parse("[switching]\nenter_fraction = 0.1\nexit_fraction = 0.05\n")
            .expect("parses")
            .validate()
            .expect_err("no hysteresis");
        assert!(e.to_string().starts_with("switching.exit_fraction:"), "{e}");
        for bad in ["0.0", "-1.0", "nan", "inf"] {
            let e = ControllerFile::parse(&format!("[switching]\nstall_s = {bad}\n"))
                .expect("parses")
                .validate()
                .expect_err("no stall time");
            assert!(
                e.to_string().starts_with("switching.stall_s:"),
                "{bad}: {e}"
            );
        }
        let e = ControllerFile::parse(
            "[rectification]\nsize_m = [1.0, 1.0]\n[safety]\nclearance_m = -0.01\n",
        )
        .expect("parses")
        .validate()
        .expect_err("negative clearance");
        assert!(e.to_string().contains("clearance_m"), "{e}");
    }

    #[test]
    fn size_gives_metres() {
        let s = ControllerFile::parse("[rectification]\nsize_m = [1.2, 0.6]\nmethod = \"stratified\"\n[limits]\nmax_linear = 0.03\n")
            .expect("parses")
            .validate()
            .expect("valid");
        assert!(s.metric);
        assert_eq!(s.control.limits.max_linear, Some(0.03));
        assert_eq!(s.control.limits.max_angular, None);
        assert!(matches!(
            s.rectification,
            RectificationMode::Rectangle {
                layout: RectangleLayout {
                    width: 1.2,
                    height: 0.6,
                    ..
                },
                method: RectangleMethod::Stratified
            }
        ));
    }

    /// The geofence: off by default; on, the landmark rectangle grown by
    /// its margin, or `[safety] arena_m`, or its own arena; a bad one names
    /// its field.
    #[test]
    fn the_geofence_is_the_landmarks_with_a_margin_or_its_arena() {
        let size = "[rectification]\nsize_m = [1.2, 0.6]\n";
        let fence = |extra: &str| {
            ControllerFile::parse(&format!("{size}{extra}"))
                .unwrap()
                .validate()
                .map(|s| s.control.geofence)
                .map_err(|e| e.to_string())
        };
        assert_eq!(fence(""), Ok(None));
        assert_eq!(
            fence("[geofence]\nenabled = true\n"),
            Ok(Some([-0.2, 1.4, -0.2, 0.8]))
        );
        assert_eq!(
            fence("[geofence]\nenabled = true\nmargin_m = 0.0\n"),
            Ok(Some([0.0, 1.2, 0.0, 0.6]))
        );
        assert_eq!(
            fence("[safety]\narena_m = [0.0, 2.0, 0.0, 1.0]\n[geofence]\nenabled = true\n"),
            Ok(Some([0.0, 2.0, 0.0, 1.0]))
        );
        assert_eq!(
            fence("[geofence]\nenabled = true\narena_m = [-1.0, 1.0, -1.0, 1.0]\n"),
            Ok(Some([-1.0, 1.0, -1.0, 1.0]))
        );
        for (bad, field) in [
            ("margin_m = -0.1", "geofence.margin_m"),
            ("margin_m = nan", "geofence.margin_m"),
            ("arena_m = [1.0, 0.0, 0.0, 1.0]", "geofence.arena_m"),
            ("arena_m = [0.0, inf, 0.0, 1.0]", "geofence.arena_m"),
        ] {
            let e = fence(&format!("[geofence]\nenabled = true\n{bad}\n")).unwrap_err();
            assert!(e.starts_with(field), "{bad}: {e}");
        }
    }

    /// The filter is on when metres are known, off (not an error) when
    /// they are not, and asking for it without metres names the field.
    #[test]
    fn the_safety_filter_follows_the_landmark_size() {
        let with_size = "[rectification]\nsize_m = [1.2, 0.6]\n[limits]\nmax_linear = 0.03\n";
        let s = ControllerFile::parse(with_size)
            .unwrap()
            .validate()
            .unwrap();
        let f = s.control.safety.expect("on by default with metres");
        assert_eq!(f.max_speed_mps, 0.03);
        assert_eq!(f.arena_m, None);
        let s = ControllerFile::parse(&format!("{with_size}[safety]\nboundary = true\n"))
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(
            s.control.safety.unwrap().arena_m,
            Some([0.0, 1.2, 0.0, 0.6])
        );
        let s = ControllerFile::parse(&format!("{with_size}[safety]\nenabled = false\n"))
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(s.control.safety, None);
        let s = ControllerFile::parse("").unwrap().validate().unwrap();
        assert_eq!(s.control.safety, None, "no size, no filter");
        let e = ControllerFile::parse("[safety]\nenabled = true\n")
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("safety.enabled"), "{e}");
        let e = ControllerFile::parse(&format!("{with_size}[safety]\nrobot_radius_m = -1.0\n"))
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("robot_radius_m"), "{e}");
    }

    /// `[unit] dwell_s`: 0 when absent, the seconds given, a negative one
    /// refused by name; an unknown key of `[unit]` refused.
    #[test]
    fn a_units_dwell_time() {
        let s = ControllerFile::parse("").unwrap().validate().unwrap();
        assert_eq!(s.unit_dwell_s, 0.0);
        let s = ControllerFile::parse("[unit]\ndwell_s = 5.0\n")
            .unwrap()
            .validate()
            .unwrap();
        assert_eq!(s.unit_dwell_s, 5.0);
        let e = ControllerFile::parse("[unit]\ndwell_s = -1.0\n")
            .unwrap()
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("unit.dwell_s"), "{e}");
        assert!(ControllerFile::parse("[unit]\ndwel_s = 5.0\n").is_err());
    }
}
