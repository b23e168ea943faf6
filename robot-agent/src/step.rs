//! The agent node's pure step: what an agent does with each command and
//! each tick, without a network or a clock. The Zenoh shell ([`crate::node`],
//! feature `node`) receives, calls these methods and hands the wheel speeds
//! to its driver; the in-process runner (`system::runner`) calls the very
//! same methods.
//!
//! - Lockstep: time is the command's stamp; every command is answered at
//!   once with one [`Actuation`] naming its frame, which the world waits for.
//! - Real time: commands only update the agent; [`AgentNode::on_timer`]
//!   drives the robot on the shell's own timer, so the watchdog stops it
//!   when commands stop coming.
//! - Several cameras' control units: [`AgentNode::on_motion`] sums the
//!   units' fresh motion vectors ([`crate::combine`]) into one command of
//!   the agent's own numbering, applied as a received command is (the
//!   same caps, staleness, watchdog and stops). In lockstep, an agent told
//!   its units ([`AgentNode::with_lockstep_units`]) answers frame k once
//!   every one of them has said what it did with k (its [`UnitStatus`],
//!   `AgentInput::UnitView`) and each that drove this robot sent its
//!   vector of k: whatever the order they came in, the answer is the law
//!   of the sum of them all. Without units named, each vector is answered
//!   at once, like a command (one unit per robot).
//! - Either clock: [`AgentNode::on_estop`] takes the operator's emergency
//!   stop (real time answers an engaged one with a stop to send at once),
//!   [`AgentNode::on_operator`] the operator consoles' liveliness
//!   (`require_operator`); [`AgentNode::latch`] is what the node answers
//!   to a latch query.

use protocol::agent_to_ros2::Odometry;
use protocol::step::{Level, Now, Outputs, Step};
use protocol::{
    Actuation, AgentDetail, Counters, EmergencyStop, NodeDetail, NodeStatus, RobotId,
    RobotOdometry, Role, UnitMotion, UnitStatus, VelocityCommand, WheelSpeeds,
};

use crate::agent::{Agent, AgentConfig, Clocks};
use crate::avoid::Avoider;
use crate::combine::{Combiner, UnitVector};

/// The node's clock (lockstep: simulated time carried by the messages,
/// one answer per message; real time: the shell's clock).
pub use protocol::Clock;

/// One robot's agent node.
#[derive(Debug, Clone)]
pub struct AgentNode {
    agent: Agent,
    mode: Clock,
    sequence: u64,
    counters: Counters,
    problem: Option<String>,
    latch: EmergencyStop,
    online: bool,
    odometry: Option<RobotOdometry>,
    odometry_invalid: u64,
    combiner: Combiner,
    motion_sequence: u64,
    // The safety filter on the command of the units' vectors.
    avoid: Option<Avoider>,
    // Lockstep with several units: the units that answer every frame, and
    // what came of each frame not answered yet.
    lockstep_units: Vec<String>,
    waiting: std::collections::BTreeMap<u64, FrameWait>,
    answered_up_to: Option<u64>,
}

/// Lockstep with several units: what came of one frame so far.
#[derive(Debug, Clone, Default)]
struct FrameWait {
    /// Each unit's view came: whether it drove this robot.
    views: std::collections::BTreeMap<String, bool>,
    /// The units whose vector of this frame came.
    vectors: std::collections::BTreeSet<String>,
    /// The frame's time.
    stamp_s: f64,
}

/// Frames an agent waits on at most (older ones are forgotten: the world
/// gave up on them).
const MAX_WAITING_FRAMES: usize = 64;

/// What a change of the robot's link (a serial robot's answers) means
/// for the agent: alive (its liveliness token declared) only while the
/// robot answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkChange {
    /// The robot answers again: declare the agent alive; a status is due.
    Online,
    /// It stopped answering: withdraw the agent (the controller sees it
    /// offline); a status is due.
    Offline,
    /// Still not answering, for another reason: a status is due.
    Problem,
    /// Nothing new.
    Unchanged,
}

/// What an agent's step takes ([`Step`] for [`AgentNode`]).
#[derive(Debug, Clone, PartialEq)]
pub enum AgentInput {
    /// A command for its robot.
    Command(VelocityCommand),
    /// A camera's control unit's motion vector, with the camera its key
    /// names.
    Motion {
        /// The key's camera.
        camera: String,
        /// The vector.
        motion: UnitMotion,
    },
    /// A camera's control unit's view of a frame (`unit/<cam>/status`):
    /// lockstep with several units answers a frame once every unit's came.
    UnitView(UnitStatus),
    /// A message that did not decode (what and why, for the log).
    Invalid(String),
    /// Real time: the control tick (the wheel speeds to apply now).
    Timer,
    /// The operator's emergency stop, engaged or released.
    EStop(EmergencyStop),
    /// Whether an operator console is alive (`require_operator`).
    Operator(bool),
    /// The robot's link: `up` when it acknowledged its last command, else
    /// why not.
    Link {
        /// The robot answers.
        up: bool,
        /// Why not, when it does not.
        problem: Option<String>,
    },
    /// The robot's own odometry (a ROS 2 robot's `nav_msgs/Odometry`,
    /// with `--odom-topic`), or why a message of it did not decode.
    Odometry(Result<Odometry, String>),
    /// The periodic status is due.
    Status,
    /// The end: the robot's stop, and the final status; `error` is why
    /// the loop ended, when it failed.
    Halt {
        /// The failure that ended the loop.
        error: Option<String>,
    },
}

impl Step for AgentNode {
    type Input = AgentInput;
    type Message = Actuation;

