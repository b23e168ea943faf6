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

use crate::agent::{Agent, AgentConfig};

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

    /// A command received at `now_s` (real time: the shell's UNIX clock;
    /// lockstep: ignored, the command's stamp is the time). Lockstep
    /// answers with the wheel speeds to apply for the command's frame.
    pub fn on_command(&mut self, cmd: &VelocityCommand, now_s: f64) -> Option<Actuation> {
        self.counters.received += 1;
        let now = match self.mode {
            AgentMode::Lockstep => cmd.stamp_s,
            AgentMode::Realtime => now_s,
        };
        if let Err(r) = self.agent.on_command(cmd, now) {
            self.counters.dropped += 1;
            self.problem = Some(r.to_string());
        }
        match self.mode {
            AgentMode::Lockstep => {
                let wheels = self.agent.tick(now);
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

    /// Real time: the wheel speeds to apply now (a stop once the command
    /// expired or the watchdog fired).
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
            invalid: c.invalid,
            wrong_robot: c.wrong_robot,
            watchdog_stops: c.watchdog_stops,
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
