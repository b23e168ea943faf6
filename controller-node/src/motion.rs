//! Formations that travel: the reference pose of the whole formation over
//! time (a circle, a lemniscate, or a virtual leader's unicycle profile),
//! in the landmark frame, and the check that the robots can keep up.
//!
//! The landmark frame is the floor frame the four landmarks fix: origin at
//! landmark `c0`, `x` toward `c1`, `y` toward `c3`, metres. The camera may
//! move; the frame does not. The formation's places at path time `tau` are
//! the virtual structure `c(tau) + R(theta(tau)) (p'_i - c')`: the target
//! shape about its centroid, turned by `theta(tau)` (the path tangent's turn
//! since the start with `heading = "tangent"`, 0 with `"fixed"`), centred on
//! the path.
//!
//! ```toml
//! [motion]                     # in the controller's file; [target.motion] in a scenario
//! kind = "circle"              # or "lemniscate" (Gerono's figure eight), "leader", "path"
//! centre = [0.5, 0.5]          # circle and lemniscate, landmark frame, m
//! radius_m = 0.25              # circle: radius; lemniscate: half its width
//! speed_mps = 0.02             # along the path
//! laps = 1.0
//! clockwise = false            # circle
//! start_angle_rad = 0.0        # circle: where the centre starts, from +x
//! heading = "tangent"          # or "fixed": the formation keeps its heading
//! tracking = "virtual-structure"  # or "free-rotation": the paper's free places, carried
//! start_s = 90.0               # after the first frame: time to form first
//! gain_per_s = 0.5             # feedback of the tracking law
//! lookahead_m = 0.05           # the point ahead that is tracked
//! headroom = 0.1               # of the agents' caps kept for the feedback
//! # kind = "leader": start = [x, y, heading from +y], profile = [[duration_s, v, omega], ...]
//! # kind = "path": waypoints = [[x, y], ...], speed_mps, turn_rate_radps = 0.1, ramp_s = 5:
//! #   straight legs at speed_mps; at each corner the centre stops while the
//! #   formation (heading = "tangent") or each robot (heading = "fixed") turns to
//! #   the next leg; every leg and turn speeds up and slows down over ramp_s;
//! #   dwell_s = 4: it stands at each waypoint before it turns and sets off again
//! ```
//!
//! Pure: the path is tabulated once ([`TAB_DT_S`]) and read by linear
//! interpolation, O(1) per frame.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use protocol::ConfigError;

/// The table's time step, seconds.
pub const TAB_DT_S: f64 = 0.02;

/// A path's turn rate at its corners when not given, rad/s.
pub const DEFAULT_TURN_RATE: f64 = 0.1;

/// A path's ramp at each stop when not given, seconds.
pub const DEFAULT_RAMP_S: f64 = 5.0;

/// A path's stand at each waypoint when not given, seconds.
pub const DEFAULT_DWELL_S: f64 = 4.0;

/// Arc-length samples per lap of a lemniscate.
const LEMNISCATE_SAMPLES: usize = 20_000;

/// The shape of the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionKind {
    /// A circle about `centre`.
    Circle,
    /// Gerono's lemniscate (a figure eight) about `centre`:
    /// `x = a sin u`, `y = a sin u cos u`.
    Lemniscate,
    /// A virtual leader: a unicycle from `start` through `profile`.
    Leader,
    /// Straight legs through `waypoints`, a stop to turn at each corner.
    Path,
}

/// How the formation turns along the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum HeadingMode {
    /// It turns with the path's tangent (a convoy).
    #[default]
    Tangent,
    /// It keeps the target's heading (a carried table).
    Fixed,
}

/// Where the places are while the formation travels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Tracking {
    /// The virtual structure: the places on the path itself (the
    /// landmark frame), each tracked with feedforward and feedback.
    #[default]
    VirtualStructure,
    /// The paper's free places (about the robots' centroid, the fitted
    /// rotation) carried along by the path's velocity: the shape is held
    /// by feedback, the journey only by feedforward (it forms where it
    /// is, and nothing pulls it back onto the path).
    FreeRotation,
}

/// `[motion]`, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionSection {
    /// The path's kind.
    pub kind: MotionKind,
    /// Circle, lemniscate: the centre, landmark frame, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre: Option<[f64; 2]>,
    /// Circle: radius; lemniscate: half its width (`a`); metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// Circle, lemniscate: speed along the path, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Circle, lemniscate: how many times round (default 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub laps: Option<f64>,
    /// Circle: clockwise seen from above (default counter-clockwise).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub clockwise: bool,
    /// Circle: the start's angle about the centre, from `+x`, radians.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub start_angle_rad: f64,
    /// Leader: its start `[x, y, heading]` (heading from `+y`,
    /// counter-clockwise, radians).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<[f64; 3]>,
    /// Leader: `[duration_s, v_mps, omega_radps]` one after the other.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<Vec<[f64; 3]>>,
    /// Path: the waypoints the centre goes through, landmark frame,
    /// metres (the first is the start).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<[f64; 2]>>,
    /// Path: how fast the formation (or, with a fixed heading, each
    /// robot) turns at a corner while the centre stands, rad/s (default
    /// [`DEFAULT_TURN_RATE`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn_rate_radps: Option<f64>,
    /// Path: seconds to speed up from a stop to `speed_mps` (and to
    /// `turn_rate_radps`) and down again, smoothly (default
    /// [`DEFAULT_RAMP_S`]; 0: at once). A unicycle cannot follow a place
    /// whose velocity jumps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ramp_s: Option<f64>,
    /// Path: seconds the formation stands still at each waypoint before
    /// it turns and before it sets off again, while each robot turns in
    /// place to where its place goes next (default [`DEFAULT_DWELL_S`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell_s: Option<f64>,
    /// `"tangent"` (default) or `"fixed"`.
    #[serde(default)]
    pub heading: HeadingMode,
    /// `"virtual-structure"` (default) or `"free-rotation"`.
    #[serde(default, skip_serializing_if = "is_default_tracking")]
    pub tracking: Tracking,
    /// The motion starts this long after the controller's first frame
    /// (seconds): the formation forms at the path's start first.
    #[serde(default)]
    pub start_s: f64,
    /// Feedback gain of the tracking law, 1/s (default 0.5).
    #[serde(default = "default_gain")]
    pub gain_per_s: f64,
    /// Distance of the tracked point ahead of each robot, m (default 0.05).
    #[serde(default = "default_lookahead")]
    pub lookahead_m: f64,
    /// The fraction of the agents' caps the path may not use, left to the
    /// feedback (default 0.1).
    #[serde(default = "default_headroom")]
    pub headroom: f64,
}

