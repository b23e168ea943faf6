//! A leader robot: one robot of the formation that the controller does not
//! command. A person (`rendezvous teleop`) or another program drives it,
//! and the followers keep their places around it.
//!
//! ```toml
//! [leader]                        # in the controller's file
//! robot = 1                       # the leader's id, a robot of the target
//! weight = 100.0                  # its weight in the fit (default)
//! window_s = 2.0                  # its velocity: a line over this long (default)
//! gain_per_s = 0.5                # the followers' tracking feedback (default)
//! lookahead_m = 0.05              # the point ahead they track (default)
//! ```
//!
//! - **The fit.** The formation's similarity is fitted with the leader's
//!   weight far above the others' (1 each,
//!   [`crate::formation::fit_robot_homography_weighted`]). Its desired
//!   point is where it stands, and the followers fix only the formation's
//!   rotation about it: they keep their places around the leader, the
//!   formation turning as little as the fit lets it (the paper's free
//!   rotation).
//! - **The feedforward.** The followers track their moving places with
//!   the tracking law of a path ([`crate::control::track`]). The places'
//!   velocity is the leader's, estimated from its measured positions on
//!   the landmark frame (fixed to the floor as the camera moves): the
//!   slope of a least-squares line over the last `window_s`
//!   ([`LeaderTrack`]). Below [`MOVING_ERRORS`] standard errors of the
//!   slope (the measurements' own noise, from the line's residuals) the
//!   leader stands.
//! - **Safety.** The safety filter sees the leader as an obstacle it
//!   cannot command, moving at that velocity.
//! - **Step 2.** The alignment turn runs only once the leader has stood
//!   still for [`SETTLE_S`].
//!
//! Pure: no I/O.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use protocol::{ConfigError, RobotId};

/// The default weight of the leader in the fit (the others weigh 1).
pub const DEFAULT_WEIGHT: f64 = 100.0;
/// The default window of the leader's velocity, seconds: at 10 frames a
/// second and 3 px of noise, a slope good to about 2 mm/s.
pub const DEFAULT_WINDOW_S: f64 = 2.0;
/// The default feedback gain of the followers' tracking law, 1/s.
pub const DEFAULT_GAIN_PER_S: f64 = 0.5;
/// The default point ahead the followers track, metres.
pub const DEFAULT_LOOKAHEAD_M: f64 = 0.05;
/// A leader slower than this stands, m/s ...
pub const MOVING_MPS: f64 = 0.005;
/// ... or than this many standard errors of its slope (the noise of its
/// measurements, from the line's residuals).
pub const MOVING_ERRORS: f64 = 4.0;
/// Step 2 only after the leader has stood this long, seconds.
pub const SETTLE_S: f64 = 3.0;

/// `[leader]`, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderSection {
    /// The leader's id.
    pub robot: RobotId,
    /// Its weight in the fit (default [`DEFAULT_WEIGHT`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
    /// Its velocity's window, seconds (default [`DEFAULT_WINDOW_S`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window_s: Option<f64>,
    /// The followers' feedback, 1/s (default [`DEFAULT_GAIN_PER_S`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain_per_s: Option<f64>,
    /// The followers' point ahead, metres (default [`DEFAULT_LOOKAHEAD_M`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lookahead_m: Option<f64>,
}

/// A validated leader.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader {
    /// The leader's id.
    pub robot: RobotId,
    /// Its weight in the fit.
    pub weight: f64,
    /// Its velocity's window, seconds.
    pub window_s: f64,
    /// The followers' feedback, 1/s.
    pub gain_per_s: f64,
    /// The followers' point ahead, metres.
    pub lookahead_m: f64,
}

