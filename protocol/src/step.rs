//! The one shape of every node's pure step ([`Step`]): the node is given
//! one [`Step::Input`] at a time, with the time ([`Now`]) as an argument,
//! and hands back its [`Outputs`]: the messages to publish, in order, its
//! status when one is due, a change of its liveliness, what its shell
//! should log, and whether its run is over. The shells (Zenoh, feature `node`) and the in-process
//! runner turn what they receive into inputs and carry the outputs out;
//! neither decides anything a step could.

use crate::node_status::NodeStatus;

/// The clocks a step is given: the UNIX clock (wall time, may step, only
/// compared with stamps) and a monotonic clock (any origin: watchdogs and
/// expiries). In lockstep both are the simulated time of the message.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Now {
    /// The UNIX clock, seconds.
    pub unix_s: f64,
    /// A monotonic clock, seconds.
    pub mono_s: f64,
}

impl Now {
    /// Both clocks at `t` (lockstep, where the messages carry the time).
    pub fn same(t: f64) -> Self {
        Self {
            unix_s: t,
            mono_s: t,
        }
    }
}

/// How loud a [`Log`] line is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Something worth knowing.
    Info,
    /// Something wrong, dropped or refused.
    Warn,
}

/// A line for the shell's log, decided by the step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Log {
    /// How loud.
    pub level: Level,
    /// What to say.
    pub text: String,
}

/// What one input gives.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs<M> {
    /// The messages to publish, in order.
    pub messages: Vec<M>,
    /// The status to publish now, when one is due.
    pub status: Option<NodeStatus>,
    /// `Some(true)`: declare the node alive; `Some(false)`: withdraw it.
    pub alive: Option<bool>,
    /// Lines for the shell's log.
    pub log: Vec<Log>,
    /// The node's run is over: cleanly (`Ok`), or with this failure.
    pub end: Option<Result<(), String>>,
}

impl<M> Default for Outputs<M> {
    fn default() -> Self {
        Self {
            messages: Vec::new(),
            status: None,
            alive: None,
            log: Vec::new(),
            end: None,
        }
    }
}

impl<M> Outputs<M> {
    /// Nothing to do.
    pub fn none() -> Self {
        Self::default()
    }

    /// These messages.
    pub fn messages(messages: impl IntoIterator<Item = M>) -> Self {
        Self {
            messages: messages.into_iter().collect(),
            ..Self::default()
        }
    }

    /// This status, due now.
    pub fn status(status: NodeStatus) -> Self {
        Self {
            status: Some(status),
            ..Self::default()
        }
    }

    /// With this status due too.
    pub fn with_status(mut self, status: NodeStatus) -> Self {
        self.status = Some(status);
        self
    }

    /// With the liveliness declared (`true`) or withdrawn.
    pub fn with_alive(mut self, alive: bool) -> Self {
        self.alive = Some(alive);
        self
    }

    /// The node's end: cleanly, or with this failure.
    pub fn ended(mut self, end: Result<(), String>) -> Self {
        self.end = Some(end);
        self
    }

    /// With a line for the log.
    pub fn log(mut self, level: Level, text: impl Into<String>) -> Self {
        self.log.push(Log {
            level,
            text: text.into(),
        });
        self
    }
}

/// A node's pure step: no network, no clock read, no I/O.
pub trait Step {
    /// What the node can be given.
    type Input;
    /// What it publishes.
    type Message;
    /// One input at `now`.
    fn step(&mut self, now: Now, input: Self::Input) -> Outputs<Self::Message>;
    /// The node's status report (`final_report` at its end).
    fn status(&self, final_report: bool) -> NodeStatus;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_build_up_in_order() {
        let o = Outputs::messages([1, 2])
            .log(Level::Warn, "a")
            .log(Level::Info, "b");
        assert_eq!(o.messages, vec![1, 2]);
        assert_eq!(o.status, None);
        assert_eq!(o.alive, None);
        assert_eq!(
            o.log,
            vec![
                Log {
                    level: Level::Warn,
                    text: "a".into()
                },
                Log {
                    level: Level::Info,
                    text: "b".into()
                }
            ]
        );
        assert_eq!(
            Now::same(2.5),
            Now {
                unix_s: 2.5,
                mono_s: 2.5
            }
        );
    }
}