    /// One input at `now` (the shell's UNIX and monotonic clocks; in
    /// lockstep a command's stamp is the time). The wheel speeds to send
    /// come first in the outputs; an engaged stop is one of them at once.
    fn step(&mut self, now: Now, input: AgentInput) -> Outputs<Actuation> {
        match input {
            AgentInput::Command(cmd) => Outputs::messages(self.on_command(&cmd, now)),
            AgentInput::Motion { camera, motion } => {
                let (answer, dropped) = self.on_motion(&camera, &motion, now);
                let out = Outputs::messages(answer);
                match dropped {
                    Some(why) => out.log(Level::Warn, why),
                    None => out,
                }
            }
            AgentInput::UnitView(view) => Outputs::messages(self.on_unit_view(&view)),
            AgentInput::Invalid(why) => {
                self.on_invalid();
                Outputs::none().log(Level::Warn, why)
            }
            AgentInput::Timer => Outputs::messages([self.on_timer(now.mono_s)]),
            AgentInput::EStop(stop) => {
                let out = Outputs::messages(self.on_estop(&stop));
                let line = match (stop.engaged, self.agent.hold()) {
                    (true, _) => {
                        format!("emergency stop ({}): robot stopped, latched", stop.reason)
                    }
                    (false, None) => format!("emergency stop released ({})", stop.reason),
                    (false, Some(h)) => {
                        format!("emergency stop released ({}); still held: {h}", stop.reason)
                    }
                };
                let level = if stop.engaged {
                    Level::Warn
                } else {
                    Level::Info
                };
                out.log(level, line).with_status(self.status(false))
            }
            AgentInput::Operator(present) => {
                let stop = self.on_operator(present);
                let mut out = Outputs::none();
                if stop.is_some() {
                    out = out.log(
                        Level::Warn,
                        "the operator's console went away: robot stopped, latched (require_operator)",
                    );
                }
                out.messages.extend(stop);
                out.with_status(self.status(false))
            }
            AgentInput::Link { up, problem } => {
                let why = problem.clone();
                match self.on_link(up, problem) {
                    LinkChange::Online => Outputs::none()
                        .with_alive(true)
                        .log(Level::Info, "robot answers")
                        .with_status(self.status(false)),
                    LinkChange::Offline => Outputs::none()
                        .with_alive(false)
                        .log(
                            Level::Warn,
                            format!(
                                "robot lost: offline until it answers ({})",
                                why.unwrap_or_default()
                            ),
                        )
                        .with_status(self.status(false)),
                    LinkChange::Problem => Outputs::status(self.status(false)),
                    LinkChange::Unchanged => Outputs::none(),
                }
            }
            AgentInput::Odometry(Ok(o)) => {
                self.on_odometry(&o);
                Outputs::none()
            }
            AgentInput::Odometry(Err(why)) => {
                self.odometry_invalid += 1;
                // The first and every 100th: a robot that keeps sending
                // bad odometry does not flood the log.
                match self.odometry_invalid % 100 == 1 {
                    true => Outputs::none().log(
                        Level::Warn,
                        format!("odometry dropped ({} so far): {why}", self.odometry_invalid),
                    ),
                    false => Outputs::none(),
                }
            }
            AgentInput::Status => Outputs::status(self.status(false)),
            AgentInput::Halt { error } => {
                if let Some(e) = error {
                    self.on_driver_error(format!("the agent ended: {e}"));
                }
                let stop = self.halt();
                Outputs::messages([stop])
                    .with_alive(false)
                    .with_status(self.status(true))
            }
        }
    }

    fn status(&self, final_report: bool) -> NodeStatus {
        AgentNode::status(self, final_report)
    }
}

impl AgentNode {
    /// A stopped agent.
    pub fn new(config: AgentConfig, mode: Clock) -> Self {
        Self {
            agent: Agent::new(config),
            mode,
            sequence: 0,
            counters: Counters::default(),
            problem: None,
            latch: EmergencyStop::never_engaged(),
            online: true,
            odometry: None,
            odometry_invalid: 0,
            combiner: Combiner::default(),
            motion_sequence: 0,
            avoid: None,
            lockstep_units: Vec::new(),
            waiting: Default::default(),
            answered_up_to: None,
        }
    }

    /// Lockstep with several cameras' units: these units answer every
    /// frame (each with its view, and a vector when it drove this robot),
    /// and the agent answers a frame once they all did (module docs).
    pub fn with_lockstep_units(mut self, units: Vec<String>) -> Self {
        self.lockstep_units = units;
        self
    }

    /// Driven by several units, the safety filter on its own command
    /// ([`crate::avoid`]): the law of the sum of the fresh vectors,
    /// filtered against the neighbours the units told of, before the
    /// agent's caps and watchdog.
    pub fn with_safety(
        mut self,
        config: safety::SafetyConfig,
    ) -> Result<Self, safety::SafetyError> {
        self.avoid = Some(Avoider::new(config)?);
        Ok(self)
    }

    /// Commands its safety filter changed so far (0 without one).
    pub fn avoided(&self) -> u64 {
        self.avoid.as_ref().map_or(0, Avoider::changed)
    }

    /// Lockstep with units named: a unit's view of a frame; the answer to
    /// that frame when it was the last thing the frame waited for. A view
    /// of a unit not named, or of a frame already answered, is ignored.
    pub fn on_unit_view(&mut self, view: &UnitStatus) -> Option<Actuation> {
        if self.mode != Clock::Lockstep || !self.lockstep_units.contains(&view.camera_id) {
            return None;
        }
        let robot = self.robot();
        let w = self.wait_for(view.frame, view.stamp_s)?;
        w.views
            .insert(view.camera_id.clone(), view.driven.contains(&robot));
        self.answer_if_complete(view.frame)
    }

