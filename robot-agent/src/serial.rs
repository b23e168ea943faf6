//! Serial lab robots, pure: the robot profile (geometry, speed unit, limits;
//! `config/robots/*.toml`), the text commands of the K-Team Khepera III and
//! of the e-puck / e-puck2 ("SerCom": an upper-case letter, comma-separated
//! fields, a lower-case echo as the acknowledgement), and the conversion of
//! wheel speeds to the robot's units. The port itself is the node's
//! (`crate::serial_link`, feature `node`).
//!
//! - Khepera III (K-Team manual v2.2, appendix A): 115200 8N1,
//!   `D,l<left>,l<right>\n` sets both wheel speeds (`l`: a 32-bit value),
//!   reply `d`; `E` reads them back, reply `e,<left>,<right>`.
//! - e-puck / e-puck2 (GCtronic advanced SerCom, ASCII mode):
//!   `D,<left>,<right>\r`, -1000..1000 steps/s, reply `d`; `S` stops the
//!   robot, reply `s`.

use protocol::WheelSpeeds;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::drive::DiffDrive;

/// Which text protocol a robot speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SerialProtocol {
    /// K-Team Khepera III.
    Khepera3,
    /// GCtronic e-puck and e-puck2.
    Epuck,
}

impl std::str::FromStr for SerialProtocol {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "khepera3" => Ok(Self::Khepera3),
            "epuck" => Ok(Self::Epuck),
            other => Err(format!(
                "unknown serial protocol {other:?}: khepera3 or epuck"
            )),
        }
    }
}

/// A serial robot's profile: what its wheels and units are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotProfile {
    /// What robot this is.
    pub name: String,
    /// The protocol it speaks.
    pub protocol: SerialProtocol,
    /// Line speed, baud (8 data bits, no parity, 1 stop bit).
    pub baud: u32,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Distance between the wheels' contact points, metres.
    pub axle_m: f64,
    /// Rim speed of one speed unit, m/s.
    pub speed_unit_mps: f64,
    /// Largest |speed| the robot takes, in its units.
    pub max_speed_units: i64,
    /// How long to wait for a reply, milliseconds.
    pub reply_timeout_ms: u64,
}

/// Why a robot profile cannot be used.
pub type ProfileError = protocol::ConfigError;

/// The longest reply timeout a profile may set, milliseconds.
pub const MAX_REPLY_TIMEOUT_MS: u64 = 10_000;

impl RobotProfile {
    /// The Khepera III of `config/robots/khepera3.toml`.
    pub fn khepera3() -> Self {
        Self::parse(include_str!("../../config/robots/khepera3.toml")).expect("shipped profile")
    }

    /// The e-puck of `config/robots/epuck.toml`.
    pub fn epuck() -> Self {
        Self::parse(include_str!("../../config/robots/epuck.toml")).expect("shipped profile")
    }

    /// The shipped profile for `protocol`.
    pub fn default_for(protocol: SerialProtocol) -> Self {
        match protocol {
            SerialProtocol::Khepera3 => Self::khepera3(),
            SerialProtocol::Epuck => Self::epuck(),
        }
    }

