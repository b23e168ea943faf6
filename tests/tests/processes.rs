//! The distributed system as users run it: real binaries, one OS process
//! per node, Zenoh between them. Every child is killed when its guard drops,
//! every wait is bounded, every test has its own namespace and router.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use nix::sys::signal::Signal;
use protocol::transport::decode_sample;
use protocol::{CommandState, ControllerStatus, Keys, RobotPose};
use serde_json::Value;
use sim_world::metrics::rigid_error_percent;
use system::nodes::{Clock, Launch, NodeCommand, NodeFiles, NodeRole, NodeSettings};
use system::run_local;
use system::target::target_image;
use tests::{
    binaries, client_connect, connection, fig5_lockstep_run, lockstep_systems, next_world_state,
    one_system_at_a_time, read_summary, run_to_end, scenario, scenario_path, start_router,
    temp_dir, unique, Guard,
};

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// fig5, fig6 and fixed-camera (50 ms camera latency, actuator lag, walls)
/// over processes in lockstep end exactly where the in-process runner ends
/// (a travelling formation too, with its measures, and a leader driven by
/// a scripted teleop process):
/// the same seeds and the same node steps give bit-identical runs, so the
/// numbers are equal, not close. fig6 also with `--peer-links` (the nodes
/// linked to one another directly, the router kept for discovery).
#[test]
fn lockstep_over_processes_matches_run_local() {
    let _lockstep = lockstep_systems();
    for (name, extra) in [
        ("fig5", &[][..]),
        ("fig6", &[][..]),
        ("fixed-camera", &[][..]),
        ("fig6", &["--peer-links"][..]),
        // A travelling formation: the path's clock is the frames'.
        ("moving-circle", &[][..]),
        // The way to the start poses (`rendezvous start`).
        ("start-poses", &["start"][..]),
        // A leader driven by the scripted person (`rendezvous teleop
        // --script`, answering each frame), followed.
        ("leader", &[][..]),
    ] {
        let positioning = extra == ["start"];
        let extra = if positioning { &[][..] } else { extra };
        let runs = temp_dir("runs");
        let mut args = vec!["--timeout-s", "240"];
        args.extend(extra);
        let distributed = tests::summary_of(&if name == "fig5" {
            // The suite's one fig5 run (the recording tests read it too).
            fig5_lockstep_run().to_path_buf()
        } else if positioning {
            tests::Up::start_as("start", &scenario_path(name), &runs, &args)
                .finish(std::time::Duration::from_secs(300));
            tests::run_dir(&runs)
        } else {
            tests::up_to_end(&scenario_path(name), &runs, &args)
        });
        if !extra.is_empty() {
            let commands = std::fs::read_to_string(tests::run_dir(&runs).join("commands.txt"))
                .expect("commands.txt");
            // World, camera, controller and six agents (the recorder is
            // the router's own session).
            assert_eq!(commands.matches("--mode peer").count(), 9, "{commands}");
            assert!(commands.contains("# recorded by the router"), "{commands}");
            assert!(!commands.contains("--mode client"), "{commands}");
        }
        let scn = match positioning {
            true => scenario(name).for_positioning().expect("start poses"),
            false => scenario(name),
        };
        let local = run_local(&scn).expect("runs").summary;
        let truth = &local.ground_truth;
        assert_eq!(distributed["converged"], Value::Bool(true), "{name}");
        assert_eq!(
            distributed["lockstep_timeouts"].as_u64(),
            Some(0),
            "{name}: a frame went unanswered"
        );
        for (key, want) in [
            (
                "final_formation_error_percent",
                truth.final_formation_error_percent,
            ),
            (
                "final_distance_error_percent",
                truth.final_distance_error_percent,
            ),
            ("final_heading_error_deg", truth.final_heading_error_deg),
            ("sim_time_s", truth.sim_time_s),
        ] {
            assert_eq!(f(&distributed, key), want, "{name} {key}");
        }
        let poses: Vec<RobotPose> =
            serde_json::from_value(distributed["final_poses"].clone()).expect("poses");
        assert_eq!(poses.len(), scenario(name).robots.ids.len(), "{name}");
        assert_eq!(poses, truth.final_poses, "{name}");
        assert_eq!(
            distributed.get("travel").cloned().unwrap_or(Value::Null),
            serde_json::to_value(&truth.travel).expect("json"),
            "{name}"
        );
        assert_eq!(
            distributed
                .get("positioning")
                .cloned()
                .unwrap_or(Value::Null),
            serde_json::to_value(truth.positioning).expect("json"),
            "{name}"
        );
        assert_eq!(truth.positioning.is_some(), positioning, "{name}");
        // Every frame reached the controller and every command an agent.
        let frames = distributed["frames"].as_u64().expect("frames");
        assert_eq!(frames, local.frames);
        assert_eq!(distributed["cycles"].as_u64(), Some(local.cycles));
        let nodes = &distributed["nodes"];
        let controller = &nodes["controller-0"]["counters"];
        assert_eq!(controller["received"].as_u64(), Some(frames), "{nodes}");
        assert_eq!(controller["invalid"].as_u64(), Some(0));
        // The leader's agent hears a second command stream, the scripted
        // person's (`rendezvous teleop`), which ends with the run: under
        // load its last stop may reach the agent after the last frame, and
        // the agent's watchdog then counts one stop more than in-process
        // (seen in CI at fdf3c7c and cd63ad6; the poses above are the same
        // bit for bit, so not during the run).
        let stops = distributed["watchdog_stops"]
            .as_u64()
            .expect("watchdog_stops");
        let extra = if name == "leader" { 1 } else { 0 };
        assert!(
            (local.watchdog_stops..=local.watchdog_stops + extra).contains(&stops),
            "{name}: {stops} watchdog stops, {} in-process",
            local.watchdog_stops
        );
        // The same late stop is refused (its stream's numbering is not
        // the agent's last): one rejection more, the leader's only.
        let rejections = distributed["agent_rejections"]
            .as_u64()
            .expect("agent_rejections");
        assert!(
            (local.agent_rejections..=local.agent_rejections + extra).contains(&rejections),
            "{name}: {rejections} rejections, {} in-process",
            local.agent_rejections
        );
    }
}

