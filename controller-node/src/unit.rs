//! One camera's control unit as a node's pure step (several cameras with
//! partial views, Aranda et al., IEEE T-RO 31(4), 2015): a frame of its
//! camera in, one [`UnitMotion`] per robot it sees out.
//!
//! Per frame: the unit rectifies its image with its own landmarks (its
//! [`RectificationMode`]; metric, so that its floor and the template share
//! their scale), takes each robot's point and its heading from its front
//! point (from the frame's `+x` axis, counter-clockwise), places the
//! robots by [`unit_motions`] (the least-squares rotation of the
//! template's points of the robots seen onto them) and gives each robot
//! its vector in the robot's own frame, stamped with the frame's capture
//! time and valid for [`UnitConfig::valid_for_s`]. A robot seen without a
//! front point gets no vector (its frame is unknown: it is listed, and
//! the agent's watchdog stops it if no other unit drives it); the
//! template is the target formation ([`Target`]), metric.
//!
//! With the safety filter on ([`ControlUnit::with_safety`]) the unit runs
//! it on the robots its camera sees (it steers them round each other and
//! has the ones with less to go give way, as the centralised controller's
//! does; module docs of [`crate::safety`]), and each vector also lists the
//! robots the unit saw near its robot, in that robot's frame, with their
//! headings and their places ([`protocol::Neighbour`]). The guarantee is
//! the agent's: it runs the filter again on its own whole command (the
//! law of the sum of its units' vectors, which no unit knows), each
//! neighbour an obstacle (`robot_agent::avoid`).
//!
//! **Scale-free** ([`UnitConfig::scale_free`]; Aranda et al., IEEE TCST
//! 27(4), 2019): the unit fits a similarity instead
//! ([`crate::multicam::unit_motions_scale_free`]), so the formation's
//! size is free and its landmarks need only their shape (their size,
//! which the unit is not told, is its unit of length); its vectors are
//! in that unit, and each
//! tells the robot its distances, in those units, to robots the unit sees
//! ([`protocol::ScaleRef`]): first those another unit also drives (from
//! the peers' views), then the nearest. The robot rescales its units'
//! vectors to one another's by those distances' ratios. Told its robots'
//! markers' front offset ([`UnitConfig::marker_front_m`]), the unit takes
//! metres from the front points it sees, and with the safety settings
//! ([`ControlUnit::with_safety`]) lists each robot's neighbours in
//! metres for the agents' floor; it runs no filter of its own. Without
//! the markers it has no metres, and `with_safety` refuses.
//!
//! The robot's side (the sum and the law) is `robot_agent::combine`.

use std::collections::BTreeMap;

use protocol::{
    law, law_inverse, ControllerDetail, Counters, ImagePoints, MotionGains, Neighbour, NodeDetail,
    NodeStatus, RobotId, Role, ScaleRef, UnitMotion, UnitStatus, MAX_NEIGHBOURS, MAX_SCALE_REFS,
};
use thiserror::Error;

use crate::control::Target;
use crate::error::LandmarkProblem;
use crate::geometry::{wrap_angle, RectifiedPoint};
use crate::multicam::{unit_motions, unit_motions_scale_free, SeenRobot, UnitError, UnitOutput};
use crate::rectify::RectificationMode;
use crate::safety::{Body, SafetyConfig, SafetyError, SafetyFilter};

/// Views kept of each other unit: enough for a few frames of a faster
/// unit to come ahead of this one's.
const PEER_VIEWS_KEPT: usize = 8;

/// A unit's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitConfig {
    /// Its camera: the frames it takes (`camera/<id>/points`) and the
    /// vectors' key (`robot/<r>/motion/<id>`).
    pub camera: String,
    /// How its camera's image is rectified (its own landmarks).
    pub rectification: RectificationMode,
    /// How long a vector counts after its frame was taken, seconds.
    pub valid_for_s: f64,
    /// The scale-free mode (Aranda et al., IEEE TCST 27(4), 2019;
    /// module docs): the formation's size is free and the unit's frame
    /// needs no scale.
    pub scale_free: bool,
    /// The scale-free mode's floor on the formation's size, times the
    /// template's (0 for none; [`unit_motions_scale_free`]).
    pub min_scale: f64,
    /// The least time, seconds, between two changes of the robots the
    /// unit drives (its set `S^c_j`; 0: each frame's view): a robot that
    /// comes into view joins once the set has held this long; one that
    /// leaves the view leaves at once (nobody drives what it cannot see).
    /// Switching views converge when each lasts long enough (Aranda et
    /// al., TCST 2019, Proposition 1: an average dwell time).
    pub dwell_s: f64,
    /// The scale-free mode: how far, metres, a robot's marker's front
    /// point is ahead of its centre. The unit then takes its length unit
    /// in metres from the robots' front points (the median over those
    /// seen), and its vectors list each robot's neighbours in metres, for
    /// the agents' safety floor ([`ControlUnit::with_safety`]); its fit
    /// does not use it.
    pub marker_front_m: Option<f64>,
}

/// Why a frame gave no vectors.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UnitFrameError {
    /// The frame is another camera's.
    #[error("a frame of camera {got} reached the unit of camera {want}")]
    OtherCamera {
        /// Its camera.
        got: String,
        /// The unit's.
        want: String,
    },
    /// The frame is not newer than the last one.
    #[error("frame {got} is not newer than frame {last}")]
    OutOfOrder {
        /// Its number.
        got: u64,
        /// The last one taken.
        last: u64,
    },
    /// The unit's landmarks do not rectify the image.
    #[error("the unit's landmarks: {0}")]
    Landmarks(#[from] LandmarkProblem),
    /// The robots seen cannot be placed.
    #[error(transparent)]
    Unit(#[from] UnitError),
}

/// Why a unit cannot run the safety filter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UnitSafetyError {
    /// A setting of the filter.
    #[error(transparent)]
    Safety(#[from] SafetyError),
    /// The unit is scale-free and not told its robots' markers: it has no
    /// metres.
    #[error("the safety filter works in metres and a scale-free unit has none: give the markers' front offset (--marker-front-m), turn the filter off (safety.enabled = false) or give the landmarks' size (rectification.size_m)")]
    ScaleFree,
}

/// What one frame gave.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitFrame {
    /// One vector per robot seen with its heading and in the template.
    pub motions: Vec<UnitMotion>,
    /// The unit's placement (desired points on its frame, the rotation,
    /// its cost `V_j`).
    pub output: UnitOutput,
    /// The robots it saw (with or without a heading), in the order seen.
    pub seen: Vec<RobotId>,
    /// Those seen without a front point: placed, not driven.
    pub no_heading: Vec<RobotId>,
}

