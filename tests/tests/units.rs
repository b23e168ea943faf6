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
//!   robot's frame); nothing while the emergency stop is engaged;
//! - two routers, a unit on each, one robot driven by their sum; the
//!   camera graph as `rendezvous nodes --cameras` reports it;
//! - the shipped two-camera scenarios as `rendezvous up` runs them, each
//!   camera and unit its own process, against the ground truth; in
//!   lockstep across two routers, against the in-process run;
//! - a unit's process killed: the robots only it drove stop.

use std::path::Path;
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
        scale_refs: vec![],
        neighbours: vec![],
    }
}

/// A Khepera III's wheel speeds (base 0.0884 m, radius 0.0205 m) for
/// `(v, omega)`: `(v -+ omega 0.0442) / 0.0205`.
fn khepera_wheels(v: f64, omega: f64) -> WheelSpeeds {
    WheelSpeeds {
        left_radps: (v - omega * 0.0442) / 0.0205,
        right_radps: (v + omega * 0.0442) / 0.0205,
    }
}

/// Both wheels within `tol` rad/s.
fn close(a: &WheelSpeeds, b: &WheelSpeeds, tol: f64) -> bool {
    (a.left_radps - b.left_radps).abs() < tol && (a.right_radps - b.right_radps).abs() < tol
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
    let want = khepera_wheels(0.1 * 0.02f64.sqrt(), std::f64::consts::FRAC_PI_4);
    let near = |w: &WheelSpeeds| close(w, &want, 1e-9);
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

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

fn at(id: u32, x: f64, y: f64, heading_rad: f64) -> RobotPose {
    RobotPose {
        id,
        x_m: x,
        y_m: y,
        heading_rad,
    }
}

/// One camera of a test: looking straight down, turned about the
/// vertical, 800 px focal length, 1280 x 960; its own four landmarks.
struct View {
    id: &'static str,
    pose: CameraPose,
    k: Intrinsics,
    landmarks: Vec<(u32, [f64; 2])>,
    camera: camera_node::virtual_camera::VirtualCamera,
}

impl View {
    /// Camera `id` at `position`, turned `turn`; landmarks `first` to
    /// `first` + 3 on a 1 m square with its corner `c0` at `origin`,
    /// counter-clockwise seen from above.
    fn new(id: &'static str, position: [f64; 3], turn: f64, first: u32, origin: [f64; 2]) -> Self {
        let (s, c) = turn.sin_cos();
        let [x, y] = origin;
        View {
            id,
            pose: CameraPose {
                position_m: position,
                // diag(1, -1, -1) Rz(turn)^T, rows.
                world_to_camera: [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]],
            },
            k: Intrinsics {
                focal_px: 800.0,
                principal_point: [640.0, 480.0],
                image_size: protocol::ImageSize::new(1280, 960),
                radial_k1: 0.0,
            },
            landmarks: vec![
                (first, [x, y]),
                (first + 1, [x + 1.0, y]),
                (first + 2, [x + 1.0, y + 1.0]),
                (first + 3, [x, y + 1.0]),
            ],
            camera: camera_node::virtual_camera::VirtualCamera::new(Default::default(), 1),
        }
    }

    /// Its unit's files in `dir` (the formation `template` as this camera
    /// sees it, the settings with its landmarks, 1 m square) and command
    /// line, a client of `endpoint` in `ns`.
    fn unit_args(
        &mut self,
        dir: &Path,
        template: &[(u32, f64, f64)],
        endpoint: &str,
        ns: &str,
    ) -> Vec<String> {
        let poses: Vec<RobotPose> = template
            .iter()
            .map(|&(id, x, y)| at(id, x, y, 0.0))
            .collect();
        let target = dir.join(format!("target-{}.json", self.id));
        let obs = self
            .camera
            .observe(&self.pose, &self.k, &poses, &self.landmarks);
        std::fs::write(&target, serde_json::to_string(&obs).unwrap()).unwrap();
        let settings = dir.join(format!("unit-{}.toml", self.id));
        let ids: Vec<String> = self.landmarks.iter().map(|l| l.0.to_string()).collect();
        std::fs::write(
            &settings,
            format!(
                "[rectification]\nmode = \"landmarks\"\nlandmark_ids = [{}]\nsize_m = [1.0, 1.0]\n",
                ids.join(", ")
            ),
        )
        .unwrap();
        let mut args: Vec<String> = vec!["run".into(), "--camera".into(), self.id.into()];
        args.extend(["--target".into(), target.display().to_string()]);
        args.extend(["--settings".into(), settings.display().to_string()]);
        args.extend(client_args(endpoint, ns));
        args
    }

    /// Its frame number `frame` of the robots `poses`, stamped now.
    fn frame(&mut self, frame: u64, poses: &[RobotPose]) -> ImagePoints {
        ImagePoints {
            camera_id: self.id.into(),
            frame,
            capture_time_s: unix_now(),
            observations: self
                .camera
                .observe(&self.pose, &self.k, poses, &self.landmarks),
        }
    }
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
    let mut view = View::new("a", [0.5, 0.45, 2.5], 0.3, 100, [0.0, 0.0]);
    let template = [(1, 0.3, 0.3), (2, 0.7, 0.3), (3, 0.5, 0.65)];
    let (_vectors, vectors) =
        record_arrivals::<UnitMotion>(&session, format!("{ns}/robot/*/motion/a")).await;
    let args = view.unit_args(&dir, &template, &endpoint, &ns);
    let log = dir.join("unit.log");
    let _unit = Guard::spawn("unit-a", "controller-node", &args, &log).expect("the unit");
    let now = [
        at(1, 0.25, 0.5, 0.4),
        at(2, 0.6, 0.2, -2.0),
        at(3, 0.7, 0.75, 2.9),
    ];
    let want = expected(&now, &template);
    let mut next = 0;
    let mut frames = async |view: &mut View, n: u64| {
        for _ in 0..n {
            let p = view.frame(next, &now);
            next += 1;
            session
                .put(keys.camera_points("a"), encode(&p))
                .await
                .expect("put");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    let start = Instant::now();
    while vectors.lock().unwrap().len() < 3 * 5 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no vectors: {}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        frames(&mut view, 5).await;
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
    frames(&mut view, 10).await;
    let after = vectors
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _)| *t >= stopped_at)
        .count();
    assert_eq!(after, 0, "vectors sent under the emergency stop");
}

