//! The two-step control law (eq. 16-20) and the controller that runs it on
//! each image: rectify, fit the robots' homography, compute each robot's
//! desired point, switch between the steps with hysteresis, and saturate.
//!
//! Angles follow the paper: a direction `(dx, dy)` has angle
//! `atan2(-dx, dy)` from `+y`, counter-clockwise seen from above (the
//! rectified frame is already oriented that way, see [`crate::rectify`]).
//! Robot kinematics (eq. 13): `x' = -v sin(phi)`, `y' = v cos(phi)`,
//! `phi' = omega`.

use std::collections::HashMap;
use std::f64::consts::PI;

use protocol::{
    ImageObservations, ImageSize, ObservationError, PixelPoint, RobotId, RobotObservation,
};

use crate::error::GeometryError;
use crate::filter::{measure, FilterConfig, LandmarkFilter, RobotFilter};
use crate::formation::{
    centroid, fit_robot_homography, fit_robot_homography_weighted, formation_error_percent,
    least_cost_assignment, rms_radius, RobotHomography,
};
use crate::geometry::{direction_angle, wrap_angle, RectifiedPoint, SimilarityHomography};
pub use crate::kinematics::{drive, Limits};
use crate::leader::{Leader, LeaderTrack};
use crate::motion::{ReferencePose, TargetMotion, Tracking};
use crate::order::Order;
use crate::rectify::{Orientation, Rectification, RectificationMode};
use crate::safety::{Body, SafetyConfig, SafetyFilter};
use crate::spread::{self, Spread};
use crate::start::StartPoses;
pub use protocol::MotionPhase;
pub use protocol::PositioningStatus;
use serde::{Deserialize, Serialize};

/// Control gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// `k_v`, 1/s: linear speed per unit of distance to the goal (step 1).
    pub k_v: f64,
    /// `k_w`, 1/s: angular speed per radian of heading error (both steps).
    pub k_w: f64,
}

impl Default for Gains {
    /// `k_v = 0.1 /s`, `k_w = 1.0 /s`: `k_w` well above `k_v` so that the
    /// stability condition (32) holds for robots starting far from their goal
    /// facing the wrong way.
    fn default() -> Self {
        Self { k_v: 0.1, k_w: 1.0 }
    }
}

/// When to switch from step 1 to step 2 and back, relative to the target
/// formation's RMS radius (so the final position error scales with it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switching {
    /// Enter step 2 when every robot's `rho_m` is below this fraction.
    pub enter_fraction: f64,
    /// Go back to step 1 when some robot's `rho_m` exceeds this fraction
    /// (larger than `enter_fraction`: the hysteresis band).
    pub exit_fraction: f64,
    /// Step 1 has stalled when the formation error has not fallen below
    /// [`STALL_PROGRESS`] of its best for this long, seconds.
    pub stall_s: f64,
}

/// The fraction of its best the formation error must fall below to count
/// as progress (the stall test, [`Switching::stall_s`]).
pub const STALL_PROGRESS: f64 = 0.9;

impl Default for Switching {
    /// Enter at 0.4% of the RMS radius, leave at 1.5%.
    fn default() -> Self {
        Self {
            enter_fraction: 0.004,
            exit_fraction: 0.015,
            stall_s: 20.0,
        }
    }
}

/// Which robot takes which place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AssignmentMode {
    /// Each robot its own place (the paper's labelled robots).
    #[default]
    Fixed,
    /// Identical robots: places re-assigned in step 1 to the least sum of
    /// squared distances on the rectified floor.
    Free,
}

/// How many rotations of the formation the free assignment starts from.
pub const ASSIGNMENT_STARTS: usize = 12;

/// Everything the control law is tuned by.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlConfig {
    /// Gains.
    pub gains: Gains,
    /// Velocity limits.
    pub limits: Limits,
    /// Step switching.
    pub switching: Switching,
    /// The robot pair `(j, k)` whose connecting vector is the heading
    /// reference of step 2; chosen automatically when `None` or not seen.
    pub heading_pair: Option<(RobotId, RobotId)>,
    /// The collision-avoidance filter between the law and the commands
    /// (rectified units must be metres); `None`: the paper's law alone.
    /// Settings that do not validate leave it off: build them through
    /// `ControllerFile::validate`, which names the bad field.
    pub safety: Option<SafetyConfig>,
    /// A robot not seen for up to this long (seconds, by the frames'
    /// capture times, [`FormationController::update_at`]) keeps its last
    /// command, its place predicted from it; then it is stopped. 0: stopped
    /// at once.
    pub hold_s: f64,
    /// Free assignment (identical robots) with this hysteresis: a new
    /// assignment is taken when it lowers the cost by at least this
    /// fraction; `None`: each robot its own place.
    pub assignment: Option<f64>,
    /// Temporal filtering of the landmarks and the robots
    /// ([`crate::filter`]); `None`: every frame on its own (the paper).
    /// It needs the frames' capture times ([`FormationController::update_at`]).
    pub filter: Option<FilterConfig>,
    /// The geofence `[x_min, x_max, y_min, y_max]` on the rectified floor
    /// frame: a robot seen outside it is stopped
    /// ([`CommandStatus::OutOfArena`]) until it is seen inside again, an
    /// obstacle to the safety filter where it stands. Independent of the
    /// filter's boundary. `None`: no geofence.
    pub geofence: Option<[f64; 4]>,
}

/// The step of the control law.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Step 1: reach the formation up to orientation (eq. 18).
    Reach = 1,
    /// Step 2: rotate in place to the formation's relative headings (eq. 19-20).
    Align = 2,
}

impl Step {
    /// 1 or 2.
    pub fn number(self) -> u8 {
        self as u8
    }
}

/// Step 1 (eq. 18): `v = k_v rho_m`, `omega = k_w wrap(alpha_m - pi)`.
pub fn step_one(rho: f64, alpha: f64, gains: &Gains) -> (f64, f64) {
    (gains.k_v * rho, gains.k_w * wrap_angle(alpha - PI))
}

/// Step 2 (eq. 19-20): `v = 0`,
/// `omega = -k_w wrap((phi_m - psi_rm) - (phi'_m - psi'_rm))`.
pub fn step_two(
    phi: f64,
    psi_r: f64,
    target_phi: f64,
    target_psi_r: f64,
    gains: &Gains,
) -> (f64, f64) {
    (
        0.0,
        -gains.k_w * wrap_angle((phi - psi_r) - (target_phi - target_psi_r)),
    )
}

/// Why a robot got the command it got: the wire's
/// [`protocol::CommandState`], so that the law's verdict reaches the status
/// unchanged.
pub use protocol::CommandState as CommandStatus;

/// Below this speed of its place (m/s) a tracked robot's point ahead
/// aims along the robot's own heading, not the place's direction of travel.
const TRACK_MIN_SPEED: f64 = 1e-3;

/// The tracking law of a moving place (the virtual structure): the point
/// `a = p + l h` ahead of the robot (`h` its heading's unit vector) is a
/// single integrator that tracks `g = d + l t` (`t` the place's direction
/// of travel, or `h` while the place stands), `u = g' + k (g - a)` with
/// `g' = d' + l omega_t J t` (`omega_t = (d' x d'') / |d'|^2`, the turn
/// of the place's direction), mapped to the unicycle as the Robotarium
/// does: `v = u . h`, `omega = u . h_left / l`. So the robot's centre, not
/// its point ahead, ends on the place, with no lag on a curve.
pub fn track(
    p: RectifiedPoint,
    phi: f64,
    d: RectifiedPoint,
    (d_dot, d_ddot): ([f64; 2], [f64; 2]),
    gain: f64,
    lookahead: f64,
) -> (f64, f64) {
    let (s, c) = phi.sin_cos();
    let h = [-s, c];
    let left = [-c, -s];
    let speed = d_dot[0].hypot(d_dot[1]);
    let (t, turn) = if speed > TRACK_MIN_SPEED {
        (
            [d_dot[0] / speed, d_dot[1] / speed],
            (d_dot[0] * d_ddot[1] - d_dot[1] * d_ddot[0]) / (speed * speed),
        )
    } else {
        (h, 0.0)
    };
    let g_dot = [
        d_dot[0] - lookahead * turn * t[1],
        d_dot[1] + lookahead * turn * t[0],
    ];
    let u = [
        g_dot[0] + gain * (d.x + lookahead * t[0] - p.x - lookahead * h[0]),
        g_dot[1] + gain * (d.y + lookahead * t[1] - p.y - lookahead * h[1]),
    ];
    (
        u[0] * h[0] + u[1] * h[1],
        (u[0] * left[0] + u[1] * left[1]) / lookahead,
    )
}

/// A travelling formation's state in one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionReport {
    /// The phase.
    pub phase: MotionPhase,
    /// Seconds since the motion's start (negative before it).
    pub path_time_s: f64,
    /// The formation's reference then, on the landmark frame.
    pub reference: ReferencePose,
}

/// The formation's travel: the path, its clock and this frame's
/// reference on the current floor frame.
#[derive(Debug, Clone)]
struct Travel {
    motion: TargetMotion,
    // The first frame's time: the path's clock starts from it.
    first_s: f64,
    phase: MotionPhase,
    // The target's floor frame onto the landmark frame.
    to_landmarks: Option<RobotHomography>,
    // The centroid of every target place.
    target_centroid: RectifiedPoint,
    // This frame: the formation's centre, velocity and turn rate on the
    // current floor frame.
    anchor: RectifiedPoint,
    velocity: [f64; 2],
    rate: f64,
    acceleration: [f64; 2],
    rate_dot: f64,
    // Standing (forming before the start, or at a corner of a path):
    // the formation's velocity and turn rate as it next sets off, on the
    // current floor frame.
    upcoming_velocity: [f64; 2],
    upcoming_rate: f64,
}

