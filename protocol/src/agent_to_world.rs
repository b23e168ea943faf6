//! Robot agent -> simulated world: wheel speeds (simulation only; a real
//! robot's driver talks to its own hardware instead).

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};
use crate::observation::RobotId;

/// Wheel speeds of a differential-drive robot.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct WheelSpeeds {
    /// Left wheel, rad/s, positive forwards.
    pub left_radps: f64,
    /// Right wheel, rad/s, positive forwards.
    pub right_radps: f64,
}

impl WheelSpeeds {
    /// Both wheels still.
    pub const STOP: Self = Self {
        left_radps: 0.0,
        right_radps: 0.0,
    };
}

/// An agent's actuation of its simulated robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Actuation {
    /// The robot.
    pub robot_id: RobotId,
    /// Increases by one per actuation of this robot.
    pub sequence: u64,
    /// The camera frame whose command this answers (lockstep), if any.
    pub frame: Option<u64>,
    /// The wheel speeds.
    pub wheels: WheelSpeeds,
}

impl Message for Actuation {
    const KIND: u8 = 3;
    const NAME: &'static str = "Actuation";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite(
            "Actuation",
            [self.wheels.left_radps, self.wheels.right_radps],
        )
    }
}