/// Two machines, one camera each (T-RO 2015's first case, S1 = {1, 2, 3},
/// S2 = {2, 3, 4}): the laptop's router on 127.0.0.1 with camera a's unit
/// and robot 2's agent, a drone's router on 127.0.0.2 (`rendezvous router
/// --connect`, joining the laptop's) with camera b's frames and unit.
/// Robot 2, seen by both, is driven by the sum of the two units' vectors
/// (b's crossing the routers' link), each computed here from the ground
/// truth of its own view: by the law with the agent's default gains, its
/// wheels turn as computed here.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn two_routers_two_units_one_robot_driven_by_their_sum() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("two-routers");
    let (_routers, laptop, drone) = two_routers(&dir);
    let ns = unique("two-routers");
    let keys = Keys::new(&ns).expect("keys");
    let on_laptop = client_connect(&laptop, &ns).open().await.expect("laptop");
    let on_drone = client_connect(&drone, &ns).open().await.expect("drone");
    let square = [
        (1, 0.35, 0.35),
        (2, 0.65, 0.35),
        (3, 0.65, 0.65),
        (4, 0.35, 0.65),
    ];
    let mut a = View::new("a", [0.4, 0.45, 2.5], 0.0, 100, [0.0, 0.0]);
    let mut b = View::new("b", [0.6, 0.55, 2.2], 0.7, 200, [0.1, 0.1]);
    let unit_a = a.unit_args(&dir, &square, &laptop, &ns);
    let unit_b = b.unit_args(&dir, &square, &drone, &ns);
    let _ua = Guard::spawn(
        "unit-a",
        "controller-node",
        &unit_a,
        &dir.join("unit-a.log"),
    )
    .expect("unit a");
    let _ub = Guard::spawn(
        "unit-b",
        "controller-node",
        &unit_b,
        &dir.join("unit-b.log"),
    )
    .expect("unit b");
    let scn = scenario("fig5");
    let agents = agent_commands(&scn, &laptop, &ns, 1.0, &dir);
    let agent = agents.iter().find(|c| agent_id(c) == 2).expect("agent 2");
    let log = dir.join("agent-2.log");
    let _agent = Guard::spawn("agent-2", "robot-agent", &agent.args, &log).expect("agent 2");
    let (_act, actuation) = record_arrivals::<Actuation>(&on_laptop, keys.actuation(2)).await;
    let (_vec, vectors) = record_arrivals::<UnitMotion>(&on_laptop, keys.all_unit_motions(2)).await;
    // Near the square, so that the law stays under fig5's 3 cm/s.
    let now = [
        at(1, 0.33, 0.38, 0.3),
        at(2, 0.7, 0.33, 2.0),
        at(3, 0.62, 0.68, -1.0),
        at(4, 0.36, 0.6, 2.5),
    ];
    let in_view = |ids: [u32; 3]| -> (Vec<RobotPose>, Vec<(u32, f64, f64)>) {
        (
            now.iter()
                .filter(|p| ids.contains(&p.id))
                .copied()
                .collect(),
            square
                .iter()
                .filter(|t| ids.contains(&t.0))
                .copied()
                .collect(),
        )
    };
    let ((pa, ta), (pb, tb)) = (in_view([1, 2, 3]), in_view([2, 3, 4]));
    let of_2 = |v: Vec<(u32, f64, f64)>| v.into_iter().find(|m| m.0 == 2).unwrap();
    let (ma, mb) = (of_2(expected(&pa, &ta)), of_2(expected(&pb, &tb)));
    let (ahead, left) = (ma.1 + mb.1, ma.2 + mb.2);
    // The law (k_v = 0.1, k_w = 1): forwards when the sum is ahead, else
    // backwards, turning toward it or away; a Khepera III's wheels.
    let alpha = left.atan2(ahead);
    let (sign, alpha_d) = match alpha.abs() <= std::f64::consts::FRAC_PI_2 {
        true => (1.0, 0.0),
        false => (-1.0, std::f64::consts::PI * alpha.signum()),
    };
    let (v, omega) = (0.1 * sign * ahead.hypot(left), alpha - alpha_d);
    assert!(v.abs() < 0.03, "{v}");
    let want = khepera_wheels(v, omega);
    let near = |w: &WheelSpeeds| close(w, &want, 1e-6);
    // Each camera's next frame, through its own router, then 50 ms.
    let mut frame = 0;
    let mut next_frame = async |a: &mut View, b: &mut View| {
        let (fa, fb) = (a.frame(frame, &pa), b.frame(frame, &pb));
        frame += 1;
        on_laptop
            .put(keys.camera_points("a"), encode(&fa))
            .await
            .expect("put a");
        on_drone
            .put(keys.camera_points("b"), encode(&fb))
            .await
            .expect("put b");
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    let start = Instant::now();
    while actuation
        .lock()
        .unwrap()
        .iter()
        .filter(|(_, x)| near(&x.wheels))
        .count()
        < 10
    {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "robot 2 not driven by the sum {want:?}: last {:?}, vectors {:?}\n{}",
            actuation.lock().unwrap().last(),
            vectors
                .lock()
                .unwrap()
                .iter()
                .rev()
                .take(2)
                .collect::<Vec<_>>(),
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        next_frame(&mut a, &mut b).await;
    }
    // Both units' vectors reached the laptop, each as computed here.
    for (camera, m) in [("a", ma), ("b", mb)] {
        let got = vectors
            .lock()
            .unwrap()
            .iter()
            .rev()
            .find(|(_, x)| x.camera_id == camera)
            .map(|(_, x)| x.clone())
            .expect("a vector of each unit");
        assert!(
            (got.ahead_m - m.1).abs() < 1e-9 && (got.left_m - m.2).abs() < 1e-9,
            "unit {camera}: {got:?}, want {m:?}"
        );
    }
    // `rendezvous nodes --cameras`, on the drone's router: both units'
    // latest views and the graph, by hand: S1 = {1, 2, 3} and S2 = {2, 3,
    // 4} make one link sharing robots 2 and 3 (a tree, exactly two
    // shared, no robot in three views) and cover the team.
    let args: Vec<String> = [
        "nodes",
        "--cameras",
        "--team",
        "1,2,3,4",
        "--wait-ms",
        "1500",
        "--mode",
        "client",
        "--connect",
        &drone,
        "--namespace",
        &ns,
    ]
    .map(String::from)
    .to_vec();
    let nodes = tokio::task::spawn_blocking(move || {
        tests::run_to_end("rendezvous", &args, Duration::from_secs(20))
    });
    while !nodes.is_finished() {
        next_frame(&mut a, &mut b).await;
    }
    let listed = nodes.await.expect("rendezvous nodes --cameras");
    let row = |camera: &str| -> Vec<String> {
        let line = listed
            .lines()
            .find(|l| l.split_whitespace().next() == Some(camera))
            .unwrap_or_else(|| panic!("no row for camera {camera}:\n{listed}"));
        line.split_whitespace().map(String::from).collect()
    };
    // camera, frame, V_j, then the seen and the driven robots.
    assert_eq!(row("a")[3..], ["1", "2", "3", "1", "2", "3"], "{listed}");
    assert_eq!(row("b")[3..], ["2", "3", "4", "2", "3", "4"], "{listed}");
    for line in [
        "link a - b: shares 2 3",
        "connected: yes",
        "covered: yes (team 1 2 3 4: --team)",
        "tree: yes",
        "exactly two shared: yes",
        "no robot in three views: yes",
    ] {
        assert!(listed.lines().any(|l| l == line), "{line:?} in\n{listed}");
    }
}