impl Travel {
    /// The velocity and acceleration of the place now at `d`: with `q =
    /// d - anchor`, `w = V + r J q` and `w' = V' + r' J q - r^2 q`.
    fn place_motion(&self, d: RectifiedPoint) -> ([f64; 2], [f64; 2]) {
        let q = [d.x - self.anchor.x, d.y - self.anchor.y];
        let (r, r1) = (self.rate, self.rate_dot);
        (
            [self.velocity[0] - r * q[1], self.velocity[1] + r * q[0]],
            [
                self.acceleration[0] - r1 * q[1] - r * r * q[0],
                self.acceleration[1] + r1 * q[0] - r * r * q[1],
            ],
        )
    }

    /// The direction the place now at `d` sets off in when the
    /// formation next moves (the paper's angle convention).
    fn upcoming_direction(&self, d: RectifiedPoint) -> Option<f64> {
        let q = [d.x - self.anchor.x, d.y - self.anchor.y];
        let w = [
            self.upcoming_velocity[0] - self.upcoming_rate * q[1],
            self.upcoming_velocity[1] + self.upcoming_rate * q[0],
        ];
        (w[0].hypot(w[1]) > TRACK_MIN_SPEED).then(|| direction_angle(w[0], w[1]))
    }
}

/// A place's velocity too small to give it a direction.
fn is_standing(v: [f64; 2]) -> bool {
    v[0].hypot(v[1]) <= TRACK_MIN_SPEED
}

/// The rigid map between the landmark frame and the floor frame of
/// `rect`, fitted to the four corners: with `onto_floor` from the landmark
/// frame onto the floor (`desired_point` of a landmark-frame point gives
/// its floor point), else back. None without the four corners or for the
/// parallel camera.
fn landmark_map(
    mode: &RectificationMode,
    rect: &Rectification,
    landmarks: &[protocol::LandmarkObservation],
    onto_floor: bool,
) -> Option<RobotHomography> {
    let RectificationMode::Rectangle { layout, .. } = mode else {
        return None;
    };
    let pairs = layout.corners_on_floor(rect, landmarks)?;
    let floor: Vec<RectifiedPoint> = pairs.iter().map(|p| p.0).collect();
    let frame: Vec<RectifiedPoint> = pairs.iter().map(|p| p.1).collect();
    match onto_floor {
        true => fit_robot_homography(&floor, &frame).ok(),
        false => fit_robot_homography(&frame, &floor).ok(),
    }
}

/// One robot's command and the law's diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotCommand {
    /// Robot id.
    pub id: RobotId,
    /// Linear speed `v`, rectified units per second (m/s with a known size).
    pub linear: f64,
    /// Angular speed `omega`, rad/s, positive counter-clockwise seen from above.
    pub angular: f64,
    /// The step that produced it.
    pub step: Step,
    /// Why.
    pub status: CommandStatus,
    /// `rho_m`, distance to the desired point (NaN when not seen).
    pub rho: f64,
    /// `alpha_m = psi_m - phi_m`, radians (NaN without a heading).
    pub alpha: f64,
    /// Desired point on the floor frame (NaN when it could not be computed).
    pub desired: RectifiedPoint,
    /// Desired point in the current image.
    pub desired_pixel: Option<PixelPoint>,
    /// Where the robot is on the floor frame and its heading (the filtered
    /// estimate when filtering), when it was seen in this image.
    pub position: Option<(RectifiedPoint, Option<f64>)>,
    /// The safety filter holds it back, for this robot.
    pub held_by: Option<RobotId>,
}

impl RobotCommand {
    fn stop(id: RobotId, step: Step, status: CommandStatus) -> Self {
        Self {
            id,
            linear: 0.0,
            angular: 0.0,
            step,
            status,
            rho: f64::NAN,
            alpha: f64::NAN,
            desired: RectifiedPoint::new(f64::NAN, f64::NAN),
            desired_pixel: None,
            position: None,
            held_by: None,
        }
    }
}

/// A robot of the target image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetRobot {
    /// Robot id.
    pub id: RobotId,
    /// Its point in the target's floor frame.
    pub point: RectifiedPoint,
    /// Its heading `phi'_m`, if the target image shows it.
    pub heading: Option<f64>,
}

/// The target image, rectified once.
#[derive(Debug, Clone)]
pub struct Target {
    robots: Vec<TargetRobot>,
    index: HashMap<RobotId, usize>,
    // Its floor frame onto the landmark frame.
    to_landmarks: Option<RobotHomography>,
    rectification: Rectification,
    image_size: ImageSize,
    default_pair: (usize, usize),
}

fn robot_heading(
    r: &RobotObservation,
    rect: &Rectification,
    centre: RectifiedPoint,
) -> Option<f64> {
    let f = rect.rectify(r.front?)?;
    let (dx, dy) = (f.x - centre.x, f.y - centre.y);
    (dx != 0.0 || dy != 0.0).then(|| direction_angle(dx, dy))
}

impl Target {
    /// Rectifies the target image's observations.
    pub fn new(obs: &ImageObservations, mode: &RectificationMode) -> Result<Self, GeometryError> {
        obs.validate()?;
        let rectification = mode.rectify(&obs.landmarks, obs.image_size)?;
        let mut robots = Vec::with_capacity(obs.robots.len());
        for r in &obs.robots {
            let point = rectification
                .rectify(r.pixel)
                .ok_or(GeometryError::RobotOffFloor(r.id))?;
            robots.push(TargetRobot {
                id: r.id,
                point,
                heading: robot_heading(r, &rectification, point),
            });
        }
        let points: Vec<RectifiedPoint> = robots.iter().map(|r| r.point).collect();
        if points.len() >= 2 && !(rms_radius(&points) > 0.0) {
            return Err(GeometryError::DegenerateTarget);
        }
        let index = robots.iter().enumerate().map(|(i, r)| (r.id, i)).collect();
        // Step 2's default reference pair: far apart for a well-defined angle.
        let far_from = |p: RectifiedPoint| {
            points
                .iter()
                .enumerate()
                .fold((0, -1.0), |(bi, bd), (i, q)| {
                    if q.distance(p) > bd {
                        (i, q.distance(p))
                    } else {
                        (bi, bd)
                    }
                })
                .0
        };
        let default_pair = if points.len() >= 2 {
            let c = RectifiedPoint::new(
                points.iter().map(|p| p.x).sum::<f64>() / points.len() as f64,
                points.iter().map(|p| p.y).sum::<f64>() / points.len() as f64,
            );
            let j = far_from(c);
            (j, far_from(points[j]))
        } else {
            (0, 0)
        };
        let to_landmarks = landmark_map(mode, &rectification, &obs.landmarks, false);
        Ok(Self {
            robots,
            index,
            to_landmarks,
            rectification,
            image_size: obs.image_size,
            default_pair,
        })
    }

    /// The target robots, in the order of the target observations.
    pub fn robots(&self) -> &[TargetRobot] {
        &self.robots
    }

    /// The target image's rectification.
    pub fn rectification(&self) -> &Rectification {
        &self.rectification
    }

    /// The target image's size.
    pub fn image_size(&self) -> ImageSize {
        self.image_size
    }

    /// RMS radius of the whole target formation, floor units.
    pub fn rms_radius(&self) -> f64 {
        let pts: Vec<RectifiedPoint> = self.robots.iter().map(|r| r.point).collect();
        rms_radius(&pts)
    }
}

/// What one controller update produced.
#[derive(Debug, Clone, Default)]
pub struct ControlOutput {
    /// The step in force after this update.
    pub step: Option<Step>,
    /// The robots' homography (None when the frame was unusable).
    pub homography: Option<RobotHomography>,
    /// The target homography `H^d` of eq. (12).
    pub target_homography: Option<SimilarityHomography>,
    /// One command per target robot, in target order.
    pub commands: Vec<RobotCommand>,
    /// Robots seen in the current image but absent from the target: ignored.
    pub unknown: Vec<RobotId>,
    /// Orientation of the current image.
    pub orientation: Option<Orientation>,
    /// RMS formation error over the common robots, percent of their target
    /// RMS radius.
    pub formation_error_percent: f64,
    /// The reference pair used in step 2, when it ran.
    pub heading_pair: Option<(RobotId, RobotId)>,
    /// How long step 1 has made no progress, seconds, once that is at
    /// least [`Switching::stall_s`] (None: not stalled).
    pub stalled_s: Option<f64>,
    /// A travelling formation's phase and reference (None: no motion).
    pub motion: Option<MotionReport>,
    /// Driving the robots to their start poses (None: a trial).
    pub positioning: Option<PositioningStatus>,
}

/// The robots on their way to their start poses ([`crate::start`]).
#[derive(Debug, Clone)]
struct Positioning {
    // Per target robot: its pose on the landmark frame, if it has one.
    goals: Vec<Option<[f64; 3]>>,
    tolerance_m: f64,
    tolerance_rad: f64,
    done: bool,
    detours: Detours,
    // Per target robot: within reach of its point, turning in place.
    turning: Vec<bool>,
}

