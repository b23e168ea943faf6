//! The world node's pure step: everything the world does with messages,
//! without a network or a clock. The Zenoh shell ([`crate::node`], feature
//! `node`) receives, calls these methods and publishes; the in-process
//! runner (`system::runner`) calls the very same methods, so both run one
//! code path.
//!
//! - [`WorldNode::begin_frame`] hands out the ground truth of a camera
//!   frame when one is due.
//! - [`WorldNode::on_actuation`] takes an agent's wheel speeds. The robot is
//!   the one of the key the message came on; a payload naming another robot
//!   is refused and counted.
//! - Lockstep: the answers to frame k are applied `camera.latency_s` after
//!   it (at once without latency); [`WorldNode::awaiting`] tells the shell
//!   to wait until every live agent has answered; a robot whose agent did
//!   not answer is stopped.
//! - Real time: the latest wheel speeds of each robot apply, and wheel
//!   speeds older than [`ACTUATION_TIMEOUT_S`] count as a stop.
//!
//! The loop's order (the end check, the frame, the answers, the step) is
//! [`WorldNode::advance`], the one tick driver; messages go in through
//! the one step shape ([`protocol::Step`] with a [`WorldInput`]).

use std::collections::{BTreeSet, HashMap, VecDeque};

use protocol::step::{Level, Now, Outputs, Step};
use protocol::{
    Actuation, Counters, NodeDetail, NodeStatus, RobotId, Role, WheelSpeeds, WorldDetail,
    WorldState,
};

use crate::setup::{SetupError, WorldSetup};
use crate::simulation::{GroundTruth, Simulation};

/// What the world node writes at the end (`sim-world run --summary-out`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldReport {
    /// The ground truth.
    pub ground_truth: GroundTruth,
    /// The world's final status (counters and detail).
    pub status: NodeStatus,
    /// Wall time from the first frame to the end (start-up excluded), seconds.
    pub loop_wall_time_s: f64,
}

/// In real time, wheel speeds older than this are treated as a stop, seconds.
pub const ACTUATION_TIMEOUT_S: f64 = 0.5;

/// The node's clock (lockstep: simulated time carried by the messages,
/// one answer per message; real time: the shell's clock).
pub use protocol::Clock;

/// What became of one actuation message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActuationOutcome {
    /// Applied (real time) or taken as the answer to its frame (lockstep).
    Taken,
    /// Lockstep: not an answer to a frame still open, or a second answer.
    NotAnswer,
    /// The payload names another robot than the key (refused).
    Mismatched,
    /// No robot of this world.
    UnknownRobot,
}

#[derive(Debug, Clone)]
struct OpenFrame {
    tick: u64,
    due_s: f64,
    answers: Vec<Option<WheelSpeeds>>,
}

/// What the world's loop does next ([`WorldNode::advance`], the one tick
/// driver of the world's shell and of the in-process runner).
#[derive(Debug, Clone, PartialEq)]
pub enum Advance {
    /// The run is over (time limit, or converged when the setup stops).
    Finished,
    /// A camera frame is due: publish its ground truth, then advance again.
    Frame(Box<WorldState>),
    /// Lockstep: a live agent has not answered the frame due; take
    /// messages until it has (then advance again), or give up
    /// ([`WorldNode::on_answer_timeout`]).
    Await,
    /// The world stepped: in real time wait for the next tick, then advance.
    Stepped,
}

/// Where a world's tick stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Next: the end check and the frame.
    Ready,
    /// The frame is out; the step waits for its answers.
    Framed,
    /// The answers timed out: step without them.
    GaveUp,
}

/// What the world's step takes ([`Step`] for [`WorldNode`]; the frames
/// come from [`WorldNode::advance`]).
#[derive(Debug, Clone, PartialEq)]
pub enum WorldInput {
    /// A node's liveliness token appeared (`alive`) or went away.
    Liveliness {
        /// Its role.
        role: Role,
        /// Its id.
        id: String,
        /// Appeared.
        alive: bool,
    },
    /// Wheel speeds on robot `robot`'s actuation key.
    Actuation {
        /// The robot of the key.
        robot: RobotId,
        /// The message.
        actuation: Actuation,
    },
    /// A message that did not decode (what and why, for the log).
    Invalid(String),
    /// The periodic status is due.
    Status,
}