fn is_default_tracking(t: &Tracking) -> bool {
    *t == Tracking::VirtualStructure
}
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}
fn default_gain() -> f64 {
    0.5
}
fn default_lookahead() -> f64 {
    0.05
}
fn default_headroom() -> f64 {
    0.1
}

/// The formation's reference at one path time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferencePose {
    /// The formation's centre, landmark frame, metres.
    pub centre: [f64; 2],
    /// Its turn since the start, radians, counter-clockwise.
    pub rotation: f64,
    /// `d centre / dt`, m/s.
    pub velocity: [f64; 2],
    /// `d rotation / dt`, rad/s.
    pub rate: f64,
    /// `d velocity / dt`, m/s^2.
    pub acceleration: [f64; 2],
    /// `d rate / dt`, rad/s^2.
    pub rate_dot: f64,
}

/// A validated, tabulated motion.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetMotion {
    /// The section it came from.
    pub section: MotionSection,
    /// Feedback gain, 1/s.
    pub gain_per_s: f64,
    /// The tracked point's distance ahead, m.
    pub lookahead_m: f64,
    /// When the motion starts after the first frame, s.
    pub start_s: f64,
    // Per TAB_DT_S: centre x, y and the tangent's angle (from +x,
    // unwrapped) of the path.
    table: Vec<[f64; 3]>,
}

/// The path asks more than the robots can give.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("motion: {what} asks {asks:.4} {unit}, above {cap:.4} {unit} ({cap_name} {full:.4} less the headroom {headroom}); {fix}")]
pub struct MotionInfeasible {
    /// Where along the path, in words.
    pub what: String,
    /// What it asks.
    pub asks: f64,
    /// The bound.
    pub cap: f64,
    /// The cap in full.
    pub full: f64,
    /// Which cap.
    pub cap_name: &'static str,
    /// m/s or rad/s.
    pub unit: &'static str,
    /// The headroom.
    pub headroom: f64,
    /// What to change.
    pub fix: String,
}

fn invalid(field: &'static str, problem: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        problem: problem.into(),
    }
}

fn positive(field: &'static str, v: Option<f64>, fix: &str) -> Result<f64, ConfigError> {
    match v {
        Some(v) if v > 0.0 && v.is_finite() => Ok(v),
        Some(v) => Err(invalid(
            field,
            format!("{v}: give a positive number; {fix}"),
        )),
        None => Err(invalid(field, format!("missing; {fix}"))),
    }
}

