//! The world: N unicycle robots (eq. 13) integrated at a fixed step, driven
//! by wheel speeds through a differential-drive model, with an optional
//! first-order actuator lag, an optional rectangular boundary (a wall), and a
//! count of collisions between robot disks (reported, not resolved).

use protocol::{RobotId, RobotPose, WheelSpeeds};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// A differential-drive chassis as the world's physics sees it: what wheel
/// speeds do to the body. It is the world's own model of the robot, kept
/// apart from the agent's kinematics (`robot_agent::drive`) so that the
/// ground truth does not run the code it checks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chassis {
    /// Distance between the wheels' contact points, metres.
    pub wheel_base_m: f64,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// The motors' top wheel speed, rad/s (faster requests saturate).
    pub max_wheel_radps: f64,
}

impl Chassis {
    /// The K-Team Khepera III: 88.4 mm between the wheels, 20.5 mm wheel
    /// radius, 0.5 m/s top speed at the rim.
    pub const KHEPERA_III: Self = Self {
        wheel_base_m: 0.0884,
        wheel_radius_m: 0.0205,
        max_wheel_radps: 0.5 / 0.0205,
    };

    /// The body's `(v, omega)` under `wheels`, each wheel saturating at the
    /// motors' top speed on its own.
    pub fn body(&self, wheels: WheelSpeeds) -> (f64, f64) {
        let m = self.max_wheel_radps;
        let rim_l = self.wheel_radius_m * wheels.left_radps.clamp(-m, m);
        let rim_r = self.wheel_radius_m * wheels.right_radps.clamp(-m, m);
        (0.5 * (rim_r + rim_l), (rim_r - rim_l) / self.wheel_base_m)
    }

    /// The wheel speeds that move the body at `(v, omega)`, unsaturated
    /// (for tests and scripted robots).
    pub fn wheels_for(&self, linear_mps: f64, angular_radps: f64) -> WheelSpeeds {
        let spread = 0.5 * angular_radps * self.wheel_base_m;
        WheelSpeeds {
            left_radps: (linear_mps - spread) / self.wheel_radius_m,
            right_radps: (linear_mps + spread) / self.wheel_radius_m,
        }
    }
}

/// How the world behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldConfig {
    /// Integration step, seconds.
    pub dt_s: f64,
    /// The robots' drive (wheel limits are applied by the world too).
    pub drive: Chassis,
    /// Radius of a robot's disk, metres (Khepera III: 6.5 cm).
    pub robot_radius_m: f64,
    /// Time constant of the actuators' first-order lag, seconds; `None` for
    /// instant response.
    pub actuator_lag_s: Option<f64>,
    /// Walls: `[[x_min, y_min], [x_max, y_max]]`, metres.
    pub boundary: Option<[[f64; 2]; 2]>,
}

