//! The safety filter on the robot's own command, for a robot driven by
//! several cameras' control units (`controller_node::unit`).
//!
//! A robot that two units see moves by the law of the sum of their
//! vectors ([`crate::combine`]), which neither unit knows: a filter in a
//! unit can only guess what a shared robot will do. The agent knows it.
//! So each unit tells each robot it drives of the robots it sees near it
//! (in the robot's own frame, with their headings and their places:
//! [`protocol::Neighbour`]), and the agent runs the controller's filter
//! (`safety`, the same rows and settings) on its own
//! command, with itself the only robot it commands and its neighbours
//! obstacles where the units last saw them.
//!
//! Why that keeps two robots apart although neither knows the other's
//! command: each robot keeps its own part of the pair's barrier,
//! `-2 (p_i - p_j) . u_i <= gamma h^3` (the other taken to stand), so the
//! pair's `h' >= -2 gamma h^3`, and `h` stays positive (the decentralised
//! barrier certificates of Wang, Ames and Egerstedt, IEEE T-RO 33(3),
//! 2017, with each robot taking its share). A robot that no unit drives
//! stands (its watchdog stops it), so its neighbours' rows alone keep it
//! clear. What it does not cover: two robots that no one camera sees
//! together (neither is told of the other), and the time a neighbour's
//! position is old (a frame and the link's delay; the margin covers it).
//!
//! The robot's place, for the barriers' fading near places
//! ([`SafetyConfig::pair_distances`]), is the mean of its units' vectors
//! (each the way to its place in that unit's view); a neighbour's is the
//! one its unit sent. A neighbour two units told of is taken from the
//! newer. The arena's walls are left out (the robot knows no floor
//! frame). Pure: the robot's frame is the only frame.

use protocol::{Neighbour, RobotId};
use safety::{Body, SafetyConfig, SafetyError, SafetyFilter};

/// How far ahead of its centre the agent's filter takes the robot's
/// point, metres: next to nothing (it brakes; the units steer).
pub const FLOOR_POINT_M: f64 = 0.002;

/// The agent's barrier gain, relative to the settings' `barrier_gain`:
/// its barrier bites only within a centimetre or two of the floor, where
/// the units' own filters should never have let two robots come.
pub const FLOOR_GAIN: f64 = 100.0;

/// The filter of one robot.
#[derive(Debug, Clone)]
pub struct Avoider {
    filter: SafetyFilter,
    changed: u64,
}

/// What the filter made of the robot's command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Avoided {
    /// The linear speed to apply, m/s.
    pub linear: f64,
    /// The turn rate, rad/s.
    pub angular: f64,
    /// The neighbour holding it back (its speed under the settings'
    /// `deadlock_fraction` of the asked one), if one does.
    pub held_by: Option<RobotId>,
}

impl Avoider {
    /// A filter with these settings, keeping the floor (module docs: the
    /// margin half the clearance, the point [`FLOOR_POINT_M`] ahead, no
    /// give-way rule and no making way, the arena left out, the centres'
    /// barrier the cube alone: the agent filters at its own rate, not
    /// the controller's frames that `centre_gain` is set for).
    pub fn new(config: SafetyConfig) -> Result<Self, SafetyError> {
        config.validate()?;
        let config = SafetyConfig {
            arena_m: None,
            margin_m: config.clearance_m / 2.0,
            projection_m: FLOOR_POINT_M,
            give_way_m: 0.0,
            make_way_frames: 0,
            barrier_gain: config.barrier_gain * FLOOR_GAIN,
            centre_gain: 0.0,
            ..config
        };
        Ok(Self {
            filter: SafetyFilter::new(config)?,
            changed: 0,
        })
    }

    /// Its settings.
    pub fn config(&self) -> &SafetyConfig {
        self.filter.config()
    }

    /// Commands it changed so far.
    pub fn changed(&self) -> u64 {
        self.changed
    }