impl UnitFrame {
    /// What the unit says of this frame (`unit/<cam>/status`): the robots
    /// seen and driven, ascending, and its cost `V_j`.
    pub fn status(&self, p: &ImagePoints) -> UnitStatus {
        let mut seen = self.seen.clone();
        seen.sort_unstable();
        seen.dedup();
        let mut driven: Vec<RobotId> = self.motions.iter().map(|m| m.robot_id).collect();
        driven.sort_unstable();
        driven.dedup();
        UnitStatus {
            camera_id: p.camera_id.clone(),
            frame: p.frame,
            stamp_s: p.capture_time_s,
            seen,
            driven,
            cost_m2: self.output.cost,
        }
    }
}

/// What the unit says of frame `p` (`unit/<cam>/status`), given what it
/// made of it: [`UnitFrame::status`] for a frame it used; for a frame of
/// its camera it could not use (a landmark unseen, too few robots), a
/// view that saw and drove nobody, cost 0, so that in lockstep no agent
/// waits for its vectors; nothing for another camera's frame or one out
/// of order (not its frame to speak of).
pub fn view_of(p: &ImagePoints, made: &Result<UnitFrame, UnitFrameError>) -> Option<UnitStatus> {
    match made {
        Ok(f) => Some(f.status(p)),
        Err(UnitFrameError::OtherCamera { .. } | UnitFrameError::OutOfOrder { .. }) => None,
        Err(_) => Some(UnitStatus {
            camera_id: p.camera_id.clone(),
            frame: p.frame,
            stamp_s: p.capture_time_s,
            seen: Vec::new(),
            driven: Vec::new(),
            cost_m2: 0.0,
        }),
    }
}

/// One camera's control unit.
#[derive(Debug, Clone)]
pub struct ControlUnit {
    config: UnitConfig,
    template: BTreeMap<RobotId, RectifiedPoint>,
    last_frame: Option<u64>,
    counters: Counters,
    frames: u64,
    frame_errors: u64,
    problem: Option<String>,
    // The safety filter on the robots its camera sees, and the agents' law
    // gains it predicts their motion by.
    safety: Option<(SafetyFilter, MotionGains)>,
    filtered: u64,
    // The other units' last few views: when each was taken, and the
    // robots it drove, oldest first.
    peers: BTreeMap<String, std::collections::VecDeque<(f64, Vec<RobotId>)>>,
    // With the safety filter on: how far from a robot the others it is
    // told of may be, metres.
    neighbour_reach_m: Option<f64>,
    // The last frame's robots held back by its filter, and by whom.
    held: Vec<(RobotId, RobotId)>,
    // The stall test: its cost's best, since when, and the stalls so far.
    best_cost: f64,
    best_at_s: f64,
    stalled_since_s: Option<f64>,
    stalls: u64,
    // The dwell time: the robots it drives, since when.
    controlled: std::collections::BTreeSet<RobotId>,
    controlled_since_s: f64,
}

/// A unit has stalled when its cost `V_j` has not fallen below this
/// fraction of its best for [`UNIT_STALL_S`] while some robot it drives is
/// farther than [`UNIT_STALL_FAR_M`] from its place (as the centralised
/// controller's stall test, `crate::control::STALL_PROGRESS`).
pub const UNIT_STALL_PROGRESS: f64 = 0.9;

/// How long without progress makes a stall, seconds.
pub const UNIT_STALL_S: f64 = 20.0;

/// A robot this far from its place, metres, is not there yet.
pub const UNIT_STALL_FAR_M: f64 = 0.02;

/// The least margin a unit's safety filter keeps between two rims, metres
/// ([`ControlUnit::with_safety`]).
pub const UNIT_LEAST_MARGIN_M: f64 = 0.02;

/// The least look-ahead of a unit's safety filter, metres
/// ([`ControlUnit::with_safety`]).
pub const UNIT_LEAST_PROJECTION_M: f64 = 0.02;

impl ControlUnit {
    /// A unit placing its robots on `target`'s formation.
    pub fn new(config: UnitConfig, target: &Target) -> Self {
        Self {
            config,
            template: target.robots().iter().map(|r| (r.id, r.point)).collect(),
            last_frame: None,
            counters: Counters::default(),
            frames: 0,
            frame_errors: 0,
            problem: None,
            safety: None,
            filtered: 0,
            peers: BTreeMap::new(),
            neighbour_reach_m: None,
            held: Vec::new(),
            best_cost: f64::NAN,
            best_at_s: f64::NAN,
            stalled_since_s: None,
            stalls: 0,
            controlled: Default::default(),
            controlled_since_s: f64::NEG_INFINITY,
        }
    }

    /// Another unit's view of a frame (`unit/<cam>/status`): which robots
    /// it drives, so that the safety filter counts a shared robot's other
    /// vectors. Its own views are ignored; an older one than the last of
    /// that unit too.
    pub fn on_peer_view(&mut self, v: &UnitStatus) {
        if v.camera_id == self.config.camera || !v.stamp_s.is_finite() {
            return;
        }
        let views = self.peers.entry(v.camera_id.clone()).or_default();
        if views.back().is_some_and(|(t, _)| *t >= v.stamp_s) {
            return;
        }
        views.push_back((v.stamp_s, v.driven.clone()));
        while views.len() > PEER_VIEWS_KEPT {
            views.pop_front();
        }
    }

    // How many units drive robot `id` in the frame taken at `now_s`: this
    // one and the others whose last view taken before it (and within a
    // vector's validity) drove it. Before it, not the newest heard: in
    // lockstep every unit's frame k is taken at the same time, and over
    // processes a faster unit's view of frame k may come before or after
    // this unit's frame k, while its view of frame k - 1 went out before
    // the world could step to frame k: so the count, and the run, are the
    // same as in one process (which hands every view of frame k to the
    // units after they all placed it), whatever the order.
    fn drivers(&self, id: RobotId, now_s: f64) -> f64 {
        let others = self
            .peers
            .values()
            .filter_map(|views| views.iter().rev().find(|(t, _)| *t < now_s))
            .filter(|(t, driven)| now_s - t <= self.config.valid_for_s && driven.contains(&id))
            .count();
        (1 + others) as f64
    }