/// A robot on its way to its start pose drives until this fraction of
/// the position tolerance, then turns in place.
const TURN_FRACTION: f64 = 0.25;

/// A robot on its way to its start pose that has come no closer by
/// [`PROGRESS_M`] for this long gets a detour, seconds.
const STUCK_S: f64 = 8.0;
/// What counts as coming closer, metres.
const PROGRESS_M: f64 = 0.01;
/// How far aside the detour's point is, metres ...
const DETOUR_M: f64 = 0.25;
/// ... and how long it may take, seconds.
const DETOUR_S: f64 = 12.0;

/// The deadlock breaker of robots driven to points (start poses, a
/// leader's followers): per target robot, its least distance to go so far
/// and since when, its detour (a point aside and until when) and how many
/// it has had.
#[derive(Debug, Clone)]
struct Detours {
    best_m: Vec<f64>,
    best_at_s: Vec<f64>,
    detour: Vec<Option<(RectifiedPoint, f64)>>,
    detours: Vec<u32>,
}

impl Detours {
    /// None yet, for `n` robots.
    fn new(n: usize) -> Self {
        Self {
            best_m: vec![f64::INFINITY; n],
            best_at_s: vec![f64::NAN; n],
            detour: vec![None; n],
            detours: vec![0; n],
        }
    }

    /// Where robot `i` at `p` heads now for its goal at `goal` at `now`
    /// (both on this frame's floor): the goal, or a detour's point.
    /// The Robotarium's deadlock breaker: a robot held for [`STUCK_S`]
    /// goes [`DETOUR_M`] aside of its line to the goal, left and right in
    /// turn, then on. Within `tolerance_m` of its goal it is there.
    fn heading_for(
        &mut self,
        i: usize,
        p: RectifiedPoint,
        goal: RectifiedPoint,
        now: f64,
        tolerance_m: f64,
    ) -> RectifiedPoint {
        let to_go = p.distance(goal);
        if !now.is_finite() || to_go <= tolerance_m {
            self.detour[i] = None;
            self.best_m[i] = to_go;
            self.best_at_s[i] = now;
            return goal;
        }
        if let Some((aside, until)) = self.detour[i] {
            if p.distance(aside) > 0.03 && now < until {
                return aside;
            }
            self.detour[i] = None;
            self.best_m[i] = to_go;
            self.best_at_s[i] = now;
        }
        if !(to_go > self.best_m[i] - PROGRESS_M) || self.best_at_s[i].is_nan() {
            self.best_m[i] = to_go;
            self.best_at_s[i] = now;
        } else if now - self.best_at_s[i] >= STUCK_S {
            let side = if self.detours[i].is_multiple_of(2) {
                1.0
            } else {
                -1.0
            };
            self.detours[i] += 1;
            let (dx, dy) = ((goal.x - p.x) / to_go, (goal.y - p.y) / to_go);
            let aside = RectifiedPoint::new(p.x - side * DETOUR_M * dy, p.y + side * DETOUR_M * dx);
            self.detour[i] = Some((aside, now + DETOUR_S));
            return aside;
        }
        goal
    }
}

/// The controller: the target, the step state and reusable buffers.
#[derive(Debug, Clone)]
pub struct FormationController {
    config: ControlConfig,
    mode: RectificationMode,
    target: Target,
    step: Step,
    output: ControlOutput,
    // Per update, for the common robots, in target order.
    current: Vec<RectifiedPoint>,
    targets: Vec<RectifiedPoint>,
    desired: Vec<RectifiedPoint>,
    // Per target robot: where it is in the current observations, or usize::MAX.
    seen: Vec<usize>,
    seen_point: Vec<RectifiedPoint>,
    seen_heading: Vec<Option<f64>>,
    seen_status: Vec<CommandStatus>,
    // Per target robot: its agent is down.
    offline: Vec<bool>,
    // The safety filter and, per update, the robots it sees (with the
    // index of their command).
    safety: Option<SafetyFilter>,
    // Per target robot: seen on the floor at least once (`seen_point`
    // holds where it was last seen), when, and its last driven command.
    placed: Vec<bool>,
    last_seen_s: Vec<f64>,
    last_driven_s: Vec<f64>,
    last_command: Vec<Option<(f64, f64)>>,
    landmark_filter: Option<LandmarkFilter>,
    robot_filter: Option<RobotFilter>,
    now_s: f64,
    // The time between this frame and the one before (NaN: none yet).
    frame_dt_s: f64,
    bodies: Vec<Body>,
    body_of: Vec<usize>,
    best_error: f64,
    best_at_s: f64,
    place_of: Vec<usize>,
    estopped: bool,
    travel: Option<Travel>,
    // This frame: the landmark frame onto the floor frame.
    floor_map: Option<RobotHomography>,
    start: Option<Positioning>,
    leader: Option<LeaderState>,
    weights: Vec<f64>,
    // The spread of a dense formation's places while the robots reach
    // them (None: not decided yet).
    spread: Option<Spread>,
    // This frame's spread factor (1: none) and the last frame's, and,
    // while spread, the places themselves (`desired` holds them spread).
    spread_now: f64,
    spread_last: f64,
    unspread: Vec<RectifiedPoint>,
    // The order of arrival of enclosed places (None: not decided yet),
    // whether it held a robot this frame, and per update the place of
    // each robot seen and every place as the law puts it.
    order: Option<Order>,
    ordered: bool,
    // The last frame's report found the formation stalled.
    stalled: bool,
    place_seen: Vec<usize>,
    all_places: Vec<RectifiedPoint>,
}

/// A leader robot's state ([`crate::leader`]).
#[derive(Debug, Clone)]
struct LeaderState {
    config: Leader,
    // Its index among the target robots (None: not in the target).
    index: Option<usize>,
    track: LeaderTrack,
    // This frame: its velocity (the followers' places') on the floor
    // frame, and its speed along its heading.
    velocity: [f64; 2],
    speed: f64,
    // The followers' deadlock breaker: one held behind the leader (the
    // fit cannot slide its place away, as it does without a leader) goes
    // aside.
    detours: Detours,
}

/// A leader's follower this close to its place is there (no detour):
/// above a tracking lag, metres.
const FOLLOWER_THERE_M: f64 = 0.05;

const NOT_SEEN: usize = usize::MAX;

/// The largest distance of a point of `current` from its pair in `desired`.
fn farthest(current: &[RectifiedPoint], desired: &[RectifiedPoint]) -> f64 {
    current
        .iter()
        .zip(desired)
        .fold(0.0f64, |m, (p, d)| m.max(p.distance(*d)))
}

impl FormationController {
    /// A controller for `target`, starting in step 1.
    pub fn new(config: ControlConfig, mode: RectificationMode, target: Target) -> Self {
        let n = target.robots.len();
        Self {
            config,
            mode,
            step: Step::Reach,
            output: ControlOutput {
                commands: Vec::with_capacity(n),
                ..ControlOutput::default()
            },
            current: Vec::with_capacity(n),
            targets: Vec::with_capacity(n),
            desired: Vec::with_capacity(n),
            seen: vec![NOT_SEEN; n],
            seen_point: vec![RectifiedPoint::default(); n],
            seen_heading: vec![None; n],
            seen_status: vec![CommandStatus::Missing; n],
            offline: vec![false; n],
            safety: config.safety.and_then(|c| SafetyFilter::new(c).ok()),
            placed: vec![false; n],
            last_seen_s: vec![f64::NAN; n],
            last_driven_s: vec![f64::NAN; n],
            last_command: vec![None; n],
            landmark_filter: config.filter.map(LandmarkFilter::new),
            robot_filter: config.filter.map(|f| RobotFilter::new(f, n)),
            now_s: f64::NAN,
            frame_dt_s: f64::NAN,
            bodies: Vec::with_capacity(n),
            body_of: Vec::with_capacity(n),
            best_error: f64::NAN,
            best_at_s: f64::NAN,
            place_of: (0..n).collect(),
            estopped: false,
            travel: None,
            floor_map: None,
            start: None,
            leader: None,
            weights: Vec::with_capacity(n),
            spread: None,
            spread_now: 1.0,
            spread_last: 1.0,
            unspread: Vec::with_capacity(n),
            order: None,
            ordered: false,
            stalled: false,
            place_seen: Vec::with_capacity(n),
            all_places: Vec::with_capacity(n),
            target,
        }
    }

    /// One robot of the formation is its leader ([`crate::leader`]): the
    /// controller never commands it ([`CommandStatus::Leader`]), pins the
    /// fit to it, has the followers track their places with its velocity
    /// as feedforward, and keeps them clear of it as of an obstacle it
    /// cannot command.
    pub fn with_leader(mut self, leader: Option<Leader>) -> Self {
        self.leader = leader.map(|config| LeaderState {
            index: self.target.index.get(&config.robot).copied(),
            track: LeaderTrack::new(config.window_s),
            config,
            velocity: [0.0, 0.0],
            speed: 0.0,
            detours: Detours::new(self.target.robots.len()),
        });
        self
    }

