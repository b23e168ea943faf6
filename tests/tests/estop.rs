//! The operator's latched emergency stop, as users give it: `rendezvous
//! stop` and `rendezvous resume` against running agents (a serial e-puck
//! on a pseudo-terminal with fake firmware, simulated robots), measured
//! from the firmware's and the world's side (the robots' actuation), while
//! a controller keeps sending commands; and Enter in `rendezvous up`.

use std::io::Write as _;
use std::time::{Duration, Instant};

use protocol::{Actuation, ControllerStatus, EmergencyStop, Keys, WheelSpeeds, WorldState};
use tests::{
    agent_commands, agent_id, client_connect, one_system_at_a_time, record_arrivals, run_status,
    scenario, scenario_path, send_commands, start_router, temp_dir, unique, with_driver, Guard,
};

use crate::serial::{is_stop, Recorder};

/// `rendezvous stop|resume` in `ns` through `endpoint`: its exit status
/// and standard error.
async fn estop_cli(verb: &str, endpoint: &str, ns: &str) -> (std::process::ExitStatus, String) {
    let args: Vec<String> = [
        verb,
        "--connect",
        endpoint,
        "--namespace",
        ns,
        "--reason",
        "the estop test",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (status, _, stderr) = tokio::task::spawn_blocking(move || {
        run_status("rendezvous", &args, Duration::from_secs(30))
    })
    .await
    .expect("rendezvous stop/resume");
    (status, stderr)
}

/// The first of `seen` at or after `from` that `stops`, how long after.
fn first_stop<T>(
    seen: &[(Instant, T)],
    from: Instant,
    stops: impl Fn(&T) -> bool,
) -> Option<Duration> {
    seen.iter()
        .find(|(t, x)| *t >= from && stops(x))
        .map(|(t, _)| t.duration_since(from))
}

/// `rendezvous stop`: a serial e-puck and a simulated robot, driven at
/// 30 Hz by the test as a controller would, both stop within 100 ms of
/// the stop reaching the network and stay stopped for a second while the
/// commands go on; an agent started during the latch starts stopped;
/// `rendezvous resume` releases all three; both commands confirm every
/// agent's latch.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn rendezvous_stop_latches_every_robot_until_resume() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("estop");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("estop");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    // What the robots get: the firmware's lines, the sim agents' actuation,
    // and when the stop and the resume reached the network.
    let (_actuation, actuation) =
        record_arrivals::<Actuation>(&session, keys.all_actuation()).await;
    let (_estops, estops) = record_arrivals::<EmergencyStop>(&session, keys.estop()).await;
    // The controller: commands to robots 1 to 3 at 30 Hz.
    let sender = send_commands(session.clone(), keys.clone(), vec![1, 2, 3], 0.1);
    let scn = scenario("fig5");
    let agents = agent_commands(&scn, &endpoint, &ns, 1.0, &dir);
    let agent = |id: u32| agents.iter().find(|c| agent_id(c) == id).expect("agent");
    let link = dir.join("epuck.tty");
    let firmware = Recorder::answering(&link);
    let serial_args = with_driver(
        &agent(1).args,
        "serial",
        &[
            "--port".into(),
            link.display().to_string(),
            "--protocol".into(),
            "epuck".into(),
        ],
    );
    let _agent1 = Guard::spawn(
        "agent-1",
        "robot-agent",
        &serial_args,
        &dir.join("agent-1.log"),
    )
    .expect("agent 1");
    let _agent2 = Guard::spawn(
        "agent-2",
        "robot-agent",
        &agent(2).args,
        &dir.join("agent-2.log"),
    )
    .expect("agent 2");
    let moving = |w: &WheelSpeeds| *w != WheelSpeeds::STOP;
    let sim_moving_since = |id: u32, from: Instant| {
        actuation
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, a)| *t >= from && a.robot_id == id && moving(&a.wheels))
            .count()
    };
    let serial_moving_since = |from: Instant| {
        firmware
            .lines()
            .iter()
            .filter(|(t, l)| *t >= from && l.starts_with("D,") && !is_stop(l))
            .count()
    };
    let logs = || {
        ["agent-1.log", "agent-2.log", "agent-3.log"]
            .iter()
            .map(|f| std::fs::read_to_string(dir.join(f)).unwrap_or_default())
            .collect::<Vec<_>>()
            .join("\n---\n")
    };
    let start = Instant::now();
    while serial_moving_since(start) < 10 || sim_moving_since(2, start) < 10 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the robots never drove:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }

    // The stop.
    let (status, stderr) = estop_cli("stop", &endpoint, &ns).await;
    assert!(status.success(), "rendezvous stop: {status}\n{stderr}");
    for node in ["agent/1: latched", "agent/2: latched", "all 2 confirmed"] {
        assert!(stderr.contains(node), "{node}: {stderr}");
    }
    let stopped_at = estops
        .lock()
        .unwrap()
        .iter()
        .find(|(_, e)| e.engaged)
        .map(|(t, _)| *t)
        .expect("the stop reached the network");
    // The commands go on for a second; then agent 3 starts during the latch.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let _agent3 = Guard::spawn(
        "agent-3",
        "robot-agent",
        &agent(3).args,
        &dir.join("agent-3.log"),
    )
    .expect("agent 3");
    let agent3_at = Instant::now();
    while actuation
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, a)| *t >= agent3_at && a.robot_id == 3)
        .count()
        < 30
    {
        assert!(
            agent3_at.elapsed() < Duration::from_secs(30),
            "agent 3 never ticked:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let serial_stop = first_stop(&firmware.lines(), stopped_at, |l: &String| is_stop(l));
    let sim_stop = first_stop(&actuation.lock().unwrap(), stopped_at, |a: &Actuation| {
        a.robot_id == 2 && !moving(&a.wheels)
    });
    eprintln!(
        "e-stop: serial robot stopped {serial_stop:?}, simulated {sim_stop:?} after the stop"
    );
    for (what, took) in [("serial", serial_stop), ("simulated", sim_stop)] {
        let took = took.unwrap_or_else(|| panic!("the {what} robot never stopped:\n{}", logs()));
        assert!(took < Duration::from_millis(100), "{what}: {took:?}");
    }
    // Nothing drove after the stop (100 ms for the stop itself).
    let settled = stopped_at + Duration::from_millis(100);
    assert_eq!(serial_moving_since(settled), 0, "{:?}", firmware.lines());
    for id in [2, 3] {
        assert_eq!(
            sim_moving_since(id, settled),
            0,
            "robot {id} drove while latched"
        );
    }
    assert!(logs().contains("starting stopped"), "{}", logs());

    // The resume: all three drive again.
    let (status, stderr) = estop_cli("resume", &endpoint, &ns).await;
    assert!(status.success(), "rendezvous resume: {status}\n{stderr}");
    assert!(stderr.contains("all 3 confirmed"), "{stderr}");
    let resumed = Instant::now();
    while serial_moving_since(resumed) < 5
        || sim_moving_since(2, resumed) < 5
        || sim_moving_since(3, resumed) < 5
    {
        assert!(
            resumed.elapsed() < Duration::from_secs(10),
            "not every robot drove after the resume:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    sender.abort();
}

/// Enter in `rendezvous up` (real time, the whole system as processes):
/// within 100 ms every robot of the world is standing, the controller
/// reports `estopped` for as long as it is latched and the robots stand
/// still; `r` Enter releases them and they drive again.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn enter_in_rendezvous_up_latches_the_stop_and_r_releases_it() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("estop-up");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("estop-up");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (_states, states) = record_arrivals::<WorldState>(&session, keys.world_state()).await;
    let (_statuses, statuses) =
        record_arrivals::<ControllerStatus>(&session, keys.controller_status()).await;
    let args: Vec<String> = [
        "up",
        &scenario_path("fig5").display().to_string(),
        "--clock",
        "realtime",
        "--speed",
        "2",
        "--no-record",
        "--connect",
        &endpoint,
        "--namespace",
        &ns,
        "--runs-dir",
        &dir.join("runs").display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let log = dir.join("up.log");
    let mut up = Guard::spawn("rendezvous", "rendezvous", &args, &log).expect("up");
    let still = |w: &WorldState| {
        w.robots
            .iter()
            .all(|r| r.linear_mps == 0.0 && r.angular_radps == 0.0)
    };
    let moving_since = |from: Instant| {
        states
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, w)| *t >= from && !still(w))
            .count()
    };
    let start = Instant::now();
    while moving_since(start) < 20 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the robots never drove:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let stdin = up.child.stdin.as_mut().expect("up's standard input");
    stdin.write_all(b"\n").expect("Enter");
    stdin.flush().expect("flush");
    let pressed = Instant::now();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let stood = first_stop(&states.lock().unwrap(), pressed, still);
    eprintln!("Enter in up: every robot of the world standing {stood:?} after the key");
    let stood = stood.unwrap_or_else(|| {
        panic!(
            "the robots never stopped:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        )
    });
    // The key's line crosses a pipe, a thread and the router before the
    // agents see it: 100 ms from the key, as for `rendezvous stop`.
    assert!(stood < Duration::from_millis(100), "{stood:?}");
    assert_eq!(
        moving_since(pressed + stood + Duration::from_millis(50)),
        0,
        "a robot drove while latched"
    );
    let latched: Vec<bool> = statuses
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _)| *t >= pressed + Duration::from_millis(300))
        .map(|(_, c)| c.estopped)
        .collect();
    assert!(
        !latched.is_empty() && latched.iter().all(|e| *e),
        "the controller's status while latched: {latched:?}"
    );
    let stdin = up.child.stdin.as_mut().expect("up's standard input");
    stdin.write_all(b"r\n").expect("r Enter");
    stdin.flush().expect("flush");
    let released = Instant::now();
    while moving_since(released) < 10 {
        assert!(
            released.elapsed() < Duration::from_secs(10),
            "the robots did not drive after r:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let after: Vec<bool> = statuses
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _)| *t >= released + Duration::from_millis(300))
        .map(|(_, c)| c.estopped)
        .collect();
    assert!(
        after.iter().all(|e| !*e),
        "still estopped after r: {after:?}"
    );
    up.signal(nix::sys::signal::Signal::SIGINT);
    let _ = up.wait_for_exit(Duration::from_secs(20));
}

