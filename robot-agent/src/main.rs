//! `robot-agent`: one robot's agent node.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{ensure, Result};
use clap::{Parser, ValueEnum};
use protocol::transport::{init_logging, shutdown_requested, ConnectArgs};
use robot_agent::node::{self, AgentClock};
use robot_agent::{AgentConfig, DiffDrive};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Driver {
    /// A simulated robot: wheel speeds are published for `sim-world`.
    Sim,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Clock {
    Realtime,
    Lockstep,
}

/// Applies velocity commands to one robot safely: validation, limits, watchdog.
#[derive(Debug, Parser)]
#[command(name = "robot-agent", version, about)]
struct Cli {
    /// The robot's id.
    #[arg(long)]
    id: u32,
    /// Where wheel speeds go.
    #[arg(long, value_enum, default_value = "sim")]
    driver: Driver,
    /// Real time (own watchdog timer) or lockstep (time from the commands).
    #[arg(long, value_enum, default_value = "realtime")]
    clock: Clock,
    /// Stop when no valid command arrived for this long, milliseconds.
    #[arg(long, default_value_t = 250.0)]
    watchdog_ms: f64,
    /// Largest linear speed, m/s (the paper's Khepera III cap: 0.03).
    #[arg(long)]
    max_linear_mps: Option<f64>,
    /// Largest angular speed, rad/s.
    #[arg(long)]
    max_angular_radps: Option<f64>,
    /// Control tick in real time, milliseconds.
    #[arg(long, default_value_t = 20)]
    tick_ms: u64,
    /// Exit (stopping the robot) when standard input closes (the launcher died).
    #[arg(long)]
    exit_with_parent: bool,
    #[command(flatten)]
    connect: ConnectArgs,
}

fn run(cli: Cli) -> Result<()> {
    init_logging();
    ensure!(cli.watchdog_ms > 0.0, "--watchdog-ms must be positive");
    ensure!(cli.tick_ms > 0, "--tick-ms must be positive");
    let Driver::Sim = cli.driver;
    let config = AgentConfig {
        robot_id: cli.id,
        drive: DiffDrive::KHEPERA_III,
        max_linear_mps: cli.max_linear_mps,
        max_angular_radps: cli.max_angular_radps,
        watchdog_timeout_s: cli.watchdog_ms / 1000.0,
    };
    let clock = match cli.clock {
        Clock::Realtime => AgentClock::Realtime {
            tick: Duration::from_millis(cli.tick_ms),
        },
        Clock::Lockstep => AgentClock::Lockstep,
    };
    let exit_with_parent = cli.exit_with_parent;
    protocol::transport::run_node(&cli.connect, |session, keys| async move {
        node::run(
            &session,
            &keys,
            config,
            clock,
            shutdown_requested(exit_with_parent),
        )
        .await
        .map(|_| ())
    })
}

fn main() -> ExitCode {
    protocol::transport::exit_code(run(Cli::parse()))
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
