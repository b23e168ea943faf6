//! A leader robot's followers, measured from the ground truth with this
//! crate's own arithmetic: the leader-to-follower spacing error.
//!
//! At each world step the followers' offsets from the leader, `o_i = p_i
//! - p_L`, are compared with the target's, `q_i = t_i - t_L`, turned by
//! the best rotation about the leader (`atan2(sum q x o, sum q . o)`: the
//! formation's rotation is free, its translation pinned to the leader):
//! the spacing error is the RMS over the followers of `|o_i - R q_i|`.
//! Its RMS over time and its largest value are taken from the leader's
//! first move (its centre [`MOVED_M`] from where it started) to the end.

use serde::{Deserialize, Serialize};

use protocol::RobotPose;

/// The leader has moved once its centre is this far from its start, m.
pub const MOVED_M: f64 = 0.005;

/// The followers' measures (in the summary).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct LeaderTruth {
    /// From the leader's first move to the end, simulated seconds (both
    /// zero: it never moved).
    pub led_s: [f64; 2],
    /// The leader's path length over that time, metres.
    pub leader_travel_m: f64,
    /// RMS over that time of the spacing error, metres.
    pub spacing_error_rms_m: f64,
    /// Its largest value, metres.
    pub spacing_error_max_m: f64,
}

/// The spacing error of `poses` against `target` (paired by index) about
/// the robot at `leader`, metres (0 with no follower).
pub fn spacing_error_m(poses: &[RobotPose], target: &[RobotPose], leader: usize) -> f64 {
    let (l, tl) = (&poses[leader], &target[leader]);
    let offsets = || {
        poses
            .iter()
            .zip(target)
            .enumerate()
            .filter(move |(i, _)| *i != leader)
            .map(move |(_, (p, t))| {
                (
                    [p.x_m - l.x_m, p.y_m - l.y_m],
                    [t.x_m - tl.x_m, t.y_m - tl.y_m],
                )
            })
    };
    let (mut dot, mut cross, mut n) = (0.0, 0.0, 0usize);
    for (o, q) in offsets() {
        dot += q[0] * o[0] + q[1] * o[1];
        cross += q[0] * o[1] - q[1] * o[0];
        n += 1;
    }
    if n == 0 {
        return 0.0;
    }
    let (s, c) = cross.atan2(dot).sin_cos();
    let sum: f64 = offsets()
        .map(|(o, q)| {
            (o[0] - (c * q[0] - s * q[1])).powi(2) + (o[1] - (s * q[0] + c * q[1])).powi(2)
        })
        .sum();
    (sum / n as f64).sqrt()
}

/// Accumulates [`LeaderTruth`] over a run.
#[derive(Debug, Clone)]
pub struct LeaderMeter {
    leader: usize,
    start: [f64; 2],
    last: [f64; 2],
    first_s: Option<f64>,
    last_s: f64,
    travel_m: f64,
    sum_sq: f64,
    count: u64,
    max_m: f64,
}

impl LeaderMeter {
    /// A meter of the robot at `leader` of `initial`.
    pub fn new(leader: usize, initial: &[RobotPose]) -> Self {
        let p = [initial[leader].x_m, initial[leader].y_m];
        Self {
            leader,
            start: p,
            last: p,
            first_s: None,
            last_s: 0.0,
            travel_m: 0.0,
            sum_sq: 0.0,
            count: 0,
            max_m: 0.0,
        }
    }

    /// The poses at `t_s`.
    pub fn record(&mut self, t_s: f64, poses: &[RobotPose], target: &[RobotPose]) {
        let l = &poses[self.leader];
        let p = [l.x_m, l.y_m];
        if self.first_s.is_none() {
            if (p[0] - self.start[0]).hypot(p[1] - self.start[1]) < MOVED_M {
                return;
            }
            self.first_s = Some(t_s);
            self.last = self.start;
        }
        self.travel_m += (p[0] - self.last[0]).hypot(p[1] - self.last[1]);
        self.last = p;
        self.last_s = t_s;
        let e = spacing_error_m(poses, target, self.leader);
        self.sum_sq += e * e;
        self.count += 1;
        self.max_m = self.max_m.max(e);
    }

    /// The measures so far.
    pub fn truth(&self) -> LeaderTruth {
        LeaderTruth {
            led_s: self.first_s.map_or([0.0, 0.0], |f| [f, self.last_s]),
            leader_travel_m: self.travel_m,
            spacing_error_rms_m: match self.count {
                0 => 0.0,
                n => (self.sum_sq / n as f64).sqrt(),
            },
            spacing_error_max_m: self.max_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f64, y: f64) -> RobotPose {
        RobotPose {
            id: 0,
            x_m: x,
            y_m: y,
            heading_rad: 0.0,
        }
    }

    #[test]
    fn a_turned_and_shifted_formation_has_no_spacing_error() {
        let target = [pose(0.0, 0.0), pose(0.2, 0.0), pose(0.0, 0.1)];
        // Turned a quarter about the leader and moved: the offsets (0.2, 0)
        // and (0, 0.1) become (0, 0.2) and (-0.1, 0).
        let poses = [pose(1.0, 1.0), pose(1.0, 1.2), pose(0.9, 1.0)];
        assert!(spacing_error_m(&poses, &target, 0) < 1e-12);
        // One follower 3 cm off along its offset, by hand: the best
        // rotation stays a quarter (the error is radial), the RMS over
        // the two followers sqrt(0.03^2 / 2).
        let poses = [pose(1.0, 1.0), pose(1.0, 1.23), pose(0.9, 1.0)];
        let e = spacing_error_m(&poses, &target, 0);
        assert!((e - (0.03f64 * 0.03 / 2.0).sqrt()).abs() < 1e-12, "{e}");
    }

    #[test]
    fn the_meter_starts_at_the_leaders_first_move() {
        let target = [pose(0.0, 0.0), pose(0.2, 0.0)];
        let mut m = LeaderMeter::new(0, &[pose(0.0, 0.0), pose(0.2, 0.0)]);
        m.record(1.0, &[pose(0.001, 0.0), pose(0.5, 0.0)], &target);
        assert_eq!(m.truth(), LeaderTruth::default());
        m.record(2.0, &[pose(0.01, 0.0), pose(0.21, 0.0)], &target);
        m.record(3.0, &[pose(0.02, 0.0), pose(0.24, 0.0)], &target);
        let t = m.truth();
        assert_eq!(t.led_s, [2.0, 3.0]);
        assert!((t.leader_travel_m - 0.02).abs() < 1e-12);
        assert!((t.spacing_error_max_m - 0.02).abs() < 1e-12, "{t:?}");
        assert!((t.spacing_error_rms_m - (0.0004f64 / 2.0).sqrt()).abs() < 1e-12);
    }
}
