//! The ground truth of a travelling formation: where the formation's
//! centre should be on the floor at each time (the scenario's path, with
//! this crate's own arithmetic, not the controller's table), and the
//! measures of a run against it: the formation error while moving, the
//! centre's tracking error, and the time to re-form after the motion.

use std::f64::consts::{PI, TAU};

use serde::{Deserialize, Serialize};

/// The path of the formation's centre on the floor frame (metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ReferencePath {
    /// A circle, from `start_angle_rad` (from `+x`) at `speed_mps`.
    Circle {
        /// Its centre.
        centre: [f64; 2],
        /// Its radius.
        radius_m: f64,
        /// Speed along it.
        speed_mps: f64,
        /// Times round.
        laps: f64,
        /// The start's angle about the centre.
        start_angle_rad: f64,
        /// Clockwise seen from above.
        clockwise: bool,
    },
    /// Gerono's lemniscate `(a sin u, a sin u cos u)` about `centre`, at
    /// constant speed.
    Lemniscate {
        /// Its centre.
        centre: [f64; 2],
        /// `a`, half its width.
        half_width_m: f64,
        /// Speed along it.
        speed_mps: f64,
        /// Times round.
        laps: f64,
    },
    /// A unicycle from `start` (`[x, y, heading from +y]`) through
    /// `profile` (`[duration_s, v, omega]` each).
    Leader {
        /// Its start pose.
        start: [f64; 3],
        /// Its profile.
        profile: Vec<[f64; 3]>,
    },
    /// Straight legs through `waypoints` at `speed_mps`, standing at each
    /// corner for the turn to the next leg (the smaller angle) at
    /// `turn_rate_radps`.
    Path {
        /// The corners, the first the start.
        waypoints: Vec<[f64; 2]>,
        /// Speed along a leg.
        speed_mps: f64,
        /// Turn rate at a corner.
        turn_rate_radps: f64,
        /// Every leg and turn speeds up from rest over this (speed
        /// `c (1 - cos(pi t / ramp)) / 2`) and down again; shorter ramps
        /// where a piece is too short for both at cruise.
        ramp_s: f64,
        /// It stands this long at each waypoint before it turns and
        /// before it sets off again.
        dwell_s: f64,
    },
}

/// A piece of `amount` at cruise `c` with ramps of `ramp`: its duration,
/// and its speed at `t`.
fn ramp_piece(amount: f64, c: f64, ramp: f64) -> (f64, impl Fn(f64) -> f64) {
    let ramp = ramp.min(amount / c);
    let duration = amount / c + ramp;
    let speed = move |t: f64| {
        let edge = t.min(duration - t);
        if edge < 0.0 {
            0.0
        } else if edge < ramp {
            c * (1.0 - (PI * edge / ramp).cos()) / 2.0
        } else {
            c
        }
    };
    (duration, speed)
}

/// How far a piece has gone at `t`: its speed integrated by Simpson's
/// rule.
fn covered(speed: impl Fn(f64) -> f64, t: f64) -> f64 {
    if t <= 0.0 {
        return 0.0;
    }
    simpson(speed, t, 200)
}