    /// The leader's track, with this frame's measurement on the landmark
    /// frame (the floor frame where there is none), and the velocity it
    /// gives on this frame's floor.
    fn follow_leader(&mut self) {
        let now = self.now_s;
        let map = self.floor_map;
        let Some(l) = self.leader.as_mut() else {
            return;
        };
        let Some(i) = l.index else {
            return;
        };
        let (s, c) = map.map_or(0.0, |m| m.rotation).sin_cos();
        if self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active {
            let p = self.seen_point[i];
            // On the landmark frame: t = c' + R(-theta) (p - c).
            let q = match map {
                Some(m) => {
                    let d = [p.x - m.current_centroid.x, p.y - m.current_centroid.y];
                    [
                        m.target_centroid.x + c * d[0] + s * d[1],
                        m.target_centroid.y - s * d[0] + c * d[1],
                    ]
                }
                None => [p.x, p.y],
            };
            l.track.push(now, q);
        } else if !(now - self.last_seen_s[i] <= l.config.window_s) {
            l.track.clear();
        }
        let v = l.track.feedforward();
        l.velocity = [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        l.speed = self.seen_heading[i].map_or(0.0, |phi| {
            let (sp, cp) = phi.sin_cos();
            -sp * l.velocity[0] + cp * l.velocity[1]
        });
    }

    /// Instead of a trial, the robots are driven to `start`'s poses and
    /// held there once every one is within both tolerances
    /// ([`crate::start`]): each goes to its point with step 1's law (a
    /// robot without a pose holds still), through the safety filter, and
    /// turns in place to its heading once within the position tolerance.
    pub fn with_start(mut self, start: Option<StartPoses>) -> Self {
        self.start = start.map(|s| Positioning {
            goals: self
                .target
                .robots
                .iter()
                .map(|r| s.poses.get(&r.id).copied())
                .collect(),
            tolerance_m: s.position_tolerance_m,
            tolerance_rad: s.heading_tolerance_rad,
            done: false,
            detours: Detours::new(self.target.robots.len()),
            turning: vec![false; self.target.robots.len()],
        });
        self
    }

    /// The formation travels along `motion` ([`crate::motion`]): it forms
    /// at the path's start, follows the path from `start_s` after the
    /// first frame (the tracking law, [`track`]), and at its end forms
    /// and aligns with the two steps. The path's clock is the frames'
    /// capture times ([`FormationController::update_at`]).
    pub fn with_motion(mut self, motion: Option<TargetMotion>) -> Self {
        let pts: Vec<RectifiedPoint> = self.target.robots.iter().map(|r| r.point).collect();
        let target_centroid = centroid(&pts);
        self.travel = motion.map(|motion| Travel {
            motion,
            first_s: f64::NAN,
            phase: MotionPhase::Forming,
            to_landmarks: self.target.to_landmarks,
            target_centroid,
            anchor: RectifiedPoint::new(f64::NAN, f64::NAN),
            velocity: [0.0, 0.0],
            rate: 0.0,
            acceleration: [0.0, 0.0],
            rate_dot: 0.0,
            upcoming_velocity: [0.0, 0.0],
            upcoming_rate: 0.0,
        });
        self
    }

    /// The operator's emergency stop: while latched every command is a
    /// stop ([`CommandStatus::EStopped`]), the filter predicts the robots
    /// standing, and no stall is counted. The law keeps estimating.
    pub fn set_estopped(&mut self, estopped: bool) {
        self.estopped = estopped;
    }

    /// Whether the emergency stop is latched.
    pub fn estopped(&self) -> bool {
        self.estopped
    }

    /// Every command a stop, while the emergency stop is latched.
    fn apply_estop(&mut self) {
        if !self.estopped {
            return;
        }
        for cmd in &mut self.output.commands {
            cmd.linear = 0.0;
            cmd.angular = 0.0;
            cmd.status = CommandStatus::EStopped;
            cmd.held_by = None;
        }
        self.best_error = f64::NAN;
    }

    /// The spread of a dense formation's places ([`crate::spread`]; None
    /// until the first fit, or where it does not apply).
    pub fn spread(&self) -> Option<&Spread> {
        self.spread.as_ref()
    }

    /// The safety filter in force.
    pub fn safety(&self) -> Option<&SafetyFilter> {
        self.safety.as_ref()
    }

    /// The step in force.
    pub fn step(&self) -> Step {
        self.step
    }

    /// The target.
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The configuration.
    pub fn config(&self) -> &ControlConfig {
        &self.config
    }

    /// Replaces the target (e.g. a new target published at run time); the
    /// law restarts in step 1. Offline marks are kept.
    pub fn set_target(&mut self, target: Target) {
        let offline: Vec<RobotId> = self.offline_robots().collect();
        let estopped = self.estopped;
        let motion = self.travel.take().map(|t| t.motion);
        *self = Self::new(self.config, self.mode, target).with_motion(motion);
        self.set_offline(&offline);
        self.estopped = estopped;
    }

    /// Marks the robots whose agents are down: they are left out of the
    /// formation (the others form up without them) and get a stop.
    pub fn set_offline(&mut self, robots: &[RobotId]) {
        for (flag, r) in self.offline.iter_mut().zip(&self.target.robots) {
            *flag = robots.contains(&r.id);
        }
    }

    /// The robots marked offline.
    pub fn offline_robots(&self) -> impl Iterator<Item = RobotId> + '_ {
        self.target
            .robots
            .iter()
            .zip(&self.offline)
            .filter(|(_, &o)| o)
            .map(|(r, _)| r.id)
    }

    /// The last output.
    pub fn output(&self) -> &ControlOutput {
        &self.output
    }

    /// Current and desired floor points of the common robots of the last
    /// successful update, paired by index.
    pub fn current_and_desired(&self) -> (&[RectifiedPoint], &[RectifiedPoint]) {
        (&self.current, &self.desired)
    }

    /// The paper's inter-robot distance error of the last update, percent.
    /// O(N^2): for reports.
    pub fn distance_error_percent(&self) -> f64 {
        crate::formation::distance_error_percent(&self.current, &self.desired)
    }

    fn halt(&mut self, err: GeometryError) -> GeometryError {
        let out = &mut self.output;
        out.commands.clear();
        // An unusable frame (a lost one, say) is not a stop of everybody:
        // a robot driven within `hold_s` keeps its command.
        for (i, r) in self.target.robots.iter().enumerate() {
            out.commands.push(held_or(
                r.id,
                self.step,
                self.last_command[i].filter(|_| {
                    self.now_s - self.last_driven_s[i] <= self.config.hold_s && !self.offline[i]
                }),
                CommandStatus::Halted,
            ));
        }
        self.hold_apart();
        self.apply_estop();
        let out = &mut self.output;
        if let Some(f) = &mut self.robot_filter {
            if self.now_s.is_finite() {
                for (i, c) in out.commands.iter().enumerate() {
                    f.commanded(i, self.now_s, c.linear, c.angular);
                }
            }
        }
        out.homography = None;
        out.target_homography = None;
        out.formation_error_percent = f64::NAN;
        out.heading_pair = None;
        out.step = Some(self.step);
        self.current.clear();
        self.desired.clear();
        err
    }

    /// On a frame it cannot use, a held command was filtered for an
    /// earlier frame only: nothing keeps it from driving its robot into
    /// another for the whole hold (random-24-star-1075 closed two robots'
    /// centres from 0.1439 m to 0.1289 m, a contact, in the 1 s of an
    /// unusable stretch). So, with the safety filter on, a held robot
    /// that drives (`v != 0`) is stopped when any other robot's last seen
    /// centre is within the filter's floor plus what the two could close
    /// from the older of their sightings until the next frame (one more
    /// frame interval, as the last two frames were apart; `hold_s` before
    /// a second frame), at its own speed and the other's at the filter's
    /// `max_speed_mps`. Each frame decides again, with the sightings one
    /// frame older; without frames the agents' watchdogs stop the robots.
    /// A robot with no one that near keeps its command; one turning in
    /// place, too.
    fn hold_apart(&mut self) {
        let (Some(s), true) = (self.config.safety, self.safety.is_some()) else {
            return;
        };
        let next = match self.frame_dt_s {
            dt if dt > 0.0 => dt.min(self.config.hold_s),
            _ => self.config.hold_s,
        };
        let n = self.target.robots.len();
        for i in 0..n {
            let cmd = &self.output.commands[i];
            if cmd.linear == 0.0 || !self.last_seen_s[i].is_finite() {
                continue;
            }
            let v = cmd.linear.abs();
            let (p, t) = (self.seen_point[i], self.last_seen_s[i]);
            let near = (0..n).any(|j| {
                let tj = self.last_seen_s[j];
                if j == i || !tj.is_finite() {
                    return false;
                }
                let horizon = self.now_s - t.min(tj) + next;
                let gap = p.distance(self.seen_point[j]) - s.floor_distance();
                !(gap > (v + s.max_speed_mps) * horizon)
            });
            if near {
                let id = self.target.robots[i].id;
                self.output.commands[i] = RobotCommand::stop(id, self.step, CommandStatus::Halted);
            }
        }
    }

    /// Runs the law on one current image. On error the output holds a stop
    /// for every target robot (fewer than two common robots stops everyone).
    /// O(N) and, once the buffers have grown to the target's size, free of
    /// allocation.
    pub fn update(&mut self, obs: &ImageObservations) -> Result<&ControlOutput, GeometryError> {
        self.update_at(obs, f64::NAN)
    }

    /// [`FormationController::update`] for a frame captured at `time_s`
    /// (seconds, any monotonic clock): robots not seen are predicted for
    /// up to `hold_s` (NaN: no time, no prediction).
    pub fn update_at(
        &mut self,
        obs: &ImageObservations,
        time_s: f64,
    ) -> Result<&ControlOutput, GeometryError> {
        self.frame_dt_s = time_s - self.now_s;
        self.now_s = time_s;
        match self.update_inner(obs) {
            Ok(()) => Ok(&self.output),
            Err(e) => Err(self.halt(e)),
        }
    }

