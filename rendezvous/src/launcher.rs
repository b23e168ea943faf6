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

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use protocol::transport::{decode_sample, ConnectArgs, Mode};
use protocol::{ControllerStatus, Keys, NodeStatus, Role, WorldState};
use serde::Serialize;
use sim_world::WorldReport;
use system::nodes::{Connection, Launch, NodeCommand, NodeFiles, NodeRole, NodeSettings};
use system::scenario::CameraMode;
use system::target::target_image;
use system::{Scenario, Summary};
use tokio::process::{Child, Command};
use tokio::time::{interval, sleep, Instant};
use zenoh::sample::SampleKind;

use crate::Clock;

/// What `up` leaves in `summary.json`: the run's summary (when a world
/// ran), how it was run, every node's final report and what went wrong.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// Ground truth and the nodes' counts (absent without a world).
    #[serde(flatten)]
    pub summary: Option<Summary>,
    /// `lockstep` or `realtime`.
    pub clock: &'static str,
    /// The key namespace.
    pub namespace: String,
    /// The world's loop wall time (start-up excluded), seconds.
    pub loop_wall_time_s: Option<f64>,
    /// Every node's last report, by `<role>-<id>`.
    pub nodes: BTreeMap<String, NodeStatus>,
    /// What went wrong (empty for a clean run).
    pub failures: Vec<String>,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
    /// Figure files drawn from the recording.
    pub figures: Option<usize>,
    /// Why the figures could not be drawn.
    pub figure_error: Option<String>,
}
/// A rendered scenario's target image, rendered and detected.
#[cfg(feature = "opencv")]
fn rendered_target(scn: &Scenario, run_dir: &Path) -> Result<protocol::ImageObservations> {
    crate::vision::rendered_target(scn, run_dir).context("rendered target image")
}

/// Without OpenCV there is no rendered camera.
#[cfg(not(feature = "opencv"))]
fn rendered_target(_: &Scenario, _: &Path) -> Result<protocol::ImageObservations> {
    bail!(
        "camera.mode = \"rendered\" needs the OpenCV build: \
         `cargo build --release --bins --all-features` (see the README)"
    )
}

/// What `up` was asked to do.
#[derive(Debug, Clone, clap::Args)]
pub struct UpOptions {
    /// Scenario file (TOML), e.g. scenarios/fig5.toml.
    pub scenario: PathBuf,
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
    /// Run nodes of this lab (`rendezvous lab init`) with their
    /// certificates, through its router (`--connect`, default: the lab's).
    #[arg(long, value_name = "DIR")]
    pub lab: Option<PathBuf>,
    /// Ignore standard input (without it, Enter latches the emergency stop
    /// of every robot and `r` Enter releases it).
    #[arg(long)]
    pub no_keys: bool,
}

/// Lines typed on standard input, read on a thread of their own (the
/// channel closes at its end).
fn stdin_lines() -> tokio::sync::mpsc::UnboundedReceiver<String> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// A typed line's emergency stop: `r` or `resume` releases, anything else
/// (Enter alone) latches.
fn key_engages(line: &str) -> bool {
    !matches!(line.trim(), "r" | "R" | "resume")
}

struct Node {
    name: String,
    role: Role,
    child: Child,
}

fn bin_dir(opt: &Option<PathBuf>) -> Result<PathBuf> {
    match opt {
        Some(d) => Ok(d.clone()),
        None => {
            let exe = std::env::current_exe().context("cannot find this executable")?;
            Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
        }
    }
}

/// The groups `--only` names (all of them by default).
fn roles(only: &Option<Vec<String>>) -> Result<Vec<NodeRole>> {
    match only {
        None => Ok(NodeRole::ALL.to_vec()),
        Some(names) => names
            .iter()
            .map(|r| {
                NodeRole::parse(r).with_context(|| {
                    format!("--only: unknown role `{r}` (world, camera, controller, agents)")
                })
            })
            .collect(),
    }
}

