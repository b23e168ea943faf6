//! Start poses: before a trial, every robot driven to a given pose on the
//! landmark frame, so that a trial on real robots (whose starts no file
//! can set) begins from the same place every time.
//!
//! ```toml
//! [start]                         # in the controller's file
//! poses = [{ id = 1, pose = [0.2, 0.2, 0.0] }, { id = 2, pose = [0.4, 0.2, 0.0] }]
//! position_tolerance_m = 0.01     # default
//! heading_tolerance_deg = 2.0     # default
//! ```
//!
//! A pose is `[x, y, heading]`: metres on the landmark frame (landmark
//! `c0` at the origin, `x` toward `c1`), the heading in radians from `+y`,
//! counter-clockwise (the robots' convention). The controller drives each
//! robot to its point with the paper's step-1 law, through the safety
//! filter and its deadlock breaker (the Robotarium's `initialize` idea),
//! turns it in place to its heading once within the position tolerance,
//! and reports done when every robot is within both tolerances; from then
//! on it holds them still. Pure: no I/O.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use protocol::{ConfigError, RobotId};

/// The default position tolerance, metres.
pub const DEFAULT_POSITION_TOLERANCE_M: f64 = 0.01;
/// The default heading tolerance, degrees.
pub const DEFAULT_HEADING_TOLERANCE_DEG: f64 = 2.0;

/// One robot's start pose, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartPose {
    /// The robot.
    pub id: RobotId,
    /// `[x, y, heading]`: landmark frame, metres; radians from `+y`.
    pub pose: [f64; 3],
}

/// `[start]`, as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    /// Every robot's start pose.
    pub poses: Vec<StartPose>,
    /// A robot is placed within this distance, metres (default
    /// [`DEFAULT_POSITION_TOLERANCE_M`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_tolerance_m: Option<f64>,
    /// ... and this heading error, degrees (default
    /// [`DEFAULT_HEADING_TOLERANCE_DEG`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_tolerance_deg: Option<f64>,
}

/// Validated start poses.
#[derive(Debug, Clone, PartialEq)]
pub struct StartPoses {
    /// By robot: `[x, y, heading]` on the landmark frame.
    pub poses: BTreeMap<RobotId, [f64; 3]>,
    /// Metres.
    pub position_tolerance_m: f64,
    /// Radians.
    pub heading_tolerance_rad: f64,
}

fn invalid(field: &'static str, problem: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        problem: problem.into(),
    }
}

impl StartSection {
    /// Checks every value: finite poses, one per robot, no two robots
    /// closer than `min_spacing_m` (their diameter and a clearance: two
    /// robots could not both stand there), positive tolerances.
    pub fn validate(&self, min_spacing_m: f64) -> Result<StartPoses, ConfigError> {
        if self.poses.is_empty() {
            return Err(invalid(
                "start.poses",
                "empty: give [{ id = 1, pose = [x, y, heading] }, ...], or remove [start]",
            ));
        }
        let mut poses = BTreeMap::new();
        for p in &self.poses {
            if !p.pose.iter().all(|v| v.is_finite()) {
                return Err(invalid(
                    "start.poses",
                    format!("robot {}: {:?}: give finite numbers", p.id, p.pose),
                ));
            }
            if poses.insert(p.id, p.pose).is_some() {
                return Err(invalid(
                    "start.poses",
                    format!("robot {} is given twice: keep one pose", p.id),
                ));
            }
        }
        let all: Vec<(&RobotId, &[f64; 3])> = poses.iter().collect();
        for (k, (a, pa)) in all.iter().enumerate() {
            for (b, pb) in &all[k + 1..] {
                let d = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
                if d < min_spacing_m {
                    return Err(invalid(
                        "start.poses",
                        format!(
                            "robots {a} and {b} are {d:.3} m apart, closer than {min_spacing_m:.3} m \
                             (two robot radii and the safety clearance): move them apart"
                        ),
                    ));
                }
            }
        }
        let tol = self
            .position_tolerance_m
            .unwrap_or(DEFAULT_POSITION_TOLERANCE_M);
        if !(tol > 0.0 && tol.is_finite()) {
            return Err(invalid(
                "start.position_tolerance_m",
                format!("{tol}: give a positive distance, e.g. 0.01"),
            ));
        }
        let deg = self
            .heading_tolerance_deg
            .unwrap_or(DEFAULT_HEADING_TOLERANCE_DEG);
        if !(deg > 0.0 && deg < 180.0) {
            return Err(invalid(
                "start.heading_tolerance_deg",
                format!("{deg}: give degrees above 0 and below 180, e.g. 2"),
            ));
        }
        Ok(StartPoses {
            poses,
            position_tolerance_m: tol,
            heading_tolerance_rad: deg.to_radians(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn section(poses: &[(RobotId, [f64; 3])]) -> StartSection {
        StartSection {
            poses: poses
                .iter()
                .map(|&(id, pose)| StartPose { id, pose })
                .collect(),
            position_tolerance_m: None,
            heading_tolerance_deg: None,
        }
    }

    #[test]
    fn poses_are_checked_and_named() {
        let s = section(&[(1, [0.2, 0.2, 0.0]), (2, [0.4, 0.2, 1.0])])
            .validate(0.15)
            .unwrap();
        assert_eq!(s.poses[&2], [0.4, 0.2, 1.0]);
        assert_eq!(s.position_tolerance_m, 0.01);
        assert!((s.heading_tolerance_rad - 2f64.to_radians()).abs() < 1e-15);
        // 0.2 m apart against 0.25 m.
        let e = section(&[(1, [0.2, 0.2, 0.0]), (2, [0.4, 0.2, 1.0])])
            .validate(0.25)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("robots 1 and 2 are 0.200 m apart, closer than 0.250 m"),
            "{e}"
        );
        let e = section(&[(1, [0.2, 0.2, 0.0]), (1, [0.6, 0.2, 0.0])])
            .validate(0.1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("robot 1 is given twice"), "{e}");
        let e = section(&[(1, [f64::NAN, 0.2, 0.0])])
            .validate(0.1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("start.poses") && e.contains("finite"), "{e}");
        assert!(section(&[]).validate(0.1).is_err());
        let mut s = section(&[(1, [0.2, 0.2, 0.0])]);
        s.heading_tolerance_deg = Some(0.0);
        let e = s.validate(0.1).unwrap_err().to_string();
        assert!(e.contains("start.heading_tolerance_deg"), "{e}");
        s.heading_tolerance_deg = None;
        s.position_tolerance_m = Some(-1.0);
        let e = s.validate(0.1).unwrap_err().to_string();
        assert!(e.contains("start.position_tolerance_m"), "{e}");
    }
}