/// The shipped two-camera scenarios (T-RO 2015's first case: 4 robots, a
/// fixed and a hand-held camera, each seeing part of the floor, one unit
/// each; to a square and to a T) as `rendezvous up` runs them, every camera and unit its own
/// process: the team reaches its formation by the ground truth (every
/// pairwise distance against the template's, an independent measure: no
/// fit), without a contact; and, read back from the run's recording, each
/// unit drove only robots its camera had in its image at that frame (the
/// world's ground truth projected through that camera's own view).
#[test]
fn two_cameras_with_partial_views_bring_the_team_to_a_square_and_a_t_over_processes() {
    let _serial = one_system_at_a_time();
    for name in ["two-cameras", "two-cameras-t"] {
        two_camera_run(name);
    }
}

/// One run of [`two_cameras_with_partial_views_bring_the_team_to_a_square_and_a_t_over_processes`].
fn two_camera_run(name: &str) {
    use protocol::camera_model::project;
    use protocol::{decode, WorldState};
    let runs = temp_dir("runs");
    let summary = tests::run_up(
        &tests::scenario_path(name),
        &runs,
        &["--clock", "realtime", "--speed", "3", "--timeout-s", "150"],
        Duration::from_secs(200),
    );
    let f = |k: &str| summary[k].as_f64().unwrap_or(f64::NAN);
    assert_eq!(
        summary["converged"],
        serde_json::Value::Bool(true),
        "{summary}"
    );
    assert!(f("final_formation_error_percent") < 0.5, "{summary}");
    assert_eq!(summary["collisions"], 0, "{summary}");
    // Pairwise distances against the template's.
    let scn = scenario(name);
    let target = scn.target_poses();
    let end: Vec<(f64, f64)> = target
        .iter()
        .map(|t| {
            let p = summary["final_poses"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["id"] == t.id)
                .expect("every robot's final pose");
            (p["x_m"].as_f64().unwrap(), p["y_m"].as_f64().unwrap())
        })
        .collect();
    let mut worst = 0.0f64;
    for i in 0..target.len() {
        for j in i + 1..target.len() {
            let want = (target[i].x_m - target[j].x_m).hypot(target[i].y_m - target[j].y_m);
            let got = (end[i].0 - end[j].0).hypot(end[i].1 - end[j].1);
            worst = worst.max((got - want).abs());
        }
    }
    eprintln!(
        "{name}: worst pairwise distance error {:.2} mm",
        worst * 1e3
    );
    assert!(worst < 0.005, "{worst} m");
    // The camera graph at the end, from the units' own views
    // (`unit/<cam>/status`), against the ground truth's: the final poses
    // projected through each camera's last view.
    let cams = &summary["cameras"];
    assert_eq!(cams["connected"], true, "{cams}");
    assert_eq!(cams["covered"], true, "{cams}");
    // The two views together cover the floor. But the hand-held camera's
    // wander takes one of its landmarks out of its image for a few
    // frames (6 of them in-process); its unit can place nobody then and
    // says so (a view that drove nobody), so the robots only it sees are
    // uncovered for those views: 13 of 1,131 measured. The overlap may
    // also hold fewer than two robots for a while (29 of 1,133 views
    // once): the run says so, and goes on.
    let uncovered = cams["uncovered_views"].as_u64().unwrap_or(u64::MAX);
    assert!(uncovered <= 30, "{cams}");
    eprintln!(
        "{name}: camera graph not connected in {} of {} views, a robot uncovered in {uncovered}",
        cams["disconnected"], cams["views"]
    );
    assert!(cams["views"].as_u64().unwrap_or(0) > 100, "{cams}");
    assert!(cams["cost_m2"].as_f64().unwrap_or(1.0) < 1e-4, "{cams}");
    // Each unit's vectors against what its camera could see.
    let nodes = &summary["nodes"];
    for unit in ["controller-left", "controller-right"] {
        let sent = nodes[unit]["counters"]["sent"].as_u64().unwrap_or(0);
        assert!(sent > 100, "{unit} sent {sent} vectors");
    }
    let dir = tests::run_dir(&runs);
    // The figure panels of several cameras, drawn from the recording: V(t)
    // ends where the summary's does (under 1e-4 m^2, from a start of
    // at least the formation's scale) and the graph's last row shares the
    // robots both units' last views (the summary's `seen`) hold.
    let csv = |name: &str| std::fs::read_to_string(dir.join("figures").join(name)).expect(name);
    let v = csv("h-lyapunov.csv");
    let column = |text: &str, row: usize, col: usize| -> String {
        text.lines()
            .nth(row)
            .expect("a row")
            .split(',')
            .nth(col)
            .expect("a column")
            .to_string()
    };
    let rows = v.lines().count() - 1;
    assert!(rows > 100, "{rows} rows of V(t)");
    let (v0, v_end): (f64, f64) = (
        column(&v, 1, 1).parse().expect("V"),
        column(&v, rows, 1).parse().expect("V"),
    );
    eprintln!("{name}: V from {v0:.3e} to {v_end:.3e} m^2 over {rows} views");
    assert!(v_end < 1e-4 && v0 > 1e3 * v_end, "V {v0} -> {v_end}");
    let graph = csv("i-camera-graph.csv");
    assert_eq!(
        graph.lines().next(),
        Some("t_s,connected,covered,shared_left_right")
    );
    let last = graph.lines().count() - 1;
    let seen =
        |id: &str| -> Vec<u32> { serde_json::from_value(cams["seen"][id].clone()).expect("ids") };
    let shared = seen("left")
        .iter()
        .filter(|r| seen("right").contains(r))
        .count();
    assert_eq!(column(&graph, last, 3), shared.to_string(), "{cams}");
    assert_eq!(column(&graph, last, 1), "true");
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let mut states: std::collections::BTreeMap<u64, WorldState> = Default::default();
    let mut motions: Vec<UnitMotion> = Vec::new();
    // Each camera's frames (raw) and the view's annotations and images of
    // them (Foxglove's topics: the world's first camera on `/camera/...`,
    // the other on `/camera/right/...`).
    let mut frames: std::collections::BTreeMap<(String, u64), Vec<u32>> = Default::default();
    let mut annotated: std::collections::BTreeMap<(String, u64), Vec<u32>> = Default::default();
    let mut images: std::collections::BTreeMap<String, usize> = Default::default();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP") {
        let m = m.expect("a whole recording");
        let topic = m.channel.topic.as_str();
        let camera = match topic {
            "/camera/annotations" | "/camera/image" => Some("left"),
            "/camera/right/annotations" | "/camera/right/image" => Some("right"),
            _ => None,
        };
        if let Some(camera) = camera {
            use crate::foxglove::{circles, decode_proto, descriptor, field, metadata, text};
            let schema = m.channel.schema.as_ref().expect("a schema");
            let d = decode_proto(&descriptor(&schema.data, &schema.name), &m.data);
            if topic.ends_with("/image") {
                let frame = if camera == "left" {
                    "camera"
                } else {
                    "camera/right"
                };
                assert_eq!(text(field(&d, "frame_id")), frame, "{topic}");
                *images.entry(camera.to_string()).or_default() += 1;
            } else {
                let frame: u64 = metadata(&d)["frame"].parse().expect("a frame");
                let robots: Vec<u32> = circles(&d)
                    .into_keys()
                    .filter(|(k, _)| k == "robot")
                    .map(|(_, id)| id.parse().expect("an id"))
                    .collect::<std::collections::BTreeSet<u32>>()
                    .into_iter()
                    .collect();
                annotated.insert((camera.to_string(), frame), robots);
            }
            continue;
        }
        let Some(key) = topic.strip_prefix("raw/") else {
            continue;
        };
        if let Some(camera) = key
            .strip_prefix("camera/")
            .and_then(|k| k.strip_suffix("/points"))
        {
            let p: protocol::ImagePoints = decode(&m.data).expect("image points");
            let mut robots: Vec<u32> = p.observations.robots.iter().map(|r| r.id).collect();
            robots.sort_unstable();
            frames.insert((camera.to_string(), p.frame), robots);
            continue;
        }
        if key == "world/state" {
            let w: WorldState = decode(&m.data).expect("a world state");
            states.insert(w.tick, w);
        } else if key.starts_with("robot/") && key.contains("/motion/") {
            motions.push(decode(&m.data).expect("a motion vector"));
        }
    }
    // Every frame of each camera annotated on that camera's own topic,
    // with the robots of that frame; each camera's images drawn on its own.
    assert_eq!(annotated, frames, "each camera's annotations, by frame");
    assert!(frames.keys().any(|(c, _)| c == "right") && frames.len() > 200);
    for camera in ["left", "right"] {
        assert!(images.get(camera).is_some_and(|n| *n > 10), "{images:?}");
    }
    let h = scn.marker.height_m;
    let mut checked = std::collections::BTreeMap::<(String, u32), usize>::new();
    for v in &motions {
        let Some(w) = states.get(&v.frame) else {
            continue;
        };
        let own = w.seen_by(&v.camera_id).expect("a camera of the world");
        let r = w
            .robots
            .iter()
            .find(|r| r.pose.id == v.robot_id)
            .expect("a robot of the world");
        assert!(
            project(&own.camera, &own.intrinsics, [r.pose.x_m, r.pose.y_m, h]).is_some(),
            "frame {}: camera {} drove robot {}, outside its image",
            v.frame,
            v.camera_id,
            v.robot_id
        );
        *checked
            .entry((v.camera_id.clone(), v.robot_id))
            .or_default() += 1;
    }
    eprintln!("vectors checked against their camera's image: {checked:?}");
    // The units' last views are what their cameras saw of the final poses.
    let last = states.values().next_back().expect("a world state");
    for id in ["left", "right"] {
        let own = last.seen_by(id).expect("a camera of the world");
        let want: Vec<u32> = summary["final_poses"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| {
                let (x, y) = (p["x_m"].as_f64().unwrap(), p["y_m"].as_f64().unwrap());
                project(&own.camera, &own.intrinsics, [x, y, h]).is_some()
            })
            .map(|p| p["id"].as_u64().unwrap() as u32)
            .collect();
        let got: Vec<u32> = serde_json::from_value(cams["seen"][id].clone()).expect("ids");
        assert_eq!(got, want, "camera {id}: {cams}");
    }
    assert!(checked.values().sum::<usize>() > 500, "{checked:?}");
    // At the start the left camera sees {1, 2, 3} and the right {2, 3, 4}:
    // both drove their shared robots.
    for key in [("left", 2), ("left", 3), ("right", 2), ("right", 3)] {
        assert!(
            checked.contains_key(&(key.0.to_string(), key.1)),
            "{key:?}: {checked:?}"
        );
    }
}