/// The integral of `f` over `[0, t]` by Simpson's rule on `m` (even)
/// intervals.
fn simpson(f: impl Fn(f64) -> f64, t: f64, m: usize) -> f64 {
    let h = t / m as f64;
    (0..=m)
        .map(|k| {
            let w = if k == 0 || k == m {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            w * f(k as f64 * h)
        })
        .sum::<f64>()
        * h
        / 3.0
}

/// The legs of a path: `(start, end, seconds standing before it)`.
fn legs(
    waypoints: &[[f64; 2]],
    turn_rate: f64,
    ramp: f64,
    dwell: f64,
) -> Vec<([f64; 2], [f64; 2], f64)> {
    waypoints
        .windows(2)
        .enumerate()
        .map(|(k, w)| {
            let stand = if k == 0 {
                0.0
            } else {
                // The angle between the two legs' directions, by the dot
                // and cross products: in [0, pi].
                let (a, b, c) = (waypoints[k - 1], w[0], w[1]);
                let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
                let angle = (u[0] * v[1] - u[1] * v[0])
                    .atan2(u[0] * v[0] + u[1] * v[1])
                    .abs();
                if angle > 0.0 {
                    dwell + ramp_piece(angle, turn_rate, ramp).0 + dwell
                } else {
                    dwell
                }
            };
            (w[0], w[1], stand)
        })
        .collect()
}

/// A travelling formation's path and when it starts (seconds of
/// simulated time: the controller's path clock starts at its first
/// frame, the world's frame at t = 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TravelSpec {
    /// The path.
    pub path: ReferencePath,
    /// Its start, seconds.
    pub start_s: f64,
}

/// The measures of a travelling formation (in the summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TravelTruth {
    /// The motion's start and end, simulated seconds.
    pub motion_s: [f64; 2],
    /// RMS of the formation error (rigid, percent of the target's RMS
    /// radius) over the motion, sampled every world step.
    pub moving_formation_error_rms_percent: f64,
    /// Its largest value over the motion.
    pub moving_formation_error_max_percent: f64,
    /// RMS distance of the robots' centroid from the path's point, over
    /// the motion, metres.
    pub tracking_error_rms_m: f64,
    /// Its largest value, metres.
    pub tracking_error_max_m: f64,
    /// RMS distance of the robots' journey since the motion's start (their
    /// centroid's displacement) from the path's, metres: the tracking
    /// error of a formation that may start off the path.
    pub displacement_error_rms_m: f64,
    /// Its largest value, metres.
    pub displacement_error_max_m: f64,
    /// From the motion's end until the formation error is first below the
    /// convergence bound, seconds (None: not within the run).
    pub re_form_s: Option<f64>,
}

/// Steps of the lemniscate's own integration, seconds.
const LEMNISCATE_DT_S: f64 = 0.01;

/// A path ready to be evaluated.
#[derive(Debug, Clone)]
pub struct Reference {
    path: ReferencePath,
    duration_s: f64,
    // The lemniscate: its parameter u every LEMNISCATE_DT_S.
    u_table: Vec<f64>,
    // A path: its legs, each with the time standing before it.
    legs: Vec<([f64; 2], [f64; 2], f64)>,
}

impl Reference {
    /// Prepares `path`.
    pub fn new(path: &ReferencePath) -> Self {
        let path_legs = match path {
            ReferencePath::Path {
                waypoints,
                turn_rate_radps,
                ramp_s,
                dwell_s,
                ..
            } => legs(waypoints, *turn_rate_radps, *ramp_s, *dwell_s),
            _ => Vec::new(),
        };
        let (duration_s, u_table) = match path {
            ReferencePath::Circle {
                radius_m,
                speed_mps,
                laps,
                ..
            } => (laps * TAU * radius_m / speed_mps, Vec::new()),
            ReferencePath::Lemniscate {
                half_width_m: a,
                speed_mps: v,
                laps,
                ..
            } => {
                // The lap's length by Simpson's rule, then u(t) by RK4 on
                // du/dt = v / |f'(u)|.
                let speed_u = |u: f64| a * (u.cos().powi(2) + (2.0 * u).cos().powi(2)).sqrt();
                let m = 4000;
                let lap = simpson(speed_u, TAU, m);
                let duration = laps * lap / v;
                let f = |u: f64| v / speed_u(u);
                let n = (duration / LEMNISCATE_DT_S).ceil() as usize + 1;
                let mut u = 0.0;
                let mut table = Vec::with_capacity(n + 1);
                table.push(u);
                let dt = LEMNISCATE_DT_S;
                for _ in 0..n {
                    let k1 = f(u);
                    let k2 = f(u + dt / 2.0 * k1);
                    let k3 = f(u + dt / 2.0 * k2);
                    let k4 = f(u + dt * k3);
                    u += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                    table.push(u);
                }
                (duration, table)
            }
            ReferencePath::Leader { profile, .. } => {
                (profile.iter().map(|p| p[0]).sum(), Vec::new())
            }
            ReferencePath::Path {
                speed_mps, ramp_s, ..
            } => (
                path_legs
                    .iter()
                    .map(|(a, b, stand)| {
                        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                        stand + ramp_piece(len, *speed_mps, *ramp_s).0
                    })
                    .sum(),
                Vec::new(),
            ),
        };
        Self {
            path: path.clone(),
            duration_s,
            u_table,
            legs: path_legs,
        }
    }

