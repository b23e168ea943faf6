//! Controller -> robot agent: one velocity command per robot per frame.
//! Fixed-size little-endian integers so that robot firmware decodes it with
//! plain offsets (see docs/PROTOCOL.md).

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::RobotId;

/// A velocity command for one robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct VelocityCommand {
    /// The robot it is for.
    #[serde(with = "le_u32")]
    #[cfg_attr(feature = "schema", schemars(with = "u32"))]
    pub robot_id: RobotId,
    /// Increases by one per command sent to this robot.
    #[serde(with = "le_u64")]
    #[cfg_attr(feature = "schema", schemars(with = "u64"))]
    pub sequence: u64,
    /// Sequence number of the camera frame it answers.
    #[serde(with = "le_u64")]
    #[cfg_attr(feature = "schema", schemars(with = "u64"))]
    pub frame: u64,
    /// When it was issued, seconds on the system's clock (UNIX time in
    /// real time; simulated time in lockstep).
    pub stamp_s: f64,
    /// How long after `stamp_s` it may be applied, seconds.
    pub valid_for_s: f64,
    /// Linear speed, m/s (rectified units/s without a metric layout).
    pub linear_mps: f64,
    /// Angular speed, rad/s, counter-clockwise seen from above.
    pub angular_radps: f64,
}

/// Fixed-size little-endian on the wire (postcard), a plain number in
/// human-readable formats (JSON recordings, files).
mod le_u32 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u32, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.serialize_u32(*v)
        } else {
            postcard::fixint::le::serialize(v, s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
        if d.is_human_readable() {
            u32::deserialize(d)
        } else {
            postcard::fixint::le::deserialize(d)
        }
    }
}

/// As [`le_u32`], for `u64`.
mod le_u64 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.serialize_u64(*v)
        } else {
            postcard::fixint::le::serialize(v, s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        if d.is_human_readable() {
            u64::deserialize(d)
        } else {
            postcard::fixint::le::deserialize(d)
        }
    }
}

impl Message for VelocityCommand {
    const KIND: u8 = 2;
    const NAME: &'static str = "VelocityCommand";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite(
            "VelocityCommand",
            [
                self.stamp_s,
                self.valid_for_s,
                self.linear_mps,
                self.angular_radps,
            ],
        )
    }
}

/// The gains of the law (5) a robot drives by with several cameras'
/// vectors ([`law`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionGains {
    /// `k_v`, 1/s.
    pub k_v: f64,
    /// `k_w`, 1/s.
    pub k_w: f64,
}

impl Default for MotionGains {
    /// The single-camera controller's default gains.
    fn default() -> Self {
        Self { k_v: 0.1, k_w: 1.0 }
    }
}

/// The paper's law (5) for a summed vector `[ahead, left]`, metres:
/// `(v, omega)` in m/s and rad/s: `v = k_v sign(cos alpha) rho`, `omega =
/// k_w (alpha - alpha_d)` with `alpha` the vector's angle from the
/// robot's heading and `alpha_d` 0 ahead, pi behind (it may drive
/// backwards). What an agent does with the sum of its units' vectors
/// (`robot_agent::combine`), and what a unit's safety filter predicts.
pub fn law(m: [f64; 2], g: MotionGains) -> (f64, f64) {
    let rho = m[0].hypot(m[1]);
    if rho == 0.0 {
        return (0.0, 0.0);
    }
    let alpha = m[1].atan2(m[0]);
    // sign(cos alpha), exactly 0 for a vector square to the heading (whose
    // cosine in floating point is not).
    let side = alpha.abs().total_cmp(&std::f64::consts::FRAC_PI_2);
    let sign = match side {
        std::cmp::Ordering::Less => 1.0,
        std::cmp::Ordering::Greater => -1.0,
        std::cmp::Ordering::Equal => 0.0,
    };
    let alpha_d = if alpha.abs() <= std::f64::consts::FRAC_PI_2 {
        0.0
    } else {
        std::f64::consts::PI
    };
    (g.k_v * sign * rho, g.k_w * wrap(alpha - alpha_d))
}

fn wrap(a: f64) -> f64 {
    let r = a.rem_euclid(std::f64::consts::TAU);
    if r > std::f64::consts::PI {
        r - std::f64::consts::TAU
    } else {
        r
    }
}

