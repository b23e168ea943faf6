//! Distributed benchmarks (a bench binary: `cargo bench -p tests`; needs the
//! release binaries, `cargo build --release --bins`).
//!
//! (a) Latency from a camera frame's publication to the reception of the
//!     last of the six robots' commands, through a real `controller-node`
//!     process and a router, p50/p99; against a bare Zenoh ping-pong through
//!     the same router measured in the same run.
//!     The same latency through plain TCP and through TLS with mutual TLS
//!     and the lab's access control (`rendezvous lab init`), on loopback.
//! (b) Lockstep control cycles per second over processes (`rendezvous up`)
//!     for N = 6 (plain, `--secure`, and unrecorded with and without
//!     `--peer-links`) and N = 100 robots, against the
//!     in-process runner; each with one agent process per robot and with
//!     one base station (`robot-agent --ids`).
//! (c) Real time, 100 and 200 robots in one base station, a frame every 1/30 s:
//!     frame to the last of the 100 commands, p50/p99, commands dropped.
//! (e) `cameras`: lockstep cycles per second over processes of the
//!     40-robot, five-drone scenario (`five-cameras-grid.toml`: the world,
//!     five camera nodes, five control units, 40 agents), unrecorded and
//!     recorded, against the in-process runner.
//! (d) `foxglove`: what watching costs. fig6 in lockstep (60 s) unrecorded
//!     and recorded with the Foxglove channels, alternating; fig5-rendered
//!     likewise (its camera's JPEG frames included); fig6 with the live
//!     view (`up --view`) without and with a WebSocket client subscribed to
//!     every channel: cycles/s of the run, messages and bytes per second
//!     served.

use protocol::transport::ZenohContext;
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

/// The router a latency run goes through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    /// A unix socket (what `rendezvous up` uses on one machine).
    Unix,
    /// Plain TCP on loopback.
    Tcp,
    /// TLS with mutual authentication and the lab's access control, on
    /// loopback (`rendezvous lab init`).
    TlsAcl,
    /// The same without the access control.
    Tls,
}

/// The sessions and the controller process of one latency run.
struct Rig {
    router: zenoh::Session,
    camera: zenoh::Session,
    receiver: zenoh::Session,
    keys: Keys,
    _controller: Guard,
    endpoint: String,
    namespace: String,
    /// Last, so the controller stops before its directory goes.
    _dir: tests::Scratch,
}

async fn rig(link: Link) -> Result<Rig> {
    let dir = temp_dir("bench");
    let namespace = format!("bench-{}", unique("latency"));
    let keys = Keys::new(&namespace)?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let lab = dir.join("lab");
    let scn = scenario("fig6");
    let endpoint = match link {
        Link::Unix => format!("unixsock-stream/{}", dir.join("router.sock").display()),
        Link::Tcp => format!("tcp/127.0.0.1:{port}"),
        Link::TlsAcl | Link::Tls => format!("tls/127.0.0.1:{port}"),
    };
    let mut router_args = ConnectArgs {
        mode: Some(Mode::Router),
        listen: vec![endpoint.clone()],
        ..ConnectArgs::default()
    };
    let tls = matches!(link, Link::TlsAcl | Link::Tls);
    if tls {
        let robots: Vec<String> = scn.robots.ids.iter().map(|i| i.to_string()).collect();
        tests::run_to_end(
            "rendezvous",
            &[
                "lab".into(),
                "init".into(),
                "--robots".into(),
                robots.join(","),
                "--router".into(),
                endpoint.clone(),
                "--namespace".into(),
                namespace.clone(),
                "--out".into(),
                lab.display().to_string(),
            ],
            Duration::from_secs(30),
        );
        router_args.zenoh_config = Some(lab.join("router.json5"));
        if link == Link::Tls {
            let text = std::fs::read_to_string(lab.join("router.json5"))?;
            let body: String = text.lines().filter(|l| !l.starts_with("//")).collect();
            let mut v: serde_json::Value = serde_json::from_str(&body)?;
            v["access_control"]["enabled"] = serde_json::Value::Bool(false);
            let open = lab.join("router-no-acl.json5");
            std::fs::write(&open, v.to_string())?;
            router_args.zenoh_config = Some(open);
        }
    }
    let router = router_args.open().await?;
    let client = |node: &str| {
        let mut c = client_connect(&endpoint, &namespace);
        if tls {
            c.zenoh_config = Some(lab.join("clients").join(format!("{node}.json5")));
        }
        c
    };
    let camera = client("camera").open().await?;
    // The recorder's certificate may read every robot's commands.
    let receiver = client("recorder").open().await?;

    // The controller process on fig6's target, real time, as `up` starts it.
    let settings = NodeSettings::from_scenario(&scn)?;
    let files = NodeFiles::in_dir(&dir);
    settings.write_files(&files, &target_image(&scn)?)?;
    let mut connection = connection(&endpoint, &namespace);
    if tls {
        connection.lab = Some(lab.clone());
    }
    let launch = Launch {
        clock: Clock::Realtime,
        speed: 1.0,
        connection,
    };
    let command = settings
        .commands(&files, &launch, &[NodeRole::Controller])
        .pop()
        .ok_or_else(|| anyhow!("no controller command"))?;
    let controller = Guard::spawn(
        "controller",
        command.program,
        &command.args,
        &dir.join("controller.log"),
    )?;
    Ok(Rig {
        router,
        camera,
        receiver,
        keys,
        _controller: controller,
        endpoint,
        namespace,
        _dir: dir,
    })
}

