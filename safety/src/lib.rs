//! Collision avoidance as a safety filter between the control law and the
//! commands (the centralised controller's, `controller_node::control`; a
//! camera's control unit's, `controller_node::unit`; a robot agent's on its
//! own command, `robot_agent::avoid`): minimally invasive barrier certificates in the style of the
//! Robotarium's (`rps.utilities.barrier_certificates`, unicycle version
//! with a boundary), in the rectified floor frame, in metres.
//!
//! Each unicycle is represented by a point `d` ahead of its centre,
//! `p = x + d e(phi)` with the heading direction `e(phi) = (-sin, cos)`
//! (headings from `+y`, counter-clockwise). The point moves as a single
//! integrator, `p' = v e + d omega n` with `n = de/dphi = (-cos, -sin)`,
//! so the law's `(v, omega)` is a velocity `u^` of `p`, and back
//! `v = e . u`, `omega = n . u / d`. The filter solves
//!
//! ```text
//! min sum_i w_i |u_i - u^_i|^2   subject to, for every pair i < j,
//!     -2 (p_i - p_j) . (u_i - u_j) <= gamma h_ij^3,  h_ij = |p_i - p_j|^2 - Dp^2
//!     -2 (c_i - c_j) . (v_i e_i - v_j e_j) <= max(gamma g_ij^3, beta g_ij),  g_ij = |c_i - c_j|^2 - Dc^2
//! (the barrier h' >= -gamma h^3 keeps h >= 0), for every robot
//! and side of the arena  u . n_side <= kappa gamma (distance to side - radius)^3,
//! and the speed bounds  |e . u| <= v_max,  |n . u| <= d w_i,
//! ```
//!
//! (the law's command is first scaled into `v_max`, and `w_max` when set,
//! as the agents scale it, so what is filtered is what the robots would
//! do; `w_i` is the turn bound, or the law's turn if more: the law's
//! velocity always meets its own bounds)
//!
//! Two barriers per pair. The centres' (`c = x`, `v = e . u`, exact for a
//! unicycle, whose centre moves only along its heading) is the guarantee:
//! `Dc = 2 radius + margin` between the centres. Its bound is the larger
//! of the cube and a linear term `beta g` ([`SafetyConfig::centre_gain`],
//! 1/s): both are class-K, and the cube alone lets two robots a centimetre
//! above `Dc` close at a tenth of a millimetre per second. In a dense
//! formation two neighbours whose straight paths to their places dip that
//! close (a pair turned against its places) crept for 50 to 100 s, the
//! study's worst tail; with the linear term the gap still only decays
//! (by at most `beta` of it per second, a tenth per frame at 10 frames/s
//! for the default 1). Alone it can only brake;
//! the points' barrier is what steers a robot round another, with `Dp =
//! 2 radius + margin + d`. The Robotarium inflates the points' distance by
//! `2 d` instead, which guarantees the centres' distance by itself but
//! keeps two robots side by side `2 d` further apart than their centres
//! need (`d` here): a ring of robots 0.37 m apart becomes a wall another
//! cannot pass (docs/SIMULATION.md measures both). Robots that do not move (stopped, no
//! heading) are obstacles with `u = 0`. Pair rows that cannot bind
//! (`2 |p_i - p_j| (|u_i|max + |u_j|max) < gamma h^3`, likewise for the
//! centres with `v_max`) are left out, which changes nothing in the
//! solution; pairs farther apart than the distance where no row can bind
//! at all are not even looked at (the robots are swept in order of `x`).
//! `u = 0` meets every row while the robots are apart, so the QP is
//! always feasible.
//!
//! Solving it. Robots joined by pair rows, directly or through others, are
//! a group; the cost is a sum over robots and no row spans two groups, so
//! each group is a QP of its own, solved only when the law's velocities
//! break one of its rows (otherwise they are the solution and pass
//! unchanged). A group's QP is solved by the dual's coordinate ascent
//! (Hildreth's method, over-relaxed), started from the last frame's
//! multipliers; the small groups of a scenario converge in a few sweeps.
//! A crowded group that has not converged within [`MAX_SWEEPS`] is solved
//! exactly by a primal-dual active-set method from the multipliers the
//! ascent reached (each guess of the binding rows one sparse LDL' of the
//! KKT system, Clarabel's QDLDL). Only when neither settles does Clarabel's
//! interior point solve the group (every method is the same QP:
//! [`QpMethod`]); when that fails too, the group's robots stop.
//!
//! Dense formations. A formation whose neighbours stand closer than `Dc`
//! or `Dp` could never be reached: the robots stopped a few centimetres
//! short for good. So the distances are per pair
//! ([`SafetyConfig::pair_distances`]): the centres' is at most the two
//! robots' places' distance less half the clearance, and within `settle_m`
//! of their places both fade in proportion to the farther one's distance
//! to go, the centres' to the floor `2 radius + clearance / 2`, the
//! points' to nothing (the points' barrier only steers, and two robots at
//! their places facing each other have their points `2 d` closer than
//! their centres). The floor is the guarantee. A formation whose places
//! are closer than `2 radius + clearance` is refused before the run
//! ([`check_formation`]). A robot without a place (not seen) keeps the
//! whole barrier with every other.
//!
//! The weights give way to the robot with the farthest to go: `w_i = 1 +
//! k rho_i / max_j rho_j`, `rho` the distance to the desired point and `k`
//! the priority gain (0: the Robotarium's equal weights). The run ends when
//! the last robot arrives, so a robot near its place (which has time to
//! spare) moves aside or waits rather than hold up the one whose path
//! sets the convergence time; the constraints, and so the guarantee, are
//! the same.
//!
//! Priority alone does not let a robot pass another in a sliding contact.
//! The QP removes only the approaching part of two robots' velocities;
//! when both ask to move the same way along the contact's tangent (one
//! crossing the other's path, the other drifting across it), both slide
//! that way together and the one with the farther to go is carried
//! along beside the other, round it at the difference of their speeds (a
//! robot was carried 1 m this way, for 36 s). So before the QP, in every
//! pair of moving robots whose points are closer than `Dp + give_way_m`
//! and closing: when the one with the farther to go is sliding (its ask
//! along the tangent at least [`SLIDING`] of its ask along the line
//! between them), the other drops the part of its ask along the tangent
//! that has the same sign. It then stands aside on the line while the
//! first goes round it; the constraints are the same.
//!
//! A deadlock (two robots facing each other: the filter cancels what the
//! law asks) is detected per robot when the filtered speed stays under a
//! fraction of the asked one for some frames (a robot counts as held
//! until it has moved freely [`SafetyConfig::release_frames`] frames in a
//! row: a pair in contact that slips forward one frame in five, as the
//! QP's active rows change, was never counted held for the five frames
//! that start the bias, nor the twenty of making way); while it lasts, the law's
//! velocity of that robot is turned clockwise by a fixed bias angle before
//! filtering, so both robots of a symmetric pair veer the same way round.
//! A deadlock that lasts [`SafetyConfig::deadlock_flip_frames`] turns the
//! bias the other way, and back, as long as it lasts: two robots held
//! face to face by a wall may go round each other one way only (in a
//! circle of 22 by its arena's side two robots stayed held for over 5000
//! frames and the run never converged; with the flip it converges).
//!
//! A jam (a robot whose place is inside a dense formation, held back by
//! neighbours already settled at theirs, whose own neighbours hold them in
//! turn) is not a pair's deadlock, and neither the weights nor the bias
//! free it (two dense grids of the study jammed for good: docs/SIMULATION.md).
//! So a robot held back for
//! [`SafetyConfig::make_way_frames`] frames asks the robot holding it, if
//! that one is settled (within `settle_m` of its place, with less to go),
//! to make way: for as many frames its ask is to drive off the held
//! robot's path to its place, to the side of that path it stands on, at
//! full speed (or as fast as its turn bound lets it turn that way). The
//! law then brings it back. The ask goes through the QP like any other, so
//! the guarantee is the same.

use std::collections::HashMap;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The turn rate the filter may ask of a robot without a turn cap, rad/s.
pub const FREE_TURN_RADPS: f64 = 2.0;

/// A robot is sliding round another, for the give-way rule, when its ask
/// along their contact's tangent is at least this fraction of its ask
/// along the line between them (below it, it is pushing the other, and the
/// other's own slide is what clears the way).
pub const SLIDING: f64 = 0.25;

/// A bad safety setting.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SafetyError {
    /// A number that must be positive (and finite) is not.
    #[error("safety.{field} = {value}: must be a positive number")]
    NotPositive {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A number that may be zero but must not be negative (and must be
    /// finite) is not.
    #[error("safety.{field} = {value}: must be zero or a positive number")]
    Negative {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A number that must be finite (any sign) is not.
    #[error("safety.{field} = {value}: must be a finite number")]
    NotFinite {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The arena is empty.
    #[error("safety.arena_m = {0:?}: give [x_min, x_max, y_min, y_max] with x_min < x_max, y_min < y_max")]
    Arena([f64; 4]),
}

/// The filter's settings (`[safety]` in `controller.toml` resolves to
/// these; as a file of their own, `robot-agent --safety FILE`, a field
/// left out takes its default and an unknown one is refused by name).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// A robot's radius, metres (a Khepera III is 130 mm across).
    pub robot_radius_m: f64,
    /// Extra distance kept between two robots' rims, metres (default
    /// 0.005: with the centres' floor, `clearance_m / 2`, no margin beyond
    /// it; 2 cm cost convergence time at every density of the study and
    /// bought no contact less, docs/SIMULATION.md; raise it where the
    /// robots' measured positions are noisier than the clearance).
    pub margin_m: f64,
    /// How far ahead of its centre a robot's point is taken, metres
    /// (default 0.0125).
    pub projection_m: f64,
    /// The barrier gain `gamma`.
    pub barrier_gain: f64,
    /// The boundary's gain, relative to `gamma` (the Robotarium's 0.4).
    pub boundary_gain: f64,
    /// Largest linear speed of a robot, m/s (the agents' cap).
    pub max_speed_mps: f64,
    /// Largest turn rate, rad/s (the agents' cap; None: none).
    pub max_turn_radps: Option<f64>,
    /// The arena `[x_min, x_max, y_min, y_max]` in the floor frame, metres
    /// (None: no boundary).
    pub arena_m: Option<[f64; 4]>,
    /// A robot is in deadlock after this many frames held back.
    pub deadlock_frames: u32,
    /// Held back: filtered speed under this fraction of the asked one.
    pub deadlock_fraction: f64,
    /// The clockwise turn given to a deadlocked robot's velocity, radians.
    pub deadlock_bias_rad: f64,
    /// The priority gain `k` of the weights `1 + k rho_i / max rho` (0:
    /// every robot's deviation weighs the same).
    pub priority_gain: f64,
    /// How far beyond the points' distance the give-way rule reaches,
    /// metres (0: never; module docs).
    pub give_way_m: f64,
    /// The least gap between two robots' rims in a feasible formation,
    /// metres: every two places at least `2 radius + clearance` apart
    /// ([`check_formation`]). The filter never lets two centres closer
    /// than `2 radius + clearance / 2`.
    pub clearance_m: f64,
    /// Within this distance of their places, metres, two robots' margin
    /// and look-ahead fade out (module docs; 0: never).
    pub settle_m: f64,
    /// A robot held back this many frames asks the settled robot that
    /// holds it (within `settle_m` of its place, with less to go) to make
    /// way: for as many frames that one drives off the other's path
    /// (module docs; 0: never).
    pub make_way_frames: u32,
    /// A held robot counts as held until it has moved freely this many
    /// frames in a row (1: any free frame ends it; module docs).
    pub release_frames: u32,
    /// A deadlock that lasts turns its bias the other way every this many
    /// frames (clockwise first; 0: always clockwise): a pair held by a
    /// wall can go round only one way (module docs).
    pub deadlock_flip_frames: u32,
    /// The linear gain `beta` of the centres' barrier, 1/s: a pair's
    /// centres may close as fast as `max(gamma g^3, beta g)` (module docs;
    /// 0: the cube alone). Keep it well under the frame rate: the gap
    /// falls by at most `beta / fps` of itself per frame.
    pub centre_gain: f64,
    /// Spread a dense formation's places while the robots reach them, so
    /// that a robot fits between any two, and close them in as the robots
    /// arrive (the controller's `spread` module; fixed assignment only).
    pub spread: bool,
    /// The farthest robot's distance from its spread place below which
    /// the places close in with it, metres.
    pub spread_close_m: f64,
    /// Without a centimetre of progress of the farthest robot for this
    /// long, seconds, the places close in at once.
    pub spread_stall_s: f64,
    /// Reach a place its neighbours would wall in first, its walls
    /// waiting a little outside (the controller's `order` module; fixed
    /// assignment only).
    pub order: bool,
    /// Within this distance of its place, metres, an enclosed place's
    /// robot has arrived: its walls go on to their places.
    pub order_there_m: f64,
    /// While the formation is stalled (its error not falling for the
    /// controller's `stall_s`), the margin and look-ahead fade within
    /// this distance of the robots' places instead of `settle_m`, metres
    /// (the larger of the two counts; the centres' floor stays).
    pub stalled_settle_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.065,
            margin_m: 0.005,
            projection_m: 0.0125,
            barrier_gain: 1000.0,
            boundary_gain: 0.4,
            max_speed_mps: 0.2,
            max_turn_radps: None,
            arena_m: None,
            deadlock_frames: 5,
            deadlock_fraction: 0.2,
            deadlock_bias_rad: 0.5,
            priority_gain: 100.0,
            give_way_m: 0.03,
            clearance_m: 0.01,
            settle_m: 0.1,
            make_way_frames: 20,
            release_frames: 3,
            deadlock_flip_frames: 50,
            centre_gain: 1.0,
            spread: true,
            spread_close_m: 0.5,
            spread_stall_s: 30.0,
            order: true,
            order_there_m: 0.1,
            stalled_settle_m: 0.2,
        }
    }
}