impl Step for WorldNode {
    type Input = WorldInput;
    type Message = WorldState;

    /// One input at `now` (`now.mono_s`: the caller's clock, used in real
    /// time for the actuation timeout).
    fn step(&mut self, now: Now, input: WorldInput) -> Outputs<WorldState> {
        match input {
            WorldInput::Liveliness { role, id, alive } => {
                self.on_liveliness(role, &id, alive);
                Outputs::none()
            }
            WorldInput::Actuation { robot, actuation } => {
                match self.on_actuation(robot, &actuation, now.mono_s) {
                    ActuationOutcome::Mismatched => Outputs::none().log(
                        Level::Warn,
                        format!(
                            "refused actuation on robot {robot}'s key naming robot {}",
                            actuation.robot_id
                        ),
                    ),
                    _ => Outputs::none(),
                }
            }
            WorldInput::Invalid(why) => {
                self.on_invalid();
                Outputs::none().log(Level::Warn, why)
            }
            WorldInput::Status => Outputs::status(self.status(None, false)),
        }
    }

    fn status(&self, final_report: bool) -> NodeStatus {
        WorldNode::status(self, None, final_report)
    }
}

/// The world node's state.
#[derive(Debug, Clone)]
pub struct WorldNode {
    sim: Simulation,
    mode: Clock,
    robots: Vec<RobotId>,
    index: HashMap<RobotId, usize>,
    /// Applied wheel speeds and when they were received (real time).
    wheels: Vec<(WheelSpeeds, f64)>,
    open: VecDeque<OpenFrame>,
    alive_agents: BTreeSet<RobotId>,
    // The cameras' and controllers' ids alive.
    alive_cameras: BTreeSet<String>,
    alive_controllers: BTreeSet<String>,
    counters: Counters,
    detail: WorldDetail,
    finished: bool,
    phase: Phase,
}

impl WorldNode {
    /// A world at t = 0.
    pub fn new(setup: &WorldSetup, mode: Clock) -> Result<Self, SetupError> {
        let sim = Simulation::new(setup)?;
        let robots: Vec<RobotId> = sim.poses().iter().map(|p| p.id).collect();
        Ok(Self {
            wheels: vec![(WheelSpeeds::STOP, f64::NEG_INFINITY); robots.len()],
            index: robots.iter().enumerate().map(|(i, &r)| (r, i)).collect(),
            robots,
            sim,
            mode,
            open: VecDeque::new(),
            alive_agents: BTreeSet::new(),
            alive_cameras: BTreeSet::new(),
            alive_controllers: BTreeSet::new(),
            counters: Counters::default(),
            detail: WorldDetail::default(),
            finished: false,
            phase: Phase::Ready,
        })
    }

    /// The robots, in the world's order.
    pub fn robots(&self) -> &[RobotId] {
        &self.robots
    }

    /// The simulation (poses, time, metrics).
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// A node's liveliness token appeared (`alive`) or went away.
    pub fn on_liveliness(&mut self, role: Role, id: &str, alive: bool) {
        match role {
            Role::Agent => {
                if let Ok(r) = id.parse::<RobotId>() {
                    if alive {
                        self.alive_agents.insert(r);
                    } else {
                        self.alive_agents.remove(&r);
                    }
                }
            }
            Role::Camera | Role::Controller => {
                let set = match role {
                    Role::Camera => &mut self.alive_cameras,
                    _ => &mut self.alive_controllers,
                };
                if alive {
                    set.insert(id.to_string());
                } else {
                    set.remove(id);
                }
            }
            Role::World | Role::Operator => {}
        }
    }

