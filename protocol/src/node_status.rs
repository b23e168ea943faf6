//! Any node -> operator: liveness detail and message counters, published
//! about once a second and once more on shutdown.

use serde::{Deserialize, Serialize};

use crate::codec::{DecodeError, Message};
use crate::controller_to_operator::Counters;

/// A node's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct NodeStatus {
    /// `camera`, `controller`, `agent`, `world`.
    pub role: String,
    /// Its id within the role.
    pub id: String,
    /// Message counters.
    pub counters: Counters,
    /// Role-specific counters, e.g. `watchdog_stops`.
    pub extra: Vec<(String, u64)>,
    /// Last problem seen, if any.
    pub problem: Option<String>,
    /// True in the last report before the node exits.
    pub final_report: bool,
}

impl Message for NodeStatus {
    const KIND: u8 = 7;
    const NAME: &'static str = "NodeStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}