impl SafetyConfig {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), SafetyError> {
        for (field, value) in [
            ("robot_radius_m", self.robot_radius_m),
            ("projection_m", self.projection_m),
            ("barrier_gain", self.barrier_gain),
            ("boundary_gain", self.boundary_gain),
            ("max_speed_mps", self.max_speed_mps),
            ("deadlock_fraction", self.deadlock_fraction),
        ] {
            if !(value > 0.0) || !value.is_finite() {
                return Err(SafetyError::NotPositive { field, value });
            }
        }
        for (field, value) in [
            ("priority_gain", self.priority_gain),
            ("give_way_m", self.give_way_m),
            ("clearance_m", self.clearance_m),
            ("settle_m", self.settle_m),
            ("centre_gain", self.centre_gain),
            ("spread_close_m", self.spread_close_m),
            ("spread_stall_s", self.spread_stall_s),
            ("order_there_m", self.order_there_m),
            ("stalled_settle_m", self.stalled_settle_m),
        ] {
            if !(value >= 0.0) || !value.is_finite() {
                return Err(SafetyError::Negative { field, value });
            }
        }
        if self.release_frames == 0 {
            return Err(SafetyError::NotPositive {
                field: "release_frames",
                value: 0.0,
            });
        }
        if !(self.margin_m >= 0.0) || !self.margin_m.is_finite() {
            return Err(SafetyError::Negative {
                field: "margin_m",
                value: self.margin_m,
            });
        }
        if !self.deadlock_bias_rad.is_finite() {
            return Err(SafetyError::NotFinite {
                field: "deadlock_bias_rad",
                value: self.deadlock_bias_rad,
            });
        }
        if let Some(value) = self.max_turn_radps {
            if !(value > 0.0) || !value.is_finite() {
                return Err(SafetyError::NotPositive {
                    field: "max_turn_radps",
                    value,
                });
            }
        }
        if let Some(a) = self.arena_m {
            if !(a[0] < a[1] && a[2] < a[3]) || a.iter().any(|v| !v.is_finite()) {
                return Err(SafetyError::Arena(a));
            }
        }
        Ok(())
    }

    /// The deadlock bias's sense for a robot held `held` frames: 1
    /// (clockwise) for the first `deadlock_flip_frames` frames of the
    /// deadlock, then -1 for as many, and so on.
    pub fn deadlock_bias_sign(&self, held: u32) -> f64 {
        let f = self.deadlock_flip_frames;
        match f > 0 && (held.saturating_sub(self.deadlock_frames) / f) % 2 == 1 {
            true => -1.0,
            false => 1.0,
        }
    }

    /// `(v, omega)` scaled by one factor into the bounds (curvature kept),
    /// as an agent does.
    pub fn saturate(&self, v: f64, w: f64) -> (f64, f64) {
        let mut k: f64 = 1.0;
        if v.abs() > self.max_speed_mps {
            k = k.min(self.max_speed_mps / v.abs());
        }
        if let Some(m) = self.max_turn_radps {
            if w.abs() > m {
                k = k.min(m / w.abs());
            }
        }
        (v * k, w * k)
    }

    /// The distance kept between two robots' centres (the guarantee).
    pub fn centre_distance(&self) -> f64 {
        2.0 * self.robot_radius_m + self.margin_m
    }

    /// The distance kept between two robots' points (the steering).
    pub fn point_distance(&self) -> f64 {
        self.centre_distance() + self.projection_m
    }

    /// How far from a robot another can stand and still matter to its
    /// filter within `horizon_s` (a vector's validity), metres: the
    /// distance beyond which no pair row can bind, for two robots at full
    /// speed and turn, plus what both can close in `horizon_s`. A control
    /// unit tells each robot of the others within it
    /// (`controller_node::unit::ControlUnit::with_safety`).
    pub fn neighbour_reach_m(&self, horizon_s: f64) -> f64 {
        let turn = self.max_turn_radps.unwrap_or(FREE_TURN_RADPS);
        let speed = self.max_speed_mps + self.projection_m * turn;
        binding_reach(self.barrier_gain, self.point_distance(), 2.0 * speed)
            + 2.0 * self.max_speed_mps * horizon_s.max(0.0)
    }

    /// The least distance two places of a feasible formation keep.
    pub fn place_distance(&self) -> f64 {
        2.0 * self.robot_radius_m + self.clearance_m
    }

    /// The least distance the filter ever keeps between two centres.
    pub fn floor_distance(&self) -> f64 {
        2.0 * self.robot_radius_m + self.clearance_m / 2.0
    }

    /// The centres' and the points' distances kept between robots `a` and
    /// `b` (module docs): the centres' `2 radius + margin`, but no more
    /// than their places' distance less half the clearance (and no less
    /// than [`Self::floor_distance`]); within `settle_m` of their places
    /// both fade, the centres' to the floor, the points' to nothing.
    pub fn pair_distances(&self, a: &Body, b: &Body) -> (f64, f64) {
        let floor = self.floor_distance();
        let mut dc = self.centre_distance();
        if let (Some(ga), Some(gb)) = (a.goal, b.goal) {
            let (dx, dy) = (ga[0] - gb[0], ga[1] - gb[1]);
            let bound = dc + self.clearance_m / 2.0;
            let far = dx * dx + dy * dy;
            if far.is_finite() && far >= bound * bound {
                // The places are farther apart than the distance kept:
                // their distance would not lower it (no square root).
                dc = dc.max(floor);
            } else {
                let s = dx.hypot(dy);
                if s.is_finite() {
                    dc = dc.min(s - self.clearance_m / 2.0).max(floor);
                }
            }
        }
        let to_go = |b: &Body| {
            if b.to_go_m.is_finite() && b.goal.is_some() {
                b.to_go_m.max(0.0)
            } else {
                f64::INFINITY
            }
        };
        let f = if self.settle_m > 0.0 {
            (to_go(a).max(to_go(b)) / self.settle_m).min(1.0)
        } else {
            1.0
        };
        let dc = floor.min(dc) + (dc - floor).max(0.0) * f;
        (dc, f * (dc + self.projection_m))
    }
}

/// Two places of a formation too close for the robots (the run is refused).
#[derive(Debug, Clone, PartialEq, Error)]
#[error(
    "robots {a} and {b}: their places in the formation are {distance_m:.3} m apart, \
     but two robots need {needed_m:.3} m (2 x robot_radius_m {radius_m} + clearance_m {clearance_m}); \
     make the formation at least {scale:.2}x larger, or lower the robots' radius or the clearance"
)]
pub struct Infeasible {
    /// The first robot's id.
    pub a: String,
    /// The second robot's id.
    pub b: String,
    /// Their places' distance, metres.
    pub distance_m: f64,
    /// What two robots need, metres.
    pub needed_m: f64,
    /// The robots' radius, metres.
    pub radius_m: f64,
    /// The clearance, metres.
    pub clearance_m: f64,
    /// How much larger the formation must be.
    pub scale: f64,
}

/// Checks that a formation's places (`(name, [x, y])`, metres) keep every
/// two robots [`SafetyConfig::place_distance`] apart; the error names the
/// closest pair.
pub fn check_formation<N: std::fmt::Display>(
    config: &SafetyConfig,
    places: &[(N, [f64; 2])],
) -> Result<(), Infeasible> {
    let needed = config.place_distance();
    let mut worst: Option<(usize, usize, f64)> = None;
    for (i, (_, a)) in places.iter().enumerate() {
        for (j, (_, b)) in places.iter().enumerate().skip(i + 1) {
            let d = (a[0] - b[0]).hypot(a[1] - b[1]);
            if !(d >= needed) && worst.is_none_or(|w| d < w.2) {
                worst = Some((i, j, d));
            }
        }
    }
    match worst {
        None => Ok(()),
        Some((i, j, d)) => Err(Infeasible {
            a: places[i].0.to_string(),
            b: places[j].0.to_string(),
            distance_m: d,
            needed_m: needed,
            radius_m: config.robot_radius_m,
            clearance_m: config.clearance_m,
            scale: if d > 0.0 { needed / d } else { f64::INFINITY },
        }),
    }
}

/// One robot as the filter sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Its centre on the floor, metres.
    pub x: f64,
    /// Its centre on the floor, metres.
    pub y: f64,
    /// Its heading (from `+y`, counter-clockwise), if known.
    pub heading: Option<f64>,
    /// The law's linear speed, m/s.
    pub linear: f64,
    /// The law's angular speed, rad/s.
    pub angular: f64,
    /// It is driven (false: an obstacle the filter cannot command).
    pub moving: bool,
    /// An obstacle's own velocity, m/s (a leader robot driven by a
    /// person, `controller_node::leader`): the rows with it count its motion.
    /// Zero for one that stands; ignored for a driven robot.
    pub drift: [f64; 2],
    /// Its distance to its desired point, metres (not finite: 0).
    pub to_go_m: f64,
    /// Its desired point on the floor, metres, if it has one now.
    pub goal: Option<[f64; 2]>,
}

/// What the filter made of one robot's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// The linear speed to send.
    pub linear: f64,
    /// The angular speed to send.
    pub angular: f64,
    /// It is held back in a deadlock (being broken).
    pub deadlock: bool,
    /// It is held back (its speed under `deadlock_fraction` of the asked
    /// one), by this robot (an index into the bodies): the one whose
    /// barrier is nearest to binding.
    pub held_by: Option<usize>,
}

/// How the filter solves its QP (the default, [`QpMethod::Dual`] warm, is
/// the fastest; the others are kept to measure it against:
/// `benches/controller_step.rs`). Every method solves the same QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpMethod {
    /// One interior-point problem over every moving robot (the first
    /// version).
    Whole,
    /// One interior-point problem per coupled group that needs one.
    Groups,
    /// Per coupled group, the dual's coordinate ascent (Hildreth's
    /// method), the interior point only when it does not converge;
    /// `warm`: started from the last frame's multipliers.
    Dual {
        /// Start from the last frame's multipliers.
        warm: bool,
    },
}

impl Default for QpMethod {
    fn default() -> Self {
        Self::Dual { warm: true }
    }
}

/// How the last frame's QP was solved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveStats {
    /// Groups of moving robots (robots joined by a pair row).
    pub groups: usize,
    /// Of them, the ones whose asked velocities broke a row (solved).
    pub solved: usize,
    /// Moving robots in the largest solved group.
    pub largest: usize,
    /// Sweeps of the dual's coordinate ascent, over every solved group.
    pub sweeps: usize,
    /// Linear solves of the active-set method (for groups the
    /// coordinate ascent did not finish within its sweeps).
    pub active_set_solves: usize,
    /// Groups left to the interior point.
    pub fallbacks: usize,
    /// Rows with a positive multiplier (binding) at the solution (the
    /// coordinate ascent's).
    pub binding: usize,
}

/// The filter, with each robot's deadlock count and the last frame's
/// multipliers (the warm start).
#[derive(Debug, Clone)]
pub struct SafetyFilter {
    config: SafetyConfig,
    method: QpMethod,
    held: Vec<u32>,
    // Frames each robot has moved freely in a row.
    free: Vec<u32>,
    /// Each robot making way for another: the way it drives off the
    /// other's path, and for how many more frames.
    way: Vec<Option<Way>>,
    warm: HashMap<RowKey, f64>,
    stats: SolveStats,
    solves: u64,
    failures: u64,
    /// The last pair cutoff worked out, by the fastest reach it was for
    /// (the reach is the same frame after frame; the bisection is not
    /// redone).
    cutoff: Option<(f64, f64)>,
}

/// A robot making way for another ([`SafetyFilter`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Way {
    /// The way it drives, a unit vector off the other's path.
    dir: [f64; 2],
    /// Frames left.
    left: u32,
}

fn dir(phi: f64) -> [f64; 2] {
    [-phi.sin(), phi.cos()]
}