    // The record of frame `frame`, unless it was answered (or forgotten).
    fn wait_for(&mut self, frame: u64, stamp_s: f64) -> Option<&mut FrameWait> {
        if self.answered_up_to.is_some_and(|a| frame <= a) {
            return None;
        }
        while self.waiting.len() >= MAX_WAITING_FRAMES && !self.waiting.contains_key(&frame) {
            self.waiting.pop_first();
        }
        let w = self.waiting.entry(frame).or_default();
        w.stamp_s = stamp_s;
        Some(w)
    }

    // Frame `frame`'s answer, once every named unit's view came and each
    // that drove this robot sent its vector; older frames are forgotten.
    fn answer_if_complete(&mut self, frame: u64) -> Option<Actuation> {
        let w = self.waiting.get(&frame)?;
        let complete = self.lockstep_units.iter().all(|u| match w.views.get(u) {
            Some(true) => w.vectors.contains(u),
            Some(false) => true,
            None => false,
        });
        if !complete {
            return None;
        }
        let (stamp_s, vectors) = (w.stamp_s, !w.vectors.is_empty());
        if vectors {
            self.drive_by_vectors(Clocks::same(stamp_s));
        }
        self.waiting = self.waiting.split_off(&(frame + 1));
        self.answered_up_to = Some(frame);
        let wheels = self.agent.tick(stamp_s);
        Some(self.actuation(wheels, Some(frame)))
    }

    /// The command of the fresh vectors' sum by the law, through the
    /// safety filter when it runs, handed to the agent (its caps,
    /// watchdog and stop rules); with no fresh vector, nothing (counted).
    fn drive_by_vectors(&mut self, now: Clocks) {
        self.motion_sequence += 1;
        let Some(mut cmd) = self.combiner.command(
            self.robot(),
            self.motion_sequence,
            now.unix_s,
            self.agent.config().motion_gains,
        ) else {
            // Stale on arrival: nothing fresh to drive by.
            self.counters.dropped += 1;
            return;
        };
        if let Some(a) = self.avoid.as_mut() {
            // The sum's mean: the way to its place.
            let goal = self.combiner.sum(now.unix_s).map_or([0.0, 0.0], |s| {
                let n = s.units.max(1) as f64;
                [s.vector[0] / n, s.vector[1] / n]
            });
            let near = self.combiner.neighbours();
            let out = a.apply((cmd.linear_mps, cmd.angular_radps), goal, &near);
            cmd.linear_mps = out.linear;
            cmd.angular_radps = out.angular;
        }
        if let Err(r) = self.agent.on_command_at(&cmd, now) {
            self.counters.dropped += 1;
            self.problem = Some(r.to_string());
        }
    }

    /// The robot's latest odometry, for its status.
    fn on_odometry(&mut self, o: &Odometry) {
        let messages = self.odometry.map_or(0, |p| p.messages) + 1;
        self.odometry = Some(RobotOdometry {
            x_m: o.position[0],
            y_m: o.position[1],
            yaw_rad: o.yaw(),
            linear_mps: o.twist.linear[0],
            angular_radps: o.twist.angular[2],
            stamp_s: o.stamp_s(),
            messages,
        });
    }

    /// An agent whose robot is behind a link that must answer first (a
    /// serial robot): not alive until it does ([`AgentNode::on_link`]).
    pub fn behind_link(mut self) -> Self {
        self.online = false;
        self
    }

    /// Whether the agent is alive: its robot answers (always, without a link).
    pub fn online(&self) -> bool {
        self.online
    }

    /// The link's state: `up` when the robot acknowledged the last
    /// command, else why not (`problem`, shown in the status).
    pub fn on_link(&mut self, up: bool, problem: Option<String>) -> LinkChange {
        match (up, self.online) {
            (true, false) => {
                self.online = true;
                self.problem = None;
                LinkChange::Online
            }
            (false, was_online) if self.problem != problem => {
                self.online = false;
                self.problem = problem;
                match was_online {
                    true => LinkChange::Offline,
                    false => LinkChange::Problem,
                }
            }
            _ => LinkChange::Unchanged,
        }
    }

    /// The operator's emergency stop: latched or released. Real time
    /// answers an engaged one with a stop to send at once (lockstep's next
    /// answer is a stop anyway).
    pub fn on_estop(&mut self, stop: &EmergencyStop) -> Option<Actuation> {
        self.counters.received += 1;
        self.latch = stop.clone();
        let held = self
            .agent
            .set_estop(stop.engaged.then_some(stop.reason.as_str()));
        (held && self.mode == Clock::Realtime).then(|| self.actuation(WheelSpeeds::STOP, None))
    }

    /// Whether an operator console is alive (`require_operator`); a loss
    /// is answered, in real time, with a stop to send at once.
    pub fn on_operator(&mut self, present: bool) -> Option<Actuation> {
        let was = self.agent.hold();
        self.agent.set_operator(present);
        let now = self.agent.hold();
        (now.is_some() && now != was && self.mode == Clock::Realtime)
            .then(|| self.actuation(WheelSpeeds::STOP, None))
    }

    /// The last emergency stop or resume applied: the answer to a latch
    /// query.
    pub fn latch(&self) -> &EmergencyStop {
        &self.latch
    }

    /// Its robot.
    pub fn robot(&self) -> RobotId {
        self.agent.config().robot_id
    }

