//! `sim-world`: the world node over Zenoh. It runs from a `world.json`
//! setup (what `rendezvous up` writes into the run directory; see
//! `sim_world::setup`); scenarios in one process are `rendezvous local`.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{ensure, Context, Result};
use clap::Parser;
use protocol::transport::{init_logging, shutdown_requested};
use protocol::Clock;
use sim_world::node::{self, WorldClock};
use sim_world::setup::WorldSetup;

use sim_world::cli::{Cli, Command};

fn run(cli: Cli) -> Result<bool> {
    let Command::Run {
        setup,
        clock,
        speed,
        step_timeout_ms,
        startup_timeout_ms,
        summary_out,
        exit_with_parent,
        connect,
    } = cli.command;
    init_logging();
    let text = std::fs::read_to_string(&setup)
        .with_context(|| format!("cannot read {}", setup.display()))?;
    let world = WorldSetup::parse_json(&text)
        .with_context(|| format!("world setup {}", setup.display()))?;
    ensure!(speed > 0.0 && speed.is_finite(), "--speed must be positive");
    let clock = match clock {
        Clock::Lockstep => WorldClock::Lockstep {
            step_timeout: std::time::Duration::from_millis(step_timeout_ms),
        },
        Clock::Realtime => WorldClock::Realtime { speed },
    };
    let started = Instant::now();
    let startup = std::time::Duration::from_millis(startup_timeout_ms);
    let report = protocol::transport::run_node(&connect, |session, keys| async move {
        node::run(
            &session,
            &keys,
            &world,
            clock,
            startup,
            shutdown_requested(exit_with_parent),
        )
        .await
    })?;
    tracing::info!(wall_s = started.elapsed().as_secs_f64(), "world done");
    let text = serde_json::to_string_pretty(&report)?;
    match summary_out {
        Some(path) => std::fs::write(&path, text)
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => println!("{text}"),
    }
    Ok(report.ground_truth.converged)
}

fn main() -> ExitCode {
    protocol::transport::run_exit_code(run(Cli::parse()))
}

#[cfg(test)]
mod tests {
    /// clap's own consistency checks on every subcommand (a flag declared
    /// twice, say, panics here rather than in a user's debug build).
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
