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

use protocol::{
    Actuation, AgentDetail, Counters, NodeDetail, NodeStatus, RobotId, Role, VelocityCommand,
    WheelSpeeds,
};

use crate::agent::{Agent, AgentConfig, Clocks};

/// The agent's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgentMode {
    /// Simulated time carried by the commands; one answer per command.
    Lockstep,
    /// The shell's clock and timer.
    Realtime,
}

/// One robot's agent node.
#[derive(Debug, Clone)]
pub struct AgentNode {
    agent: Agent,
    mode: AgentMode,
    sequence: u64,
    counters: Counters,
    problem: Option<String>,
}

impl AgentNode {
    /// A stopped agent.
    pub fn new(config: AgentConfig, mode: AgentMode) -> Self {
        Self {
            agent: Agent::new(config),
            mode,
            sequence: 0,
            counters: Counters::default(),
            problem: None,
        }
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
            AgentMode::Lockstep => Clocks::same(cmd.stamp_s),
            AgentMode::Realtime => now,
        };
        if let Err(r) = self.agent.on_command_at(cmd, now) {
            self.counters.dropped += 1;
            self.problem = Some(r.to_string());
        }
        match self.mode {
            AgentMode::Lockstep => {
                let wheels = self.agent.tick(now.mono_s);
                Some(self.actuation(wheels, Some(cmd.frame)))
            }
            AgentMode::Realtime => None,
        }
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
        }
    }

    /// The status report.
    pub fn status(&self, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::Agent,
            id: self.robot().to_string(),
            counters: self.counters,
            detail: NodeDetail::Agent(self.detail()),
            problem: self.problem.clone(),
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

    /// Lockstep: every command, accepted or not, is answered once, naming
    /// its frame, with the wheel speeds the agent applies.
    #[test]
    fn lockstep_answers_every_command_with_its_frame() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), AgentMode::Lockstep);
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

    /// Real time: commands answer nothing; the timer drives, and stops the
    /// robot once the watchdog (250 ms) passes without a command.
    #[test]
    fn realtime_timer_drives_and_the_watchdog_stops() {
        let mut a = AgentNode::new(AgentConfig::khepera(3), AgentMode::Realtime);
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
}