/// `rounds` frames (after 50 of warm-up) from the camera's session to the
/// last of the six commands at the receiver: the latencies in
/// microseconds, and how many frames lost a command. With `ping`, a bare
/// 64-byte ping-pong after each frame, through the same router.
async fn frame_latency(
    rig: &Rig,
    rounds: usize,
    ping: bool,
) -> Result<(Vec<f64>, Vec<f64>, usize)> {
    let (keys, namespace) = (&rig.keys, &rig.namespace);
    // One frame of fig6 at t = 0, as the virtual camera sees it.
    let scn = scenario("fig6");
    let observations = first_frame(&scn)?;
    let points = data_publisher(&rig.camera, keys.camera_points("cam0"), Delivery::Latest).await?;
    let commands = rig
        .receiver
        .declare_subscriber(format!("{namespace}/robot/*/cmd_vel"))
        .await
        .zenoh_context("zenoh")?;

    // Ping-pong baseline through the same router (plain links only: the
    // lab's access control has no ping key).
    let mut pinger = None;
    let mut echo_task = None;
    if ping {
        let echo = client_connect(&rig.endpoint, namespace).open().await?;
        let ping =
            command_publisher(&rig.camera, format!("{namespace}/ping"), Delivery::Latest).await?;
        let pong_sub = rig
            .camera
            .declare_subscriber(format!("{namespace}/pong"))
            .await
            .zenoh_context("zenoh")?;
        let echo_sub = echo
            .declare_subscriber(format!("{namespace}/ping"))
            .await
            .zenoh_context("zenoh")?;
        let pong = command_publisher(&echo, format!("{namespace}/pong"), Delivery::Latest).await?;
        echo_task = Some(tokio::spawn(async move {
            while let Ok(s) = echo_sub.recv_async().await {
                if pong.put(s.payload().clone()).await.is_err() {
                    break;
                }
            }
            let _ = echo.close().await;
        }));
        pinger = Some((ping, pong_sub));
    }
    tokio::time::sleep(Duration::from_secs(2)).await;

    let mut frame_lat = Vec::with_capacity(rounds);
    let mut ping_lat = Vec::with_capacity(rounds);
    let mut lost = 0;
    for k in 0..rounds + 50 {
        let msg = ImagePoints {
            camera_id: "cam0".into(),
            frame: k as u64,
            capture_time_s: 0.0,
            observations: observations.clone(),
        };
        let t0 = Instant::now();
        points.put(encode(&msg)).await.zenoh_context("zenoh")?;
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
        if let Some((ping, pong_sub)) = &pinger {
            let t1 = Instant::now();
            ping.put(vec![0u8; 64]).await.zenoh_context("zenoh")?;
            tokio::time::timeout(Duration::from_secs(5), pong_sub.recv_async())
                .await
                .context("pong")?
                .zenoh_context("zenoh")?;
            if k >= 50 {
                ping_lat.push(t1.elapsed().as_secs_f64() * 1e6);
            }
        }
        if k >= 50 {
            frame_lat.push(frame_time);
        }
    }
    if let Some(t) = echo_task {
        t.abort();
    }
    Ok((frame_lat, ping_lat, lost))
}