/// A real-time run (4x speed) converges over processes.
#[test]
fn realtime_run_converges() {
    let _serial = one_system_at_a_time();
    let runs = temp_dir("runs");
    let summary = tests::run_up(
        &scenario_path("fig5"),
        &runs,
        &["--clock", "realtime", "--speed", "4", "--timeout-s", "150"],
        Duration::from_secs(200),
    );
    assert_eq!(summary["converged"], Value::Bool(true));
    assert!(
        f(&summary, "final_formation_error_percent") < 0.5,
        "{summary}"
    );
}

/// A system started node by node, as on a LAN: a router and clients, each
/// node with the command line `rendezvous up` gives it.
pub(crate) struct System {
    files: NodeFiles,
    pub(crate) endpoint: String,
    pub(crate) namespace: String,
    pub(crate) router: Guard,
    world: Guard,
    pub(crate) camera: Guard,
    camera_command: NodeCommand,
    controller_command: NodeCommand,
    pub(crate) controller: Option<Guard>,
    agents: Vec<(u32, Guard)>,
    /// Last, so the nodes stop before their directory goes.
    pub(crate) dir: tests::Scratch,
}

impl System {
    fn start(name: &str, clock: Clock, speed: f64) -> Result<Self> {
        Self::start_with(name, clock, speed, true)
    }

    /// The system, with its simulated agents or (`agents` false) without:
    /// the test brings its own.
    pub(crate) fn start_with(name: &str, clock: Clock, speed: f64, agents: bool) -> Result<Self> {
        let dir = temp_dir("system");
        let namespace = format!("test/{}", unique(name));
        let (router, endpoint) = start_router(&dir)?;
        let scn = scenario(name);
        let settings = NodeSettings::from_scenario(&scn)?;
        let files = NodeFiles::in_dir(&dir);
        settings.write_files(&files, &target_image(&scn)?)?;
        let launch = Launch {
            clock,
            speed,
            connection: connection(&endpoint, &namespace),
        };
        let commands = settings.commands(&files, &launch, &NodeRole::ALL);
        let spawn = |c: &NodeCommand| {
            Guard::spawn(
                &c.name,
                c.program,
                &c.args,
                &dir.join(format!("{}.log", c.name)),
            )
        };
        let mut world = None;
        let mut camera = None;
        let mut camera_command = None;
        let mut controller_command = None;
        let with_agents = agents;
        let mut agents = Vec::new();
        for c in &commands {
            match c.role {
                protocol::Role::World => world = Some(spawn(c)?),
                protocol::Role::Camera => {
                    camera = Some(spawn(c)?);
                    camera_command = Some(c.clone());
                }
                protocol::Role::Controller => controller_command = Some(c.clone()),
                _ if !with_agents => {}
                _ => {
                    let id = c.name.trim_start_matches("agent-").parse()?;
                    agents.push((id, spawn(c)?));
                }
            }
        }
        let mut sys = Self {
            dir,
            files,
            endpoint,
            namespace,
            router,
            world: world.ok_or_else(|| anyhow!("no world command"))?,
            camera: camera.ok_or_else(|| anyhow!("no camera command"))?,
            camera_command: camera_command.ok_or_else(|| anyhow!("no camera command"))?,
            controller_command: controller_command
                .ok_or_else(|| anyhow!("no controller command"))?,
            controller: None,
            agents,
        };
        sys.start_controller()?;
        Ok(sys)
    }