/// The paper's first case in lockstep across two routers, as two machines
/// would run it: the laptop's router on 127.0.0.1 with the world and the
/// four agents (`rendezvous up --only world,agents`), the drone's router
/// on 127.0.0.2, joined to the laptop's, with both cameras and both
/// control units (`--only camera,controller`). Every frame's points stay
/// on the drone's side; the world's state, the units' vectors and views
/// cross the routers. Each agent answers a frame once both units' views
/// of it came, so the run ends exactly where the in-process run
/// (`system::run_local`, the same node steps in one process) ends: the
/// same final poses, bit for bit, and the same camera graph over the run.
#[test]
fn two_cameras_across_two_routers_in_lockstep_end_where_the_in_process_run_ends() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("two-routers-lockstep");
    let (_routers, laptop, drone) = two_routers(&dir);
    let ns = format!("test/{}", unique("two-routers-lockstep"));
    let up = |name: &str, endpoint: &str, only: &str| {
        let runs = dir.join(name);
        std::fs::create_dir_all(&runs).expect("runs dir");
        let args: Vec<String> = [
            "up",
            tests::scenario_path("two-cameras").to_str().expect("utf-8"),
            "--clock",
            "lockstep",
            "--only",
            only,
            "--connect",
            endpoint,
            "--namespace",
            &ns,
            "--runs-dir",
            runs.to_str().expect("utf-8"),
            "--no-record",
            "--timeout-s",
            "240",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let log = runs.join("up.log");
        (
            Guard::spawn(name, "rendezvous", &args, &log).expect(name),
            runs,
        )
    };
    let (mut cameras, cameras_runs) = up("drone", &drone, "camera,controller");
    let (mut world, world_runs) = up("laptop", &laptop, "world,agents");
    let status = world
        .wait_for_exit(Duration::from_secs(300))
        .expect("the laptop's run ends");
    let log = std::fs::read_to_string(world_runs.join("up.log")).unwrap_or_default();
    assert!(status.success(), "{status}; {log}");
    let status = cameras
        .wait_for_exit(Duration::from_secs(60))
        .expect("the drone's run ends when the world leaves");
    let log = std::fs::read_to_string(cameras_runs.join("up.log")).unwrap_or_default();
    assert!(status.success(), "{status}; {log}");
    let distributed = tests::read_summary(&world_runs);
    let local = system::run_local(&scenario("two-cameras")).expect("runs");
    let truth = &local.summary.ground_truth;
    assert_eq!(distributed["converged"], true, "{distributed}");
    assert_eq!(
        distributed["lockstep_timeouts"].as_u64(),
        Some(0),
        "a frame went unanswered: {distributed}"
    );
    let poses: Vec<RobotPose> =
        serde_json::from_value(distributed["final_poses"].clone()).expect("poses");
    assert_eq!(poses, truth.final_poses, "{distributed}");
    assert_eq!(
        distributed["sim_time_s"].as_f64(),
        Some(truth.sim_time_s),
        "{distributed}"
    );
    assert_eq!(distributed["collisions"], 0, "{distributed}");
    // The units' views over the run, as the drone's launcher watched them
    // (it runs the units), against the in-process run's.
    let drone_summary = tests::read_summary(&cameras_runs);
    let cams = &drone_summary["cameras"];
    let want = local.cameras.expect("several cameras");
    assert_eq!(cams["views"].as_u64(), Some(want.views), "{cams}");
    // Not connected: counted after each view as it arrives, and the two
    // units' views of a frame may reach the launcher in either order.
    let disconnected = cams["disconnected"].as_u64().unwrap_or(u64::MAX);
    assert!(
        disconnected.abs_diff(want.disconnected) <= 4,
        "{disconnected} views not connected, in-process {}: {cams}",
        want.disconnected
    );
    assert_eq!(
        cams["seen"],
        serde_json::to_value(&want.seen).expect("json")
    );
    eprintln!(
        "two routers, lockstep: converged at {} s, as in-process; {} views, {} not connected ({disconnected} as the launcher counted them)",
        truth.convergence_time_s.unwrap_or(f64::NAN),
        want.views,
        want.disconnected
    );
}