/// What the noise-free virtual camera sees of `scn` at t = 0.
fn first_frame(scn: &Scenario) -> Result<protocol::ImageObservations> {
    let mut sim = Simulation::new(&scn.world_setup()?)?;
    let frame = sim.take_frame().ok_or_else(|| anyhow!("no frame"))?;
    let mut cam = VirtualCamera::new(
        VirtualCameraConfig {
            marker: marker(scn),
            ..Default::default()
        },
        1,
    );
    Ok(cam.observe(
        &frame.camera,
        &frame.intrinsics,
        sim.poses(),
        sim.landmarks(),
    ))
}

async fn close(rig: Rig) {
    let _ = rig.camera.close().await;
    let _ = rig.receiver.close().await;
    let _ = rig.router.close().await;
}

async fn latency() -> Result<()> {
    let rounds = 1000;
    let rig_unix = rig(Link::Unix).await?;
    let (mut frame_lat, mut ping_lat, lost) = frame_latency(&rig_unix, rounds, true).await?;
    close(rig_unix).await;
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

    // Plain TCP against TLS + mutual TLS + the lab's access control, both
    // on loopback: 4000 frames each, in alternating runs of 500 so that
    // the machine's load moves all alike.
    let links = [Link::Tcp, Link::Tls, Link::TlsAcl];
    let mut rigs = Vec::new();
    for l in links {
        rigs.push(rig(l).await?);
    }
    let mut lat: Vec<Vec<f64>> = vec![Vec::new(); links.len()];
    let mut lost = vec![0; links.len()];
    for _ in 0..8 {
        for (i, r) in rigs.iter().enumerate() {
            let (v, _, l) = frame_latency(r, rounds / 2, false).await?;
            lat[i].extend(v);
            lost[i] += l;
        }
    }
    for r in rigs {
        close(r).await;
    }
    let (t50, t99) = (percentile(&mut lat[0], 0.5), percentile(&mut lat[0], 0.99));
    for (i, name) in ["plain TCP", "TLS, no ACL", "TLS + ACL"].iter().enumerate() {
        let (p50, p99) = (percentile(&mut lat[i], 0.5), percentile(&mut lat[i], 0.99));
        println!(
            "frame -> last of 6 commands, {name:<11}: p50 {p50:.0} us, p99 {p99:.0} us ({} lost); against plain TCP: p50 {:.2}, p99 {:.2}",
            lost[i],
            p50 / t50,
            p99 / t99
        );
    }
    Ok(())
}

fn many_robots(n: usize) -> Scenario {
    Scenario::spread_team(n, 20.0, 0.5, 20.0).expect("a valid spread team")
}

/// `rendezvous up FILE EXTRA...` to its end: frames and the loop's wall
/// time (from the first frame on) of its summary.
fn up_loop(file: &std::path::Path, extra: &[&str]) -> Result<(f64, f64)> {
    let runs = temp_dir("bench-runs");
    let args = [
        "up".to_string(),
        file.display().to_string(),
        "--runs-dir".into(),
        runs.display().to_string(),
        "--timeout-s".into(),
        "600".into(),
    ]
    .into_iter()
    .chain(extra.iter().map(|a| a.to_string()))
    .collect::<Vec<String>>();
    let mut up = Guard::spawn("rendezvous", "rendezvous", &args, &runs.join("up.log"))?;
    up.wait_for_exit(Duration::from_secs(900))?;
    let summary = tests::read_summary(&runs);
    let _ = std::fs::remove_dir_all(&runs);
    Ok((
        summary["frames"].as_f64().unwrap_or(f64::NAN),
        summary["loop_wall_time_s"].as_f64().unwrap_or(f64::NAN),
    ))
}