    /// A new camera process in place of the old one.
    pub(crate) fn restart_camera(&mut self) -> Result<()> {
        let n = std::fs::read_dir(&self.dir)?.count();
        let c = &self.camera_command;
        self.camera = Guard::spawn(
            "camera",
            c.program,
            &c.args,
            &self.dir.join(format!("camera-{n}.log")),
        )?;
        Ok(())
    }

    pub(crate) fn start_controller(&mut self) -> Result<()> {
        let n = std::fs::read_dir(&self.dir)?.count();
        let c = &self.controller_command;
        self.controller = Some(Guard::spawn(
            "controller",
            c.program,
            &c.args,
            &self.dir.join(format!("controller-{n}.log")),
        )?);
        Ok(())
    }

    pub(crate) async fn observer(&self) -> Result<zenoh::Session> {
        client_connect(&self.endpoint, &self.namespace).open().await
    }

    pub(crate) fn keys(&self) -> Keys {
        Keys::new(&self.namespace).expect("namespace")
    }

    /// The world's report (`WorldReport` as JSON) once it has exited.
    fn world_summary(&mut self) -> Result<Value> {
        self.world.wait_for_exit(Duration::from_secs(150))?;
        Ok(serde_json::from_str(&std::fs::read_to_string(
            &self.files.world_report,
        )?)?)
    }

    pub(crate) fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }
}

/// SIGKILL of the controller mid-run: every robot stops within the agents'
/// watchdog timeout (250 ms) plus one agent tick and one world frame,
/// measured on the world's ground truth; a restarted controller takes over
/// and the formation converges.
#[tokio::test(flavor = "multi_thread")]
// Each test has its own runtime; holding the serialising lock across awaits
// only makes the other process tests wait, which is its purpose.
#[allow(clippy::await_holding_lock)]
async fn killing_the_controller_stops_every_robot_and_a_restart_resumes() {
    let _serial = one_system_at_a_time();
    let speed = 4.0;
    let mut sys = System::start("fig5", Clock::Realtime, speed).expect("system starts");
    let session = sys.observer().await.expect("observer");
    let states = session
        .declare_subscriber(sys.keys().world_state())
        .await
        .expect("subscribe");
    // Wait until the robots are well under way.
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let (w, _) = next_world_state(&states, Duration::from_secs(30))
            .await
            .expect("world runs");
        if w.time_s > 8.0 && w.robots.iter().any(|r| r.linear_mps > 0.005) {
            break;
        }
        assert!(
            Instant::now() < until,
            "robots never moved; {}",
            sys.log("world.log")
        );
    }
    let killed_at = Instant::now();
    if let Some(c) = sys.controller.as_ref() {
        c.signal(Signal::SIGKILL);
    }
    let stopped_at = loop {
        let (w, at) = next_world_state(&states, Duration::from_secs(5))
            .await
            .expect("world keeps running");
        if w.robots
            .iter()
            .all(|r| r.linear_mps == 0.0 && r.angular_radps == 0.0)
        {
            break at;
        }
        assert!(
            at - killed_at < Duration::from_secs(3),
            "robots still moving 3 s after the controller died"
        );
    };
    let delay = stopped_at - killed_at;
    // 250 ms watchdog + 20 ms agent tick + one world frame (25 ms at 4x) + transport slack.
    let bound = Duration::from_millis(250 + 20 + 25 + 150);
    assert!(
        delay <= bound,
        "robots stopped {delay:?} after the kill (bound {bound:?})"
    );
    eprintln!("robots stopped {delay:?} after the controller was killed");
    // They stay stopped, neither driving nor turning, while no controller runs.
    let quiet_until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < quiet_until {
        let (w, _) = next_world_state(&states, Duration::from_secs(5))
            .await
            .expect("world keeps running");
        assert!(
            w.robots
                .iter()
                .all(|r| r.linear_mps == 0.0 && r.angular_radps == 0.0),
            "a robot moved without a controller"
        );
    }
    sys.start_controller().expect("controller restarts");
    drop(states);
    let summary = sys.world_summary().expect("world ends");
    assert_eq!(
        summary["ground_truth"]["converged"],
        Value::Bool(true),
        "{summary}"
    );
    assert!(f(&summary["ground_truth"], "final_formation_error_percent") < 0.5);
    let _ = session.close().await;
    sys.camera.signal(Signal::SIGTERM);
}

