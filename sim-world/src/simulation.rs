//! The simulation's clockwork: the world, the camera rig, the frame
//! schedule and the convergence tracking, stepped one world step at a time.
//! [`crate::step::WorldNode`] wraps it with the world node's message
//! handling; who computes the commands is not its affair.

use protocol::{CameraPose, CameraView, Intrinsics, LandmarkId, RobotPose, RobotState, WorldState};
use serde::{Deserialize, Serialize};

use crate::leader::{LeaderMeter, LeaderTruth};
use crate::metrics::{
    distance_error_percent, heading_error_deg, matched_target, rematched_target,
    rigid_error_percent, similarity_error_percent,
};
use crate::motion::CameraRig;
use crate::setup::{SetupError, WorldSetup};
use crate::travel::{TravelMeter, TravelTruth};
use crate::world::{World, WorldConfig};

/// The window of [`GroundTruth::heading_jitter_deg`], seconds.
pub const JITTER_WINDOW_S: f64 = 10.0;

/// What the world knows of a run: the ground truth, measured from the true
/// poses by [`crate::metrics`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// The run's name.
    pub scenario: String,
    /// Formation and headings held within the convergence bounds for the
    /// hold time (and, for a run that goes on after that, ended within them).
    pub converged: bool,
    /// When they first started to hold, seconds.
    pub convergence_time_s: Option<f64>,
    /// Formation error at the end, percent of the target RMS radius.
    pub final_formation_error_percent: f64,
    /// Inter-robot distance error at the end, percent.
    pub final_distance_error_percent: f64,
    /// Relative heading error at the end, degrees.
    pub final_heading_error_deg: f64,
    /// Heading jitter where the robots are meant to hold still: over the
    /// final hold when the run ends within the convergence bounds (from
    /// when they started to hold, at most the last [`JITTER_WINDOW_S`]),
    /// else over the run's last [`JITTER_WINDOW_S`]. Per robot, the
    /// standard deviation over time of its heading relative to the first
    /// robot's (`wrap((phi_i - phi'_i) - (phi_0 - phi'_0))`), then the RMS
    /// over the robots, degrees. (A window that took in step 2's turn, as
    /// the last 10 s of a run that stops once converged do, would measure
    /// the turn, not the jitter.)
    #[serde(default)]
    pub heading_jitter_deg: f64,
    /// Robot-robot contacts.
    pub collisions: u64,
    /// Robot-wall contacts.
    pub wall_hits: u64,
    /// Simulated time, seconds.
    pub sim_time_s: f64,
    /// Final true poses.
    pub final_poses: Vec<RobotPose>,
    /// A travelling formation's measures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub travel: Option<TravelTruth>,
    /// A positioning run's end: how far the robots are from their start
    /// poses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub positioning: Option<PositioningTruth>,
    /// A leader robot's followers' measures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<LeaderTruth>,
}

/// A robot slower than this is at rest, m/s ...
const AT_REST_MPS: f64 = 1e-4;
/// ... and turning slower than this, rad/s.
const AT_REST_RADPS: f64 = 1e-3;

/// Where the robots of a positioning run ended against their poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositioningTruth {
    /// The largest distance of a robot's centre from its pose, metres.
    pub worst_distance_m: f64,
    /// The largest heading error, degrees.
    pub worst_heading_deg: f64,
}

/// Each robot against its own pose (absolute, not up to a similarity):
/// the largest distance and the largest heading error in degrees.
pub fn pose_errors(poses: &[RobotPose], target: &[RobotPose]) -> PositioningTruth {
    let (mut d, mut h) = (0.0f64, 0.0f64);
    for (p, q) in poses.iter().zip(target) {
        d = d.max((p.x_m - q.x_m).hypot(p.y_m - q.y_m));
        h = h.max(
            crate::metrics::wrap_angle(p.heading_rad - q.heading_rad)
                .abs()
                .to_degrees(),
        );
    }
    PositioningTruth {
        worst_distance_m: d,
        worst_heading_deg: h,
    }
}

/// A camera frame that is due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Frame number, from 0.
    pub tick: u64,
    /// Simulated time, seconds.
    pub time_s: f64,
    /// The camera's pose then.
    pub camera: CameraPose,
    /// Its intrinsics then.
    pub intrinsics: Intrinsics,
}

