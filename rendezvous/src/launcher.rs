//! `rendezvous up`: one scenario over processes. Writes the run directory
//! (scenario, target image, controller settings, node command lines, logs),
//! starts an embedded router on a private unix socket (or uses `--connect`),
//! spawns every node with `--exit-with-parent` (each child's standard input
//! is a pipe from here: if this process dies, even by SIGKILL, the pipes
//! close and the nodes stop their robots and exit), shows progress on one
//! line, and tears everything down at the end.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use protocol::transport::{decode_sample, ConnectArgs, Mode};
use protocol::{ControllerStatus, Keys, NodeStatus, WorldState};
use serde_json::{json, Value};
use sim_world::runner::{camera_file, controller_file, target_image};
use sim_world::scenario::CameraMode;
use sim_world::Scenario;
use tokio::process::{Child, Command};
use tokio::time::{interval, sleep, Instant};
use zenoh::sample::SampleKind;

use crate::Clock;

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
}

struct Node {
    name: String,
    role: &'static str,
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

fn shell_line(program: &Path, args: &[String]) -> String {
    let mut out = program.display().to_string();
    for a in args {
        out.push(' ');
        if a.contains(' ') {
            out.push_str(&format!("'{a}'"));
        } else {
            out.push_str(a);
        }
    }
    out
}

/// Runs a scenario over processes. Ok(true) when it converged with no node failure.
pub async fn up(opt: UpOptions) -> Result<bool> {
    up_run(opt).await.map(|(ok, _)| ok)
}

/// [`up`], also returning the run directory.
pub async fn up_run(opt: UpOptions) -> Result<(bool, PathBuf)> {
    let text = std::fs::read_to_string(&opt.scenario)
        .with_context(|| format!("cannot read {}", opt.scenario.display()))?;
    let scn =
        Scenario::parse(&text).with_context(|| format!("scenario {}", opt.scenario.display()))?;
    anyhow::ensure!(opt.speed > 0.0, "--speed must be positive");
    let roles: Vec<String> = opt.only.clone().unwrap_or_else(|| {
        vec![
            "world".into(),
            "camera".into(),
            "controller".into(),
            "agents".into(),
        ]
    });
    for r in &roles {
        if !["world", "camera", "controller", "agents"].contains(&r.as_str()) {
            bail!("--only: unknown role `{r}` (world, camera, controller, agents)");
        }
    }
    let has = |r: &str| roles.iter().any(|x| x == r);

    // The run directory.
    let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%S%.3fZ");
    let run_dir = opt.runs_dir.join(format!("{stamp}-{}", scn.name));
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let scenario_copy = run_dir.join("scenario.toml");
    std::fs::write(&scenario_copy, &text)?;
    let rendered = scn.camera.mode == CameraMode::Rendered;
    let camera_config_path = run_dir.join("camera.toml");
    let target = if rendered {
        std::fs::write(&camera_config_path, camera_file(&scn))?;
        rendered_target(&scn, &run_dir)?
    } else {
        target_image(&scn).context("target image")?
    };
    let target_path = run_dir.join("target.json");
    std::fs::write(&target_path, serde_json::to_string_pretty(&target)?)?;
    let settings_path = run_dir.join("controller.toml");
    std::fs::write(&settings_path, toml::to_string(&controller_file(&scn))?)?;

    // The router.
    let namespace = opt.namespace.clone().unwrap_or_else(|| {
        format!(
            "rendezvous/run-{}-{}",
            std::process::id(),
            stamp.to_string().replace(['.', ':'], "")
        )
    });
    let keys = Keys::new(&namespace)?;
    let socket = std::env::temp_dir().join(format!(
        "rendezvous-{}-{}.sock",
        std::process::id(),
        run_dir.file_name().map(|f| f.len()).unwrap_or(0)
    ));
    let _ = std::fs::remove_file(&socket);
    let (endpoint, router) = match &opt.connect {
        Some(ep) => (ep.clone(), None),
        None => {
            let ep = format!("unixsock-stream/{}", socket.display());
            let args = ConnectArgs {
                mode: Some(Mode::Router),
                listen: vec![ep.clone()],
                ..ConnectArgs::default()
            };
            (ep, Some(args.open().await.context("embedded router")?))
        }
    };
    let observer_args = ConnectArgs {
        mode: Some(Mode::Client),
        connect: vec![endpoint.clone()],
        namespace: namespace.clone(),
        ..ConnectArgs::default()
    };
    let observer = match &router {
        Some(r) => r.clone(),
        None => observer_args
            .open()
            .await
            .context("connect to the router")?,
    };

    // The nodes.
    let bins = bin_dir(&opt.bin_dir)?;
    let clock = opt.clock.as_arg().to_string();
    let common = vec![
        "--mode".to_string(),
        "client".into(),
        "--connect".into(),
        endpoint.clone(),
        "--namespace".into(),
        namespace.clone(),
        "--exit-with-parent".into(),
    ];
    let mut plan: Vec<(String, &'static str, &'static str, Vec<String>)> = Vec::new();
    let world_summary = run_dir.join("world.json");
    if has("world") {
        let mut a = vec![
            "run".into(),
            scenario_copy.display().to_string(),
            "--clock".into(),
            clock.clone(),
            "--speed".into(),
            opt.speed.to_string(),
            "--summary-out".into(),
            world_summary.display().to_string(),
        ];
        a.extend(common.clone());
        plan.push(("world".into(), "world", "sim-world", a));
    }
    if has("camera") && rendered {
        let r = &scn.camera.render;
        let mut a = vec![
            "rendered".into(),
            "--config".into(),
            camera_config_path.display().to_string(),
            "--marker-height-m".into(),
            scn.marker.height_m.to_string(),
            "--robot-radius-m".into(),
            scn.world.robot_radius_m.to_string(),
            "--blur-px".into(),
            r.blur_px.to_string(),
            "--noise".into(),
            r.noise.to_string(),
            "--lighting".into(),
            r.lighting.to_string(),
            "--seed".into(),
            scn.seed.to_string(),
        ];
        if opt.clock == Clock::Lockstep {
            a.push("--lockstep".into());
        }
        a.extend(common.clone());
        plan.push(("camera".into(), "camera", "camera-node", a));
    } else if has("camera") {
        let mut a = vec![
            "virtual".into(),
            "--noise-px".into(),
            scn.camera.noise_px.to_string(),
            "--dropout".into(),
            scn.camera.dropout.to_string(),
            "--seed".into(),
            scn.seed.to_string(),
            "--marker-height-m".into(),
            scn.marker.height_m.to_string(),
            "--front-offset-m".into(),
            scn.marker.front_offset_m.to_string(),
        ];
        if opt.clock == Clock::Lockstep {
            a.push("--lockstep".into());
        }
        a.extend(common.clone());
        plan.push(("camera".into(), "camera", "camera-node", a));
    }
    if has("controller") {
        let mut a = vec![
            "run".into(),
            "--target".into(),
            target_path.display().to_string(),
            "--settings".into(),
            settings_path.display().to_string(),
            "--clock".into(),
            clock.clone(),
            "--command-valid-ms".into(),
            scn.agent.command_valid_ms.to_string(),
        ];
        a.extend(common.clone());
        plan.push(("controller".into(), "controller", "controller-node", a));
    }
    if has("agents") {
        for id in &scn.robots.ids {
            let mut a = vec![
                "--id".into(),
                id.to_string(),
                "--driver".into(),
                "sim".into(),
                "--clock".into(),
                clock.clone(),
                "--watchdog-ms".into(),
                scn.agent.watchdog_ms.to_string(),
            ];
            if let Some(v) = scn.agent.max_linear_mps {
                a.extend(["--max-linear-mps".into(), v.to_string()]);
            }
            if let Some(v) = scn.agent.max_angular_radps {
                a.extend(["--max-angular-radps".into(), v.to_string()]);
            }
            a.extend(common.clone());
            plan.push((format!("agent-{id}"), "agent", "robot-agent", a));
        }
    }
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
        a.extend(common.clone());
        lines.push_str(&shell_line(&exe, &a));
        lines.push('\n');
        let log = std::fs::File::create(logs.join("recorder.log"))?;
        let watch = observer
            .liveliness()
            .declare_subscriber(keys.alive(protocol::Role::Operator, "recorder"))
            .history(true)
            .await
            .map_err(|e| anyhow!("{e}"))?;
        recorder = Some(
            Command::new(&exe)
                .args(&a)
                .stdin(Stdio::piped())
                .stdout(log.try_clone()?)
                .stderr(log)
                .kill_on_drop(true)
                .spawn()
                .context("cannot start the recorder")?,
        );
        // The nodes start once the recorder listens, so it sees everything.
        match tokio::time::timeout(Duration::from_secs(30), watch.recv_async()).await {
            Ok(Ok(_)) => {}
            _ => bail!("the recorder did not come up (see logs/recorder.log)"),
        }
    }
    for (name, role, program, args) in &plan {
        let path = bins.join(program);
        if !path.exists() {
            teardown(&mut nodes).await;
            bail!(
                "{} not found (build with `cargo build --release --bins`, or pass --bin-dir)",
                path.display()
            );
        }
        lines.push_str(&shell_line(&path, args));
        lines.push('\n');
        let log = std::fs::File::create(logs.join(format!("{name}.log")))?;
        let child = Command::new(&path)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(log.try_clone()?)
            .stderr(log)
            .kill_on_drop(true)
            .spawn()
            .with_context(|| format!("cannot start {}", path.display()))?;
        nodes.push(Node {
            name: name.clone(),
            role,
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
        .declare_subscriber(keys.all_alive(protocol::Role::Agent))
        .history(true)
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let mut reports: BTreeMap<String, NodeStatus> = BTreeMap::new();
    let mut alive: std::collections::BTreeSet<String> = Default::default();
    let (mut sim_t, mut step, mut err) = (0.0, 0u8, f64::NAN);
    let tty = std::io::stderr().is_terminal();
    let mut ticker = interval(if tty {
        Duration::from_millis(250)
    } else {
        Duration::from_secs(10)
    });
    let limit = opt.timeout_s.unwrap_or(match opt.clock {
        Clock::Realtime => scn.duration_s / opt.speed + 120.0,
        Clock::Lockstep => 600.0 + scn.duration_s,
    });
    let deadline = Instant::now() + Duration::from_secs_f64(limit);
    let mut failures: Vec<String> = Vec::new();
    let mut interrupted = false;
    let sigint = protocol::transport::shutdown_signal();
    tokio::pin!(sigint);
    let n_agents = scn.robots.ids.len();
    loop {
        // A node that exited ends the run: the world when it is done, any other as a failure.
        let mut ended = None;
        for (i, n) in nodes.iter_mut().enumerate() {
            if let Ok(Some(status)) = n.child.try_wait() {
                ended = Some((i, status));
                break;
            }
        }
        if let Some((i, status)) = ended {
            let n = nodes.remove(i);
            if n.role == "world" && (status.success() || status.code() == Some(2)) {
                break;
            }
            failures.push(format!(
                "{} exited with {status} (see logs/{}.log)",
                n.name, n.name
            ));
            break;
        }
        tokio::select! {
            _ = &mut sigint => { interrupted = true; break; }
            _ = tokio::time::sleep_until(deadline) => { failures.push(format!("timed out after {limit:.0} s")); break; }
            s = status_sub.recv_async() => if let Ok(s) = s {
                if let Ok(st) = decode_sample::<ControllerStatus>(&s) {
                    step = st.step;
                    err = st.formation_error_percent.unwrap_or(f64::NAN);
                }
            },
            s = world_sub.recv_async() => if let Ok(s) = s {
                if let Ok(w) = decode_sample::<WorldState>(&s) { sim_t = w.time_s; }
            },
            s = node_sub.recv_async() => if let Ok(s) = s {
                if let Ok(r) = decode_sample::<NodeStatus>(&s) { reports.insert(format!("{}-{}", r.role, r.id), r); }
            },
            s = alive_sub.recv_async() => if let Ok(s) = s {
                let id = Keys::last_chunk(s.key_expr().as_str()).to_string();
                if s.kind() == SampleKind::Put { alive.insert(id); } else { alive.remove(&id); }
            },
            _ = ticker.tick() => {
                let line = format!("[{}] t = {sim_t:7.1} s  step {step}  formation error {err:7.3}%  robots alive {}/{n_agents}", scn.name, alive.len());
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

    let world: Option<Value> = std::fs::read_to_string(&world_summary)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    if has("world") && world.is_none() && failures.is_empty() && !interrupted {
        failures.push("the world wrote no summary".into());
    }
    let mut summary = world
        .as_ref()
        .and_then(|w| w.get("summary").cloned())
        .unwrap_or_else(|| json!({}));
    let node_counts: BTreeMap<String, Value> = reports
        .iter()
        .map(|(k, r)| {
            let extra: BTreeMap<String, u64> = r.extra.iter().cloned().collect();
            (k.clone(), json!({ "received": r.counters.received, "invalid": r.counters.invalid, "dropped": r.counters.dropped, "sent": r.counters.sent, "extra": extra, "problem": r.problem, "final": r.final_report }))
        })
        .collect();
    if let Value::Object(m) = &mut summary {
        let agent_extra = |key: &str| {
            reports
                .values()
                .filter(|r| r.role == "agent")
                .flat_map(|r| r.extra.iter())
                .filter(|(k, _)| k == key)
                .map(|(_, v)| v)
                .sum::<u64>()
        };
        m.insert(
            "watchdog_stops".into(),
            json!(agent_extra("watchdog_stops")),
        );
        m.insert(
            "agent_rejections".into(),
            json!(
                agent_extra("stale")
                    + agent_extra("out_of_order")
                    + agent_extra("invalid")
                    + agent_extra("wrong_robot")
            ),
        );
        m.insert("clock".into(), json!(opt.clock.as_arg()));
        m.insert("namespace".into(), json!(namespace));
        for key in ["frames", "lockstep_timeouts", "loop_wall_time_s"] {
            let value = world
                .as_ref()
                .and_then(|w| w.get(key).cloned())
                .unwrap_or(Value::Null);
            m.insert(key.into(), value);
        }
        m.insert("nodes".into(), json!(node_counts));
        m.insert("failures".into(), json!(failures));
        m.insert("interrupted".into(), json!(interrupted));
    }
    if !opt.no_record && recording.exists() {
        let figures = run_dir.join("figures");
        let drawn = std::fs::read(&recording)
            .map_err(anyhow::Error::from)
            .and_then(|b| crate::recording::read(&b))
            .and_then(|rec| {
                let target = scn.target_poses();
                let series = crate::plot::Series::from_recording(&rec, Some(&target));
                crate::plot::plot_series(&series, &figures)
            });
        if let Value::Object(m) = &mut summary {
            match drawn {
                Ok(files) => {
                    m.insert("figures".into(), json!(files.len()));
                }
                Err(e) => {
                    m.insert("figure_error".into(), json!(format!("{e:#}")));
                }
            }
        }
    }
    std::fs::write(
        run_dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    let converged = summary
        .get("converged")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    Ok((
        failures.is_empty() && !interrupted && (converged || !has("world")),
        run_dir,
    ))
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