/// SIGKILL of one agent: the controller reports it offline (liveliness),
/// leaves it out, and the other robots still form up around where it is.
#[tokio::test(flavor = "multi_thread")]
// Each test has its own runtime; holding the serialising lock across awaits
// only makes the other process tests wait, which is its purpose.
#[allow(clippy::await_holding_lock)]
async fn killing_an_agent_is_reported_and_the_rest_form_up() {
    let _serial = one_system_at_a_time();
    let mut sys = System::start("fig5", Clock::Lockstep, 1.0).expect("system starts");
    let session = sys.observer().await.expect("observer");
    let keys = sys.keys();
    let states = session
        .declare_subscriber(keys.world_state())
        .await
        .expect("subscribe");
    let status = session
        .declare_subscriber(keys.controller_status())
        .await
        .expect("subscribe");
    loop {
        let (w, _) = next_world_state(&states, Duration::from_secs(60))
            .await
            .expect("world runs");
        if w.time_s > 5.0 {
            break;
        }
    }
    drop(states);
    let victim = 2u32;
    if let Some((_, g)) = sys.agents.iter().find(|(id, _)| *id == victim) {
        g.signal(Signal::SIGKILL);
    }
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let sample = tokio::time::timeout(Duration::from_secs(20), status.recv_async())
            .await
            .expect("status keeps coming")
            .expect("sample");
        let st: ControllerStatus = decode_sample(&sample).expect("decodes");
        if st.offline.contains(&victim) {
            assert_eq!(
                st.robots.iter().find(|r| r.id == victim).map(|r| r.status),
                Some(CommandState::Offline),
                "offline robot gets a stop"
            );
            break;
        }
        assert!(
            Instant::now() < until,
            "controller never reported agent {victim} offline"
        );
    }
    drop(status);
    let summary = sys.world_summary().expect("world ends");
    let scn = scenario("fig5");
    let target = scn.target_poses();
    let finals: Vec<RobotPose> =
        serde_json::from_value(summary["ground_truth"]["final_poses"].clone()).expect("poses");
    let keep: Vec<usize> = (0..finals.len())
        .filter(|&i| finals[i].id != victim)
        .collect();
    let current: Vec<_> = keep.iter().map(|&i| finals[i]).collect();
    let wanted: Vec<_> = keep.iter().map(|&i| target[i]).collect();
    let err = rigid_error_percent(&current, &wanted);
    assert!(err < 0.5, "the remaining robots' formation error is {err}%");
    let _ = session.close().await;
    let _ = binaries();
}