/// A laptop's router on 127.0.0.1 and a drone's on 127.0.0.2 joined to
/// it (`rendezvous router --connect`), as two machines of a lab would run
/// them: the routers (kept while they are needed) and their endpoints.
fn two_routers(dir: &Path) -> ([Guard; 2], String, String) {
    let (port_a, port_b) = (tests::free_port(), tests::free_port());
    let (laptop, drone) = (
        format!("tcp/127.0.0.1:{port_a}"),
        format!("tcp/127.0.0.2:{port_b}"),
    );
    let router = |name: &str, extra: &[&str]| {
        let mut args = vec!["router".to_string()];
        args.extend(extra.iter().map(|s| s.to_string()));
        Guard::spawn(name, "rendezvous", &args, &dir.join(format!("{name}.log"))).expect(name)
    };
    let on_laptop = router("router-laptop", &["--listen", &laptop]);
    tests::wait_for_port(port_a, Duration::from_secs(20)).expect("the laptop's router");
    let on_drone = router("router-drone", &["--listen", &drone, "--connect", &laptop]);
    let until = Instant::now() + Duration::from_secs(20);
    while std::net::TcpStream::connect(("127.0.0.2", port_b)).is_err() {
        assert!(Instant::now() < until, "the drone's router never listened");
        std::thread::sleep(Duration::from_millis(20));
    }
    ([on_laptop, on_drone], laptop, drone)
}

