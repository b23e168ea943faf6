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