/// A scenario's world, camera and schedule in motion.
#[derive(Debug, Clone)]
pub struct Simulation {
    setup: WorldSetup,
    world: World,
    rig: CameraRig,
    // Several cameras: each one's id and path.
    views: Vec<(String, CameraRig)>,
    target: Vec<RobotPose>,
    landmarks: [(LandmarkId, [f64; 2]); 4],
    step: u64,
    steps: u64,
    frame: u64,
    next_frame_s: f64,
    holding_since: Option<f64>,
    matched_at_s: f64,
    converged_at: Option<f64>,
    formation_error: f64,
    heading_error: f64,
    poses: Vec<RobotPose>,
    // The last JITTER_WINDOW_S of relative headings: times, then one
    // value per robot per time.
    jitter_times: std::collections::VecDeque<f64>,
    jitter_values: std::collections::VecDeque<f64>,
    travel: Option<TravelMeter>,
    leader: Option<LeaderMeter>,
    // Keep-shared cameras (`views`' indices): each one's kept robots,
    // chosen at the first step.
    kept: Option<Vec<Vec<usize>>>,
}

impl Simulation {
    /// Sets the world up at t = 0.
    pub fn new(setup: &WorldSetup) -> Result<Self, SetupError> {
        setup.validate()?;
        let initial = setup.robots.clone();
        let world = World::new(
            WorldConfig {
                dt_s: setup.dt_s,
                drive: setup.chassis,
                robot_radius_m: setup.world.robot_radius_m,
                actuator_lag_s: setup.world.actuator_lag_s,
                boundary: setup.world.boundary,
            },
            &initial,
        );
        let rig = CameraRig::new(
            setup.camera.motion.clone(),
            setup.camera.aim.clone(),
            setup.camera.intrinsics.clone(),
        );
        let views = setup
            .cameras
            .iter()
            .map(|c| {
                let rig = CameraRig::new(c.motion.clone(), c.aim.clone(), c.intrinsics.clone());
                (c.id.clone(), rig)
            })
            .collect();
        Ok(Self {
            views,
            target: setup.target.clone(),
            landmarks: setup.landmarks,
            steps: (setup.duration_s / setup.dt_s).round() as u64,
            setup: setup.clone(),
            world,
            rig,
            step: 0,
            frame: 0,
            next_frame_s: 0.0,
            holding_since: None,
            matched_at_s: f64::NAN,
            converged_at: None,
            formation_error: f64::NAN,
            heading_error: f64::NAN,
            jitter_times: std::collections::VecDeque::new(),
            jitter_values: std::collections::VecDeque::new(),
            travel: setup
                .travel
                .as_ref()
                .map(|t| TravelMeter::new(t, setup.landmarks[0].1)),
            leader: setup
                .leader
                .and_then(|l| initial.iter().position(|r| r.id == l))
                .map(|i| LeaderMeter::new(i, &initial)),
            poses: initial,
            kept: None,
        })
    }

    /// The setup.
    pub fn setup(&self) -> &WorldSetup {
        &self.setup
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.step as f64 * self.setup.dt_s
    }

    /// The robots' true poses now.
    pub fn poses(&self) -> &[RobotPose] {
        &self.poses
    }

    /// The target formation's floor poses.
    pub fn target(&self) -> &[RobotPose] {
        &self.target
    }

    /// The landmarks.
    pub fn landmarks(&self) -> &[(LandmarkId, [f64; 2]); 4] {
        &self.landmarks
    }

    /// The world (to set wheels).
    pub fn world_mut(&mut self) -> &mut World {
        &mut self.world
    }

    /// Ground-truth formation error now, percent (after [`Simulation::check_end`]).
    pub fn formation_error_percent(&self) -> f64 {
        self.formation_error
    }

    /// Ground-truth relative heading error now, degrees (after [`Simulation::check_end`]).
    pub fn heading_error_deg(&self) -> f64 {
        self.heading_error
    }

    // The formation error now: after the best rigid alignment, or the best
    // similarity when the formation's size is free.
    fn shape_error(&self) -> f64 {
        if self.setup.convergence.any_size {
            similarity_error_percent(&self.poses, &self.target)
        } else {
            rigid_error_percent(&self.poses, &self.target)
        }
    }