    /// Parses and checks a profile file's text: every field in range, each
    /// error naming its key.
    pub fn parse(text: &str) -> Result<Self, ProfileError> {
        let p: Self = toml::from_str(text).map_err(|e| ProfileError::Syntax(e.to_string()))?;
        let positive = |field, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(ProfileError::Invalid {
                    field,
                    problem: format!("must be a positive number, got {v}"),
                })
            }
        };
        positive("wheel_radius_m", p.wheel_radius_m)?;
        positive("axle_m", p.axle_m)?;
        positive("speed_unit_mps", p.speed_unit_mps)?;
        if p.max_speed_units <= 0 {
            return Err(ProfileError::Invalid {
                field: "max_speed_units",
                problem: format!("must be positive, got {}", p.max_speed_units),
            });
        }
        if p.baud == 0 {
            return Err(ProfileError::Invalid {
                field: "baud",
                problem: "must be positive, e.g. 115200".into(),
            });
        }
        if p.reply_timeout_ms == 0 || p.reply_timeout_ms > MAX_REPLY_TIMEOUT_MS {
            return Err(ProfileError::Invalid {
                field: "reply_timeout_ms",
                problem: format!(
                    "must be from 1 to {MAX_REPLY_TIMEOUT_MS} ms (a robot that does not answer \
                     for longer is lost), e.g. 100; got {}",
                    p.reply_timeout_ms
                ),
            });
        }
        Ok(p)
    }

    /// The robot as the agent's kinematics: its geometry and top wheel speed.
    pub fn drive(&self) -> DiffDrive {
        DiffDrive {
            wheel_base_m: self.axle_m,
            wheel_radius_m: self.wheel_radius_m,
            max_wheel_radps: self.max_speed_units as f64 * self.speed_unit_mps
                / self.wheel_radius_m,
        }
    }

    /// Wheel speeds (rad/s) in the robot's units, rounded, within its limit.
    pub fn units(&self, wheels: WheelSpeeds) -> (i64, i64) {
        let unit = |w: f64| {
            let u = (w * self.wheel_radius_m / self.speed_unit_mps).round();
            let m = self.max_speed_units as f64;
            if u.is_finite() {
                u.clamp(-m, m) as i64
            } else {
                0
            }
        };
        (unit(wheels.left_radps), unit(wheels.right_radps))
    }

    /// The command that sets both wheels, with its line ending.
    pub fn speed_command(&self, (left, right): (i64, i64)) -> String {
        match self.protocol {
            SerialProtocol::Khepera3 => format!("D,l{left},l{right}\n"),
            SerialProtocol::Epuck => format!("D,{left},{right}\r"),
        }
    }

    /// The command that stops the robot.
    pub fn stop_command(&self) -> String {
        match self.protocol {
            SerialProtocol::Khepera3 => "D,l0,l0\n".into(),
            SerialProtocol::Epuck => "S\r".into(),
        }
    }
}

/// Why a reply is not the acknowledgement of a command.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("reply {reply:?} to {command:?}: {problem}")]
pub struct ReplyError {
    /// What was sent (without its line ending).
    pub command: String,
    /// What came back.
    pub reply: String,
    /// What is wrong.
    pub problem: &'static str,
}

/// Checks that `reply` (one line, without its ending) acknowledges
/// `command`: the command's letter in lower case, alone or followed by a
/// comma.
pub fn check_reply(command: &str, reply: &str) -> Result<(), ReplyError> {
    let command = command.trim_end();
    let err = |problem| ReplyError {
        command: command.to_string(),
        reply: reply.to_string(),
        problem,
    };
    let letter = command
        .chars()
        .next()
        .ok_or_else(|| err("empty command"))?
        .to_ascii_lowercase();
    let mut chars = reply.trim().chars();
    match (chars.next(), chars.next()) {
        (Some(c), None) if c == letter => Ok(()),
        (Some(c), Some(',')) if c == letter => Ok(()),
        (Some(c), _) if c.is_ascii_lowercase() => Err(err("acknowledges another command")),
        _ => Err(err("not an acknowledgement")),
    }
}