/// `rendezvous up --only camera,controller,agents` serves a world that runs
/// elsewhere, and ends cleanly (exit 0, no failure) when that world leaves;
/// a subset run is also ended cleanly by Ctrl-C.
#[test]
fn a_subset_run_ends_cleanly_when_its_world_leaves_or_on_ctrl_c() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("subset");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let subset = |namespace: &str, runs: &Path| -> Guard {
        Guard::spawn(
            "rendezvous",
            "rendezvous",
            &[
                "up".into(),
                s(&scenario_path("fig5")),
                "--only".into(),
                "camera,controller,agents".into(),
                "--connect".into(),
                endpoint.clone(),
                "--namespace".into(),
                namespace.into(),
                "--runs-dir".into(),
                s(runs),
                "--no-record".into(),
            ],
            &runs.join("up.log"),
        )
        .expect("rendezvous starts")
    };
    // The world leaves: the subset ends with it.
    let namespace = format!("test/{}", unique("subset"));
    let runs = temp_dir("runs");
    let mut up = subset(&namespace, &runs);
    let scn = scenario("fig5");
    let settings = NodeSettings::from_scenario(&scn).expect("settings");
    let files = NodeFiles::in_dir(&dir);
    settings
        .write_files(&files, &target_image(&scn).expect("target"))
        .expect("files");
    let launch = Launch {
        clock: Clock::Lockstep,
        speed: 1.0,
        connection: connection(&endpoint, &namespace),
    };
    let world = settings
        .commands(&files, &launch, &[NodeRole::World])
        .pop()
        .expect("world command");
    let mut world = Guard::spawn("world", world.program, &world.args, &dir.join("world.log"))
        .expect("world starts");
    let world_status = world
        .wait_for_exit(Duration::from_secs(120))
        .expect("the world ends");
    assert!(
        world_status.success(),
        "{}",
        std::fs::read_to_string(dir.join("world.log")).unwrap_or_default()
    );
    let status = up
        .wait_for_exit(Duration::from_secs(30))
        .expect("the subset ends when the world leaves");
    let log = std::fs::read_to_string(runs.join("up.log")).unwrap_or_default();
    assert!(status.success(), "{status}; {log}");
    let summary = read_summary(&runs);
    assert_eq!(summary["failures"], serde_json::json!([]), "{summary}");
    assert_eq!(summary["interrupted"], Value::Bool(false));
    // Ctrl-C: the subset stops its nodes and exits 0.
    let namespace = format!("test/{}", unique("subset"));
    let runs = temp_dir("runs");
    let mut up = subset(&namespace, &runs);
    let until = Instant::now() + Duration::from_secs(30);
    while !std::fs::read_to_string(runs.join("up.log"))
        .unwrap_or_default()
        .contains("run directory")
    {
        assert!(Instant::now() < until, "the subset never started");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs(1));
    up.signal(Signal::SIGINT);
    let status = up
        .wait_for_exit(Duration::from_secs(20))
        .expect("Ctrl-C ends the subset");
    let log = std::fs::read_to_string(runs.join("up.log")).unwrap_or_default();
    assert!(status.success(), "{status}; {log}");
    assert_eq!(read_summary(&runs)["interrupted"], Value::Bool(true));
}