impl MotionSection {
    /// Checks every value and tabulates the path.
    pub fn validate(&self) -> Result<TargetMotion, ConfigError> {
        let finite = |field, v: f64, fix: &str| {
            if v.is_finite() {
                Ok(v)
            } else {
                Err(invalid(field, format!("{v}: give a finite number; {fix}")))
            }
        };
        let gain = positive("motion.gain_per_s", Some(self.gain_per_s), "e.g. 0.5 (1/s)")?;
        let lookahead = positive(
            "motion.lookahead_m",
            Some(self.lookahead_m),
            "e.g. 0.05 (m)",
        )?;
        let start_s = finite(
            "motion.start_s",
            self.start_s,
            "seconds after the first frame",
        )?;
        if start_s < 0.0 {
            return Err(invalid("motion.start_s", "must be 0 or more"));
        }
        if !(self.headroom >= 0.0 && self.headroom < 1.0) {
            return Err(invalid(
                "motion.headroom",
                format!("{}: give a fraction in [0, 1), e.g. 0.1", self.headroom),
            ));
        }
        let only = |present: bool, field: &'static str, kinds: &str| {
            if present {
                Err(invalid(
                    field,
                    format!("only for kind = {kinds}; remove it"),
                ))
            } else {
                Ok(())
            }
        };
        if self.kind != MotionKind::Path {
            only(self.waypoints.is_some(), "motion.waypoints", "\"path\"")?;
            only(
                self.turn_rate_radps.is_some(),
                "motion.turn_rate_radps",
                "\"path\"",
            )?;
            only(self.ramp_s.is_some(), "motion.ramp_s", "\"path\"")?;
            only(self.dwell_s.is_some(), "motion.dwell_s", "\"path\"")?;
        }
        let table = match self.kind {
            MotionKind::Circle | MotionKind::Lemniscate => {
                only(self.start.is_some(), "motion.start", "\"leader\"")?;
                only(self.profile.is_some(), "motion.profile", "\"leader\"")?;
                let [cx, cy] = self
                    .centre
                    .ok_or_else(|| invalid("motion.centre", "missing; give [x, y] in metres"))?;
                finite("motion.centre", cx, "metres")?;
                finite("motion.centre", cy, "metres")?;
                let r = positive("motion.radius_m", self.radius_m, "in metres")?;
                let v = positive("motion.speed_mps", self.speed_mps, "e.g. 0.02")?;
                let laps = positive("motion.laps", Some(self.laps.unwrap_or(1.0)), "e.g. 1")?;
                if self.kind == MotionKind::Circle {
                    let a0 = finite("motion.start_angle_rad", self.start_angle_rad, "radians")?;
                    circle_table([cx, cy], r, v, laps, a0, self.clockwise)
                } else {
                    only(self.clockwise, "motion.clockwise", "\"circle\"")?;
                    only(
                        self.start_angle_rad != 0.0,
                        "motion.start_angle_rad",
                        "\"circle\"",
                    )?;
                    lemniscate_table([cx, cy], r, v, laps)
                }
            }
            MotionKind::Leader => {
                for (present, field) in [
                    (self.centre.is_some(), "motion.centre"),
                    (self.radius_m.is_some(), "motion.radius_m"),
                    (self.speed_mps.is_some(), "motion.speed_mps"),
                    (self.laps.is_some(), "motion.laps"),
                    (self.clockwise, "motion.clockwise"),
                    (self.start_angle_rad != 0.0, "motion.start_angle_rad"),
                ] {
                    only(present, field, "\"circle\" or \"lemniscate\"")?;
                }
                let start = self.start.ok_or_else(|| {
                    invalid("motion.start", "missing; give the leader's [x, y, heading]")
                })?;
                if !start.iter().all(|v| v.is_finite()) {
                    return Err(invalid("motion.start", "give finite numbers"));
                }
                let profile = self.profile.as_deref().unwrap_or_default();
                if profile.is_empty() {
                    return Err(invalid(
                        "motion.profile",
                        "missing; give [[duration_s, v_mps, omega_radps], ...]",
                    ));
                }
                for (k, [d, v, w]) in profile.iter().enumerate() {
                    if !(*d > 0.0 && d.is_finite() && v.is_finite() && w.is_finite()) {
                        return Err(invalid(
                            "motion.profile",
                            format!("entry {k}: [{d}, {v}, {w}]: the duration must be positive and every value finite"),
                        ));
                    }
                }
                leader_table(start, profile)
            }
            MotionKind::Path => {
                for (present, field) in [
                    (self.centre.is_some(), "motion.centre"),
                    (self.radius_m.is_some(), "motion.radius_m"),
                    (self.laps.is_some(), "motion.laps"),
                    (self.clockwise, "motion.clockwise"),
                    (self.start_angle_rad != 0.0, "motion.start_angle_rad"),
                    (self.start.is_some(), "motion.start"),
                    (self.profile.is_some(), "motion.profile"),
                ] {
                    only(present, field, "another kind")?;
                }
                let points = self.waypoints.as_deref().unwrap_or_default();
                if points.len() < 2 {
                    return Err(invalid(
                        "motion.waypoints",
                        "give two or more [x, y] points in metres (the first is the start)",
                    ));
                }
                for (k, w) in points.iter().enumerate() {
                    if !w.iter().all(|v| v.is_finite()) {
                        return Err(invalid(
                            "motion.waypoints",
                            format!("point {k}: {w:?}: give finite numbers"),
                        ));
                    }
                    if k > 0 && (w[0] - points[k - 1][0]).hypot(w[1] - points[k - 1][1]) < 1e-6 {
                        return Err(invalid(
                            "motion.waypoints",
                            format!("points {} and {k} are the same: remove one", k - 1),
                        ));
                    }
                }
                let v = positive("motion.speed_mps", self.speed_mps, "e.g. 0.02")?;
                let w = positive(
                    "motion.turn_rate_radps",
                    Some(self.turn_rate_radps.unwrap_or(DEFAULT_TURN_RATE)),
                    "e.g. 0.1",
                )?;
                let ramp = self.ramp_s.unwrap_or(DEFAULT_RAMP_S);
                if !(ramp >= 0.0 && ramp.is_finite()) {
                    return Err(invalid(
                        "motion.ramp_s",
                        format!("{ramp}: give 0 or more seconds, e.g. 5"),
                    ));
                }
                let dwell = self.dwell_s.unwrap_or(DEFAULT_DWELL_S);
                if !(dwell >= 0.0 && dwell.is_finite()) {
                    return Err(invalid(
                        "motion.dwell_s",
                        format!("{dwell}: give 0 or more seconds, e.g. 4"),
                    ));
                }
                path_table(points, v, w, ramp, dwell)
            }
        };
        Ok(TargetMotion {
            section: self.clone(),
            gain_per_s: gain,
            lookahead_m: lookahead,
            start_s,
            table,
        })
    }
}

/// The table of a circle: the centre's angle about `c` goes at `v / r`.
fn circle_table(c: [f64; 2], r: f64, v: f64, laps: f64, a0: f64, clockwise: bool) -> Vec<[f64; 3]> {
    let sign = if clockwise { -1.0 } else { 1.0 };
    let duration = laps * TAU * r / v;
    let n = (duration / TAB_DT_S).ceil() as usize;
    (0..=n)
        .map(|k| {
            let t = (k as f64 * TAB_DT_S).min(duration);
            let a = a0 + sign * v * t / r;
            [c[0] + r * a.cos(), c[1] + r * a.sin(), a + sign * FRAC_PI_2]
        })
        .collect()
}