/// The next reply line waiting in `buffer` (up to `\n` or `\r`, taken
/// out of it, trimmed), past empty lines, banners ("WELCOME to the SerCom
/// protocol ...") and noise: lines that do not start with a lower-case
/// letter. `None` while no whole reply line has arrived.
pub fn next_reply_line(buffer: &mut Vec<u8>) -> Option<String> {
    while let Some(end) = buffer.iter().position(|&b| b == b'\n' || b == b'\r') {
        let line: Vec<u8> = buffer.drain(..=end).collect();
        let line = String::from_utf8_lossy(&line[..end]).trim().to_string();
        if line.starts_with(|c: char| c.is_ascii_lowercase()) {
            return Some(line);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reply_lines_skip_banners_and_wait_for_their_end() {
        let mut buffer = b"\r\nWELCOME to the SerCom protocol\r\n d,1 \r\ns".to_vec();
        assert_eq!(next_reply_line(&mut buffer).as_deref(), Some("d,1"));
        // The rest of the line after "d,1 \r" ("\n") and a partial "s".
        assert_eq!(next_reply_line(&mut buffer), None);
        assert_eq!(buffer, b"s");
        buffer.extend_from_slice(b"\n");
        assert_eq!(next_reply_line(&mut buffer).as_deref(), Some("s"));
        assert!(buffer.is_empty());
    }

    #[test]
    fn khepera_units_and_commands() {
        let k = RobotProfile::khepera3();
        assert_eq!(k.protocol, SerialProtocol::Khepera3);
        // 20000 units are 0.126 m/s at the rim: 0.126 / 0.021 rad/s.
        let w = 20000.0 * 6.2953e-6 / 0.021;
        assert_eq!(
            k.units(WheelSpeeds {
                left_radps: w,
                right_radps: -w / 2.0
            }),
            (20000, -10000)
        );
        assert_eq!(k.speed_command((20000, -10000)), "D,l20000,l-10000\n");
        assert_eq!(k.stop_command(), "D,l0,l0\n");
        // Beyond the limit: clamped.
        let (l, _) = k.units(WheelSpeeds {
            left_radps: 1e3,
            right_radps: 0.0,
        });
        assert_eq!(l, k.max_speed_units);
        // The kinematics' wheel limit is the same speed.
        let d = k.drive();
        assert!((d.max_wheel_radps * d.wheel_radius_m - 50000.0 * 6.2953e-6).abs() < 1e-12);
    }

    #[test]
    fn epuck_units_and_commands() {
        let e = RobotProfile::epuck();
        // One wheel turn per second is 1000 steps/s.
        let turn = std::f64::consts::TAU;
        assert_eq!(
            e.units(WheelSpeeds {
                left_radps: turn,
                right_radps: -turn / 4.0
            }),
            (1000, -250)
        );
        assert_eq!(e.speed_command((1000, -250)), "D,1000,-250\r");
        assert_eq!(e.stop_command(), "S\r");
        assert_eq!(
            e.units(WheelSpeeds {
                left_radps: f64::NAN,
                right_radps: 2.0 * turn
            }),
            (0, 1000)
        );
    }

    #[test]
    fn replies_are_checked() {
        assert!(check_reply("D,l1,l2\n", "d").is_ok());
        assert!(check_reply("D,1,2\r", "d\r").is_ok());
        assert!(check_reply("E", "e,12,-3").is_ok());
        assert!(check_reply("S\r", "s").is_ok());
        let e = check_reply("D,1,2", "e,0,0").unwrap_err();
        assert_eq!(e.problem, "acknowledges another command");
        assert!(check_reply("D,1,2", "").is_err());
        assert!(check_reply("D,1,2", "WELCOME to the SerCom protocol on e-Puck").is_err());
        assert!(check_reply("D,1,2", "dx").is_err());
    }

    #[test]
    fn bad_profiles_name_the_key() {
        let text = include_str!("../../config/robots/khepera3.toml");
        let e = RobotProfile::parse(&text.replace("axle_m = 0.0885", "axle_m = -1.0"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("axle_m"), "{e}");
        let e =
            RobotProfile::parse(&text.replace("protocol = \"khepera3\"", "protocol = \"rs485\""))
                .unwrap_err()
                .to_string();
        assert!(e.contains("protocol") || e.contains("rs485"), "{e}");
        for (line, bad) in [
            ("reply_timeout_ms = 100", "reply_timeout_ms = 0"),
            (
                "reply_timeout_ms = 100",
                "reply_timeout_ms = 9223372036854775807",
            ),
            ("reply_timeout_ms = 100", "reply_timeout_ms = 10001"),
            ("baud = 115200", "baud = 0"),
            ("wheel_radius_m = 0.021", "wheel_radius_m = nan"),
            ("speed_unit_mps = ", "speed_unit_mps = -1.0 #"),
        ] {
            assert!(text.contains(line), "{line}");
            let key = &line[..line.find(' ').unwrap()];
            let e = RobotProfile::parse(&text.replace(line, bad))
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{bad}: {e}");
        }
        let e = RobotProfile::parse(&format!("{text}\nwheels = 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("wheels"), "{e}");
        assert_eq!("epuck".parse::<SerialProtocol>(), Ok(SerialProtocol::Epuck));
        assert!("rs485"
            .parse::<SerialProtocol>()
            .unwrap_err()
            .contains("khepera3 or epuck"));
    }
}