/// `rendezvous nodes`, `echo` and `hz` against a live run (fig5 in real
/// time, through a router of the test's): `nodes` lists the world, the
/// camera, the controller and the four agents; `echo --json` prints the
/// controller's statuses as JSON lines that decode as `ControllerStatus`
/// (frames rising, a line per robot); `hz` measures the world state at the
/// camera's 10 frames per second.
#[test]
fn nodes_echo_and_hz_show_a_live_run() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("inspect");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let namespace = format!("test/{}", unique("inspect"));
    let _up = Guard::spawn(
        "rendezvous",
        "rendezvous",
        &[
            "up".into(),
            s(&scenario_path("fig5")),
            "--clock".into(),
            "realtime".into(),
            "--connect".into(),
            endpoint.clone(),
            "--namespace".into(),
            namespace.clone(),
            "--runs-dir".into(),
            s(&dir.join("runs")),
            "--no-record".into(),
            "--timeout-s".into(),
            "120".into(),
        ],
        &dir.join("up.log"),
    )
    .expect("rendezvous up starts");
    let with = |mut a: Vec<String>| {
        a.extend(
            [
                "--mode",
                "client",
                "--connect",
                &endpoint,
                "--namespace",
                &namespace,
            ]
            .map(String::from),
        );
        a
    };
    let mut want: Vec<(String, String)> = vec![
        ("camera".into(), "cam0".into()),
        ("controller".into(), "0".into()),
        ("agent".into(), "1".into()),
        ("agent".into(), "2".into()),
        ("agent".into(), "3".into()),
        ("agent".into(), "4".into()),
        ("world".into(), "0".into()),
    ];
    want.sort();
    let until = Instant::now() + Duration::from_secs(40);
    loop {
        let out = run_to_end(
            "rendezvous",
            &with(vec!["nodes".into()]),
            Duration::from_secs(20),
        );
        let mut seen: Vec<(String, String)> = out
            .lines()
            .skip(1)
            .filter_map(|l| {
                let mut w = l.split_whitespace();
                Some((w.next()?.to_string(), w.next()?.to_string()))
            })
            .collect();
        seen.sort();
        // The launcher is an operator's console (one token of its own).
        let consoles = seen
            .iter()
            .filter(|(role, id)| role == "operator" && id.starts_with("console-"))
            .count();
        seen.retain(|(role, id)| !(role == "operator" && id.starts_with("console-")));
        if seen == want && consoles == 1 {
            break;
        }
        assert!(
            Instant::now() < until,
            "nodes listed {seen:?} and {consoles} consoles; {}",
            std::fs::read_to_string(dir.join("up.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let out = run_to_end(
        "rendezvous",
        &with(
            ["echo", "controller/status", "--json", "--count", "5"]
                .map(String::from)
                .to_vec(),
        ),
        Duration::from_secs(20),
    );
    let lines: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 5, "{out}");
    let mut last = None;
    for l in &lines {
        assert_eq!(l["key"], "controller/status");
        assert_eq!(l["type"], "ControllerStatus");
        let st: ControllerStatus = serde_json::from_value(l["message"].clone()).expect("a status");
        assert_eq!(st.robots.len(), 4);
        assert!(last.is_none_or(|f| st.frame > f), "frames rise: {out}");
        last = Some(st.frame);
    }
    let out = run_to_end(
        "rendezvous",
        &with(
            ["hz", "world/state", "--duration-s", "3", "--window-s", "1"]
                .map(String::from)
                .to_vec(),
        ),
        Duration::from_secs(20),
    );
    let whole = out.lines().last().unwrap_or_default();
    let hz: f64 = whole
        .strip_prefix("whole run: ")
        .and_then(|r| r.split(' ').next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("no rate in {out}"));
    eprintln!("hz: {whole}");
    assert!((hz - 10.0).abs() < 0.5, "world state at {hz} Hz; {out}");
}

/// Over processes: a stock client publishing one well-formed command with a
/// huge sequence number to robot 1 in the middle of a real-time run is
/// refused by agent 1 (counted as a sequence jump in its status), and the
/// agent keeps obeying the controller (its accepted count goes on rising);
/// the formation still converges.
#[tokio::test(flavor = "multi_thread")]
// Each test has its own runtime; holding the serialising lock across awaits
// only makes the other process tests wait, which is its purpose.
#[allow(clippy::await_holding_lock)]
async fn a_forged_sequence_jump_does_not_lock_the_controller_out() {
    let _serial = one_system_at_a_time();
    let mut sys = System::start("fig5", Clock::Realtime, 4.0).expect("system starts");
    let session = sys.observer().await.expect("observer");
    let keys = sys.keys();
    let status = session
        .declare_subscriber(keys.node_status(protocol::Role::Agent, "1"))
        .await
        .expect("subscribe");
    let agent_detail = |s: &zenoh::sample::Sample| -> protocol::AgentDetail {
        let st: protocol::NodeStatus = decode_sample(s).expect("status decodes");
        match st.detail {
            protocol::NodeDetail::Agent(d) => d,
            other => panic!("agent 1 reports {other:?}"),
        }
    };
    let next_detail = |limit: Duration| {
        let status = &status;
        async move {
            let s = tokio::time::timeout(limit, status.recv_async())
                .await
                .expect("agent 1 reports")
                .expect("sample");
            agent_detail(&s)
        }
    };
    // Under way: agent 1 has accepted commands.
    let until = Instant::now() + Duration::from_secs(60);
    let before = loop {
        let d = next_detail(Duration::from_secs(10)).await;
        if d.accepted > 20 {
            break d;
        }
        assert!(
            Instant::now() < until,
            "agent 1 never got going; {}",
            sys.log("world.log")
        );
    };
    let forged = protocol::VelocityCommand {
        robot_id: 1,
        sequence: u64::MAX - 1,
        frame: 0,
        stamp_s: protocol::transport::unix_time_s(),
        valid_for_s: 0.5,
        linear_mps: -0.03,
        angular_radps: 2.0,
    };
    session
        .put(keys.cmd_vel(1), protocol::encode(&forged))
        .await
        .expect("the forged put");
    let until = Instant::now() + Duration::from_secs(10);
    let after = loop {
        let d = next_detail(Duration::from_secs(5)).await;
        if d.sequence_jumps >= 1 {
            break d;
        }
        assert!(Instant::now() < until, "agent 1 never counted the jump");
    };
    assert_eq!(after.sequence_jumps, 1);
    // The controller's commands keep being accepted after the forgery.
    let later = next_detail(Duration::from_secs(5)).await;
    assert!(
        later.accepted > after.accepted && after.accepted > before.accepted,
        "{before:?} {after:?} {later:?}"
    );
    assert_eq!(later.out_of_order, before.out_of_order, "no lock-out");
    drop(status);
    let summary = sys.world_summary().expect("world ends");
    assert_eq!(
        summary["ground_truth"]["converged"],
        Value::Bool(true),
        "{summary}"
    );
    let _ = session.close().await;
}
