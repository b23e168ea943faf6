//! A serial robot's firmware, emulated at its wire format (pure): the
//! e-puck's SerCom protocol (`D,l,r` sets the wheels, `S` stops, each
//! acknowledged by its letter in lower case) and the Khepera III's
//! (`D,l<l>,l<r>`), each line turned into the wheel speeds the robot would
//! run and the reply it would send. `robot-agent fake-firmware` (feature
//! `node`, [`crate::firmware_node`]) puts it behind a pseudo-terminal, so
//! that a serial agent drives it as it would a robot on a USB cable, and
//! tells the simulated world how its wheels turn.

use protocol::WheelSpeeds;

use crate::serial::{RobotProfile, SerialProtocol};

/// One robot's firmware: its profile and the wheel speeds it runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Firmware {
    profile: RobotProfile,
    wheels: WheelSpeeds,
    /// Lines it did not understand (answered with nothing, as the robots do).
    pub unknown_lines: u64,
}

impl Firmware {
    /// A robot of `profile`, standing still.
    pub fn new(profile: RobotProfile) -> Self {
        Self {
            profile,
            wheels: WheelSpeeds::STOP,
            unknown_lines: 0,
        }
    }

    /// The wheel speeds it runs now, rad/s.
    pub fn wheels(&self) -> WheelSpeeds {
        self.wheels
    }

    /// One command line (without its ending): the reply, with its line
    /// ending, or `None` for a line the robot does not understand.
    pub fn on_line(&mut self, line: &str) -> Option<&'static str> {
        let line = line.trim();
        if line == "S" && self.profile.protocol == SerialProtocol::Epuck {
            self.wheels = WheelSpeeds::STOP;
            return Some("s\r\n");
        }
        match self.speeds(line) {
            Some((left, right)) => {
                let radps = |units: i64| {
                    let m = self.profile.max_speed_units;
                    units.clamp(-m, m) as f64 * self.profile.speed_unit_mps
                        / self.profile.wheel_radius_m
                };
                self.wheels = WheelSpeeds {
                    left_radps: radps(left),
                    right_radps: radps(right),
                };
                Some("d\r\n")
            }
            None => {
                self.unknown_lines += 1;
                None
            }
        }
    }

    /// The wheel units of a speed command line of this robot's protocol.
    fn speeds(&self, line: &str) -> Option<(i64, i64)> {
        let (l, r) = line.strip_prefix("D,")?.split_once(',')?;
        match self.profile.protocol {
            SerialProtocol::Khepera3 => Some((
                l.strip_prefix('l')?.parse().ok()?,
                r.strip_prefix('l')?.parse().ok()?,
            )),
            SerialProtocol::Epuck => Some((l.parse().ok()?, r.parse().ok()?)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the agent sends, turned back into the wheel speeds it meant:
    /// the agent's own encoding (`RobotProfile::speed_command`) read by the
    /// firmware gives the speeds within one unit's rounding.
    #[test]
    fn the_firmware_runs_what_the_agent_sends() {
        for profile in [RobotProfile::epuck(), RobotProfile::khepera3()] {
            let mut f = Firmware::new(profile.clone());
            let want = WheelSpeeds {
                left_radps: 2.5,
                right_radps: -1.25,
            };
            let line = profile.speed_command(profile.units(want));
            assert_eq!(f.on_line(line.trim_end()), Some("d\r\n"), "{line:?}");
            let unit = profile.speed_unit_mps / profile.wheel_radius_m;
            assert!((f.wheels().left_radps - 2.5).abs() <= unit / 2.0 + 1e-12);
            assert!((f.wheels().right_radps + 1.25).abs() <= unit / 2.0 + 1e-12);
            let stop = profile.stop_command();
            assert!(f.on_line(stop.trim_end()).is_some());
            assert_eq!(f.wheels(), WheelSpeeds::STOP);
        }
    }

    /// By hand: the e-puck's unit is 0.000128805 m/s of rim speed on a
    /// 20.5 mm wheel; 1000 units is its top speed and more is clamped;
    /// an unknown line changes nothing and is not answered.
    #[test]
    fn the_epuck_by_hand() {
        let mut f = Firmware::new(RobotProfile::epuck());
        assert_eq!(f.on_line("D,100,-200"), Some("d\r\n"));
        let unit = 0.000128805 / 0.0205;
        assert!((f.wheels().left_radps - 100.0 * unit).abs() < 1e-12);
        assert!((f.wheels().right_radps + 200.0 * unit).abs() < 1e-12);
        f.on_line("D,5000,0");
        assert!((f.wheels().left_radps - 1000.0 * unit).abs() < 1e-12);
        let before = f.wheels();
        assert_eq!(f.on_line("X,1"), None);
        assert_eq!(f.on_line("D,l1,l2"), None, "the Khepera's syntax");
        assert_eq!((f.wheels(), f.unknown_lines), (before, 2));
        assert_eq!(f.on_line("S"), Some("s\r\n"));
        assert_eq!(f.wheels(), WheelSpeeds::STOP);
    }
}