    /// The nodes the loop still lacks before it can start (empty: start).
    pub fn missing_nodes(&self) -> Vec<String> {
        let mut out = Vec::new();
        // Several cameras: each one and its control unit (named by the
        // camera's id); one camera: any camera and any controller.
        let cameras = &self.sim.setup().cameras;
        if cameras.is_empty() {
            if self.alive_cameras.is_empty() {
                out.push("camera".to_string());
            }
            if self.alive_controllers.is_empty() {
                out.push("controller".to_string());
            }
        }
        for c in cameras {
            if !self.alive_cameras.contains(&c.id) {
                out.push(format!("camera {}", c.id));
            }
        }
        for c in cameras {
            if !self.alive_controllers.contains(&c.id) {
                out.push(format!("unit {}", c.id));
            }
        }
        for r in &self.robots {
            if !self.alive_agents.contains(r) {
                out.push(format!("agent {r}"));
            }
        }
        out
    }

    /// Measures the world and tells whether the run is over (time limit, or
    /// converged when the setup stops at that). Call before each step.
    pub fn finished(&mut self) -> bool {
        if !self.finished {
            self.finished = self.sim.check_end();
        }
        self.finished
    }

    /// The ground truth of the camera frame due now, if one is: publish it.
    pub fn begin_frame(&mut self) -> Option<WorldState> {
        let frame = self.sim.take_frame()?;
        let lockstep = self.mode == Clock::Lockstep;
        if lockstep {
            self.open.push_back(OpenFrame {
                tick: frame.tick,
                due_s: frame.time_s + self.sim.setup().camera.latency_s,
                answers: vec![None; self.robots.len()],
            });
        }
        self.detail.frames += 1;
        self.counters.sent += 1;
        Some(self.sim.world_state(&frame, lockstep))
    }

    /// A message on the actuation key of robot `key_robot`, received at
    /// `now_s` (the caller's clock, used in real time only).
    pub fn on_actuation(
        &mut self,
        key_robot: RobotId,
        a: &Actuation,
        now_s: f64,
    ) -> ActuationOutcome {
        self.counters.received += 1;
        if a.robot_id != key_robot {
            self.counters.dropped += 1;
            self.detail.actuation_mismatched += 1;
            return ActuationOutcome::Mismatched;
        }
        let Some(&i) = self.index.get(&key_robot) else {
            self.counters.dropped += 1;
            return ActuationOutcome::UnknownRobot;
        };
        match self.mode {
            Clock::Realtime => {
                self.wheels[i] = (a.wheels, now_s);
                ActuationOutcome::Taken
            }
            Clock::Lockstep => {
                let open = self
                    .open
                    .iter_mut()
                    .find(|f| Some(f.tick) == a.frame && f.answers[i].is_none());
                match open {
                    Some(f) => {
                        f.answers[i] = Some(a.wheels);
                        ActuationOutcome::Taken
                    }
                    None => {
                        self.counters.dropped += 1;
                        ActuationOutcome::NotAnswer
                    }
                }
            }
        }
    }

    /// An actuation message that did not decode.
    pub fn on_invalid(&mut self) {
        self.counters.received += 1;
        self.counters.invalid += 1;
    }

    /// Lockstep: the oldest open frame is due and a live agent has not
    /// answered it yet, so the world must wait before stepping.
    pub fn awaiting(&self) -> bool {
        let t = self.sim.time_s();
        self.open.front().is_some_and(|f| {
            f.due_s <= t + 1e-9
                && self
                    .robots
                    .iter()
                    .zip(&f.answers)
                    .any(|(r, a)| a.is_none() && self.alive_agents.contains(r))
        })
    }

    /// Lockstep: waiting for the answers timed out; the robots that did not
    /// answer are stopped at the next step.
    pub fn on_answer_timeout(&mut self) {
        self.detail.lockstep_timeouts += 1;
        if self.phase == Phase::Framed {
            self.phase = Phase::GaveUp;
        }
    }

