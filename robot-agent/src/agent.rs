//! The agent's state machine: command validation, clamping and the watchdog.
//!
//! Two clocks ([`Clocks`]): the UNIX clock, only to judge a command's stamp
//! (set by the controller's machine), and a monotonic clock for everything
//! that stops the robot, so a clock step (NTP) neither keeps a robot
//! driving nor stops it early.
//!
//! A command is accepted when it is for this robot, every number is finite,
//! its validity is positive, it is not already stale on arrival
//! (`unix - stamp > valid_for`) nor stamped more than
//! [`AgentConfig::max_clock_ahead_s`] (1 s by default) ahead of this robot's
//! UNIX clock (the controller's clock and the robot's disagree, and the
//! staleness check would mean nothing), and its sequence number is above
//! the last accepted one. The stamp minus the robot's clock at arrival is
//! kept ([`Agent::clock_offset_s`]: the clocks' offset plus the latency). An
//! accepted command is applied until it expires (what is left of its
//! validity on arrival, never more than `valid_for`, counted on the
//! monotonic clock from its arrival) or until the watchdog timeout passes
//! without a newer one, whichever comes first; then the robot is stopped.
//! After a watchdog
//! stop the sequence history is forgotten, so a restarted controller (whose
//! numbering starts again) is obeyed.
//!
//! Holds: while the operator's emergency stop is latched
//! ([`Agent::set_estop`]), or, with [`AgentConfig::require_operator`],
//! while no operator console is alive or after the last one was lost
//! ([`Agent::set_operator`]), every tick is a stop whatever the commands
//! say. Commands are still checked and counted meanwhile; only a resume
//! releases the latch, and the robot then follows the next valid command.
//!
//! A command whose sequence jumps more than [`MAX_SEQUENCE_JUMP`] past the
//! last accepted one is refused: the controller being followed numbers its
//! commands one by one, and any gap long enough to skip that many has
//! already fired the watchdog and cleared the history. So one forged
//! command with a huge number neither moves the robot nor locks its
//! controller out.

use protocol::{RobotId, VelocityCommand, WheelSpeeds};
use thiserror::Error;

use crate::combine::MotionGains;
use crate::drive::DiffDrive;
use crate::driver::{DriverError, RobotDriver};

/// The largest step in sequence number accepted from the controller being
/// followed (its own numbering goes up by one per command; at 30 commands a
/// second a 250 ms watchdog clears the history after 8 missing ones).
pub const MAX_SEQUENCE_JUMP: u64 = 1000;

/// Default watchdog timeout, seconds.
pub const DEFAULT_WATCHDOG_S: f64 = 0.25;

/// Default [`AgentConfig::max_clock_ahead_s`], seconds.
pub const DEFAULT_MAX_CLOCK_AHEAD_S: f64 = 1.0;

/// The times a command arrives at, or a tick happens at, seconds: the
/// UNIX clock (wall time, may step; compared with stamps only) and a
/// monotonic clock (any origin; the watchdog and the expiry). Every
/// node's step takes the same [`protocol::Now`].
pub use protocol::step::Now as Clocks;

/// An agent's configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentConfig {
    /// The robot this agent drives.
    pub robot_id: RobotId,
    /// Its drive geometry and wheel limit.
    pub drive: DiffDrive,
    /// Largest |v|, m/s; `None` for the wheel limit alone.
    pub max_linear_mps: Option<f64>,
    /// Largest |omega|, rad/s; `None` for the wheel limit alone.
    pub max_angular_radps: Option<f64>,
    /// Stop when no valid command arrived for this long, seconds.
    pub watchdog_timeout_s: f64,
    /// Refuse a command stamped more than this ahead of the robot's UNIX
    /// clock, seconds.
    pub max_clock_ahead_s: f64,
    /// Hold the robot stopped while no operator console is alive, and
    /// latch the stop when the last one goes (a dead-man option).
    pub require_operator: bool,
    /// Several cameras: the gains of the law that drives by the sum of
    /// the control units' motion vectors ([`crate::combine`]).
    pub motion_gains: MotionGains,
}

impl AgentConfig {
    /// A Khepera III capped at the paper's 3 cm/s, 250 ms watchdog.
    pub fn khepera(robot_id: RobotId) -> Self {
        Self {
            robot_id,
            drive: DiffDrive::KHEPERA_III,
            max_linear_mps: Some(0.03),
            max_angular_radps: None,
            watchdog_timeout_s: DEFAULT_WATCHDOG_S,
            max_clock_ahead_s: DEFAULT_MAX_CLOCK_AHEAD_S,
            require_operator: false,
            motion_gains: MotionGains::default(),
        }
    }
}