    /// Measures the formation now, tracks convergence, and tells whether the
    /// run ends here (time limit, or converged when it stops at that).
    pub fn check_end(&mut self) -> bool {
        let t = self.time_s();
        if self.setup.convergence.unlabelled {
            // Kept up from the current pairing every step; the full search
            // every half second while the formation is not within the
            // bound (a pairing within it is the right one: another is off
            // by about a spacing).
            self.target = rematched_target(&self.poses, &self.target);
            if !(t - self.matched_at_s < 0.5)
                && !(rigid_error_percent(&self.poses, &self.target)
                    < self.setup.convergence.formation_error_percent)
            {
                self.target = matched_target(&self.poses, &self.target);
                self.matched_at_s = t;
            }
        }
        self.formation_error = self.shape_error();
        self.heading_error = heading_error_deg(&self.poses, &self.target);
        self.record_headings(t);
        let conv = &self.setup.convergence;
        // A travelling formation converges at its path's end, not on the way.
        let mut settling = true;
        if let Some(m) = &mut self.travel {
            let (x, y) = crate::metrics::centroid(&self.poses);
            m.record(
                t,
                [x, y],
                self.formation_error,
                conv.formation_error_percent,
            );
            settling = t >= m.end_s();
        }
        if let Some(m) = &mut self.leader {
            m.record(t, &self.poses, &self.target);
        }
        let arrived = match self.setup.positioning {
            Some(p) => {
                // There, and at rest: the controller has finished (its
                // own tolerances are tighter), so the end measures its
                // result, not the bounds.
                let e = pose_errors(&self.poses, &self.target);
                let still = self
                    .world
                    .velocities()
                    .all(|(v, w)| v.abs() < AT_REST_MPS && w.abs() < AT_REST_RADPS);
                still && e.worst_distance_m < p.position_m && e.worst_heading_deg < p.heading_deg
            }
            None => {
                settling
                    && self.formation_error < conv.formation_error_percent
                    && self.heading_error < conv.heading_error_deg
            }
        };
        if arrived {
            let since = *self.holding_since.get_or_insert(t);
            if self.converged_at.is_none() && t - since >= conv.hold_s - 1e-9 {
                self.converged_at = Some(since);
            }
        } else {
            self.holding_since = None;
        }
        self.step >= self.steps || (conv.stop_when_converged && self.converged_at.is_some())
    }

    fn record_headings(&mut self, t: f64) {
        let n = self.poses.len();
        if n == 0 {
            return;
        }
        let r0 = self.poses[0].heading_rad - self.target[0].heading_rad;
        self.jitter_times.push_back(t);
        for (p, q) in self.poses.iter().zip(&self.target) {
            self.jitter_values.push_back(crate::metrics::wrap_angle(
                p.heading_rad - q.heading_rad - r0,
            ));
        }
        while self
            .jitter_times
            .front()
            .is_some_and(|&t0| t - t0 > JITTER_WINDOW_S + 1e-9)
        {
            self.jitter_times.pop_front();
            self.jitter_values.drain(..n);
        }
    }

    /// [`GroundTruth::heading_jitter_deg`] now.
    fn heading_jitter_deg(&self) -> f64 {
        let n = self.poses.len();
        let m = self.jitter_times.len();
        // The final hold's samples only, when the run ends holding.
        let first = match self.holding_since {
            Some(since) => self
                .jitter_times
                .iter()
                .position(|&t| t >= since - 1e-9)
                .unwrap_or(m),
            None => 0,
        };
        if n < 2 || m < first + 2 {
            return 0.0;
        }
        let count = (m - first) as f64;
        let mut sum_var = 0.0;
        for i in 1..n {
            // Deviations from the last value, unwrapped, then their variance.
            let last = self.jitter_values[(m - 1) * n + i];
            let d: Vec<f64> = (first..m)
                .map(|k| crate::metrics::wrap_angle(self.jitter_values[k * n + i] - last))
                .collect();
            let mean = d.iter().sum::<f64>() / count;
            sum_var += d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / count;
        }
        (sum_var / (n - 1) as f64).sqrt().to_degrees()
    }

    /// The camera frame due now, if one is; each is handed out once.
    pub fn take_frame(&mut self) -> Option<Frame> {
        let t = self.time_s();
        if t < self.next_frame_s - 1e-9 {
            return None;
        }
        let frame = Frame {
            tick: self.frame,
            time_s: t,
            camera: self.rig.pose(t),
            intrinsics: self.rig.intrinsics(t),
        };
        self.frame += 1;
        self.next_frame_s = self.frame as f64 / self.setup.camera.fps;
        Some(frame)
    }

    /// Advances the world by one step.
    pub fn step(&mut self) {
        self.keep_robots_in_view();
        self.world.step();
        self.step += 1;
        self.poses.clear();
        self.poses.extend(self.world.poses());
    }