/// The table of Gerono's lemniscate at constant speed: the arc length
/// tabulated over the parameter, then inverted.
fn lemniscate_table(c: [f64; 2], a: f64, v: f64, laps: f64) -> Vec<[f64; 3]> {
    let point = |u: f64| [c[0] + a * u.sin(), c[1] + a * u.sin() * u.cos()];
    let tangent = |u: f64| (a * (2.0 * u).cos()).atan2(a * u.cos());
    let m = LEMNISCATE_SAMPLES;
    let mut arc = Vec::with_capacity(m + 1);
    arc.push(0.0);
    let mut prev = point(0.0);
    for k in 1..=m {
        let p = point(TAU * k as f64 / m as f64);
        let last = *arc.last().expect("non-empty");
        arc.push(last + (p[0] - prev[0]).hypot(p[1] - prev[1]));
        prev = p;
    }
    let lap = arc[m];
    let duration = laps * lap / v;
    let n = (duration / TAB_DT_S).ceil() as usize;
    let mut out = Vec::with_capacity(n + 1);
    let mut j = 0;
    let mut turns = 0.0;
    let mut last_angle: Option<f64> = None;
    for k in 0..=n {
        let s_total = v * (k as f64 * TAB_DT_S).min(duration);
        let whole = (s_total / lap).floor();
        let s = s_total - whole * lap;
        if k > 0 && s < arc[j] {
            j = 0;
        }
        while j + 1 < m && arc[j + 1] < s {
            j += 1;
        }
        let f = if arc[j + 1] > arc[j] {
            ((s - arc[j]) / (arc[j + 1] - arc[j])).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let u = TAU * (j as f64 + f) / m as f64;
        let p = point(u);
        let mut angle = tangent(u) + turns;
        if let Some(l) = last_angle {
            while angle - l > PI {
                angle -= TAU;
                turns -= TAU;
            }
            while angle - l < -PI {
                angle += TAU;
                turns += TAU;
            }
        }
        last_angle = Some(angle);
        out.push([p[0], p[1], angle]);
    }
    out
}

/// The table of a virtual leader: exact unicycle arcs, segment by segment.
fn leader_table(start: [f64; 3], profile: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let duration: f64 = profile.iter().map(|s| s[0]).sum();
    let n = (duration / TAB_DT_S).ceil() as usize;
    let mut out = Vec::with_capacity(n + 1);
    // The state at the start of the current segment.
    let (mut x, mut y, mut phi) = (start[0], start[1], start[2]);
    let (mut seg, mut seg_start) = (0, 0.0);
    for k in 0..=n {
        let t = (k as f64 * TAB_DT_S).min(duration);
        while seg + 1 < profile.len() && t > seg_start + profile[seg][0] {
            let [d, v, w] = profile[seg];
            (x, y, phi) = unicycle(x, y, phi, v, w, d);
            seg_start += d;
            seg += 1;
        }
        let [_, v, w] = profile[seg];
        let (px, py, pphi) = unicycle(x, y, phi, v, w, t - seg_start);
        // Heading from +y to the tangent's angle from +x.
        out.push([px, py, pphi + FRAC_PI_2]);
    }
    out
}

/// How far along a piece of `amount` (a length or an angle) at cruise
/// `c` with smooth ramps of `ramp` seconds (speed `c (1 - cos(pi t /
/// ramp)) / 2` up, the mirror down; shorter ramps, and no cruise, on a
/// piece too short for both) after `t` seconds; with the piece's
/// duration.
fn ramped(amount: f64, c: f64, ramp: f64, t: f64) -> (f64, f64) {
    let ramp = ramp.min(amount / c);
    let duration = amount / c + ramp;
    // Covered over the first `t` of a ramp up.
    let up = |t: f64| {
        if ramp > 0.0 {
            c / 2.0 * (t - ramp / PI * (PI * t / ramp).sin())
        } else {
            0.0
        }
    };
    let t = t.clamp(0.0, duration);
    let s = if t < ramp {
        up(t)
    } else if t <= duration - ramp {
        c * ramp / 2.0 + c * (t - ramp)
    } else {
        amount - up(duration - t)
    };
    (s.clamp(0.0, amount), duration)
}

/// The table of a path through `points`: each leg at `v`, then a stop at
/// the corner while the tangent turns to the next leg at `w` (the
/// shorter way), every piece with ramps of `ramp` seconds.
fn path_table(points: &[[f64; 2]], v: f64, w: f64, ramp: f64, dwell: f64) -> Vec<[f64; 3]> {
    // Pieces: a leg turns by 0, a corner moves by 0.
    struct Piece {
        from: [f64; 2],
        // The leg's length and direction, or the corner's angle.
        length: f64,
        unit: [f64; 2],
        angle: f64,
        turn: f64,
        duration: f64,
    }
    let mut pieces: Vec<Piece> = Vec::new();
    let mut angle = 0.0;
    for k in 0..points.len() - 1 {
        let (a, b) = (points[k], points[k + 1]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        let dir = dy.atan2(dx);
        // Standing still for `dwell` (each robot turns in place to where
        // its place goes next).
        let stand = |angle| Piece {
            from: a,
            length: 0.0,
            unit: [0.0, 0.0],
            angle,
            turn: 0.0,
            duration: dwell,
        };
        if k == 0 {
            angle = dir;
        } else {
            let turn = (dir - angle + PI).rem_euclid(TAU) - PI;
            if turn != 0.0 {
                pieces.push(stand(angle));
                pieces.push(Piece {
                    from: a,
                    length: 0.0,
                    unit: [0.0, 0.0],
                    angle,
                    turn,
                    duration: ramped(turn.abs(), w, ramp, 0.0).1,
                });
            }
            angle += turn;
            pieces.push(stand(angle));
        }
        pieces.push(Piece {
            from: a,
            length: len,
            unit: [dx / len, dy / len],
            angle,
            turn: 0.0,
            duration: ramped(len, v, ramp, 0.0).1,
        });
    }
    let duration: f64 = pieces.iter().map(|p| p.duration).sum();
    let n = (duration / TAB_DT_S).ceil() as usize;
    let mut out = Vec::with_capacity(n + 1);
    let (mut j, mut piece_start) = (0, 0.0);
    for k in 0..=n {
        let t = (k as f64 * TAB_DT_S).min(duration);
        while j + 1 < pieces.len() && t > piece_start + pieces[j].duration {
            piece_start += pieces[j].duration;
            j += 1;
        }
        let p = &pieces[j];
        let (s, turn) = if p.length > 0.0 {
            (ramped(p.length, v, ramp, t - piece_start).0, 0.0)
        } else {
            let a = ramped(p.turn.abs(), w, ramp, t - piece_start).0;
            (0.0, a * p.turn.signum())
        };
        out.push([
            p.from[0] + s * p.unit[0],
            p.from[1] + s * p.unit[1],
            p.angle + turn,
        ]);
    }
    out
}

/// A unicycle (heading from `+y`) after `dt` at `(v, w)`.
fn unicycle(x: f64, y: f64, phi: f64, v: f64, w: f64, dt: f64) -> (f64, f64, f64) {
    let phi1 = phi + w * dt;
    if w.abs() < 1e-12 {
        (x - v * dt * phi.sin(), y + v * dt * phi.cos(), phi1)
    } else {
        let r = v / w;
        (
            x + r * (phi1.cos() - phi.cos()),
            y + r * (phi1.sin() - phi.sin()),
            phi1,
        )
    }
}

impl TargetMotion {
    /// How long the motion lasts, seconds.
    pub fn duration_s(&self) -> f64 {
        (self.table.len().saturating_sub(1)) as f64 * TAB_DT_S
    }

    /// The path's heading mode.
    pub fn heading(&self) -> HeadingMode {
        self.section.heading
    }

    /// The reference at path time `tau` (seconds since the motion's start):
    /// held at the start before it and at the end after it, standing.
    pub fn pose(&self, tau: f64) -> ReferencePose {
        let last = self.table.len() - 1;
        let rotation_of = |row: &[f64; 3]| match self.section.heading {
            HeadingMode::Tangent => row[2] - self.table[0][2],
            HeadingMode::Fixed => 0.0,
        };
        let standing = |row: &[f64; 3]| ReferencePose {
            centre: [row[0], row[1]],
            rotation: rotation_of(row),
            velocity: [0.0, 0.0],
            rate: 0.0,
            acceleration: [0.0, 0.0],
            rate_dot: 0.0,
        };
        if !(tau > 0.0) || last == 0 {
            return standing(&self.table[0]);
        }
        let x = tau / TAB_DT_S;
        if x >= last as f64 {
            return standing(&self.table[last]);
        }
        let k = x.floor() as usize;
        let f = x - k as f64;
        // Segment j's velocity and turn rate (piecewise constant).
        let segment = |j: usize| {
            let (a, b) = (&self.table[j], &self.table[j + 1]);
            (
                [(b[0] - a[0]) / TAB_DT_S, (b[1] - a[1]) / TAB_DT_S],
                (rotation_of(b) - rotation_of(a)) / TAB_DT_S,
            )
        };
        let (a, b) = (&self.table[k], &self.table[k + 1]);
        let lerp = |i: usize| a[i] + f * (b[i] - a[i]);
        let (ra, rb) = (rotation_of(a), rotation_of(b));
        let (velocity, rate) = segment(k);
        let (acceleration, rate_dot) = if k + 2 <= last {
            let (v1, r1) = segment(k + 1);
            (
                [
                    (v1[0] - velocity[0]) / TAB_DT_S,
                    (v1[1] - velocity[1]) / TAB_DT_S,
                ],
                (r1 - rate) / TAB_DT_S,
            )
        } else {
            ([0.0, 0.0], 0.0)
        };
        ReferencePose {
            centre: [lerp(0), lerp(1)],
            rotation: ra + f * (rb - ra),
            velocity,
            rate,
            acceleration,
            rate_dot,
        }
    }

    /// Where the formation stands at `tau` (a path's corner, or before
    /// the start), the reference as it next sets off (moves or, turning
    /// with the tangent, turns): None once nothing moves any more.
    pub fn upcoming(&self, tau: f64) -> Option<ReferencePose> {
        let from = if tau > 0.0 {
            (tau / TAB_DT_S).floor() as usize
        } else {
            0
        };
        let turns = self.section.heading == HeadingMode::Tangent;
        let moves = |k: usize| {
            let (a, b) = (&self.table[k], &self.table[k + 1]);
            a[0] != b[0] || a[1] != b[1] || (turns && a[2] != b[2])
        };
        (from..self.table.len().saturating_sub(1))
            .find(|&k| moves(k))
            .map(|k| self.pose((k as f64 + 0.5) * TAB_DT_S))
    }

    /// Refuses a path the robots cannot keep up with. `reach_m` is the
    /// farthest place from the formation's centre; a robot there moves at
    /// most `|v_c| + |omega_f| reach_m` (the formation turning at
    /// `omega_f`) and every robot turns at the path's own rate. Each must
    /// stay within its cap less the headroom.
    pub fn check(
        &self,
        reach_m: f64,
        max_linear: Option<f64>,
        max_angular: Option<f64>,
    ) -> Result<(), MotionInfeasible> {
        let keep = 1.0 - self.section.headroom;
        let mut worst_v = (0.0f64, 0usize, 0.0f64);
        let mut worst_w = (0.0f64, 0usize);
        for k in 0..self.table.len().saturating_sub(1) {
            let (a, b) = (&self.table[k], &self.table[k + 1]);
            let v = (b[0] - a[0]).hypot(b[1] - a[1]) / TAB_DT_S;
            let turn = (b[2] - a[2]).abs() / TAB_DT_S;
            let formation_turn = match self.section.heading {
                HeadingMode::Tangent => turn,
                HeadingMode::Fixed => 0.0,
            };
            let speed = v + formation_turn * reach_m;
            if speed > worst_v.0 * (1.0 + 1e-9) {
                worst_v = (speed, k, v);
            }
            if turn > worst_w.0 * (1.0 + 1e-9) {
                worst_w = (turn, k);
            }
        }
        let at = |k: usize| {
            let t = k as f64 * TAB_DT_S;
            let row = &self.table[k];
            format!(
                "the path at {t:.1} s of {:.1} s (centre at ({:.3}, {:.3}) m)",
                self.duration_s(),
                row[0],
                row[1]
            )
        };
        if let Some(cap) = max_linear {
            if worst_v.0 > keep * cap + 1e-12 {
                return Err(MotionInfeasible {
                    what: format!(
                        "{}, for the robot {:.3} m from the formation's centre (the centre at {:.4} m/s)",
                        at(worst_v.1),
                        reach_m,
                        worst_v.2
                    ),
                    asks: worst_v.0,
                    cap: keep * cap,
                    full: cap,
                    cap_name: "max_linear_mps",
                    unit: "m/s",
                    headroom: self.section.headroom,
                    fix: "lower motion.speed_mps, widen the path's curves (radius_m), make the formation smaller, or use heading = \"fixed\"".into(),
                });
            }
        }
        if let Some(cap) = max_angular {
            if worst_w.0 > keep * cap + 1e-12 {
                return Err(MotionInfeasible {
                    what: at(worst_w.1),
                    asks: worst_w.0,
                    cap: keep * cap,
                    full: cap,
                    cap_name: "max_angular_radps",
                    unit: "rad/s",
                    headroom: self.section.headroom,
                    fix: "lower motion.speed_mps or widen the path's curves".into(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(kind: MotionKind) -> MotionSection {
        MotionSection {
            kind,
            centre: Some([0.5, 0.5]),
            radius_m: Some(0.25),
            speed_mps: Some(0.02),
            laps: None,
            clockwise: false,
            start_angle_rad: 0.0,
            start: None,
            profile: None,
            waypoints: None,
            turn_rate_radps: None,
            ramp_s: None,
            dwell_s: None,
            heading: HeadingMode::Tangent,
            tracking: Tracking::VirtualStructure,
            start_s: 10.0,
            gain_per_s: 0.5,
            lookahead_m: 0.05,
            headroom: 0.1,
        }
    }

    #[test]
    fn a_circle_by_hand() {
        let m = section(MotionKind::Circle).validate().unwrap();
        // One lap of 2 pi 0.25 m at 0.02 m/s.
        let lap = TAU * 0.25 / 0.02;
        assert!((m.duration_s() - lap).abs() < TAB_DT_S);
        // A quarter lap: the centre at (0.5, 0.75), turned by 90 degrees,
        // moving at 0.02 m/s toward -x, turning at v / r = 0.08 rad/s.
        let p = m.pose(lap / 4.0);
        assert!((p.centre[0] - 0.5).abs() < 1e-5 && (p.centre[1] - 0.75).abs() < 1e-5);
        assert!((p.rotation - FRAC_PI_2).abs() < 1e-4);
        assert!((p.velocity[0] + 0.02).abs() < 1e-5 && p.velocity[1].abs() < 1e-5);
        assert!((p.rate - 0.08).abs() < 1e-6);
        // Centripetal: v^2 / r = 0.0016 m/s^2 toward the centre (-y).
        assert!(p.acceleration[0].abs() < 1e-5, "{:?}", p.acceleration);
        assert!(
            (p.acceleration[1] + 0.0016).abs() < 2e-5,
            "{:?}",
            p.acceleration
        );
        // Before and after: standing at the start and at the end.
        let s = m.pose(-1.0);
        assert_eq!(s.velocity, [0.0, 0.0]);
        assert!((s.centre[0] - 0.75).abs() < 1e-12);
        let e = m.pose(lap + 5.0);
        assert!((e.centre[0] - 0.75).abs() < 1e-4 && (e.rotation - TAU).abs() < 1e-3);
        // Fixed heading: no turn at all.
        let f = MotionSection {
            heading: HeadingMode::Fixed,
            clockwise: true,
            ..section(MotionKind::Circle)
        }
        .validate()
        .unwrap();
        let q = f.pose(lap / 4.0);
        assert_eq!((q.rotation, q.rate), (0.0, 0.0));
        assert!((q.centre[1] - 0.25).abs() < 1e-5, "clockwise: down first");
    }

    #[test]
    fn a_lemniscate_at_constant_speed() {
        let m = section(MotionKind::Lemniscate).validate().unwrap();
        // Every step of the table the same length (constant speed), and
        // the first point the centre, the half-lap point too.
        let d = m.duration_s();
        for k in 1..200 {
            let t = d * k as f64 / 200.0;
            let p = m.pose(t);
            let speed = p.velocity[0].hypot(p.velocity[1]);
            assert!((speed - 0.02).abs() < 2e-4, "at {t}: {speed}");
            // On the curve: a^2 y^2 = x^2 (a^2 - x^2).
            let (x, y) = (p.centre[0] - 0.5, p.centre[1] - 0.5);
            let residual = 0.0625 * y * y - x * x * (0.0625 - x * x);
            assert!(residual.abs() < 1e-7, "at {t}: ({x}, {y}): {residual}");
        }
        let half = m.pose(d / 2.0);
        assert!((half.centre[0] - 0.5).abs() < 1e-3 && (half.centre[1] - 0.5).abs() < 1e-3);
        // Gerono's lap, by a generic quadrature: the arc length of
        // (a sin u, a sin u cos u) over one period.
        let n = 200_000;
        let lap: f64 = (0..n)
            .map(|k| {
                let u = TAU * (k as f64 + 0.5) / n as f64;
                0.25 * (u.cos().powi(2) + (2.0 * u).cos().powi(2)).sqrt() * TAU / n as f64
            })
            .sum();
        assert!((d - lap / 0.02).abs() < 0.05, "{d} against {}", lap / 0.02);
    }

    #[test]
    fn a_leader_drives_its_profile() {
        let m = MotionSection {
            start: Some([0.2, 0.3, -FRAC_PI_2]),
            // 10 s straight at 2 cm/s toward +x, then a quarter turn left
            // on a 0.1 m radius.
            profile: Some(vec![[10.0, 0.02, 0.0], [FRAC_PI_2 / 0.2, 0.02, 0.2]]),
            centre: None,
            radius_m: None,
            speed_mps: None,
            ..section(MotionKind::Leader)
        }
        .validate()
        .unwrap();
        let p = m.pose(10.0);
        assert!((p.centre[0] - 0.4).abs() < 1e-9 && (p.centre[1] - 0.3).abs() < 1e-9);
        let e = m.pose(100.0);
        assert!((e.centre[0] - 0.5).abs() < 1e-6 && (e.centre[1] - 0.4).abs() < 1e-6);
        assert!((e.rotation - FRAC_PI_2).abs() < 1e-6);
    }

    fn square_path(heading: HeadingMode) -> TargetMotion {
        MotionSection {
            // 20 cm along +x at 2 cm/s, a left quarter turn at 0.1 rad/s,
            // 20 cm up.
            waypoints: Some(vec![[0.2, 0.2], [0.4, 0.2], [0.4, 0.4]]),
            turn_rate_radps: Some(0.1),
            ramp_s: Some(0.0),
            dwell_s: Some(0.0),
            centre: None,
            radius_m: None,
            heading,
            ..section(MotionKind::Path)
        }
        .validate()
        .unwrap()
    }

    #[test]
    fn a_path_stops_at_each_corner_to_turn() {
        let m = square_path(HeadingMode::Tangent);
        let quarter = FRAC_PI_2 / 0.1;
        assert!((m.duration_s() - (20.0 + quarter)).abs() < TAB_DT_S);
        let p = m.pose(5.0);
        assert!((p.centre[0] - 0.3).abs() < 1e-9 && (p.centre[1] - 0.2).abs() < 1e-9);
        assert!((p.velocity[0] - 0.02).abs() < 1e-9 && p.rotation.abs() < 1e-12);
        // At the corner: standing, turning left at 0.1 rad/s.
        let c = m.pose(10.0 + quarter / 2.0);
        assert_eq!(c.velocity, [0.0, 0.0]);
        assert!((c.rate - 0.1).abs() < 1e-6 && (c.rotation - FRAC_PI_2 / 2.0).abs() < 1e-3);
        // Turning, it is under way: what comes next is the turn itself.
        let next = m.upcoming(10.0 + quarter / 2.0).unwrap();
        assert!((next.rate - 0.1).abs() < 1e-6);
        let e = m.pose(1e3);
        assert!((e.centre[0] - 0.4).abs() < 1e-9 && (e.centre[1] - 0.4).abs() < 1e-9);
        assert!((e.rotation - FRAC_PI_2).abs() < 1e-9);
        assert!(m.upcoming(1e3).is_none());
        // Turning in place, the robot 0.2 m out moves at 0.02 m/s: within
        // 0.027; at 0.3 m out, 0.03 is not.
        assert!(m.check(0.2, Some(0.03), Some(1.0)).is_ok());
        assert!(m.check(0.3, Some(0.03), Some(1.0)).is_err());
        // A fixed heading: no turn of the formation, the same stops.
        let f = square_path(HeadingMode::Fixed);
        assert_eq!(f.duration_s(), m.duration_s());
        assert_eq!(f.pose(10.0 + quarter / 2.0).rotation, 0.0);
        // Standing at the corner (its robots turning), it knows where it
        // goes next: up.
        let next = f.upcoming(10.0 + quarter / 2.0).unwrap();
        assert!(
            next.velocity[0].abs() < 1e-9 && next.velocity[1] > 0.0,
            "{next:?}"
        );
        assert!(f.check(0.3, Some(0.03), Some(1.0)).is_ok());
        // The same point twice, or a single one, is refused by name.
        let mut s = square_path(HeadingMode::Fixed).section;
        s.waypoints = Some(vec![[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]);
        let e = s.validate().unwrap_err().to_string();
        assert!(
            e.contains("motion.waypoints") && e.contains("points 0 and 1"),
            "{e}"
        );
        s.waypoints = Some(vec![[0.0, 0.0]]);
        assert!(s.validate().is_err());
        s.waypoints = Some(vec![[0.0, 0.0], [1.0, 0.0]]);
        s.ramp_s = Some(-1.0);
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.ramp_s"));
        s.ramp_s = None;
        s.waypoints = None;
        s.kind = MotionKind::Circle;
        s.turn_rate_radps = Some(0.1);
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.turn_rate_radps"));
    }

    #[test]
    fn a_path_speeds_up_and_slows_down_smoothly() {
        let mut s = square_path(HeadingMode::Tangent).section;
        s.ramp_s = Some(5.0);
        let m = s.validate().unwrap();
        // Each piece one ramp longer: 10 + 5, 15.71 + 5, 10 + 5 seconds.
        let quarter = FRAC_PI_2 / 0.1;
        assert!((m.duration_s() - (35.0 + quarter)).abs() < TAB_DT_S);
        // Standing 3 s before the turn and 3 s after it.
        s.dwell_s = Some(3.0);
        let d = s.validate().unwrap();
        assert!((d.duration_s() - (41.0 + quarter)).abs() < TAB_DT_S);
        assert_eq!(d.pose(16.0).rate, 0.0);
        assert!(d.upcoming(16.0).unwrap().rate > 0.0);
        assert_eq!(d.pose(18.0 + 5.0 + quarter + 1.0).rate, 0.0);
        assert!(d.upcoming(18.0 + 5.0 + quarter + 1.0).unwrap().velocity[1] > 0.0);
        // Half way up the first ramp: at half the speed, having covered
        // c/2 (t - T/pi sin(pi t/T)) = 0.01 (2.5 - 5/pi) m.
        let p = m.pose(2.5);
        let want = 0.01 * (2.5 - 5.0 / PI);
        assert!((p.centre[0] - 0.2 - want).abs() < 1e-5, "{:?}", p.centre);
        assert!((p.velocity[0] - 0.01).abs() < 1e-4, "{:?}", p.velocity);
        // Cruising at 0.02 m/s, at rest at the corner, then the turn's
        // rate at its cruise.
        assert!((m.pose(7.5).velocity[0] - 0.02).abs() < 1e-6);
        assert!(m.pose(15.0).velocity[0].abs() < 1e-5);
        assert!((m.pose(15.0 + 2.5 + quarter / 2.0).rate - 0.1).abs() < 1e-6);
        let e = m.pose(1e3);
        assert!((e.centre[1] - 0.4).abs() < 1e-9 && (e.rotation - FRAC_PI_2).abs() < 1e-9);
    }

    #[test]
    fn an_infeasible_path_is_refused_with_the_numbers() {
        let m = section(MotionKind::Circle).validate().unwrap();
        // The formation's far robot 0.2 m out: 0.02 + 0.08 * 0.2 = 0.036
        // m/s, above 0.9 x 0.03 = 0.027.
        let e = m.check(0.2, Some(0.03), Some(1.0)).unwrap_err();
        assert!((e.asks - 0.036).abs() < 1e-6, "{e}");
        assert!((e.cap - 0.027).abs() < 1e-12);
        let text = e.to_string();
        assert!(
            text.contains("0.0360 m/s") && text.contains("max_linear_mps 0.0300"),
            "{text}"
        );
        // 0.1 m out: 0.028 > 0.027 still; 0.05 m out: 0.024, fine.
        assert!(m.check(0.1, Some(0.03), Some(1.0)).is_err());
        assert!(m.check(0.05, Some(0.03), Some(1.0)).is_ok());
        // Fixed heading: the formation does not turn, every robot at 0.02.
        let f = MotionSection {
            heading: HeadingMode::Fixed,
            ..section(MotionKind::Circle)
        }
        .validate()
        .unwrap();
        assert!(f.check(0.2, Some(0.03), Some(1.0)).is_ok());
        // Turning: 0.08 rad/s against 0.9 x 0.05.
        let e = f.check(0.2, Some(0.03), Some(0.05)).unwrap_err();
        assert!(e.to_string().contains("max_angular_radps"), "{e}");
    }

    #[test]
    fn bad_fields_are_named() {
        let mut s = section(MotionKind::Circle);
        s.radius_m = None;
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.radius_m"));
        let mut s = section(MotionKind::Circle);
        s.profile = Some(vec![[1.0, 0.0, 0.0]]);
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.profile"));
        let mut s = section(MotionKind::Leader);
        s.start = Some([0.0, 0.0, 0.0]);
        s.profile = Some(vec![[1.0, 0.0, 0.0]]);
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.centre"));
        let mut s = section(MotionKind::Circle);
        s.headroom = 1.0;
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("motion.headroom"));
    }
}