/// The longest watchdog timeout accepted, seconds: a robot that heard
/// nothing for longer than this is stopped whatever the settings say.
pub const MAX_WATCHDOG_S: f64 = 10.0;

/// A setting of [`AgentConfig`] out of its range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{field} = {value}: {why}")]
pub struct ConfigError {
    /// The setting, by its field name.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub why: &'static str,
}

impl AgentConfig {
    /// Every limit finite and positive (a negative cap would reverse the
    /// robot, a NaN one would cap nothing), the watchdog at most
    /// [`MAX_WATCHDOG_S`], the geometry positive.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value,
                    why: "must be a positive finite number",
                })
            }
        };
        if let Some(v) = self.max_linear_mps {
            positive("max_linear_mps", v)?;
        }
        if let Some(v) = self.max_angular_radps {
            positive("max_angular_radps", v)?;
        }
        positive("watchdog_timeout_s", self.watchdog_timeout_s)?;
        if self.watchdog_timeout_s > MAX_WATCHDOG_S {
            return Err(ConfigError {
                field: "watchdog_timeout_s",
                value: self.watchdog_timeout_s,
                why: "must be at most 10 s: a robot that heard nothing for longer is stopped",
            });
        }
        positive("max_clock_ahead_s", self.max_clock_ahead_s)?;
        if self.max_clock_ahead_s > MAX_WATCHDOG_S {
            return Err(ConfigError {
                field: "max_clock_ahead_s",
                value: self.max_clock_ahead_s,
                why: "must be at most 10 s: clocks further apart make the staleness check meaningless",
            });
        }
        positive("motion_gains.k_v", self.motion_gains.k_v)?;
        positive("motion_gains.k_w", self.motion_gains.k_w)?;
        positive("drive.wheel_base_m", self.drive.wheel_base_m)?;
        positive("drive.wheel_radius_m", self.drive.wheel_radius_m)?;
        positive("drive.max_wheel_radps", self.drive.max_wheel_radps)
    }
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum Rejection {
    /// It is for another robot.
    #[error("command for robot {got}, this agent drives robot {want}")]
    WrongRobot {
        /// The command's robot.
        got: RobotId,
        /// This agent's robot.
        want: RobotId,
    },
    /// A number is NaN or infinite, or the validity is not positive.
    #[error("command {sequence} has a non-finite value or a non-positive validity")]
    Invalid {
        /// Its sequence number.
        sequence: u64,
    },
    /// It arrived after its validity ended.
    #[error("command {sequence} is stale: {age_s:.3} s old, valid for {valid_for_s:.3} s")]
    Stale {
        /// Its sequence number.
        sequence: u64,
        /// Its age on arrival.
        age_s: f64,
        /// Its validity.
        valid_for_s: f64,
    },
    /// It is stamped more than [`AgentConfig::max_clock_ahead_s`] ahead of
    /// this robot's clock: the two clocks disagree (counted in
    /// [`AgentCounters::ahead`]).
    #[error("command {sequence} is stamped {ahead_s:.3} s ahead of this robot's clock (at most {max_ahead_s:.3} s taken): the controller's clock and the robot's disagree; synchronise them (NTP, chrony)")]
    Ahead {
        /// Its sequence number.
        sequence: u64,
        /// How far ahead of the robot's clock it is stamped.
        ahead_s: f64,
        /// The most taken.
        max_ahead_s: f64,
    },
    /// Its sequence number is not above the last accepted one.
    #[error("command {sequence} is out of order (last accepted {last})")]
    OutOfOrder {
        /// Its sequence number.
        sequence: u64,
        /// The last accepted sequence number.
        last: u64,
    },
    /// Its sequence number jumps more than [`MAX_SEQUENCE_JUMP`] ahead of
    /// the last accepted one: not the controller being followed.
    #[error("command {sequence} jumps more than {MAX_SEQUENCE_JUMP} past the last accepted {last}; refused (not the controller being followed)")]
    SequenceJump {
        /// Its sequence number.
        sequence: u64,
        /// The last accepted sequence number.
        last: u64,
    },
}

/// What the agent has seen, for status reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AgentCounters {
    /// Commands accepted.
    pub accepted: u64,
    /// Refused: for another robot.
    pub wrong_robot: u64,
    /// Refused: non-finite or invalid.
    pub invalid: u64,
    /// Refused: stale on arrival.
    pub stale: u64,
    /// Refused: stamped too far ahead of the robot's clock
    /// ([`Rejection::Ahead`]).
    pub ahead: u64,
    /// Refused: out of order.
    pub out_of_order: u64,
    /// Refused: sequence jumped too far ahead.
    pub sequence_jumps: u64,
    /// Times the robot was stopped because commands stopped coming or expired.
    pub watchdog_stops: u64,
    /// Times the emergency stop (or the loss of the operator) latched.
    pub estops: u64,
}