    /// One frame through the pipeline: estimate (rectify, measure and
    /// filter the robots), fit and switch, the law, the safety filter,
    /// the emergency stop; then the commands go back to the filter's
    /// prediction, and the output's report is written.
    fn update_inner(&mut self, obs: &ImageObservations) -> Result<(), GeometryError> {
        self.output.motion = None;
        let rect = self.estimate(obs)?;
        self.follow_leader();
        let (fit, placement) = self.fit_and_place()?;
        let radius = rms_radius(&self.targets);
        let (pair, psi) = self.switch_step(radius);
        self.law(&rect, psi);
        self.keep_apart(&placement);
        self.apply_estop();
        self.remember_commands();
        self.report(fit, radius, pair);
        Ok(())
    }

    /// The estimate of one frame: the landmarks (filtered) rectify the
    /// image, and each robot seen is matched to its target, measured on
    /// the rectified floor (filtered) and classified (`seen_status`).
    fn estimate(&mut self, obs: &ImageObservations) -> Result<Rectification, GeometryError> {
        if obs.image_size.width == 0 || obs.image_size.height == 0 {
            return Err(ObservationError::EmptyImage {
                width: obs.image_size.width,
                height: obs.image_size.height,
            }
            .into());
        }
        let filtering = self.now_s.is_finite();
        let travels = self.travel.is_some() || self.start.is_some() || self.leader.is_some();
        let (rect, map) = match (&mut self.landmark_filter, filtering) {
            (Some(f), true) => {
                let landmarks = f.update(&obs.landmarks, self.now_s, self.config.hold_s);
                let rect = self.mode.rectify(landmarks, obs.image_size)?;
                let map = travels.then(|| landmark_map(&self.mode, &rect, landmarks, true));
                (rect, map.flatten())
            }
            _ => {
                let rect = self.mode.rectify(&obs.landmarks, obs.image_size)?;
                let map = travels.then(|| landmark_map(&self.mode, &rect, &obs.landmarks, true));
                (rect, map.flatten())
            }
        };
        self.floor_map = map;
        let sigma_px = self
            .landmark_filter
            .as_ref()
            .map_or(1.0, LandmarkFilter::pixel_sigma_px);
        self.output.orientation = Some(rect.orientation());
        self.output.unknown.clear();
        self.seen.iter_mut().for_each(|s| *s = NOT_SEEN);

        // Match current robots to target robots and rectify them.
        for (k, r) in obs.robots.iter().enumerate() {
            if !r.pixel.is_finite() || !r.front.is_none_or(|f| f.is_finite()) {
                return Err(ObservationError::NonFinite {
                    what: format!("robot {} point", r.id),
                }
                .into());
            }
            let Some(&i) = self.target.index.get(&r.id) else {
                self.output.unknown.push(r.id);
                continue;
            };
            if self.seen[i] != NOT_SEEN {
                return Err(ObservationError::DuplicateRobot(r.id).into());
            }
            self.seen[i] = k;
            // An offline robot is measured too: out of the formation, but
            // an obstacle to the others' safety filter where it stands.
            let measured = match (&mut self.robot_filter, filtering) {
                (Some(f), true) => measure(&rect, r.pixel, r.front, sigma_px).map(|m| {
                    let e = f.update(i, &m, self.now_s);
                    (e.point, e.heading)
                }),
                _ => rect
                    .rectify(r.pixel)
                    .map(|p| (p, robot_heading(r, &rect, p))),
            };
            match measured {
                Some((p, heading)) => {
                    self.seen_point[i] = p;
                    self.seen_heading[i] = heading;
                    self.seen_status[i] = match self.config.geofence {
                        Some([x0, x1, y0, y1])
                            if !(p.x >= x0 && p.x <= x1 && p.y >= y0 && p.y <= y1) =>
                        {
                            CommandStatus::OutOfArena
                        }
                        _ => CommandStatus::Active,
                    };
                    self.placed[i] = true;
                    self.last_seen_s[i] = self.now_s;
                }
                None => self.seen_status[i] = CommandStatus::OffFloor,
            }
            if self.offline[i] {
                self.seen_status[i] = CommandStatus::Offline;
            }
        }
        Ok(rect)
    }

    /// The robots' homography of the robots seen now (re-assigned to
    /// their places first, where the assignment is free), and each one's
    /// desired point under it (`desired`).
    fn fit_and_place(&mut self) -> Result<(RobotHomography, RobotHomography), GeometryError> {
        let mut fit = self.fit()?;
        if let (Some(hysteresis), Step::Reach) = (self.config.assignment, self.step) {
            if self.reassign(&fit, hysteresis) {
                fit = self.fit()?;
            }
        }
        let k = self.spread_factor();
        let placement = match self.place_on_path(&fit) {
            Some(p) => p,
            // The leader decides where the formation stands.
            None if self.leader.is_some() => fit,
            None => self.inside_arena(fit, k),
        };
        let c = placement.current_centroid;
        self.spread_now = k;
        self.desired.clear();
        self.unspread.clear();
        let ordered = self.own_reach() && self.order.as_ref().is_some_and(|o| o.active());
        for t in &self.targets {
            let d = placement.desired_point(*t);
            if k > 1.0 || ordered {
                self.unspread.push(d);
            }
            self.desired.push(spread::scaled(k, c, d));
        }
        if k > 1.0 {
            let far = farthest(&self.current, &self.desired);
            if let (Some(s), Some(c)) = (&mut self.spread, &self.config.safety) {
                s.update(c, far, self.now_s);
            }
        }
        self.ordered = false;
        if let (true, Some(o), Some(config)) = (ordered, &mut self.order, &self.config.safety) {
            self.all_places.clear();
            for r in &self.target.robots {
                let d = placement.desired_point(r.point);
                self.all_places.push(spread::scaled(k, c, d));
            }
            o.hold(
                config,
                &self.all_places,
                &self.place_seen,
                &self.current,
                &mut self.desired,
                self.now_s,
            );
            self.ordered = true;
        }
        if let Some(l) = &mut self.leader {
            // A follower held away from its place goes aside.
            let mut c = 0;
            for i in 0..self.target.robots.len() {
                if self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active {
                    if Some(i) != l.index {
                        let (p, d) = (self.seen_point[i], self.desired[c]);
                        self.desired[c] =
                            l.detours.heading_for(i, p, d, self.now_s, FOLLOWER_THERE_M);
                    }
                    c += 1;
                }
            }
        }
        if let Some(pos) = &mut self.start {
            // Each robot's start point (or its detour's), on this frame's
            // floor; a robot without one (or a frame without the landmark
            // frame) stays.
            let mut c = 0;
            for i in 0..self.target.robots.len() {
                if self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active {
                    let p = self.seen_point[i];
                    self.desired[c] = match (pos.goals[i], self.floor_map) {
                        (Some(g), Some(map)) if !pos.done => {
                            let goal = map.desired_point(RectifiedPoint::new(g[0], g[1]));
                            let tol = pos.tolerance_m;
                            pos.detours.heading_for(i, p, goal, self.now_s, tol)
                        }
                        _ => p,
                    };
                    c += 1;
                }
            }
        }
        Ok((fit, placement))
    }

    /// The paper's free places (`fit`) moved, where the safety filter has
    /// an arena, by the least translation that puts every place where a
    /// robot can stand: a robot radius, the filter's point ahead and its
    /// clearance inside each side (centred on an axis the formation is
    /// wider than). The fit leaves the formation's position free; without
    /// this a place by a wall can be out of reach, its robot held at the
    /// wall, and the others wait while the fit slides inward at a rate of
    /// one robot in N (a tail of hundreds of seconds in large formations).
    fn inside_arena(&self, mut fit: RobotHomography, k: f64) -> RobotHomography {
        let Some((s, [x0, x1, y0, y1])) =
            self.config.safety.and_then(|s| s.arena_m.map(|a| (s, a)))
        else {
            return fit;
        };
        let m = s.robot_radius_m + s.projection_m + s.clearance_m;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let c = fit.current_centroid;
        for r in &self.target.robots {
            let d = fit.desired_point(r.point);
            let d = spread::scaled(k, c, d);
            lo = [lo[0].min(d.x), lo[1].min(d.y)];
            hi = [hi[0].max(d.x), hi[1].max(d.y)];
        }
        let shift = |a: f64, b: f64, low: f64, high: f64| {
            if !(a.is_finite() && b.is_finite()) {
                0.0
            } else if b - a > high - low {
                (low + high - a - b) / 2.0
            } else if a < low {
                low - a
            } else if b > high {
                high - b
            } else {
                0.0
            }
        };
        fit.current_centroid = RectifiedPoint::new(
            fit.current_centroid.x + shift(lo[0], hi[0], x0 + m, x1 - m),
            fit.current_centroid.y + shift(lo[1], hi[1], y0 + m, y1 - m),
        );
        fit
    }

