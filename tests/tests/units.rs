//! Several cameras' control units and the robots' agents, over a real
//! router and the nodes' own processes:
//!
//! - one agent: the units' motion vectors (`robot/<id>/motion/<cam>`,
//!   published here as a unit would) are summed and drive its robot by
//!   the T-RO 2015 law, checked against the wheel speeds computed by hand;
//!   a vector on another camera's key moves nothing; when the units fall
//!   silent the watchdog stops the robot;
//! - one unit (`controller-node run --camera a`): frames of its camera
//!   (the virtual camera's projection of known poses) in, each robot's
//!   vector out, equal to the one computed here from the ground truth (the
//!   least-squares rotation on the floor, the vector turned into the
//!   robot's frame); nothing while the emergency stop is engaged.

use std::time::{Duration, Instant};

use protocol::{
    encode, Actuation, CameraPose, EmergencyStop, ImagePoints, Intrinsics, Keys, RobotPose,
    UnitMotion, WheelSpeeds,
};
use tests::{
    agent_commands, agent_id, client_args, client_connect, one_system_at_a_time, record_arrivals,
    scenario, start_router, temp_dir, unique, Guard,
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

/// The vectors of one unit seeing `poses` (world headings: a robot moves
/// along `heading + pi/2`) for the formation `template`, computed on the
/// floor: the rotation that best lays the template's centred points on
/// the robots' (atan2 of the summed cross and dot products), each place
/// the robots' centroid plus the turned template point, each vector
/// `place - robot` on the robot's own axes: ahead `(-sin h, cos h)`,
/// left `(-cos h, -sin h)`.
fn expected(poses: &[RobotPose], template: &[(u32, f64, f64)]) -> Vec<(u32, f64, f64)> {
    let n = poses.len() as f64;
    let c = |f: &dyn Fn(usize) -> f64| (0..poses.len()).map(f).sum::<f64>() / n;
    let (px, py) = (c(&|i| poses[i].x_m), c(&|i| poses[i].y_m));
    let (tx, ty) = (c(&|i| template[i].1), c(&|i| template[i].2));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, t) in poses.iter().zip(template) {
        let (qx, qy, ax, ay) = (p.x_m - px, p.y_m - py, t.1 - tx, t.2 - ty);
        dot += ax * qx + ay * qy;
        cross += ax * qy - ay * qx;
    }
    let (s, co) = cross.atan2(dot).sin_cos();
    poses
        .iter()
        .zip(template)
        .map(|(p, t)| {
            let (ax, ay) = (t.1 - tx, t.2 - ty);
            let (mx, my) = (px + co * ax - s * ay - p.x_m, py + s * ax + co * ay - p.y_m);
            let (hs, hc) = p.heading_rad.sin_cos();
            (p.id, -hs * mx + hc * my, -hc * mx - hs * my)
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn a_control_unit_sends_each_robot_it_sees_its_vector() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("unit-node");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("unit-node");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    // A camera 2.5 m above (0.5, 0.45), looking down, turned 0.3 rad.
    let (s, c) = 0.3f64.sin_cos();
    let pose = CameraPose {
        position_m: [0.5, 0.45, 2.5],
        world_to_camera: [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]],
    };
    let k = Intrinsics {
        focal_px: 800.0,
        principal_point: [640.0, 480.0],
        image_size: protocol::ImageSize::new(1280, 960),
        radial_k1: 0.0,
    };
    let landmarks = [
        (100, [0.0, 0.0]),
        (101, [1.0, 0.0]),
        (102, [1.0, 1.0]),
        (103, [0.0, 1.0]),
    ];
    let mut camera = camera_node::virtual_camera::VirtualCamera::new(Default::default(), 1);
    let template = [(1, 0.3, 0.3), (2, 0.7, 0.3), (3, 0.5, 0.65)];
    let at = |id: u32, x: f64, y: f64, h: f64| RobotPose {
        id,
        x_m: x,
        y_m: y,
        heading_rad: h,
    };
    let target: Vec<RobotPose> = template
        .iter()
        .map(|&(id, x, y)| at(id, x, y, 0.0))
        .collect();
    std::fs::write(
        dir.join("target.json"),
        serde_json::to_string(&camera.observe(&pose, &k, &target, &landmarks)).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.join("unit.toml"),
        "[rectification]\nmode = \"landmarks\"\nlandmark_ids = [100, 101, 102, 103]\nsize_m = [1.0, 1.0]\n",
    )
    .unwrap();
    let (_vectors, vectors) =
        record_arrivals::<UnitMotion>(&session, format!("{ns}/robot/*/motion/a")).await;
    let mut args: Vec<String> = ["run", "--camera", "a", "--target"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.push(dir.join("target.json").display().to_string());
    args.push("--settings".into());
    args.push(dir.join("unit.toml").display().to_string());
    args.extend(client_args(&endpoint, &ns));
    let log = dir.join("unit.log");
    let _unit = Guard::spawn("unit-a", "controller-node", &args, &log).expect("the unit");
    let now = [
        at(1, 0.25, 0.5, 0.4),
        at(2, 0.6, 0.2, -2.0),
        at(3, 0.7, 0.75, 2.9),
    ];
    let want = expected(&now, &template);
    let frames = |from: u64, to: u64| {
        let (session, keys) = (session.clone(), keys.clone());
        let mut camera = camera.clone();
        async move {
            for frame in from..to {
                let p = ImagePoints {
                    camera_id: "a".into(),
                    frame,
                    capture_time_s: std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap()
                        .as_secs_f64(),
                    observations: camera.observe(&pose, &k, &now, &landmarks),
                };
                session
                    .put(keys.camera_points("a"), encode(&p))
                    .await
                    .expect("put");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    };
    let start = Instant::now();
    let mut next = 0;
    while vectors.lock().unwrap().len() < 3 * 5 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no vectors: {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        frames(next, next + 5).await;
        next += 5;
    }
    for (id, ahead, left) in &want {
        let got = vectors
            .lock()
            .unwrap()
            .iter()
            .rev()
            .find(|(_, m)| m.robot_id == *id)
            .map(|(_, m)| m.clone())
            .expect("a vector for every robot");
        assert_eq!(got.camera_id, "a");
        assert!((got.valid_for_s - 0.5).abs() < 1e-12);
        assert!(
            (got.ahead_m - ahead).abs() < 1e-9 && (got.left_m - left).abs() < 1e-9,
            "robot {id}: got ({}, {}), want ({ahead}, {left})",
            got.ahead_m,
            got.left_m
        );
    }
    // The emergency stop: no vectors while it is engaged.
    let stop = EmergencyStop {
        engaged: true,
        stamp_s: 0.0,
        reason: "test".into(),
    };
    session
        .put(keys.estop(), encode(&stop))
        .await
        .expect("put the stop");
    tokio::time::sleep(Duration::from_millis(200)).await;
    let stopped_at = Instant::now();
    frames(next, next + 10).await;
    let after = vectors
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _)| *t >= stopped_at)
        .count();
    assert_eq!(after, 0, "vectors sent under the emergency stop");
}