fn spawn(program: &Path, args: &[String], log: &Path) -> Result<Child> {
    let log =
        std::fs::File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
    Command::new(program)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(log.try_clone()?)
        .stderr(log)
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("cannot start {}", program.display()))
}

/// One of the launcher's own processes (the recorder, the view), as a
/// line of `commands.txt`.
fn own_line(lines: &mut String, name: &str, args: &[String], exe: &Path) {
    let cmd = NodeCommand {
        name: name.into(),
        role: Role::Operator,
        program: "rendezvous",
        args: args.to_vec(),
    };
    lines.push_str(&cmd.shell_line(exe.parent().unwrap_or(Path::new("."))));
    lines.push('\n');
}

/// Runs a scenario over processes. Ok(true) when it converged with no node
/// failure (a run without a world: when it ended cleanly).
pub async fn up(opt: UpOptions) -> Result<bool> {
    up_run(opt).await.map(|(ok, _)| ok)
}

/// How many runs this process has started: each run's number, for its
/// socket and its namespace.
static RUNS: AtomicU64 = AtomicU64::new(0);

/// Creates `runs_dir/NAME`, or `NAME-2`, `NAME-3`, ... when a run of the
/// same scenario started in the same millisecond has it.
fn new_run_dir(runs_dir: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(runs_dir)
        .with_context(|| format!("cannot create {}", runs_dir.display()))?;
    let mut dir = runs_dir.join(name);
    for k in 2..=1000u32 {
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                dir = runs_dir.join(format!("{name}-{k}"));
            }
            Err(e) => return Err(e).with_context(|| format!("cannot create {}", dir.display())),
        }
    }
    bail!("{}: 1000 runs named {name} already", runs_dir.display())
}