    /// The tick driver: what the loop does next, at `now_s` (the caller's
    /// clock: real time, for the actuation timeout). In order: the end
    /// check, the frame due (if any), the wait for its answers (lockstep),
    /// the step. Both the world's shell and the in-process runner call
    /// this until it says [`Advance::Stepped`] or [`Advance::Finished`].
    pub fn advance(&mut self, now_s: f64) -> Advance {
        if self.phase == Phase::Ready {
            if self.finished() {
                return Advance::Finished;
            }
            self.phase = Phase::Framed;
            if let Some(state) = self.begin_frame() {
                return Advance::Frame(Box::new(state));
            }
        }
        if self.phase == Phase::Framed && self.awaiting() {
            return Advance::Await;
        }
        self.phase = Phase::Ready;
        self.step_time(now_s);
        Advance::Stepped
    }

    /// The tick of the frame being waited for, if any.
    pub fn awaited_tick(&self) -> Option<u64> {
        self.open.front().map(|f| f.tick)
    }

    /// Applies what is due and advances the world by one step. `now_s` is
    /// the caller's clock (real time: for the actuation timeout).
    pub fn step_time(&mut self, now_s: f64) {
        let t = self.sim.time_s();
        while self.open.front().is_some_and(|f| f.due_s <= t + 1e-9) {
            let Some(f) = self.open.pop_front() else {
                break;
            };
            for (w, a) in self.wheels.iter_mut().zip(f.answers) {
                *w = (a.unwrap_or(WheelSpeeds::STOP), now_s);
            }
        }
        for (i, (w, at)) in self.wheels.iter().enumerate() {
            let fresh = self.mode == Clock::Lockstep || now_s - at <= ACTUATION_TIMEOUT_S;
            let w = if fresh { *w } else { WheelSpeeds::STOP };
            self.sim.world_mut().set_wheels_at(i, w);
        }
        self.sim.step();
    }

    /// Message counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The world's own counts.
    pub fn detail(&self) -> WorldDetail {
        self.detail
    }