/// Why the robot is held stopped whatever the commands say.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hold {
    /// The operator's emergency stop is latched (its reason).
    Estop(String),
    /// `require_operator`: the last operator console went away; latched
    /// until a resume while a console is alive.
    OperatorLost,
    /// `require_operator`: no operator console is alive yet.
    NoOperator,
}

impl std::fmt::Display for Hold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Hold::Estop(why) if why.is_empty() => f.write_str("emergency stop latched; `rendezvous resume` releases it"),
            Hold::Estop(why) => write!(f, "emergency stop latched ({why}); `rendezvous resume` releases it"),
            Hold::OperatorLost => f.write_str("the operator's console went away (require_operator): stopped until an operator is back and `rendezvous resume`"),
            Hold::NoOperator => f.write_str("no operator console is alive (require_operator): held stopped until one is"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Active {
    wheels: WheelSpeeds,
    // Both on the monotonic clock.
    received_s: f64,
    expires_s: f64,
}

/// One robot's agent.
#[derive(Debug, Clone)]
pub struct Agent {
    config: AgentConfig,
    last_sequence: Option<u64>,
    active: Option<Active>,
    counters: AgentCounters,
    clock_offset_s: Option<f64>,
    estop: Option<String>,
    operator_lost: bool,
    operator_present: bool,
}

impl Agent {
    /// A stopped agent.
    pub fn new(config: AgentConfig) -> Self {
        Self {
            config,
            last_sequence: None,
            active: None,
            counters: AgentCounters::default(),
            clock_offset_s: None,
            estop: None,
            operator_lost: false,
            operator_present: false,
        }
    }

    /// What holds the robot stopped, if anything (the emergency stop
    /// first).
    pub fn hold(&self) -> Option<Hold> {
        if let Some(why) = &self.estop {
            Some(Hold::Estop(why.clone()))
        } else if !self.config.require_operator {
            None
        } else if self.operator_lost {
            Some(Hold::OperatorLost)
        } else if !self.operator_present {
            Some(Hold::NoOperator)
        } else {
            None
        }
    }

    /// The operator's emergency stop: engaged (latched, with its reason;
    /// the active command is forgotten) or released. A release also clears
    /// a lost operator's latch if a console is alive again. True when the
    /// robot is still held after it.
    pub fn set_estop(&mut self, engaged: Option<&str>) -> bool {
        match engaged {
            Some(why) => {
                if self.estop.is_none() {
                    self.counters.estops += 1;
                }
                self.estop = Some(why.to_string());
                self.forget();
            }
            None => {
                self.estop = None;
                if self.operator_present {
                    self.operator_lost = false;
                }
            }
        }
        self.hold().is_some()
    }

    /// Whether an operator console is alive (`require_operator`): the
    /// first one releases the hold of an agent that never had one; losing
    /// the last latches the stop.
    pub fn set_operator(&mut self, present: bool) {
        if self.operator_present && !present && self.config.require_operator {
            if !self.operator_lost && self.estop.is_none() {
                self.counters.estops += 1;
            }
            self.operator_lost = true;
            self.forget();
        }
        self.operator_present = present;
    }

    /// Its configuration.
    pub fn config(&self) -> &AgentConfig {
        &self.config
    }

    /// Its counters.
    pub fn counters(&self) -> AgentCounters {
        self.counters
    }

    /// The last command's stamp minus this robot's UNIX clock at its
    /// arrival, seconds (the controller's clock ahead of the robot's, less
    /// the latency); `None` before any command.
    pub fn clock_offset_s(&self) -> Option<f64> {
        self.clock_offset_s
    }

    /// True while a valid command is being applied.
    pub fn is_moving(&self) -> bool {
        self.hold().is_none() && self.active.is_some_and(|a| a.wheels != WheelSpeeds::STOP)
    }

    /// Clamps `(v, omega)` to the configured limits with one common factor.
    fn clamp(&self, v: f64, omega: f64) -> (f64, f64) {
        let mut k: f64 = 1.0;
        if let Some(m) = self.config.max_linear_mps {
            if v.abs() > m {
                k = k.min(m / v.abs());
            }
        }
        if let Some(m) = self.config.max_angular_radps {
            if omega.abs() > m {
                k = k.min(m / omega.abs());
            }
        }
        (v * k, omega * k)
    }

    /// Takes a command received at `now_s` on a clock that is both the
    /// UNIX and the monotonic one ([`Clocks::same`]).
    pub fn on_command(&mut self, cmd: &VelocityCommand, now_s: f64) -> Result<(), Rejection> {
        self.on_command_at(cmd, Clocks::same(now_s))
    }

    /// Takes a command received at `now`.
    pub fn on_command_at(&mut self, cmd: &VelocityCommand, now: Clocks) -> Result<(), Rejection> {
        let result = self.check(cmd, now.unix_s);
        if result.is_ok() || matches!(result, Err(Rejection::Ahead { .. })) {
            self.clock_offset_s = Some(cmd.stamp_s - now.unix_s);
        }
        match result {
            Ok(()) => {
                let (v, w) = self.clamp(cmd.linear_mps, cmd.angular_radps);
                // What is left of its validity, never more than all of it,
                // counted from its arrival on the monotonic clock.
                let left = (cmd.stamp_s + cmd.valid_for_s - now.unix_s).min(cmd.valid_for_s);
                self.active = Some(Active {
                    wheels: self.config.drive.wheels(v, w),
                    received_s: now.mono_s,
                    expires_s: now.mono_s + left,
                });
                self.last_sequence = Some(cmd.sequence);
                self.counters.accepted += 1;
            }
            Err(Rejection::WrongRobot { .. }) => self.counters.wrong_robot += 1,
            Err(Rejection::Invalid { .. }) => self.counters.invalid += 1,
            Err(Rejection::Stale { .. }) => self.counters.stale += 1,
            Err(Rejection::Ahead { .. }) => self.counters.ahead += 1,
            Err(Rejection::OutOfOrder { .. }) => self.counters.out_of_order += 1,
            Err(Rejection::SequenceJump { .. }) => self.counters.sequence_jumps += 1,
        }
        result
    }

    fn check(&self, cmd: &VelocityCommand, now_s: f64) -> Result<(), Rejection> {
        if cmd.robot_id != self.config.robot_id {
            return Err(Rejection::WrongRobot {
                got: cmd.robot_id,
                want: self.config.robot_id,
            });
        }
        let finite = [
            cmd.linear_mps,
            cmd.angular_radps,
            cmd.stamp_s,
            cmd.valid_for_s,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite || !(cmd.valid_for_s > 0.0) || !now_s.is_finite() {
            return Err(Rejection::Invalid {
                sequence: cmd.sequence,
            });
        }
        let age_s = now_s - cmd.stamp_s;
        if age_s > cmd.valid_for_s {
            return Err(Rejection::Stale {
                sequence: cmd.sequence,
                age_s,
                valid_for_s: cmd.valid_for_s,
            });
        }
        if -age_s > self.config.max_clock_ahead_s {
            return Err(Rejection::Ahead {
                sequence: cmd.sequence,
                ahead_s: -age_s,
                max_ahead_s: self.config.max_clock_ahead_s,
            });
        }
        if let Some(last) = self.last_sequence {
            if cmd.sequence <= last {
                return Err(Rejection::OutOfOrder {
                    sequence: cmd.sequence,
                    last,
                });
            }
            if cmd.sequence - last > MAX_SEQUENCE_JUMP {
                return Err(Rejection::SequenceJump {
                    sequence: cmd.sequence,
                    last,
                });
            }
        }
        Ok(())
    }

    /// The wheel speeds to apply at `now_s` on the monotonic clock: the
    /// active command's, or a stop when it expired or the watchdog timed out.
    pub fn tick(&mut self, now_s: f64) -> WheelSpeeds {
        let wheels = self.tick_command(now_s);
        if self.hold().is_some() {
            WheelSpeeds::STOP
        } else {
            wheels
        }
    }

    fn tick_command(&mut self, now_s: f64) -> WheelSpeeds {
        match self.active {
            Some(a)
                if now_s - a.received_s <= self.config.watchdog_timeout_s
                    && now_s <= a.expires_s =>
            {
                a.wheels
            }
            Some(_) => {
                self.active = None;
                self.last_sequence = None;
                self.counters.watchdog_stops += 1;
                WheelSpeeds::STOP
            }
            None => WheelSpeeds::STOP,
        }
    }

    /// [`Agent::tick`] at `now_s` (monotonic) and hand the result to `driver`.
    pub fn drive<D: RobotDriver>(
        &mut self,
        now_s: f64,
        driver: &mut D,
    ) -> Result<WheelSpeeds, DriverError> {
        let w = self.tick(now_s);
        driver.apply(w)?;
        Ok(w)
    }

    /// Stops at once (shutdown): forgets the active command and stops the robot.
    pub fn halt<D: RobotDriver>(&mut self, driver: &mut D) -> Result<(), DriverError> {
        self.forget();
        driver.stop()
    }

    /// Forgets the active command: the next [`Agent::tick`] is a stop.
    pub fn forget(&mut self) {
        self.active = None;
    }
}
