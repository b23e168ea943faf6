//! `rendezvous`: starts and inspects a whole system. `up` runs a scenario
//! with every node as its own OS process around an embedded Zenoh router;
//! `router` runs a router for a lab LAN.

mod launcher;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use protocol::transport::{init_logging, shutdown_signal, ConnectArgs, Mode};

/// Vision-based formation control of ground robots from one uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "rendezvous", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The clock of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Clock {
    /// Wall clock (times --speed).
    Realtime,
    /// Deterministic: the world steps when every agent has answered.
    Lockstep,
}

impl Clock {
    fn as_arg(self) -> &'static str {
        match self {
            Clock::Realtime => "realtime",
            Clock::Lockstep => "lockstep",
        }
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs a scenario over processes: world, camera, controller, one agent per robot.
    Up(launcher::UpOptions),
    /// Runs a Zenoh router for a lab LAN: every node is a client of it.
    Router {
        /// Endpoint to listen on (repeatable).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        listen: Vec<String>,
        /// Zenoh configuration file (JSON5), e.g. config/router.json5.
        #[arg(long = "config")]
        zenoh_config: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    let result: Result<bool> = match cli.command {
        Command::Up(options) => protocol::transport::block_on(launcher::up(options)),
        Command::Router {
            listen,
            zenoh_config,
        } => protocol::transport::block_on(async {
            let args = ConnectArgs {
                zenoh_config,
                mode: Some(Mode::Router),
                listen,
                ..ConnectArgs::default()
            };
            let session = args.open().await?;
            eprintln!("router up on {:?}; Ctrl-C to stop", args.listen);
            shutdown_signal().await?;
            let _ = session.close().await;
            Ok(true)
        }),
    };
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