fn normal(phi: f64) -> [f64; 2] {
    [-phi.cos(), -phi.sin()]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// A row's identity from frame to frame (its kind, then its robots'
/// indices), for the warm start.
type RowKey = (u8, u32, u32);

/// Row kinds in a [`RowKey`].
const POINTS: u8 = 0;
const CENTRES: u8 = 1;
const SIDE: u8 = 2; // + the side, 0..4
const BOUND: u8 = 6; // + the bound, 0..4
const CENTRE_SIDE: u8 = 10; // + the side, 0..4

/// One inequality row: `sum coeffs . u <= b`, over variables `k`.
#[derive(Debug, Clone, Copy)]
struct Row {
    terms: [(usize, [f64; 2]); 2],
    n: usize,
    b: f64,
    key: RowKey,
}

impl Row {
    fn terms(&self) -> &[(usize, [f64; 2])] {
        &self.terms[..self.n]
    }

    /// How far `u` (indexed by variable) breaks it (negative: met).
    fn excess(&self, u: &[[f64; 2]]) -> f64 {
        self.terms()
            .iter()
            .map(|(k, a)| dot(*a, u[*k]))
            .sum::<f64>()
            - self.b
    }
}

/// The row `-2 a_i . u_i - 2 a_j . u_j <= b` of a pair, with the terms of
/// the robots that have variables.
fn pair_row(var: &[usize], (i, j): (usize, usize), a: [[f64; 2]; 2], b: f64, kind: u8) -> Row {
    let mut row = Row {
        terms: [(0, [0.0; 2]); 2],
        n: 0,
        b,
        key: (kind, i as u32, j as u32),
    };
    for (k, a) in [(i, a[0]), (j, a[1])] {
        if var[k] != usize::MAX {
            row.terms[row.n] = (var[k], [-2.0 * a[0], -2.0 * a[1]]);
            row.n += 1;
        }
    }
    row
}

/// A pair row's bound with an obstacle's drift moved to its side: the row
/// is `sum -2 a_k . u_k <= b` over both, so an obstacle `k` moving at
/// `asked[k]` adds `2 a_k . asked[k]`. Never below zero: standing still
/// keeps every row met (the filter slows a robot to keep clear of a
/// leader closing in on it, but cannot make it flee one driven at it).
fn drifted(
    var: &[usize],
    asked: &[[f64; 2]],
    (i, j): (usize, usize),
    a: [[f64; 2]; 2],
    b: f64,
) -> f64 {
    let mut out = b;
    for (k, a) in [(i, a[0]), (j, a[1])] {
        if var[k] == usize::MAX {
            out += 2.0 * dot(a, asked[k]);
        }
    }
    if out == b {
        b
    } else {
        out.max(0.0)
    }
}

/// A row of one variable.
fn own_row(k: usize, a: [f64; 2], b: f64, key: RowKey) -> Row {
    Row {
        terms: [(k, a), (0, [0.0; 2])],
        n: 1,
        b,
        key,
    }
}

/// One frame's robots as the QP sees them.
struct Frame {
    /// Each robot's point ahead of its centre.
    p: Vec<[f64; 2]>,
    /// Each robot's centre.
    centres: Vec<[f64; 2]>,
    /// Each robot's heading direction and its normal ([`dir`] and
    /// [`normal`] of its heading, 0 when unknown), worked out once a
    /// frame.
    axes: Vec<([f64; 2], [f64; 2])>,
    /// The point velocity asked of each robot (0 when it does not move).
    asked: Vec<[f64; 2]>,
    /// The law's command scaled into the bounds.
    law: Vec<(f64, f64)>,
    /// Each robot's variable (`usize::MAX`: it does not move).
    var: Vec<usize>,
    /// Each variable's robot.
    robot: Vec<usize>,
}

impl SafetyFilter {
    /// A filter with `config`.
    pub fn new(config: SafetyConfig) -> Result<Self, SafetyError> {
        config.validate()?;
        Ok(Self {
            config,
            method: QpMethod::default(),
            held: Vec::new(),
            free: Vec::new(),
            way: Vec::new(),
            warm: HashMap::new(),
            stats: SolveStats::default(),
            solves: 0,
            failures: 0,
            cutoff: None,
        })
    }

    /// The same filter solving its QP by `method`.
    pub fn with_method(mut self, method: QpMethod) -> Self {
        self.method = method;
        self
    }

    /// Its settings.
    pub fn config(&self) -> &SafetyConfig {
        &self.config
    }

    /// From the next frame on, the margin and look-ahead fade within
    /// `settle_m` of the robots' places ([`SafetyConfig::settle_m`]; a
    /// negative or non-finite value is ignored).
    pub fn set_settle_m(&mut self, settle_m: f64) {
        if settle_m >= 0.0 && settle_m.is_finite() {
            self.config.settle_m = settle_m;
        }
    }

    /// QPs solved so far (one per coupled group that needed one), and how
    /// many failed (the group's robots stopped).
    pub fn solves(&self) -> (u64, u64) {
        (self.solves, self.failures)
    }

    /// How the last frame was solved.
    pub fn last_stats(&self) -> SolveStats {
        self.stats
    }

    /// Filters the commands of `bodies` (the same robots in the same order
    /// from frame to frame keep their deadlock counts and warm start).
    pub fn apply(&mut self, bodies: &[Body]) -> Vec<Filtered> {
        let n = bodies.len();
        if self.held.len() != n || self.free.len() != n {
            self.held = vec![0; n];
            self.free = vec![0; n];
            self.way = vec![None; n];
            self.warm.clear();
        }
        let mut frame = self.frame(bodies);
        let gave_way = give_way(&self.config, bodies, &frame.p, &frame.var, &mut frame.asked);
        let rows = self.rows(bodies, &frame);
        let weights = self.weights(bodies);
        let (u, met) = self.solve_frame(&frame, &rows, &weights);
        self.outputs(bodies, &frame, &u, &met, &gave_way)
    }

    /// Points, headings and asked velocities; variables only for moving
    /// robots.
    fn frame(&self, bodies: &[Body]) -> Frame {
        let c = self.config;
        let d = c.projection_m;
        let n = bodies.len();
        let mut f = Frame {
            p: Vec::with_capacity(n),
            centres: bodies.iter().map(|b| [b.x, b.y]).collect(),
            axes: bodies
                .iter()
                .map(|b| {
                    let phi = b.heading.unwrap_or(0.0);
                    (dir(phi), normal(phi))
                })
                .collect(),
            asked: Vec::with_capacity(n),
            law: Vec::with_capacity(n),
            var: vec![usize::MAX; n],
            robot: Vec::new(),
        };
        for (i, b) in bodies.iter().enumerate() {
            let (e, nn) = match b.heading {
                Some(_) => f.axes[i],
                None => ([0.0, 0.0], [0.0, 0.0]),
            };
            f.p.push([b.x + d * e[0], b.y + d * e[1]]);
            let moving = b.moving && b.heading.is_some();
            // What the robot will really do: the law's command scaled
            // into the speed bounds as an agent scales it (one factor,
            // curvature kept).
            let (v, w) = c.saturate(b.linear, b.angular);
            f.law.push((v, w));
            // An obstacle moves at its own drift (zero when it stands).
            let mut u = if moving {
                [v * e[0] + d * w * nn[0], v * e[1] + d * w * nn[1]]
            } else if b.drift.iter().all(|x| x.is_finite()) {
                b.drift
            } else {
                [0.0, 0.0]
            };
            if moving && self.held[i] >= c.deadlock_frames {
                let (s, co) = (-c.deadlock_bias_sign(self.held[i]) * c.deadlock_bias_rad).sin_cos();
                u = [co * u[0] - s * u[1], s * u[0] + co * u[1]];
            }
            if let (true, Some(Way { dir: way, .. })) = (moving, self.way[i]) {
                // Making way: off the held robot's path at full speed, or
                // as fast as its turn bound lets it turn toward that way.
                let turn = c.max_turn_radps.unwrap_or(FREE_TURN_RADPS) * d;
                let speed = c.max_speed_mps.min(turn / dot(nn, way).abs().max(1e-12));
                u = [way[0] * speed, way[1] * speed];
            }
            f.asked.push(u);
            if moving {
                f.var[i] = f.robot.len();
                f.robot.push(i);
            }
        }
        f
    }

    /// Each robot's weight, `1 + k rho_i / max_j rho_j`.
    fn weights(&self, bodies: &[Body]) -> Vec<f64> {
        let to_go = |b: &Body| {
            if b.to_go_m.is_finite() {
                b.to_go_m.max(0.0)
            } else {
                0.0
            }
        };
        let farthest = bodies.iter().map(to_go).fold(0.0, f64::max);
        bodies
            .iter()
            .map(|b| {
                if farthest > 0.0 {
                    1.0 + self.config.priority_gain * to_go(b) / farthest
                } else {
                    1.0
                }
            })
            .collect()
    }

    /// The filtered point velocity of every variable, and whether its
    /// group met every row as asked (then the law's command passes as it
    /// was).
    ///
    /// Robots joined by a pair row (directly or through others) are a
    /// group; no row joins two groups, and the cost is a sum over robots,
    /// so each group is a QP of its own, solved only when the asked
    /// velocities break one of its rows. Pair rows are in the QP only
    /// where they can bind ([`Self::pair_rows`]), so robots apart are in
    /// groups apart however many there are on the floor.
    fn solve_frame(
        &mut self,
        f: &Frame,
        rows: &[Row],
        weights: &[f64],
    ) -> (Vec<[f64; 2]>, Vec<bool>) {
        let m = f.robot.len();
        let mut u: Vec<[f64; 2]> = f.robot.iter().map(|&i| f.asked[i]).collect();
        let mut met = vec![true; m];
        let mut sets = Sets::new(m);
        for row in rows.iter().filter(|r| r.n == 2) {
            sets.join(row.terms[0].0, row.terms[1].0);
        }
        if self.method == QpMethod::Whole {
            (1..m).for_each(|k| sets.join(0, k));
        }
        // Each group's variables and rows, by its root.
        let roots: Vec<usize> = (0..m).map(|k| sets.root(k)).collect();
        if !rows.iter().any(|r| r.excess(&u) > 0.0) {
            // The asked velocities meet every row (most frames): no QP.
            self.warm = HashMap::new();
            self.stats = SolveStats {
                groups: (0..m).filter(|&k| roots[k] == k).count(),
                ..SolveStats::default()
            };
            return (u, met);
        }
        let mut members = vec![Vec::new(); m];
        let mut local = vec![usize::MAX; m];
        for k in 0..m {
            local[k] = members[roots[k]].len();
            members[roots[k]].push(k);
        }
        let mut own = vec![Vec::new(); m];
        let mut broken = vec![false; m];
        for row in rows {
            let r = roots[row.terms[0].0];
            broken[r] |= row.excess(&u) > 0.0;
            // In the group's own numbering of its variables.
            let mut row = *row;
            row.terms[..row.n].iter_mut().for_each(|t| t.0 = local[t.0]);
            own[r].push(row);
        }
        let mut stats = SolveStats {
            groups: members.iter().filter(|g| !g.is_empty()).count(),
            ..SolveStats::default()
        };
        let mut warm = HashMap::new();
        for root in (0..m).filter(|&r| broken[r]) {
            let vars = &members[root];
            let asked: Vec<[f64; 2]> = vars.iter().map(|&k| u[k]).collect();
            let w: Vec<f64> = vars.iter().map(|&k| weights[f.robot[k]]).collect();
            self.solves += 1;
            stats.solved += 1;
            stats.largest = stats.largest.max(vars.len());
            let solution = self.solve_group(&asked, &w, &own[root], &mut stats, &mut warm);
            if solution.is_none() {
                self.failures += 1;
            }
            for (l, &k) in vars.iter().enumerate() {
                met[k] = false;
                u[k] = solution.as_ref().map_or([0.0, 0.0], |x| x[l]);
            }
        }
        self.warm = warm;
        self.stats = stats;
        (u, met)
    }

    /// One group's QP by the filter's method; None when it fails (every
    /// robot of the group stops). The multipliers found go to `warm`.
    fn solve_group(
        &self,
        asked: &[[f64; 2]],
        w: &[f64],
        rows: &[Row],
        stats: &mut SolveStats,
        warm: &mut HashMap<RowKey, f64>,
    ) -> Option<Vec<[f64; 2]>> {
        let start = match self.method {
            QpMethod::Whole | QpMethod::Groups => return interior_point(asked, w, rows),
            QpMethod::Dual { warm: false } => None,
            QpMethod::Dual { warm: true } => Some(&self.warm),
        };
        let lambda0: Vec<f64> = rows
            .iter()
            .map(|r| start.and_then(|s| s.get(&r.key)).copied().unwrap_or(0.0))
            .collect();
        // The coordinate ascent, and where it has not converged within
        // its sweeps, the exact active-set solve from the multipliers it
        // reached; the interior point when neither converges.
        let sweeps = if rows.len() <= DENSE_KKT_ROWS {
            SMALL_GROUP_SWEEPS
        } else {
            MAX_SWEEPS
        };
        let solved = match dual_ascent(asked, w, rows, (lambda0, sweeps)) {
            Ok((solution, sweeps)) => {
                stats.sweeps += sweeps;
                Some(solution)
            }
            Err((lambda, sweeps)) => {
                stats.sweeps += sweeps;
                let (solved, solves) = active_set(asked, w, rows, &lambda);
                stats.active_set_solves += solves;
                solved
            }
        };
        match solved {
            Some((u, lambda)) => {
                for (r, l) in rows.iter().zip(lambda) {
                    if l > 0.0 {
                        stats.binding += 1;
                        warm.insert(r.key, l);
                    }
                }
                Some(u)
            }
            None => {
                stats.fallbacks += 1;
                interior_point(asked, w, rows)
            }
        }
    }

    /// Back to `(v, omega)`, with the deadlock counts and blockers.
    fn outputs(
        &mut self,
        bodies: &[Body],
        f: &Frame,
        u: &[[f64; 2]],
        met: &[bool],
        gave_way: &[bool],
    ) -> Vec<Filtered> {
        let c = self.config;
        let d = c.projection_m;
        let mut out = Vec::with_capacity(bodies.len());
        for (i, b) in bodies.iter().enumerate() {
            let k = f.var[i];
            if k == usize::MAX {
                out.push(Filtered {
                    linear: b.linear,
                    angular: b.angular,
                    deadlock: false,
                    held_by: None,
                });
                self.held[i] = 0;
                self.free[i] = 0;
                continue;
            }
            let (e, nn) = f.axes[i];
            // The law's own (unbiased) ask, for the deadlock test.
            let (v, w) = f.law[i];
            let ask = [v * e[0] + d * w * nn[0], v * e[1] + d * w * nn[1]];
            let (asked_speed, got_speed) = (dot(ask, ask).sqrt(), dot(u[k], u[k]).sqrt());
            let held_back = asked_speed > 0.05 * c.max_speed_mps
                && got_speed < c.deadlock_fraction * asked_speed;
            if held_back {
                self.held[i] += 1;
                self.free[i] = 0;
            } else {
                self.free[i] += 1;
                if self.free[i] >= c.release_frames {
                    self.held[i] = 0;
                }
            }
            let (linear, angular) = if met[k]
                && self.held[i] < c.deadlock_frames
                && !gave_way[i]
                && self.way[i].is_none()
            {
                (v, w)
            } else if self.held[i] >= c.deadlock_frames
                && self.at_a_side(f.p[i])
                && self.nobody_near(bodies, i)
            {
                // Held at the arena's side (a robot facing into a corner
                // can turn neither way by its point's rows): it turns in
                // place toward where the law would take it, which moves no
                // part of its disc; then the law drives it away.
                let angle = dot(nn, ask).atan2(dot(e, ask));
                let most = self.turn_bound();
                // One radian per second per radian to go.
                (0.0, angle.clamp(-most, most))
            } else {
                (dot(e, u[k]), dot(nn, u[k]) / d)
            };
            out.push(Filtered {
                linear,
                angular,
                deadlock: self.held[i] >= c.deadlock_frames,
                held_by: if held_back {
                    self.blocker(bodies, i)
                } else {
                    None
                },
            });
        }
        self.ask_to_make_way(bodies, f, &out);
        out
    }

    /// Counts down the robots making way, and asks a settled robot that
    /// has held another back for [`SafetyConfig::make_way_frames`] (and
    /// every as many frames after) to make way: to drive off the held
    /// robot's path to its place, to the side of that path it stands on.
    fn ask_to_make_way(&mut self, bodies: &[Body], f: &Frame, out: &[Filtered]) {
        for way in &mut self.way {
            *way = way.and_then(|w| {
                (w.left > 1).then_some(Way {
                    left: w.left - 1,
                    ..w
                })
            });
        }
        let c = self.config;
        let m = c.make_way_frames;
        if m == 0 {
            return;
        }
        for (i, a) in bodies.iter().enumerate() {
            let held = self.held[i];
            let Some(j) = out[i]
                .held_by
                .filter(|_| held >= m && held.is_multiple_of(m))
            else {
                continue;
            };
            let b = &bodies[j];
            let settled = b.goal.is_some() && b.to_go_m < c.settle_m && b.to_go_m < a.to_go_m;
            if f.var[j] == usize::MAX || self.way[j].is_some() || !settled {
                continue;
            }
            // The held robot's way: to its place, else as the law asks.
            let g = a.goal.map_or(f.asked[i], |g| [g[0] - a.x, g[1] - a.y]);
            let len = dot(g, g).sqrt();
            if !(len > 1e-9) {
                continue;
            }
            let g = [g[0] / len, g[1] / len];
            let r = [b.x - a.x, b.y - a.y];
            let along = dot(r, g);
            let side = [r[0] - along * g[0], r[1] - along * g[1]];
            let off = dot(side, side).sqrt();
            // On the path itself: to its left.
            let way = if off > 1e-3 {
                [side[0] / off, side[1] / off]
            } else {
                [-g[1], g[0]]
            };
            self.way[j] = Some(Way { dir: way, left: m });
        }
    }

    /// A point within a centimetre of where the arena's rows hold it.
    fn at_a_side(&self, [x, y]: [f64; 2]) -> bool {
        let Some([x0, x1, y0, y1]) = self.config.arena_m else {
            return false;
        };
        let r = self.config.robot_radius_m;
        [x1 - r - x, x - x0 - r, y1 - r - y, y - y0 - r]
            .iter()
            .any(|&gap| gap < 0.01)
    }

    /// No other robot within one and a half of its pair's barrier
    /// distance of robot `i`: what holds it is the arena alone.
    fn nobody_near(&self, bodies: &[Body], i: usize) -> bool {
        let a = &bodies[i];
        bodies.iter().enumerate().all(|(j, b)| {
            j == i || {
                let (dc, _) = self.config.pair_distances(a, b);
                (a.x - b.x).hypot(a.y - b.y) > 1.5 * dc
            }
        })
    }

    /// The fastest turn in place the filter gives: the configured bound,
    /// else 1 rad/s.
    fn turn_bound(&self) -> f64 {
        self.config.max_turn_radps.unwrap_or(1.0)
    }

    /// The robot nearest to robot `i` in its barrier's terms: least
    /// centres' distance over the distance their barrier keeps.
    fn blocker(&self, bodies: &[Body], i: usize) -> Option<usize> {
        let a = &bodies[i];
        (0..bodies.len())
            .filter(|&j| j != i)
            .map(|j| {
                let b = &bodies[j];
                let (dc, _) = self.config.pair_distances(a, b);
                (j, (a.x - b.x).hypot(a.y - b.y) / dc)
            })
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .map(|(j, _)| j)
    }

    /// Each moving robot's turn bound: the configured one (else
    /// [`FREE_TURN_RADPS`]) or, if more, what the law asks (the law's
    /// ask always meets its own rows).
    fn turn_bounds(&self, f: &Frame) -> Vec<f64> {
        let c = self.config;
        f.var
            .iter()
            .zip(&f.asked)
            .zip(&f.axes)
            .map(|((&k, u), (_, nn))| {
                if k == usize::MAX {
                    0.0
                } else {
                    let asked_turn = dot(*nn, *u).abs() / c.projection_m;
                    c.max_turn_radps.unwrap_or(FREE_TURN_RADPS).max(asked_turn)
                }
            })
            .collect()
    }

    /// Every row of the frame: the pairs' (only those that can bind), the
    /// arena's and the speed bounds.
    fn rows(&mut self, bodies: &[Body], f: &Frame) -> Vec<Row> {
        let c = self.config;
        // |v| = |e . u| <= v_max and |omega| = |n . u| / d <= w_i, so
        // |u| <= sqrt(v_max^2 + (d w_i)^2) bounds what a pair row can see.
        let turn = self.turn_bounds(f);
        let reach: Vec<f64> = turn
            .iter()
            .zip(&f.var)
            .zip(&f.asked)
            .map(|((w, &k), u)| {
                if k == usize::MAX {
                    // An obstacle: its drift.
                    u[0].hypot(u[1])
                } else {
                    c.max_speed_mps.hypot(c.projection_m * w)
                }
            })
            .collect();
        // Each moving robot's bounds (4) and sides (up to 4), and room
        // for its pairs' rows.
        let mut rows = Vec::with_capacity(12 * f.robot.len());
        self.pair_rows(bodies, f, &reach, &mut rows);
        for (i, &k) in f.var.iter().enumerate() {
            if k != usize::MAX {
                self.own_rows(f, i, turn[i], &mut rows);
            }
        }
        rows
    }

    /// The pairs' rows that can bind under the speed rows (or not faded
    /// out). Only pairs whose centres are within the reach where a row can
    /// bind at all ([`binding_reach`]) are looked at, found by sweeping
    /// the robots in order of `x`.
    fn pair_rows(&mut self, bodies: &[Body], f: &Frame, reach: &[f64], rows: &mut Vec<Row>) {
        let c = self.config;
        let gamma = c.barrier_gain;
        let fastest = reach.iter().copied().fold(0.0, f64::max);
        let cutoff = match self.cutoff {
            Some((reach, cutoff)) if reach == fastest => cutoff,
            _ => {
                let widest = c.centre_distance().max(c.floor_distance()) + c.projection_m;
                let cutoff = binding_reach(gamma, widest, 2.0 * fastest) + 2.0 * c.projection_m;
                self.cutoff = Some((fastest, cutoff));
                cutoff
            }
        };
        let mut order: Vec<usize> = (0..bodies.len()).collect();
        order.sort_by(|&a, &b| f.centres[a][0].total_cmp(&f.centres[b][0]).then(a.cmp(&b)));
        for (o, &a) in order.iter().enumerate() {
            for &b in &order[o + 1..] {
                if !(f.centres[b][0] - f.centres[a][0] <= cutoff) {
                    break;
                }
                let (i, j) = (a.min(b), a.max(b));
                let (vi, vj) = (f.var[i], f.var[j]);
                if vi == usize::MAX && vj == usize::MAX {
                    continue;
                }
                if !((f.centres[i][1] - f.centres[j][1]).abs() <= cutoff) {
                    continue;
                }
                let (dc_min, dp_min) = c.pair_distances(&bodies[i], &bodies[j]);
                let (p, centres) = (&f.p, &f.centres);
                let dp = [p[i][0] - p[j][0], p[i][1] - p[j][1]];
                let dist2 = dot(dp, dp);
                let h = dist2 - dp_min * dp_min;
                let b = gamma * h * h * h;
                if dp_min > 0.0 && 2.0 * dist2.sqrt() * (reach[i] + reach[j]) >= b {
                    let a = [dp, [-dp[0], -dp[1]]];
                    let b = drifted(&f.var, &f.asked, (i, j), a, b);
                    rows.push(pair_row(&f.var, (i, j), a, b, POINTS));
                }
                // The centres, moving as v e = e (e . u) (a moving robot
                // has a heading).
                let dc = [centres[i][0] - centres[j][0], centres[i][1] - centres[j][1]];
                let dist2 = dot(dc, dc);
                let g = dist2 - dc_min * dc_min;
                let b = (gamma * g * g * g).max(c.centre_gain * g);
                if 4.0 * dist2.sqrt() * c.max_speed_mps >= b {
                    let along = |k: usize, sign: f64| {
                        let e = f.axes[k].0;
                        let s = sign * dot(dc, e);
                        [s * e[0], s * e[1]]
                    };
                    let a = [along(i, 1.0), along(j, -1.0)];
                    // An obstacle's centre drifts as its point does.
                    let d = [[dc[0], dc[1]], [-dc[0], -dc[1]]];
                    let drift = drifted(&f.var, &f.asked, (i, j), d, b) - b;
                    rows.push(pair_row(&f.var, (i, j), a, b + drift, CENTRES));
                }
            }
        }
    }

    /// Robot `i`'s own rows: the arena's sides and its speed bounds.
    fn own_rows(&self, f: &Frame, i: usize, turn: f64, rows: &mut Vec<Row>) {
        let c = self.config;
        let k = f.var[i];
        let key = |kind: u8| (kind, i as u32, i as u32);
        if let Some([x0, x1, y0, y1]) = c.arena_m {
            let kb = c.boundary_gain * c.barrier_gain;
            let r = c.robot_radius_m;
            // Each side's outward normal and how far `[x, y]` is from
            // where a disc centred there would touch it.
            let sides = |[x, y]: [f64; 2]| {
                [
                    ([1.0, 0.0], x1 - r - x),
                    ([-1.0, 0.0], x - x0 - r),
                    ([0.0, 1.0], y1 - r - y),
                    ([0.0, -1.0], y - y0 - r),
                ]
            };
            // The robot's disc stays inside: its point (ahead of the
            // centre) keeps a radius from every side; a robot already past
            // a side is not pushed back by it.
            for (side, (a, dist)) in sides(f.p[i]).into_iter().enumerate() {
                if dist >= 0.0 {
                    let b = kb * dist * dist * dist;
                    rows.push(own_row(k, a, b, key(SIDE + side as u8)));
                }
            }
            // And its centre, which moves as `e (e . u)`: backing toward a
            // side moves the point away from it but the centre (and the
            // disc's rear) into it. Only where such a row can bind.
            let e = f.axes[i].0;
            for (side, (a, dist)) in sides(f.centres[i]).into_iter().enumerate() {
                let (b, s) = (kb * dist * dist * dist, dot(a, e));
                if dist >= 0.0 && b <= c.max_speed_mps && s.abs() > 1e-9 {
                    let row = [s * e[0], s * e[1]];
                    rows.push(own_row(k, row, b, key(CENTRE_SIDE + side as u8)));
                }
            }
        }
        let (e, nn) = f.axes[i];
        for (bound, (a, b)) in [
            (e, c.max_speed_mps),
            ([-e[0], -e[1]], c.max_speed_mps),
            (nn, c.projection_m * turn),
            ([-nn[0], -nn[1]], c.projection_m * turn),
        ]
        .into_iter()
        .enumerate()
        {
            // A touch of slack: the law's own ask sits on these bounds
            // after scaling.
            let b = b * (1.0 + 1e-9) + 1e-12;
            rows.push(own_row(k, a, b, key(BOUND + bound as u8)));
        }
    }
}

/// The least centres' distance beyond which no pair row can bind: where
/// `gamma (r^2 - widest^2)^3` exceeds `2 r speeds`, `speeds` the most two
/// robots' velocities can add up to along the line between them (the
/// barrier grows faster than the left side beyond it).
fn binding_reach(gamma: f64, widest: f64, speeds: f64) -> f64 {
    let excess = |r: f64| {
        let h = r * r - widest * widest;
        gamma * h * h * h - 2.0 * r * speeds
    };
    let (mut lo, mut hi) = (widest, widest + 1.0);
    while excess(hi) <= 0.0 && hi.is_finite() {
        hi *= 2.0;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// Disjoint sets of variables (union-find).
struct Sets {
    parent: Vec<usize>,
}

impl Sets {
    fn new(m: usize) -> Self {
        Self {
            parent: (0..m).collect(),
        }
    }

    /// The set's representative: its least member.
    fn root(&mut self, mut k: usize) -> usize {
        while self.parent[k] != k {
            self.parent[k] = self.parent[self.parent[k]];
            k = self.parent[k];
        }
        k
    }

    fn join(&mut self, a: usize, b: usize) {
        let (a, b) = (self.root(a), self.root(b));
        self.parent[a.max(b)] = a.min(b);
    }
}

/// A group's solution: each variable's point velocity, each row's
/// multiplier.
type Solution = (Vec<[f64; 2]>, Vec<f64>);

/// The over-relaxation of the coordinate ascent (each multiplier moves
/// this far past the step that makes its row tight: 1.5 took the fewest
/// sweeps in the crowded benchmark, against 1, 1.8 and 1.95).
const OVER_RELAXATION: f64 = 1.5;

/// Sweeps the coordinate ascent may take before the active-set method
/// takes over (from 5, 20, 50 and 200, the fastest on the crowded
/// benchmark at N = 100).
pub const MAX_SWEEPS: usize = 20;

/// The same for a group of at most [`DENSE_KKT_ROWS`] rows, whose exact
/// solve (dense) costs about what a few sweeps do.
pub const SMALL_GROUP_SWEEPS: usize = 4;

/// The QP `min sum_k w_k |u_k - asked_k|^2` subject to `rows` by the
/// dual's coordinate ascent (Hildreth's method): with multipliers
/// `lambda >= 0`, `u = asked - sum_r lambda_r a_r / (2 w)`, and each row
/// in turn takes the multiplier that makes it tight, or 0. Each update is
/// the exact maximum of the dual along that coordinate, so from any start
/// it converges to the QP's one solution; it stops when a sweep moves no
/// velocity by more than 1e-12 m/s and every row is met within 1e-10.
/// Returns the velocities, the multipliers and the sweeps taken, or the
/// sweeps taken when it did not converge within `max_sweeps`.
fn dual_ascent(
    asked: &[[f64; 2]],
    w: &[f64],
    rows: &[Row],
    (mut lambda, max_sweeps): (Vec<f64>, usize),
) -> Result<(Solution, usize), (Vec<f64>, usize)> {
    let inv: Vec<f64> = w.iter().map(|w| 0.5 / w).collect();
    let mut u = asked.to_vec();
    for (r, &l) in rows.iter().zip(&lambda) {
        for (k, a) in r.terms() {
            u[*k][0] -= l * a[0] * inv[*k];
            u[*k][1] -= l * a[1] * inv[*k];
        }
    }
    let denominators: Vec<f64> = rows
        .iter()
        .map(|r| r.terms().iter().map(|(k, a)| dot(*a, *a) * inv[*k]).sum())
        .collect();
    for sweep in 1..=max_sweeps {
        let mut moved: f64 = 0.0;
        for ((r, l), den) in rows.iter().zip(lambda.iter_mut()).zip(&denominators) {
            if !(*den > 0.0) {
                continue;
            }
            let next = (*l + OVER_RELAXATION * r.excess(&u) / den).max(0.0);
            let step = next - *l;
            if step == 0.0 {
                continue;
            }
            *l = next;
            for (k, a) in r.terms() {
                let (dx, dy) = (step * a[0] * inv[*k], step * a[1] * inv[*k]);
                u[*k][0] -= dx;
                u[*k][1] -= dy;
                moved = moved.max(dx.abs()).max(dy.abs());
            }
        }
        if moved <= 1e-12 {
            let met = rows.iter().all(|r| r.excess(&u) <= 1e-10);
            let finite = u.iter().all(|v| v[0].is_finite() && v[1].is_finite());
            return if met && finite {
                Ok(((u, lambda), sweep))
            } else {
                Err((lambda, sweep))
            };
        }
    }
    Err((lambda, max_sweeps))
}

/// A multiplier this large means rows that depend on each other (a
/// robot's binding ones are at most about `w |u| / |a|`, well under 1e4).
const DEPENDENT: f64 = 1e8;

/// Linear solves the active-set method may take.
const MAX_ACTIVE_SET_SOLVES: usize = 25;

/// The same QP exactly by a primal-dual active-set method, from the
/// multipliers `lambda` (their positive rows are the first guess of the
/// binding ones): with the rows of the guess as equalities, the KKT
/// system `[2W A'; A -eps] [u; lambda] = [2W asked; b]` is solved by a
/// sparse LDL' (Clarabel's QDLDL), then the guess becomes its rows whose
/// multiplier stayed positive and every other row the solution breaks,
/// until it no longer changes: then every row is met and every multiplier
/// is non-negative, which is the solution. Returns it and its
/// multipliers (None when the guesses do not settle within
/// [`MAX_ACTIVE_SET_SOLVES`]), and the solves taken.
fn active_set(
    asked: &[[f64; 2]],
    w: &[f64],
    rows: &[Row],
    lambda: &[f64],
) -> (Option<Solution>, usize) {
    let mut active: Vec<bool> = lambda.iter().map(|&l| l > 0.0).collect();
    for solves in 1..=MAX_ACTIVE_SET_SOLVES {
        let guess: Vec<usize> = (0..rows.len()).filter(|&r| active[r]).collect();
        let Some((u, multipliers)) = kkt_solve(asked, w, rows, &guess) else {
            return (None, solves);
        };
        // A guess with rows that depend on each other (more rows on a
        // robot than it has freedoms) has no unique multipliers: the
        // factorisation's regularisation makes them huge. The method
        // cannot go on from there; the interior point takes over.
        if multipliers.iter().any(|l| !(l.abs() < DEPENDENT)) {
            return (None, solves);
        }
        let mut full = vec![0.0; rows.len()];
        let mut next = vec![false; rows.len()];
        for (&r, &l) in guess.iter().zip(&multipliers) {
            full[r] = l;
            next[r] = l > -1e-10;
        }
        for (r, row) in rows.iter().enumerate() {
            if !active[r] && row.excess(&u) > 1e-10 {
                next[r] = true;
            }
        }
        if next == active {
            let met = rows.iter().all(|r| r.excess(&u) <= 1e-9);
            let finite = u.iter().flatten().all(|v| v.is_finite());
            return (
                (met && finite).then(|| (u, full.into_iter().map(|l| l.max(0.0)).collect())),
                solves,
            );
        }
        active = next;
    }
    (None, MAX_ACTIVE_SET_SOLVES)
}

/// Tight rows up to which [`kkt_solve`] eliminates the velocities and
/// solves for the multipliers densely (a few robots' groups: a sparse
/// factorisation's set-up costs more than the whole dense solve there).
const DENSE_KKT_ROWS: usize = 24;

/// The regularisation of the multipliers' diagonal (the KKT system's
/// `-eps` block), which keeps rows that depend on each other solvable:
/// their multipliers then come out huge ([`DEPENDENT`]).
const KKT_EPS: f64 = 1e-12;

/// The equality-constrained QP of [`active_set`]: `rows[guess]` tight.
/// With `H = 2 W` and the tight rows `A u = b`, the KKT system `[H A';
/// A -eps I] [u; y] = [H u^; b]`; small guesses by its Schur complement
/// `(A H^-1 A' + eps I) y = A u^ - b`, `u = u^ - H^-1 A' y` (dense
/// Cholesky), larger ones by a sparse LDL' of the whole system.
fn kkt_solve(asked: &[[f64; 2]], w: &[f64], rows: &[Row], guess: &[usize]) -> Option<Solution> {
    if guess.len() <= DENSE_KKT_ROWS {
        return kkt_dense(asked, w, rows, guess);
    }
    kkt_sparse(asked, w, rows, guess)
}

/// [`kkt_solve`] by the Schur complement, densely.
fn kkt_dense(asked: &[[f64; 2]], w: &[f64], rows: &[Row], guess: &[usize]) -> Option<Solution> {
    let s = guess.len();
    let h_inv = |k: usize| 1.0 / (2.0 * w[k]);
    let mut m = nalgebra::DMatrix::<f64>::zeros(s, s);
    let mut rhs = nalgebra::DVector::<f64>::zeros(s);
    for (a, &ra) in guess.iter().enumerate() {
        let row_a = &rows[ra];
        rhs[a] = row_a.excess(asked);
        for (b, &rb) in guess.iter().enumerate().skip(a) {
            let mut v = if a == b { KKT_EPS } else { 0.0 };
            for (ka, ca) in row_a.terms() {
                for (kb, cb) in rows[rb].terms() {
                    if ka == kb {
                        v += h_inv(*ka) * dot(*ca, *cb);
                    }
                }
            }
            m[(a, b)] = v;
            m[(b, a)] = v;
        }
    }
    let y = m.cholesky()?.solve(&rhs);
    let mut u = asked.to_vec();
    for (t, &r) in guess.iter().enumerate() {
        for (k, c) in rows[r].terms() {
            let h = h_inv(*k) * y[t];
            u[*k][0] -= h * c[0];
            u[*k][1] -= h * c[1];
        }
    }
    Some((u, y.iter().copied().collect()))
}

/// [`kkt_solve`] by a sparse LDL' of the whole KKT system.
fn kkt_sparse(asked: &[[f64; 2]], w: &[f64], rows: &[Row], guess: &[usize]) -> Option<Solution> {
    use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
    let nv = 2 * asked.len();
    let n = nv + guess.len();
    // The upper triangle by columns: the variables' diagonal, then each
    // row's column (its coefficients over the variables, then -eps).
    let mut colptr = Vec::with_capacity(n + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    colptr.push(0);
    for k in 0..nv {
        rowval.push(k);
        nzval.push(2.0 * w[k / 2]);
        colptr.push(rowval.len());
    }
    let mut rhs = Vec::with_capacity(n);
    for (k, u) in asked.iter().enumerate() {
        rhs.push(2.0 * w[k] * u[0]);
        rhs.push(2.0 * w[k] * u[1]);
    }
    for (t, &r) in guess.iter().enumerate() {
        let row = &rows[r];
        let mut entries: Vec<(usize, f64)> = row
            .terms()
            .iter()
            .flat_map(|(k, a)| [(2 * k, a[0]), (2 * k + 1, a[1])])
            .filter(|e| e.1 != 0.0)
            .collect();
        entries.sort_by_key(|e| e.0);
        for (i, v) in entries {
            rowval.push(i);
            nzval.push(v);
        }
        rowval.push(nv + t);
        nzval.push(-KKT_EPS);
        colptr.push(rowval.len());
        rhs.push(row.b);
    }
    let kkt = CscMatrix::new(n, n, colptr, rowval, nzval);
    let signs: Vec<i8> = (0..n).map(|i| if i < nv { 1 } else { -1 }).collect();
    let settings = QDLDLSettingsBuilder::default().Dsigns(signs).build().ok()?;
    let mut ldl = QDLDLFactorisation::new(&kkt, Some(settings)).ok()?;
    ldl.solve(&mut rhs);
    let u = rhs[..nv].chunks(2).map(|c| [c[0], c[1]]).collect();
    Some((u, rhs[nv..].to_vec()))
}
/// The give-way rule (module docs) on the asked point velocities `asked`
/// of robots at points `p` (`var[i]`: `usize::MAX` when robot `i` does not
/// move); tells which robots gave way.
fn give_way(
    c: &SafetyConfig,
    bodies: &[Body],
    p: &[[f64; 2]],
    var: &[usize],
    asked: &mut [[f64; 2]],
) -> Vec<bool> {
    let n = p.len();
    let mut gave = vec![false; n];
    if !(c.give_way_m > 0.0) {
        return gave;
    }
    let to_go = |b: &Body| {
        if b.to_go_m.is_finite() {
            b.to_go_m
        } else {
            0.0
        }
    };
    // The pairs are judged on the asks before the rule (the law's, turned
    // by the deadlock bias where it acts).
    let law = asked.to_vec();
    for (i, j) in closing_candidates(c, p, var) {
        // The first of the pair on ties, so the rule is deterministic.
        let (first, other) = if to_go(&bodies[i]) >= to_go(&bodies[j]) {
            (i, j)
        } else {
            (j, i)
        };
        let r = [p[other][0] - p[first][0], p[other][1] - p[first][1]];
        let dist = dot(r, r).sqrt();
        let (_, dp) = c.pair_distances(&bodies[i], &bodies[j]);
        let reach = if dp > 0.0 { dp + c.give_way_m } else { 0.0 };
        let du = [law[other][0] - law[first][0], law[other][1] - law[first][1]];
        if dist >= reach || dist == 0.0 || dot(r, du) >= 0.0 {
            continue; // apart, or not closing
        }
        let line = [r[0] / dist, r[1] / dist];
        let tangent = [-line[1], line[0]];
        let slide = dot(law[first], tangent);
        let along = dot(asked[other], tangent);
        if slide * along > 0.0 && slide.abs() >= SLIDING * dot(law[first], line).abs() {
            asked[other] = [
                asked[other][0] - along * tangent[0],
                asked[other][1] - along * tangent[1],
            ];
            gave[other] = true;
        }
    }
    gave
}

/// The pairs of moving robots whose points are near enough for the
/// give-way rule (within the widest points' distance a pair can keep plus
/// `give_way_m`: [`SafetyConfig::pair_distances`] never exceeds it),
/// found by sweeping the points in order of `x`, in the order `(i, j)`
/// that the rule judges them (each ruling changes the next).
fn closing_candidates(c: &SafetyConfig, p: &[[f64; 2]], var: &[usize]) -> Vec<(usize, usize)> {
    let limit = c.centre_distance().max(c.floor_distance()) + c.projection_m + c.give_way_m;
    let mut order: Vec<usize> = (0..p.len()).filter(|&k| var[k] != usize::MAX).collect();
    order.sort_by(|&a, &b| p[a][0].total_cmp(&p[b][0]).then(a.cmp(&b)));
    let mut pairs = Vec::new();
    for (o, &a) in order.iter().enumerate() {
        for &b in &order[o + 1..] {
            if !(p[b][0] - p[a][0] < limit) {
                break;
            }
            if (p[a][1] - p[b][1]).abs() < limit {
                pairs.push((a.min(b), a.max(b)));
            }
        }
    }
    pairs.sort_unstable();
    pairs
}

/// The same QP by Clarabel's interior point (rows over variables
/// `0..asked.len()`); None when it does not solve it.
fn interior_point(asked: &[[f64; 2]], w: &[f64], rows: &[Row]) -> Option<Vec<[f64; 2]>> {
    let nv = 2 * asked.len();
    // min sum w |u - u^|^2  =  1/2 u' (2W) u - 2 (W u^)' u + const
    let mut diag = vec![2.0; nv];
    let mut q = vec![0.0; nv];
    for (k, (u, w)) in asked.iter().zip(w).enumerate() {
        diag[2 * k] = 2.0 * w;
        diag[2 * k + 1] = 2.0 * w;
        q[2 * k] = -2.0 * w * u[0];
        q[2 * k + 1] = -2.0 * w * u[1];
    }
    let p = CscMatrix::new(nv, nv, (0..=nv).collect(), (0..nv).collect(), diag);
    // A in compressed columns: gather each variable's entries.
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
    let mut b = Vec::with_capacity(rows.len());
    for (r, row) in rows.iter().enumerate() {
        for (k, a) in row.terms() {
            for (c, v) in a.iter().enumerate() {
                if *v != 0.0 {
                    cols[2 * k + c].push((r, *v));
                }
            }
        }
        b.push(row.b);
    }
    let mut colptr = Vec::with_capacity(nv + 1);
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    colptr.push(0);
    for col in &cols {
        for (r, v) in col {
            rowval.push(*r);
            nzval.push(*v);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows.len(), nv, colptr, rowval, nzval);
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(100)
        .build()
        .ok()?;
    let cones = [NonnegativeConeT(rows.len())];
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            x.iter()
                .all(|v| v.is_finite())
                .then(|| x.chunks(2).map(|c| [c[0], c[1]]).collect())
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The settings the hand computations below were made with: the
    /// defaults, but the margin and look-ahead the filter had by default
    /// until the study of docs/SIMULATION.md lowered them (2 cm each), so
    /// that the numbers stay round.
    fn hand() -> SafetyConfig {
        SafetyConfig {
            margin_m: 0.02,
            projection_m: 0.02,
            ..SafetyConfig::default()
        }
    }

    /// A robot at the arena's corner facing into it, its goal behind it
    /// on the left: the point's rows forbid both turns and the law's
    /// forward drive, so it is held; after `deadlock_frames` frames held
    /// it turns in place toward where the law would take it (left), which
    /// moves no part of its disc. Another robot near: no such turn.
    #[test]
    fn a_robot_facing_into_a_corner_turns_out_of_it() {
        let c = SafetyConfig {
            arena_m: Some([0.0, 1.0, 0.0, 1.0]),
            ..hand()
        };
        let phi = -std::f64::consts::FRAC_PI_4;
        let (e, r, d) = (dir(phi), c.robot_radius_m, c.projection_m);
        // The point ahead a millimetre inside its rows' limit on both sides.
        let at = 1.0 - r - d * e[0] - 0.001;
        let robot = Body {
            x: at,
            y: at,
            heading: Some(phi),
            linear: 0.03,
            angular: 1.0,
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: 0.8,
            goal: Some([0.2, 0.9]),
        };
        let mut f = SafetyFilter::new(c).expect("valid");
        for frame in 1..c.deadlock_frames {
            let out = f.apply(&[robot])[0];
            assert!(
                out.linear.abs() < 1e-3 && out.angular.abs() < 0.05,
                "{frame}: {out:?}"
            );
        }
        let out = f.apply(&[robot])[0];
        assert_eq!(out.linear, 0.0, "{out:?}");
        // The law's ask is 0.03 e + 0.02 n: 26.6 degrees left of e.
        let ask = (d * 1.0f64).atan2(0.03);
        assert!((out.angular - ask).abs() < 1e-9, "{out:?}");
        // A second robot 0.15 m away: held, not turned by this rule.
        let other = Body {
            x: at - 0.15,
            y: at,
            moving: false,
            drift: [0.0, 0.0],
            ..robot
        };
        let mut f = SafetyFilter::new(c).expect("valid");
        for _ in 0..=c.deadlock_frames {
            let out = f.apply(&[robot, other])[0];
            assert!(
                !(out.linear == 0.0 && (out.angular - ask).abs() < 1e-9),
                "{out:?}"
            );
        }
    }

    fn body(x: f64, y: f64, heading: f64, v: f64) -> Body {
        Body {
            x,
            y,
            heading: Some(heading),
            linear: v,
            angular: 0.0,
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: 0.0,
            goal: None,
        }
    }

    /// A robot backing toward a side, its centre 5 mm from where its disc
    /// touches it: its point (2 cm ahead, away from the side) is 25 mm
    /// off, so the point's row alone lets it back at 400 x 0.025^3 =
    /// 6.25 mm/s; the centre's row holds it to 400 x 0.005^3 = 0.05 mm/s
    /// (boundary gain 0.4 x barrier gain 1000). Without it a robot
    /// backed into a wall, the world held it there, and the measurement
    /// filter, predicting from its commands, placed it away from the wall
    /// (study start random-24-grid-1116: another robot came within 12.99
    /// cm of it, a contact). Facing the side, the point's row is the
    /// tighter one.
    #[test]
    fn a_robot_backing_to_a_side_keeps_its_centre_off_it() {
        let c = SafetyConfig {
            arena_m: Some([0.0, 2.0, 0.0, 2.0]),
            ..hand()
        };
        let y = 2.0 - c.robot_radius_m - 0.005;
        // Heading pi: e = (0, -1), away from the top side; v < 0 backs up.
        let mut f = SafetyFilter::new(c).unwrap();
        let out = f.apply(&[body(1.0, y, std::f64::consts::PI, -0.03)]);
        let kb = c.boundary_gain * c.barrier_gain;
        assert!(
            (out[0].linear + kb * 0.005f64.powi(3)).abs() < 1e-9,
            "{out:?}"
        );
        assert!(out[0].angular.abs() < 1e-9, "{out:?}");
        // Facing it (heading 0, e = (0, 1)), driving at it from 25 mm:
        // its point is 5 mm off the side and its row binds, as before.
        let y = 2.0 - c.robot_radius_m - 0.025;
        let mut f = SafetyFilter::new(c).unwrap();
        let out = f.apply(&[body(1.0, y, 0.0, 0.03)]);
        assert!(
            (out[0].linear - kb * 0.005f64.powi(3)).abs() < 1e-9,
            "{out:?}"
        );
    }

    /// Far apart, the law's commands pass unchanged.
    #[test]
    fn far_apart_nothing_changes() {
        let mut f = SafetyFilter::new(hand()).unwrap();
        let bodies = [body(0.0, 0.0, 0.0, 0.1), body(2.0, 0.0, 0.0, 0.1)];
        let out = f.apply(&bodies);
        for (o, b) in out.iter().zip(&bodies) {
            assert_eq!((o.linear, o.angular), (b.linear, b.angular));
        }
        assert_eq!(f.solves(), (0, 0));
    }

    /// One robot driving at a standing one: a single binding half-plane,
    /// whose projection has a closed form (the independent reference).
    #[test]
    fn one_binding_row_matches_the_closed_form_projection() {
        let c = hand();
        let mut f = SafetyFilter::new(c).unwrap();
        let ds = c.point_distance();
        // Robot 0 at the origin heading +y (e = (0, 1)) at 0.1 m/s; robot 1
        // stands ahead so that its point is 0.25 m from robot 0's point.
        // The centres' row (0.27 m apart) does not bind: 0.54 u_y <=
        // 1000 (0.27^2 - 0.15^2)^3 allows u_y up to 0.24.
        let d = c.projection_m;
        let mut obstacle = body(0.0, d + 0.25, 0.0, 0.0);
        obstacle.moving = false;
        obstacle.heading = None;
        let out = f.apply(&[body(0.0, 0.0, 0.0, 0.1), obstacle]);
        // Row: -2 dp . u <= gamma h^3 with dp = p0 - p1 = (0, -0.25).
        let dp = [0.0, -0.25];
        let h = 0.25f64 * 0.25 - ds * ds;
        let a = [-2.0 * dp[0], -2.0 * dp[1]];
        let b = c.barrier_gain * h * h * h;
        let u_hat = [0.0, 0.1];
        let lambda = ((dot(a, u_hat) - b) / dot(a, a)).max(0.0);
        assert!(lambda > 0.0, "the row must bind in this set-up");
        let want = [u_hat[0] - lambda * a[0], u_hat[1] - lambda * a[1]];
        // Back to (v, omega) with heading 0: v = u_y, omega = -u_x / d.
        assert!(
            (out[0].linear - want[1]).abs() < 1e-6,
            "{out:?} vs {want:?}"
        );
        assert!((out[0].angular - (-want[0] / d)).abs() < 1e-6);
        assert_eq!(f.solves(), (1, 0));
    }

    /// Two robots head-on: the filter keeps them apart through a simulated
    /// approach, the deadlock is reported, and the bias lets them pass.
    #[test]
    fn a_head_on_pair_never_touches_and_gets_past() {
        let c = hand();
        let mut f = SafetyFilter::new(c).unwrap();
        // Robot 0 at (0, 0) heading +x (phi = -pi/2), robot 1 at (1, 0)
        // heading -x: each to the other's start, straight at each other.
        let half_pi = std::f64::consts::FRAC_PI_2;
        let mut s: [(f64, f64, f64); 2] = [(0.0, 0.0, -half_pi), (1.0, 0.0, half_pi)];
        let goals: [(f64, f64); 2] = [(1.0, 0.0), (0.0, 0.0)];
        let dt = 0.05;
        let mut min_dist = f64::INFINITY;
        let mut deadlocked = false;
        for _ in 0..4000 {
            let bodies: Vec<Body> = s
                .iter()
                .zip(&goals)
                .map(|(&st, &g)| go_to_goal(st, g, false, 0.0))
                .collect();
            let out = f.apply(&bodies);
            deadlocked |= out.iter().any(|o| o.deadlock);
            step_unicycles(&mut s, &out, dt);
            let dist = ((s[0].0 - s[1].0).powi(2) + (s[0].1 - s[1].1).powi(2)).sqrt();
            min_dist = min_dist.min(dist);
        }
        assert!(
            min_dist > 2.0 * c.robot_radius_m,
            "they touched: {min_dist}"
        );
        for (st, g) in s.iter().zip(&goals) {
            let e = ((st.0 - g.0).powi(2) + (st.1 - g.1).powi(2)).sqrt();
            assert!(e < 0.05, "not at its goal: {st:?}");
        }
        assert!(deadlocked, "the symmetric pair should have been reported");
    }

    /// One Euler step of `dt` of unicycles `(x, y, phi)` under the filtered
    /// commands.
    fn step_unicycles(s: &mut [(f64, f64, f64)], out: &[Filtered], dt: f64) {
        for (st, o) in s.iter_mut().zip(out) {
            st.0 += -st.2.sin() * o.linear * dt;
            st.1 += st.2.cos() * o.linear * dt;
            st.2 += o.angular * dt;
        }
    }

    /// A plain go-to-goal law's body for a unicycle at `(x, y, phi)` and
    /// its goal (told the filter when `tell`); it stops turning within
    /// `still` of the goal.
    fn go_to_goal(
        (x, y, phi): (f64, f64, f64),
        (gx, gy): (f64, f64),
        tell: bool,
        still: f64,
    ) -> Body {
        let (dx, dy) = (gx - x, gy - y);
        let rho = dx.hypot(dy);
        let psi = (-dx).atan2(dy);
        let alpha = (psi - phi + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        Body {
            x,
            y,
            heading: Some(phi),
            linear: (0.5 * rho).min(0.1) * alpha.cos().max(0.0),
            angular: if rho > still { alpha } else { 0.0 },
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: rho,
            goal: tell.then_some([gx, gy]),
        }
    }

    /// Drives unicycles with a plain go-to-goal law through the filter for
    /// `steps` of 50 ms; the largest distance left to a goal and the
    /// least distance two centres came to. `tell_goals`: the filter is
    /// told the goals (as the controller tells it).
    fn drive_to(
        c: SafetyConfig,
        starts: &[(f64, f64, f64)],
        goals: &[(f64, f64)],
        tell_goals: bool,
        steps: usize,
    ) -> (f64, f64) {
        let mut f = SafetyFilter::new(c).unwrap();
        let mut s = starts.to_vec();
        let dt = 0.05;
        let mut min_dist = f64::INFINITY;
        for _ in 0..steps {
            let bodies: Vec<Body> = s
                .iter()
                .zip(goals)
                .map(|(&st, &g)| go_to_goal(st, g, tell_goals, 1e-3))
                .collect();
            let out = f.apply(&bodies);
            step_unicycles(&mut s, &out, dt);
            for (i, a) in s.iter().enumerate() {
                for b in &s[i + 1..] {
                    min_dist = min_dist.min((a.0 - b.0).hypot(a.1 - b.1));
                }
            }
        }
        let left = s
            .iter()
            .zip(goals)
            .map(|(st, g)| (st.0 - g.0).hypot(st.1 - g.1))
            .fold(0.0, f64::max);
        (left, min_dist)
    }

    /// The pair distances by hand (defaults: radius 0.065, margin 0.02,
    /// look-ahead 0.02, clearance 0.01, settle 0.1): far from their places
    /// 0.15 / 0.17; places 0.145 apart cap the centres' at 0.14; both
    /// within 5 cm of their places (half of settle) halfway to the floor
    /// 0.135 and half the points'; at their places the floor and no points'.
    #[test]
    fn the_pair_distances_by_hand() {
        let c = hand();
        let body = |x: f64, goal: Option<[f64; 2]>, to_go: f64| Body {
            x,
            y: 0.0,
            heading: Some(0.0),
            linear: 0.0,
            angular: 0.0,
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: to_go,
            goal,
        };
        let close = |a: (f64, f64), b: (f64, f64)| {
            assert!(
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
                "{a:?} vs {b:?}"
            );
        };
        let far = (body(0.0, None, 1.0), body(1.0, None, 1.0));
        close(c.pair_distances(&far.0, &far.1), (0.15, 0.17));
        let (a, b) = (
            body(0.0, Some([0.0, 0.0]), 1.0),
            body(1.0, Some([0.145, 0.0]), 1.0),
        );
        close(c.pair_distances(&a, &b), (0.14, 0.16));
        // Places 1 m apart: the margin in full.
        let (a, b) = (
            body(0.0, Some([0.0, 0.0]), 1.0),
            body(1.0, Some([1.0, 0.0]), 0.5),
        );
        close(c.pair_distances(&a, &b), (0.15, 0.17));
        let (a, b) = (
            body(0.0, Some([0.0, 0.0]), 0.05),
            body(1.0, Some([0.145, 0.0]), 0.02),
        );
        close(c.pair_distances(&a, &b), (0.1375, 0.5 * 0.1575));
        let (a, b) = (
            body(0.0, Some([0.0, 0.0]), 0.0),
            body(1.0, Some([0.145, 0.0]), 0.0),
        );
        close(c.pair_distances(&a, &b), (0.135, 0.0));
        // A robot without a place (not seen) keeps the pair's barrier whole.
        let (a, b) = (body(0.0, Some([0.0, 0.0]), 0.0), body(1.0, None, f64::NAN));
        close(c.pair_distances(&a, &b), (0.15, 0.17));
        let off = SafetyConfig { settle_m: 0.0, ..c };
        let (a, b) = (
            body(0.0, Some([0.0, 0.0]), 0.0),
            body(1.0, Some([0.145, 0.0]), 0.0),
        );
        close(off.pair_distances(&a, &b), (0.14, 0.16));
    }

    /// A line of four robots to places 14.5 cm apart (rims 1.5 cm apart,
    /// just above the 1 cm clearance), driven in from 40 cm away for 120 s:
    /// told their places, every robot ends on its own (measured 2e-12 m
    /// left; 1.7 mm after 60 s) and no two centres come closer than the
    /// floor 13.5 cm (measured 14.5 cm, the places' own distance); with the
    /// full margin kept (not told) they stop 6.4 cm short, centres at least
    /// 16.8 cm apart: the stall of a dense formation.
    #[test]
    fn a_dense_line_arrives_and_keeps_the_floor() {
        let c = hand();
        let pi = std::f64::consts::PI;
        let starts: Vec<(f64, f64, f64)> = (0..4)
            .map(|k| (0.2 * k as f64 - 0.08, 0.4, pi + 0.2 * (k as f64 - 1.5)))
            .collect();
        let goals: Vec<(f64, f64)> = (0..4).map(|k| (0.145 * k as f64, 0.0)).collect();
        let (left, min_dist) = drive_to(c, &starts, &goals, true, 2400);
        eprintln!("told: {left} m left, centres {min_dist} m apart at least");
        assert!(left < 1e-4, "{left}");
        assert!(min_dist >= c.floor_distance() - 1e-6, "{min_dist}");
        let (left, min_dist) = drive_to(c, &starts, &goals, false, 1200);
        eprintln!("not told: {left} m left, centres {min_dist} m apart at least");
        assert!(left > 0.03, "{left}");
        assert!(min_dist >= c.centre_distance() - 1e-4, "{min_dist}");
    }

    /// Making way by hand. Robot 0 is held back on its way from (0, -0.3)
    /// to (0, 0.3); robot 1 holds it, settled at its place (0.02, 0),
    /// facing +y, beside the path to the right. When robot 0 has been held
    /// [`SafetyConfig::make_way_frames`] frames, robot 1 is asked to drive
    /// off the path to its own side, `+x`: its point velocity along `+x`
    /// is all turn, so it is asked as fast as the turn bound lets it
    /// (0.04 m/s, `omega = n . u / d = -2` rad/s: clockwise, toward `+x`,
    /// not the 0.2 m/s of full speed, 10 rad/s). It
    /// does so for as many frames, then is left to the law again. A robot
    /// that is not settled (11 cm to go, against `settle_m` 0.1) or has
    /// farther to go than the held one (0.7 m against 0.6 m) is not asked.
    #[test]
    fn a_settled_robot_holding_another_makes_way() {
        // Robot 0, let go, at once no longer held (`release_frames` 1): its
        // ask is not turned by the deadlock bias on the frames after.
        let c = SafetyConfig {
            release_frames: 1,
            ..hand()
        };
        let body = |x: f64, y: f64, goal: [f64; 2], linear: f64| Body {
            x,
            y,
            heading: Some(0.0),
            linear,
            angular: 0.0,
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: (goal[0] - x).hypot(goal[1] - y),
            goal: Some(goal),
        };
        let held = |f: &mut SafetyFilter, bodies: &[Body], frames: u32| {
            f.held = vec![frames, 0];
            f.free = vec![0; 2];
            f.way = vec![None; 2];
            let frame = f.frame(bodies);
            let out: Vec<Filtered> = (0..2)
                .map(|i| Filtered {
                    linear: 0.0,
                    angular: 0.0,
                    deadlock: true,
                    held_by: (i == 0).then_some(1),
                })
                .collect();
            f.ask_to_make_way(bodies, &frame, &out);
        };
        let mut f = SafetyFilter::new(c).unwrap();
        let bodies = [
            body(0.0, -0.3, [0.0, 0.3], 0.1),
            body(0.02, 0.0, [0.02, 0.0], 0.0),
        ];
        held(&mut f, &bodies, c.make_way_frames - 1);
        assert_eq!(f.way[1], None, "asked before its time");
        held(&mut f, &bodies, c.make_way_frames);
        let way = f.way[1].expect("asked");
        assert_eq!((way.dir, way.left), ([1.0, 0.0], c.make_way_frames));
        // Apart (0.3 m: no row binds) robot 0 moves as asked; robot 1 turns.
        let out = f.apply(&bodies);
        assert!((out[0].linear - 0.1).abs() < 1e-12, "{:?}", out[0]);
        assert!(out[1].linear.abs() < 1e-9, "{:?}", out[1]);
        assert!((out[1].angular + 2.0).abs() < 1e-6, "{:?}", out[1]);
        // For make_way_frames frames in all, then the law's zero again.
        for _ in 1..c.make_way_frames {
            assert!(f.apply(&bodies)[1].angular < -1.9);
        }
        let out = f.apply(&bodies);
        assert_eq!((out[1].linear, out[1].angular), (0.0, 0.0), "{:?}", out[1]);
        // Not settled, or with farther to go: not asked.
        for b in [
            body(0.02, 0.0, [0.02, 0.11], 0.0),
            body(0.02, 0.0, [0.02, -0.7], 0.0),
        ] {
            let far = SafetyConfig { settle_m: 1.0, ..c };
            let mut f = SafetyFilter::new(if b.to_go_m > 0.5 { far } else { c }).unwrap();
            held(&mut f, &[bodies[0], b], c.make_way_frames);
            assert_eq!(f.way[1], None, "{b:?}");
        }
    }

    /// The refusal by hand: a triangle of side 0.139 m is 1 mm short of
    /// 2 x 0.065 + 0.01; the error names the closest pair and the factor.
    #[test]
    fn an_infeasible_formation_names_its_closest_pair() {
        let c = hand();
        let h = 0.139 * 3f64.sqrt() / 2.0;
        let mut places = vec![("a", [0.0, 0.0]), ("b", [0.139, 0.0]), ("c", [0.0695, h])];
        places.push(("d", [1.0, 1.0]));
        let e = check_formation(&c, &places).unwrap_err();
        assert_eq!((e.a.as_str(), e.b.as_str()), ("a", "b"));
        assert!((e.distance_m - 0.139).abs() < 1e-12);
        assert!((e.needed_m - 0.14).abs() < 1e-12);
        assert!((e.scale - 0.14 / 0.139).abs() < 1e-12);
        let text = e.to_string();
        assert!(
            text.contains("0.139 m apart") && text.contains("0.140 m"),
            "{text}"
        );
        assert!(text.contains("1.01x larger"), "{text}");
        places[1].1 = [0.14, 0.0];
        places[2].1 = [0.07, 0.14 * 3f64.sqrt() / 2.0 + 1e-9];
        assert_eq!(check_formation(&c, &places), Ok(()));
    }

    /// The centres' barrier binding alone: a robot backing onto a standing
    /// one, its point ahead and away, so the points' row is the looser of
    /// the two. One binding row, `-2 (dc . e)(e . u) <= gamma g^3` (the
    /// cube alone, `centre_gain = 0`), whose projection has a closed form.
    #[test]
    fn the_centres_row_binds_where_the_points_are_apart() {
        let c = SafetyConfig {
            centre_gain: 0.0,
            ..hand()
        };
        let mut f = SafetyFilter::new(c).unwrap();
        let d = c.projection_m;
        // Robot 0 at the origin heading +y, backing (v < 0) towards an
        // obstacle 0.17 m behind it: centres 0.17 apart (Dc = 0.15),
        // points 0.17 + d apart (Dp = 0.17).
        let mut obstacle = body(0.0, -0.17, 0.0, 0.0);
        obstacle.moving = false;
        obstacle.heading = None;
        let out = f.apply(&[body(0.0, 0.0, 0.0, -0.1), obstacle]);
        let g: f64 = 0.17 * 0.17 - c.centre_distance().powi(2);
        let b = c.barrier_gain * g.powi(3);
        // dc = (0, 0.17), e = (0, 1): -0.34 u_y <= b, so u_y >= -b / 0.34.
        let want_v = -b / 0.34;
        assert!(want_v > -0.1, "the row must bind in this set-up");
        // The points' row, -2 (0.17 + d) u_y <= gamma h^3, allows more.
        let hp: f64 = (0.17 + d) * (0.17 + d) - c.point_distance().powi(2);
        assert!(-c.barrier_gain * hp.powi(3) / (2.0 * (0.17 + d)) < want_v);
        assert!((out[0].linear - want_v).abs() < 1e-6, "{out:?} vs {want_v}");
        assert!(out[0].angular.abs() < 1e-6);
    }

    /// Two robots at their places 0.15 m apart, one backing onto the
    /// other: the points' barrier has faded out, the centres' is down to
    /// the floor, `Dc = 2 r + clearance / 2 = 0.135 m` (`pair_distances`),
    /// so `g = 0.15^2 - 0.135^2 = 0.004275 m^2`. The cube lets it close at
    /// `1000 g^3 / 0.3 = 0.26 mm/s`; the linear term (`centre_gain` 1/s)
    /// at `g / 0.3 = 14.25 mm/s`, the larger of the two binds.
    #[test]
    fn near_their_places_the_centres_close_at_the_linear_rate() {
        let speed = |beta: f64| {
            let c = SafetyConfig {
                centre_gain: beta,
                ..hand()
            };
            let at_place = |x: f64, y: f64, v: f64| Body {
                goal: Some([x, y]),
                to_go_m: 0.0,
                ..body(x, y, 0.0, v)
            };
            let mut obstacle = at_place(0.0, -0.15, 0.0);
            obstacle.moving = false;
            let a = at_place(0.0, 0.0, -0.1);
            assert_eq!(c.pair_distances(&a, &obstacle), (0.135, 0.0));
            -SafetyFilter::new(c).unwrap().apply(&[a, obstacle])[0].linear
        };
        let g: f64 = 0.15 * 0.15 - 0.135 * 0.135;
        assert!(
            (speed(0.0) - 1000.0 * g.powi(3) / 0.3).abs() < 1e-7,
            "{}",
            speed(0.0)
        );
        assert!((speed(1.0) - g / 0.3).abs() < 1e-7, "{}", speed(1.0));
        assert!((speed(1.0) - 0.01425).abs() < 1e-6);
    }

    /// The bias's sense over a deadlock (5 frames to start, a flip every
    /// 50): clockwise for held frames 5 to 54, the other way for 55 to
    /// 104, clockwise again from 105; always clockwise with 0.
    #[test]
    fn a_lasting_deadlock_turns_its_bias_the_other_way() {
        let c = hand();
        assert_eq!((c.deadlock_frames, c.deadlock_flip_frames), (5, 50));
        let signs: Vec<f64> = [5, 54, 55, 104, 105, 200]
            .iter()
            .map(|&h| c.deadlock_bias_sign(h))
            .collect();
        assert_eq!(signs, [1.0, 1.0, -1.0, -1.0, 1.0, -1.0]);
        let never = SafetyConfig {
            deadlock_flip_frames: 0,
            ..c
        };
        assert_eq!(never.deadlock_bias_sign(55), 1.0);
    }

    /// A robot held back, then let go for fewer than `release_frames`
    /// frames, is still counted held: its count goes on, and the deadlock
    /// (five frames held, `deadlock_frames`) starts on its fifth held
    /// frame, not after five in a row. Let go for `release_frames` frames
    /// in a row, its count starts again.
    #[test]
    fn a_robot_let_go_for_a_frame_is_still_held() {
        let c = hand();
        assert_eq!((c.deadlock_frames, c.release_frames), (5, 3));
        let mut f = SafetyFilter::new(c).unwrap();
        // Driving at 0.1 m/s straight at a standing robot 0.16 m ahead
        // (centres' g = 0.0031: the cube and the linear term allow at
        // most 9 mm/s, under a fifth of the ask): held. The obstacle 1 m
        // off: free.
        let obstacle = |y: f64| Body {
            moving: false,
            heading: None,
            ..body(0.0, y, 0.0, 0.0)
        };
        let mut frame = |near: bool| {
            f.apply(&[
                body(0.0, 0.0, 0.0, 0.1),
                obstacle(if near { 0.16 } else { 1.0 }),
            ])[0]
        };
        // Held 4, free 2 (fewer than 3: still held 4), held 1: the fifth.
        let script = [true, true, true, true, false, false, true];
        let flags: Vec<bool> = script.iter().map(|&near| frame(near).deadlock).collect();
        assert_eq!(
            flags,
            [false, false, false, false, false, false, true],
            "{flags:?}"
        );
        // Free 3 in a row: the count starts again (held 4 more: no deadlock).
        for _ in 0..3 {
            frame(false);
        }
        let flags: Vec<bool> = (0..4).map(|_| frame(true).deadlock).collect();
        assert_eq!(flags, [false; 4]);
    }

    /// Two robots driving straight at each other, 0.25 m apart (their
    /// points 0.21 m): only the points' row binds, and its coefficients
    /// for the two robots are opposite and along the line. The weighted
    /// QP's answer is then `u_i = u^_i - lambda a_i / w_i`, so the two
    /// slow-downs are in the inverse ratio of the weights: 1 to 1 with
    /// equal weights; with `k = 100`, a robot 0.1 m from its place and one
    /// 0.5 m from it weigh 1 + 100 x 0.2 = 21 and 101, and the first gives
    /// way 101 / 21 times as much.
    #[test]
    fn the_robot_with_less_to_go_gives_way_in_the_ratio_of_the_weights() {
        let half_pi = std::f64::consts::FRAC_PI_2;
        let v = 0.03;
        for (gain, to_go, want) in [
            (0.0, [0.1, 0.5], 1.0),
            (100.0, [0.1, 0.5], 101.0 / 21.0),
            (100.0, [0.5, 0.1], 21.0 / 101.0),
            (100.0, [0.3, 0.3], 1.0),
        ] {
            let c = SafetyConfig {
                max_speed_mps: v,
                priority_gain: gain,
                ..hand()
            };
            // The points' row binds, the centres' does not (module docs):
            // h = 0.21^2 - 0.17^2, gamma h^3 = 3.5e-3 < 2 x 0.21 x 0.06;
            // g = 0.25^2 - 0.15^2, gamma g^3 = 0.064 > 2 x 0.25 x 0.06.
            let mut a = body(0.0, 0.0, -half_pi, v);
            let mut b = body(0.25, 0.0, half_pi, v);
            a.to_go_m = to_go[0];
            b.to_go_m = to_go[1];
            let out = SafetyFilter::new(c).unwrap().apply(&[a, b]);
            let (slow_a, slow_b) = (v - out[0].linear, v - out[1].linear);
            assert!(slow_a > 1e-3 && slow_b > 1e-4, "{out:?}");
            assert!(
                ((slow_a / slow_b) / want - 1.0).abs() < 1e-4,
                "gain {gain}, to go {to_go:?}: {} vs {want}",
                slow_a / slow_b
            );
            // Along the line: no turn.
            assert!(out[0].angular.abs() < 1e-6 && out[1].angular.abs() < 1e-6);
            // The row holds with equality: -2 (p_a - p_b) . (u_a - u_b) = gamma h^3.
            let h: f64 = 0.21 * 0.21 - 0.17 * 0.17;
            let lhs = 2.0 * 0.21 * (out[0].linear + out[1].linear);
            assert!((lhs - c.barrier_gain * h.powi(3)).abs() < 1e-7, "{lhs}");
        }
    }

    /// Seeded random encounters of four robots in a small box, each driven
    /// to a random goal by a go-to-goal law: the centres never come closer
    /// than `2 radius + margin`, up to the discretisation, measured on the
    /// simulated poses themselves.
    #[test]
    fn random_encounters_keep_the_centres_apart() {
        use rand::{Rng, SeedableRng};
        let c = hand();
        let mut worst = f64::INFINITY;
        for seed in 0..40u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut f = SafetyFilter::new(c).unwrap();
            let mut s: Vec<(f64, f64, f64)> = Vec::new();
            while s.len() < 4 {
                let q = (
                    rng.random_range(0.0..0.8),
                    rng.random_range(0.0..0.8),
                    rng.random_range(-3.1..3.1),
                );
                if s.iter().all(|o| (o.0 - q.0).hypot(o.1 - q.1) > 0.2) {
                    s.push(q);
                }
            }
            // Each robot to another's start: every path crosses.
            let goals: Vec<(f64, f64)> = (0..4)
                .map(|i| (s[(i + 2) % 4].0, s[(i + 2) % 4].1))
                .collect();
            let dt = 0.05;
            for _ in 0..3000 {
                let bodies: Vec<Body> = s
                    .iter()
                    .zip(&goals)
                    .enumerate()
                    .map(|(k, (&(x, y, phi), &(gx, gy)))| {
                        // Robots 0 and 1 drive forwards, 2 and 3 backwards
                        // (their points trail: only the centres' row
                        // holds them).
                        let back = if k >= 2 { std::f64::consts::PI } else { 0.0 };
                        let (dx, dy) = (gx - x, gy - y);
                        let alpha = ((-dx).atan2(dy) - phi - back + std::f64::consts::PI)
                            .rem_euclid(std::f64::consts::TAU)
                            - std::f64::consts::PI;
                        let v = (0.5 * dx.hypot(dy)).min(0.2) * alpha.cos();
                        Body {
                            x,
                            y,
                            heading: Some(phi),
                            linear: if k >= 2 { -v } else { v },
                            angular: 1.5 * alpha,
                            moving: true,
                            drift: [0.0, 0.0],
                            to_go_m: dx.hypot(dy),
                            goal: None,
                        }
                    })
                    .collect();
                let out = f.apply(&bodies);
                step_unicycles(&mut s, &out, dt);
                for i in 0..4 {
                    for j in i + 1..4 {
                        worst = worst.min((s[i].0 - s[j].0).hypot(s[i].1 - s[j].1));
                    }
                }
            }
        }
        eprintln!(
            "closest centres: {worst:.4} m (kept: {:.3})",
            c.centre_distance()
        );
        // Measured 0.1559 m: at most 2 mm under the kept distance, and the
        // encounters do come within 12 mm of it (the test can fail).
        assert!(worst > c.centre_distance() - 0.002, "{worst}");
        assert!(worst < c.centre_distance() + 0.012, "{worst}");
    }

    /// The give-way rule on hand-made asks (module docs): robot 0 with
    /// the farther to go at the origin, robot 1's point 0.18 m along +x
    /// (within `Dp + give_way_m` = 0.2 m), so the line is +x and the
    /// tangent +y.
    #[test]
    fn the_robot_with_less_to_go_steps_off_the_tangent_the_other_slides_along() {
        let c = hand();
        let run =
            |c: &SafetyConfig, at: f64, to_go: [f64; 2], asks: [[f64; 2]; 2], var: [usize; 2]| {
                let bodies: Vec<Body> = to_go
                    .iter()
                    .map(|&g| Body {
                        to_go_m: g,
                        goal: None,
                        ..body(0.0, 0.0, 0.0, 0.0)
                    })
                    .collect();
                let mut asked = asks.to_vec();
                let gave = give_way(c, &bodies, &[[0.0, 0.0], [at, 0.0]], &var, &mut asked);
                (asked, gave)
            };
        let sliding = [0.012, 0.024]; // along the tangent 2x along the line
        let (far, near) = ([0.8, 0.2], [0.2, 0.8]);
        // Robot 1 slides the same way: it drops its tangential part.
        let (asked, gave) = run(&c, 0.18, far, [sliding, [-0.01, 0.02]], [0, 1]);
        assert_eq!(asked, vec![sliding, [-0.01, 0.0]]);
        assert_eq!(gave, vec![false, true]);
        // With the distances to go swapped, robot 0 gives way: the line
        // is -x from robot 1, the tangent -y, and robot 0's 0.024 along +y
        // is the same way as robot 1's 0.02.
        let (asked, gave) = run(&c, 0.18, near, [sliding, [-0.01, 0.02]], [0, 1]);
        assert_eq!(asked, vec![[0.012, 0.0], [-0.01, 0.02]]);
        assert_eq!(gave, vec![true, false]);
        // Nothing changes when robot 1 slides the other way, when robot 0
        // pushes (0.005 along the tangent < 0.25 x 0.03 along the line),
        // when they are not closing, when they are beyond the reach, when
        // the rule is off, or when robot 1 does not move.
        let off = SafetyConfig {
            give_way_m: 0.0,
            ..c
        };
        for (c, at, asks, var) in [
            (&c, 0.18, [sliding, [-0.01, -0.02]], [0, 1]),
            (&c, 0.18, [[0.03, 0.005], [-0.01, 0.02]], [0, 1]),
            (&c, 0.18, [[-0.01, 0.024], [0.0, 0.02]], [0, 1]),
            (&c, 0.201, [sliding, [-0.01, 0.02]], [0, 1]),
            (&off, 0.18, [sliding, [-0.01, 0.02]], [0, 1]),
            (&c, 0.18, [sliding, [-0.01, 0.02]], [0, usize::MAX]),
        ] {
            let (asked, gave) = run(c, at, far, asks, var);
            assert_eq!(asked, asks.to_vec(), "{at} {asks:?} {var:?}");
            assert_eq!(gave, vec![false, false]);
        }
    }

    #[test]
    fn bad_settings_name_the_field() {
        let d = hand();
        let bad = [
            (
                SafetyConfig {
                    robot_radius_m: 0.0,
                    ..d
                },
                "robot_radius_m",
            ),
            (
                SafetyConfig {
                    priority_gain: -1.0,
                    ..d
                },
                "priority_gain",
            ),
            (
                SafetyConfig {
                    priority_gain: f64::NAN,
                    ..d
                },
                "priority_gain",
            ),
            (
                SafetyConfig {
                    priority_gain: f64::INFINITY,
                    ..d
                },
                "priority_gain",
            ),
            (
                SafetyConfig {
                    give_way_m: -0.01,
                    ..d
                },
                "give_way_m",
            ),
            (
                SafetyConfig {
                    give_way_m: f64::NAN,
                    ..d
                },
                "give_way_m",
            ),
        ];
        for (c, want) in bad {
            assert!(
                matches!(
                    SafetyFilter::new(c),
                    Err(SafetyError::NotPositive { field, .. } | SafetyError::Negative { field, .. })
                        if field == want
                ),
                "{want}"
            );
        }
        let c = SafetyConfig {
            arena_m: Some([1.0, 0.0, 0.0, 1.0]),
            ..hand()
        };
        assert!(matches!(SafetyFilter::new(c), Err(SafetyError::Arena(_))));
        // A field that may be zero says so, and one that may not says that.
        let e = SafetyFilter::new(SafetyConfig {
            give_way_m: -0.01,
            ..d
        })
        .expect_err("refused");
        assert_eq!(
            e.to_string(),
            "safety.give_way_m = -0.01: must be zero or a positive number"
        );
        let e = SafetyFilter::new(SafetyConfig {
            robot_radius_m: 0.0,
            ..d
        })
        .expect_err("refused");
        assert_eq!(
            e.to_string(),
            "safety.robot_radius_m = 0: must be a positive number"
        );
        // A bias of any sign is fine; a non-finite one is named as itself
        // (it was once reported as `margin_m`).
        let c = SafetyConfig {
            deadlock_bias_rad: f64::NAN,
            ..d
        };
        let e = SafetyFilter::new(c).expect_err("refused");
        assert!(
            matches!(
                e,
                SafetyError::NotFinite {
                    field: "deadlock_bias_rad",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("deadlock_bias_rad"), "{e}");
        for field_value in [-0.5, 0.0] {
            let c = SafetyConfig {
                deadlock_bias_rad: field_value,
                ..d
            };
            assert!(SafetyFilter::new(c).is_ok(), "{field_value}");
        }
        let c = SafetyConfig {
            margin_m: f64::INFINITY,
            ..d
        };
        assert!(matches!(
            SafetyFilter::new(c),
            Err(SafetyError::Negative {
                field: "margin_m",
                ..
            })
        ));
        let c = SafetyConfig {
            priority_gain: 0.0,
            ..hand()
        };
        assert!(SafetyFilter::new(c).is_ok());
    }

    /// `n` robots crowded on a jittered grid (about 0.2 m apart: every
    /// neighbour's rows in the QP), each with its place up to 1 m away, the
    /// frames of their drive there with a go-to-goal law through `f`.
    fn crowd_frames(f: &mut SafetyFilter, n: usize, seed: u64, frames: usize) -> Vec<Vec<Body>> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let side = (n as f64).sqrt().ceil() as usize;
        let mut s: Vec<(f64, f64, f64)> = (0..n)
            .map(|i| {
                (
                    0.2 * (i % side) as f64 + rng.random_range(-0.01..0.01),
                    0.2 * (i / side) as f64 + rng.random_range(-0.01..0.01),
                    rng.random_range(-3.1..3.1),
                )
            })
            .collect();
        let goals: Vec<(f64, f64)> = s
            .iter()
            .map(|&(x, y, _)| {
                let (r, a): (f64, f64) = (rng.random_range(0.0..1.0), rng.random_range(-3.1..3.1));
                (x + r * a.cos(), y + r * a.sin())
            })
            .collect();
        let mut out = Vec::new();
        for _ in 0..frames {
            let bodies: Vec<Body> = s
                .iter()
                .zip(&goals)
                .map(|(&st, &g)| go_to_goal(st, g, true, 1e-3))
                .collect();
            let filtered = f.apply(&bodies);
            step_unicycles(&mut s, &filtered, 0.05);
            out.push(bodies);
        }
        out
    }

    /// Every way of solving the QP finds what one interior-point problem
    /// over every robot finds (Clarabel, a generic solver: the reference)
    /// on crowds of 6 to 60 robots, frame after frame; the crowds are dense
    /// enough for large groups and for the active-set method to be needed.
    #[test]
    fn the_dense_and_the_sparse_kkt_solves_agree() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
        let (mut worst, mut worst_y) = (0.0f64, 0.0f64);
        for _ in 0..200 {
            let n = rng.random_range(2..8usize);
            let asked: Vec<[f64; 2]> = (0..n)
                .map(|_| [rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1)])
                .collect();
            let w: Vec<f64> = (0..n).map(|_| rng.random_range(1.0..101.0)).collect();
            // Rows on one robot or two, fewer than the freedoms.
            let rows: Vec<Row> = (0..rng.random_range(1..n + 1))
                .map(|r| {
                    let i = rng.random_range(0..n);
                    let j = (i + rng.random_range(1..n)) % n;
                    let mut a = || [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
                    let (ai, aj) = (a(), a());
                    Row {
                        terms: [(i, ai), (j, aj)],
                        n: 1 + r % 2,
                        b: rng.random_range(-0.01..0.01),
                        key: (0, r as u32, 0),
                    }
                })
                .collect();
            let guess: Vec<usize> = (0..rows.len()).collect();
            let (Some(d), Some(s)) = (
                kkt_dense(&asked, &w, &rows, &guess),
                kkt_sparse(&asked, &w, &rows, &guess),
            ) else {
                panic!("both solve");
            };
            if s.1.iter().any(|l| !(l.abs() < 1e4)) {
                continue; // rows that depend on each other: no unique answer
            }
            // The KKT conditions by hand at the dense solution: each
            // tight row holds, and 2 W (u - u^) + A' y = 0.
            for row in &rows {
                assert!(row.excess(&d.0).abs() < 1e-9, "{}", row.excess(&d.0));
            }
            let mut grad: Vec<[f64; 2]> = (0..n)
                .map(|k| {
                    let g = |c: usize| 2.0 * w[k] * (d.0[k][c] - asked[k][c]);
                    [g(0), g(1)]
                })
                .collect();
            for (row, y) in rows.iter().zip(&d.1) {
                for (k, a) in row.terms() {
                    grad[*k][0] += a[0] * y;
                    grad[*k][1] += a[1] * y;
                }
            }
            for g in grad.iter().flatten() {
                assert!(g.abs() < 1e-9, "stationarity {g}");
            }
            for (a, b) in d.0.iter().flatten().zip(s.0.iter().flatten()) {
                worst = worst.max((a - b).abs());
            }
            for (a, b) in d.1.iter().zip(&s.1) {
                worst_y = worst_y.max((a - b).abs() / a.abs().max(1.0));
            }
        }
        // Measured 2.2e-8 m/s and 2.5e-6 (ill-conditioned draws).
        assert!(worst < 5e-8 && worst_y < 5e-6, "{worst} m/s, {worst_y}");
    }

    #[test]
    fn every_method_finds_the_interior_points_solution() {
        let c = SafetyConfig {
            max_speed_mps: 0.05,
            ..hand()
        };
        let methods = [
            QpMethod::Groups,
            QpMethod::Dual { warm: false },
            QpMethod::Dual { warm: true },
        ];
        let (mut largest, mut active_set, mut worst) = (0, 0, 0.0f64);
        for (seed, n) in [(1u64, 6usize), (2, 12), (3, 24), (4, 60)] {
            let mut driver = SafetyFilter::new(c).unwrap();
            let frames = crowd_frames(&mut driver, n, seed, 30);
            let mut reference = SafetyFilter::new(c).unwrap().with_method(QpMethod::Whole);
            let mut others: Vec<SafetyFilter> = methods
                .iter()
                .map(|&m| SafetyFilter::new(c).unwrap().with_method(m))
                .collect();
            for bodies in &frames {
                let want = reference.apply(bodies);
                for f in &mut others {
                    let got = f.apply(bodies);
                    for (g, w) in got.iter().zip(&want) {
                        // omega = n . u / d: 1/d = 50 times u's error.
                        let e = (g.linear - w.linear)
                            .abs()
                            .max(c.projection_m * (g.angular - w.angular).abs());
                        worst = worst.max(e);
                        assert!(e < 1e-3, "{:?}, {n} robots: {g:?} against {w:?}", f.method);
                        assert_eq!(g.deadlock, w.deadlock);
                    }
                    let st = f.last_stats();
                    largest = largest.max(st.largest);
                    active_set += st.active_set_solves;
                }
            }
        }
        assert!(largest >= 10, "no large group: a weak test");
        assert!(
            active_set > 0,
            "the active-set method never ran: a weak test"
        );
        eprintln!("worst difference {worst:e} m/s, largest group {largest}, {active_set} active-set solves");
    }

    /// Two binding pairs far apart are two QPs of two robots, and a robot
    /// alone is in none.
    #[test]
    fn pairs_far_apart_are_solved_apart() {
        let c = hand();
        let half_pi = std::f64::consts::FRAC_PI_2;
        // Two head-on pairs 0.2 m apart (binding), 5 m from each other,
        // and a robot driving alone.
        let bodies = [
            body(0.0, 0.0, -half_pi, 0.1),
            body(0.2, 0.0, half_pi, 0.1),
            body(5.0, 0.0, -half_pi, 0.1),
            body(5.2, 0.0, half_pi, 0.1),
            body(0.0, 5.0, 0.0, 0.1),
        ];
        for method in [QpMethod::Groups, QpMethod::Dual { warm: true }] {
            let mut f = SafetyFilter::new(c).unwrap().with_method(method);
            let out = f.apply(&bodies);
            let st = f.last_stats();
            // Three groups (the two pairs and the robot alone), two solved.
            assert_eq!((st.groups, st.solved, st.largest), (3, 2, 2), "{method:?}");
            assert_eq!((out[4].linear, out[4].angular), (0.1, 0.0));
            // Each pair's solution is the same (the pairs are the same up
            // to a shift), and brakes both robots.
            for k in 0..2 {
                assert!((out[k].linear - out[k + 2].linear).abs() < 1e-9);
                assert!(out[k].linear < 0.1);
            }
        }
        let mut whole = SafetyFilter::new(c).unwrap().with_method(QpMethod::Whole);
        whole.apply(&bodies);
        assert_eq!(whole.last_stats().largest, 5);
    }

    /// Beyond the binding reach no pair's row can bind, and just inside it
    /// one can (by the row's own inequality, at the widest distance and
    /// the fastest speeds).
    #[test]
    fn no_row_binds_beyond_the_binding_reach() {
        for (gamma, widest, speeds) in [(1000.0, 0.17, 0.4), (10.0, 0.3, 4.0), (1e5, 0.15, 0.06)] {
            let reach = binding_reach(gamma, widest, speeds);
            let can_bind = |r: f64| {
                let h = r * r - widest * widest;
                2.0 * r * speeds >= gamma * h * h * h
            };
            assert!(
                can_bind(reach * (1.0 - 1e-9)),
                "{gamma} {widest} {speeds}: {reach}"
            );
            for k in 0..1000 {
                let r = reach * (1.0 + 1e-9) + k as f64 * 0.01;
                assert!(!can_bind(r), "binds at {r} beyond {reach}");
            }
        }
    }
}