/// [`up`], also returning the run directory.
pub async fn up_run(opt: UpOptions) -> Result<(bool, PathBuf)> {
    let text = std::fs::read_to_string(&opt.scenario)
        .with_context(|| format!("cannot read {}", opt.scenario.display()))?;
    let scn =
        Scenario::parse(&text).with_context(|| format!("scenario {}", opt.scenario.display()))?;
    anyhow::ensure!(opt.speed > 0.0, "--speed must be positive");
    let roles = roles(&opt.only)?;
    let with_world = roles.contains(&NodeRole::World);

    // The run directory and every node's files. Runs of one process (a
    // sweep's, side by side) are told apart by their number in it.
    let run_number = RUNS.fetch_add(1, Ordering::Relaxed);
    let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%S%.3fZ");
    let run_dir = new_run_dir(&opt.runs_dir, &format!("{stamp}-{}", scn.name))?;
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    std::fs::write(run_dir.join("scenario.toml"), &text)?;
    let settings = NodeSettings::from_scenario(&scn)?;
    let target = if scn.camera.mode == CameraMode::Rendered {
        rendered_target(&scn, &run_dir)?
    } else {
        target_image(&scn).context("target image")?
    };
    let files = NodeFiles::in_dir(&run_dir);
    settings.write_files(&files, &target)?;

    // The router.
    let real_lab = match &opt.lab {
        Some(dir) => Some(crate::lab_folder::load(dir)?),
        None => None,
    };
    let namespace = match (&real_lab, &opt.namespace) {
        (Some(lab), Some(ns)) if *ns != lab.manifest.namespace => bail!(
            "--namespace {ns}: the lab's access control is for namespace `{}`",
            lab.manifest.namespace
        ),
        (Some(lab), _) => lab.manifest.namespace.clone(),
        (None, Some(ns)) => ns.clone(),
        (None, None) => format!(
            "rendezvous/run-{}-{run_number}-{}",
            std::process::id(),
            stamp.to_string().replace(['.', ':'], "")
        ),
    };
    let keys = Keys::new(&namespace)?;
    if scn.agent.base_station && (opt.secure || opt.lab.is_some()) {
        bail!(
            "[agent] base_station: the lab's access control has one certificate per robot agent, \
             none for a base station yet; run it without --secure / --lab, or set base_station = false"
        );
    }
    if let (Some(lab), true) = (&real_lab, roles.contains(&NodeRole::Agents)) {
        if let Some(id) = scn
            .robots
            .ids
            .iter()
            .find(|id| !lab.manifest.robots.contains(id))
        {
            bail!(
                "robot {id} of the scenario is not in the lab {}: `rendezvous lab add-robot {id} --lab {}`",
                lab_dir_text(&opt.lab),
                lab_dir_text(&opt.lab)
            );
        }
    }
    let socket = std::env::temp_dir().join(format!(
        "rendezvous-{}-{run_number}.sock",
        std::process::id()
    ));
    let _ = std::fs::remove_file(&socket);
    let secure_lab = run_dir.join("lab");
    let (endpoint, router) = match (&opt.connect, &real_lab) {
        (Some(ep), _) => (ep.clone(), None),
        (None, Some(lab)) => (lab.manifest.router.clone(), None),
        (None, None) if opt.secure => {
            // A free loopback port for the run's TLS router.
            let port = std::net::TcpListener::bind("127.0.0.1:0")
                .and_then(|l| l.local_addr())
                .context("a free port for the TLS router")?
                .port();
            let ep = format!("tls/127.0.0.1:{port}");
            crate::lab_folder::init(&secure_lab, &namespace, &ep, &scn.robots.ids, 2, false)
                .context("the run's lab")?;
            let args = ConnectArgs {
                zenoh_config: Some(secure_lab.join("router.json5")),
                mode: Some(Mode::Router),
                listen: vec![ep.clone()],
                ..ConnectArgs::default()
            };
            (ep, Some(args.open().await.context("embedded TLS router")?))
        }
        (None, None) => {
            let ep = format!("unixsock-stream/{}", socket.display());
            let args = ConnectArgs {
                mode: Some(Mode::Router),
                listen: vec![ep.clone()],
                ..ConnectArgs::default()
            };
            (ep, Some(args.open().await.context("embedded router")?))
        }
    };
    let lab_dir = match (&opt.lab, opt.secure) {
        (Some(d), _) => Some(d.clone()),
        (None, true) => Some(secure_lab.clone()),
        (None, false) => None,
    };
    let connection = Connection {
        endpoint: endpoint.clone(),
        namespace: namespace.clone(),
        exit_with_parent: true,
        lab: lab_dir.clone(),
    };
    let observer = match &router {
        Some(r) => r.clone(),
        None => ConnectArgs {
            zenoh_config: lab_dir
                .as_ref()
                .map(|d| crate::lab_folder::client_config(d, "operator")),
            mode: Some(Mode::Client),
            connect: vec![endpoint.clone()],
            namespace: namespace.clone(),
            ..ConnectArgs::default()
        }
        .open()
        .await
        .context("connect to the router")?,
    };
    let launch = Launch {
        clock: opt.clock.as_system(),
        speed: opt.speed,
        connection: connection.clone(),
    };
    let plan: Vec<NodeCommand> = settings.commands(&files, &launch, &roles);

    // The recorder first, so that it sees everything.
    let bins = bin_dir(&opt.bin_dir)?;
    let mut lines = String::new();
    let mut nodes: Vec<Node> = Vec::new();
    let recording = run_dir.join("run.mcap");
    let mut recorder: Option<Child> = None;
    if !opt.no_record {
        let exe = std::env::current_exe().context("the rendezvous binary")?;
        let mut a = vec![
            "record".to_string(),
            "--out".into(),
            recording.display().to_string(),
        ];
        a.extend([
            "--robot-radius-m".to_string(),
            settings.world.world.robot_radius_m.to_string(),
        ]);
        a.extend(connection.args("recorder"));
        own_line(&mut lines, "recorder", &a, &exe);
        let watch = observer
            .liveliness()
            .declare_subscriber(keys.alive(Role::Operator, "recorder"))
            .history(true)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        recorder = Some(spawn(&exe, &a, &logs.join("recorder.log")).context("the recorder")?);
        match tokio::time::timeout(Duration::from_secs(30), watch.recv_async()).await {
            Ok(Ok(_)) => {}
            _ => bail!("the recorder did not come up (see logs/recorder.log)"),
        }
    }
    // The live view: like the recorder, outside the run (its death ends
    // nothing), stopped last.
    let mut viewer: Option<Child> = None;
    if opt.view {
        let exe = std::env::current_exe().context("the rendezvous binary")?;
        let mut a = vec![
            "view".to_string(),
            "--port".into(),
            opt.view_port.to_string(),
            "--robot-radius-m".into(),
            settings.world.world.robot_radius_m.to_string(),
        ];
        a.extend(connection.args("operator"));
        own_line(&mut lines, "view", &a, &exe);
        viewer = Some(spawn(&exe, &a, &logs.join("view.log")).context("the live view")?);
        eprintln!(
            "live view on ws://127.0.0.1:{} (Foxglove: Open connection -> Foxglove WebSocket; layout docs/foxglove-layout.json)",
            opt.view_port
        );
    }
    for cmd in &plan {
        let path = bins.join(cmd.program);
        if !path.exists() {
            teardown(&mut nodes).await;
            bail!(
                "{} not found (build with `cargo build --release --bins`, or pass --bin-dir)",
                path.display()
            );
        }
        lines.push_str(&cmd.shell_line(&bins));
        lines.push('\n');
        let child = spawn(&path, &cmd.args, &logs.join(format!("{}.log", cmd.name)))?;
        nodes.push(Node {
            name: cmd.name.clone(),
            role: cmd.role,
            child,
        });
    }
    std::fs::write(run_dir.join("commands.txt"), lines)?;
    eprintln!("run directory {}", run_dir.display());

    // Progress and node reports.
    let status_sub = observer
        .declare_subscriber(keys.controller_status())
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let world_sub = observer
        .declare_subscriber(keys.world_state())
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let node_sub = observer
        .declare_subscriber(keys.all_node_status())
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let alive_sub = observer
        .liveliness()
        .declare_subscriber(format!("{}/alive/**", keys.namespace()))
        .history(true)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    // An operator's console while the run lasts.
    let _console = observer
        .liveliness()
        .declare_token(keys.console(&observer.zid().to_string()))
        .await
        .map_err(|e| anyhow!("the console's liveliness token: {e}"))?;
    let mut key_lines = (!opt.no_keys).then(stdin_lines);
    if key_lines.is_some() && std::io::stdin().is_terminal() {
        eprintln!(
            "Enter: emergency stop of every robot (latched); r Enter: resume; Ctrl-C: end the run"
        );
    }
    let mut estopped = false;
    let mut reports: BTreeMap<String, NodeStatus> = BTreeMap::new();
    let mut alive: std::collections::BTreeSet<(Role, String)> = Default::default();
    let mut world_seen = false;
    let (mut sim_t, mut step, mut err) = (0.0, 0u8, f64::NAN);
    let mut stall = String::new();
    let tty = std::io::stderr().is_terminal();
    let mut ticker = interval(if tty {
        Duration::from_millis(250)
    } else {
        Duration::from_secs(10)
    });
    let limit = opt.timeout_s.unwrap_or(match (opt.clock, with_world) {
        (Clock::Realtime, true) => scn.duration_s / opt.speed + 120.0,
        (Clock::Lockstep, true) => 600.0 + scn.duration_s,
        // A subset serves its peers until they leave or Ctrl-C (30 days).
        (_, false) => 30.0 * 86_400.0,
    });
    let deadline = Instant::now() + Duration::from_secs_f64(limit);
    let mut failures: Vec<String> = Vec::new();
    let mut interrupted = false;
    let sigint = protocol::transport::shutdown_signal();
    tokio::pin!(sigint);
    let n_agents = scn.robots.ids.len();
    loop {
        // A node that exited ends the run: the world when it is done, any other as a failure.
        let ended = nodes
            .iter_mut()
            .enumerate()
            .find_map(|(i, n)| n.child.try_wait().ok().flatten().map(|s| (i, s)));
        if let Some((i, status)) = ended {
            let n = nodes.remove(i);
            if n.role != Role::World || !(status.success() || status.code() == Some(2)) {
                failures.push(format!(
                    "{} exited with {status} (see logs/{}.log)",
                    n.name, n.name
                ));
            }
            break;
        }
        // A subset run ends when the world it served has left.
        if !with_world && world_seen && !alive.iter().any(|(r, _)| *r == Role::World) {
            eprintln!("the world left; stopping");
            break;
        }
        tokio::select! {
            _ = &mut sigint => { interrupted = true; break; }
            _ = tokio::time::sleep_until(deadline) => { failures.push(format!("timed out after {limit:.0} s")); break; }
            s = status_sub.recv_async() => if let Ok(s) = s {
                if let Ok(st) = decode_sample::<ControllerStatus>(&s) {
                    estopped = st.estopped;
                    step = st.step;
                    err = st.formation_error_percent.unwrap_or(f64::NAN);
                    stall = stall_note(&st);
                }
            },
            s = world_sub.recv_async() => if let Ok(s) = s {
                if let Ok(w) = decode_sample::<WorldState>(&s) { sim_t = w.time_s; }
            },
            s = node_sub.recv_async() => if let Ok(s) = s {
                if let Ok(r) = decode_sample::<NodeStatus>(&s) { reports.insert(format!("{}-{}", r.role, r.id), r); }
            },
            s = alive_sub.recv_async() => if let Ok(s) = s {
                if let Some((role, id)) = keys.alive_of(s.key_expr().as_str()) {
                    world_seen |= role == Role::World;
                    if s.kind() == SampleKind::Put { alive.insert((role, id.to_string())); } else { alive.remove(&(role, id.to_string())); }
                }
            },
            line = async { key_lines.as_mut().expect("guarded").recv().await }, if key_lines.is_some() => match line {
                None => key_lines = None,
                Some(line) => {
                    let engage = key_engages(&line);
                    let reason = if engage { "Enter in rendezvous up" } else { "r in rendezvous up" };
                    match crate::estop::send(&observer, &keys, engage, reason).await {
                        Ok(()) if engage => eprintln!("\nEMERGENCY STOP: every robot stopped and held (r Enter, or `rendezvous resume`, releases it)"),
                        Ok(()) => eprintln!("\nemergency stop released"),
                        Err(e) => eprintln!("\nthe emergency stop could not be sent: {e:#}"),
                    }
                }
            },
            _ = ticker.tick() => {
                let agents = alive.iter().filter(|(r, _)| *r == Role::Agent).count();
                let held = if estopped { "  E-STOPPED" } else { "" };
                let line = format!("[{}] t = {sim_t:7.1} s  step {step}  formation error {err:7.3}%  robots alive {agents}/{n_agents}{held}{stall}", scn.name);
                if tty { eprint!("\r{line}   "); } else { eprintln!("{line}"); }
            }
            _ = sleep(Duration::from_millis(50)) => {}
        }
    }
    if tty {
        eprintln!();
    }
    teardown(&mut nodes).await;
    // Final reports published during shutdown.
    let until = Instant::now() + Duration::from_millis(300);
    while let Ok(Ok(s)) = tokio::time::timeout_at(until, node_sub.recv_async()).await {
        if let Ok(r) = decode_sample::<NodeStatus>(&s) {
            reports.insert(format!("{}-{}", r.role, r.id), r);
        }
    }
    if let Some(mut v) = viewer.take() {
        if let Some(pid) = v.id() {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
        }
        if tokio::time::timeout(Duration::from_secs(5), v.wait())
            .await
            .is_err()
        {
            let _ = v.kill().await;
        }
    }
    // The recorder last, once every node's final messages are out.
    if let Some(mut r) = recorder.take() {
        if let Some(pid) = r.id() {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
        }
        match tokio::time::timeout(Duration::from_secs(20), r.wait()).await {
            Ok(Ok(s)) if s.success() => {}
            Ok(Ok(s)) => failures.push(format!(
                "the recorder exited with {s} (see logs/recorder.log)"
            )),
            _ => {
                let _ = r.kill().await;
                failures.push("the recorder did not finish within 20 s".into());
            }
        }
    }
    drop((status_sub, world_sub, node_sub, alive_sub));
    let _ = observer.close().await;
    if let Some(r) = router {
        let _ = r.close().await;
    }
    let _ = std::fs::remove_file(&socket);

    // The summary, from the world's report and every node's final status.
    let world: Option<WorldReport> = std::fs::read_to_string(&files.world_report)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if with_world && world.is_none() && failures.is_empty() && !interrupted {
        failures.push("the world wrote no summary".into());
    }
    let summary = world.as_ref().map(|w| {
        let mut all: Vec<NodeStatus> = reports
            .values()
            .filter(|r| r.role != Role::World)
            .cloned()
            .collect();
        all.push(w.status.clone());
        Summary::new(w.ground_truth.clone(), &all)
    });
    if let Some(w) = &world {
        reports.insert("world-0".into(), w.status.clone());
    }
    let mut run = RunSummary {
        summary,
        clock: opt.clock.as_system().as_arg(),
        namespace,
        loop_wall_time_s: world.as_ref().map(|w| w.loop_wall_time_s),
        nodes: reports,
        failures,
        interrupted,
        figures: None,
        figure_error: None,
    };
    if !opt.no_record && recording.exists() {
        let drawn = std::fs::read(&recording)
            .map_err(anyhow::Error::from)
            .and_then(|b| viewing::recording::read(&b))
            .and_then(|rec| {
                let target = scn.target_poses();
                let series = viewing::plot::Series::from_recording(&rec, Some(&target));
                viewing::plot::plot_series(&series, &run_dir.join("figures"))
            });
        match drawn {
            Ok(files) => run.figures = Some(files.len()),
            Err(e) => run.figure_error = Some(format!("{e:#}")),
        }
    }
    let text = serde_json::to_string_pretty(&run)?;
    std::fs::write(run_dir.join("summary.json"), &text)?;
    println!("{text}");
    let converged = run.summary.as_ref().is_some_and(Summary::converged);
    // Without a world, Ctrl-C is how a subset run ends.
    let clean = run.failures.is_empty() && (!run.interrupted || !with_world);
    Ok((clean && (converged || !with_world), run_dir))
}