fn median(mut v: Vec<f64>) -> f64 {
    percentile(&mut v, 0.5)
}

/// (d) What recording with the Foxglove channels and the live view cost.
async fn foxglove_costs() -> Result<()> {
    let dir = temp_dir("bench-fox");
    let mut fig6 = scenario("fig6");
    fig6.convergence.stop_when_converged = false;
    fig6.duration_s = 60.0;
    let fig6_file = dir.join("fig6.toml");
    std::fs::write(&fig6_file, toml::to_string(&fig6)?)?;
    let rendered = tests::scenario_path("fig5-rendered");
    for (name, file, rounds) in [("fig6", &fig6_file, 3), ("fig5-rendered", &rendered, 2)] {
        let (mut plain, mut recorded) = (Vec::new(), Vec::new());
        let mut frames = 0.0;
        for _ in 0..rounds {
            let (f, w) = up_loop(file, &["--no-record"])?;
            plain.push(w);
            frames = f;
            recorded.push(up_loop(file, &["--record"])?.1);
        }
        let (p, r) = (median(plain.clone()), median(recorded.clone()));
        println!(
            "{name} lockstep, {frames} frames: unrecorded {p:.2} s ({:.0} cycles/s), recorded with Foxglove channels {r:.2} s ({:.0} cycles/s), ratio {:.3}; runs {plain:.2?} / {recorded:.2?}",
            frames / p,
            frames / r,
            r / p
        );
    }
    // The live view: none, without a client, with a client subscribed to
    // everything; alternating.
    let (mut none, mut alone, mut watched) = (Vec::new(), Vec::new(), Vec::new());
    let mut served = Vec::new();
    let mut frames = 0.0;
    for _ in 0..5 {
        none.push(up_loop(&fig6_file, &["--no-record"])?.1);
        let port = tests::free_port().to_string();
        let (f, w) = up_loop(&fig6_file, &["--no-record", "--view", "--view-port", &port])?;
        frames = f;
        alone.push(w);
        let port = tests::free_port();
        let port_s = port.to_string();
        let file = fig6_file.clone();
        let run = std::thread::spawn(move || {
            up_loop(&file, &["--no-record", "--view", "--view-port", &port_s])
        });
        tests::wait_for_port(port, Duration::from_secs(30))?;
        let traffic = tests::watch_view(port, Instant::now() + Duration::from_secs(300)).await?;
        let (_, w) = run.join().map_err(|_| anyhow!("the run panicked"))??;
        watched.push(w);
        served.push(traffic);
    }
    let (n, a, b) = (
        median(none.clone()),
        median(alone.clone()),
        median(watched.clone()),
    );
    println!(
        "fig6 lockstep, {frames} frames: no view {n:.2} s ({:.0} cycles/s), the view without a client {a:.2} s ({:.0} cycles/s, {:.3}), with one client {b:.2} s ({:.0} cycles/s, {:.3}); runs {none:.2?} / {alone:.2?} / {watched:.2?}",
        frames / n,
        frames / a,
        a / n,
        frames / b,
        b / n
    );
    for t in served {
        println!(
            "  served {} messages, {:.1} MB in {:.2} s: {:.0} messages/s, {:.1} MB/s",
            t.messages,
            t.bytes as f64 / 1e6,
            t.seconds,
            t.messages as f64 / t.seconds,
            t.bytes as f64 / 1e6 / t.seconds
        );
    }
    Ok(())
}

