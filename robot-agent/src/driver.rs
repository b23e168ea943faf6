//! Drivers: where the agent's wheel speeds go. Real robots get their own
//! implementation of [`RobotDriver`]; the simulation's [`SimDriver`] hands
//! actuation to a sink (the in-process world, or a publisher).

use protocol::{RobotId, WheelSpeeds};
use thiserror::Error;

/// Why a driver could not apply wheel speeds.
#[derive(Debug, Error)]
pub enum DriverError {
    /// The link to the robot failed.
    #[error("robot {robot}: link failed: {reason}")]
    Link {
        /// The robot.
        robot: RobotId,
        /// What failed.
        reason: String,
    },
}

/// One robot's actuators.
pub trait RobotDriver {
    /// Applies wheel speeds until the next call.
    fn apply(&mut self, wheels: WheelSpeeds) -> Result<(), DriverError>;

    /// Stops the robot; called on shutdown and by the watchdog.
    fn stop(&mut self) -> Result<(), DriverError> {
        self.apply(WheelSpeeds::STOP)
    }
}

/// A simulated robot's driver: passes wheel speeds to a sink.
pub struct SimDriver<F: FnMut(RobotId, WheelSpeeds)> {
    robot: RobotId,
    sink: F,
}

impl<F: FnMut(RobotId, WheelSpeeds)> SimDriver<F> {
    /// A driver for `robot` that hands every actuation to `sink`.
    pub fn new(robot: RobotId, sink: F) -> Self {
        Self { robot, sink }
    }
}

impl<F: FnMut(RobotId, WheelSpeeds)> RobotDriver for SimDriver<F> {
    fn apply(&mut self, wheels: WheelSpeeds) -> Result<(), DriverError> {
        (self.sink)(self.robot, wheels);
        Ok(())
    }
}