    /// The status report.
    pub fn status(&self, problem: Option<String>, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::World,
            id: "0".into(),
            counters: self.counters,
            detail: NodeDetail::World(self.detail),
            problem,
            final_report,
        }
    }

    /// The ground truth so far.
    pub fn ground_truth(&self) -> GroundTruth {
        self.sim.ground_truth()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::{Aim, IntrinsicsSpec, Motion};
    use crate::setup::{CameraRigSpec, ConvergenceSpec, NamedCamera, WorldSpec};
    use crate::world::Chassis;
    use protocol::RobotPose;

    fn pose(id: RobotId, x: f64) -> RobotPose {
        RobotPose {
            id,
            x_m: x,
            y_m: 0.5,
            heading_rad: 0.0,
        }
    }

    fn setup(latency_s: f64) -> WorldSetup {
        let motion: Motion =
            serde_json::from_str(r#"{"kind": "static", "position": [0.5, 0.4, 3.0]}"#)
                .expect("motion");
        let aim: Aim =
            serde_json::from_str(r#"{"kind": "look-at", "point": [0.5, 0.5, 0.0]}"#).expect("aim");
        WorldSetup {
            name: "t".into(),
            duration_s: 10.0,
            dt_s: 0.01,
            robots: vec![pose(1, 0.2), pose(2, 0.8)],
            target: vec![pose(1, 0.3), pose(2, 0.7)],
            landmarks: [
                (100, [0.0, 0.0]),
                (101, [1.0, 0.0]),
                (102, [1.0, 1.0]),
                (103, [0.0, 1.0]),
            ],
            camera: CameraRigSpec {
                fps: 10.0,
                latency_s,
                motion,
                aim,
                intrinsics: IntrinsicsSpec::default(),
            },
            chassis: Chassis::KHEPERA_III,
            world: WorldSpec::default(),
            convergence: ConvergenceSpec::default(),
            travel: None,
            positioning: None,
            leader: None,
            cameras: vec![],
            more_landmarks: vec![],
        }
    }

    fn forward(robot: RobotId, frame: Option<u64>) -> Actuation {
        Actuation {
            robot_id: robot,
            sequence: 1,
            frame,
            wheels: Chassis::KHEPERA_III.wheels_for(0.02, 0.0),
        }
    }

    fn alive(w: &mut WorldNode) {
        w.on_liveliness(Role::Camera, "cam0", true);
        w.on_liveliness(Role::Controller, "0", true);
        w.on_liveliness(Role::Agent, "1", true);
        w.on_liveliness(Role::Agent, "2", true);
    }

    /// Several cameras: each frame carries each camera's pose where its
    /// own path puts it, and every landmark; the world waits for each
    /// camera and its unit by name.
    #[test]
    fn several_cameras_each_have_their_view_and_are_waited_for() {
        let mut setup = setup(0.0);
        let at = |x: f64| NamedCamera {
            id: if x < 0.5 {
                "left".into()
            } else {
                "right".into()
            },
            motion: serde_json::from_str(&format!(
                r#"{{"kind": "static", "position": [{x}, 0.4, 2.0]}}"#
            ))
            .expect("motion"),
            aim: serde_json::from_str(&format!(
                r#"{{"kind": "look-at", "point": [{x}, 0.5, 0.0]}}"#
            ))
            .expect("aim"),
            intrinsics: IntrinsicsSpec::default(),
            keep_in_view: vec![],
        };
        setup.cameras = vec![at(0.25), at(0.75)];
        setup.more_landmarks = vec![(110, [2.0, 0.0])];
        let mut w = WorldNode::new(&setup, Clock::Realtime).expect("setup");
        alive(&mut w);
        assert_eq!(
            w.missing_nodes(),
            ["camera left", "camera right", "unit left", "unit right"]
        );
        for id in ["left", "right"] {
            w.on_liveliness(Role::Camera, id, true);
            w.on_liveliness(Role::Controller, id, true);
        }
        assert!(w.missing_nodes().is_empty());
        let state = w.begin_frame().expect("frame 0");
        let ids: Vec<&str> = state.views.iter().map(|v| v.id.as_str()).collect();
        assert_eq!(ids, ["left", "right"]);
        for (v, x) in state.views.iter().zip([0.25, 0.75]) {
            assert_eq!(v.camera.position_m, [x, 0.4, 2.0]);
            // The optical axis (the third row) points at (x, 0.5, 0).
            let axis = v.camera.world_to_camera[2];
            let norm = (0.01f64 + 4.0).sqrt();
            for (a, b) in axis.iter().zip([0.0, 0.1 / norm, -2.0 / norm]) {
                assert!((a - b).abs() < 1e-12, "{axis:?}");
            }
        }
        assert_eq!(state.landmarks.len(), 5);
        assert_eq!(state.landmarks[4], (110, [2.0, 0.0]));
        let right = state.seen_by("right").expect("a camera of the world");
        assert_eq!(right.camera.position_m, [0.75, 0.4, 2.0]);
        assert!(state.seen_by("cam9").is_err());
        // Two cameras of one id are refused.
        setup.cameras[1].id = "left".into();
        assert!(WorldNode::new(&setup, Clock::Realtime).is_err());
    }

    /// The robot is the key's: a payload naming another is refused and
    /// counted, and moves nobody.
    #[test]
    fn actuation_naming_another_robot_is_refused() {
        let mut w = WorldNode::new(&setup(0.0), Clock::Realtime).expect("setup");
        assert_eq!(
            w.on_actuation(1, &forward(2, None), 0.0),
            ActuationOutcome::Mismatched
        );
        assert_eq!(
            w.on_actuation(7, &forward(7, None), 0.0),
            ActuationOutcome::UnknownRobot
        );
        assert_eq!(w.detail().actuation_mismatched, 1);
        assert_eq!(w.counters().dropped, 2);
        for _ in 0..10 {
            w.step_time(0.0);
        }
        let p = w.simulation().poses();
        assert_eq!((p[0].y_m, p[1].y_m), (0.5, 0.5), "nobody moved");
    }

    /// Lockstep: the world waits for every live agent's answer to the open
    /// frame; a robot whose agent died is not waited for and is stopped.
    #[test]
    fn lockstep_waits_for_live_agents_and_stops_the_silent() {
        let mut w = WorldNode::new(&setup(0.0), Clock::Lockstep).expect("setup");
        alive(&mut w);
        assert!(w.missing_nodes().is_empty());
        assert!(!w.finished());
        let state = w.begin_frame().expect("frame 0 at t = 0");
        assert!(state.lockstep);
        assert!(w.awaiting());
        assert_eq!(
            w.on_actuation(1, &forward(1, Some(5)), 0.0),
            ActuationOutcome::NotAnswer
        );
        assert_eq!(
            w.on_actuation(1, &forward(1, Some(0)), 0.0),
            ActuationOutcome::Taken
        );
        assert!(w.awaiting(), "robot 2 has not answered");
        w.on_liveliness(Role::Agent, "2", false);
        assert!(!w.awaiting(), "a dead agent is not waited for");
        w.step_time(0.0);
        w.step_time(0.0);
        let p = w.simulation().poses();
        // Heading 0 drives along +y: robot 1 moved, robot 2 was stopped.
        assert!(p[0].y_m > 0.5 && p[1].y_m == 0.5, "{p:?}");
    }

    /// The tick driver's order: the frame, the wait while a live agent
    /// owes an answer, the step; a timeout steps without the answer (the
    /// silent robot stopped) and is counted; messages go through the step.
    #[test]
    fn the_tick_driver_frames_waits_and_steps() {
        let mut w = WorldNode::new(&setup(0.0), Clock::Lockstep).expect("setup");
        for (role, id) in [
            (Role::Camera, "cam0"),
            (Role::Controller, "0"),
            (Role::Agent, "1"),
            (Role::Agent, "2"),
        ] {
            let input = WorldInput::Liveliness {
                role,
                id: id.into(),
                alive: true,
            };
            assert_eq!(w.step(Now::same(0.0), input), Outputs::none());
        }
        let Advance::Frame(state) = w.advance(0.0) else {
            panic!("frame 0 first");
        };
        assert_eq!(state.tick, 0);
        assert_eq!(w.advance(0.0), Advance::Await);
        let answer = |robot| WorldInput::Actuation {
            robot,
            actuation: forward(robot, Some(0)),
        };
        w.step(Now::same(0.0), answer(1));
        assert_eq!(w.advance(0.0), Advance::Await, "robot 2 owes its answer");
        let wrong = w.step(
            Now::same(0.0),
            WorldInput::Actuation {
                robot: 2,
                actuation: forward(1, Some(0)),
            },
        );
        assert_eq!(wrong.log[0].level, Level::Warn);
        w.on_answer_timeout();
        assert_eq!(w.advance(0.0), Advance::Stepped);
        assert_eq!(w.detail().lockstep_timeouts, 1);
        // The next frame is 10 steps after frame 0 (dt 10 ms, 10 Hz).
        let mut steps = 1;
        let next = loop {
            match w.advance(0.0) {
                Advance::Stepped => steps += 1,
                other => break other,
            }
        };
        assert_eq!(steps, 10);
        assert!(
            matches!(&next, Advance::Frame(f) if f.tick == 1),
            "{next:?}"
        );
        let p = w.simulation().poses();
        assert!(p[0].y_m > 0.5 && p[1].y_m == 0.5, "{p:?}");
        let bad = w.step(
            Now::same(0.0),
            WorldInput::Invalid("dropped Actuation: short".into()),
        );
        assert_eq!(bad.log.len(), 1);
        assert_eq!(w.counters().invalid, 1);
        assert!(w.step(Now::same(0.0), WorldInput::Status).status.is_some());
    }

    /// With camera latency, a frame's answers apply `latency_s` after it.
    #[test]
    fn answers_apply_after_the_camera_latency() {
        let mut w = WorldNode::new(&setup(0.05), Clock::Lockstep).expect("setup");
        alive(&mut w);
        w.begin_frame().expect("frame 0");
        w.on_actuation(1, &forward(1, Some(0)), 0.0);
        w.on_actuation(2, &forward(2, Some(0)), 0.0);
        for _ in 0..5 {
            assert!(!w.awaiting());
            w.step_time(0.0);
        }
        assert_eq!(w.simulation().poses()[0].y_m, 0.5, "not before 50 ms");
        w.step_time(0.0);
        assert!(w.simulation().poses()[0].y_m > 0.5, "moving from 50 ms on");
    }

    /// Real time: wheel speeds older than the actuation timeout are a stop.
    #[test]
    fn stale_actuation_is_a_stop_in_real_time() {
        let mut w = WorldNode::new(&setup(0.0), Clock::Realtime).expect("setup");
        w.on_actuation(1, &forward(1, None), 0.0);
        w.step_time(0.1);
        let y = w.simulation().poses()[0].y_m;
        assert!(y > 0.5);
        w.step_time(ACTUATION_TIMEOUT_S - 0.01);
        let y1 = w.simulation().poses()[0].y_m;
        w.step_time(ACTUATION_TIMEOUT_S + 0.01);
        assert!(y1 > y, "still fresh at the timeout's edge");
        assert_eq!(w.simulation().poses()[0].y_m, y1, "stopped once stale");
        assert_eq!(w.status(None, false).detail, NodeDetail::World(w.detail()));
    }

    /// Runs `setup` for its whole duration, robot 2 turning in place at
    /// `turn_radps` for `turn_s` and every robot still after that.
    fn turn_then_hold(mut setup: WorldSetup, turn_radps: f64, turn_s: f64) -> crate::GroundTruth {
        setup.convergence.stop_when_converged = false;
        let mut sim = crate::simulation::Simulation::new(&setup).expect("setup");
        let turn = Chassis::KHEPERA_III.wheels_for(0.0, turn_radps);
        while !sim.check_end() {
            let wheels = if sim.time_s() < turn_s - 1e-9 {
                turn
            } else {
                Chassis::KHEPERA_III.wheels_for(0.0, 0.0)
            };
            sim.world_mut().set_wheels(2, wheels);
            sim.step();
        }
        sim.ground_truth()
    }

    /// The heading jitter is measured where the robots hold still: a turn
    /// before the final hold (step 2's) is not in it; a run that ends
    /// outside the bounds is measured over its last 10 s.
    #[test]
    fn heading_jitter_leaves_out_the_turn_before_the_hold() {
        // Both robots on their places; robot 2 starts 0.5 rad off and turns
        // onto its heading in 2.5 s (0.2 rad/s), then holds for 7.5 s.
        let mut s = setup(0.0);
        s.robots = s.target.clone();
        s.robots[1].heading_rad = 0.5;
        let held = turn_then_hold(s.clone(), -0.2, 2.5);
        assert!(held.converged, "{held:?}");
        assert!(held.final_heading_error_deg < 0.1, "{held:?}");
        // The hold starts within the 1 degree bound, 0.09 s before the turn
        // ends: only that last degree is in the window (0.059 degrees
        // measured); the last 10 s, the turn's 29 degrees with it, would
        // give about 7.
        assert!(held.heading_jitter_deg < 0.12, "{held:?}");

        // Turning for the whole 10 s at 0.05 rad/s: never within the
        // bounds after 0.35 s, so the window is the last 10 s, a ramp of
        // 0.5 rad, whose standard deviation is 0.5 / sqrt(12) rad.
        s.robots[1].heading_rad = 0.0;
        let turning = turn_then_hold(s, 0.05, 10.0);
        assert!(!turning.converged);
        let ramp = (0.5 / 12f64.sqrt()).to_degrees();
        assert!(
            (turning.heading_jitter_deg - ramp).abs() < 0.05 * ramp,
            "{} vs {ramp}",
            turning.heading_jitter_deg
        );
    }
}
