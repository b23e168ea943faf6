//! A base station: one `robot-agent --ids` process serving every robot
//! (`[agent] base_station = true`). In lockstep fig6 ends exactly where the
//! in-process run (one agent step per robot) ends; SIGKILL of the base
//! station in real time stops every robot within the robots' own actuation
//! timeout, on the world's ground truth.

use std::path::Path;
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use protocol::RobotPose;
use serde_json::Value;
use system::{run_local, Scenario};
use tests::{
    agent_commands, client_connect, connection, lockstep_systems, next_world_state,
    one_system_at_a_time, scenario, spawn_without_agents, start_router, temp_dir, unique, Guard,
};

/// Scenario `name` with `[agent] base_station = true`, written into `dir`.
fn with_base_station(name: &str, dir: &Path) -> (std::path::PathBuf, Scenario) {
    let text = std::fs::read_to_string(tests::scenario_path(name)).expect("scenario");
    assert!(text.contains("\n[agent]\n"), "{name} has an [agent] table");
    let text = text.replace("\n[agent]\n", "\n[agent]\nbase_station = true\n");
    let path = dir.join(format!("{name}-base-station.toml"));
    std::fs::write(&path, &text).expect("write");
    (path, Scenario::parse(&text).expect("valid"))
}

#[test]
fn one_base_station_ends_where_one_agent_per_robot_ends() {
    let _lockstep = lockstep_systems();
    let dir = temp_dir("base-station");
    let (path, scn) = with_base_station("fig6", &dir);
    let settings = system::nodes::NodeSettings::from_scenario(&scn).expect("settings");
    let launch = system::nodes::Launch {
        clock: system::nodes::Clock::Lockstep,
        speed: 1.0,
        connection: connection("tcp/127.0.0.1:7447", "t"),
    };
    let agents = settings.commands(
        &system::nodes::NodeFiles::in_dir(&dir),
        &launch,
        &[system::nodes::NodeRole::Agents],
    );
    assert_eq!(agents.len(), 1, "one process");
    let at = agents[0]
        .args
        .iter()
        .position(|a| a == "--ids")
        .expect("--ids");
    assert_eq!(agents[0].args[at + 1], "1,2,3,4,5,6");

    let runs = dir.join("runs");
    let distributed = tests::summary_of(&tests::up_to_end(&path, &runs, &["--timeout-s", "240"]));
    let local = run_local(&scenario("fig6")).expect("runs").summary;
    let truth = &local.ground_truth;
    assert_eq!(distributed["converged"], Value::Bool(true));
    assert_eq!(distributed["lockstep_timeouts"].as_u64(), Some(0));
    let poses: Vec<RobotPose> =
        serde_json::from_value(distributed["final_poses"].clone()).expect("poses");
    assert_eq!(poses.len(), 6);
    for (p, q) in poses.iter().zip(&truth.final_poses) {
        assert_eq!(p.id, q.id);
        assert!(
            (p.x_m - q.x_m).abs() <= 1e-6
                && (p.y_m - q.y_m).abs() <= 1e-6
                && (p.heading_rad - q.heading_rad).abs() <= 1e-6,
            "{p:?} vs {q:?}"
        );
    }
    assert_eq!(
        distributed["final_formation_error_percent"].as_f64(),
        Some(truth.final_formation_error_percent)
    );
    assert_eq!(distributed["cycles"].as_u64(), Some(local.cycles));
    // Every robot reported on its own.
    let nodes = distributed["nodes"].as_object().expect("nodes");
    for id in 1..=6 {
        let agent = &nodes[&format!("agent-{id}")];
        assert!(
            agent["detail"]["agent"]["accepted"].as_u64().unwrap_or(0) > 100,
            "{agent}"
        );
    }
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn killing_the_base_station_stops_every_robot() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("base-station-kill");
    let (path, scn) = with_base_station("fig5", &dir);
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("base");
    let _up = spawn_without_agents(
        &path,
        &endpoint,
        &ns,
        4.0,
        &dir.join("runs"),
        &dir.join("up.log"),
    )
    .expect("up starts");
    let cmd = agent_commands(&scn, &endpoint, &ns, 4.0, &dir)
        .pop()
        .expect("the base station");
    assert_eq!(cmd.name, system::nodes::BASE_STATION);
    let station = Guard::spawn(
        &cmd.name,
        cmd.program,
        &cmd.args,
        &dir.join("base-station.log"),
    )
    .expect("base station");

    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let keys = protocol::Keys::new(&ns).expect("keys");
    let states = session
        .declare_subscriber(keys.world_state())
        .await
        .expect("subscribe");
    let until = Instant::now() + Duration::from_secs(90);
    loop {
        let (w, _) = next_world_state(&states, Duration::from_secs(60))
            .await
            .unwrap_or_else(|e| {
                panic!(
                    "{e}: {}",
                    std::fs::read_to_string(dir.join("up.log")).unwrap_or_default()
                )
            });
        if w.time_s > 8.0 && w.robots.iter().any(|r| r.linear_mps > 0.005) {
            break;
        }
        assert!(Instant::now() < until, "robots never moved");
    }
    let killed_at = Instant::now();
    station.signal(Signal::SIGKILL);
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
            "robots still moving 3 s after the base station died"
        );
    };
    let delay = stopped_at - killed_at;
    // Nobody sends the stop: each simulated robot stops itself once its
    // wheel speeds are 500 ms old (sim-world's ACTUATION_TIMEOUT_S), seen
    // at the next world frame (25 ms at 4x), plus transport slack.
    let bound = Duration::from_millis(500 + 25 + 150);
    eprintln!("robots stopped {delay:?} after the base station was killed");
    assert!(delay <= bound, "stopped after {delay:?} (bound {bound:?})");
}
