//! The one spelling of a run's clock, for every node, the launcher and
//! the in-process runner: [`Clock::Lockstep`] (deterministic: the world
//! steps when every agent has answered; simulated time is carried by the
//! messages) or [`Clock::Realtime`] (each machine's wall clock). With the
//! `node` feature it is also the `--clock` flag's value (`lockstep`,
//! `realtime`).

/// A run's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "node", derive(clap::ValueEnum))]
pub enum Clock {
    /// Wall clock (times the run's speed).
    Realtime,
    /// Deterministic: the world steps when every agent has answered.
    Lockstep,
}

impl Clock {
    /// The flag value (`--clock lockstep`).
    pub fn as_arg(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }

    /// Lockstep.
    pub fn is_lockstep(self) -> bool {
        self == Clock::Lockstep
    }
}

impl std::str::FromStr for Clock {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "lockstep" => Ok(Clock::Lockstep),
            "realtime" => Ok(Clock::Realtime),
            other => Err(format!("clock `{other}`: lockstep or realtime")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flag_value_reads_back() {
        for c in [Clock::Lockstep, Clock::Realtime] {
            assert_eq!(c.as_arg().parse::<Clock>(), Ok(c));
        }
        assert!("wall"
            .parse::<Clock>()
            .unwrap_err()
            .contains("lockstep or realtime"));
    }
}
