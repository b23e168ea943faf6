//! Distributed benchmarks (a bench binary: `cargo bench -p tests`; needs the
//! release binaries, `cargo build --release --bins`).
//!
//! (a) Latency from a camera frame's publication to the reception of the
//!     last of the six robots' commands, through a real `controller-node`
//!     process and a router, p50/p99; against a bare Zenoh ping-pong through
//!     the same router measured in the same run.
//! (b) Lockstep control cycles per second over processes (`rendezvous up`)
//!     for N = 6 and N = 100 robots, against the in-process runner.

use std::time::{Duration, Instant};

use anyhow::{anyhow, Context, Result};
use camera_node::{VirtualCamera, VirtualCameraConfig};
use protocol::transport::{
    block_on, command_publisher, data_publisher, ConnectArgs, Delivery, Mode,
};
use protocol::{encode, ImagePoints, Keys};
use sim_world::simulation::Simulation;
use system::nodes::{Clock, Launch, NodeFiles, NodeRole, NodeSettings};
use system::target::{marker, target_image};
use system::{run_local, Scenario};
use tests::{binaries, client_connect, connection, scenario, temp_dir, unique, Guard};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

async fn latency() -> Result<()> {
    let dir = temp_dir("bench");
    let endpoint = format!("unixsock-stream/{}", dir.join("router.sock").display());
    let namespace = format!("bench/{}", unique("latency"));
    let keys = Keys::new(&namespace)?;
    let router = ConnectArgs {
        mode: Some(Mode::Router),
        listen: vec![endpoint.clone()],
        ..ConnectArgs::default()
    }
    .open()
    .await?;
    let client = || client_connect(&endpoint, &namespace);
    let session = client().open().await?;
    let echo = client().open().await?;

    // The controller process on fig6's target, real time, as `up` starts it.
    let scn = scenario("fig6");
    let settings = NodeSettings::from_scenario(&scn)?;
    let files = NodeFiles::in_dir(&dir);
    settings.write_files(&files, &target_image(&scn)?)?;
    let launch = Launch {
        clock: Clock::Realtime,
        speed: 1.0,
        connection: connection(&endpoint, &namespace),
    };
    let command = settings
        .commands(&files, &launch, &[NodeRole::Controller])
        .pop()
        .ok_or_else(|| anyhow!("no controller command"))?;
    let _controller = Guard::spawn(
        "controller",
        command.program,
        &command.args,
        &dir.join("controller.log"),
    )?;

    // One frame of fig6 at t = 0, as the virtual camera sees it.
    let mut sim = Simulation::new(&scn.world_setup()?)?;
    let frame = sim.take_frame().ok_or_else(|| anyhow!("no frame"))?;
    let mut cam = VirtualCamera::new(
        VirtualCameraConfig {
            marker: marker(&scn),
            ..Default::default()
        },
        1,
    );
    let observations = cam.observe(
        &frame.camera,
        &frame.intrinsics,
        sim.poses(),
        sim.landmarks(),
    );
    let points = data_publisher(&session, keys.camera_points("bench"), Delivery::Latest).await?;
    let commands = session
        .declare_subscriber(format!("{namespace}/robot/*/cmd_vel"))
        .await
        .map_err(|e| anyhow!("{e}"))?;

    // Ping-pong baseline through the same router.
    let ping = command_publisher(&session, format!("{namespace}/ping"), Delivery::Latest).await?;
    let pong_sub = session
        .declare_subscriber(format!("{namespace}/pong"))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let echo_sub = echo
        .declare_subscriber(format!("{namespace}/ping"))
        .await
        .map_err(|e| anyhow!("{e}"))?;
    let pong = command_publisher(&echo, format!("{namespace}/pong"), Delivery::Latest).await?;
    let echo_task = tokio::spawn(async move {
        while let Ok(s) = echo_sub.recv_async().await {
            if pong.put(s.payload().clone()).await.is_err() {
                break;
            }
        }
    });
    tokio::time::sleep(Duration::from_secs(2)).await;

    let rounds = 1000;
    let mut frame_lat = Vec::with_capacity(rounds);
    let mut ping_lat = Vec::with_capacity(rounds);
    let mut lost = 0;
    for k in 0..rounds + 50 {
        let msg = ImagePoints {
            camera_id: "bench".into(),
            frame: k as u64,
            capture_time_s: 0.0,
            observations: observations.clone(),
        };
        let t0 = Instant::now();
        points.put(encode(&msg)).await.map_err(|e| anyhow!("{e}"))?;
        let mut got = 0;
        // Real-time commands drop on congestion: a frame whose six commands
        // are not all in within 200 ms counts as lost.
        let until = tokio::time::Instant::now() + Duration::from_millis(200);
        while got < 6 {
            match tokio::time::timeout_at(until, commands.recv_async()).await {
                Ok(Ok(s)) => {
                    let c: protocol::VelocityCommand = protocol::transport::decode_sample(&s)?;
                    if c.frame == k as u64 {
                        got += 1;
                    }
                }
                Ok(Err(e)) => return Err(anyhow!("{e}")),
                Err(_) => break,
            }
        }
        if got < 6 {
            lost += 1;
            continue;
        }
        let frame_time = t0.elapsed().as_secs_f64() * 1e6;
        let t1 = Instant::now();
        ping.put(vec![0u8; 64]).await.map_err(|e| anyhow!("{e}"))?;
        tokio::time::timeout(Duration::from_secs(5), pong_sub.recv_async())
            .await
            .context("pong")?
            .map_err(|e| anyhow!("{e}"))?;
        let ping_time = t1.elapsed().as_secs_f64() * 1e6;
        if k >= 50 {
            frame_lat.push(frame_time);
            ping_lat.push(ping_time);
        }
    }
    let (f50, f99) = (
        percentile(&mut frame_lat, 0.5),
        percentile(&mut frame_lat, 0.99),
    );
    let (p50, p99) = (
        percentile(&mut ping_lat, 0.5),
        percentile(&mut ping_lat, 0.99),
    );
    println!("latency frame -> last of 6 commands: p50 {f50:.0} us, p99 {f99:.0} us");
    println!("bare ping-pong through the router:  p50 {p50:.0} us, p99 {p99:.0} us");
    println!(
        "ratio p50 {:.2}, p99 {:.2}; frames with a command lost: {lost} of {}",
        f50 / p50,
        f99 / p99,
        rounds + 50
    );
    echo_task.abort();
    let _ = session.close().await;
    let _ = echo.close().await;
    let _ = router.close().await;
    Ok(())
}