/// A unit's process killed (SIGKILL) in the middle of the paper's first
/// case (`two-cameras.toml` in real time, every node its own process):
/// robot 4, which only the right camera sees, stops within the bound (its
/// last vectors run out and its agent's watchdog fires: the unit sends
/// nothing on its way out), and stays stopped; robot 1, which only the
/// left camera sees, keeps being driven by its unit. Measured: robot 4
/// stopped 236-259 ms after the kill over four runs, the cores loaded by
/// a CI run (bound 600 ms).
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn a_units_process_killed_stops_the_robots_only_it_drove() {
    use system::nodes::{Clock, Launch, NodeFiles, NodeRole, NodeSettings};
    let _serial = one_system_at_a_time();
    let dir = temp_dir("unit-killed");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = format!("test/{}", unique("unit-killed"));
    let keys = Keys::new(&ns).expect("keys");
    let scn = scenario("two-cameras");
    let settings = NodeSettings::from_scenario(&scn).expect("settings");
    let files = NodeFiles::in_dir(&dir);
    settings
        .write_files(&files, &system::target::target_image(&scn).expect("target"))
        .expect("files");
    let launch = Launch {
        clock: Clock::Realtime,
        speed: 1.0,
        connection: tests::connection(&endpoint, &ns),
    };
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (_s4, robot4) = record_arrivals::<Actuation>(&session, keys.actuation(4)).await;
    let (_s1, robot1) = record_arrivals::<Actuation>(&session, keys.actuation(1)).await;
    let (mut nodes, mut right) = (Vec::new(), None);
    for c in settings.commands(&files, &launch, &NodeRole::ALL) {
        let log = dir.join(format!("{}.log", c.name));
        let g = Guard::spawn(&c.name, c.program, &c.args, &log).expect("a node starts");
        match c.name.as_str() {
            "unit-right" => right = Some(g),
            _ => nodes.push(g),
        }
    }
    let right = right.expect("the right camera's unit");
    let moving = |a: &Actuation| a.wheels != WheelSpeeds::STOP;
    // Robot 4 driven for a second.
    let until = Instant::now() + Duration::from_secs(60);
    let driven_since = loop {
        let first = robot4
            .lock()
            .unwrap()
            .iter()
            .find(|(_, a)| moving(a))
            .map(|(t, _)| *t);
        if let Some(t) = first {
            break t;
        }
        assert!(Instant::now() < until, "robot 4 was never driven");
        tokio::time::sleep(Duration::from_millis(20)).await;
    };
    tokio::time::sleep_until((driven_since + Duration::from_secs(1)).into()).await;
    right.signal(nix::sys::signal::Signal::SIGKILL);
    let fault = Instant::now();
    tokio::time::sleep(Duration::from_millis(2000)).await;
    let end = Instant::now();
    let seen4: Vec<(Instant, Actuation)> = robot4.lock().unwrap().clone();
    let before = seen4.iter().rev().find(|(t, _)| *t < fault);
    assert!(
        before.is_some_and(|(t, a)| moving(a) && fault - *t < Duration::from_millis(300)),
        "robot 4 was not driving at the kill: {before:?}"
    );
    let after: Vec<&(Instant, Actuation)> = seen4
        .iter()
        .filter(|(t, _)| *t >= fault && *t < end)
        .collect();
    let stop = after
        .iter()
        .position(|(_, a)| !moving(a))
        .unwrap_or_else(|| {
            panic!(
                "robot 4 never stopped: {} actuations after the kill",
                after.len()
            )
        });
    assert!(
        after[stop..].iter().all(|(_, a)| !moving(a)),
        "robot 4 was driven after its stop"
    );
    let delay = after[stop].0 - fault;
    eprintln!("robot 4 stopped {delay:?} after its unit was killed");
    assert!(delay <= Duration::from_millis(600), "{delay:?}");
    // The left unit drives on: robot 1 still moving in the last second.
    let late = robot1
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, a)| *t > fault + Duration::from_secs(1) && moving(a))
        .count();
    assert!(
        late > 10,
        "robot 1 was not driven after the kill: {late} moving actuations"
    );
    drop(nodes);
    let _ = session.close().await;
}

