//! An order of arrival for dense formations: the places spread out while
//! the robots reach them, then closed in.
//!
//! In a formation whose neighbours are less than a diameter apart rim to
//! rim, a place inside it cannot be reached once its neighbours stand at
//! theirs: the robot would have to pass between two of them. With the
//! paper's labelled robots (fixed assignment) that happens all the time,
//! and the safety filter can only hold the robot back; the old remedies
//! (making way, the deadlock bias) free it after hundreds of seconds.
//!
//! So while the robots reach the formation (step 1), each desired point is
//! moved away from the formation's centre by a common factor `k >= 1`
//! chosen so that two neighbouring places are `2 r + clearance` apart rim
//! to rim, a robot's width and the clearance: a robot fits between any two
//! (the factor is capped where the spread formation would no longer fit in
//! the filter's arena). Once the farthest robot is within
//! [`SafetyConfig::spread_close_m`] of its spread place the factor falls
//! with that distance (and never rises again), and it is 1 from the frame
//! the farthest robot is within [`THERE_M`] of its place, or from the
//! frame that distance has not fallen by [`PROGRESS_M`] for
//! [`SafetyConfig::spread_stall_s`]. A uniform contraction of a formation
//! keeps every pair's distance at or above the final one, so closing in is
//! itself collision-free.
//!
//! The spread is for fixed assignment only: with free assignment the
//! robots take the places nearest to them and arrive in no bad order (the
//! spread measured slower there). No I/O, no clock: the time is the
//! frame's.

use crate::formation::centroid;
use crate::geometry::RectifiedPoint;
use crate::safety::SafetyConfig;

/// Within this distance of its spread place, metres, the farthest robot
/// has arrived: the places close in at once.
pub const THERE_M: f64 = 0.1;

/// The least fall of the farthest robot's distance that counts as
/// progress, metres.
pub const PROGRESS_M: f64 = 0.01;

/// The least distance of a robot from where it goes so far, and when it
/// was reached: no fall by [`PROGRESS_M`] for a while is a stall (the
/// spread's farthest robot; an enclosed place's robot in
/// [`crate::order`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    best_m: f64,
    best_at_s: f64,
}

impl Progress {
    /// Nothing recorded yet.
    pub const NONE: Progress = Progress {
        best_m: f64::NAN,
        best_at_s: f64::NAN,
    };

    /// Records the distance `far_m` at `now_s`; the seconds since the
    /// last fall by [`PROGRESS_M`] (0 on the first record).
    pub fn update(&mut self, far_m: f64, now_s: f64) -> f64 {
        if self.best_m.is_nan() || far_m < self.best_m - PROGRESS_M {
            (self.best_m, self.best_at_s) = (far_m, now_s);
        }
        now_s - self.best_at_s
    }
}

/// The spread of one target's places (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// The factor the robots set out with (1: none).
    pub start: f64,
    /// The factor now.
    pub factor: f64,
    /// Whether the spread opens a robot's width between every two places
    /// (or they are that far apart already); false where the arena caps
    /// it or it is off ([`crate::order`] then orders the arrival).
    pub opens: bool,
    // The farthest robot's progress.
    progress: Progress,
}

impl Spread {
    /// No spread.
    pub const NONE: Spread = Spread {
        start: 1.0,
        factor: 1.0,
        opens: false,
        progress: Progress::NONE,
    };

    /// The spread of a target whose places are `places` (metres, on the
    /// target's floor frame), under `config` (`spread` off, fewer than two
    /// places, or places already far enough apart: none).
    pub fn new(config: &SafetyConfig, places: &[RectifiedPoint]) -> Spread {
        if !config.spread || places.len() < 2 {
            return Spread::NONE;
        }
        let mut nearest = f64::INFINITY;
        for (i, a) in places.iter().enumerate() {
            for b in &places[i + 1..] {
                nearest = nearest.min(a.distance(*b));
            }
        }
        let c = centroid(places);
        let reach = places.iter().fold(0.0f64, |m, p| m.max(p.distance(c)));
        // The spread formation, turned any way, inside the arena with the
        // room `inside_arena` keeps by each side.
        let room = config.arena_m.map_or(f64::INFINITY, |[x0, x1, y0, y1]| {
            let m = config.robot_radius_m + config.projection_m + config.clearance_m;
            ((x1 - x0).min(y1 - y0) - 2.0 * m) / (2.0 * reach)
        });
        let wanted = (4.0 * config.robot_radius_m + config.clearance_m) / nearest;
        let k = wanted.min(room);
        let opens = wanted <= room;
        match k.is_finite() && k > 1.0 {
            true => Spread {
                start: k,
                factor: k,
                opens,
                ..Spread::NONE
            },
            false => Spread {
                opens: wanted <= 1.0,
                ..Spread::NONE
            },
        }
    }

    /// `desired` (a place as the paper's law puts it) moved away from the
    /// formation's centre `centre` by the factor.
    pub fn place(&self, centre: RectifiedPoint, desired: RectifiedPoint) -> RectifiedPoint {
        scaled(self.factor, centre, desired)
    }