    /// The same unit running the safety filter ([`crate::safety`]) on the
    /// robots its camera sees, in its own floor frame: each driven robot's
    /// vector is what the agents' law (`gains`, theirs) makes of it; the
    /// robots seen without a heading are obstacles; the arena's walls are
    /// left out (its floor is its own landmarks' frame). A vector the filter
    /// changed is replaced by one the law turns into the filtered command
    /// ([`protocol::law_inverse`]). What a shared robot does is the law
    /// of the sum of its units' vectors, which no one unit knows: each
    /// unit filters as if its vector were the robot's whole command (not a
    /// guarantee: the agents' filter is, `robot_agent::avoid`). Each
    /// vector then lists the robots seen within
    /// [`SafetyConfig::neighbour_reach_m`] of its robot (over the vector's
    /// validity), nearest first, at most [`MAX_NEIGHBOURS`].
    ///
    /// The unit's margin and look-ahead are at least [`UNIT_LEAST_MARGIN_M`]
    /// and [`UNIT_LEAST_PROJECTION_M`], above the centralised filter's
    /// defaults: the agents filter again at the floor on their own
    /// commands, and a unit steering its pairs to that same floor leaves
    /// the agents' rows binding where its prediction of their commands is
    /// off (over 100 random several-camera starts: 92 converged with the
    /// unit at the controller's defaults, 99 with 2 cm, docs/SIMULATION.md).
    pub fn with_safety(
        mut self,
        config: SafetyConfig,
        gains: MotionGains,
    ) -> Result<Self, UnitSafetyError> {
        if self.config.scale_free {
            // No filter of its own (it would have to predict the agents'
            // speeds in metres from vectors in its own unit): only the
            // neighbours, in metres from the markers, for the agents'.
            if !self.config.marker_front_m.is_some_and(|m| m > 0.0) {
                return Err(UnitSafetyError::ScaleFree);
            }
            self.neighbour_reach_m = Some(config.neighbour_reach_m(self.config.valid_for_s));
            return Ok(self);
        }
        // Its floor is its own landmarks' frame, not the arena's: no walls.
        let config = SafetyConfig {
            arena_m: None,
            margin_m: config.margin_m.max(UNIT_LEAST_MARGIN_M),
            projection_m: config.projection_m.max(UNIT_LEAST_PROJECTION_M),
            ..config
        };
        self.neighbour_reach_m = Some(config.neighbour_reach_m(self.config.valid_for_s));
        self.safety = Some((SafetyFilter::new(config)?, gains));
        Ok(self)
    }

    /// Vectors the safety filter changed so far.
    pub fn filtered(&self) -> u64 {
        self.filtered
    }

    /// Its settings.
    pub fn config(&self) -> &UnitConfig {
        &self.config
    }

    /// Frames received, refused, and vectors sent.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// One frame of its camera: the vectors to send (module docs).
    pub fn on_points(&mut self, p: &ImagePoints) -> Result<UnitFrame, UnitFrameError> {
        self.counters.received += 1;
        let out = self.frame(p);
        match &out {
            Ok(f) => {
                self.counters.sent += f.motions.len() as u64;
                self.frames += 1;
                self.problem = None;
                self.stall_test(f, p.capture_time_s);
            }
            Err(e) => {
                self.counters.dropped += 1;
                if !matches!(
                    e,
                    UnitFrameError::OtherCamera { .. } | UnitFrameError::OutOfOrder { .. }
                ) {
                    self.frame_errors += 1;
                }
                self.problem = Some(e.to_string());
            }
        }
        out
    }

    /// A message that did not decode.
    pub fn on_invalid(&mut self) {
        self.counters.received += 1;
        self.counters.invalid += 1;
    }

