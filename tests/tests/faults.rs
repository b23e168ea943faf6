//! The fault table's rows of a running system over processes: fig5 in
//! real time, node by node as on a LAN (router, world, camera, controller),
//! its four robots fake e-pucks on pseudo-terminals behind one base
//! station (`robot-agent --ids 1-4 --driver serial`). Each fault is
//! measured at the firmware's side: the time from the fault to the first
//! stop line of every robot it drove, and nothing moving after it. The
//! firmware has no command timeout, as the real one, so a robot left
//! without a stop would drive on.

use std::path::Path;
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use protocol::transport::decode_sample;
use protocol::{Keys, NodeStatus, Role};
use system::nodes::Clock;
use tests::{
    agent_commands, client_connect, one_system_at_a_time, scenario, start_router, temp_dir, unique,
    with_driver, Guard,
};

use crate::processes::System;
use crate::serial::{is_stop, Recorder};

/// The bound of every row: the agents' watchdog (250 ms) and its tick
/// (20 ms), with room for the machine.
const BOUND: Duration = Duration::from_millis(500);

fn moving(line: &str) -> bool {
    line.starts_with("D,") && !is_stop(line)
}

/// Waits (at most `limit`) until each of `robots` has taken `n` moving
/// commands after `since`.
async fn until_driving(
    robots: &[(u32, &Recorder)],
    since: Instant,
    n: usize,
    limit: Duration,
    what: &str,
    log: &dyn Fn() -> String,
) {
    let until = Instant::now() + limit;
    loop {
        let behind: Vec<u32> = robots
            .iter()
            .filter(|(_, r)| {
                r.lines()
                    .iter()
                    .filter(|(t, l)| *t >= since && moving(l))
                    .count()
                    < n
            })
            .map(|(id, _)| *id)
            .collect();
        if behind.is_empty() {
            return;
        }
        assert!(
            Instant::now() < until,
            "{what}: robots {behind:?} never drove\n{}",
            log()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// For each of `robots`, the time from `fault` to its first stop line
/// after it, checking that it was driving at the fault and that nothing
/// moved it after its stop until `end`.
fn stop_delays(
    robots: &[(u32, &Recorder)],
    fault: Instant,
    end: Instant,
    what: &str,
) -> Vec<(u32, Duration)> {
    robots
        .iter()
        .map(|(id, r)| {
            let lines = r.lines();
            let before = lines.iter().rev().find(|(t, _)| *t < fault);
            assert!(
                before.is_some_and(|(t, l)| moving(l) && fault - *t < Duration::from_millis(300)),
                "{what}: robot {id} was not driving at the fault: {before:?}"
            );
            let after: Vec<&(Instant, String)> = lines
                .iter()
                .filter(|(t, _)| *t >= fault && *t < end)
                .collect();
            let stop = after
                .iter()
                .position(|(_, l)| is_stop(l))
                .unwrap_or_else(|| panic!("{what}: robot {id} never stopped: {after:?}"));
            assert!(
                after[stop..].iter().all(|(_, l)| is_stop(l)),
                "{what}: robot {id} driven after its stop: {:?}",
                &after[stop..]
            );
            (*id, after[stop].0 - fault)
        })
        .collect()
}

/// One robot's failure leaves the others driving (each takes 10 moving
/// commands from 1 s after `since`) and the base station running.
async fn drive_on(
    others: &[(u32, &Recorder)],
    since: Instant,
    base: &mut Guard,
    log: &Path,
    what: &str,
) {
    let text = || std::fs::read_to_string(log).unwrap_or_default();
    until_driving(
        others,
        since + Duration::from_millis(1000),
        10,
        Duration::from_secs(10),
        what,
        &text,
    )
    .await;
    assert!(
        base.child.try_wait().expect("wait").is_none(),
        "{what}: the base station ended: {}",
        text()
    );
}

/// 1.5 s after `fault`: every one of `robots` stopped within the bound.
async fn stopped_after(robots: &[(u32, &Recorder)], fault: Instant, what: &str) {
    tokio::time::sleep_until((fault + Duration::from_millis(1500)).into()).await;
    let delays = stop_delays(robots, fault, Instant::now(), what);
    eprintln!("{what}: stopped after {delays:?}");
    for (id, d) in delays {
        assert!(
            d <= BOUND,
            "{what}: robot {id} stopped {d:?} after the fault (bound {BOUND:?})"
        );
    }
}

/// The rows in one system: robot 2's loop in the base station panics
/// (that robot stopped at once by its link, reported, the three others
/// driving on), robot 3's port fails (reported offline, the others driving
/// on), then the controller, the camera and the router are each killed
/// (SIGKILL), the controller and the camera restarted after theirs: every
/// robot stopped within 500 ms of each fault, by its agent's watchdog.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn a_panic_and_the_controller_camera_and_router_killed_leave_every_serial_robot_stopped() {
    let _serial = one_system_at_a_time();
    let speed = 4.0;
    let mut sys = System::start_with("fig5", Clock::Realtime, speed, false).expect("system starts");
    let dir = sys.dir.to_path_buf();
    let ids = [1u32, 2, 3, 4];
    let mut firmwares: Vec<(u32, Recorder)> = ids
        .iter()
        .map(|&id| (id, Recorder::answering(&dir.join(format!("robot{id}.tty")))))
        .collect();
    let session = sys.observer().await.expect("observer");
    let statuses = session
        .declare_subscriber(sys.keys().node_status(Role::Agent, "2"))
        .await
        .expect("subscribe");
    let three_alive = session
        .liveliness()
        .declare_subscriber(sys.keys().alive(Role::Agent, "3"))
        .await
        .expect("liveliness subscriber");
    // One base station for the four, robot 2's loop panicking after 100
    // commands.
    let agent = agent_commands(
        &scenario("fig5"),
        &sys.endpoint,
        &sys.namespace,
        speed,
        &dir,
    )
    .into_iter()
    .next()
    .expect("an agent");
    let mut args = agent.args.clone();
    let at = args.iter().position(|a| a == "--id").expect("--id");
    args[at] = "--ids".into();
    args[at + 1] = "1-4".into();
    let port = dir.join("robot{id}.tty").display().to_string();
    let extra: Vec<String> = [
        "--port",
        &port,
        "--protocol",
        "epuck",
        "--inject-panic",
        "2:100",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let args = with_driver(&args, "serial", &extra);
    let log = dir.join("base-station.log");
    let mut base = Guard::spawn("base-station", agent.program, &args, &log).expect("base station");
    let text = |log: &Path| std::fs::read_to_string(log).unwrap_or_default();

    // Robot 2's panic: stopped, reported, the others drive on.
    let robots: Vec<(u32, &Recorder)> = firmwares.iter().map(|(id, r)| (*id, r)).collect();
    let two = &firmwares[1].1;
    let until = Instant::now() + Duration::from_secs(60);
    let (last_move, stop) = loop {
        let lines = two.lines();
        let last = lines.iter().rposition(|(_, l)| moving(l));
        if let Some(i) = last {
            if let Some((t, _)) = lines[i..].iter().find(|(_, l)| is_stop(l)) {
                break (lines[i].0, *t);
            }
        }
        assert!(
            Instant::now() < until,
            "robot 2 never stopped: {lines:?}\n{}",
            text(&log)
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    let panic_delay = stop - last_move;
    eprintln!("robot 2's panic: stopped {panic_delay:?} after the last command it drove on");
    // Measured 10 to 22 ms alone (the link's stop as the task unwinds),
    // 124 ms once with the whole suite beside it; the watchdog would take
    // 250 ms and more.
    assert!(panic_delay <= Duration::from_millis(200), "{panic_delay:?}");
    let others: Vec<(u32, &Recorder)> = robots.iter().filter(|(id, _)| *id != 2).copied().collect();
    drive_on(&others, stop, &mut base, &log, "after robot 2's panic").await;
    assert!(
        two.lines()
            .iter()
            .filter(|(t, _)| *t > stop)
            .all(|(_, l)| is_stop(l)),
        "robot 2 driven after its panic: {:?}",
        two.lines()
    );
    // Its final status names the failure.
    let reported = loop {
        let sample = tokio::time::timeout(Duration::from_secs(5), statuses.recv_async())
            .await
            .expect("agent 2's final status")
            .expect("status");
        let s: NodeStatus = decode_sample(&sample).expect("status");
        if s.final_report {
            break s;
        }
    };
    assert!(
        reported
            .problem
            .as_deref()
            .is_some_and(|p| p.contains("panicked")),
        "{reported:?}"
    );

    // Robot 3's port fails (the pseudo-terminal closes and its path
    // goes): no software can reach that robot; its agent reports it
    // offline (its liveliness withdrawn) and the others drive on.
    let three = firmwares.remove(2).1;
    let fault = Instant::now();
    drop(three);
    let _ = std::fs::remove_file(dir.join("robot3.tty"));
    let offline = loop {
        let sample = tokio::time::timeout(Duration::from_secs(5), three_alive.recv_async())
            .await
            .unwrap_or_else(|_| panic!("robot 3 never reported offline\n{}", text(&log)))
            .expect("liveliness");
        if sample.kind() == zenoh::sample::SampleKind::Delete {
            break fault.elapsed();
        }
    };
    eprintln!("robot 3's port failing: offline {offline:?} after");
    assert!(offline <= BOUND, "{offline:?}");
    let others: Vec<(u32, &Recorder)> = firmwares
        .iter()
        .filter(|(id, _)| *id != 2)
        .map(|(id, r)| (*id, r))
        .collect();
    drive_on(
        &others,
        Instant::now(),
        &mut base,
        &log,
        "after robot 3's port failed",
    )
    .await;

    // The controller killed, then restarted.
    let fault = Instant::now();
    sys.controller
        .as_ref()
        .expect("controller")
        .signal(Signal::SIGKILL);
    stopped_after(&others, fault, "controller SIGKILL").await;
    let restart = Instant::now();
    sys.start_controller().expect("controller restarts");
    until_driving(
        &others,
        restart,
        10,
        Duration::from_secs(30),
        "after the controller's restart",
        &|| sys.log("world.log"),
    )
    .await;

    // The camera killed, then restarted.
    let fault = Instant::now();
    sys.camera.signal(Signal::SIGKILL);
    stopped_after(&others, fault, "camera SIGKILL").await;
    let restart = Instant::now();
    sys.restart_camera().expect("camera restarts");
    until_driving(
        &others,
        restart,
        10,
        Duration::from_secs(30),
        "after the camera's restart",
        &|| text(&log),
    )
    .await;

    // The router killed: nothing reaches anyone.
    let fault = Instant::now();
    sys.router.signal(Signal::SIGKILL);
    stopped_after(&others, fault, "router SIGKILL").await;

    // The base station ends with robot 2's failure, every robot stopped.
    base.signal(Signal::SIGTERM);
    let status = base
        .wait_for_exit(Duration::from_secs(10))
        .expect("base station exits");
    let text = text(&log);
    assert!(
        !status.success(),
        "{status}: a failed robot ends the base station in error\n{text}"
    );
    assert!(
        text.contains("robot 2") && text.contains("panicked"),
        "{text}"
    );
    // Robot 3 excepted: nothing reached it since its port failed.
    for (id, r) in &firmwares {
        let last = r.lines().last().map(|(_, l)| l.clone()).unwrap_or_default();
        assert!(is_stop(&last), "robot {id} left with {last:?}");
    }
    drop(statuses);
    let _ = session.close().await;
}

/// A simulated robot's agent whose loop panics: its sink's drop guard puts
/// the stop at once, before the world's own actuation timeout (500 ms)
/// would; the process ends in error.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn a_simulated_robot_whose_agent_panics_is_sent_its_stop() {
    let _lane = tests::short_processes();
    let dir = temp_dir("agent-panic");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("agent-panic");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (_actuations, seen) =
        tests::record_arrivals::<protocol::Actuation>(&session, keys.actuation(1)).await;
    let agent = agent_commands(&scenario("fig5"), &endpoint, &ns, 1.0, &dir)
        .into_iter()
        .find(|c| tests::agent_id(c) == 1)
        .expect("agent 1");
    let args = with_driver(
        &agent.args,
        "sim",
        &["--inject-panic".into(), "1:20".into()],
    );
    let log = dir.join("agent.log");
    let mut process = Guard::spawn("agent-1", agent.program, &args, &log).expect("agent");
    let sender = tests::send_commands(session.clone(), keys.clone(), vec![1], 0.1);
    let status = process
        .wait_for_exit(Duration::from_secs(30))
        .expect("the agent panics and exits");
    sender.abort();
    tokio::time::sleep(Duration::from_millis(100)).await;
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(!status.success(), "{status}\n{text}");
    assert!(text.contains("panicked"), "{text}");
    let seen = seen.lock().unwrap().clone();
    let last_moving = seen
        .iter()
        .rposition(|(_, a)| a.wheels != protocol::WheelSpeeds::STOP)
        .expect("it drove");
    let (last, stop) = (&seen[last_moving], seen.last().expect("seen"));
    assert_eq!(stop.1.wheels, protocol::WheelSpeeds::STOP, "{seen:?}");
    assert!(stop.1.sequence > last.1.sequence, "{seen:?}");
    let delay = stop.0 - last.0;
    eprintln!("the simulated robot's stop came {delay:?} after its last moving actuation");
    // Measured 6 to 17 ms; the world's own timeout would take 500.
    assert!(delay <= Duration::from_millis(100), "{delay:?}");
}