fn cycles(scn: &Scenario, file: &std::path::Path, extra: &[&str]) -> Result<()> {
    std::fs::write(file, toml::to_string(scn)?)?;
    let started = Instant::now();
    let local = run_local(scn)?;
    let local_rate = local.summary.cycles as f64 / started.elapsed().as_secs_f64();
    // From the first frame to the end: the nodes' start-up is not a cycle.
    let (frames, wall) = up_loop(file, extra)?;
    let rate = frames / wall;
    println!(
        "N = {:4}{}{}: lockstep over processes {rate:8.0} cycles/s ({frames} frames in {wall:.2} s), in-process {local_rate:9.0} cycles/s, ratio {:.4}",
        scn.robots.ids.len(),
        extra.join(" "),
        if scn.agent.base_station {
            " (one base station)"
        } else {
            ""
        },
        rate / local_rate
    );
    Ok(())
}

/// (c): `seconds` of frames at `fps` for `n` robots, through a real
/// controller process and one base-station agent process serving all of
/// them; the frame's time to the last of its `n` commands at a receiver.
async fn realtime_base_station(n: usize, fps: f64, seconds: f64) -> Result<()> {
    let dir = temp_dir("bench-rt");
    let namespace = format!("bench-{}", unique("rt"));
    let keys = Keys::new(&namespace)?;
    let endpoint = format!("unixsock-stream/{}", dir.join("router.sock").display());
    let router = ConnectArgs {
        mode: Some(Mode::Router),
        listen: vec![endpoint.clone()],
        ..ConnectArgs::default()
    }
    .open()
    .await?;
    let mut scn = many_robots(n);
    scn.agent.base_station = true;
    let settings = NodeSettings::from_scenario(&scn)?;
    let files = NodeFiles::in_dir(&dir);
    settings.write_files(&files, &target_image(&scn)?)?;
    let launch = Launch {
        clock: Clock::Realtime,
        speed: 1.0,
        connection: connection(&endpoint, &namespace),
    };
    let mut guards = Vec::new();
    for c in settings.commands(&files, &launch, &[NodeRole::Controller, NodeRole::Agents]) {
        guards.push(Guard::spawn(
            &c.name,
            c.program,
            &c.args,
            &dir.join(format!("{}.log", c.name)),
        )?);
    }
    let camera = client_connect(&endpoint, &namespace).open().await?;
    let receiver = client_connect(&endpoint, &namespace).open().await?;
    let observations = first_frame(&scn)?;
    anyhow::ensure!(
        observations.robots.len() == n,
        "the camera sees every robot"
    );
    let points = data_publisher(&camera, keys.camera_points("cam0"), Delivery::Latest).await?;
    let commands = receiver
        .declare_subscriber(format!("{namespace}/robot/*/cmd_vel"))
        .await
        .zenoh_context("zenoh")?;
    // Every agent of the base station alive (at most 60 s).
    let mut agents = 0;
    let until = Instant::now() + Duration::from_secs(60);
    while agents < n && Instant::now() < until {
        tokio::time::sleep(Duration::from_millis(200)).await;
        let alive = receiver
            .liveliness()
            .get(keys.all_alive(protocol::Role::Agent))
            .await
            .zenoh_context("zenoh")?;
        agents = 0;
        while let Ok(r) = alive.recv_async().await {
            agents += usize::from(r.result().is_ok());
        }
    }
    tokio::time::sleep(Duration::from_secs(2)).await;
    let frames = (seconds * fps) as usize;
    let period = Duration::from_secs_f64(1.0 / fps);
    // Frame k: when it was sent, how many of its commands came, the last one's time.
    let mut sent: Vec<Option<Instant>> = vec![None; frames];
    let mut got = vec![0usize; frames];
    let mut last = vec![0.0f64; frames];
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let mut k = 0;
    let end = loop {
        tokio::select! {
            _ = ticker.tick(), if k < frames => {
                let msg = ImagePoints {
                    camera_id: "cam0".into(),
                    frame: k as u64,
                    capture_time_s: protocol::transport::unix_time_s(),
                    observations: observations.clone(),
                };
                sent[k] = Some(Instant::now());
                points.put(encode(&msg)).await.zenoh_context("zenoh")?;
                k += 1;
            }
            s = commands.recv_async() => {
                let s = s.zenoh_context("zenoh")?;
                let c: protocol::VelocityCommand = protocol::transport::decode_sample(&s)?;
                let f = c.frame as usize;
                if let Some(Some(t0)) = sent.get(f) {
                    got[f] += 1;
                    last[f] = t0.elapsed().as_secs_f64() * 1e6;
                }
            }
            _ = tokio::time::sleep(Duration::from_millis(500)), if k == frames => break Instant::now(),
        }
    };
    let _ = end;
    let warm = (fps as usize).min(frames / 2);
    let mut lat: Vec<f64> = (warm..frames)
        .filter(|&f| got[f] == n)
        .map(|f| last[f])
        .collect();
    let complete = lat.len();
    let dropped: usize = (warm..frames).map(|f| n - got[f].min(n)).sum();
    let (p50, p99) = (percentile(&mut lat, 0.5), percentile(&mut lat, 0.99));
    println!(
        "real time, {n} robots in one base station ({agents} agents alive), {fps} fps: frame -> last of {n} commands p50 {p50:.0} us, p99 {p99:.0} us (one frame: {:.0} us); {complete} of {} frames complete, {dropped} commands dropped",
        period.as_secs_f64() * 1e6,
        frames - warm
    );
    drop(guards);
    let _ = camera.close().await;
    let _ = receiver.close().await;
    let _ = router.close().await;
    Ok(())
}