impl LeaderSection {
    /// Validated: every number positive and finite, the weight above 1.
    pub fn validate(&self) -> Result<Leader, ConfigError> {
        let positive = |field: &'static str, v: Option<f64>, default: f64, eg: &str| {
            let v = v.unwrap_or(default);
            if v > 0.0 && v.is_finite() {
                Ok(v)
            } else {
                Err(ConfigError::Invalid {
                    field,
                    problem: format!("{v}: give a positive number, e.g. {eg}"),
                })
            }
        };
        let weight = positive("leader.weight", self.weight, DEFAULT_WEIGHT, "100")?;
        if weight <= 1.0 {
            return Err(ConfigError::Invalid {
                field: "leader.weight",
                problem: format!(
                    "{weight}: the leader must weigh more than a follower (1) to pin the fit; \
                     give e.g. 100"
                ),
            });
        }
        Ok(Leader {
            robot: self.robot,
            weight,
            window_s: positive("leader.window_s", self.window_s, DEFAULT_WINDOW_S, "1.0")?,
            gain_per_s: positive(
                "leader.gain_per_s",
                self.gain_per_s,
                DEFAULT_GAIN_PER_S,
                "0.5",
            )?,
            lookahead_m: positive(
                "leader.lookahead_m",
                self.lookahead_m,
                DEFAULT_LOOKAHEAD_M,
                "0.05",
            )?,
        })
    }
}

/// A least-squares line through the samples.
#[derive(Debug, Clone, Copy)]
struct Line {
    slope: [f64; 2],
    slope_error: f64,
}

/// The leader's recent positions on the landmark frame and the velocity
/// they give.
#[derive(Debug, Clone)]
pub struct LeaderTrack {
    window_s: f64,
    samples: VecDeque<(f64, [f64; 2])>,
    // When it was last seen moving (NaN: never).
    moving_s: f64,
}

impl LeaderTrack {
    /// An empty track over `window_s`.
    pub fn new(window_s: f64) -> Self {
        Self {
            window_s,
            samples: VecDeque::new(),
            moving_s: f64::NAN,
        }
    }

    /// The leader measured at `p` at `t_s`; samples older than the window
    /// are dropped, and a time that does not advance clears the track (a
    /// clock restarted).
    pub fn push(&mut self, t_s: f64, p: [f64; 2]) {
        if !(t_s.is_finite() && p[0].is_finite() && p[1].is_finite()) {
            return;
        }
        if self.samples.back().is_some_and(|(t, _)| *t >= t_s) {
            self.samples.clear();
        }
        self.samples.push_back((t_s, p));
        while self
            .samples
            .front()
            .is_some_and(|(t, _)| *t < t_s - self.window_s)
        {
            self.samples.pop_front();
        }
        if self.moving().is_some() {
            self.moving_s = t_s;
        }
    }

    /// Forgets every sample (the leader lost for longer than a window).
    pub fn clear(&mut self) {
        self.samples.clear();
    }

    /// The slope of the least-squares line through the samples, m/s on
    /// the landmark frame; None with fewer than three samples or a span
    /// under half the window.
    pub fn velocity(&self) -> Option<[f64; 2]> {
        self.line().map(|l| l.slope)
    }