    /// The factor a dense formation's places are spread by about their
    /// centre while the robots reach them ([`crate::spread`]; 1: not
    /// spread). Only for the paper's own placement with fixed assignment:
    /// not for a travelling formation, a leader, start positioning or free
    /// assignment, and not in step 2.
    fn spread_factor(&mut self) -> f64 {
        if !self.own_reach() {
            return 1.0;
        }
        let Some(config) = self.config.safety else {
            return 1.0;
        };
        let target = &self.target;
        let places = || -> Vec<RectifiedPoint> { target.robots.iter().map(|r| r.point).collect() };
        let spread = *self
            .spread
            .get_or_insert_with(|| Spread::new(&config, &places()));
        // The order of the places as the robots set out for them: spread
        // as far as the arena let them.
        self.order.get_or_insert_with(|| match spread.opens {
            true => Order::none(),
            false => {
                let p = places();
                let c = centroid(&p);
                let p: Vec<RectifiedPoint> = p
                    .iter()
                    .map(|d| spread::scaled(spread.start, c, *d))
                    .collect();
                Order::new(&config, &p)
            }
        });
        spread.factor
    }

    /// Step 1 of the paper's own placement with fixed assignment (where
    /// the spread and the order of arrival apply).
    fn own_reach(&self) -> bool {
        let own = self.travel.is_none() && self.leader.is_none() && self.start.is_none();
        self.step == Step::Reach && own && self.config.assignment.is_none()
    }