    /// How long the motion lasts, seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The centre at `tau` seconds into the motion (held at the ends).
    pub fn centre_at(&self, tau: f64) -> [f64; 2] {
        let tau = tau.clamp(0.0, self.duration_s);
        match &self.path {
            ReferencePath::Circle {
                centre,
                radius_m,
                speed_mps,
                start_angle_rad,
                clockwise,
                ..
            } => {
                let turn = speed_mps * tau / radius_m;
                let a = if *clockwise {
                    start_angle_rad - turn
                } else {
                    start_angle_rad + turn
                };
                [
                    centre[0] + radius_m * a.cos(),
                    centre[1] + radius_m * a.sin(),
                ]
            }
            ReferencePath::Lemniscate {
                centre,
                half_width_m: a,
                ..
            } => {
                let x = tau / LEMNISCATE_DT_S;
                let k = (x.floor() as usize).min(self.u_table.len() - 2);
                let f = x - k as f64;
                let u = self.u_table[k] + f * (self.u_table[k + 1] - self.u_table[k]);
                [centre[0] + a * u.sin(), centre[1] + a * u.sin() * u.cos()]
            }
            ReferencePath::Leader { start, profile } => {
                // Segment by segment: a straight piece, or an arc about
                // the centre of its turn.
                let (mut x, mut y, mut phi) = (start[0], start[1], start[2]);
                let mut left = tau;
                for &[d, v, w] in profile {
                    let t = left.min(d);
                    if w == 0.0 {
                        x -= v * t * phi.sin();
                        y += v * t * phi.cos();
                    } else {
                        let r = v / w;
                        // The turn's centre is r to the robot's left.
                        let (cx, cy) = (x - r * phi.cos(), y - r * phi.sin());
                        phi += w * t;
                        x = cx + r * phi.cos();
                        y = cy + r * phi.sin();
                    }
                    left -= t;
                    if left <= 0.0 {
                        break;
                    }
                }
                [x, y]
            }
            ReferencePath::Path {
                waypoints,
                speed_mps,
                ramp_s,
                ..
            } => {
                let mut left = tau;
                let mut at = waypoints[0];
                for &(a, b, stand) in &self.legs {
                    left -= stand;
                    if left <= 0.0 {
                        return a;
                    }
                    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                    let (duration, speed) = ramp_piece(len, *speed_mps, *ramp_s);
                    let s = covered(speed, left.min(duration)).min(len);
                    at = [
                        a[0] + (b[0] - a[0]) * s / len,
                        a[1] + (b[1] - a[1]) * s / len,
                    ];
                    left -= duration;
                    if left <= 0.0 {
                        break;
                    }
                }
                at
            }
        }
    }
}

/// Accumulates [`TravelTruth`] over a run.
#[derive(Debug, Clone)]
pub struct TravelMeter {
    reference: Reference,
    start_s: f64,
    offset: [f64; 2],
    samples: u64,
    formation_sq: f64,
    formation_max: f64,
    tracking_sq: f64,
    tracking_max: f64,
    displacement_sq: f64,
    displacement_max: f64,
    start_centroid: Option<[f64; 2]>,
    re_form_s: Option<f64>,
}