/// A vector that [`law`] turns into `(v, omega)`, for a unit whose
/// safety filter changed what its vector would do: the angle `omega /
/// k_w` (within a quarter turn) ahead when `v >= 0`, behind otherwise, at
/// length `|v| / k_v`. A turn on the spot (`v = 0`) gets a vector of
/// 0.1 mm (the law cannot turn without one); beyond a quarter turn the
/// turn is capped there.
pub fn law_inverse(v: f64, omega: f64, g: MotionGains) -> [f64; 2] {
    let q = std::f64::consts::FRAC_PI_2 * (1.0 - 1e-9);
    let beta = (omega / g.k_w).clamp(-q, q);
    let alpha = if v >= 0.0 {
        beta
    } else {
        beta + std::f64::consts::PI
    };
    let rho = (v.abs() / g.k_v).max(1e-4);
    [rho * alpha.cos(), rho * alpha.sin()]
}

/// One control unit's motion vector for one robot (several cameras with
/// partial views, Aranda et al., IEEE T-RO 31(4), 2015): where the unit
/// wants the robot to go, in the robot's own frame. The robot sums the
/// fresh vectors of the units that see it and drives by the paper's law
/// (`robot_agent::combine`). The fixed-size fields come first, so that
/// firmware reads them at fixed offsets (docs/PROTOCOL.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct UnitMotion {
    /// The robot it is for.
    #[serde(with = "le_u32")]
    #[cfg_attr(feature = "schema", schemars(with = "u32"))]
    pub robot_id: RobotId,
    /// The unit's camera frame it answers.
    #[serde(with = "le_u64")]
    #[cfg_attr(feature = "schema", schemars(with = "u64"))]
    pub frame: u64,
    /// When the frame was taken, seconds on the system's clock (UNIX time
    /// in real time; simulated time in lockstep).
    pub stamp_s: f64,
    /// How long after `stamp_s` it may be summed, seconds.
    pub valid_for_s: f64,
    /// The vector's component along the robot's heading, metres; in
    /// the scale-free mode (`scale_refs` not empty) the unit's own unit of
    /// length (its landmarks' size, which it is not told),
    /// which only the ratios of `scale_refs` relate to another unit's.
    pub ahead_m: f64,
    /// Its component to the robot's left.
    pub left_m: f64,
    /// The unit's camera (also the key's last chunk).
    pub camera_id: String,
    /// Scale-free mode (Aranda et al., IEEE TCST 27(4), 2019): the
    /// distances, in the unit's own units (those of `ahead_m`), from this
    /// robot to robots the unit sees, for the robot to rescale its units'
    /// vectors by the ratios of the distances two units give to one
    /// robot; empty in the metric mode.
    pub scale_refs: Vec<ScaleRef>,
    /// The robots near this one in the unit's view, for the agent's
    /// safety filter (`robot_agent::avoid`), nearest first; empty when
    /// the unit's safety filter is off.
    pub neighbours: Vec<Neighbour>,
}

/// The most scale references a [`UnitMotion`] carries.
pub const MAX_SCALE_REFS: usize = 8;

/// A distance a scale-free unit measured from a robot to another robot
/// it sees ([`UnitMotion::scale_refs`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ScaleRef {
    /// The other robot.
    #[serde(with = "le_u32")]
    #[cfg_attr(feature = "schema", schemars(with = "u32"))]
    pub robot_id: RobotId,
    /// How far it is, in the unit's own units.
    pub distance: f64,
}

/// The most neighbours a [`UnitMotion`] carries.
pub const MAX_NEIGHBOURS: usize = 24;

/// A robot near the one a [`UnitMotion`] is for, as the unit saw it, in
/// that robot's own frame (metres ahead of it and to its left): what the
/// agent keeps its robot away from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Neighbour {
    /// The neighbour.
    #[serde(with = "le_u32")]
    #[cfg_attr(feature = "schema", schemars(with = "u32"))]
    pub robot_id: RobotId,
    /// Its centre, metres along this robot's heading.
    pub ahead_m: f64,
    /// Its centre, metres to this robot's left.
    pub left_m: f64,
    /// Its heading less this robot's, radians counter-clockwise; `None`
    /// when the unit saw it without one (it gets no vector: it stands).
    pub heading_rad: Option<f64>,
    /// Its desired place in the unit's view, `[ahead, left]` metres in
    /// this robot's frame; `None` when it has none there.
    pub goal_m: Option<[f64; 2]>,
}

