//! Operator -> agents and controller: the latched emergency stop.
//!
//! `rendezvous stop` puts an engaged [`EmergencyStop`] on `<ns>/estop`;
//! every agent stops its robot at once and keeps it stopped, whatever the
//! controller sends, until `rendezvous resume` puts a released one. Each
//! agent and the controller answer a query on `<ns>/estop/latch/**` with
//! the last one they applied (their latch), so a node started while the
//! stop is latched starts stopped: any engaged answer latches it.

use serde::{Deserialize, Serialize};

use crate::codec::{all_finite, DecodeError, Message};

/// The longest reason accepted, bytes.
pub const MAX_ESTOP_REASON: usize = 256;

/// The emergency stop, engaged or released.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct EmergencyStop {
    /// True: stop and stay stopped; false: resume.
    pub engaged: bool,
    /// When the operator gave it, UNIX seconds (for the logs; an engaged
    /// stop is obeyed whatever its stamp).
    pub stamp_s: f64,
    /// Who and why, e.g. `rendezvous stop on lab-laptop`.
    pub reason: String,
}

impl EmergencyStop {
    /// A released latch that was never engaged: what a node answers
    /// before any stop.
    pub fn never_engaged() -> Self {
        Self {
            engaged: false,
            stamp_s: 0.0,
            reason: String::new(),
        }
    }
}

impl Message for EmergencyStop {
    const KIND: u8 = 9;
    const NAME: &'static str = "EmergencyStop";
    fn validate(&self) -> Result<(), DecodeError> {
        all_finite(Self::NAME, [self.stamp_s])?;
        if self.reason.len() > MAX_ESTOP_REASON {
            return Err(DecodeError::Invalid {
                message: Self::NAME,
                reason: format!(
                    "reason of {} bytes, at most {MAX_ESTOP_REASON}",
                    self.reason.len()
                ),
            });
        }
        Ok(())
    }
}