impl Default for WorldConfig {
    /// 10 ms steps, Khepera III robots, no lag, no walls.
    fn default() -> Self {
        Self {
            dt_s: 0.01,
            drive: Chassis::KHEPERA_III,
            robot_radius_m: 0.065,
            actuator_lag_s: None,
            boundary: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct SimRobot {
    id: RobotId,
    x: f64,
    y: f64,
    phi: f64,
    wheels: WheelSpeeds,
    v: f64,
    omega: f64,
    at_wall: bool,
}

/// The simulated floor and its robots.
#[derive(Debug, Clone)]
pub struct World {
    config: WorldConfig,
    robots: Vec<SimRobot>,
    time_s: f64,
    steps: u64,
    collisions: u64,
    wall_hits: u64,
    contacts: HashSet<(usize, usize)>,
    order: Vec<usize>,
}

/// Exact unicycle motion over `dt` with constant `(v, omega)`:
/// `x' = -v sin(phi)`, `y' = v cos(phi)`, `phi' = omega`.
pub fn unicycle_step(x: f64, y: f64, phi: f64, v: f64, omega: f64, dt: f64) -> (f64, f64, f64) {
    if omega.abs() < 1e-9 {
        (
            x - v * dt * phi.sin(),
            y + v * dt * phi.cos(),
            phi + omega * dt,
        )
    } else {
        let phi2 = phi + omega * dt;
        (
            x + v / omega * (phi2.cos() - phi.cos()),
            y + v / omega * (phi2.sin() - phi.sin()),
            phi2,
        )
    }
}

impl World {
    /// A world with robots at `poses`, all still.
    pub fn new(config: WorldConfig, poses: &[RobotPose]) -> Self {
        let robots = poses
            .iter()
            .map(|p| SimRobot {
                id: p.id,
                x: p.x_m,
                y: p.y_m,
                phi: p.heading_rad,
                wheels: WheelSpeeds::STOP,
                v: 0.0,
                omega: 0.0,
                at_wall: false,
            })
            .collect();
        let mut w = Self {
            config,
            robots,
            time_s: 0.0,
            steps: 0,
            collisions: 0,
            wall_hits: 0,
            contacts: HashSet::new(),
            order: (0..poses.len()).collect(),
        };
        // Robots placed overlapping are in contact from the start, not a collision.
        w.contacts = w.find_contacts();
        w
    }

    /// Its configuration.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// Sets a robot's wheel speeds; false when no such robot exists.
    pub fn set_wheels(&mut self, id: RobotId, wheels: WheelSpeeds) -> bool {
        match self.robots.iter_mut().find(|r| r.id == id) {
            Some(r) => {
                r.wheels = if wheels.left_radps.is_finite() && wheels.right_radps.is_finite() {
                    wheels
                } else {
                    WheelSpeeds::STOP
                };
                true
            }
            None => false,
        }
    }

    /// Sets the wheels of the robot at `index` (in the order of creation).
    pub fn set_wheels_at(&mut self, index: usize, wheels: WheelSpeeds) {
        if let Some(r) = self.robots.get_mut(index) {
            r.wheels = wheels;
        }
    }

    /// Advances by one step.
    pub fn step(&mut self) {
        let dt = self.config.dt_s;
        let blend = self
            .config
            .actuator_lag_s
            .map(|tau| 1.0 - (-dt / tau).exp());
        let radius = self.config.robot_radius_m;
        for r in &mut self.robots {
            let (v_cmd, w_cmd) = self.config.drive.body(r.wheels);
            match blend {
                Some(b) => {
                    r.v += (v_cmd - r.v) * b;
                    r.omega += (w_cmd - r.omega) * b;
                }
                None => {
                    r.v = v_cmd;
                    r.omega = w_cmd;
                }
            }
            let (x, y, phi) = unicycle_step(r.x, r.y, r.phi, r.v, r.omega, dt);
            r.phi = protocol_wrap(phi);
            (r.x, r.y) = (x, y);
            if let Some([[x0, y0], [x1, y1]]) = self.config.boundary {
                let (cx, cy) = (
                    r.x.clamp(x0 + radius, x1 - radius),
                    r.y.clamp(y0 + radius, y1 - radius),
                );
                let hit = cx != r.x || cy != r.y;
                if hit && !r.at_wall {
                    self.wall_hits += 1;
                }
                r.at_wall = hit;
                (r.x, r.y) = (cx, cy);
            }
        }
        self.steps += 1;
        self.time_s = self.steps as f64 * dt;
        let now = self.find_contacts();
        self.collisions += now.difference(&self.contacts).count() as u64;
        self.contacts = now;
    }

    /// Pairs of robot indices whose disks overlap, by sweep and prune on `x`.
    fn find_contacts(&mut self) -> HashSet<(usize, usize)> {
        let d = 2.0 * self.config.robot_radius_m;
        let robots = &self.robots;
        // Nearly sorted from the last step: insertion sort is close to O(N).
        let order = &mut self.order;
        for i in 1..order.len() {
            let mut j = i;
            while j > 0 && robots[order[j - 1]].x > robots[order[j]].x {
                order.swap(j - 1, j);
                j -= 1;
            }
        }
        let mut found = HashSet::new();
        for (k, &i) in order.iter().enumerate() {
            for &j in &order[k + 1..] {
                if robots[j].x - robots[i].x >= d {
                    break;
                }
                if (robots[j].x - robots[i].x).hypot(robots[j].y - robots[i].y) < d {
                    found.insert((i.min(j), i.max(j)));
                }
            }
        }
        found
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Collisions so far: pairs of disks that came into contact.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }

    /// Times a robot ran into the boundary.
    pub fn wall_hits(&self) -> u64 {
        self.wall_hits
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// True without robots.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// The robots' poses, in the order of creation.
    pub fn poses(&self) -> impl Iterator<Item = RobotPose> + '_ {
        self.robots.iter().map(|r| RobotPose {
            id: r.id,
            x_m: r.x,
            y_m: r.y,
            heading_rad: r.phi,
        })
    }

    /// The robots' actual `(v, omega)`, in the order of creation.
    pub fn velocities(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.robots.iter().map(|r| (r.v, r.omega))
    }
}

/// `a` wrapped to `(-pi, pi]`.
fn protocol_wrap(a: f64) -> f64 {
    crate::metrics::wrap_angle(a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn world(pose: (f64, f64, f64)) -> World {
        let config = WorldConfig {
            dt_s: 0.01,
            ..WorldConfig::default()
        };
        World::new(
            config,
            &[RobotPose {
                id: 1,
                x_m: pose.0,
                y_m: pose.1,
                heading_rad: pose.2,
            }],
        )
    }

    fn pose(w: &World) -> (f64, f64, f64) {
        let p = w.poses().next().expect("one robot");
        (p.x_m, p.y_m, p.heading_rad)
    }

    #[test]
    fn straight_line() {
        let mut w = world((0.0, 0.0, 0.0));
        let d = w.config().drive;
        w.set_wheels(1, d.wheels_for(0.02, 0.0));
        for _ in 0..100 {
            w.step();
        }
        let (x, y, phi) = pose(&w);
        // Heading 0 moves along +y: 0.02 m/s for 1 s.
        assert!(x.abs() < 1e-12 && (y - 0.02).abs() < 1e-12 && phi.abs() < 1e-12);
    }

    #[test]
    fn pure_rotation_turns_left_for_positive_omega() {
        let mut w = world((0.3, 0.4, 0.0));
        let d = w.config().drive;
        w.set_wheels(1, d.wheels_for(0.0, PI / 4.0));
        for _ in 0..100 {
            w.step();
        }
        let (x, y, phi) = pose(&w);
        assert!((x - 0.3).abs() < 1e-12 && (y - 0.4).abs() < 1e-12);
        assert!((phi - PI / 4.0).abs() < 1e-9);
        // Now facing up-left: moving forward decreases x.
        w.set_wheels(1, d.wheels_for(0.01, 0.0));
        w.step();
        assert!(pose(&w).0 < 0.3);
    }

    #[test]
    fn circle_of_radius_v_over_omega() {
        let (v, om) = (0.03, 0.3);
        let mut w = world((0.0, 0.0, 0.0));
        let d = w.config().drive;
        w.set_wheels(1, d.wheels_for(v, om));
        // Heading +y turning left: the centre is at (-v/omega, 0).
        let centre = (-v / om, 0.0);
        let mut max_dev: f64 = 0.0;
        for _ in 0..3000 {
            w.step();
            let (x, y, _) = pose(&w);
            max_dev = max_dev.max(((x - centre.0).hypot(y - centre.1) - v / om).abs());
        }
        assert!(max_dev < 1e-9, "{max_dev}");
    }

    #[test]
    fn wheel_limits_are_respected() {
        let mut w = world((0.0, 0.0, 0.0));
        let d = w.config().drive;
        w.set_wheels(
            1,
            WheelSpeeds {
                left_radps: 1e3,
                right_radps: 1e3,
            },
        );
        w.step();
        let (v, _) = w.velocities().next().expect("robot");
        assert!((v - d.max_wheel_radps * d.wheel_radius_m).abs() < 1e-12);
    }

    #[test]
    fn actuator_lag_is_first_order() {
        let config = WorldConfig {
            dt_s: 0.01,
            actuator_lag_s: Some(0.2),
            ..WorldConfig::default()
        };
        let mut w = World::new(
            config,
            &[RobotPose {
                id: 1,
                x_m: 0.0,
                y_m: 0.0,
                heading_rad: 0.0,
            }],
        );
        w.set_wheels(1, config.drive.wheels_for(0.02, 0.0));
        for _ in 0..20 {
            w.step();
        }
        let (v, _) = w.velocities().next().expect("robot");
        // After one time constant: 1 - 1/e of the command.
        assert!((v - 0.02 * (1.0 - (-1.0f64).exp())).abs() < 1e-9, "{v}");
    }

    #[test]
    fn collisions_and_walls_are_counted() {
        let config = WorldConfig {
            dt_s: 0.01,
            boundary: Some([[0.0, 0.0], [1.0, 1.0]]),
            ..WorldConfig::default()
        };
        // Two robots 0.2 m apart driving at each other along x, and one at a wall.
        let poses = [
            RobotPose {
                id: 1,
                x_m: 0.3,
                y_m: 0.5,
                heading_rad: -PI / 2.0,
            },
            RobotPose {
                id: 2,
                x_m: 0.5,
                y_m: 0.5,
                heading_rad: PI / 2.0,
            },
            RobotPose {
                id: 3,
                x_m: 0.5,
                y_m: 0.9,
                heading_rad: 0.0,
            },
        ];
        let mut w = World::new(config, &poses);
        let d = config.drive;
        for id in 1..=3 {
            w.set_wheels(id, d.wheels_for(0.05, 0.0));
        }
        for _ in 0..200 {
            w.step();
        }
        assert_eq!(w.collisions(), 1);
        assert_eq!(w.wall_hits(), 1);
        let p3 = w.poses().nth(2).expect("robot 3");
        assert!((p3.y_m - (1.0 - 0.065)).abs() < 1e-12);
    }
}