/// The scale-free units over processes (`scenarios/two-cameras-scale-free.toml`,
/// TCST 2019): `rendezvous up` in lockstep starts each unit with
/// `--scale-free` and a settings file without the landmarks' size, the
/// agents rescale the units' vectors by the distances on the wire
/// (`UnitMotion.scale_refs`), and the run ends exactly where the
/// in-process run ends: the same final poses, bit for bit, the shape
/// reached at a size of its own.
#[test]
fn scale_free_units_over_processes_end_where_the_in_process_run_ends() {
    let _serial = one_system_at_a_time();
    let runs = temp_dir("scale-free");
    let dir = tests::up_to_end(
        &tests::scenario_path("two-cameras-scale-free"),
        &runs,
        &["--clock", "lockstep", "--no-record", "--timeout-s", "240"],
    );
    let distributed = tests::summary_of(&dir);
    let commands = std::fs::read_to_string(dir.join("commands.txt")).expect("commands.txt");
    assert_eq!(commands.matches("--scale-free").count(), 2, "{commands}");
    let local = system::run_local(&scenario("two-cameras-scale-free")).expect("runs");
    let truth = &local.summary.ground_truth;
    assert!(truth.converged, "{truth:?}");
    assert_eq!(distributed["converged"], true, "{distributed}");
    assert_eq!(
        distributed["lockstep_timeouts"].as_u64(),
        Some(0),
        "{distributed}"
    );
    let poses: Vec<RobotPose> =
        serde_json::from_value(distributed["final_poses"].clone()).expect("poses");
    assert_eq!(poses, truth.final_poses, "{distributed}");
    assert_eq!(distributed["sim_time_s"].as_f64(), Some(truth.sim_time_s));
    let shape = distributed["final_formation_error_percent"]
        .as_f64()
        .expect("a number");
    let distances = distributed["final_distance_error_percent"]
        .as_f64()
        .expect("a number");
    eprintln!(
        "scale-free over processes: converged at {} s, {shape:.3} % of shape, {distances:.1} % off the template's distances",
        truth.convergence_time_s.unwrap_or(f64::NAN)
    );
    assert!(shape < 0.5 && distances > 10.0, "{distributed}");
}