    /// A travelling formation's places this frame: the target shape on
    /// the path's reference pose, carried from the target's floor frame
    /// through the landmark frame onto this frame's (a rigid map of the
    /// target points, as the fit is). None without a motion, a clock or
    /// the landmark frame (then the paper's fit places the robots).
    fn place_on_path(&mut self, fit: &RobotHomography) -> Option<RobotHomography> {
        let now = self.now_s;
        let map = self.floor_map;
        let travel = self.travel.as_mut()?;
        if !now.is_finite() {
            return None;
        }
        if travel.first_s.is_nan() {
            travel.first_s = now;
        }
        let tau = now - travel.first_s - travel.motion.start_s;
        let duration = travel.motion.duration_s();
        travel.phase = if tau < 0.0 {
            MotionPhase::Forming
        } else if tau < duration {
            MotionPhase::Moving
        } else {
            MotionPhase::Done
        };
        let r = travel.motion.pose(tau);
        self.output.motion = Some(MotionReport {
            phase: travel.phase,
            path_time_s: tau,
            reference: r,
        });
        if travel.phase == MotionPhase::Done {
            // At the end the paper's own law, about the robots' centroid
            // (already on the path's end): a common shift of the frame
            // (the landmarks' noise) then moves no place.
            return None;
        }
        let free = travel.motion.section.tracking == Tracking::FreeRotation;
        let map = match (map, free) {
            (Some(m), _) => m,
            // Free places need only the frame's rotation, if that.
            (None, true) => RobotHomography {
                rotation: 0.0,
                ..*fit
            },
            (None, false) => return None,
        };
        let (s, c) = map.rotation.sin_cos();
        let turn = |v: [f64; 2]| [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        let anchor = match free {
            true => fit.current_centroid,
            false => map.desired_point(RectifiedPoint::new(r.centre[0], r.centre[1])),
        };
        travel.anchor = anchor;
        travel.velocity = turn(r.velocity);
        travel.acceleration = turn(r.acceleration);
        travel.rate = r.rate;
        travel.rate_dot = r.rate_dot;
        let standing = r.velocity == [0.0, 0.0] && r.rate == 0.0;
        if travel.phase == MotionPhase::Forming || standing {
            // Only the directions count: the next motion scaled to a
            // speed of 1 m/s at 0.1 m from its centre (a path's ramp
            // sets off slowly).
            let (v, w) = travel.motion.upcoming(tau).map_or(([0.0, 0.0], 0.0), |n| {
                let scale = n.velocity[0].hypot(n.velocity[1]) + 0.1 * n.rate.abs();
                let v = turn(n.velocity);
                ([v[0] / scale, v[1] / scale], n.rate / scale)
            });
            travel.upcoming_velocity = v;
            travel.upcoming_rate = w;
        }
        if free {
            return Some(*fit);
        }
        let to_landmarks = travel.to_landmarks?;
        Some(RobotHomography {
            current_centroid: anchor,
            target_centroid: travel.target_centroid,
            rotation: map.rotation + r.rotation + to_landmarks.rotation,
            ..*fit
        })
    }

    /// The phase of a travelling formation, when it has one.
    pub fn motion_phase(&self) -> Option<MotionPhase> {
        self.travel.as_ref().map(|t| t.phase)
    }

    /// Step 2 and the stall test only once a travelling formation is at
    /// its path's end.
    fn settling(&self) -> bool {
        self.start.is_none()
            && self
                .travel
                .as_ref()
                .is_none_or(|t| t.phase == MotionPhase::Done)
            && self
                .leader
                .as_ref()
                .is_none_or(|l| l.track.settled(self.now_s))
    }

    /// Step switching with hysteresis, and step 2's reference pair among
    /// the common robots with headings, with the pair's direction now and
    /// in the target.
    #[allow(clippy::type_complexity)]
    fn switch_step(&mut self, radius: f64) -> (Option<(usize, usize)>, Option<(f64, f64)>) {
        let max_rho = farthest(&self.current, &self.desired);
        let sw = self.config.switching;
        // Step 2 only on a frame that sees every robot but those given up
        // (offline, or not seen for longer than hold_s): a fit over a
        // part of the team can put its robots within the bound while the
        // others are not (fig6 with detections lost ended at 0.61 %).
        let hold_s = self.config.hold_s;
        let all_seen = (0..self.target.robots.len()).all(|i| {
            let seen_now = self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active;
            let hidden_briefly = !seen_now && self.now_s - self.last_seen_s[i] <= hold_s;
            self.offline[i] || !hidden_briefly
        });
        self.step = match self.step {
            Step::Reach
                if max_rho < sw.enter_fraction * radius
                    && all_seen
                    && self.settling()
                    && self.spread.is_none_or(|s| s.factor <= 1.0)
                    && !self.ordered =>
            {
                Step::Align
            }
            Step::Align if max_rho > sw.exit_fraction * radius => Step::Reach,
            s => s,
        };
        let pair = match self.step {
            Step::Align => self.reference_pair(),
            Step::Reach => None,
        };
        let psi = pair.map(|(j, k)| {
            let (a, b) = (self.seen_point[j], self.seen_point[k]);
            let (ta, tb) = (
                self.target.robots[self.place_of[j]].point,
                self.target.robots[self.place_of[k]].point,
            );
            (
                direction_angle(b.x - a.x, b.y - a.y),
                direction_angle(tb.x - ta.x, tb.y - ta.y),
            )
        });
        // With a leader the followers align with it: its heading and its
        // target heading stand for the pair's direction (the formation's
        // rotation is the leader's own).
        let leading = self.leader.as_ref().and_then(|l| l.index).and_then(|i| {
            let seen = self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active;
            let t = self.target.robots[self.place_of[i]].heading?;
            Some((self.seen_heading[i].filter(|_| seen)?, t))
        });
        let psi = match (self.step, self.leader.is_some()) {
            (Step::Align, true) => leading,
            _ => psi,
        };
        (pair, psi)
    }

    /// The two-step law (eq. 16-20), saturated: one command per target
    /// robot, in target order. A robot hidden a short while keeps its
    /// command; one seen but not usable is stopped with the reason.
    fn law(&mut self, rect: &Rectification, psi: Option<(f64, f64)>) {
        let gains = self.config.gains;
        let limits = self.config.limits;
        let step = self.step;
        let moving = self
            .travel
            .as_ref()
            .filter(|t| t.phase == MotionPhase::Moving && t.anchor.is_finite());
        // Forming: a robot on its place turns to where it sets off.
        let forming = self
            .travel
            .as_ref()
            .filter(|t| t.phase == MotionPhase::Forming && t.anchor.is_finite());
        let ready = self.config.switching.exit_fraction * rms_radius(&self.targets);
        let floor_map = self.floor_map;
        // A leader: its index, and the followers' places' velocity.
        let leader = self
            .leader
            .as_ref()
            .and_then(|l| Some((l.index?, l.velocity, l.config)));
        let follow = leader.filter(|(_, v, _)| !is_standing(*v));
        let out = &mut self.output;
        out.commands.clear();
        // Start poses: how far the worst robot is, and how many are not
        // yet within both tolerances.
        let (mut worst_m, mut worst_rad, mut remaining) = (0.0f64, 0.0f64, 0u32);
        let mut common = 0;
        let hold = self.config.hold_s;
        for (i, robot) in self.target.robots.iter().enumerate() {
            // The robot's own id, the target of its place.
            let t = TargetRobot {
                id: robot.id,
                ..self.target.robots[self.place_of[i]]
            };
            let goal = self.start.as_ref().and_then(|s| s.goals[i]);
            if goal.is_some()
                && (self.seen[i] == NOT_SEEN || self.seen_status[i] != CommandStatus::Active)
            {
                remaining += 1;
            }
            let is_leader = leader.is_some_and(|(l, _, _)| l == i);
            if is_leader && self.seen[i] == NOT_SEEN {
                out.commands
                    .push(RobotCommand::stop(t.id, step, CommandStatus::Leader));
                continue;
            }
            if self.seen[i] == NOT_SEEN {
                // Hidden a short while: it keeps its command.
                out.commands.push(held_or(
                    t.id,
                    step,
                    self.last_command[i]
                        .filter(|_| self.now_s - self.last_driven_s[i] <= hold && !self.offline[i]),
                    CommandStatus::Missing,
                ));
                continue;
            }
            if self.seen_status[i] != CommandStatus::Active {
                let status = match is_leader {
                    true => CommandStatus::Leader,
                    false => self.seen_status[i],
                };
                out.commands.push(RobotCommand::stop(t.id, step, status));
                continue;
            }
            let p = self.seen_point[i];
            let d = self.desired[common];
            common += 1;
            let rho = p.distance(d);
            let psi_m = direction_angle(p.x - d.x, p.y - d.y);
            let desired_pixel = rect.to_pixel(d);
            let mut cmd = RobotCommand::stop(t.id, step, CommandStatus::NoHeading);
            cmd.rho = rho;
            cmd.desired = d;
            cmd.desired_pixel = desired_pixel;
            cmd.position = Some((p, self.seen_heading[i]));
            if is_leader {
                // Never commanded: a person or another program drives it.
                cmd.status = CommandStatus::Leader;
                out.commands.push(cmd);
                continue;
            }
            if goal.is_some() && self.seen_heading[i].is_none() {
                remaining += 1;
            }
            if let Some(phi) = self.seen_heading[i] {
                let alpha = wrap_angle(psi_m - phi);
                cmd.alpha = alpha;
                let positioning = self.start.as_mut().map(|s| {
                    let (Some(g), Some(map)) = (goal, floor_map) else {
                        return (0.0, 0.0);
                    };
                    // The start heading on this frame's floor: the
                    // direction of a step along it, mapped.
                    let (sin, cos) = g[2].sin_cos();
                    let a = map.desired_point(RectifiedPoint::new(g[0], g[1]));
                    let b =
                        map.desired_point(RectifiedPoint::new(g[0] - 0.1 * sin, g[1] + 0.1 * cos));
                    let off = wrap_angle(phi - direction_angle(b.x - a.x, b.y - a.y));
                    worst_m = worst_m.max(rho);
                    worst_rad = worst_rad.max(off.abs());
                    let placed = rho <= s.tolerance_m && off.abs() <= s.tolerance_rad;
                    if !placed {
                        remaining += 1;
                    }
                    // It drives on to a quarter of the tolerance (placed
                    // neighbours a tolerance off would narrow a dense
                    // pose's gap), then turns, and drives again only once
                    // past the tolerance.
                    s.turning[i] = match s.turning[i] {
                        false => rho <= TURN_FRACTION * s.tolerance_m,
                        true => rho <= s.tolerance_m,
                    };
                    if s.done {
                        (0.0, 0.0)
                    } else if s.turning[i] {
                        (0.0, -gains.k_w * off)
                    } else {
                        step_one(rho, alpha, &gains)
                    }
                });
                // A place standing at a path's corner: its robot turns to
                // the next leg first.
                let corner = moving
                    .filter(|tr| rho < ready && is_standing(tr.place_motion(d).0))
                    .and_then(|tr| tr.upcoming_direction(d));
                let law = match (step, psi, t.heading) {
                    _ if positioning.is_some() => positioning,
                    // A follower: its place moves with the leader.
                    (Step::Reach, _, _) if follow.is_some() => follow.map(|(_, v, l)| {
                        track(p, phi, d, (v, [0.0, 0.0]), l.gain_per_s, l.lookahead_m)
                    }),
                    (Step::Reach, _, _) => Some(match (moving, forming) {
                        (Some(_), _) if corner.is_some() => {
                            let go = corner.unwrap_or(phi);
                            (0.0, -gains.k_w * wrap_angle(phi - go))
                        }
                        (Some(tr), _) => track(
                            p,
                            phi,
                            d,
                            tr.place_motion(d),
                            tr.motion.gain_per_s,
                            tr.motion.lookahead_m,
                        ),
                        (None, Some(tr)) if rho < ready => match tr.upcoming_direction(d) {
                            Some(go) => (0.0, -gains.k_w * wrap_angle(phi - go)),
                            None => step_one(rho, alpha, &gains),
                        },
                        _ => step_one(rho, alpha, &gains),
                    }),
                    (Step::Align, Some((psi_r, psi_rt)), Some(phi_t)) => {
                        Some(step_two(phi, psi_r, phi_t, psi_rt, &gains))
                    }
                    (Step::Align, _, _) => None,
                };
                if let Some((v, w)) = law {
                    let (v, w) = limits.saturate(v, w);
                    cmd.linear = v;
                    cmd.angular = w;
                    cmd.status = CommandStatus::Active;
                }
            }
            out.commands.push(cmd);
        }
        out.positioning = self.start.as_mut().map(|s| {
            s.done |= remaining == 0;
            PositioningStatus {
                done: s.done,
                remaining,
                worst_distance_m: worst_m,
                worst_heading_deg: worst_rad.to_degrees(),
            }
        });
    }

    /// The safety filter over the law's commands in step 1 (step 2 turns
    /// robots in place, v = 0: nothing can collide, and the filter, which
    /// sees a point ahead of each robot, would only trade turning for
    /// driving).
    fn keep_apart(&mut self, fit: &RobotHomography) {
        if self.step != Step::Reach || self.safety.is_none() {
            return;
        }
        self.collect_bodies(fit);
        let Some(filter) = &mut self.safety else {
            return;
        };
        // A stalled formation: the margin fades farther from the places
        // (the centres' floor stays), as it does for robots settling.
        if let Some(base) = self.config.safety {
            filter.set_settle_m(match self.stalled {
                true => base.settle_m.max(base.stalled_settle_m),
                false => base.settle_m,
            });
        }
        let limits = self.config.limits;
        let filtered = filter.apply(&self.bodies);
        let positioning = self.start.is_some();
        for (f, &i) in filtered.iter().zip(&self.body_of) {
            let cmd = &mut self.output.commands[i];
            // On the way to start poses, a robot turning in place (or
            // placed) keeps its command: its disc does not move.
            if positioning && cmd.linear == 0.0 {
                continue;
            }
            if matches!(cmd.status, CommandStatus::Active | CommandStatus::Predicted) {
                let (v, w) = limits.saturate(f.linear, f.angular);
                cmd.linear = v;
                cmd.angular = w;
                if f.deadlock {
                    cmd.status = CommandStatus::Deadlock;
                }
                cmd.held_by = f.held_by.map(|k| self.target.robots[self.body_of[k]].id);
            }
        }
    }

    /// The safety filter's bodies: every robot with a place on the floor
    /// (driven ones are filtered, stopped ones are obstacles), each with
    /// its place under this frame's fit.
    fn collect_bodies(&mut self, fit: &RobotHomography) {
        let filtering = self.now_s.is_finite();
        self.bodies.clear();
        self.body_of.clear();
        for (i, cmd) in self.output.commands.iter().enumerate() {
            let seen = self.seen[i] != NOT_SEEN;
            let placed = match self.seen_status[i] {
                CommandStatus::Active | CommandStatus::NoHeading | CommandStatus::OutOfArena => {
                    true
                }
                // Offline: where it was measured in this frame.
                CommandStatus::Offline => self.last_seen_s[i] == self.now_s,
                _ => false,
            };
            // A robot not seen now (hidden, out of view) is where its
            // commands since it was last seen took it (predicted), or
            // stands where it was last seen (stopped), an obstacle.
            if !((seen && placed) || (!seen && self.placed[i])) {
                continue;
            }
            let (mut p, mut heading) = (self.seen_point[i], self.seen_heading[i]);
            let predicted = match (&mut self.robot_filter, seen, filtering) {
                (Some(f), false, true) => f.predicted(i, self.now_s),
                _ => None,
            };
            if let Some(e) = predicted {
                p = e.point;
                heading = e.heading;
            } else if cmd.status == CommandStatus::Predicted {
                if let Some(phi) = heading {
                    let dt = self.now_s - self.last_seen_s[i];
                    let (q, phi1) = drive(p, phi, cmd.linear, cmd.angular, dt);
                    p = q;
                    heading = Some(phi1);
                }
            }
            // Its place under this frame's fit, seen now or not (the
            // barriers fade as two robots settle in theirs); on the way
            // to start poses, its start point (none: where it is).
            let goal = match &self.start {
                None => fit.desired_point(self.target.robots[self.place_of[i]].point),
                Some(s) => match (s.goals[i], self.floor_map) {
                    (Some(g), Some(map)) => map.desired_point(RectifiedPoint::new(g[0], g[1])),
                    _ => p,
                },
            };
            let turning_in_place = self.start.is_some() && cmd.linear == 0.0;
            let drift = match &self.leader {
                Some(l) if l.index == Some(i) => l.velocity,
                _ => [0.0, 0.0],
            };
            self.bodies.push(Body {
                drift,
                x: p.x,
                y: p.y,
                heading,
                linear: cmd.linear,
                angular: cmd.angular,
                moving: matches!(cmd.status, CommandStatus::Active | CommandStatus::Predicted)
                    && !turning_in_place,
                to_go_m: p.distance(goal),
                goal: goal.is_finite().then_some([goal.x, goal.y]),
            });
            self.body_of.push(i);
        }
    }

    /// The commands back to the filter's prediction, and what a robot
    /// hidden from the next frames keeps: its last command while it was
    /// seen and driven.
    fn remember_commands(&mut self) {
        let filtering = self.now_s.is_finite();
        for (i, cmd) in self.output.commands.iter().enumerate() {
            if let (Some(f), true) = (&mut self.robot_filter, filtering) {
                // The leader's own command is not ours: its estimated
                // speed along its heading.
                let v = match &self.leader {
                    Some(l) if l.index == Some(i) => l.speed,
                    _ => cmd.linear,
                };
                f.commanded(i, self.now_s, v, cmd.angular);
            }
            match cmd.status {
                CommandStatus::Active | CommandStatus::Deadlock => {
                    self.last_command[i] = Some((cmd.linear, cmd.angular));
                    self.last_driven_s[i] = self.now_s;
                }
                CommandStatus::Predicted => {}
                _ => self.last_command[i] = None,
            }
        }
    }

    /// The output's report of the frame: step, homographies, formation
    /// error, the stall test (step 1's error not falling for `stall_s`)
    /// and step 2's reference pair.
    fn report(&mut self, fit: RobotHomography, radius: f64, pair: Option<(usize, usize)>) {
        let step = self.step;
        let settling = self.settling();
        let out = &mut self.output;
        out.step = Some(step);
        out.homography = Some(fit);
        out.target_homography = Some(fit.target_homography());
        // The error the law drives down (to the places as spread), and the
        // formation's own (to the places themselves), reported.
        let e = formation_error_percent(&self.current, &self.desired, radius);
        let k = self.spread_now;
        out.formation_error_percent = match k > 1.0 || self.ordered {
            true => formation_error_percent(&self.current, &self.unspread, radius),
            false => e,
        };
        // Places closing in move away from the robots: the stall test
        // starts again.
        if k != self.spread_last {
            self.best_error = f64::NAN;
        }
        self.spread_last = k;
        out.stalled_s = None;
        self.stalled = false;
        if !settling {
            // Forming to wait for the start, or following the path: the
            // error is not meant to fall.
            self.best_error = f64::NAN;
        } else if step == Step::Reach && e.is_finite() && self.now_s.is_finite() {
            if !(e >= STALL_PROGRESS * self.best_error) {
                self.best_error = e;
                self.best_at_s = self.now_s;
            }
            let since = self.now_s - self.best_at_s;
            if since >= self.config.switching.stall_s {
                out.stalled_s = Some(since);
                self.stalled = true;
            }
        } else if step == Step::Align {
            self.best_error = f64::NAN;
        }
        out.heading_pair = pair.map(|(j, k)| (self.target.robots[j].id, self.target.robots[k].id));
    }

    /// The robots' homography of the robots seen now, each to its place.
    fn fit(&mut self) -> Result<RobotHomography, GeometryError> {
        self.current.clear();
        self.targets.clear();
        self.weights.clear();
        self.place_seen.clear();
        let leader = self
            .leader
            .as_ref()
            .and_then(|l| Some((l.index?, l.config.weight)));
        for i in 0..self.target.robots.len() {
            if self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active {
                self.current.push(self.seen_point[i]);
                self.targets
                    .push(self.target.robots[self.place_of[i]].point);
                self.place_seen.push(self.place_of[i]);
                self.weights.push(match leader {
                    Some((l, w)) if l == i => w,
                    _ => 1.0,
                });
            }
        }
        match leader {
            Some(_) => fit_robot_homography_weighted(&self.current, &self.targets, &self.weights),
            None => fit_robot_homography(&self.current, &self.targets),
        }
    }

    /// Free assignment: the places of the robots seen now re-assigned
    /// among themselves to the least sum of squared distances to their
    /// desired points. The desired points hang on the fit, and the fit on
    /// the assignment, so from each of [`ASSIGNMENT_STARTS`] rotations of
    /// the formation about the robots' centroid (the current fit's first)
    /// the Hungarian method assigns, the fit is redone, and the cheapest
    /// under its own fit wins; it is taken when it lowers the current
    /// assignment's cost under `fit` by `hysteresis`. Tells whether it
    /// changed.
    fn reassign(&mut self, fit: &RobotHomography, hysteresis: f64) -> bool {
        let robots: Vec<usize> = (0..self.target.robots.len())
            .filter(|&i| self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active)
            .collect();
        let places: Vec<usize> = robots.iter().map(|&i| self.place_of[i]).collect();
        let at: Vec<RectifiedPoint> = robots.iter().map(|&i| self.seen_point[i]).collect();
        let spot: Vec<RectifiedPoint> = places
            .iter()
            .map(|&j| self.target.robots[j].point)
            .collect();
        // The sum of squared distances of an assignment under its own fit.
        let own_cost = |a: &[usize]| -> Option<f64> {
            let t: Vec<RectifiedPoint> = a.iter().map(|&p| spot[p]).collect();
            let f = fit_robot_homography(&at, &t).ok()?;
            Some(
                at.iter()
                    .zip(&t)
                    .map(|(q, &p)| q.distance(f.desired_point(p)).powi(2))
                    .sum(),
            )
        };
        let now: f64 = at
            .iter()
            .zip(&spot)
            .map(|(q, &p)| q.distance(fit.desired_point(p)).powi(2))
            .sum();
        let mut best: Option<(f64, Vec<usize>)> = None;
        for k in 0..ASSIGNMENT_STARTS {
            let turn = fit.rotation + std::f64::consts::TAU * k as f64 / ASSIGNMENT_STARTS as f64;
            let start = RobotHomography {
                rotation: turn,
                ..*fit
            };
            let cost = |r: usize, p: usize| at[r].distance(start.desired_point(spot[p])).powi(2);
            let Some(a) = least_cost_assignment(robots.len(), cost) else {
                continue;
            };
            if let Some(c) = own_cost(&a) {
                if best.as_ref().is_none_or(|(b, _)| c < *b) {
                    best = Some((c, a));
                }
            }
        }
        let Some((new, a)) = best else {
            return false;
        };
        if !(new < (1.0 - hysteresis) * now) {
            return false;
        }
        for (r, &p) in a.iter().enumerate() {
            self.place_of[robots[r]] = places[p];
        }
        true
    }

    /// Each robot's place now (target indices, in target order): itself
    /// unless the assignment is free.
    pub fn places(&self) -> &[usize] {
        &self.place_of
    }

    /// Target indices of step 2's reference pair: the configured pair, else
    /// the target's far-apart default pair, else the first two usable robots.
    fn reference_pair(&self) -> Option<(usize, usize)> {
        let usable =
            |i: usize| self.seen[i] != NOT_SEEN && self.seen_status[i] == CommandStatus::Active;
        if let Some((a, b)) = self.config.heading_pair {
            if let (Some(&j), Some(&k)) = (self.target.index.get(&a), self.target.index.get(&b)) {
                if usable(j) && usable(k) && j != k {
                    return Some((j, k));
                }
            }
        }
        let (j, k) = self.target.default_pair;
        if j != k && usable(j) && usable(k) {
            return Some((j, k));
        }
        let mut it = (0..self.target.robots.len()).filter(|&i| usable(i));
        Some((it.next()?, it.next()?))
    }
}

/// A robot's command while it is held: its last command `(v, omega)`,
/// reported predicted; or, with none to hold, a stop reported `otherwise`.
fn held_or(
    id: RobotId,
    step: Step,
    held: Option<(f64, f64)>,
    otherwise: CommandStatus,
) -> RobotCommand {
    match held {
        Some((v, w)) => {
            let mut cmd = RobotCommand::stop(id, step, CommandStatus::Predicted);
            cmd.linear = v;
            cmd.angular = w;
            cmd
        }
        None => RobotCommand::stop(id, step, otherwise),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_held_on_its_way_to_its_start_pose_goes_aside_left_then_right() {
        let mut p = Positioning {
            goals: vec![Some([0.0, 0.0, 0.0])],
            tolerance_m: 0.01,
            tolerance_rad: 0.03,
            done: false,
            detours: Detours::new(1),
            turning: vec![false],
        };
        let goal = RectifiedPoint::new(0.0, 0.0);
        // Held 0.5 m short on +x of its goal: no progress for 8 s.
        let at = RectifiedPoint::new(0.5, 0.0);
        assert_eq!(p.detours.heading_for(0, at, goal, 0.0, 0.01), goal);
        assert_eq!(p.detours.heading_for(0, at, goal, 7.9, 0.01), goal);
        // Then 0.25 m to the left of its way (toward -x): -y.
        let a = p.detours.heading_for(0, at, goal, 8.0, 0.01);
        assert!(
            (a.x - 0.5).abs() < 1e-12 && (a.y + 0.25).abs() < 1e-12,
            "{a:?}"
        );
        assert_eq!(p.detours.heading_for(0, at, goal, 12.0, 0.01), a);
        // The detour times out after 12 s; held again 8 s: the right.
        assert_eq!(p.detours.heading_for(0, at, goal, 20.0, 0.01), goal);
        let b = p.detours.heading_for(0, at, goal, 28.0, 0.01);
        assert!(
            (b.x - 0.5).abs() < 1e-12 && (b.y - 0.25).abs() < 1e-12,
            "{b:?}"
        );
        // Reached (within 3 cm of it): back to the goal; progress resets the clock.
        let near = RectifiedPoint::new(0.49, 0.24);
        assert_eq!(p.detours.heading_for(0, near, goal, 29.0, 0.01), goal);
        let closer = RectifiedPoint::new(0.3, 0.0);
        assert_eq!(p.detours.heading_for(0, closer, goal, 36.0, 0.01), goal);
        assert_eq!(p.detours.heading_for(0, closer, goal, 43.0, 0.01), goal);
    }
}