/// The progress line's stall note: how long, and who holds whom back
/// (empty while the formation error falls).
pub(crate) fn stall_note(st: &ControllerStatus) -> String {
    let Some(s) = st.stalled_s else {
        return String::new();
    };
    let held: Vec<String> = st
        .robots
        .iter()
        .filter_map(|r| r.held_by.map(|b| format!("{} by {b}", r.id)))
        .collect();
    if held.is_empty() {
        format!("  STALLED {s:.0} s")
    } else {
        format!("  STALLED {s:.0} s, held back: {}", held.join(", "))
    }
}

fn lab_dir_text(dir: &Option<PathBuf>) -> String {
    dir.as_ref()
        .map(|d| d.display().to_string())
        .unwrap_or_default()
}

/// SIGTERM every node, wait up to 5 s, then SIGKILL what is left.
async fn teardown(nodes: &mut Vec<Node>) {
    for n in nodes.iter() {
        if let Some(pid) = n.child.id() {
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
        }
    }
    let until = Instant::now() + Duration::from_secs(5);
    for n in nodes.iter_mut() {
        match tokio::time::timeout_at(until, n.child.wait()).await {
            Ok(_) => {}
            Err(_) => {
                let _ = n.child.kill().await;
            }
        }
    }
    nodes.clear();
}
