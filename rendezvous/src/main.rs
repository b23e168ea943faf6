//! `rendezvous`: starts and inspects a whole system. `up` runs a scenario
//! with every node as its own OS process around an embedded Zenoh router
//! (a TLS one with access control under `--secure`); `lab` writes a lab
//! LAN's certificates and configurations; `router` runs a router for a lab
//! LAN; `stop` and `resume` latch and release the emergency stop.

mod estop;
mod inspect;
mod lab_folder;
mod launcher;
mod local;
mod record;
mod sweep;
mod teleop;
mod view;
#[cfg(feature = "opencv")]
mod vision;
mod ws_proxy;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use protocol::transport::{init_logging, shutdown_signal, ConnectArgs, Mode};
use viewing::{plot, recording};

/// Vision-based formation control of ground robots from one uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "rendezvous", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Where `rendezvous router` listens without `--listen` or `--config`.
const ROUTER_LISTEN: &str = "tcp/127.0.0.1:7447";

/// The clock of a run.
pub use protocol::Clock;

#[derive(Debug, Subcommand)]
enum Command {
    /// Runs a scenario over processes: world, camera, controller, one agent per robot.
    Up(launcher::UpOptions),
    /// Before a trial: drives the robots over processes to the scenario's
    /// `[robots] start` poses through the safety filter (the simulated
    /// world from `[robots] poses` or `random`), and ends once every one
    /// is within 2 cm and 5 degrees of its pose. Takes `up`'s options.
    Start(launcher::UpOptions),
    /// The target formation from a photo or a camera (needs the opencv build).
    #[command(subcommand)]
    Target(TargetCommand),
    /// Renders one frame of a scenario as the rendered camera sees it.
    #[cfg(feature = "opencv")]
    Render(vision::RenderPreview),
    /// Runs a scenario in one process (the same node steps as `up`, no
    /// network) and prints its summary as JSON; a rendered scenario renders
    /// and detects every frame (opencv build).
    Local(local::LocalOptions),
    /// Records everything published under a namespace into an MCAP file.
    Record(record::RecordOptions),
    /// Republishes a recording's messages (all, or `--only` some roles).
    Replay(record::ReplayOptions),
    /// Serves a running system (or a replay) to the Foxglove app, live:
    /// the floor scene, the camera image with its annotations, the plots.
    View(view::ViewOptions),
    /// Draws the paper's figure panels (PNG, SVG, CSV) from a recording.
    Plot {
        /// The recording (run.mcap).
        recording: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "figures")]
        out: PathBuf,
        /// The scenario, for the ground-truth formation error.
        #[arg(long)]
        scenario: Option<PathBuf>,
    },
    /// The noise sweep (over processes, or `--in-process`): final distance error against sigma.
    Sweep(sweep::SweepOptions),
    /// The emergency stop: every robot stops at once and stays stopped,
    /// whatever the controller sends, until `rendezvous resume`. Exits 2
    /// when an alive agent or the controller did not confirm.
    Stop(estop::EstopOptions),
    /// Releases the emergency stop: the robots follow the controller again.
    Resume(estop::EstopOptions),
    /// Drives one robot (a formation's leader) from the keyboard or a ROS 2
    /// Twist topic.
    Teleop(teleop::TeleopOptions),
    /// The alive nodes of a system, by role and id (from liveliness).
    Nodes(inspect::NodesOptions),
    /// Prints every message on a key, decoded (one line each; `--json`).
    Echo(inspect::EchoOptions),
    /// The rate and gaps of the messages on a key.
    Hz(inspect::HzOptions),
    /// A lab LAN's certificates, access control and configurations.
    #[command(subcommand)]
    Lab(lab_folder::LabCommand),
    /// Runs a Zenoh router for a lab LAN: every node is a client of it.
    Router {
        /// Endpoint to listen on (repeatable); overrides the file's. Without
        /// either: tcp/127.0.0.1:7447, this machine only.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Another router to join (repeatable), e.g. a drone's router
        /// joining the laptop's: the nodes of either reach the other's.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Zenoh configuration file (JSON5), e.g. config/router.json5.
        #[arg(long = "config")]
        zenoh_config: Option<PathBuf>,
    },
}

/// `rendezvous target ...`.
#[derive(Debug, Subcommand)]
enum TargetCommand {
    /// Detects the markers of a reference photo (or a camera frame) and
    /// writes the target file the controller takes (`--target`).
    #[cfg(feature = "opencv")]
    Capture(vision::CaptureOptions),
    /// Stand-in when built without OpenCV: explains how to get it.
    #[cfg(not(feature = "opencv"))]
    Capture,
}