/// `robot-agent --require-operator`: held stopped (though commanded) until
/// an operator console's token appears, driven while it lives, stopped
/// within 100 ms of its loss and latched (a console's return does not
/// release it) until `rendezvous resume`.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn an_agent_that_requires_an_operator_stops_when_the_console_goes() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("estop-operator");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("estop-operator");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (_actuation, actuation) = record_arrivals::<Actuation>(&session, keys.actuation(1)).await;
    let sender = send_commands(session.clone(), keys.clone(), vec![1], 0.0);
    let scn = scenario("fig5");
    let agents = agent_commands(&scn, &endpoint, &ns, 1.0, &dir);
    let agent = agents.iter().find(|c| agent_id(c) == 1).expect("agent 1");
    let mut args = agent.args.clone();
    args.push("--require-operator".into());
    let log = dir.join("agent-1.log");
    let _agent = Guard::spawn("agent-1", "robot-agent", &args, &log).expect("agent 1");
    let ticks_since = |from: Instant, moving: bool| {
        actuation
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, a)| *t >= from && (a.wheels != WheelSpeeds::STOP) == moving)
            .count()
    };
    let wait = |what: &str, from: Instant, moving: bool, count: usize| {
        let what = what.to_string();
        let log = log.clone();
        async move {
            while ticks_since(from, moving) < count {
                assert!(
                    from.elapsed() < Duration::from_secs(30),
                    "{what}:\n{}",
                    std::fs::read_to_string(&log).unwrap_or_default()
                );
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
    };
    // No console: held, though commanded.
    let start = Instant::now();
    wait("the agent never ticked", start, false, 50).await;
    assert_eq!(ticks_since(start, true), 0, "driven without a console");
    // A console: driven.
    let console = session
        .liveliness()
        .declare_token(keys.console("test"))
        .await
        .expect("token");
    let appeared = Instant::now();
    wait("not driven with a console", appeared, true, 10).await;
    // Its loss: stopped at once, latched.
    console.undeclare().await.expect("undeclare");
    let lost = Instant::now();
    wait("never stopped", lost, false, 5).await;
    let stopped = actuation
        .lock()
        .unwrap()
        .iter()
        .find(|(t, a)| *t >= lost && a.wheels == WheelSpeeds::STOP)
        .map(|(t, _)| t.duration_since(lost))
        .expect("a stop");
    eprintln!("require-operator: stopped {stopped:?} after the console's token went");
    assert!(stopped < Duration::from_millis(100), "{stopped:?}");
    let _back = session
        .liveliness()
        .declare_token(keys.console("test-2"))
        .await
        .expect("token");
    let back = Instant::now();
    tokio::time::sleep(Duration::from_millis(700)).await;
    assert_eq!(
        ticks_since(lost + stopped + Duration::from_millis(50), true),
        0,
        "released by the console's return"
    );
    let (status, stderr) = estop_cli("resume", &endpoint, &ns).await;
    assert!(status.success(), "{status}: {stderr}");
    wait("not driven after the resume", back, true, 10).await;
    sender.abort();
}