fn main() -> Result<()> {
    let _ = binaries();
    // `cargo bench -p tests --bench distributed -- realtime` (or `latency`,
    // `lockstep`) runs one part; no name runs them all.
    let parts = ["realtime", "latency", "lockstep", "foxglove", "cameras"];
    let asked: Vec<String> = std::env::args()
        .filter(|a| parts.contains(&a.as_str()))
        .collect();
    let run = |part: &str| asked.is_empty() || asked.iter().any(|a| a == part);
    if run("realtime") {
        block_on(realtime_base_station(100, 30.0, 20.0))?;
        block_on(realtime_base_station(200, 30.0, 20.0))?;
    }
    if run("latency") {
        block_on(latency())?;
    }
    if run("foxglove") {
        block_on(foxglove_costs())?;
    }
    if run("cameras") {
        // Several cameras (issue 26's goal: 20 cycles/s or more): 40
        // robots, five drones and their units, each its own process.
        let dir = temp_dir("bench-cameras");
        let grid = scenario("five-cameras-grid");
        cycles(&grid, &dir.join("five-cameras-grid.toml"), &["--no-record"])?;
        cycles(&grid, &dir.join("five-cameras-grid.toml"), &[])?;
    }
    if !run("lockstep") {
        return Ok(());
    }
    let dir = temp_dir("bench-scenarios");
    let mut fig6 = scenario("fig6");
    fig6.convergence.stop_when_converged = false;
    fig6.duration_s = 60.0;
    cycles(&fig6, &dir.join("fig6.toml"), &[])?;
    cycles(&fig6, &dir.join("fig6.toml"), &["--secure"])?;
    // The nodes linked directly (the router kept for discovery), against
    // the router's links, both unrecorded (a recorder is one more
    // subscriber of everything, which a peer serves itself).
    cycles(&fig6, &dir.join("fig6.toml"), &["--no-record"])?;
    cycles(
        &fig6,
        &dir.join("fig6.toml"),
        &["--no-record", "--peer-links"],
    )?;
    cycles(&many_robots(100), &dir.join("n100.toml"), &[])?;
    // The same runs with one agent process for all the robots.
    fig6.agent.base_station = true;
    cycles(&fig6, &dir.join("fig6-base.toml"), &[])?;
    let mut n100 = many_robots(100);
    n100.agent.base_station = true;
    cycles(&n100, &dir.join("n100-base.toml"), &[])?;
    Ok(())
}
