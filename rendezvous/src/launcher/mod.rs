//! `rendezvous up`: one scenario over processes. Writes the run directory
//! (scenario, target image, controller settings, node command lines, logs),
//! starts an embedded router on a private unix socket (or uses `--connect`),
//! spawns every node with `--exit-with-parent` (each child's standard input
//! is a pipe from here: if this process dies, even by SIGKILL, the pipes
//! close and the nodes stop their robots and exit), shows progress on one
//! line, and tears everything down at the end. It is an operator's
//! console (its liveliness token, which `--require-operator` agents
//! need), and Enter on its standard input latches the emergency stop of
//! every robot (`r` and Enter releases it). Each node's settings and
//! command line come from `system::nodes`; the summary is assembled from
//! the nodes' typed final reports (`system::summary`).

//!
//! In parts: [`run_dir`] prepares the run directory, [`transport`] opens
//! the router and gives each node its connection flags, [`sidecar`] starts
//! and stops the recorder, the live view and the nodes, [`progress`]
//! supervises the run, and [`summary`] writes what it leaves behind.

mod progress;
mod run_dir;
mod sidecar;
mod summary;
mod transport;

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use protocol::Keys;
use system::nodes::{recorder_command, view_command, Connection, Launch, NodeCommand};
use zenoh::Session;

use crate::Clock;
use progress::{supervise, Outcome, Progress, Supervision, Watch};
use run_dir::RunDir;
use sidecar::{start_nodes, teardown, Sidecar};
pub use summary::RunSummary;
use transport::{check_lab, namespace, Transport};

/// What `up` was asked to do.
#[derive(Debug, Clone, clap::Args)]
pub struct UpOptions {
    /// Scenario file (TOML), e.g. scenarios/fig5.toml.
    pub scenario: PathBuf,
    /// `rendezvous start`: drive the robots to `[robots] start` instead of
    /// the trial.
    #[arg(skip)]
    pub positioning: bool,
    /// Lockstep (reproducible, as fast as the machine allows) or real time.
    #[arg(long, value_enum, default_value = "lockstep")]
    pub clock: Clock,
    /// Real time only: simulated seconds per wall second.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Use this router instead of starting one (e.g. tcp/192.168.1.10:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// Start only these roles (comma-separated: world,camera,controller,agents).
    #[arg(long, value_delimiter = ',')]
    pub only: Option<Vec<String>>,
    /// Key namespace (default: a fresh one per run).
    #[arg(long)]
    pub namespace: Option<String>,
    /// Where run directories go.
    #[arg(long, default_value = "runs")]
    pub runs_dir: PathBuf,
    /// Where the node binaries are (default: next to this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Give up after this many wall seconds (default: scaled from the scenario).
    #[arg(long)]
    pub timeout_s: Option<f64>,
    /// Record every message into `run.mcap` and draw the figures (the
    /// default).
    #[arg(long, overrides_with = "no_record")]
    pub record: bool,
    /// Do not record (no `run.mcap`, no `figures/`).
    #[arg(long)]
    pub no_record: bool,
    /// Serve the run live to the Foxglove app (`rendezvous view`, its own
    /// process) on 127.0.0.1 at `--view-port`.
    #[arg(long)]
    pub view: bool,
    /// The live view's WebSocket port.
    #[arg(long, default_value_t = 8765, requires = "view")]
    pub view_port: u16,
    /// Run through a TLS router with mutual TLS and access control: a fresh
    /// lab (`rendezvous lab init`) in the run directory, every node with
    /// its own certificate.
    #[arg(long, conflicts_with_all = ["lab", "connect"])]
    pub secure: bool,
    /// The nodes link to one another directly (Zenoh peers on loopback),
    /// the router kept for discovery: a message crosses one socket instead
    /// of two (fig6 in lockstep about 1.25 times the cycles a second).
    /// This machine's nodes only; not with `--secure` or `--lab`, whose
    /// access control is the router's, and the router's loss no longer cuts
    /// the nodes off from one another.
    #[arg(long, conflicts_with_all = ["lab", "secure"])]
    pub peer_links: bool,
    /// Run nodes of this lab (`rendezvous lab init`) with their
    /// certificates, through its router (`--connect`, default: the lab's).
    #[arg(long, value_name = "DIR")]
    pub lab: Option<PathBuf>,
    /// Ignore standard input (without it, Enter latches the emergency stop
    /// of every robot and `r` Enter releases it).
    #[arg(long)]
    pub no_keys: bool,
}

