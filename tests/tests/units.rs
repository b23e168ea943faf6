//! Several cameras' control units and one robot's agent, over a real
//! router and the agent's own process: the units' motion vectors
//! (`robot/<id>/motion/<cam>`, published here as a unit would) are summed
//! by the agent and drive its robot by the T-RO 2015 law, checked
//! against the wheel speeds computed by hand; a vector on another
//! camera's key moves nothing; when the units fall silent the watchdog
//! stops the robot.

use std::time::{Duration, Instant};

use protocol::{encode, Actuation, Keys, UnitMotion, WheelSpeeds};
use tests::{
    agent_commands, agent_id, client_connect, one_system_at_a_time, record_arrivals, scenario,
    start_router, temp_dir, unique, Guard,
};

/// `(ahead, left)` metres from camera `camera`'s unit to robot 1, stamped
/// with the UNIX clock now, valid 0.3 s.
fn vector(camera: &str, frame: u64, ahead: f64, left: f64) -> UnitMotion {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    UnitMotion {
        robot_id: 1,
        frame,
        stamp_s: now,
        valid_for_s: 0.3,
        ahead_m: ahead,
        left_m: left,
        camera_id: camera.into(),
        neighbour_px: vec![],
    }
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn an_agent_drives_by_the_sum_of_the_units_vectors_and_stops_without_them() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("units");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("units");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (_actuation, actuation) = record_arrivals::<Actuation>(&session, keys.actuation(1)).await;
    let scn = scenario("fig5");
    let agents = agent_commands(&scn, &endpoint, &ns, 1.0, &dir);
    let agent = agents.iter().find(|c| agent_id(c) == 1).expect("agent 1");
    let log = dir.join("agent-1.log");
    let _agent = Guard::spawn("agent-1", "robot-agent", &agent.args, &log).expect("agent 1");
    // Two units, 20 frames a second: camera a sees robot 1 0.1 m ahead,
    // camera b 0.1 m to its left; and a forger on camera c's key that
    // names camera a (dropped: it would double a's vector).
    let units = {
        let (session, keys) = (session.clone(), keys.clone());
        tokio::spawn(async move {
            for frame in 0.. {
                for (key, m) in [
                    ("a", vector("a", frame, 0.1, 0.0)),
                    ("b", vector("b", frame, 0.0, 0.1)),
                    ("c", vector("a", frame, 5.0, 0.0)),
                ] {
                    session
                        .put(keys.unit_motion(1, key), encode(&m))
                        .await
                        .expect("put");
                }
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
    };
    // By hand, with the agent's default gains k_v = 0.1, k_w = 1: the sum
    // (0.1, 0.1) is rho = 0.14142 at 45 degrees: v = 0.014142 m/s (under
    // fig5's 0.03 cap), omega = pi/4; a Khepera III's wheels (base 0.0884
    // m, radius 0.0205 m) turn at (v -+ omega 0.0442) / 0.0205.
    let (v, omega) = (0.1 * 0.02f64.sqrt(), std::f64::consts::FRAC_PI_4);
    let want = WheelSpeeds {
        left_radps: (v - omega * 0.0442) / 0.0205,
        right_radps: (v + omega * 0.0442) / 0.0205,
    };
    let near = |w: &WheelSpeeds| {
        (w.left_radps - want.left_radps).abs() < 1e-9
            && (w.right_radps - want.right_radps).abs() < 1e-9
    };
    let start = Instant::now();
    loop {
        let driven = actuation
            .lock()
            .unwrap()
            .iter()
            .filter(|(_, a)| near(&a.wheels))
            .count();
        if driven >= 25 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "not driven by the sum ({want:?}): {:?}\n{}",
            actuation.lock().unwrap().last(),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Once driven, only the sum or a stop between two frames' vectors:
    // never the forged one.
    let first = actuation
        .lock()
        .unwrap()
        .iter()
        .find(|(_, a)| near(&a.wheels))
        .map(|(t, _)| *t)
        .unwrap();
    let other: Vec<WheelSpeeds> = actuation
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, a)| *t >= first && !near(&a.wheels) && a.wheels != WheelSpeeds::STOP)
        .map(|(_, a)| a.wheels)
        .collect();
    assert!(other.is_empty(), "{other:?}");
    units.abort();
    let _ = units.await;
    let silent = Instant::now();
    let stopped = loop {
        let stop = actuation
            .lock()
            .unwrap()
            .iter()
            .filter(|(t, _)| *t >= silent)
            .find(|(_, a)| a.wheels == WheelSpeeds::STOP)
            .map(|(t, _)| t.duration_since(silent));
        if let Some(s) = stop {
            break s;
        }
        assert!(silent.elapsed() < Duration::from_secs(5), "never stopped");
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    eprintln!("units silent: robot stopped after {stopped:?}");
    // The 250 ms watchdog from the last vector (at most 50 ms before the
    // silence) and a 20 ms tick: 217 ms measured.
    assert!(stopped < Duration::from_millis(450), "{stopped:?}");
    // And it stays stopped.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let since = silent + stopped;
    assert!(actuation
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _)| *t > since)
        .all(|(_, a)| a.wheels == WheelSpeeds::STOP));
}
