//! The camera path over processes (OpenCV build): the fig5 scenario with
//! the rendered camera converges through real image processing, and a
//! real capture node reading an MJPEG stream that disappears reports the
//! loss, the robots stop through their watchdogs, and everything resumes
//! when the stream is back.
#![cfg(feature = "opencv")]

use protocol::transport::ZenohContext;
use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use opencv::core::Vector;
use opencv::imgcodecs;
use opencv::prelude::VectorToVec;
use protocol::transport::decode_sample;
use protocol::{Keys, NodeStatus, WorldState};
use serde_json::Value;
use system::nodes::{Clock, Launch, NodeFiles, NodeRole, NodeSettings};
use tests::{
    binaries, client_connect, connection, lockstep_systems, one_system_at_a_time, scenario,
    scenario_path, start_router, temp_dir, unique, Guard,
};

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// The release binaries must be the OpenCV build.
fn opencv_binaries() {
    let ok = std::process::Command::new(binaries().join("rendezvous"))
        .args(["render", "--help"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok,
        "the release binaries lack OpenCV: run `cargo build --release --bins --all-features` first"
    );
}

/// `program ARGS` to its end (at most 5 minutes: a rendered run in one
/// process takes about 20 s), its standard output.
fn run(program: &str, args: &[String]) -> String {
    tests::run_to_end(program, args, Duration::from_secs(300))
}

#[test]
fn rendered_fig5_converges_over_processes() {
    let _lockstep = lockstep_systems();
    opencv_binaries();
    let runs = temp_dir("runs");
    let summary: Value = tests::run_up(
        &scenario_path("fig5-rendered"),
        &runs,
        &["--timeout-s", "300"],
        Duration::from_secs(400),
    );
    let dir = tests::run_dir(&runs);
    assert_eq!(summary["converged"], Value::Bool(true), "{summary}");
    let err = summary["final_formation_error_percent"].as_f64().unwrap();
    assert!(err < 0.5, "formation error {err} %");
    // The camera detected every frame the world sent, through OpenCV.
    let camera = &summary["nodes"]["camera-cam0"];
    let frames = summary["frames"].as_u64().unwrap();
    assert_eq!(
        camera["detail"]["camera"]["frames_detected"].as_u64(),
        Some(frames),
        "{camera}"
    );
    assert_eq!(camera["counters"]["sent"].as_u64(), Some(frames));
    assert!(
        camera["detail"]["camera"]["markers"].as_u64().unwrap() > 7 * frames,
        "{camera}"
    );
    assert!(dir.join("target.png").exists() && dir.join("camera.toml").exists());
    // Lockstep over processes ends exactly where the in-process rendered
    // run ends (same frames, same detector, same controller).
    let local: Value = serde_json::from_str(&run(
        "rendezvous",
        &["local".into(), s(&scenario_path("fig5-rendered"))],
    ))
    .unwrap();
    for key in [
        "final_formation_error_percent",
        "convergence_time_s",
        "final_poses",
    ] {
        assert_eq!(local[key], summary[key], "{key}");
    }
    eprintln!(
        "rendered fig5: {err:.3} % formation error, converged at {} s, detection {} us/frame",
        summary["convergence_time_s"], camera["detail"]["camera"]["detect_us_mean"]
    );
}

/// The hand-held experiment through image processing: the target photo
/// from an 8 mm camera above, the run through a wandering 4.8 mm camera,
/// frames blurred, noisy and with changing light; in one process
/// (`rendezvous local`), against the world's ground truth.
#[test]
fn hand_held_rendered_with_a_target_from_another_camera_converges() {
    let _lockstep = lockstep_systems();
    opencv_binaries();
    let out = run(
        "rendezvous",
        &["local".into(), s(&scenario_path("hand-held-rendered"))],
    );
    let summary: Value = serde_json::from_str(&out).unwrap();
    assert_eq!(summary["converged"], Value::Bool(true), "{summary}");
    let err = summary["final_formation_error_percent"].as_f64().unwrap();
    let heading = summary["final_heading_error_deg"].as_f64().unwrap();
    assert!(err < 0.5 && heading < 2.0, "{err} %, {heading} deg");
    eprintln!(
        "hand-held rendered: {err:.3} % formation error, {heading:.2} deg, {} frames with a missed marker",
        summary["frames_with_missed_markers"]
    );
}

/// Several cameras through image processing (`two-cameras-rendered.toml`,
/// T-RO 2015's first case): each camera's frames rendered from its own
/// view and detected with OpenCV, every landmark in its image reported
/// (its own four and the other camera's), each unit rectifying by its own
/// four; the target a rendered photo from high above. In one process
/// (`rendezvous local`), against the world's ground truth: converged
/// under 0.5 % with no contact, the camera graph connected and covered at
/// the end. Over processes in lockstep (a camera node per camera, each
/// rendering its own view) it ends where the in-process run ends, bit for
/// bit.
#[test]
fn two_rendered_cameras_with_partial_views_converge_in_process_and_over_processes() {
    let _lockstep = lockstep_systems();
    opencv_binaries();
    let name = "two-cameras-rendered";
    let local: Value = serde_json::from_str(&run(
        "rendezvous",
        &["local".into(), s(&scenario_path(name))],
    ))
    .unwrap();
    assert_eq!(local["converged"], Value::Bool(true), "{local}");
    let err = local["final_formation_error_percent"].as_f64().unwrap();
    assert!(err < 0.5, "{err} %");
    assert_eq!(local["collisions"], 0, "{local}");
    let cams = &local["cameras"];
    assert_eq!(
        (&cams["connected"], &cams["covered"]),
        (&Value::Bool(true), &Value::Bool(true)),
        "{cams}"
    );
    let missed = local["missed_markers"].as_u64().unwrap_or(u64::MAX);
    eprintln!(
        "{name} in one process: {err:.3} % at {} s, {} frames with a missed marker ({missed} markers), {} of {} views not connected",
        local["convergence_time_s"], local["frames_with_missed_markers"], cams["disconnected"], cams["views"]
    );
    let runs = temp_dir("runs");
    let summary: Value = tests::run_up(
        &scenario_path(name),
        &runs,
        &["--timeout-s", "300"],
        Duration::from_secs(400),
    );
    for key in [
        "convergence_time_s",
        "final_formation_error_percent",
        "final_poses",
    ] {
        assert_eq!(local[key], summary[key], "{key}");
    }
    // Each camera's node rendered and detected every frame the world sent.
    let frames = summary["frames"].as_u64().unwrap();
    for id in ["left", "right"] {
        let camera = &summary["nodes"][format!("camera-{id}").as_str()];
        assert_eq!(
            camera["detail"]["camera"]["frames_detected"].as_u64(),
            Some(frames),
            "{camera}"
        );
        // At least its own four landmarks and two robots a frame.
        assert!(
            camera["detail"]["camera"]["markers"].as_u64().unwrap() >= 6 * frames,
            "{camera}"
        );
    }
    let dir = tests::run_dir(&runs);
    assert!(dir.join("target.png").exists());
    let camera_toml = std::fs::read_to_string(dir.join("camera.toml")).unwrap();
    assert!(
        camera_toml.contains("more_ids = [110, 111, 112, 113]"),
        "{camera_toml}"
    );
}

/// An MJPEG-over-HTTP camera (what phone camera apps and many IP cameras
/// serve) that can be switched off and on again on the same port.
struct MjpegServer {
    port: u16,
    jpeg: Arc<Vec<u8>>,
    on: Arc<AtomicBool>,
    clients: Arc<Mutex<Vec<TcpStream>>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MjpegServer {
    fn start(jpeg: Vec<u8>) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().unwrap().port();
        let mut s = Self {
            port,
            jpeg: Arc::new(jpeg),
            on: Arc::new(AtomicBool::new(false)),
            clients: Arc::new(Mutex::new(Vec::new())),
            thread: None,
        };
        s.serve(listener);
        s
    }

    fn serve(&mut self, listener: TcpListener) {
        self.on.store(true, Ordering::SeqCst);
        listener.set_nonblocking(true).unwrap();
        let (on, jpeg, clients) = (self.on.clone(), self.jpeg.clone(), self.clients.clone());
        self.thread = Some(std::thread::spawn(move || {
            while on.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((mut c, _)) => {
                        c.set_nonblocking(false).unwrap();
                        clients.lock().unwrap().push(c.try_clone().unwrap());
                        let (on, jpeg) = (on.clone(), jpeg.clone());
                        std::thread::spawn(move || {
                            let mut req = [0u8; 2048];
                            let _ = c.read(&mut req);
                            let _ = c.write_all(
                                b"HTTP/1.0 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n\r\n",
                            );
                            while on.load(Ordering::SeqCst) {
                                let head = format!(
                                    "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: {}\r\n\r\n",
                                    jpeg.len()
                                );
                                if c.write_all(head.as_bytes()).is_err()
                                    || c.write_all(&jpeg).is_err()
                                    || c.write_all(b"\r\n").is_err()
                                {
                                    break;
                                }
                                std::thread::sleep(Duration::from_millis(50));
                            }
                        });
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(10)),
                }
            }
        }));
    }

    /// Unplugs the camera: closes every connection and the listener.
    fn stop(&mut self) {
        self.on.store(false, Ordering::SeqCst);
        for c in self.clients.lock().unwrap().drain(..) {
            let _ = c.shutdown(Shutdown::Both);
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    /// Plugs it back in on the same port.
    fn restart(&mut self) {
        let until = Instant::now() + Duration::from_secs(10);
        let listener = loop {
            match TcpListener::bind(("127.0.0.1", self.port)) {
                Ok(l) => break l,
                Err(e) if Instant::now() < until => {
                    eprintln!("rebind: {e}");
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => panic!("cannot rebind port {}: {e}", self.port),
            }
        };
        self.serve(listener);
    }
}

impl Drop for MjpegServer {
    fn drop(&mut self) {
        self.stop();
    }
}

async fn next<T: protocol::codec::Message>(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    limit: Duration,
) -> Result<T> {
    let sample = tokio::time::timeout(limit, sub.recv_async())
        .await
        .map_err(|_| anyhow!("nothing within {limit:?}"))?
        .zenoh_context("zenoh")?;
    Ok(decode_sample(&sample)?)
}

/// A capture camera whose stream disappears mid-run: the node reports
/// `camera lost` and keeps trying; no points means no commands, so every
/// robot stops through its watchdog (world ground truth); when the stream
/// is back the node says so and the robots move again.
#[tokio::test(flavor = "multi_thread")]
// Each test has its own runtime; holding the serialising lock across awaits
// only makes the other process tests wait, which is its purpose.
#[allow(clippy::await_holding_lock)]
async fn a_lost_camera_is_reported_and_the_robots_stop() {
    let _serial = one_system_at_a_time();
    opencv_binaries();
    let dir = temp_dir("lost-camera");
    let name = "fig5-rendered";
    let scn = scenario(name);
    // The camera shows the robots at their start poses (a still scene: the
    // controller keeps commanding them towards the target).
    let start_png = dir.join("start.png");
    run(
        "rendezvous",
        &[
            "render".into(),
            s(&scenario_path(name)),
            "--out".into(),
            s(&start_png),
        ],
    );
    let frame = imgcodecs::imread(&start_png, imgcodecs::IMREAD_COLOR).unwrap();
    let mut jpeg = Vector::<u8>::new();
    imgcodecs::imencode(".jpg", &frame, &mut jpeg, &Vector::new()).unwrap();
    // The target from a rendered photo, through `rendezvous target capture`.
    let camera_toml = dir.join("camera.toml");
    std::fs::write(&camera_toml, system::nodes::camera_file(&scn)).unwrap();
    let target_png = dir.join("target.png");
    run(
        "rendezvous",
        &[
            "render".into(),
            s(&scenario_path(name)),
            "--target".into(),
            "--out".into(),
            s(&target_png),
        ],
    );
    // The world, controller and agents as `rendezvous up` starts them in
    // real time; the target file is the captured photo's.
    let settings = NodeSettings::from_scenario(&scn).unwrap();
    let files = NodeFiles::in_dir(&dir);
    settings
        .write_files(&files, &system::target::target_image(&scn).unwrap())
        .unwrap();
    run(
        "rendezvous",
        &[
            "target".into(),
            "capture".into(),
            "--image".into(),
            s(&target_png),
            "--camera-config".into(),
            s(&camera_toml),
            "--robots".into(),
            "1,2,3,4".into(),
            "--out".into(),
            s(&files.target),
        ],
    );

    let mut server = MjpegServer::start(jpeg.to_vec());
    let url = format!("http://127.0.0.1:{}/video.mjpg", server.port);

    let namespace = format!("test/{}", unique("lost-camera"));
    let (_router, endpoint) = start_router(&dir).expect("router");
    let launch = Launch {
        clock: Clock::Realtime,
        speed: 1.0,
        connection: connection(&endpoint, &namespace),
    };
    let _nodes: Vec<Guard> = settings
        .commands(
            &files,
            &launch,
            &[NodeRole::World, NodeRole::Controller, NodeRole::Agents],
        )
        .iter()
        .map(|c| {
            Guard::spawn(
                &c.name,
                c.program,
                &c.args,
                &dir.join(format!("{}.log", c.name)),
            )
            .unwrap()
        })
        .collect();
    // The real camera's capture node, not a scenario node: its own command line.
    let mut camera_args = vec![
        "capture".into(),
        "--source".into(),
        url,
        "--camera-config".into(),
        s(&camera_toml),
        "--retry-ms".into(),
        "200".into(),
    ];
    camera_args.extend(launch.connection.args("camera"));
    let _camera = Guard::spawn(
        "camera",
        "camera-node",
        &camera_args,
        &dir.join("camera.log"),
    )
    .unwrap();
    let log = |n: &str| std::fs::read_to_string(dir.join(n)).unwrap_or_default();

    let session = client_connect(&endpoint, &namespace)
        .open()
        .await
        .expect("observer");
    let keys = Keys::new(&namespace).unwrap();
    let states = session
        .declare_subscriber(keys.world_state())
        .await
        .unwrap();
    let status = session
        .declare_subscriber(keys.node_status(protocol::Role::Camera, "cam0"))
        .await
        .unwrap();

    let moving = |w: &WorldState| w.robots.iter().any(|r| r.linear_mps.abs() > 0.005);
    let still = |w: &WorldState| {
        w.robots
            .iter()
            .all(|r| r.linear_mps == 0.0 && r.angular_radps == 0.0)
    };
    // The robots move on what the camera sees.
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let w: WorldState = next(&states, Duration::from_secs(30))
            .await
            .expect("world runs");
        if moving(&w) {
            break;
        }
        assert!(
            Instant::now() < until,
            "robots never moved; camera: {}\ncontroller: {}",
            log("camera.log"),
            log("controller.log")
        );
    }

    // Unplug the camera.
    server.stop();
    let lost_at = Instant::now();
    let stopped_after = loop {
        let w: WorldState = next(&states, Duration::from_secs(5))
            .await
            .expect("world runs");
        if still(&w) {
            break lost_at.elapsed();
        }
        assert!(
            lost_at.elapsed() < Duration::from_secs(5),
            "robots still moving 5 s after the camera was lost; {}",
            log("camera.log")
        );
    };
    // Read-failure detection + 250 ms watchdog + 20 ms tick + a 100 ms
    // world frame + transport slack.
    assert!(
        stopped_after < Duration::from_millis(1000),
        "robots stopped {stopped_after:?} after the camera was lost"
    );
    eprintln!("robots stopped {stopped_after:?} after the camera stream was cut");
    // The camera node reports the loss.
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        let st: NodeStatus = next(&status, Duration::from_secs(5))
            .await
            .expect("camera status");
        if st
            .problem
            .as_deref()
            .is_some_and(|p| p.contains("camera lost"))
        {
            let protocol::NodeDetail::Camera(detail) = st.detail else {
                panic!("a camera status with another detail: {st:?}");
            };
            assert!(detail.camera_lost >= 1, "{st:?}");
            break;
        }
        assert!(
            Instant::now() < until,
            "no camera-lost report; {}",
            log("camera.log")
        );
    }
    // And the robots stay stopped while it is gone.
    let quiet_until = Instant::now() + Duration::from_millis(800);
    while Instant::now() < quiet_until {
        let w: WorldState = next(&states, Duration::from_secs(5))
            .await
            .expect("world runs");
        assert!(still(&w), "a robot moved without a camera");
    }

    // Plug it back in: the node reconnects by itself, the robots move again.
    server.restart();
    let back = Instant::now();
    let until = back + Duration::from_secs(20);
    let mut cleared = false;
    let mut moved = false;
    while !(cleared && moved) {
        tokio::select! {
            st = next::<NodeStatus>(&status, Duration::from_secs(5)) => {
                if let Ok(st) = st { cleared |= st.problem.is_none(); }
            }
            w = next::<WorldState>(&states, Duration::from_secs(5)) => {
                moved |= moving(&w.expect("world runs"));
            }
        }
        assert!(
            Instant::now() < until,
            "after reconnecting: problem cleared {cleared}, moving {moved}; {}",
            log("camera.log")
        );
    }
    eprintln!(
        "camera back and robots moving {:?} after the stream returned",
        back.elapsed()
    );
    let _ = session.close().await;
}