    /// Its status (`node/controller/<camera>/status`): the counters, the
    /// frames placed and those it could not use, why the last one failed.
    pub fn status(&self, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::Controller,
            id: self.config.camera.clone(),
            counters: self.counters,
            detail: NodeDetail::Controller(ControllerDetail {
                frames: self.frames,
                frame_errors: self.frame_errors,
                offline_agents: 0,
                stalls: self.stalls,
                stalled: self.stalled_since_s.is_some(),
            }),
            problem: self.problem.clone(),
            final_report,
        }
    }

    // The safety filter's vectors for the robots whose vector it changed
    // (`all`: the first `driven` with a heading, then those without).
    fn filter(
        &mut self,
        all: &[SeenRobot],
        driven: usize,
        output: &UnitOutput,
        now_s: f64,
    ) -> BTreeMap<RobotId, [f64; 2]> {
        if self.safety.is_none() {
            return BTreeMap::new();
        }
        let shares: BTreeMap<RobotId, f64> = all
            .iter()
            .map(|r| (r.id, self.drivers(r.id, now_s)))
            .collect();
        let Some((filter, gains)) = self.safety.as_mut() else {
            return BTreeMap::new();
        };
        let placed: BTreeMap<RobotId, ([f64; 2], RectifiedPoint)> = output
            .motions
            .iter()
            .zip(&output.desired)
            .map(|(m, d)| (m.id, ([m.ahead, m.left], *d)))
            .collect();
        // In id order, so that each robot keeps its place in the filter
        // from frame to frame.
        let mut order: Vec<usize> = (0..all.len()).collect();
        order.sort_by_key(|&k| all[k].id);
        let (bodies, reversed): (Vec<Body>, Vec<bool>) = order
            .iter()
            .map(|&k| {
                let r = &all[k];
                let plan = placed.get(&r.id);
                // A robot n units drive moves by the sum of n vectors:
                // taken as n times this one's.
                let n = shares[&r.id];
                let command = plan
                    .filter(|_| k < driven)
                    .map(|(m, _)| law([n * m[0], n * m[1]], *gains));
                let (linear, angular) = command.unwrap_or((0.0, 0.0));
                let goal = plan.map(|(_, d)| [d.x, d.y]);
                // A robot the law drives backwards (T-RO 2015's law does,
                // to any place behind it) is the same robot turned round
                // driving forwards: so taken, the filter's point ahead of
                // it is where it goes, behind its centre, and not its nose
                // swinging into a neighbour as it turns (two robots backing
                // apart held each other there, each nose turning into the
                // other's point).
                let back = linear < 0.0;
                let turn = if back { std::f64::consts::PI } else { 0.0 };
                let body = Body {
                    x: r.point.x,
                    y: r.point.y,
                    // The filter's headings are from +y.
                    heading: (k < driven).then_some(r.heading - std::f64::consts::FRAC_PI_2 + turn),
                    linear: if back { -linear } else { linear },
                    angular,
                    moving: command.is_some(),
                    drift: [0.0, 0.0],
                    to_go_m: goal.map_or(0.0, |g| (g[0] - r.point.x).hypot(g[1] - r.point.y)),
                    goal,
                };
                (body, back)
            })
            .unzip();
        let out = filter.apply(&bodies);
        let mut changed = BTreeMap::new();
        self.held.clear();
        for (((&k, b), mut f), back) in order.iter().zip(&bodies).zip(out).zip(reversed) {
            if !b.moving {
                continue;
            }
            // A robot turned round for the filter: its speeds back.
            let sign = if back { -1.0 } else { 1.0 };
            f.linear *= sign;
            if let Some(by) = f.held_by {
                self.held.push((all[k].id, all[order[by]].id));
            }
            let (v, w) = filter.config().saturate(sign * b.linear, b.angular);
            if (f.linear - v).abs() > 1e-12 || (f.angular - w).abs() > 1e-12 {
                // This unit's share of the filtered command.
                let n = shares[&all[k].id];
                let m = law_inverse(f.linear, f.angular, *gains);
                changed.insert(all[k].id, [m[0] / n, m[1] / n]);
            }
        }
        self.filtered += changed.len() as u64;
        changed
    }

    // The stall test of a frame it used (the constants' docs): while
    // stalled, its status's problem says since when and who holds whom.
    fn stall_test(&mut self, f: &UnitFrame, now_s: f64) {
        let cost = f.output.cost;
        let far = f
            .output
            .motions
            .iter()
            .any(|m| m.ahead.hypot(m.left) > UNIT_STALL_FAR_M);
        if !far || !cost.is_finite() || !now_s.is_finite() {
            self.best_cost = f64::NAN;
            self.stalled_since_s = None;
            return;
        }
        if !(cost >= UNIT_STALL_PROGRESS * self.best_cost) {
            self.best_cost = cost;
            self.best_at_s = now_s;
        }
        if now_s - self.best_at_s < UNIT_STALL_S {
            self.stalled_since_s = None;
            return;
        }
        if self.stalled_since_s.is_none() {
            self.stalls += 1;
            self.stalled_since_s = Some(self.best_at_s);
        }
        let held: Vec<String> = self
            .held
            .iter()
            .map(|(r, by)| format!("robot {r} held by robot {by}"))
            .collect();
        self.problem = Some(format!(
            "stalled: V = {cost:.4} m^2 has not fallen below {UNIT_STALL_PROGRESS} of its best for {:.0} s{}",
            now_s - self.best_at_s,
            if held.is_empty() {
                String::new()
            } else {
                format!(" ({})", held.join(", "))
            }
        ));
    }

    // The dwell time ([`UnitConfig::dwell_s`]): the robots it drives after
    // this frame's view `seen` at `now_s`.
    fn dwell(&mut self, seen: &[RobotId], now_s: f64) -> std::collections::BTreeSet<RobotId> {
        let seen: std::collections::BTreeSet<RobotId> = seen.iter().copied().collect();
        let before = self.controlled.len();
        self.controlled.retain(|r| seen.contains(r));
        let mut changed = self.controlled.len() != before;
        let held = now_s - self.controlled_since_s >= self.config.dwell_s;
        if self.controlled.is_empty() || (held && !changed) {
            let n = self.controlled.len();
            self.controlled.extend(seen.iter().copied());
            changed |= self.controlled.len() != n;
        }
        if changed {
            self.controlled_since_s = now_s;
        }
        self.controlled.clone()
    }

    // The scale-free mode: robot `all[i]`'s distances to the others seen,
    // on the unit's frame (its own unit of length), for the robot to
    // rescale this unit's vector to its other units' by (module docs).
    // The robots that another unit also drives come first (two units
    // that share a robot share another, the paper's TC3, which is the
    // one both tell it of), then the nearest; at most [`MAX_SCALE_REFS`].
    fn scale_refs(&self, all: &[SeenRobot], i: usize, now_s: f64) -> Vec<ScaleRef> {
        if !self.config.scale_free {
            return Vec::new();
        }
        let me = &all[i];
        let mut refs: Vec<(bool, f64, RobotId)> = all
            .iter()
            .filter(|r| r.id != me.id)
            .map(|r| {
                let d = (r.point.x - me.point.x).hypot(r.point.y - me.point.y);
                (self.drivers(r.id, now_s) < 2.0, d, r.id)
            })
            .filter(|(_, d, _)| *d > 0.0 && d.is_finite())
            .collect();
        refs.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        refs.into_iter()
            .take(MAX_SCALE_REFS)
            .map(|(_, distance, robot_id)| ScaleRef { robot_id, distance })
            .collect()
    }

    // Robot `all[i]`'s neighbours in its own frame (module docs).
    fn neighbours(
        &self,
        all: &[SeenRobot],
        driven: usize,
        i: usize,
        goals: &BTreeMap<RobotId, RectifiedPoint>,
        per_metre: f64,
    ) -> Vec<Neighbour> {
        let Some(reach) = self.neighbour_reach_m else {
            return Vec::new();
        };
        if !(per_metre > 0.0 && per_metre.is_finite()) {
            return Vec::new();
        }
        let me = &all[i];
        let (hs, hc) = me.heading.sin_cos();
        // In metres: its frame's units over `per_metre`.
        let local = |x: f64, y: f64| {
            let (dx, dy) = ((x - me.point.x) / per_metre, (y - me.point.y) / per_metre);
            [dx * hc + dy * hs, -dx * hs + dy * hc]
        };
        let mut near: Vec<(f64, Neighbour)> = all
            .iter()
            .enumerate()
            .filter(|&(k, r)| k != i && r.id != me.id)
            .filter_map(|(k, r)| {
                let d = (r.point.x - me.point.x).hypot(r.point.y - me.point.y) / per_metre;
                let [ahead_m, left_m] = local(r.point.x, r.point.y);
                (d <= reach).then(|| {
                    (
                        d,
                        Neighbour {
                            robot_id: r.id,
                            ahead_m,
                            left_m,
                            heading_rad: (k < driven).then(|| wrap_angle(r.heading - me.heading)),
                            goal_m: goals.get(&r.id).map(|g| local(g.x, g.y)),
                        },
                    )
                })
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.robot_id.cmp(&b.1.robot_id)));
        near.into_iter()
            .take(MAX_NEIGHBOURS)
            .map(|(_, n)| n)
            .collect()
    }

    fn frame(&mut self, p: &ImagePoints) -> Result<UnitFrame, UnitFrameError> {
        if p.camera_id != self.config.camera {
            return Err(UnitFrameError::OtherCamera {
                got: p.camera_id.clone(),
                want: self.config.camera.clone(),
            });
        }
        if let Some(last) = self.last_frame.filter(|l| p.frame <= *l) {
            return Err(UnitFrameError::OutOfOrder { got: p.frame, last });
        }
        self.last_frame = Some(p.frame);
        let obs = &p.observations;
        let rect = self
            .config
            .rectification
            .rectify(&obs.landmarks, obs.image_size)?;
        let mut seen = Vec::new();
        let mut placed = Vec::new();
        let mut no_heading = Vec::new();
        // The front points' offsets on the frame (the scale-free mode's
        // metres).
        let mut fronts = Vec::new();
        for r in &obs.robots {
            seen.push(r.id);
            let Some(point) = rect.rectify(r.pixel) else {
                continue;
            };
            let heading = r.front.and_then(|f| rect.rectify(f)).and_then(|f| {
                let (dx, dy) = (f.x - point.x, f.y - point.y);
                fronts.push(dx.hypot(dy));
                (dx != 0.0 || dy != 0.0).then(|| dy.atan2(dx))
            });
            match heading {
                Some(heading) => placed.push(SeenRobot {
                    id: r.id,
                    point,
                    heading,
                }),
                None => no_heading.push((r.id, point)),
            }
        }
        // Its units per metre: 1 in the metric mode; from the markers in
        // the scale-free mode (NaN without them: no neighbours).
        let per_metre = match (self.config.scale_free, self.config.marker_front_m) {
            (false, _) => 1.0,
            (true, Some(m)) if !fronts.is_empty() => {
                fronts.sort_by(f64::total_cmp);
                fronts[fronts.len() / 2] / m
            }
            (true, _) => f64::NAN,
        };
        if self.config.dwell_s > 0.0 {
            let kept = self.dwell(&seen, p.capture_time_s);
            placed.retain(|r| kept.contains(&r.id));
            no_heading.retain(|r| kept.contains(&r.0));
        }
        // The robots without a heading still place the others (they are
        // part of the view's formation); they get no vector.
        let mut all = placed.clone();
        all.extend(no_heading.iter().map(|&(id, point)| SeenRobot {
            id,
            point,
            heading: 0.0,
        }));
        let output = if self.config.scale_free {
            unit_motions_scale_free(&all, &self.template, self.config.min_scale)?
        } else {
            unit_motions(&all, &self.template)?
        };
        let safe = self.filter(&all, placed.len(), &output, p.capture_time_s);
        let goals: BTreeMap<RobotId, RectifiedPoint> = output
            .motions
            .iter()
            .zip(&output.desired)
            .map(|(m, d)| (m.id, *d))
            .collect();
        let motions = output
            .motions
            .iter()
            .filter_map(|m| Some((m, placed.iter().position(|s| s.id == m.id)?)))
            .map(|(m, i)| {
                let [ahead, left] = safe.get(&m.id).copied().unwrap_or([m.ahead, m.left]);
                let neighbours = self.neighbours(&all, placed.len(), i, &goals, per_metre);
                let scale_refs = self.scale_refs(&all, i, p.capture_time_s);
                UnitMotion {
                    robot_id: m.id,
                    frame: p.frame,
                    stamp_s: p.capture_time_s,
                    valid_for_s: self.config.valid_for_s,
                    ahead_m: ahead,
                    left_m: left,
                    camera_id: self.config.camera.clone(),
                    scale_refs,
                    neighbours,
                }
            })
            .collect();
        Ok(UnitFrame {
            motions,
            output,
            seen,
            no_heading: no_heading.into_iter().map(|(id, _)| id).collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rectify::{RectangleLayout, RectangleMethod};
    use protocol::{
        ImageObservations, ImageSize, LandmarkObservation, PixelPoint, RobotObservation,
    };

    /// Landmarks 0..4 at pixels (100, 100), (300, 100), (300, 300),
    /// (100, 300) on a 1 m square: the rectified point of pixel (u, v) is
    /// ((u - 100) / 200, (v - 100) / 200).
    fn frame(robots: Vec<RobotObservation>) -> ImageObservations {
        ImageObservations {
            image_size: ImageSize::new(400, 400),
            robots,
            landmarks: [
                (100.0, 100.0),
                (300.0, 100.0),
                (300.0, 300.0),
                (100.0, 300.0),
            ]
            .iter()
            .enumerate()
            .map(|(i, &(u, v))| LandmarkObservation {
                id: i as u32,
                pixel: PixelPoint::new(u, v),
            })
            .collect(),
        }
    }

    fn robot(id: RobotId, at: (f64, f64), front: Option<(f64, f64)>) -> RobotObservation {
        RobotObservation {
            id,
            pixel: PixelPoint::new(at.0, at.1),
            front: front.map(|f| PixelPoint::new(f.0, f.1)),
        }
    }

    /// Landmarks 0..4 on a 1 m square, by four points.
    fn square_metre() -> RectificationMode {
        RectificationMode::Rectangle {
            layout: RectangleLayout {
                ids: [0, 1, 2, 3],
                width: 1.0,
                height: 1.0,
            },
            method: RectangleMethod::FourPoint,
        }
    }

    fn unit() -> ControlUnit {
        let mode = square_metre();
        // The template: robot 1 at (0.2, 0.2), robot 2 at (0.6, 0.2).
        let target = Target::new(
            &frame(vec![
                robot(1, (140.0, 140.0), None),
                robot(2, (220.0, 140.0), None),
            ]),
            &mode,
        )
        .unwrap();
        ControlUnit::new(
            UnitConfig {
                camera: "cam1".into(),
                rectification: mode,
                valid_for_s: 0.4,
                scale_free: false,
                min_scale: 0.0,
                dwell_s: 0.0,
                marker_front_m: None,
            },
            &target,
        )
    }

    fn points(camera: &str, frame_no: u64, obs: ImageObservations) -> ImagePoints {
        ImagePoints {
            camera_id: camera.into(),
            frame: frame_no,
            capture_time_s: 12.5,
            observations: obs,
        }
    }

    /// By hand: robot 1 at (0.2, 0.5) heading +x, robot 2 at (0.6, 0.7)
    /// heading +y; the template's (0.2, 0.2), (0.6, 0.2) about its
    /// centroid are (-0.2, 0), (0.2, 0), the robots' about theirs (0.4,
    /// 0.6) are (-0.2, -0.1), (0.2, 0.1): the rotation atan2(0.04, 0.08) =
    /// 0.46365, robot 1's place (0.4 - 0.2 cos, 0.6 - 0.2 sin) = (0.221115,
    /// 0.510557): its vector (0.021115, 0.010557), ahead and left as it
    /// faces +x; robot 2's the opposite, which facing +y is 0.010557 back
    /// and 0.021115 to the left. Robot 3, not in the template and without
    /// a front point, is seen and gets nothing.
    #[test]
    fn a_frame_gives_each_robot_its_vector_in_its_own_frame() {
        let mut u = unit();
        let f = u
            .on_points(&points(
                "cam1",
                7,
                frame(vec![
                    robot(1, (140.0, 200.0), Some((150.0, 200.0))),
                    robot(2, (220.0, 240.0), Some((220.0, 250.0))),
                    robot(3, (250.0, 250.0), None),
                ]),
            ))
            .unwrap();
        assert_eq!(f.seen, vec![1, 2, 3]);
        assert_eq!(f.no_heading, vec![3]);
        assert!((f.output.rotation - 0.463_647_609).abs() < 1e-9);
        let m: Vec<(RobotId, f64, f64)> = f
            .motions
            .iter()
            .map(|m| (m.robot_id, m.ahead_m, m.left_m))
            .collect();
        let want = [(1, 0.021_115, 0.010_557), (2, -0.010_557, 0.021_115)];
        assert_eq!(m.len(), 2);
        for ((id, a, l), (wid, wa, wl)) in m.iter().zip(want) {
            assert_eq!(*id, wid);
            assert!((a - wa).abs() < 1e-6 && (l - wl).abs() < 1e-6, "{m:?}");
        }
        let first = &f.motions[0];
        assert_eq!(
            (
                first.frame,
                first.stamp_s,
                first.valid_for_s,
                first.camera_id.as_str()
            ),
            (7, 12.5, 0.4, "cam1")
        );
        assert_eq!((u.counters().received, u.counters().sent), (1, 2));
    }

    /// The scale-free unit by hand, on the last test's frame. Two robots
    /// always fit a similarity: both vectors are zero, the scale is the
    /// robots' 0.447214 apart over the template's 0.4. Robot 1 is 0.447214
    /// from robot 2 and 0.604152 from robot 3: its scale references,
    /// nearest first; robot 3 first once another unit drives it. The
    /// landmarks said to be 2 apart instead of 1 double every distance
    /// (the unit's length halves); the safety filter is refused (no
    /// metres).
    #[test]
    fn a_scale_free_unit_sends_its_robots_distances_in_its_own_units() {
        let obs = frame(vec![
            robot(1, (140.0, 200.0), Some((150.0, 200.0))),
            robot(2, (220.0, 240.0), Some((220.0, 250.0))),
            robot(3, (250.0, 250.0), None),
        ]);
        let scale_free = |size: f64| {
            let u = unit();
            let mode = RectificationMode::Rectangle {
                layout: RectangleLayout {
                    ids: [0, 1, 2, 3],
                    width: size,
                    height: size,
                },
                method: RectangleMethod::FourPoint,
            };
            ControlUnit {
                config: UnitConfig {
                    scale_free: true,
                    rectification: mode,
                    ..u.config.clone()
                },
                ..u
            }
        };
        let mut u = scale_free(1.0);
        let f = u.on_points(&points("cam1", 7, obs.clone())).unwrap();
        assert!((f.output.scale - 1.25f64.sqrt()).abs() < 1e-9);
        let refs = |m: &UnitMotion| -> Vec<(RobotId, f64)> {
            m.scale_refs
                .iter()
                .map(|r| (r.robot_id, r.distance))
                .collect()
        };
        for m in &f.motions {
            assert!(m.ahead_m.abs() < 1e-9 && m.left_m.abs() < 1e-9, "{m:?}");
        }
        let r = refs(&f.motions[0]);
        assert_eq!((r[0].0, r[1].0, r.len()), (2, 3, 2));
        assert!(
            (r[0].1 - 0.2f64.sqrt()).abs() < 1e-9 && (r[1].1 - 0.604_152).abs() < 1e-6,
            "{r:?}"
        );
        let mut two = scale_free(2.0);
        let g = two.on_points(&points("cam1", 7, obs.clone())).unwrap();
        let doubled = refs(&g.motions[0]);
        assert_eq!(doubled.len(), 2);
        for (a, b) in doubled.iter().zip(&r) {
            assert!(a.0 == b.0 && (a.1 - 2.0 * b.1).abs() < 1e-9, "{doubled:?}");
        }
        // Another unit drives robot 3: it comes first, from that unit's
        // view taken before this frame (12.5 s); one taken with it (in
        // lockstep, the same frame's, which may come before or after this
        // one over processes) is not counted yet.
        let peer = |camera: &str, stamp_s: f64| UnitStatus {
            camera_id: camera.into(),
            frame: 3,
            stamp_s,
            seen: vec![3],
            driven: vec![3],
            cost_m2: 0.0,
        };
        u.on_peer_view(&peer("cam2", 12.5));
        let f = u.on_points(&points("cam1", 8, obs.clone())).unwrap();
        assert_eq!(refs(&f.motions[0])[0].0, 2);
        u.on_peer_view(&peer("cam3", 12.4));
        let f = u.on_points(&points("cam1", 9, obs)).unwrap();
        assert_eq!(refs(&f.motions[0])[0].0, 3);
        assert_eq!(
            scale_free(1.0)
                .with_safety(SafetyConfig::default(), MotionGains::default())
                .err(),
            Some(UnitSafetyError::ScaleFree)
        );
    }

    /// Robots 1 and 2, 0.15 m apart and facing each other, that must
    /// cross to reach their places (the template has 1 on the right of
    /// 2), robot 3 0.4 m off, and (`far`) robot 4 without a front point
    /// 1.45 m off: the template, the frame, a unit's settings.
    fn crossing(far: bool) -> (Target, ImageObservations, UnitConfig) {
        let mode = square_metre();
        let px = |x: f64, y: f64| (100.0 + 200.0 * x, 100.0 + 200.0 * y);
        let mut template = vec![
            robot(1, px(0.6, 0.2), None),
            robot(2, px(0.2, 0.2), None),
            robot(3, px(0.4, 0.6), None),
        ];
        let mut now = vec![
            robot(1, px(0.45, 0.5), Some(px(0.5, 0.5))),
            robot(2, px(0.6, 0.5), Some(px(0.55, 0.5))),
            robot(3, px(0.5, 0.9), Some(px(0.5, 0.95))),
        ];
        if far {
            template.push(robot(4, px(1.4, 1.4), None));
            now.push(robot(4, px(1.5, 1.5), None));
        }
        let target = Target::new(&frame(template), &mode).unwrap();
        let config = UnitConfig {
            camera: "cam1".into(),
            rectification: mode,
            valid_for_s: 0.4,
            scale_free: false,
            min_scale: 0.0,
            dwell_s: 0.0,
            marker_front_m: None,
        };
        (target, frame(now), config)
    }

    /// A scale-free unit told its markers' front offset lists each robot's
    /// neighbours in metres. The front points are 10 px = 0.05 of the
    /// frame's unit from the centres (200 px per unit): told 0.05 m, one
    /// unit is a metre; told 0.1 m, two. Robot 2, (0.1, 0.05) from robot 1
    /// on the frame, is then (0.1, 0.05) m, then (0.2, 0.1) m away, ahead
    /// and to the left of robot 1 (facing +x). The unit filters nothing
    /// itself.
    #[test]
    fn a_scale_free_unit_takes_its_metres_from_the_markers() {
        let obs = frame(vec![
            robot(1, (140.0, 200.0), Some((150.0, 200.0))),
            robot(2, (160.0, 210.0), Some((160.0, 220.0))),
        ]);
        let with_markers = |front: f64| {
            let u = unit();
            let u = ControlUnit {
                config: UnitConfig {
                    scale_free: true,
                    marker_front_m: Some(front),
                    ..u.config.clone()
                },
                ..u
            };
            u.with_safety(SafetyConfig::default(), MotionGains::default())
                .expect("the agents' floor")
        };
        for (front, metres_per_unit) in [(0.05, 1.0), (0.1, 2.0)] {
            let mut u = with_markers(front);
            let f = u.on_points(&points("cam1", 1, obs.clone())).unwrap();
            let n = &f.motions[0].neighbours;
            assert_eq!(n.len(), 1, "{n:?}");
            assert_eq!(n[0].robot_id, 2);
            // Robot 1 faces +x: ahead = dx, left = dy.
            assert!((n[0].ahead_m - 0.1 * metres_per_unit).abs() < 1e-9, "{n:?}");
            assert!((n[0].left_m - 0.05 * metres_per_unit).abs() < 1e-9, "{n:?}");
            assert_eq!(u.filtered(), 0, "no filter of its own");
        }
    }

    /// The dwell time by hand (5 s): robots 1 and 2 seen at 0 s are driven
    /// at once; robot 3 comes into view at 1 s and joins at 5 s, when the
    /// set has held 5 s; robot 1 leaves the view at 5.5 s and the set at
    /// once; back at 6 s, it joins at 10.5 s. Without the dwell time each
    /// frame's view is driven.
    #[test]
    fn a_robot_joins_a_units_set_once_the_set_has_held_its_dwell_time() {
        let (target, all, config) = crossing(false);
        let at = |u: &mut ControlUnit, frame_no: u64, t: f64, ids: &[RobotId]| -> Vec<RobotId> {
            let mut obs = all.clone();
            obs.robots.retain(|r| ids.contains(&r.id));
            let f = u
                .on_points(&ImagePoints {
                    camera_id: "cam1".into(),
                    frame: frame_no,
                    capture_time_s: t,
                    observations: obs,
                })
                .unwrap();
            f.motions.iter().map(|m| m.robot_id).collect()
        };
        let mut u = ControlUnit::new(
            UnitConfig {
                dwell_s: 5.0,
                ..config.clone()
            },
            &target,
        );
        assert_eq!(at(&mut u, 1, 0.0, &[1, 2]), [1, 2]);
        assert_eq!(at(&mut u, 2, 1.0, &[1, 2, 3]), [1, 2]);
        assert_eq!(at(&mut u, 3, 4.9, &[1, 2, 3]), [1, 2]);
        assert_eq!(at(&mut u, 4, 5.0, &[1, 2, 3]), [1, 2, 3]);
        assert_eq!(at(&mut u, 5, 5.5, &[2, 3]), [2, 3]);
        assert_eq!(at(&mut u, 6, 6.0, &[1, 2, 3]), [2, 3]);
        assert_eq!(at(&mut u, 7, 10.4, &[1, 2, 3]), [2, 3]);
        assert_eq!(at(&mut u, 8, 10.5, &[1, 2, 3]), [1, 2, 3]);
        let mut free = ControlUnit::new(config, &target);
        assert_eq!(at(&mut free, 1, 0.0, &[1, 2]), [1, 2]);
        assert_eq!(at(&mut free, 2, 1.0, &[1, 2, 3]), [1, 2, 3]);
    }

    /// The unit's safety filter: robots 1 and 2, 0.15 m apart (rims
    /// 2 cm apart) and facing each other, must cross to reach the
    /// triangle (the template has 1 on the right of 2): unfiltered, robot
    /// 1's vector drives it at robot 2 at the agents' cap; filtered, the
    /// law of its vector closes on robot 2 slower, and the filter says it
    /// changed vectors. Robot 3, far from both, keeps its vector. Told by
    /// another unit's view that robot 1 is shared, the unit sends its
    /// share of the filtered command, half: twice that still closes slower.
    #[test]
    fn the_units_safety_filter_brakes_two_robots_closing_in() {
        let (target, now, config) = crossing(false);
        let now = || now.clone();
        let gains = MotionGains::default();
        // The unit keeps its margin and look-ahead at 2 cm at least
        // (`UNIT_LEAST_MARGIN_M`): distances of 0.15 and 0.17 m, which
        // bind at once at 0.15 m apart.
        let safety = SafetyConfig::default();
        let vectors = |u: &mut ControlUnit| -> BTreeMap<RobotId, [f64; 2]> {
            let f = u.on_points(&points("cam1", 1, now())).unwrap();
            f.motions
                .iter()
                .map(|m| (m.robot_id, [m.ahead_m, m.left_m]))
                .collect()
        };
        let free = vectors(&mut ControlUnit::new(config.clone(), &target));
        let mut guarded = ControlUnit::new(config.clone(), &target)
            .with_safety(safety, gains)
            .unwrap();
        let safe = vectors(&mut guarded);
        let (v_free, _) = safety.saturate(law(free[&1], gains).0, law(free[&1], gains).1);
        let (v_safe, _) = law(safe[&1], gains);
        assert!(v_free > 0.02, "robot 1 heads for robot 2: {v_free}");
        assert!(v_safe < 0.5 * v_free, "braked: {v_safe} against {v_free}");
        assert!(guarded.filtered() >= 2, "{}", guarded.filtered());
        assert_eq!(safe[&3], free[&3], "robot 3 is left alone");
        // Shared with unit cam2: this unit's share is half.
        let mut shared = ControlUnit::new(config, &target)
            .with_safety(safety, gains)
            .unwrap();
        shared.on_peer_view(&UnitStatus {
            camera_id: "cam2".into(),
            frame: 0,
            stamp_s: 12.4,
            seen: vec![1],
            driven: vec![1],
            cost_m2: 0.0,
        });
        let half = vectors(&mut shared);
        let (v_half, _) = law([2.0 * half[&1][0], 2.0 * half[&1][1]], gains);
        assert!(v_half < 0.5 * v_free, "{v_half}");
    }

    /// With the safety filter on, each vector lists the robots near its
    /// robot in the robot's frame, by hand: robot 1 at (0.45, 0.5) facing
    /// +x, robot 2 at (0.6, 0.5) facing -x, robot 3 at (0.5, 0.9) facing
    /// +y, robot 4 at (1.5, 1.5) without a front point. Robot 1's
    /// neighbours are 2 (0.15 m ahead, heading pi from its own) then 3
    /// (0.05 ahead, 0.4 to the left, a quarter turn), nearest first;
    /// robot 4 (1.45 m away) is beyond the reach. Robot 2's neighbour 1
    /// is 0.15 ahead too. A neighbour's place is where its vector before
    /// the filter takes it, in this robot's frame. Without the filter no
    /// vector has neighbours.
    #[test]
    fn with_the_filter_each_vector_lists_its_robots_neighbours() {
        let (target, now, config) = crossing(true);
        let now = || now.clone();
        let safety = SafetyConfig::default();
        let reach = safety.neighbour_reach_m(0.4);
        assert!(reach > 0.41 && reach < 1.45, "{reach}");
        let mut plain = ControlUnit::new(config.clone(), &target);
        let f = plain.on_points(&points("cam1", 1, now())).unwrap();
        assert!(f.motions.iter().all(|m| m.neighbours.is_empty()));
        let free: BTreeMap<RobotId, UnitMotion> =
            f.motions.into_iter().map(|m| (m.robot_id, m)).collect();
        let mut u = ControlUnit::new(config, &target)
            .with_safety(safety, MotionGains::default())
            .unwrap();
        let f = u.on_points(&points("cam1", 1, now())).unwrap();
        let m: BTreeMap<RobotId, &UnitMotion> = f.motions.iter().map(|m| (m.robot_id, m)).collect();
        assert_eq!(m.len(), 3, "robot 4 has no front point: no vector");
        let n1 = &m[&1].neighbours;
        assert_eq!(n1.iter().map(|n| n.robot_id).collect::<Vec<_>>(), [2, 3]);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(
            close(n1[0].ahead_m, 0.15) && close(n1[0].left_m, 0.0),
            "{n1:?}"
        );
        assert!(close(
            n1[0].heading_rad.unwrap().abs(),
            std::f64::consts::PI
        ));
        assert!(
            close(n1[1].ahead_m, 0.05) && close(n1[1].left_m, 0.4),
            "{n1:?}"
        );
        assert!(close(
            n1[1].heading_rad.unwrap(),
            std::f64::consts::FRAC_PI_2
        ));
        // Robot 2's place in robot 1's frame: robot 2 (0.15 ahead, facing
        // back) plus its vector before the filter, turned by pi.
        let g = n1[0].goal_m.unwrap();
        let v2 = &free[&2];
        assert!(
            close(g[0], 0.15 - v2.ahead_m) && close(g[1], -v2.left_m),
            "{g:?}"
        );
        let n2 = &m[&2].neighbours;
        assert_eq!(n2[0].robot_id, 1);
        assert!(
            close(n2[0].ahead_m, 0.15) && close(n2[0].left_m, 0.0),
            "{n2:?}"
        );
        // Robot 3: 1 and 2 (0.40 and 0.41 m away), not 4 (1.1 m).
        let n3: Vec<RobotId> = m[&3].neighbours.iter().map(|n| n.robot_id).collect();
        assert_eq!(n3, [1, 2]);
        let bad = SafetyConfig {
            robot_radius_m: -1.0,
            ..safety
        };
        assert!(ControlUnit::new(u.config().clone(), &target)
            .with_safety(bad, MotionGains::default())
            .is_err());
    }

    /// The stall test: the same frame every second (robot 1 0.024 m from
    /// its place, more than the 2 cm that count as there): its cost never
    /// falls, so at 20 s the unit has stalled (one stall, the status says
    /// so and why); it stays one stall while it lasts; once the robots are
    /// at their places it is no stall, whatever the cost does.
    #[test]
    fn a_unit_whose_cost_stops_falling_says_it_stalled() {
        let mut u = unit();
        let away = || {
            frame(vec![
                robot(1, (140.0, 200.0), Some((150.0, 200.0))),
                robot(2, (220.0, 240.0), Some((220.0, 250.0))),
            ])
        };
        let at = |u: &mut ControlUnit, k: u64, obs: ImageObservations| {
            let mut p = points("cam1", k + 1, obs);
            p.capture_time_s = k as f64;
            u.on_points(&p).unwrap();
            match u.status(false).detail {
                NodeDetail::Controller(c) => (c.stalled, c.stalls),
                d => panic!("{d:?}"),
            }
        };
        for k in 0..20 {
            assert_eq!(at(&mut u, k, away()), (false, 0), "{k} s");
        }
        assert_eq!(at(&mut u, 20, away()), (true, 1));
        let problem = u.status(false).problem.unwrap();
        assert!(problem.starts_with("stalled: V = "), "{problem}");
        assert!(problem.contains("for 20 s"), "{problem}");
        assert_eq!(at(&mut u, 25, away()), (true, 1));
        // In formation (0.4 m apart, as the template): nothing to do.
        let placed = frame(vec![
            robot(1, (140.0, 200.0), Some((150.0, 200.0))),
            robot(2, (220.0, 200.0), Some((230.0, 200.0))),
        ]);
        assert_eq!(at(&mut u, 26, placed), (false, 1));
        assert_eq!(u.status(false).problem, None);
    }

    /// Another camera's frame, a frame not newer than the last, a frame
    /// without the unit's landmarks, or one robot of the template in view:
    /// no vectors, each said and counted.
    #[test]
    fn frames_it_cannot_use_are_refused_by_name() {
        let mut u = unit();
        let two = || {
            frame(vec![
                robot(1, (140.0, 200.0), Some((150.0, 200.0))),
                robot(2, (220.0, 240.0), Some((220.0, 250.0))),
            ])
        };
        assert!(matches!(
            u.on_points(&points("cam2", 1, two())),
            Err(UnitFrameError::OtherCamera { .. })
        ));
        u.on_points(&points("cam1", 5, two())).unwrap();
        assert_eq!(
            u.on_points(&points("cam1", 5, two())),
            Err(UnitFrameError::OutOfOrder { got: 5, last: 5 })
        );
        let mut blind = two();
        blind.landmarks.pop();
        assert!(matches!(
            u.on_points(&points("cam1", 6, blind)),
            Err(UnitFrameError::Landmarks(LandmarkProblem::Missing(3)))
        ));
        let one = frame(vec![robot(1, (140.0, 200.0), Some((150.0, 200.0)))]);
        assert_eq!(
            u.on_points(&points("cam1", 7, one)),
            Err(UnitFrameError::Unit(UnitError::TooFewRobots(1)))
        );
        assert_eq!((u.counters().received, u.counters().dropped), (5, 4));
        let st = u.status(false);
        assert_eq!((st.role, st.id.as_str()), (Role::Controller, "cam1"));
        let NodeDetail::Controller(d) = st.detail else {
            unreachable!()
        };
        // The other camera's and the repeated frame are not frame errors.
        assert_eq!((d.frames, d.frame_errors), (1, 2));
        assert_eq!(
            st.problem.as_deref(),
            Some("a control unit needs two robots of the formation in view, it sees 1")
        );
    }
}
