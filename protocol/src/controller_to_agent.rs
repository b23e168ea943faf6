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
    /// The vector's component along the robot's heading, metres
    /// (rectified units without a metric layout).
    pub ahead_m: f64,
    /// Its component to the robot's left.
    pub left_m: f64,
    /// The unit's camera (also the key's last chunk).
    pub camera_id: String,
    /// Scale-free mode (Aranda et al., IEEE TCST 2019): the image
    /// distances, pixels, from this robot to its nearest neighbours in
    /// the unit's view, for the robot to rescale the units' vectors by;
    /// empty otherwise.
    pub neighbour_px: Vec<f64>,
}

/// The most neighbour distances a [`UnitMotion`] carries.
pub const MAX_NEIGHBOUR_DISTANCES: usize = 8;

impl Message for UnitMotion {
    const KIND: u8 = 10;
    const NAME: &'static str = "UnitMotion";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite(
            "UnitMotion",
            [self.stamp_s, self.valid_for_s, self.ahead_m, self.left_m]
                .into_iter()
                .chain(self.neighbour_px.iter().copied()),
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
        if self.neighbour_px.len() > MAX_NEIGHBOUR_DISTANCES {
            return Err(invalid("at most 8 neighbour distances"));
        }
        if self.neighbour_px.iter().any(|d| !(*d > 0.0)) {
            return Err(invalid("neighbour distances must be positive"));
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
