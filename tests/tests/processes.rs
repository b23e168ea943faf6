//! The distributed system as users run it: real binaries, one OS process
//! per node, Zenoh between them. Every child is killed when its guard drops,
//! every wait is bounded, every test has its own namespace and router.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use nix::sys::signal::Signal;
use protocol::transport::decode_sample;
use protocol::{ControllerStatus, Keys, WorldState};
use serde_json::Value;
use sim_world::metrics::rigid_error_percent;
use sim_world::run_local;
use tests::{
    binaries, client_args, client_connect, one_system_at_a_time, scenario, scenario_path,
    start_router, temp_dir, unique, Guard,
};

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn read_summary(runs: &Path) -> Value {
    let dir = std::fs::read_dir(runs)
        .expect("runs dir")
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .expect("one run directory");
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json"))
        .expect("json")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("{key} in {v}"))
}

/// fig5 and fig6 over processes in lockstep end exactly where the
/// in-process runner ends (same seeds: equal to 1e-6).
#[test]
fn lockstep_over_processes_matches_run_local() {
    let _serial = one_system_at_a_time();
    for name in ["fig5", "fig6"] {
        let runs = temp_dir("runs");
        let log = runs.join("rendezvous.log");
        let mut up = Guard::spawn(
            "rendezvous",
            "rendezvous",
            &[
                "up".into(),
                s(&scenario_path(name)),
                "--runs-dir".into(),
                s(&runs),
                "--timeout-s".into(),
                "240".into(),
            ],
            &log,
        )
        .expect("rendezvous starts");
        let status = up
            .wait_for_exit(Duration::from_secs(300))
            .expect("rendezvous ends");
        assert!(
            status.success(),
            "{name}: {status}; {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        let distributed = read_summary(&runs);
        let local = run_local(&scenario(name)).expect("runs").summary;
        assert_eq!(distributed["converged"], Value::Bool(true), "{name}");
        assert_eq!(
            distributed["lockstep_timeouts"].as_u64(),
            Some(0),
            "{name}: a frame went unanswered"
        );
        for (key, want) in [
            (
                "final_formation_error_percent",
                local.final_formation_error_percent,
            ),
            (
                "final_distance_error_percent",
                local.final_distance_error_percent,
            ),
            ("final_heading_error_deg", local.final_heading_error_deg),
            ("sim_time_s", local.sim_time_s),
        ] {
            assert!(
                (f(&distributed, key) - want).abs() < 1e-6,
                "{name} {key}: {} vs {want}",
                f(&distributed, key)
            );
        }
        let poses = distributed["final_poses"].as_array().expect("poses");
        for (p, q) in poses.iter().zip(&local.final_poses) {
            assert!(
                (f(p, "x_m") - q.x_m).abs() < 1e-6 && (f(p, "y_m") - q.y_m).abs() < 1e-6,
                "{name}: {p} vs {q:?}"
            );
        }
        // Every frame reached the controller and every command an agent.
        let frames = distributed["frames"].as_u64().expect("frames");
        assert_eq!(frames, local.cycles);
        let nodes = &distributed["nodes"];
        assert_eq!(
            nodes["controller-0"]["received"].as_u64(),
            Some(frames),
            "{nodes}"
        );
        assert_eq!(nodes["controller-0"]["invalid"].as_u64(), Some(0));
        assert_eq!(distributed["lockstep_timeouts"].as_u64(), Some(0));
    }
}

/// A real-time run (4x speed) converges over processes.
#[test]
fn realtime_run_converges() {
    let _serial = one_system_at_a_time();
    let runs = temp_dir("runs");
    let log = runs.join("rendezvous.log");
    let args = [
        "up".into(),
        s(&scenario_path("fig5")),
        "--clock".into(),
        "realtime".into(),
        "--speed".into(),
        "4".into(),
        "--runs-dir".into(),
        s(&runs),
        "--timeout-s".into(),
        "150".into(),
    ];
    let mut up = Guard::spawn("rendezvous", "rendezvous", &args, &log).expect("rendezvous starts");
    let status = up
        .wait_for_exit(Duration::from_secs(200))
        .expect("rendezvous ends");
    assert!(
        status.success(),
        "{status}; {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let summary = read_summary(&runs);
    assert_eq!(summary["converged"], Value::Bool(true));
    assert!(
        f(&summary, "final_formation_error_percent") < 0.5,
        "{summary}"
    );
}

/// A system started node by node, as on a LAN: a router and clients.
struct System {
    dir: PathBuf,
    endpoint: String,
    namespace: String,
    _router: Guard,
    world: Guard,
    camera: Guard,
    controller: Option<Guard>,
    agents: Vec<(u32, Guard)>,
    clock: &'static str,
}

impl System {
    fn start(name: &str, clock: &'static str, speed: f64) -> Result<Self> {
        let dir = temp_dir("system");
        let namespace = format!("test/{}", unique(name));
        let (router, endpoint) = start_router(&dir)?;
        let scn = scenario(name);
        let common = client_args(&endpoint, &namespace);
        let with = |mut a: Vec<String>| {
            a.extend(common.iter().cloned());
            a
        };
        let world = Guard::spawn(
            "world",
            "sim-world",
            &with(vec![
                "run".into(),
                s(&scenario_path(name)),
                "--clock".into(),
                clock.into(),
                "--speed".into(),
                speed.to_string(),
                "--summary-out".into(),
                s(&dir.join("world.json")),
            ]),
            &dir.join("world.log"),
        )?;
        let mut camera_args = vec!["virtual".into(), "--seed".into(), scn.seed.to_string()];
        if clock == "lockstep" {
            camera_args.push("--lockstep".into());
        }
        let camera = Guard::spawn(
            "camera",
            "camera-node",
            &with(camera_args),
            &dir.join("camera.log"),
        )?;
        let target = sim_world::runner::target_image(&scn)?;
        std::fs::write(dir.join("target.json"), serde_json::to_string(&target)?)?;
        std::fs::write(
            dir.join("controller.toml"),
            toml::to_string(&sim_world::runner::controller_file(&scn))?,
        )?;
        let mut agents = Vec::new();
        for id in &scn.robots.ids {
            let a = with(vec![
                "--id".into(),
                id.to_string(),
                "--clock".into(),
                clock.into(),
                "--max-linear-mps".into(),
                "0.03".into(),
            ]);
            agents.push((
                *id,
                Guard::spawn(
                    &format!("agent-{id}"),
                    "robot-agent",
                    &a,
                    &dir.join(format!("agent-{id}.log")),
                )?,
            ));
        }
        let mut sys = Self {
            dir,
            endpoint,
            namespace,
            _router: router,
            world,
            camera,
            controller: None,
            agents,
            clock,
        };
        sys.start_controller()?;
        Ok(sys)
    }

    fn start_controller(&mut self) -> Result<()> {
        let mut a = vec![
            "run".into(),
            "--target".into(),
            s(&self.dir.join("target.json")),
            "--settings".into(),
            s(&self.dir.join("controller.toml")),
            "--clock".into(),
            self.clock.into(),
        ];
        a.extend(client_args(&self.endpoint, &self.namespace));
        let n = std::fs::read_dir(&self.dir)?.count();
        self.controller = Some(Guard::spawn(
            "controller",
            "controller-node",
            &a,
            &self.dir.join(format!("controller-{n}.log")),
        )?);
        Ok(())
    }

    async fn observer(&self) -> Result<zenoh::Session> {
        let args = client_connect(&self.endpoint, &self.namespace);
        args.open().await
    }

    fn keys(&self) -> Keys {
        Keys::new(&self.namespace).expect("namespace")
    }

    fn world_summary(&mut self) -> Result<Value> {
        self.world.wait_for_exit(Duration::from_secs(150))?;
        Ok(serde_json::from_str(&std::fs::read_to_string(
            self.dir.join("world.json"),
        )?)?)
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }
}

async fn next_state(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    limit: Duration,
) -> Result<(WorldState, Instant)> {
    let sample = tokio::time::timeout(limit, sub.recv_async())
        .await
        .map_err(|_| anyhow!("no world state within {limit:?}"))?
        .map_err(|e| anyhow!("{e}"))?;
    Ok((decode_sample(&sample)?, Instant::now()))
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
    let mut sys = System::start("fig5", "realtime", speed).expect("system starts");
    let session = sys.observer().await.expect("observer");
    let states = session
        .declare_subscriber(sys.keys().world_state())
        .await
        .expect("subscribe");
    // Wait until the robots are well under way.
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let (w, _) = next_state(&states, Duration::from_secs(30))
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
        let (w, at) = next_state(&states, Duration::from_secs(5))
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
    // They stay stopped while no controller runs.
    let quiet_until = Instant::now() + Duration::from_millis(500);
    while Instant::now() < quiet_until {
        let (w, _) = next_state(&states, Duration::from_secs(5))
            .await
            .expect("world keeps running");
        assert!(
            w.robots.iter().all(|r| r.linear_mps == 0.0),
            "a robot moved without a controller"
        );
    }
    sys.start_controller().expect("controller restarts");
    drop(states);
    let summary = sys.world_summary().expect("world ends");
    assert_eq!(
        summary["summary"]["converged"],
        Value::Bool(true),
        "{summary}"
    );
    assert!(f(&summary["summary"], "final_formation_error_percent") < 0.5);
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
    let mut sys = System::start("fig5", "lockstep", 1.0).expect("system starts");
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
        let (w, _) = next_state(&states, Duration::from_secs(60))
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
                Some(5),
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
    let finals: Vec<protocol::RobotPose> =
        serde_json::from_value(summary["summary"]["final_poses"].clone()).expect("poses");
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
