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
    Up {
        /// Scenario file (TOML), e.g. scenarios/fig5.toml.
        scenario: PathBuf,
        /// Lockstep (reproducible, as fast as the machine allows) or real time.
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: Clock,
        /// Real time only: simulated seconds per wall second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Use this router instead of starting one (e.g. tcp/192.168.1.10:7447).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Option<String>,
        /// Start only these roles (comma-separated: world,camera,controller,agents).
        #[arg(long, value_delimiter = ',')]
        only: Option<Vec<String>>,
        /// Key namespace (default: a fresh one per run).
        #[arg(long)]
        namespace: Option<String>,
        /// Where run directories go.
        #[arg(long, default_value = "runs")]
        runs_dir: PathBuf,
        /// Where the node binaries are (default: next to this one).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Give up after this many wall seconds (default: scaled from the scenario).
        #[arg(long)]
        timeout_s: Option<f64>,
    },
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
        Command::Up {
            scenario,
            clock,
            speed,
            connect,
            only,
            namespace,
            runs_dir,
            bin_dir,
            timeout_s,
        } => protocol::transport::block_on(launcher::up(launcher::UpOptions {
            scenario,
            clock,
            speed,
            connect,
            only,
            namespace,
            runs_dir,
            bin_dir,
            timeout_s,
        })),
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