/// `rendezvous plot`.
fn plot_command(
    recording: &std::path::Path,
    out: &std::path::Path,
    scenario: Option<&std::path::Path>,
) -> Result<()> {
    use anyhow::Context;
    let bytes =
        std::fs::read(recording).with_context(|| format!("read {}", recording.display()))?;
    let rec = recording::read(&bytes).with_context(|| recording.display().to_string())?;
    if let Some(t) = &rec.truncated {
        eprintln!("warning: the recording is cut off ({t}); plotting what it holds");
    }
    let target = match scenario {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("read {}", p.display()))?;
            Some(system::Scenario::parse(&text)?.target_poses())
        }
        None => None,
    };
    let series = plot::Series::from_recording(&rec, target.as_deref());
    for f in plot::plot_series(&series, out)? {
        println!("{}", f.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    let result: Result<bool> = match cli.command {
        Command::Up(options) => protocol::transport::block_on(launcher::up(options)),
        Command::Start(mut options) => {
            options.positioning = true;
            protocol::transport::block_on(launcher::up(options))
        }
        Command::Record(o) => record::record(o).map(|_| true),
        Command::Replay(o) => record::replay(o).map(|_| true),
        Command::View(o) => view::view(o).map(|_| true),
        Command::Plot {
            recording,
            out,
            scenario,
        } => plot_command(&recording, &out, scenario.as_deref()).map(|_| true),
        Command::Sweep(o) => sweep::sweep(o),
        Command::Lab(c) => lab_folder::lab(c).map(|_| true),
        Command::Stop(o) => estop::estop(o, true),
        Command::Resume(o) => estop::estop(o, false),
        Command::Teleop(o) => teleop::teleop(o),
        Command::Nodes(o) => inspect::nodes(o).map(|_| true),
        Command::Echo(o) => inspect::echo(o).map(|_| true),
        Command::Hz(o) => inspect::hz(o).map(|_| true),
        #[cfg(feature = "opencv")]
        Command::Target(TargetCommand::Capture(o)) => vision::target_capture(&o).map(|_| true),
        #[cfg(not(feature = "opencv"))]
        Command::Target(TargetCommand::Capture) => Err(anyhow::anyhow!(
            "this rendezvous was built without OpenCV; rebuild with `cargo build --release --bins --all-features`"
        )),
        #[cfg(feature = "opencv")]
        Command::Render(o) => vision::render_preview(&o).map(|_| true),
        Command::Local(o) => local::local(&o),
        Command::Router {
            listen,
            connect,
            zenoh_config,
        } => protocol::transport::block_on(async {
            // A flag overrides the file; a default never does.
            let listen = if listen.is_empty() && zenoh_config.is_none() {
                vec![ROUTER_LISTEN.to_string()]
            } else {
                listen
            };
            let args = ConnectArgs {
                zenoh_config,
                mode: Some(Mode::Router),
                listen,
                connect,
                ..ConnectArgs::default()
            };
            let session = args.open().await?;
            let listening = args.zenoh_config()?.get_json("listen/endpoints").unwrap_or_default();
            eprintln!("router up, listening on {listening}; Ctrl-C to stop");
            shutdown_signal().await?;
            let _ = session.close().await;
            Ok(true)
        }),
    };
    protocol::transport::run_exit_code(result)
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

    /// The recorder's and the live view's command lines, as `up` builds
    /// them (`system::nodes`), parse with this binary's own command line
    /// into what was meant: plain, and with a lab's files.
    #[test]
    fn the_command_lines_system_builds_for_this_binary_parse() {
        use super::{Cli, Command};
        use clap::Parser;
        use std::path::{Path, PathBuf};
        use system::nodes::{recorder_command, view_command, Connection};
        for lab in [None, Some(PathBuf::from("/labs/lab one"))] {
            let c = Connection {
                peer_links: false,
                endpoint: "tls/127.0.0.1:7447".into(),
                namespace: "rendezvous/t1".into(),
                exit_with_parent: true,
                lab: lab.clone(),
            };
            let parse = |args: &[String]| {
                Cli::try_parse_from(
                    std::iter::once("rendezvous".to_string()).chain(args.iter().cloned()),
                )
                .unwrap_or_else(|e| panic!("{args:?}: {e}"))
                .command
            };
            let rec = recorder_command(Path::new("/runs/r 1/run.mcap"), 0.05, &c);
            let Command::Record(r) = parse(&rec.args) else {
                panic!("not a record command: {:?}", rec.args);
            };
            assert_eq!(r.out, Path::new("/runs/r 1/run.mcap"));
            assert_eq!(r.view.robot_radius_m, 0.05);
            assert_eq!(r.connect.connect, vec!["tls/127.0.0.1:7447".to_string()]);
            assert_eq!(r.connect.namespace, "rendezvous/t1");
            assert!(r.exit_with_parent);
            let want = lab.as_ref().map(|l| l.join("clients/recorder.json5"));
            assert_eq!(r.connect.zenoh_config, want);
            let view = view_command(8766, 0.07, &c);
            let Command::View(v) = parse(&view.args) else {
                panic!("not a view command: {:?}", view.args);
            };
            assert_eq!((v.port, v.view.robot_radius_m), (8766, 0.07));
            assert!(v.exit_with_parent);
            let want = lab.as_ref().map(|l| l.join("clients/operator.json5"));
            assert_eq!(v.connect.zenoh_config, want);
        }
    }
}