    /// One frame at time `now_s` whose farthest robot is `far_m` from its
    /// spread place: the factor closes in (module docs).
    pub fn update(&mut self, config: &SafetyConfig, far_m: f64, now_s: f64) {
        if self.factor <= 1.0 {
            return;
        }
        let stalled = self.progress.update(far_m, now_s) > config.spread_stall_s;
        if !(far_m >= THERE_M) || stalled {
            self.factor = 1.0;
            return;
        }
        let close = config.spread_close_m;
        if close > THERE_M {
            let f = ((far_m - THERE_M) / (close - THERE_M)).clamp(0.0, 1.0);
            self.factor = self.factor.min(1.0 + (self.start - 1.0) * f);
        }
    }
}

/// `point` moved away from `centre` by the factor `k` (`point` itself,
/// bit for bit, for `k = 1`).
pub fn scaled(k: f64, centre: RectifiedPoint, point: RectifiedPoint) -> RectifiedPoint {
    if k == 1.0 {
        return point;
    }
    RectifiedPoint::new(
        centre.x + k * (point.x - centre.x),
        centre.y + k * (point.y - centre.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> SafetyConfig {
        SafetyConfig {
            arena_m: None,
            ..SafetyConfig::default()
        }
    }

    fn row(n: usize, step: f64) -> Vec<RectifiedPoint> {
        (0..n)
            .map(|i| RectifiedPoint::new(i as f64 * step, 0.0))
            .collect()
    }

    /// Neighbours 0.156 m apart (1.2 diameters of 13 cm): spread so that
    /// they are 4 r + clearance = 0.27 m apart, a robot's width and the
    /// clearance between two rims; 0.3 m apart already: no spread.
    #[test]
    fn a_dense_formation_spreads_to_a_robots_width_between_rims() {
        let c = config();
        let s = Spread::new(&c, &row(4, 0.156));
        assert!((s.factor - 0.27 / 0.156).abs() < 1e-12, "{s:?}");
        let p = s.place(
            RectifiedPoint::new(0.234, 0.0),
            RectifiedPoint::new(0.312, 0.0),
        );
        // 0.078 from the centre becomes 0.078 k = 0.135.
        assert!((p.x - (0.234 + 0.135)).abs() < 1e-12 && p.y == 0.0, "{p:?}");
        assert_eq!(Spread::new(&c, &row(4, 0.3)).start, 1.0);
        let off = SafetyConfig { spread: false, ..c };
        assert_eq!(Spread::new(&off, &row(4, 0.156)).start, 1.0);
        assert_eq!(Spread::new(&c, &row(1, 0.156)).start, 1.0);
    }

    /// The spread formation must fit in the arena: a row 0.468 m long
    /// (reach 0.234 m) in an arena 0.9 m wide, with 0.0875 m kept by each
    /// side (radius, look-ahead and clearance), spreads by at most (0.9 -
    /// 0.175) / 0.468.
    #[test]
    fn the_spread_is_capped_by_the_arena() {
        let c = SafetyConfig {
            arena_m: Some([0.0, 0.9, 0.0, 2.0]),
            ..SafetyConfig::default()
        };
        let s = Spread::new(&c, &row(4, 0.156));
        assert!((s.factor - 0.725 / 0.468).abs() < 1e-12, "{s:?}");
        let tight = SafetyConfig {
            arena_m: Some([0.0, 0.6, 0.0, 0.6]),
            ..c
        };
        assert_eq!(Spread::new(&tight, &row(4, 0.156)).start, 1.0);
    }

    /// Far off: the full spread; within `spread_close_m` it falls with the
    /// distance and never rises again; within THERE_M it is 1.
    #[test]
    fn the_places_close_in_as_the_farthest_robot_arrives() {
        let c = config();
        let mut s = Spread::new(&c, &row(4, 0.156));
        let k0 = s.start;
        s.update(&c, 1.0, 0.0);
        assert_eq!(s.factor, k0);
        // Halfway between spread_close_m (0.5) and THERE_M (0.1).
        s.update(&c, 0.3, 1.0);
        assert!((s.factor - (1.0 + (k0 - 1.0) / 2.0)).abs() < 1e-12);
        s.update(&c, 0.45, 2.0);
        assert!((s.factor - (1.0 + (k0 - 1.0) / 2.0)).abs() < 1e-12);
        s.update(&c, 0.099, 3.0);
        assert_eq!(s.factor, 1.0);
        s.update(&c, 1.0, 4.0);
        assert_eq!(s.factor, 1.0);
    }

    /// No progress of a centimetre for spread_stall_s: the places close
    /// in at once; progress restarts the wait.
    #[test]
    fn a_stalled_spread_closes_in() {
        let c = config();
        let mut s = Spread::new(&c, &row(4, 0.156));
        let k0 = s.start;
        s.update(&c, 0.8, 0.0);
        s.update(&c, 0.795, c.spread_stall_s);
        assert_eq!(s.factor, k0);
        s.update(&c, 0.78, c.spread_stall_s + 1.0);
        s.update(&c, 0.78, 2.0 * c.spread_stall_s + 1.0);
        assert_eq!(s.factor, k0);
        s.update(&c, 0.78, 2.0 * c.spread_stall_s + 1.1);
        assert_eq!(s.factor, 1.0);
    }
}
