//! Controller -> robot agent: one velocity command per robot per frame.
//! Fixed-size little-endian integers so that robot firmware decodes it with
//! plain offsets (see docs/PROTOCOL.md).

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::RobotId;

/// A velocity command for one robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VelocityCommand {
    /// The robot it is for.
    #[serde(with = "postcard::fixint::le")]
    pub robot_id: RobotId,
    /// Increases by one per command sent to this robot.
    #[serde(with = "postcard::fixint::le")]
    pub sequence: u64,
    /// Sequence number of the camera frame it answers.
    #[serde(with = "postcard::fixint::le")]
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