    /// The command `(v, omega)` the law asked, saturated into the speed
    /// bounds as the agent would, then filtered against `near`; `goal` is
    /// the robot's place `[ahead, left]`, metres.
    pub fn apply(&mut self, asked: (f64, f64), goal: [f64; 2], near: &[Neighbour]) -> Avoided {
        let half_pi = std::f64::consts::FRAC_PI_2;
        let to_go = |g: [f64; 2], x: f64, y: f64| (g[0] - x).hypot(g[1] - y);
        let mut bodies = Vec::with_capacity(near.len() + 1);
        // Itself at the origin facing +x: the filter's headings are from
        // +y, counter-clockwise.
        bodies.push(Body {
            x: 0.0,
            y: 0.0,
            heading: Some(-half_pi),
            linear: asked.0,
            angular: asked.1,
            moving: true,
            drift: [0.0, 0.0],
            to_go_m: goal[0].hypot(goal[1]),
            goal: Some(goal),
        });
        bodies.extend(near.iter().map(|n| Body {
            x: n.ahead_m,
            y: n.left_m,
            heading: n.heading_rad.map(|h| h - half_pi),
            linear: 0.0,
            angular: 0.0,
            moving: false,
            drift: [0.0, 0.0],
            to_go_m: n.goal_m.map_or(0.0, |g| to_go(g, n.ahead_m, n.left_m)),
            goal: n.goal_m,
        }));
        let out = self.filter.apply(&bodies)[0];
        let (v, w) = self.filter.config().saturate(asked.0, asked.1);
        if (out.linear - v).abs() > 1e-12 || (out.angular - w).abs() > 1e-12 {
            self.changed += 1;
        }
        Avoided {
            linear: out.linear,
            angular: out.angular,
            held_by: out
                .held_by
                .and_then(|k| k.checked_sub(1))
                .map(|k| near[k].robot_id),
        }
    }
}

/// The settings of `robot-agent --safety FILE`: TOML, the fields of
/// [`SafetyConfig`] (those left out take their defaults); an unknown
/// field, or a bad value, is refused by name.
pub fn settings_from_toml(text: &str) -> Result<SafetyConfig, String> {
    let config: SafetyConfig = toml::from_str(text).map_err(|e| e.to_string())?;
    config.validate().map_err(|e| e.to_string())?;
    Ok(config)
}