impl TravelMeter {
    /// A meter for `spec`, its path on the landmark frame, shifted to the
    /// floor by `offset` (the landmark `c0`'s floor position).
    pub fn new(spec: &TravelSpec, offset: [f64; 2]) -> Self {
        Self {
            reference: Reference::new(&spec.path),
            start_s: spec.start_s,
            offset,
            samples: 0,
            formation_sq: 0.0,
            formation_max: 0.0,
            tracking_sq: 0.0,
            tracking_max: 0.0,
            displacement_sq: 0.0,
            displacement_max: 0.0,
            start_centroid: None,
            re_form_s: None,
        }
    }

    /// The motion's end, simulated seconds.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.reference.duration_s()
    }

    /// One world step at `t`: the robots' centroid and the formation error.
    pub fn record(&mut self, t: f64, centroid: [f64; 2], formation_error: f64, bound: f64) {
        let end = self.end_s();
        if t >= self.start_s && t <= end {
            let c = self.reference.centre_at(t - self.start_s);
            let e =
                (centroid[0] - c[0] - self.offset[0]).hypot(centroid[1] - c[1] - self.offset[1]);
            let c0 = self.reference.centre_at(0.0);
            let s0 = *self.start_centroid.get_or_insert(centroid);
            let d =
                (centroid[0] - s0[0] - (c[0] - c0[0])).hypot(centroid[1] - s0[1] - (c[1] - c0[1]));
            self.displacement_sq += d * d;
            self.displacement_max = self.displacement_max.max(d);
            self.samples += 1;
            self.formation_sq += formation_error * formation_error;
            self.formation_max = self.formation_max.max(formation_error);
            self.tracking_sq += e * e;
            self.tracking_max = self.tracking_max.max(e);
        } else if t > end && self.re_form_s.is_none() && formation_error < bound {
            self.re_form_s = Some(t - end);
        }
    }

    /// The measures so far.
    pub fn truth(&self) -> TravelTruth {
        let n = self.samples.max(1) as f64;
        TravelTruth {
            motion_s: [self.start_s, self.end_s()],
            moving_formation_error_rms_percent: (self.formation_sq / n).sqrt(),
            moving_formation_error_max_percent: self.formation_max,
            tracking_error_rms_m: (self.tracking_sq / n).sqrt(),
            tracking_error_max_m: self.tracking_max,
            displacement_error_rms_m: (self.displacement_sq / n).sqrt(),
            displacement_error_max_m: self.displacement_max,
            re_form_s: self.re_form_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_circle_by_hand() {
        let r = Reference::new(&ReferencePath::Circle {
            centre: [0.5, 0.5],
            radius_m: 0.25,
            speed_mps: 0.02,
            laps: 1.0,
            start_angle_rad: 0.0,
            clockwise: false,
        });
        assert!((r.duration_s() - 78.539_816).abs() < 1e-5);
        let q = r.centre_at(r.duration_s() / 4.0);
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.75).abs() < 1e-12);
        assert_eq!(r.centre_at(-3.0), [0.75, 0.5]);
    }

    #[test]
    fn a_lemniscate_lap_at_constant_speed() {
        let r = Reference::new(&ReferencePath::Lemniscate {
            centre: [0.0, 0.0],
            half_width_m: 0.3,
            speed_mps: 0.02,
            laps: 1.0,
        });
        // Equal distances in equal times, and back at the centre after a lap.
        let d = r.duration_s();
        let mut prev = r.centre_at(0.0);
        for k in 1..=100 {
            let p = r.centre_at(d * k as f64 / 100.0);
            let step = (p[0] - prev[0]).hypot(p[1] - prev[1]);
            assert!(
                (step - 0.02 * d / 100.0).abs() < 0.02 * d / 100.0 * 0.02,
                "{k}: {step}"
            );
            prev = p;
        }
        let end = r.centre_at(d);
        assert!(end[0].abs() < 1e-6 && end[1].abs() < 1e-6, "{end:?}");
    }

    #[test]
    fn a_path_by_hand() {
        // 10 cm up at 1 cm/s, a right angle at 0.1 rad/s (15.7 s), 20 cm
        // along +x, then back (a half turn, 31.4 s).
        let r = Reference::new(&ReferencePath::Path {
            waypoints: vec![[0.0, 0.0], [0.0, 0.1], [0.2, 0.1], [0.1, 0.1]],
            speed_mps: 0.01,
            turn_rate_radps: 0.1,
            ramp_s: 0.0,
            dwell_s: 0.0,
        });
        let quarter = PI / 2.0 / 0.1;
        assert!((r.duration_s() - (10.0 + quarter + 20.0 + 2.0 * quarter + 10.0)).abs() < 1e-9);
        let p = r.centre_at(5.0);
        assert!(p[0] == 0.0 && (p[1] - 0.05).abs() < 1e-12, "{p:?}");
        // Standing at the corner while the formation turns.
        assert_eq!(r.centre_at(10.0 + quarter / 2.0), [0.0, 0.1]);
        let p = r.centre_at(10.0 + quarter + 5.0);
        assert!(
            (p[0] - 0.05).abs() < 1e-12 && (p[1] - 0.1).abs() < 1e-12,
            "{p:?}"
        );
        let e = r.centre_at(1e3);
        assert!(
            (e[0] - 0.1).abs() < 1e-12 && (e[1] - 0.1).abs() < 1e-12,
            "{e:?}"
        );
        // Ramps of 4 s: every piece 4 s longer, and the first ramp covers
        // c T / 2 = 2 cm (the mean of the raised cosine).
        let r = Reference::new(&ReferencePath::Path {
            waypoints: vec![[0.0, 0.0], [0.0, 0.1], [0.2, 0.1]],
            speed_mps: 0.01,
            turn_rate_radps: 0.1,
            ramp_s: 4.0,
            dwell_s: 2.0,
        });
        // And 2 s standing before and after the turn.
        assert!((r.duration_s() - (14.0 + 2.0 + quarter + 4.0 + 2.0 + 24.0)).abs() < 1e-9);
        let p = r.centre_at(4.0);
        assert!(p[0].abs() < 1e-12 && (p[1] - 0.02).abs() < 1e-9, "{p:?}");
        assert_eq!(r.centre_at(16.0 + quarter / 2.0), [0.0, 0.1]);
        let p = r.centre_at(14.0 + 2.0 + quarter + 4.0 + 2.0 + 4.0);
        assert!(
            (p[0] - 0.02).abs() < 1e-9 && (p[1] - 0.1).abs() < 1e-12,
            "{p:?}"
        );
    }

    #[test]
    fn a_leader_square_by_hand() {
        // 10 s up at 1 cm/s, a quarter turn left in place, 10 s on.
        let r = Reference::new(&ReferencePath::Leader {
            start: [0.0, 0.0, 0.0],
            profile: vec![[10.0, 0.01, 0.0], [1.0, 0.0, PI / 2.0], [10.0, 0.01, 0.0]],
        });
        let p = r.centre_at(21.0);
        assert!(
            (p[0] + 0.1).abs() < 1e-12 && (p[1] - 0.1).abs() < 1e-12,
            "{p:?}"
        );
        // A half circle of radius 0.1 m to the left: from (0, 0) facing +y
        // to (-0.2, 0).
        let r = Reference::new(&ReferencePath::Leader {
            start: [0.0, 0.0, 0.0],
            profile: vec![[PI * 10.0, 0.01, 0.1]],
        });
        let p = r.centre_at(100.0);
        assert!((p[0] + 0.2).abs() < 1e-12 && p[1].abs() < 1e-12, "{p:?}");
    }
}
