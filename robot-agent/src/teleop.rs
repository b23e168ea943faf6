//! A person's drive of one robot (`rendezvous teleop`): keys step a
//! velocity that holds until the next key (as turtlebot3's keyboard
//! teleop does: a terminal sends no key releases), and a stream of
//! velocity commands carries it to the robot's agent, the same
//! [`VelocityCommand`] the controller sends, numbered one by one.
//!
//! | key | does |
//! |---|---|
//! | up / `w` | linear speed up a step |
//! | down / `x` | linear speed down a step (below zero: backwards) |
//! | left / `a` | turn rate up a step (counter-clockwise) |
//! | right / `d` | turn rate down a step |
//! | space / `s` | stop |
//!
//! The agent keeps its watchdog: a teleop that dies or hangs leaves no
//! command, and the robot stops within the watchdog's timeout. A
//! [`TeleopScript`] plays keys at given times (a test's stand-in for the
//! person). Pure: no I/O, no clock.

use serde::{Deserialize, Serialize};

use protocol::{RobotId, VelocityCommand};

/// The default linear step, m/s.
pub const DEFAULT_LINEAR_STEP_MPS: f64 = 0.01;
/// The default turn-rate step, rad/s.
pub const DEFAULT_ANGULAR_STEP_RADPS: f64 = 0.05;
/// The default linear cap, m/s.
pub const DEFAULT_MAX_LINEAR_MPS: f64 = 0.05;
/// The default turn-rate cap, rad/s.
pub const DEFAULT_MAX_ANGULAR_RADPS: f64 = 0.5;
/// The default command rate, per second.
pub const DEFAULT_RATE_HZ: f64 = 20.0;

/// A key of the teleop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Key {
    /// Linear speed up a step.
    Up,
    /// Linear speed down a step.
    Down,
    /// Turn rate up a step (counter-clockwise).
    Left,
    /// Turn rate down a step.
    Right,
    /// Stop.
    Stop,
}

impl Key {
    /// The key of a typed character, if it is one (`w a s d x`, space).
    pub fn of_char(c: char) -> Option<Key> {
        match c.to_ascii_lowercase() {
            'w' => Some(Key::Up),
            'x' => Some(Key::Down),
            'a' => Some(Key::Left),
            'd' => Some(Key::Right),
            's' | ' ' => Some(Key::Stop),
            _ => None,
        }
    }
}

/// The teleop's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeleopConfig {
    /// The robot driven.
    pub robot: RobotId,
    /// Linear step per key, m/s.
    pub linear_step_mps: f64,
    /// Turn-rate step per key, rad/s.
    pub angular_step_radps: f64,
    /// Linear cap, m/s.
    pub max_linear_mps: f64,
    /// Turn-rate cap, rad/s.
    pub max_angular_radps: f64,
    /// Each command's validity, seconds (the agent stops the robot once
    /// it lapses without a new one).
    pub valid_for_s: f64,
}

impl TeleopConfig {
    /// The defaults for `robot`, commands valid for `valid_for_s`.
    pub fn new(robot: RobotId, valid_for_s: f64) -> Self {
        Self {
            robot,
            linear_step_mps: DEFAULT_LINEAR_STEP_MPS,
            angular_step_radps: DEFAULT_ANGULAR_STEP_RADPS,
            max_linear_mps: DEFAULT_MAX_LINEAR_MPS,
            max_angular_radps: DEFAULT_MAX_ANGULAR_RADPS,
            valid_for_s,
        }
    }
}

/// The teleop's state: the velocity set and the commands' numbering.
#[derive(Debug, Clone)]
pub struct Teleop {
    config: TeleopConfig,
    linear: f64,
    angular: f64,
    sequence: u64,
}

impl Teleop {
    /// Standing, no command sent yet.
    pub fn new(config: TeleopConfig) -> Self {
        Self {
            config,
            linear: 0.0,
            angular: 0.0,
            sequence: 0,
        }
    }

    /// A key: the velocity stepped (within the caps) or stopped.
    pub fn key(&mut self, key: Key) {
        let c = &self.config;
        let clamp = |x: f64, m: f64| x.clamp(-m, m);
        match key {
            Key::Up => self.linear = clamp(self.linear + c.linear_step_mps, c.max_linear_mps),
            Key::Down => self.linear = clamp(self.linear - c.linear_step_mps, c.max_linear_mps),
            Key::Left => {
                self.angular = clamp(self.angular + c.angular_step_radps, c.max_angular_radps)
            }
            Key::Right => {
                self.angular = clamp(self.angular - c.angular_step_radps, c.max_angular_radps)
            }
            Key::Stop => (self.linear, self.angular) = (0.0, 0.0),
        }
        // Steps of a decimal size land on exact multiples.
        self.linear = snap(self.linear, c.linear_step_mps);
        self.angular = snap(self.angular, c.angular_step_radps);
    }

    /// A velocity set from elsewhere (a ROS 2 `Twist`), within the caps;
    /// a non-finite one stops.
    pub fn set(&mut self, linear: f64, angular: f64) {
        let c = &self.config;
        if linear.is_finite() && angular.is_finite() {
            self.linear = linear.clamp(-c.max_linear_mps, c.max_linear_mps);
            self.angular = angular.clamp(-c.max_angular_radps, c.max_angular_radps);
        } else {
            (self.linear, self.angular) = (0.0, 0.0);
        }
    }