    /// The least-squares line through the samples.
    fn line(&self) -> Option<Line> {
        let n = self.samples.len();
        let (first, last) = (self.samples.front()?, self.samples.back()?);
        if n < 3 || last.0 - first.0 < self.window_s / 2.0 {
            return None;
        }
        let nf = n as f64;
        let (mut tm, mut m) = (0.0, [0.0, 0.0]);
        for (t, p) in &self.samples {
            tm += t / nf;
            m = [m[0] + p[0] / nf, m[1] + p[1] / nf];
        }
        let (mut stt, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for (t, p) in &self.samples {
            let dt = t - tm;
            stt += dt * dt;
            sx += dt * (p[0] - m[0]);
            sy += dt * (p[1] - m[1]);
        }
        if !(stt > 0.0) {
            return None;
        }
        let slope = [sx / stt, sy / stt];
        let mut residual = 0.0;
        for (t, p) in &self.samples {
            let dt = t - tm;
            residual +=
                (p[0] - m[0] - slope[0] * dt).powi(2) + (p[1] - m[1] - slope[1] * dt).powi(2);
        }
        // Per axis, n - 2 degrees of freedom; the slope's error is the
        // residuals' deviation over sqrt(stt).
        let sigma2 = residual / (2.0 * (nf - 2.0));
        Some(Line {
            slope,
            slope_error: (sigma2 / stt).sqrt(),
        })
    }

    /// The slope, when the leader moves: faster than [`MOVING_MPS`] and
    /// than [`MOVING_ERRORS`] standard errors of the slope.
    fn moving(&self) -> Option<[f64; 2]> {
        let l = self.line()?;
        let speed = l.slope[0].hypot(l.slope[1]);
        (speed > MOVING_MPS && speed > MOVING_ERRORS * l.slope_error).then_some(l.slope)
    }

    /// The velocity the followers' places move at: the slope when the
    /// leader moves ([`LeaderTrack::moving`]), else zero.
    pub fn feedforward(&self) -> [f64; 2] {
        self.moving().unwrap_or([0.0, 0.0])
    }

    /// Whether the leader has stood for [`SETTLE_S`] at `now_s` (true for
    /// one never seen moving).
    pub fn settled(&self, now_s: f64) -> bool {
        !(now_s - self.moving_s < SETTLE_S)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slope_of_a_straight_drive_is_its_velocity() {
        let mut t = LeaderTrack::new(1.0);
        assert_eq!(t.velocity(), None);
        for k in 0..60 {
            let s = k as f64 / 30.0;
            t.push(s, [0.3 + 0.02 * s, 0.1 - 0.01 * s]);
        }
        let v = t.velocity().unwrap();
        assert!(
            (v[0] - 0.02).abs() < 1e-12 && (v[1] + 0.01).abs() < 1e-12,
            "{v:?}"
        );
        assert_eq!(t.feedforward(), v);
        assert!(!t.settled(2.0));
        // It stops: within a window the slope is gone, SETTLE_S later it
        // has settled.
        let end = [0.3 + 0.02 * 59.0 / 30.0, 0.1 - 0.01 * 59.0 / 30.0];
        for k in 60..240 {
            t.push(k as f64 / 30.0, end);
        }
        assert_eq!(t.feedforward(), [0.0, 0.0]);
        assert!(t.settled(239.0 / 30.0));
    }

    #[test]
    fn a_noisy_leader_that_stands_stands() {
        // 3 mm of uniform noise (a fixed sequence), standing: the slope's
        // error hides the slope.
        let mut t = LeaderTrack::new(2.0);
        let mut x: u64 = 12345;
        let mut noise = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.006
        };
        let mut moving = 0;
        for k in 0..600 {
            t.push(k as f64 / 10.0, [0.5 + noise(), 0.5 + noise()]);
            if t.feedforward() != [0.0, 0.0] {
                moving += 1;
            }
        }
        assert!(moving <= 6, "{moving} of 600 frames moving");
        // Driving 2 cm/s with the same noise: moving, the slope within
        // 3 mm/s.
        let mut t = LeaderTrack::new(2.0);
        for k in 0..100 {
            let s = k as f64 / 10.0;
            t.push(s, [0.5 + 0.02 * s + noise(), 0.5 + noise()]);
        }
        let v = t.feedforward();
        assert!((v[0] - 0.02).abs() < 0.003 && v[1].abs() < 0.003, "{v:?}");
    }

    #[test]
    fn a_clock_going_back_clears_the_track() {
        let mut t = LeaderTrack::new(1.0);
        for k in 0..30 {
            t.push(k as f64 / 30.0, [0.01 * k as f64, 0.0]);
        }
        assert!(t.velocity().is_some());
        t.push(0.0, [0.0, 0.0]);
        assert_eq!(t.velocity(), None);
    }

    #[test]
    fn a_bad_leader_section_names_the_field() {
        let s = LeaderSection {
            robot: 1,
            weight: Some(1.0),
            window_s: None,
            gain_per_s: None,
            lookahead_m: None,
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("leader.weight"));
        let s = LeaderSection {
            weight: None,
            window_s: Some(0.0),
            ..s
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("leader.window_s"));
    }
}