/// The neighbours several units told of, each once: the one from the
/// newest vector (`(stamp, neighbours)` per unit).
pub fn merge<'a>(told: impl IntoIterator<Item = (f64, &'a [Neighbour])>) -> Vec<Neighbour> {
    let mut best: std::collections::BTreeMap<RobotId, (f64, Neighbour)> = Default::default();
    for (stamp, list) in told {
        for n in list {
            match best.get(&n.robot_id) {
                Some((s, _)) if *s >= stamp => {}
                _ => {
                    best.insert(n.robot_id, (stamp, *n));
                }
            }
        }
    }
    best.into_values().map(|(_, n)| n).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neighbour(id: RobotId, ahead: f64, left: f64, heading: Option<f64>) -> Neighbour {
        Neighbour {
            robot_id: id,
            ahead_m: ahead,
            left_m: left,
            heading_rad: heading,
            goal_m: None,
        }
    }

    /// By hand, with the default settings (radius 0.065 m, clearance
    /// 0.01, gamma 1000, so 1e5 here; 0.2 m/s): alone, the command
    /// passes, saturated into the bound as the agent would (0.3 -> 0.2,
    /// the turn scaled alike). A neighbour straight ahead, facing it: the
    /// floor is 0.135 m, and the points 0.002 m ahead of each centre keep
    /// 0.137. At 0.137 m the points are 0.133 apart: `h < 0`, the robot
    /// asked straight at it is stopped (it may only back off). At 0.16 m
    /// the points' `h = 0.156^2 - 0.137^2 = 5.567e-3` allows `2 x 0.156 v
    /// <= 1e5 h^3`: v = 0.0553 m/s. At 0.15 m, `h = 2.547e-3`, v = 5.66e-3
    /// m/s, under a fifth of the asked: held, and it says by whom. The
    /// same neighbour behind it, or 0.4 m ahead, changes nothing.
    #[test]
    fn a_neighbour_ahead_brakes_it_one_behind_does_not() {
        let mut a = Avoider::new(SafetyConfig::default()).unwrap();
        let out = a.apply((0.3, 0.6), [1.0, 0.0], &[]);
        assert!((out.linear - 0.2).abs() < 1e-12 && (out.angular - 0.4).abs() < 1e-12);
        assert_eq!(a.changed(), 0);
        let facing = Some(std::f64::consts::PI);
        let out = a.apply((0.2, 0.0), [1.0, 0.0], &[neighbour(7, 0.137, 0.0, facing)]);
        assert!(out.linear <= 1e-9, "{out:?}");
        let out = a.apply((0.2, 0.0), [1.0, 0.0], &[neighbour(7, 0.16, 0.0, facing)]);
        let h: f64 = 0.156f64.powi(2) - 0.137f64.powi(2);
        assert!(
            (out.linear - 1e5 * h.powi(3) / (2.0 * 0.156)).abs() < 1e-9,
            "{out:?}"
        );
        assert!((out.linear - 0.0553).abs() < 1e-4, "{out:?}");
        let close = [neighbour(7, 0.15, 0.0, facing)];
        let mut held = None;
        for _ in 0..10 {
            let out = a.apply((0.2, 0.0), [1.0, 0.0], &close);
            assert!(out.linear < 5.7e-3, "{out:?}");
            held = held.or(out.held_by);
        }
        assert_eq!(held, Some(7));
        assert!(a.changed() >= 12);
        for n in [
            neighbour(7, -0.16, 0.0, None),
            neighbour(7, 0.4, 0.0, facing),
        ] {
            let out =
                Avoider::new(SafetyConfig::default())
                    .unwrap()
                    .apply((0.2, 0.0), [1.0, 0.0], &[n]);
            assert_eq!((out.linear, out.angular), (0.2, 0.0));
        }
    }

    /// Two robots driven at each other, each filtering only its own
    /// command with the other as a standing obstacle told of by a unit
    /// (the decentralised barrier): stepped as unicycles for 20 s at 30
    /// frames a second, their centres never come closer than the floor,
    /// 0.135 m (2 x 0.065 + 0.01 / 2), and each is held back.
    #[test]
    fn two_robots_each_keeping_its_share_never_touch() {
        let cfg = SafetyConfig::default();
        let mut f = [Avoider::new(cfg).unwrap(), Avoider::new(cfg).unwrap()];
        // (x, y, heading from +x), each heading for the other's start.
        let mut s = [(0.0, 0.0, 0.0), (0.6, 0.01, std::f64::consts::PI)];
        let goals = [(0.6, 0.01), (0.0, 0.0)];
        let dt = 1.0 / 30.0;
        let mut closest = f64::INFINITY;
        for _ in 0..600 {
            let mut cmd = [(0.0, 0.0); 2];
            for i in 0..2 {
                let (x, y, h) = s[i];
                let local = |px: f64, py: f64| {
                    let (dx, dy) = (px - x, py - y);
                    [dx * h.cos() + dy * h.sin(), -dx * h.sin() + dy * h.cos()]
                };
                let g = local(goals[i].0, goals[i].1);
                let o = s[1 - i];
                let n = local(o.0, o.1);
                let near = [Neighbour {
                    robot_id: (1 - i) as RobotId,
                    ahead_m: n[0],
                    left_m: n[1],
                    heading_rad: Some(o.2 - h),
                    goal_m: Some(local(goals[1 - i].0, goals[1 - i].1)),
                }];
                let asked = protocol::law(g, protocol::MotionGains::default());
                let out = f[i].apply(asked, g, &near);
                cmd[i] = (out.linear, out.angular);
            }
            for i in 0..2 {
                let (v, w) = cmd[i];
                s[i].0 += v * s[i].2.cos() * dt;
                s[i].1 += v * s[i].2.sin() * dt;
                s[i].2 += w * dt;
            }
            closest = closest.min((s[0].0 - s[1].0).hypot(s[0].1 - s[1].1));
        }
        assert!(closest >= cfg.floor_distance() - 1e-3, "{closest}");
        assert!(f[0].changed() > 0 && f[1].changed() > 0);
    }

    /// The `--safety` file: the fields given, the rest the defaults; the
    /// settings the launcher writes read back the same; an unknown field
    /// and a bad value are refused by name.
    #[test]
    fn the_settings_file_names_a_bad_field() {
        let c = settings_from_toml("robot_radius_m = 0.05\nmax_speed_mps = 0.03\n").unwrap();
        assert_eq!((c.robot_radius_m, c.max_speed_mps), (0.05, 0.03));
        assert_eq!(c.margin_m, SafetyConfig::default().margin_m);
        let written = toml::to_string(&c).unwrap();
        assert_eq!(settings_from_toml(&written), Ok(c));
        let e = settings_from_toml("robot_radius = 0.05\n").unwrap_err();
        assert!(e.contains("unknown field `robot_radius`"), "{e}");
        let e = settings_from_toml("barrier_gain = -1.0\n").unwrap_err();
        assert!(e.contains("barrier_gain"), "{e}");
    }

    /// A neighbour two units told of is taken from the newer vector.
    #[test]
    fn the_newer_units_neighbour_wins() {
        let old = [neighbour(2, 0.3, 0.0, None), neighbour(5, 1.0, 0.0, None)];
        let new = [neighbour(2, 0.25, 0.01, None)];
        let m = merge([(1.0, &old[..]), (1.1, &new[..])]);
        assert_eq!(m.iter().map(|n| n.robot_id).collect::<Vec<_>>(), [2, 5]);
        assert_eq!((m[0].ahead_m, m[0].left_m), (0.25, 0.01));
        let m = merge([(1.1, &new[..]), (1.0, &old[..])]);
        assert_eq!(m[0].ahead_m, 0.25);
    }
}