    /// Keep-shared cameras ([`crate::keep`]): at the first step, what each
    /// camera sees (the robots' floor points projected through it) fixes
    /// which robots each keeps; every step each keeping camera moves one
    /// step to keep them, and its own landmarks, in view.
    fn keep_robots_in_view(&mut self) {
        if !self.views.iter().any(|(_, rig)| rig.keeping().is_some()) {
            return;
        }
        let t = self.time_s();
        let floor: Vec<[f64; 2]> = self.poses.iter().map(|p| [p.x_m, p.y_m]).collect();
        let kept = self.kept.get_or_insert_with(|| {
            let seen: Vec<Vec<usize>> = self
                .views
                .iter()
                .map(|(_, rig)| {
                    let (pose, k) = (rig.pose(t), rig.intrinsics(t));
                    (0..floor.len())
                        .filter(|&i| {
                            protocol::camera_model::project(
                                &pose,
                                &k,
                                [floor[i][0], floor[i][1], 0.0],
                            )
                            .is_some()
                        })
                        .collect()
                })
                .collect();
            let ground: Vec<[f64; 2]> = self
                .views
                .iter()
                .map(|(_, rig)| {
                    let p = rig.position(t);
                    [p.x, p.y]
                })
                .collect();
            crate::keep::kept_sets(&seen, &ground, &floor)
        });
        for (j, (_, rig)) in self.views.iter_mut().enumerate() {
            let Some(keeping) = rig.keeping() else {
                continue;
            };
            // Its robots, and its own landmarks (its unit rectifies by them).
            let points: Vec<[f64; 2]> = kept[j]
                .iter()
                .map(|&i| floor[i])
                .chain(self.setup.cameras[j].keep_in_view.iter().copied())
                .collect();
            let p = rig.position(t);
            let next = crate::keep::keep_step(
                [p.x, p.y, p.z],
                &points,
                &keeping,
                rig.intrinsics(t).focal_px,
                self.setup.dt_s,
            );
            rig.hold_at(next);
            // The first camera is also the frames' `camera`.
            if j == 0 {
                self.rig.hold_at(next);
            }
        }
    }

    /// The ground truth message for a frame.
    pub fn world_state(&self, frame: &Frame, lockstep: bool) -> WorldState {
        WorldState {
            tick: frame.tick,
            time_s: frame.time_s,
            robots: self
                .world
                .poses()
                .zip(self.world.velocities())
                .map(|(pose, (v, w))| RobotState {
                    pose,
                    linear_mps: v,
                    angular_radps: w,
                })
                .collect(),
            camera: frame.camera,
            intrinsics: frame.intrinsics,
            landmarks: self
                .landmarks
                .iter()
                .chain(&self.setup.more_landmarks)
                .copied()
                .collect(),
            lockstep,
            views: self
                .views
                .iter()
                .map(|(id, rig)| CameraView {
                    id: id.clone(),
                    camera: rig.pose(frame.time_s),
                    intrinsics: rig.intrinsics(frame.time_s),
                })
                .collect(),
        }
    }

    /// The ground truth so far.
    pub fn ground_truth(&self) -> GroundTruth {
        let conv = &self.setup.convergence;
        let formation = self.shape_error();
        let heading = heading_error_deg(&self.poses, &self.target);
        // A run that goes on after converging must also end within the bounds.
        let positioning = self
            .setup
            .positioning
            .map(|p| (p, pose_errors(&self.poses, &self.target)));
        let converged = self.converged_at.is_some()
            && (conv.stop_when_converged
                || match positioning {
                    Some((p, e)) => {
                        e.worst_distance_m < p.position_m && e.worst_heading_deg < p.heading_deg
                    }
                    None => {
                        formation < conv.formation_error_percent && heading < conv.heading_error_deg
                    }
                });
        GroundTruth {
            scenario: self.setup.name.clone(),
            converged,
            convergence_time_s: self.converged_at,
            final_formation_error_percent: formation,
            final_distance_error_percent: distance_error_percent(&self.poses, &self.target),
            final_heading_error_deg: heading,
            heading_jitter_deg: self.heading_jitter_deg(),
            collisions: self.world.collisions(),
            wall_hits: self.world.wall_hits(),
            sim_time_s: self.time_s(),
            final_poses: self.poses.clone(),
            travel: self.travel.as_ref().map(TravelMeter::truth),
            positioning: positioning.map(|(_, e)| e),
            leader: self.leader.as_ref().map(LeaderMeter::truth),
        }
    }
}
