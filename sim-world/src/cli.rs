//! The `sim-world` command line (feature `node`): its flags and subcommands, in the
//! library so that the launcher's tests (`system::nodes`) parse the
//! command lines they build with the binary's own parser, no process
//! spawned.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use protocol::transport::ConnectArgs;
use protocol::Clock;

/// Simulated world of unicycle robots and a flying uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "sim-world", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The world node: publishes ground truth per camera frame, applies the agents' actuation.
    Run {
        /// The world's setup (JSON, as `rendezvous up` writes it: `world.json`).
        #[arg(long)]
        setup: PathBuf,
        /// Lockstep (deterministic) or real time.
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: Clock,
        /// Real time only: simulated seconds per wall second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Lockstep only: longest wait for the agents' answers to one frame, milliseconds.
        #[arg(long, default_value_t = 2000)]
        step_timeout_ms: u64,
        /// Longest wait for the camera, the controller and every agent at start, milliseconds.
        #[arg(long, default_value_t = 60_000)]
        startup_timeout_ms: u64,
        /// Write the run's report (JSON: ground truth and final status) here at the end.
        #[arg(long)]
        summary_out: Option<PathBuf>,
        /// Exit when standard input closes (the launcher died).
        #[arg(long)]
        exit_with_parent: bool,
        #[allow(missing_docs)] // flattened: its flags carry their own help
        #[command(flatten)]
        connect: ConnectArgs,
    },
}