/// Where the node binaries are: `--bin-dir`, or next to this one.
fn bin_dir(opt: &Option<PathBuf>) -> Result<PathBuf> {
    match opt {
        Some(d) => Ok(d.clone()),
        None => {
            let exe = std::env::current_exe().context("cannot find this executable")?;
            Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
        }
    }
}

/// Appends one command to `commands.txt`'s text, its program in `dir`.
fn add_line(lines: &mut String, cmd: &NodeCommand, dir: &Path) {
    lines.push_str(&cmd.shell_line(dir));
    lines.push('\n');
}

/// The wall-time limit: `--timeout-s`, or scaled from the scenario; a
/// subset run serves its peers until they leave or Ctrl-C (30 days).
fn time_limit_s(opt: &UpOptions, run: &RunDir) -> f64 {
    opt.timeout_s.unwrap_or(match (opt.clock, run.with_world) {
        (Clock::Realtime, true) => run.scn.duration_s / opt.speed + 120.0,
        (Clock::Lockstep, true) => 600.0 + run.scn.duration_s,
        (_, false) => 30.0 * 86_400.0,
    })
}

/// The recording's file name in the run directory.
const RECORDING: &str = "run.mcap";

/// The run's recorder: on the embedded router's own session (a message
/// reaches it without crossing a socket or waking another process), or,
/// with a router elsewhere, `rendezvous record` as a client.
enum Recorder {
    /// In this process, its counts written to `logs/recorder.log` at the end.
    InRouter(crate::record::LiveRecording, PathBuf),
    /// Its own process.
    Process(Sidecar),
}

/// The recorder (unless `--no-record`) and the live view (`--view`).
struct Sidecars {
    recorder: Option<Recorder>,
    viewer: Option<Sidecar>,
}

impl Sidecars {
    /// Starts them before the nodes: the recorder first, waited for, so
    /// that it sees everything; their command lines go to `lines`.
    async fn start(
        opt: &UpOptions,
        run: &RunDir,
        (connection, in_router): (&Connection, bool),
        (session, keys): (&Session, &Keys),
        lines: &mut String,
    ) -> Result<Self> {
        let exe = std::env::current_exe().context("the rendezvous binary")?;
        let exe_dir = exe.parent().unwrap_or(Path::new("."));
        let radius = run.settings.world.world.robot_radius_m;
        let mut me = Self {
            recorder: None,
            viewer: None,
        };
        if !opt.no_record && in_router {
            let view = crate::record::ViewArgs {
                no_foxglove: false,
                image_hz: crate::record::DEFAULT_IMAGE_HZ,
                robot_radius_m: radius,
            }
            .options()
            .map(viewing::visual::Visualizer::new)?;
            let file = run.dir.join(RECORDING);
            let drawing = match opt.clock {
                Clock::Lockstep => crate::record::Drawing::AtTheEnd,
                Clock::Realtime => crate::record::Drawing::Live,
            };
            let recording =
                crate::record::LiveRecording::start(session, keys, &file, Some((view, drawing)))
                    .await?;
            lines.push_str(&format!("# recorded by the router: {}\n", file.display()));
            me.recorder = Some(Recorder::InRouter(recording, run.logs.join("recorder.log")));
        } else if !opt.no_record {
            let cmd = recorder_command(&run.dir.join(RECORDING), radius, connection);
            add_line(lines, &cmd, exe_dir);
            me.recorder = Some(Recorder::Process(
                Sidecar::start_recorder(&exe, &cmd, &run.logs, session, keys).await?,
            ));
        }
        if opt.view {
            let cmd = view_command(opt.view_port, radius, connection);
            add_line(lines, &cmd, exe_dir);
            me.viewer = Some(Sidecar::start(
                &exe,
                &cmd,
                &run.logs,
                Duration::from_secs(5),
            )?);
            eprintln!(
                "live view on ws://127.0.0.1:{} (Foxglove: Open connection -> Foxglove WebSocket; layout docs/foxglove-layout.json)",
                opt.view_port
            );
        }
        Ok(me)
    }

    /// Stops the view, then the recorder (last, once every node's final
    /// messages are out), adding the recorder's failure to `outcome`.
    async fn stop(self, outcome: &mut Outcome) {
        if let Some(v) = self.viewer {
            let _ = v.stop().await;
        }
        let failure = match self.recorder {
            None => None,
            Some(Recorder::Process(r)) => r.stop().await.err(),
            Some(Recorder::InRouter(r, log)) => match r.finish().await {
                Ok(text) => std::fs::write(&log, text)
                    .err()
                    .map(|e| format!("cannot write {}: {e}", log.display())),
                Err(e) => Some(format!("the recorder: {e:#}")),
            },
        };
        outcome.failures.extend(failure);
    }
}