impl Message for UnitMotion {
    const KIND: u8 = 10;
    const NAME: &'static str = "UnitMotion";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite(
            "UnitMotion",
            [self.stamp_s, self.valid_for_s, self.ahead_m, self.left_m]
                .into_iter()
                .chain(self.scale_refs.iter().map(|r| r.distance))
                .chain(self.neighbours.iter().flat_map(|n| {
                    [n.ahead_m, n.left_m, n.heading_rad.unwrap_or(0.0)]
                        .into_iter()
                        .chain(n.goal_m.into_iter().flatten())
                })),
        )?;
        let invalid = |reason: &str| DecodeError::Invalid {
            message: "UnitMotion",
            reason: reason.to_string(),
        };
        if !(self.valid_for_s > 0.0) {
            return Err(invalid("valid_for_s must be positive"));
        }
        if !crate::keys::valid_chunk(&self.camera_id) {
            return Err(invalid(
                "camera_id must be a key chunk (letters, digits, `-`, `_`, `.`)",
            ));
        }
        if self.scale_refs.len() > MAX_SCALE_REFS {
            return Err(invalid("at most 8 scale references"));
        }
        if self.scale_refs.iter().any(|r| !(r.distance > 0.0)) {
            return Err(invalid("scale references' distances must be positive"));
        }
        if self.scale_refs.iter().any(|r| r.robot_id == self.robot_id) {
            return Err(invalid("a robot is not its own scale reference"));
        }
        if self.neighbours.len() > MAX_NEIGHBOURS {
            return Err(invalid("at most 24 neighbours"));
        }
        if self.neighbours.iter().any(|n| n.robot_id == self.robot_id) {
            return Err(invalid("a robot is not its own neighbour"));
        }
        Ok(())
    }
}

/// A control unit's view of one frame (several cameras): the robots it
/// saw and those it sent a vector, and its cost. The launcher builds the
/// camera graph (`controller_node::multicam::CameraGraph`) from the last
/// one of each unit. Published once per frame the unit used, on
/// `unit/<cam>/status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct UnitStatus {
    /// The unit's camera (also the key's chunk).
    pub camera_id: String,
    /// The frame.
    pub frame: u64,
    /// When it was taken, seconds (as [`UnitMotion::stamp_s`]).
    pub stamp_s: f64,
    /// The robots in its image, ascending.
    pub seen: Vec<RobotId>,
    /// Those it sent a vector (seen with a heading, in the template),
    /// ascending.
    pub driven: Vec<RobotId>,
    /// Its Lyapunov term `V_j = 1/2 sum |p_d - p|^2` over the robots it
    /// placed, square metres.
    pub cost_m2: f64,
}

impl Message for UnitStatus {
    const KIND: u8 = 11;
    const NAME: &'static str = "UnitStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite("UnitStatus", [self.stamp_s, self.cost_m2])?;
        let invalid = |reason: &str| DecodeError::Invalid {
            message: "UnitStatus",
            reason: reason.to_string(),
        };
        if !crate::keys::valid_chunk(&self.camera_id) {
            return Err(invalid(
                "camera_id must be a key chunk (letters, digits, `-`, `_`, `.`)",
            ));
        }
        if !(self.cost_m2 >= 0.0) {
            return Err(invalid("cost_m2 must be zero or positive"));
        }
        if self.driven.iter().any(|r| !self.seen.contains(r)) {
            return Err(invalid("a driven robot must be one seen"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inverse by hand, through the law: k_v = 0.1, k_w = 1. Ahead at
    /// 0.02 m/s turning 0.3 rad/s: the vector 0.2 m at 0.3 rad; backwards
    /// at 0.01 m/s turning -0.5: 0.1 m at pi - 0.5; a turn on the spot:
    /// 0.1 mm, so 1e-5 m/s. The law gives each command back.
    #[test]
    fn the_laws_inverse_gives_the_command_back() {
        let g = MotionGains { k_v: 0.1, k_w: 1.0 };
        let m = law_inverse(0.02, 0.3, g);
        assert!(
            (m[0] - 0.2 * 0.3f64.cos()).abs() < 1e-15 && (m[1] - 0.2 * 0.3f64.sin()).abs() < 1e-15
        );
        for (v, w) in [(0.02, 0.3), (-0.01, -0.5), (0.03, 0.0), (-0.02, 1.2)] {
            let (v2, w2) = law(law_inverse(v, w, g), g);
            assert!(
                (v2 - v).abs() < 1e-15 && (w2 - w).abs() < 1e-12,
                "{v} {w}: {v2} {w2}"
            );
        }
        let m = law_inverse(-0.01, -0.5, g);
        assert!((m[1].atan2(m[0]) - (std::f64::consts::PI - 0.5)).abs() < 1e-12);
        let (v, w) = law(law_inverse(0.0, 0.4, g), g);
        assert!((v - 1e-5).abs() < 1e-15 && (w - 0.4).abs() < 1e-12);
    }
}