    /// The agent's state machine.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    fn actuation(&mut self, wheels: WheelSpeeds, frame: Option<u64>) -> Actuation {
        self.sequence += 1;
        self.counters.sent += 1;
        Actuation {
            robot_id: self.robot(),
            sequence: self.sequence,
            frame,
            wheels,
        }
    }

    /// A command received at `now` (real time: the shell's UNIX and
    /// monotonic clocks; lockstep: ignored, the command's stamp is the
    /// time). Lockstep answers with the wheel speeds to apply for the
    /// command's frame.
    pub fn on_command(&mut self, cmd: &VelocityCommand, now: Clocks) -> Option<Actuation> {
        self.counters.received += 1;
        let now = match self.mode {
            Clock::Lockstep => Clocks::same(cmd.stamp_s),
            Clock::Realtime => now,
        };
        if let Err(r) = self.agent.on_command_at(cmd, now) {
            self.counters.dropped += 1;
            self.problem = Some(r.to_string());
        }
        match self.mode {
            Clock::Lockstep => {
                let wheels = self.agent.tick(now.mono_s);
                Some(self.actuation(wheels, Some(cmd.frame)))
            }
            Clock::Realtime => None,
        }
    }

    /// A control unit's motion vector received at `now`, its key naming
    /// `camera`: summed with the other units' fresh vectors and applied
    /// as one command (the module docs). Lockstep
    /// answers with the wheel speeds for the vector's frame. A vector for
    /// another robot, from another camera than its key's, or older than
    /// its unit's last is dropped: why, beside the answer (in lockstep
    /// still due).
    pub fn on_motion(
        &mut self,
        camera: &str,
        m: &UnitMotion,
        now: Clocks,
    ) -> (Option<Actuation>, Option<String>) {
        self.counters.received += 1;
        let now = match self.mode {
            Clock::Lockstep => Clocks::same(m.stamp_s),
            Clock::Realtime => now,
        };
        let refused = if m.robot_id != self.robot() {
            Some(format!(
                "a motion vector for robot {} dropped (this is robot {})",
                m.robot_id,
                self.robot()
            ))
        } else if m.camera_id != camera {
            Some(format!(
                "a motion vector from camera {} on camera {camera}'s key dropped",
                m.camera_id
            ))
        } else if !self.combiner.receive(UnitVector {
            camera: m.camera_id.clone(),
            frame: m.frame,
            stamp_s: m.stamp_s,
            valid_for_s: m.valid_for_s,
            ahead: m.ahead_m,
            left: m.left_m,
            neighbours: m.neighbours.clone(),
            scale_refs: m.scale_refs.clone(),
        }) {
            Some(format!(
                "camera {camera}'s motion vector of frame {} dropped (not newer than its last)",
                m.frame
            ))
        } else {
            None
        };
        // In lockstep under several units the robot is driven once per
        // frame, by all of that frame's vectors, when the frame is
        // answered (`answer_if_complete`): a command and a
        // filter step per vector would depend on the order the vectors
        // came in (the filter keeps a count of the frames a robot was
        // held back), and the run would no longer end where the
        // in-process run ends.
        let per_frame = self.mode == Clock::Lockstep && !self.lockstep_units.is_empty();
        if refused.is_some() {
            self.counters.dropped += 1;
        } else if !per_frame {
            self.drive_by_vectors(now);
        }
        let answer = match self.mode {
            // Several units: the frame is answered once all of them spoke.
            Clock::Lockstep if !self.lockstep_units.is_empty() => {
                let accepted = refused.is_none();
                match self.wait_for(m.frame, m.stamp_s) {
                    Some(w) if accepted => {
                        w.vectors.insert(camera.to_string());
                        self.answer_if_complete(m.frame)
                    }
                    _ => None,
                }
            }
            Clock::Lockstep => {
                let wheels = self.agent.tick(now.mono_s);
                Some(self.actuation(wheels, Some(m.frame)))
            }
            Clock::Realtime => None,
        };
        (answer, refused)
    }

    /// A message that did not decode.
    pub fn on_invalid(&mut self) {
        self.counters.received += 1;
        self.counters.invalid += 1;
    }

    /// Real time: the wheel speeds to apply at `now_s` on the monotonic
    /// clock (a stop once the command expired or the watchdog fired).
    pub fn on_timer(&mut self, now_s: f64) -> Actuation {
        let wheels = self.agent.tick(now_s);
        self.actuation(wheels, None)
    }

    /// Shutdown: forget the command and stop.
    pub fn halt(&mut self) -> Actuation {
        self.agent.forget();
        self.actuation(WheelSpeeds::STOP, None)
    }

    /// A driver failed; reported in the status.
    pub fn on_driver_error(&mut self, why: String) {
        self.problem = Some(why);
    }

    /// The driver's state for the status: why the robot does not answer,
    /// or `None` once it does again.
    pub fn set_driver_problem(&mut self, why: Option<String>) {
        self.problem = why;
    }

    /// The problem in the status.
    pub fn driver_problem(&self) -> Option<&str> {
        self.problem.as_deref()
    }

    /// Message counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The agent's own counts.
    pub fn detail(&self) -> AgentDetail {
        let c = self.agent.counters();
        AgentDetail {
            accepted: c.accepted,
            stale: c.stale,
            out_of_order: c.out_of_order,
            sequence_jumps: c.sequence_jumps,
            invalid: c.invalid,
            wrong_robot: c.wrong_robot,
            watchdog_stops: c.watchdog_stops,
            ahead: c.ahead,
            clock_offset_us: self
                .agent
                .clock_offset_s()
                .map(|s| (s * 1e6).round().clamp(-1e15, 1e15) as i64),
            estopped: self.agent.hold().is_some(),
            odometry: self.odometry,
            odometry_invalid: self.odometry_invalid,
        }
    }

    /// The status report.
    pub fn status(&self, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::Agent,
            id: self.robot().to_string(),
            counters: self.counters,
            detail: NodeDetail::Agent(self.detail()),
            problem: match (self.agent.hold(), &self.problem) {
                (Some(h), Some(p)) => Some(format!("{h}; {p}")),
                (Some(h), None) => Some(h.to_string()),
                (None, p) => p.clone(),
            },
            final_report,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(sequence: u64, frame: u64, stamp_s: f64, v: f64) -> VelocityCommand {
        VelocityCommand {
            robot_id: 3,
            sequence,
            frame,
            stamp_s,
            valid_for_s: 0.5,
            linear_mps: v,
            angular_radps: 0.0,
        }
    }

    /// A serial robot's agent is alive only while the robot answers: it
    /// goes online at the first acknowledgement, offline (withdrawn, the
    /// reason in the status) when one fails, and a new reason while down
    /// is a status, not a second withdrawal.
    #[test]
    fn the_link_decides_when_the_agent_is_alive() {
        let plain = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime);
        assert!(plain.online());
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime).behind_link();
        assert!(!a.online());
        assert_eq!(a.on_link(false, None), LinkChange::Unchanged);
        assert_eq!(
            a.on_link(false, Some("port /dev/ttyUSB0: no such file".into())),
            LinkChange::Problem
        );
        assert_eq!(a.on_link(true, None), LinkChange::Online);
        assert!(a.online() && a.driver_problem().is_none());
        assert_eq!(a.on_link(true, None), LinkChange::Unchanged);
        let silent = Some("no reply within 300 ms".to_string());
        assert_eq!(a.on_link(false, silent.clone()), LinkChange::Offline);
        assert_eq!(a.driver_problem(), silent.as_deref());
        assert_eq!(a.status(false).problem, silent);
        assert_eq!(a.on_link(false, silent), LinkChange::Unchanged);
        assert_eq!(
            a.on_link(false, Some("port closed".into())),
            LinkChange::Problem
        );
        assert!(!a.online());
        assert_eq!(a.on_link(true, None), LinkChange::Online);
    }

    /// Through the one step: a serial robot's agent is declared alive at
    /// the first answer and withdrawn when it goes silent, each with its
    /// status and a log line; an engaged stop is a stop to send at once
    /// with its status; the halt is the stop, the withdrawal and the final
    /// status naming the failure.
    #[test]
    fn the_step_hands_the_shell_what_to_do() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime).behind_link();
        let now = Now::same(100.0);
        let up = a.step(
            now,
            AgentInput::Link {
                up: true,
                problem: None,
            },
        );
        assert_eq!((up.alive, up.messages.len()), (Some(true), 0));
        assert_eq!(up.status.as_ref().map(|s| s.final_report), Some(false));
        assert_eq!(up.log[0].text, "robot answers");
        let same = a.step(
            now,
            AgentInput::Link {
                up: true,
                problem: None,
            },
        );
        assert_eq!(same, Outputs::none());
        let down = a.step(
            now,
            AgentInput::Link {
                up: false,
                problem: Some("no reply within 300 ms".into()),
            },
        );
        assert_eq!(down.alive, Some(false));
        assert_eq!(
            down.status.and_then(|s| s.problem).as_deref(),
            Some("no reply within 300 ms")
        );
        assert_eq!(down.log[0].level, Level::Warn);
        a.step(now, AgentInput::Command(cmd(1, 0, 100.0, 0.02)));
        let moving = a.step(Now::same(100.02), AgentInput::Timer);
        assert_ne!(moving.messages[0].wheels, WheelSpeeds::STOP);
        let stop = a.step(now, AgentInput::EStop(estop(true)));
        assert_eq!(stop.messages.len(), 1);
        assert_eq!(stop.messages[0].wheels, WheelSpeeds::STOP);
        assert_eq!(stop.messages[0].sequence, moving.messages[0].sequence + 1);
        assert!(stop.status.is_some() && stop.log[0].level == Level::Warn);
        let bad = a.step(
            now,
            AgentInput::Invalid("dropped VelocityCommand: short".into()),
        );
        assert_eq!((bad.messages.len(), bad.log.len()), (0, 1));
        assert_eq!(a.counters().invalid, 1);
        let end = a.step(
            now,
            AgentInput::Halt {
                error: Some("port closed".into()),
            },
        );
        assert_eq!(end.messages[0].wheels, WheelSpeeds::STOP);
        assert_eq!(end.alive, Some(false));
        let last = end.status.expect("the final status");
        assert!(last.final_report);
        assert!(
            last.problem
                .as_deref()
                .unwrap_or("")
                .contains("the agent ended: port closed"),
            "{last:?}"
        );
    }

    /// Lockstep: every command, accepted or not, is answered once, naming
    /// its frame, with the wheel speeds the agent applies.
    #[test]
    fn lockstep_answers_every_command_with_its_frame() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Lockstep);
        let first = a
            .on_command(&cmd(1, 10, 1.0, 0.02), Clocks::same(99.0))
            .expect("an answer");
        assert_eq!(
            (first.robot_id, first.sequence, first.frame),
            (3, 1, Some(10))
        );
        let speed = first.wheels.left_radps;
        assert!(speed > 0.0 && (speed - first.wheels.right_radps).abs() < 1e-12);
        // Out of order: refused, the last command still applies.
        let second = a
            .on_command(&cmd(1, 11, 1.1, 0.01), Clocks::same(99.0))
            .expect("an answer");
        assert_eq!((second.sequence, second.frame), (2, Some(11)));
        assert_eq!(second.wheels, first.wheels);
        assert_eq!(a.detail().out_of_order, 1);
        assert_eq!(a.counters().dropped, 1);
        assert_eq!(a.counters().sent, 2);
        assert_eq!(a.halt().wheels, WheelSpeeds::STOP);
    }

    fn estop(engaged: bool) -> EmergencyStop {
        EmergencyStop {
            engaged,
            stamp_s: 0.0,
            reason: "test".into(),
        }
    }

    /// The latched stop: an engaged one is answered with a stop at once,
    /// every tick stops while commands keep coming (still checked and
    /// counted), the latch answers engaged; after the resume the next
    /// valid command drives.
    #[test]
    fn the_latched_stop_holds_until_resumed() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime);
        a.on_command(&cmd(1, 0, 100.0, 0.02), Clocks::same(100.0));
        assert_ne!(a.on_timer(100.02).wheels, WheelSpeeds::STOP);
        let now = a.on_estop(&estop(true)).expect("a stop at once");
        assert_eq!(now.wheels, WheelSpeeds::STOP);
        assert!(a.latch().engaged);
        for k in 2..20u64 {
            let t = 100.0 + k as f64 * 0.03;
            a.on_command(&cmd(k, 0, t, 0.02), Clocks::same(t));
            assert_eq!(a.on_timer(t + 0.01).wheels, WheelSpeeds::STOP, "{k}");
        }
        assert_eq!(a.detail().accepted, 19);
        assert!(a.detail().estopped);
        let problem = a.status(false).problem.expect("the hold is reported");
        assert!(
            problem.contains("emergency stop latched (test)"),
            "{problem}"
        );
        assert_eq!(a.on_estop(&estop(false)), None);
        assert!(!a.detail().estopped);
        // The last command taken during the latch (0.57 s, fresh) drives.
        assert_ne!(a.on_timer(100.6).wheels, WheelSpeeds::STOP);
        // A second stop forgets it; two engaged stops in a row are one
        // latch; after the resume only a new command drives.
        a.on_estop(&estop(true));
        a.on_estop(&estop(true));
        assert_eq!(a.agent().counters().estops, 2);
        a.on_estop(&estop(false));
        assert_eq!(a.on_timer(100.61).wheels, WheelSpeeds::STOP);
        a.on_command(&cmd(20, 0, 100.65, 0.02), Clocks::same(100.65));
        assert_ne!(a.on_timer(100.66).wheels, WheelSpeeds::STOP);
        assert_eq!(a.status(false).problem, None);
    }

    /// `require_operator`: held until a console is alive, latched when the
    /// last one goes (a console's return does not release it), released by
    /// a resume only while one is alive.
    #[test]
    fn require_operator_holds_without_a_console_and_latches_on_its_loss() {
        let mut config = AgentConfig::khepera(3);
        config.require_operator = true;
        let mut a = AgentNode::new(config, Clock::Realtime);
        let drive = |a: &mut AgentNode, k: u64| {
            let t = 100.0 + k as f64 * 0.03;
            a.on_command(&cmd(k, 0, t, 0.02), Clocks::same(t));
            a.on_timer(t + 0.01).wheels != WheelSpeeds::STOP
        };
        assert!(!drive(&mut a, 1), "no console yet");
        assert_eq!(a.on_operator(true), None);
        assert!(drive(&mut a, 2));
        let stop = a.on_operator(false).expect("a stop at once");
        assert_eq!(stop.wheels, WheelSpeeds::STOP);
        assert!(!drive(&mut a, 3));
        a.on_operator(true);
        assert!(
            !drive(&mut a, 4),
            "latched, not released by the console's return"
        );
        a.on_operator(false);
        a.on_estop(&estop(false));
        assert!(
            !drive(&mut a, 5),
            "a resume without a console is no release"
        );
        a.on_operator(true);
        assert!(!drive(&mut a, 6));
        a.on_estop(&estop(false));
        assert!(drive(&mut a, 7));
        assert_eq!(a.agent().counters().estops, 1);
    }

    /// Real time: commands answer nothing; the timer drives, and stops the
    /// robot once the watchdog (250 ms) passes without a command.
    #[test]
    fn realtime_timer_drives_and_the_watchdog_stops() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime);
        assert_eq!(
            a.on_command(&cmd(1, 0, 100.0, 0.02), Clocks::same(100.0)),
            None
        );
        assert_ne!(a.on_timer(100.1).wheels, WheelSpeeds::STOP);
        assert_eq!(a.on_timer(100.3).wheels, WheelSpeeds::STOP);
        assert_eq!(a.detail().watchdog_stops, 1);
        assert_eq!(a.detail().clock_offset_us, Some(0));
        let st = a.status(true);
        assert_eq!(
            (st.role, st.id.as_str(), st.final_report),
            (Role::Agent, "3", true)
        );
    }

    /// The robot's odometry reaches its status: the pose (yaw from the
    /// quaternion), the speed and the count; a bad message is counted,
    /// logged the first time, and changes nothing; no wheel speeds either
    /// way.
    #[test]
    fn odometry_reaches_the_status_and_bad_odometry_is_counted() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime);
        let now = Now {
            unix_s: 100.0,
            mono_s: 1.0,
        };
        assert_eq!(a.detail().odometry, None);
        let half = std::f64::consts::FRAC_PI_4; // a quarter turn: yaw pi/2
        let o = Odometry {
            stamp: protocol::agent_to_ros2::Time {
                sec: 99,
                nanosec: 500_000_000,
            },
            position: [0.25, -0.5, 0.0],
            orientation: [0.0, 0.0, half.sin(), half.cos()],
            twist: protocol::agent_to_ros2::Twist::planar(0.02, 0.1),
            ..Odometry::default()
        };
        let out = a.step(now, AgentInput::Odometry(Ok(o.clone())));
        assert!(out.messages.is_empty() && out.log.is_empty());
        a.step(now, AgentInput::Odometry(Ok(o)));
        let got = a.detail().odometry.expect("odometry");
        assert_eq!((got.x_m, got.y_m), (0.25, -0.5));
        assert!((got.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!((got.linear_mps, got.angular_radps), (0.02, 0.1));
        assert_eq!((got.stamp_s, got.messages), (99.5, 2));
        let bad = a.step(now, AgentInput::Odometry(Err("truncated".into())));
        assert!(bad.messages.is_empty());
        assert_eq!(bad.log.len(), 1, "the first bad one is logged");
        let again = a.step(now, AgentInput::Odometry(Err("truncated".into())));
        assert!(again.log.is_empty(), "not every one");
        assert_eq!(a.detail().odometry_invalid, 2);
        assert_eq!(a.detail().odometry, Some(got), "kept");
    }

    fn motion(camera: &str, robot: RobotId, frame: u64, ahead: f64, left: f64) -> UnitMotion {
        UnitMotion {
            robot_id: robot,
            frame,
            stamp_s: 100.0,
            valid_for_s: 0.5,
            ahead_m: ahead,
            left_m: left,
            camera_id: camera.into(),
            scale_refs: vec![],
            neighbours: vec![],
        }
    }

    fn from_key(camera: &str, motion: UnitMotion) -> AgentInput {
        AgentInput::Motion {
            camera: camera.into(),
            motion,
        }
    }

    /// With the safety filter (`with_safety`, `crate::avoid`): the same
    /// vector, 0.3 m ahead (v = 0.03 m/s by the law, the Khepera's cap),
    /// drives the robot while its unit tells of nobody near; with a
    /// neighbour 0.137 m ahead facing it (under the 0.137 m its point
    /// keeps) the robot only backs off, and the filter counts the command it
    /// changed; a neighbour behind it changes nothing.
    #[test]
    fn with_the_filter_a_neighbour_ahead_stops_the_robot() {
        let safety = safety::SafetyConfig {
            max_speed_mps: 0.03,
            ..Default::default()
        };
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime)
            .with_safety(safety)
            .unwrap();
        let at = |k: u64| Now {
            unix_s: 100.0 + 0.1 * k as f64,
            mono_s: 1.0 + 0.1 * k as f64,
        };
        let with = |k: u64, near: Vec<protocol::Neighbour>| UnitMotion {
            stamp_s: 100.0 + 0.1 * k as f64,
            neighbours: near,
            ..motion("cam0", 3, k, 0.3, 0.0)
        };
        let wheels_at = |a: &mut AgentNode, k: u64, near: Vec<protocol::Neighbour>| {
            a.step(at(k), from_key("cam0", with(k, near)));
            a.on_timer(at(k).mono_s + 0.01).wheels
        };
        let free = wheels_at(&mut a, 1, vec![]);
        assert!((free.left_radps - 0.03 / 0.0205).abs() < 1e-9, "{free:?}");
        assert_eq!(a.avoided(), 0);
        let n = |ahead: f64| protocol::Neighbour {
            robot_id: 4,
            ahead_m: ahead,
            left_m: 0.0,
            heading_rad: Some(std::f64::consts::PI),
            goal_m: None,
        };
        let held = wheels_at(&mut a, 2, vec![n(0.137)]);
        // It may only back off (a few tenths of a millimetre a second).
        assert!(
            held.left_radps <= 0.0 && held.left_radps > -0.05,
            "{held:?}"
        );
        assert!(
            (held.right_radps - held.left_radps).abs() < 1e-9,
            "{held:?}"
        );
        assert_eq!(a.avoided(), 1);
        let behind = wheels_at(&mut a, 3, vec![n(-0.2)]);
        assert_eq!(behind, free);
    }

    /// Several cameras' units: the vectors for this robot sum and drive it
    /// by the law through the agent's own rules. By hand, with k_v = 0.1
    /// and k_w = 1: 0.1 m + 0.05 m ahead is v = 0.015 m/s, both wheels
    /// 0.015 / 0.0205 = 0.73171 rad/s; unit 0 then 0.05 ahead and 0.1 to
    /// the left: the sum 0.1 ahead, 0.1 left, v = 0.1 x 0.14142, omega =
    /// pi/4, wheels (v -+ omega 0.0442) / 0.0205. A vector for another
    /// robot or on another camera's key is dropped and logged; the
    /// watchdog (250 ms) stops the robot when no vector comes.
    #[test]
    fn the_units_vectors_sum_and_drive_by_the_law() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Realtime);
        let now = Now {
            unix_s: 100.0,
            mono_s: 1.0,
        };
        for (cam, ahead) in [("cam0", 0.1), ("cam1", 0.05)] {
            let out = a.step(now, from_key(cam, motion(cam, 3, 1, ahead, 0.0)));
            assert!(out.messages.is_empty() && out.log.is_empty(), "{out:?}");
        }
        let w = a.on_timer(1.01).wheels;
        assert!((w.left_radps - 0.731_707).abs() < 1e-5, "{w:?}");
        assert!((w.right_radps - w.left_radps).abs() < 1e-12, "{w:?}");
        let later = Now {
            unix_s: 100.05,
            mono_s: 1.05,
        };
        let turn = UnitMotion {
            stamp_s: 100.05,
            ..motion("cam0", 3, 2, 0.05, 0.1)
        };
        a.step(later, from_key("cam0", turn));
        let (v, omega) = (0.1 * 0.02f64.sqrt(), std::f64::consts::FRAC_PI_4);
        let w = a.on_timer(1.06).wheels;
        let half_base = 0.0884 / 2.0;
        assert!(
            (w.left_radps - (v - omega * half_base) / 0.0205).abs() < 1e-9
                && (w.right_radps - (v + omega * half_base) / 0.0205).abs() < 1e-9,
            "{w:?}"
        );
        let before = a.counters();
        for (key, m) in [
            ("cam0", motion("cam0", 4, 3, 0.1, 0.0)),
            ("cam1", motion("cam0", 3, 3, 0.1, 0.0)),
            ("cam1", motion("cam1", 3, 0, 0.1, 0.0)),
        ] {
            let out = a.step(later, from_key(key, m));
            assert!(out.messages.is_empty());
            assert_eq!(out.log.len(), 1, "dropped and said: {out:?}");
        }
        assert_eq!(a.counters().dropped, before.dropped + 3);
        assert_eq!(
            a.on_timer(1.07).wheels,
            w,
            "the dropped ones changed nothing"
        );
        assert_eq!(a.on_timer(1.35).wheels, WheelSpeeds::STOP, "the watchdog");
    }

    /// In lockstep a vector is answered at once with the wheel speeds for
    /// its frame (time: its stamp), a dropped one too (the world is
    /// waiting for it): with the robot's last command.
    #[test]
    fn in_lockstep_each_vector_is_answered_for_its_frame() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Lockstep);
        let out = a.step(
            Now::same(0.0),
            from_key("cam0", motion("cam0", 3, 7, 0.1, 0.0)),
        );
        assert_eq!(out.messages.len(), 1);
        assert_eq!(out.messages[0].frame, Some(7));
        assert!((out.messages[0].wheels.left_radps - 0.01 / 0.0205).abs() < 1e-9);
        let out = a.step(
            Now::same(0.0),
            from_key("cam1", motion("cam0", 3, 8, 0.1, 0.0)),
        );
        assert_eq!((out.messages.len(), out.log.len()), (1, 1));
        assert_eq!(out.messages[0].frame, Some(8));
    }

    fn view(camera: &str, frame: u64, driven: &[RobotId]) -> AgentInput {
        AgentInput::UnitView(UnitStatus {
            camera_id: camera.into(),
            frame,
            stamp_s: 100.0 + 0.1 * frame as f64,
            seen: driven.to_vec(),
            driven: driven.to_vec(),
            cost_m2: 0.0,
        })
    }

    /// Lockstep with units a and b named: a frame is answered once both
    /// views came and each unit that drove the robot sent its vector,
    /// whatever the order. By hand (k_v = 0.1): frame 5, a drives it
    /// 0.1 m ahead, b does not see it: both wheels 0.01 / 0.0205 rad/s,
    /// answered on the last of the three messages. Frame 6, both drive
    /// it (0.1 and 0.05 ahead): 0.015 / 0.0205, on the last of four. A
    /// view of a frame answered, of a unit not named, or a forged vector
    /// (camera b's key, naming a) answers nothing.
    #[test]
    fn in_lockstep_with_units_a_frame_is_answered_once_every_unit_spoke() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), Clock::Lockstep)
            .with_lockstep_units(vec!["a".into(), "b".into()]);
        let t = Now::same(100.0);
        // Camera `key`'s key, a vector naming `camera`, stamped with its
        // frame's time.
        let at = |key: &str, camera: &str, frame: u64, ahead: f64| {
            let stamp_s = 100.0 + 0.1 * frame as f64;
            from_key(
                key,
                UnitMotion {
                    stamp_s,
                    ..motion(camera, 3, frame, ahead, 0.0)
                },
            )
        };
        let answers = |a: &mut AgentNode, inputs: Vec<AgentInput>| -> Vec<Vec<Actuation>> {
            inputs.into_iter().map(|i| a.step(t, i).messages).collect()
        };
        let got = answers(
            &mut a,
            vec![
                view("b", 5, &[1, 2]),
                at("a", "a", 5, 0.1),
                view("z", 5, &[3]),
                view("a", 5, &[3, 4]),
            ],
        );
        assert!(got[..3].iter().all(Vec::is_empty), "{got:?}");
        assert_eq!(got[3].len(), 1);
        assert_eq!(got[3][0].frame, Some(5));
        assert!((got[3][0].wheels.left_radps - 0.01 / 0.0205).abs() < 1e-9);
        assert_eq!(got[3][0].wheels.left_radps, got[3][0].wheels.right_radps);
        let got = answers(
            &mut a,
            vec![
                view("a", 6, &[3]),
                at("b", "b", 6, 0.05),
                view("b", 6, &[3]),
                view("a", 5, &[3]),
                at("b", "a", 6, 0.3),
                at("a", "a", 6, 0.1),
            ],
        );
        assert!(got[..5].iter().all(Vec::is_empty), "{got:?}");
        assert_eq!(got[5].len(), 1);
        assert_eq!(got[5][0].frame, Some(6));
        assert!((got[5][0].wheels.left_radps - 0.015 / 0.0205).abs() < 1e-9);
        // Frame 7: unit b said nothing (its camera made no frame): no
        // answer, the world gives up on it; frame 8 is answered alone.
        let got = answers(
            &mut a,
            vec![
                view("a", 7, &[]),
                view("a", 8, &[]),
                view("b", 8, &[]),
                view("b", 7, &[]),
            ],
        );
        assert!(got[0].is_empty() && got[1].is_empty() && got[3].is_empty());
        assert_eq!(got[2].len(), 1);
        assert_eq!(got[2][0].frame, Some(8));
    }
}