    /// The velocity set, `(v, omega)`.
    pub fn velocity(&self) -> (f64, f64) {
        (self.linear, self.angular)
    }

    /// The next command of the stream, stamped `stamp_s`.
    pub fn command(&mut self, stamp_s: f64) -> VelocityCommand {
        self.command_for(stamp_s, 0)
    }

    /// [`Teleop::command`] answering camera frame `frame` (a lockstep
    /// world waits for every robot's answer to its frame).
    pub fn command_for(&mut self, stamp_s: f64, frame: u64) -> VelocityCommand {
        self.sequence += 1;
        VelocityCommand {
            robot_id: self.config.robot,
            sequence: self.sequence,
            frame,
            stamp_s,
            valid_for_s: self.config.valid_for_s,
            linear_mps: self.linear,
            angular_radps: self.angular,
        }
    }

    /// A last command: stop (on quitting).
    pub fn stop(&mut self, stamp_s: f64) -> VelocityCommand {
        self.key(Key::Stop);
        self.command(stamp_s)
    }
}

/// `x` rounded to a whole number of `step` when within rounding of one
/// (as `k / (1 / step)`: three steps of 0.01 are 0.03, not 0.03 + 2e-18).
fn snap(x: f64, step: f64) -> f64 {
    let per = step.recip();
    let k = (x * per).round();
    if (x - k * step).abs() < 1e-9 * step && per.is_finite() {
        k / per
    } else {
        x
    }
}

/// Keys at given times, played in order.
#[derive(Debug, Clone, PartialEq)]
pub struct TeleopScript {
    keys: Vec<(f64, Key)>,
    next: usize,
}

/// Why a script is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("teleop.keys[{index}]: {problem}")]
pub struct ScriptError {
    /// The entry.
    pub index: usize,
    /// What is wrong and the fix.
    pub problem: String,
}

impl TeleopScript {
    /// `[time_s, key]` pairs, times finite, not negative, in order.
    pub fn new(keys: &[(f64, Key)]) -> Result<Self, ScriptError> {
        let mut last = 0.0;
        for (index, (t, _)) in keys.iter().enumerate() {
            if !(t.is_finite() && *t >= last) {
                return Err(ScriptError {
                    index,
                    problem: format!(
                        "time {t}: give seconds, not negative, each no earlier than the one before"
                    ),
                });
            }
            last = *t;
        }
        Ok(Self {
            keys: keys.to_vec(),
            next: 0,
        })
    }

    /// Plays every key due by `t_s` on `teleop`.
    pub fn play(&mut self, t_s: f64, teleop: &mut Teleop) {
        while let Some(&(at, key)) = self.keys.get(self.next) {
            if at > t_s {
                break;
            }
            teleop.key(key);
            self.next += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_step_the_velocity_within_the_caps() {
        let mut t = Teleop::new(TeleopConfig::new(3, 0.25));
        for _ in 0..3 {
            t.key(Key::Up);
        }
        t.key(Key::Left);
        assert_eq!(t.velocity(), (0.03, 0.05));
        for _ in 0..10 {
            t.key(Key::Up);
            t.key(Key::Right);
        }
        assert_eq!(t.velocity(), (0.05, -0.45));
        t.key(Key::Right);
        t.key(Key::Right);
        assert_eq!(t.velocity(), (0.05, -0.5));
        let c = t.command(10.0);
        assert_eq!(
            (c.robot_id, c.sequence, c.stamp_s, c.valid_for_s),
            (3, 1, 10.0, 0.25)
        );
        assert_eq!((c.linear_mps, c.angular_radps), (0.05, -0.5));
        let s = t.stop(10.05);
        assert_eq!((s.sequence, s.linear_mps, s.angular_radps), (2, 0.0, 0.0));
        t.set(1.0, f64::NAN);
        assert_eq!(t.velocity(), (0.0, 0.0));
        t.set(-1.0, 0.1);
        assert_eq!(t.velocity(), (-0.05, 0.1));
    }

    #[test]
    fn a_script_plays_its_keys_when_due() {
        let mut t = Teleop::new(TeleopConfig::new(1, 0.25));
        let mut s = TeleopScript::new(&[(1.0, Key::Up), (1.0, Key::Up), (2.0, Key::Stop)]).unwrap();
        s.play(0.5, &mut t);
        assert_eq!(t.velocity(), (0.0, 0.0));
        s.play(1.0, &mut t);
        assert_eq!(t.velocity(), (0.02, 0.0));
        s.play(5.0, &mut t);
        assert_eq!(t.velocity(), (0.0, 0.0));
        let e = TeleopScript::new(&[(2.0, Key::Up), (1.0, Key::Up)]).unwrap_err();
        assert_eq!(e.index, 1);
        assert!(e.to_string().starts_with("teleop.keys[1]: time 1"), "{e}");
    }

    #[test]
    fn typed_characters_are_keys() {
        assert_eq!(Key::of_char('W'), Some(Key::Up));
        assert_eq!(Key::of_char(' '), Some(Key::Stop));
        assert_eq!(Key::of_char('q'), None);
    }
}