/// Runs a scenario over processes. Ok(true) when it converged with no node
/// failure (a run without a world: when it ended cleanly).
pub async fn up(opt: UpOptions) -> Result<bool> {
    up_run(opt).await.map(|(ok, _)| ok)
}

/// [`up`], also returning the run directory.
pub async fn up_run(mut opt: UpOptions) -> Result<(bool, PathBuf)> {
    anyhow::ensure!(opt.speed > 0.0, "--speed must be positive");
    let run = RunDir::prepare(&opt)?;
    let hardware = match (&run.settings.serial_fake, run.settings.ros2_fake) {
        (Some(_), _) => Some("serial"),
        (None, true) => Some("ROS 2"),
        (None, false) => None,
    };
    if let Some(kind) = hardware.filter(|_| opt.clock == Clock::Lockstep) {
        // The serial and ROS 2 drivers' watchdogs, replies and stop guard
        // are the wall clock's (the agent refuses lockstep).
        eprintln!(
            "{}: {kind} robots run in real time (--clock realtime)",
            run.scn.name
        );
        opt.clock = Clock::Realtime;
    }
    let lab = opt
        .lab
        .as_deref()
        .map(crate::lab_folder::load)
        .transpose()?;
    let namespace = namespace(&opt, lab.as_ref(), &run)?;
    let keys = Keys::new(&namespace)?;
    check_lab(&opt, lab.as_ref(), &run)?;
    anyhow::ensure!(
        !(run.settings.ros2_fake && (opt.secure || opt.lab.is_some())),
        "{}: [agent] driver = \"ros2-fake\" runs on a plain router only (its bridge has no \
         TLS here); run it without --secure / --lab",
        run.scn.name
    );
    let router = Transport::choose(&opt, lab.as_ref(), &run)
        .open(&namespace, &run.scn.robots.ids, run.scn.agent.base_station)
        .await?;
    let mut connection = router.connection();
    connection.peer_links = opt.peer_links;
    let session = router.session().await?;
    let launch = Launch {
        clock: opt.clock,
        speed: opt.speed,
        connection: connection.clone(),
    };
    let plan = run.settings.commands(&run.files, &launch, &run.roles);
    let bins = bin_dir(&opt.bin_dir)?;
    let mut lines = String::new();
    let sidecars = Sidecars::start(
        &opt,
        &run,
        (&connection, router.embedded()),
        (&session, &keys),
        &mut lines,
    )
    .await?;
    let mut nodes = start_nodes(&plan, (&bins, &run.logs), (&session, &keys), &mut lines).await?;
    std::fs::write(run.dir.join("commands.txt"), lines)?;
    eprintln!("run directory {}", run.dir.display());

    let watch = Watch::open(&session, &keys).await?;
    let mut progress = Progress::new(&run.scn.name, run.scn.robots.ids.len());
    if !run.settings.units.is_empty() {
        let ids: Vec<String> = run
            .settings
            .units
            .iter()
            .map(|(id, _)| id.clone())
            .collect();
        progress.cameras = Some(system::cameras::CamerasWatch::new(
            &run.scn.robots.ids,
            &ids,
        ));
    }
    let how = Supervision {
        session: &session,
        keys: &keys,
        limit_s: time_limit_s(&opt, &run),
        with_world: run.with_world,
        keys_on_stdin: !opt.no_keys,
    };
    let mut outcome = supervise(&mut nodes, &watch, &mut progress, how).await;
    teardown(&mut nodes).await;
    watch.final_reports(&mut progress).await;
    sidecars.stop(&mut outcome).await;
    drop(watch);
    let _ = session.close().await;
    router.close().await;

    let clock = opt.clock.as_arg();
    let mut summary = RunSummary::new(
        &run.files.world_report,
        run.with_world,
        progress.reports,
        outcome,
        clock,
        namespace,
    );
    summary.cameras = progress.cameras.map(|c| c.summary());
    if let Some(c) = summary.cameras.as_ref() {
        if c.disconnected > 0 || c.uncovered_views > 0 {
            eprintln!(
                "the camera graph was not connected in {} of {} views, a robot uncovered in {} (robots {:?}); see `cameras` in summary.json",
                c.disconnected,
                c.views,
                c.uncovered_views,
                c.ever_uncovered.keys().collect::<Vec<_>>()
            );
        }
    }
    let recording = run.dir.join(RECORDING);
    if !opt.no_record && recording.exists() {
        summary.draw_figures(&recording, &run.scn, &run.dir);
    }
    summary.write(&run.dir)?;
    Ok((summary.ok(run.with_world), run.dir))
}