fn many_robots(n: usize) -> Scenario {
    let ids: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    let text = format!(
        r#"
name = "bench-{n}"
duration_s = 20.0
dt_s = 0.01
seed = 1
[robots]
ids = [{}]
random = {{ area = [[0.5, 0.5], [19.5, 19.5]], min_spacing_m = 0.5 }}
[target]
shape = "circle"
size_m = 15.0
centre = [10.0, 10.0]
[landmarks]
size_m = [20.0, 20.0]
[camera]
fps = 10.0
motion = {{ kind = "static", position = [10.0, 9.0, 30.0] }}
aim = {{ kind = "look-at", point = [10.0, 10.0, 0.0] }}
intrinsics = {{ focal_mm = 4.0 }}
[convergence]
stop_when_converged = false
"#,
        ids.join(", ")
    );
    Scenario::parse(&text).expect("bench scenario")
}

fn cycles(scn: &Scenario, file: &std::path::Path) -> Result<()> {
    std::fs::write(file, toml::to_string(scn)?)?;
    let started = Instant::now();
    let local = run_local(scn)?;
    let local_rate = local.summary.cycles as f64 / started.elapsed().as_secs_f64();
    let runs = temp_dir("bench-runs");
    let args = vec![
        "up".into(),
        file.display().to_string(),
        "--runs-dir".into(),
        runs.display().to_string(),
        "--timeout-s".into(),
        "600".into(),
    ];
    let mut up = Guard::spawn("rendezvous", "rendezvous", &args, &runs.join("up.log"))?;
    up.wait_for_exit(Duration::from_secs(900))?;
    let dir = std::fs::read_dir(&runs)?
        .flatten()
        .map(|e| e.path())
        .find(|p| p.is_dir())
        .ok_or_else(|| anyhow!("no run dir"))?;
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
    let frames = summary["frames"].as_f64().unwrap_or(f64::NAN);
    // From the first frame to the end: the nodes' start-up is not a cycle.
    let wall = summary["loop_wall_time_s"].as_f64().unwrap_or(f64::NAN);
    let rate = frames / wall;
    println!(
        "N = {:4}: lockstep over processes {rate:8.0} cycles/s ({frames} frames in {wall:.2} s), in-process {local_rate:9.0} cycles/s, ratio {:.4}",
        scn.robots.ids.len(),
        rate / local_rate
    );
    Ok(())
}

fn main() -> Result<()> {
    let _ = binaries();
    block_on(latency())?;
    let dir = temp_dir("bench-scenarios");
    let mut fig6 = scenario("fig6");
    fig6.convergence.stop_when_converged = false;
    fig6.duration_s = 60.0;
    cycles(&fig6, &dir.join("fig6.toml"))?;
    cycles(&many_robots(100), &dir.join("n100.toml"))?;
    Ok(())
}
