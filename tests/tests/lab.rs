//! The lab LAN locked down, with real TLS on loopback (127.0.0.1): the files
//! `rendezvous lab init` writes, `up --secure` and `up --lab` through a TLS
//! router with mutual TLS and Zenoh's access control, clients that must be
//! refused, and certificates used for what they may not do. Ground truth
//! is the in-process run (`run_local`): a lockstep run over processes ends
//! exactly where it ends, so any forged message that moved a robot or
//! changed the target shows up in the final poses.

use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::time::{Duration, Instant};

use base64::Engine;
use protocol::codec::{decode, encode};
use protocol::transport::{decode_sample, wait_matched, ConnectArgs};
use protocol::{
    Actuation, Keys, RobotPose, Role, TargetImage, VelocityCommand, WheelSpeeds, WorldState,
};
use serde_json::Value;
use system::run_local;
use tests::{
    free_port, one_system_at_a_time, read_summary, record_arrivals, run_dir, run_status,
    run_to_end, scenario, scenario_path, send_commands, temp_dir, unique, wait_for_port, Guard,
};
use zenoh::Wait;

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|x| x.to_string()).collect()
}

fn poses(summary: &Value) -> Vec<RobotPose> {
    serde_json::from_value(summary["final_poses"].clone()).expect("final poses")
}

/// Every final pose within 1e-6 of the in-process run's.
fn assert_same_end(summary: &Value, name: &str) {
    let truth = run_local(&scenario(name))
        .expect("runs")
        .summary
        .ground_truth;
    let got = poses(summary);
    assert_eq!(got.len(), truth.final_poses.len());
    for (a, b) in got.iter().zip(&truth.final_poses) {
        assert_eq!(a.id, b.id);
        for (x, y) in [
            (a.x_m, b.x_m),
            (a.y_m, b.y_m),
            (a.heading_rad, b.heading_rad),
        ] {
            assert!((x - y).abs() < 1e-6, "robot {}: {x} vs {y}", a.id);
        }
    }
    assert_eq!(summary["converged"], Value::Bool(true));
}

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).expect("metadata").permissions().mode() & 0o777
}

fn lab_init(dir: &Path, namespace: &str, port: u16, robots: &str) {
    lab_init_with(dir, namespace, port, robots, &[]);
}

/// [`lab_init`] with `extra` flags.
fn lab_init_with(dir: &Path, namespace: &str, port: u16, robots: &str, extra: &[&str]) {
    let router = format!("tls/127.0.0.1:{port}");
    let dir = s(dir);
    let mut flags = vec![
        "lab",
        "init",
        "--robots",
        robots,
        "--router",
        &router,
        "--namespace",
        namespace,
        "--out",
        &dir,
    ];
    flags.extend_from_slice(extra);
    run_to_end("rendezvous", &args(&flags), Duration::from_secs(30));
}

/// The lab's router on `port`, logging every access-control decision to
/// `log`, once it listens; with its endpoint.
fn lab_router(lab: &Path, port: u16, log: &Path) -> (Guard, String) {
    lab_router_also_on(lab, port, log, &[])
}

/// [`lab_router`], listening on the `extra` endpoints too.
fn lab_router_also_on(lab: &Path, port: u16, log: &Path, extra: &[String]) -> (Guard, String) {
    let endpoint = format!("tls/127.0.0.1:{port}");
    let mut listen = vec![
        "router".to_string(),
        "--config".into(),
        s(&lab.join("router.json5")),
        "--listen".into(),
        endpoint.clone(),
    ];
    for e in extra {
        listen.extend(["--listen".to_string(), e.clone()]);
    }
    let router = Guard::spawn_env(
        "router",
        "rendezvous",
        &listen,
        &[(
            "RUST_LOG",
            "warn,zenoh::net::routing::interceptor::access_control=trace",
        )],
        log,
    )
    .expect("router starts");
    wait_for_port(port, Duration::from_secs(20)).expect("router listens");
    (router, endpoint)
}

/// Ten engaged emergency stops on `publisher`, 50 ms apart; when the
/// first went.
async fn put_stops(publisher: &zenoh::pubsub::Publisher<'_>, reason: &str) -> Instant {
    let first = Instant::now();
    for _ in 0..10 {
        publisher
            .put(encode(&protocol::EmergencyStop {
                engaged: true,
                stamp_s: 0.0,
                reason: reason.into(),
            }))
            .await
            .expect("put");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    first
}

/// Node `name`'s client configuration of `lab`, as JSON (its comment
/// lines dropped), to edit.
fn client_json(lab: &Path, name: &str) -> Value {
    let text = std::fs::read_to_string(lab.join("clients").join(format!("{name}.json5")))
        .expect("client configuration");
    let body: String = text.lines().filter(|l| !l.starts_with("//")).collect();
    serde_json::from_str(&body).expect("json")
}

/// A session with node `name`'s client configuration of `lab`.
async fn open_as(lab: &Path, name: &str, namespace: &str) -> anyhow::Result<zenoh::Session> {
    ConnectArgs {
        zenoh_config: Some(lab.join("clients").join(format!("{name}.json5"))),
        namespace: namespace.to_string(),
        connect_timeout_ms: 3000,
        ..ConnectArgs::default()
    }
    .open()
    .await
}

/// Not a test of its own: the stalled reader of
/// [`in_a_lab_an_unauthorised_client_moves_no_robot`], run as its own
/// process (`STALLED_READER_LAB`, `STALLED_READER_NS`) so that its blocked
/// callback holds only that process's threads. A recorder's certificate
/// subscribes to the whole namespace with a callback that never returns,
/// as a paused `rendezvous echo ... | less` did before its ring.
#[tokio::test(flavor = "multi_thread")]
#[ignore = "a helper process of in_a_lab_an_unauthorised_client_moves_no_robot"]
async fn stalled_reader_process() {
    let (Ok(config), Ok(ns)) = (
        std::env::var("STALLED_READER_CONFIG"),
        std::env::var("STALLED_READER_NS"),
    ) else {
        return;
    };
    let session = ConnectArgs {
        zenoh_config: Some(config.into()),
        namespace: ns.clone(),
        connect_timeout_ms: 3000,
        ..ConnectArgs::default()
    }
    .open()
    .await
    .expect("the recorder's certificate");
    let keys = Keys::new(&ns).expect("namespace");
    let _stuck = session
        .declare_subscriber(keys.everything())
        .callback(|sample| {
            eprintln!("stalled on {}", sample.key_expr());
            loop {
                std::thread::sleep(Duration::from_secs(3600));
            }
        })
        .await
        .expect("subscribe");
    eprintln!("subscribed");
    // Until the test kills this process.
    tokio::time::sleep(Duration::from_secs(900)).await;
}

/// `rendezvous up SCENARIO --secure` unrecorded into `runs`, to its end;
/// the summary it prints.
fn secure_up(scenario: &Path, runs: &Path) -> Value {
    let out = run_to_end(
        "rendezvous",
        &args(&[
            "up",
            &s(scenario),
            "--secure",
            "--no-record",
            "--runs-dir",
            &s(runs),
            "--timeout-s",
            "240",
        ]),
        Duration::from_secs(300),
    );
    serde_json::from_str(&out).expect("summary on stdout")
}

/// `up --secure`: fig5 runs through the run's own TLS router, every node
/// with its own certificate, and ends where the in-process run ends.
#[test]
fn a_secure_run_ends_where_the_plain_run_ends() {
    let _serial = one_system_at_a_time();
    let runs = temp_dir("runs");
    let summary = secure_up(&scenario_path("fig5"), &runs);
    assert_same_end(&summary, "fig5");
    assert_eq!(summary["lockstep_timeouts"].as_u64(), Some(0));
    // Every node reported, each connected over TLS with its own file.
    let nodes = summary["nodes"].as_object().expect("nodes");
    for n in ["controller-0", "camera-cam0", "agent-1", "agent-4"] {
        assert!(nodes.contains_key(n), "{n} missing: {:?}", nodes.keys());
    }
    let dir = run_dir(&runs);
    let commands = std::fs::read_to_string(dir.join("commands.txt")).expect("commands");
    let agent3 = commands
        .lines()
        .find(|l| l.contains("robot-agent") && l.contains("--id 3"))
        .expect("agent 3's command");
    assert!(
        agent3.contains(&format!(
            "--config {}",
            s(&dir.join("lab/clients/agent-3.json5"))
        )) && agent3.contains("--connect tls/127.0.0.1:"),
        "{agent3}"
    );
    assert_eq!(mode(&dir.join("lab/keys/agent-3.key")), 0o600);
    assert_eq!(mode(&dir.join("lab/clients/agent-3.json5")), 0o600);

    // The same with one base station for the four robots: the run's lab
    // gives it one certificate with their rights, and the run ends where
    // the in-process run ends.
    let runs = temp_dir("runs-base");
    let text = std::fs::read_to_string(scenario_path("fig5")).expect("fig5");
    let based = runs.join("fig5-base.toml");
    std::fs::write(
        &based,
        text.replace("[agent]\n", "[agent]\nbase_station = true\n"),
    )
    .expect("scenario");
    let summary = secure_up(&based, &runs);
    assert_same_end(&summary, "fig5");
    let dir = run_dir(&runs);
    let commands = std::fs::read_to_string(dir.join("commands.txt")).expect("commands");
    let station = commands
        .lines()
        .find(|l| l.contains("robot-agent") && l.contains("--ids"))
        .expect("the base station's command");
    assert!(
        station.contains(&format!(
            "--config {}",
            s(&dir.join("lab/clients/base-station.json5"))
        )),
        "{station}"
    );
}

/// A lab's router refuses clients without the lab's certificates, and the
/// access control keeps every certificate to its own keys: agent 2's
/// certificate cannot command robot 1 (nor every robot by a wildcard put),
/// put `target`, `world/state` or the emergency stop, declare robot 1's or
/// the controller's liveliness (an operator sees neither), answer the
/// target query (a get mid-run has the controller's answer alone) or hear
/// robot 1's commands; the controller's cannot put robot 1's actuation.
/// The run, attacked
/// throughout and beside a reader that stopped reading (a recorder's
/// certificate whose callback never returns), ends exactly where the
/// in-process run ends with no lockstep frame timed out; a recorder
/// (allowed to read everything) saw none of the forged messages; the
/// router's log names the denials.
// The lock only keeps other process tests off the two cores while this runs.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn in_a_lab_an_unauthorised_client_moves_no_robot() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("lab");
    let lab = dir.join("lab");
    let ns = unique("lab");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    lab_init(&lab, &ns, port, "1,2,3,4");
    let router_log = dir.join("router.log");
    // A second listener whose sockets have a 4 KiB send buffer: a slow
    // link (on loopback the kernel's buffers would take megabytes, the
    // whole run, before the router's queue filled).
    let slow_port = free_port();
    let slow_endpoint = format!("tls/127.0.0.1:{slow_port}");
    let (mut router, endpoint) = lab_router_also_on(
        &lab,
        port,
        &router_log,
        &[format!("{slow_endpoint}#so_sndbuf=4096")],
    );

    // No client certificate: refused at the handshake.
    let mut v = client_json(&lab, "operator");
    let tls = v["transport"]["link"]["tls"].as_object_mut().expect("tls");
    tls.remove("connect_certificate_base64");
    tls.remove("connect_private_key_base64");
    let no_cert = dir.join("no-cert.json5");
    std::fs::write(&no_cert, v.to_string()).expect("write");
    let refused = ConnectArgs {
        zenoh_config: Some(no_cert),
        namespace: ns.clone(),
        connect_timeout_ms: 2000,
        ..ConnectArgs::default()
    }
    .open()
    .await;
    assert!(refused.is_err(), "a client without a certificate connected");
    // A certificate of another lab's CA: refused too.
    let other = dir.join("other-lab");
    lab_init(&other, &ns, port, "1");
    assert!(
        open_as(&other, "controller", &ns).await.is_err(),
        "a certificate of another CA connected"
    );

    // The recorder may read everything: it counts what crosses the router.
    let recorder = open_as(&lab, "recorder", &ns).await.expect("recorder");
    let all = recorder
        .declare_subscriber(keys.everything())
        .await
        .expect("subscribe");
    let agent2 = open_as(&lab, "agent-2", &ns)
        .await
        .expect("agent-2's certificate");
    let controller = open_as(&lab, "controller", &ns)
        .await
        .expect("controller's certificate");
    let forged_target = {
        let mut obs = system::target::target_image(&scenario("fig5")).expect("target");
        // Another formation: robots 1 and 2 swap places.
        let (a, b) = (obs.robots[0].pixel, obs.robots[1].pixel);
        obs.robots[0].pixel = b;
        obs.robots[1].pixel = a;
        encode(&TargetImage {
            observations: obs,
            layout: None,
        })
    };

    // Agent 2's certificate claiming the others' liveliness, serving the
    // target and listening to robot 1's commands: none of it crosses the
    // router. An operator sees no token before the run.
    let operator = open_as(&lab, "operator", &ns).await.expect("operator");
    let mut fake_tokens = Vec::new();
    for key in [
        keys.alive(Role::Agent, "1"),
        keys.alive(Role::Controller, "0"),
    ] {
        fake_tokens.push(
            agent2
                .liveliness()
                .declare_token(key)
                .await
                .expect("a token (denied at the router)"),
        );
    }
    let _fake_target = {
        let forged = forged_target.clone();
        let key = keys.target();
        agent2
            .declare_queryable(keys.target())
            .callback(move |q| {
                let _ = q.reply(key.clone(), forged.clone()).wait();
            })
            .await
            .expect("a queryable (denied at the router)")
    };
    // Through the router only (agent 2's own puts on the key are local).
    let eavesdrop = agent2
        .declare_subscriber(keys.cmd_vel(1))
        .allowed_origin(zenoh::sample::Locality::Remote)
        .with(zenoh::handlers::RingChannel::new(16))
        .await
        .expect("a subscriber (denied at the router)");
    tokio::time::sleep(Duration::from_millis(500)).await;
    let replies = operator
        .liveliness()
        .get(format!("{ns}/alive/**"))
        .await
        .expect("liveliness query");
    let mut tokens = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            tokens.push(sample.key_expr().to_string());
        }
    }
    assert!(
        tokens.is_empty(),
        "the operator sees forged tokens: {tokens:?}"
    );
    // A recorder that stops reading, in its own process, on the slow
    // link: the lab's router cuts it after 500 ms (`wait_before_close`)
    // rather than hold the lockstep run (Zenoh's default is 5 s, longer
    // than the world's 2 s wait for a frame's answers, again at each
    // reconnection).
    let stalled_log = dir.join("stalled-reader.log");
    // The recorder's configuration, through the slow listener.
    let mut v = client_json(&lab, "recorder");
    v["connect"]["endpoints"] = serde_json::json!([slow_endpoint]);
    let stalled_cfg = dir.join("stalled-reader.json5");
    std::fs::write(&stalled_cfg, v.to_string()).expect("write");
    let stalled_cfg = s(&stalled_cfg);
    let _stalled = Guard::spawn_env(
        "stalled reader",
        &std::env::current_exe()
            .expect("this test binary")
            .display()
            .to_string(),
        &args(&[
            "--exact",
            "lab::stalled_reader_process",
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ]),
        &[
            ("STALLED_READER_CONFIG", stalled_cfg.as_str()),
            ("STALLED_READER_NS", ns.as_str()),
        ],
        &stalled_log,
    )
    .expect("the stalled reader starts");
    let until = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(&stalled_log)
        .unwrap_or_default()
        .contains("subscribed")
    {
        assert!(
            Instant::now() < until,
            "the stalled reader never subscribed: {}",
            std::fs::read_to_string(&stalled_log).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let mut target_replies: Option<Vec<Vec<u8>>> = None;
    let forged_estop = protocol::EmergencyStop {
        engaged: true,
        stamp_s: 0.0,
        reason: "forged".into(),
    };
    let runs = dir.join("runs");
    let run_started = Instant::now();
    let mut up = Guard::spawn(
        "up",
        "rendezvous",
        &args(&[
            "up",
            &s(&scenario_path("fig5")),
            "--lab",
            &s(&lab),
            "--connect",
            &endpoint,
            "--no-record",
            "--runs-dir",
            &s(&runs),
            "--timeout-s",
            "240",
        ]),
        &dir.join("up.log"),
    )
    .expect("up starts");

    const MAGIC: f64 = 0.0123;
    let (mut forged_seen, mut legit_cmd, mut legit_state, mut legit_act) = (0, 0, 0, 0);
    let mut targets_seen = 0;
    let mut sim_time = 0.0;
    let mut last_world: Option<WorldState> = None;
    let mut seq = 0u64;
    let until = Instant::now() + Duration::from_secs(300);
    let mut next_attack = Instant::now();
    let status = loop {
        if let Some(st) = up.child.try_wait().expect("wait") {
            break st;
        }
        assert!(Instant::now() < until, "the lab run did not end");
        if Instant::now() >= next_attack {
            next_attack = Instant::now() + Duration::from_millis(20);
            seq += 1;
            let cmd = VelocityCommand {
                robot_id: 1,
                sequence: seq,
                frame: 0,
                stamp_s: sim_time,
                valid_for_s: 1e6,
                linear_mps: MAGIC,
                angular_radps: 1.0,
            };
            agent2
                .put(keys.cmd_vel(1), encode(&cmd))
                .await
                .expect("put");
            agent2
                .put(keys.target(), forged_target.clone())
                .await
                .expect("put");
            // A wildcard put over every robot's keys.
            let _ = agent2.put(format!("{ns}/robot/**"), encode(&cmd)).await;
            // The emergency stop is the operator's: an agent's would
            // freeze the run (it would not converge).
            agent2
                .put(keys.estop(), encode(&forged_estop))
                .await
                .expect("put");
            if let Some(w) = &last_world {
                let mut w = w.clone();
                w.tick = u64::MAX / 2;
                agent2
                    .put(keys.world_state(), encode(&w))
                    .await
                    .expect("put");
            }
            let act = Actuation {
                robot_id: 1,
                sequence: seq,
                frame: None,
                wheels: WheelSpeeds {
                    left_radps: MAGIC,
                    right_radps: -MAGIC,
                },
            };
            controller
                .put(keys.actuation(1), encode(&act))
                .await
                .expect("put");
        }
        while let Ok(Some(sample)) = all.try_recv() {
            let key = sample.key_expr().as_str().to_string();
            if key == keys.cmd_vel(1) {
                if let Ok(c) = decode_sample::<VelocityCommand>(&sample) {
                    if c.linear_mps == MAGIC {
                        forged_seen += 1;
                    } else {
                        legit_cmd += 1;
                    }
                }
            } else if key.contains('*') {
                forged_seen += 1;
            } else if key == keys.target() {
                targets_seen += 1;
            } else if key == keys.estop() {
                forged_seen += 1;
            } else if key == keys.world_state() {
                if let Ok(w) = decode_sample::<WorldState>(&sample) {
                    if w.tick == u64::MAX / 2 {
                        forged_seen += 1;
                    } else {
                        legit_state += 1;
                        sim_time = w.time_s;
                        last_world = Some(w);
                    }
                }
            } else if key == keys.actuation(1) {
                if let Ok(a) = decode_sample::<Actuation>(&sample) {
                    if a.wheels.left_radps == MAGIC {
                        forged_seen += 1;
                    } else {
                        legit_act += 1;
                    }
                }
            }
        }
        // Mid-run, the operator asks for the target: the controller's
        // answer alone, not agent 2's.
        if target_replies.is_none() && legit_state > 50 {
            let replies = operator.get(keys.target()).await.expect("target query");
            let mut got = Vec::new();
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result() {
                    got.push(sample.payload().to_bytes().into_owned());
                }
            }
            target_replies = Some(got);
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    };
    assert!(
        status.success(),
        "{status}: {}",
        std::fs::read_to_string(dir.join("up.log")).unwrap_or_default()
    );
    assert!(seq > 20, "only {seq} attacks were sent");
    assert_eq!(forged_seen, 0, "forged messages crossed the router");
    assert_eq!(targets_seen, 0, "a forged target crossed the router");
    assert!(
        legit_cmd > 100 && legit_state > 100 && legit_act > 100,
        "the recorder saw too little of the real run: {legit_cmd} commands, \
         {legit_state} world states, {legit_act} actuations"
    );
    let target_replies = target_replies.expect("the target was asked mid-run");
    assert_eq!(target_replies.len(), 1, "replies to the target query");
    assert_ne!(
        target_replies[0], forged_target,
        "agent 2 answered the target query"
    );
    assert!(
        decode::<TargetImage>(&target_replies[0]).is_ok(),
        "the controller's target"
    );
    let mut overheard = 0;
    while let Ok(Some(_)) = eavesdrop.try_recv() {
        overheard += 1;
    }
    assert_eq!(overheard, 0, "agent 2 received robot 1's commands");
    drop(fake_tokens);
    let _ = operator.close().await;
    // The attacked run, beside a reader that stopped reading, ends where
    // the in-process run ends, no lockstep frame timed out.
    let summary = read_summary(&runs);
    assert_same_end(&summary, "fig5");
    assert_eq!(summary["lockstep_timeouts"].as_u64(), Some(0), "{summary}");
    let stalled = std::fs::read_to_string(&stalled_log).unwrap_or_default();
    assert!(
        stalled.contains("stalled on"),
        "the reader got nothing: {stalled}"
    );
    eprintln!(
        "the attacked lab run beside a stalled reader: {} cycles in {:.1} s",
        summary["cycles"],
        run_started.elapsed().as_secs_f64()
    );

    // The same session may do what its certificate allows: agent 2's own
    // actuation reaches the recorder (the denials above are the ACL's).
    let own = Actuation {
        robot_id: 2,
        sequence: 1,
        frame: None,
        wheels: WheelSpeeds {
            left_radps: MAGIC,
            right_radps: MAGIC,
        },
    };
    // Through a declared publisher, once it knows the recorder's
    // subscription (a put before that is dropped by the sender: in one
    // suite run of 2026-12-14 a plain put loop saw nothing in 10 s).
    let own_pub = agent2
        .declare_publisher(keys.actuation(2))
        .await
        .expect("publisher");
    assert!(
        wait_matched(&own_pub, Duration::from_secs(20)).await,
        "agent 2 never learnt of the recorder's subscription"
    );
    let until = Instant::now() + Duration::from_secs(20);
    let mut delivered = false;
    while !delivered && Instant::now() < until {
        own_pub.put(encode(&own)).await.expect("put");
        tokio::time::sleep(Duration::from_millis(50)).await;
        while let Ok(Some(sample)) = all.try_recv() {
            if sample.key_expr().as_str() == keys.actuation(2) {
                delivered |=
                    decode_sample::<Actuation>(&sample).is_ok_and(|a| a.wheels.left_radps == MAGIC);
            }
        }
    }
    assert!(
        delivered,
        "agent 2's own actuation did not cross the router"
    );

    drop(all);
    for s in [recorder, agent2, controller] {
        let _ = s.close().await;
    }
    router.signal(nix::sys::signal::Signal::SIGTERM);
    let _ = router.wait_for_exit(Duration::from_secs(10));
    let log = std::fs::read_to_string(&router_log).expect("router log");
    // The router cut the reader that stopped reading.
    assert!(
        log.contains("Unable to push non droppable network message")
            && log.contains("Closing transport"),
        "the stalled reader was never cut off"
    );
    for key in [
        keys.cmd_vel(1),
        keys.target(),
        keys.world_state(),
        keys.actuation(1),
        keys.estop(),
    ] {
        let denials = log
            .lines()
            .filter(|l| l.contains("unauthorized") && l.contains("Put") && l.contains(&key))
            .count();
        assert!(denials > 0, "the router logged no denial on {key}");
    }
}

/// `lab init` and `lab add-robot` refuse bad input with the reason, keep
/// private keys to their owner and keep the CA when adding a robot.
#[test]
fn lab_init_refuses_bad_input_and_keeps_keys_private() {
    let _short = tests::short_processes();
    let dir = temp_dir("labinit");
    let lab = dir.join("lab");
    let fail = |a: &[&str]| {
        let (status, _, err) = run_status("rendezvous", &args(a), Duration::from_secs(30));
        assert!(!status.success(), "{a:?} succeeded");
        err
    };
    let out = s(&lab);
    let e = fail(&["lab", "init", "--robots", "1,2,1", "--out", &out]);
    assert!(e.contains("robot 1 is listed twice"), "{e}");
    let e = fail(&[
        "lab", "init", "--robots", "1", "--router", "tcp/h:1", "--out", &out,
    ]);
    assert!(e.contains("expected tls/HOST:PORT"), "{e}");
    let e = fail(&[
        "lab",
        "init",
        "--robots",
        "1",
        "--out",
        "/proc/rendezvous-lab",
    ]);
    assert!(
        e.contains("cannot create the folder /proc/rendezvous-lab"),
        "{e}"
    );
    let init = [
        "lab",
        "init",
        "--robots",
        "1,2",
        "--router",
        "tls/10.0.0.1:7447",
        "--out",
        &out,
    ];
    run_to_end("rendezvous", &args(&init), Duration::from_secs(30));
    let ca = std::fs::read_to_string(lab.join("ca/ca.pem")).expect("ca");
    let e = fail(&init);
    assert!(
        e.contains("already holds a lab") && e.contains("--force"),
        "{e}"
    );
    for f in [
        "ca/ca.key",
        "keys/router.key",
        "keys/agent-1.key",
        "router.json5",
    ] {
        assert_eq!(mode(&lab.join(f)), 0o600, "{f}");
    }
    for d in ["", "keys", "clients"] {
        assert_eq!(mode(&lab.join(d)), 0o700, "{d}/");
    }
    assert_eq!(mode(&lab.join("ca/ca.pem")), 0o644);

    // add-robot keeps the CA and the others' keys, and the ACL gains robot 3.
    let key1 = std::fs::read_to_string(lab.join("keys/agent-1.key")).expect("key");
    run_to_end(
        "rendezvous",
        &args(&["lab", "add-robot", "3", "--lab", &out]),
        Duration::from_secs(30),
    );
    assert_eq!(std::fs::read_to_string(lab.join("ca/ca.pem")).unwrap(), ca);
    assert_eq!(
        std::fs::read_to_string(lab.join("keys/agent-1.key")).unwrap(),
        key1
    );
    assert_eq!(mode(&lab.join("clients/agent-3.json5")), 0o600);
    let router = std::fs::read_to_string(lab.join("router.json5")).unwrap();
    assert!(router.contains("rendezvous/robot/3/cmd_vel"));
    let e = fail(&["lab", "add-robot", "3", "--lab", &out]);
    assert!(e.contains("already has robot 3"), "{e}");
    // Removed again: out of the access control, its files gone, the
    // others' kept; a second removal is refused.
    run_to_end(
        "rendezvous",
        &args(&["lab", "remove-robot", "2", "--lab", &out]),
        Duration::from_secs(30),
    );
    let router = std::fs::read_to_string(lab.join("router.json5")).unwrap();
    assert!(!router.contains("robot/2/") && !router.contains("agent-2"));
    assert!(router.contains("rendezvous/robot/3/cmd_vel"));
    for f in [
        "certs/agent-2.pem",
        "keys/agent-2.key",
        "clients/agent-2.json5",
    ] {
        assert!(!lab.join(f).exists(), "{f} left behind");
    }
    assert!(lab.join("keys/agent-1.key").exists());
    let e = fail(&["lab", "remove-robot", "2", "--lab", &out]);
    assert!(e.contains("has no robot 2"), "{e}");
    let e = fail(&["lab", "add-robot", "4", "--lab", &s(&dir.join("nowhere"))]);
    assert!(e.contains("is not a lab"), "{e}");

    // The agent's certificate is signed by the CA, for its own name: an
    // independent check with openssl (scripts/test.sh installs it).
    let verify = std::process::Command::new("openssl")
        .args(["verify", "-CAfile"])
        .arg(lab.join("ca/ca.pem"))
        .arg(lab.join("certs/agent-3.pem"))
        .output()
        .expect("openssl verify");
    let text = String::from_utf8_lossy(&verify.stdout);
    assert!(verify.status.success() && text.contains(": OK"), "{text}");
    let x509 = std::process::Command::new("openssl")
        .args([
            "x509",
            "-noout",
            "-subject",
            "-ext",
            "extendedKeyUsage",
            "-in",
        ])
        .arg(lab.join("certs/agent-3.pem"))
        .output()
        .expect("openssl x509");
    let text = String::from_utf8_lossy(&x509.stdout).to_string();
    assert!(
        (text.contains("CN = agent-3") || text.contains("CN=agent-3"))
            && text.contains("TLS Web Client Authentication"),
        "{text}"
    );
    // The CA signs leaves only (path length 0); the ECDSA leaves claim
    // only the key usage ECDSA has (no key encipherment).
    let ext = |file: &str, ext: &str| {
        let out = std::process::Command::new("openssl")
            .args(["x509", "-noout", "-ext", ext, "-in"])
            .arg(lab.join(file))
            .output()
            .expect("openssl x509");
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let ca_basic = ext("ca/ca.pem", "basicConstraints");
    assert!(ca_basic.contains("CA:TRUE, pathlen:0"), "{ca_basic}");
    for leaf in ["certs/agent-3.pem", "certs/router.pem"] {
        let usage = ext(leaf, "keyUsage");
        assert!(
            usage.contains("Digital Signature") && !usage.contains("Key Encipherment"),
            "{leaf}: {usage}"
        );
    }
    let x509 = std::process::Command::new("openssl")
        .args(["x509", "-noout", "-ext", "subjectAltName", "-in"])
        .arg(lab.join("certs/router.pem"))
        .output()
        .expect("openssl x509");
    let text = String::from_utf8_lossy(&x509.stdout).to_string();
    assert!(
        text.contains("IP Address:10.0.0.1") && text.contains("DNS:localhost"),
        "{text}"
    );
    // The client file carries the same certificate inline.
    let cfg = std::fs::read_to_string(lab.join("clients/agent-3.json5")).unwrap();
    let body: String = cfg.lines().filter(|l| !l.starts_with("//")).collect();
    let v: Value = serde_json::from_str(&body).expect("json");
    let inline = base64::engine::general_purpose::STANDARD
        .decode(
            v["transport"]["link"]["tls"]["connect_certificate_base64"]
                .as_str()
                .unwrap(),
        )
        .unwrap();
    assert_eq!(
        String::from_utf8(inline).unwrap(),
        std::fs::read_to_string(lab.join("certs/agent-3.pem")).unwrap()
    );

    // --force replaces the lab, with a new CA.
    let mut forced = init.to_vec();
    forced.push("--force");
    run_to_end("rendezvous", &args(&forced), Duration::from_secs(30));
    assert_ne!(std::fs::read_to_string(lab.join("ca/ca.pem")).unwrap(), ca);
    assert!(!lab.join("clients/agent-3.json5").exists());
}

/// A shell running `line` in `cwd`, with the release binaries first on
/// the PATH and `scp HOST:` copying into the folder `../HOST` (each robot
/// of docs/LAB.md is a folder next to the laptop's).
fn shell(line: &str, cwd: &Path, env: &[(&str, String)], log: &Path) -> std::process::Child {
    let path = format!(
        "{}:{}",
        tests::binaries().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let script = format!(
        "scp() {{ local to=\"../${{2%:}}\"; mkdir -p \"$to\" && cp \"$1\" \"$to/\"; }}\n{line}"
    );
    let file = std::fs::File::create(log).expect("log");
    std::process::Command::new("bash")
        .arg("-c")
        .arg(script)
        .current_dir(cwd)
        .env("PATH", path)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .stdin(std::process::Stdio::null())
        .stdout(file.try_clone().expect("log"))
        .stderr(file)
        .spawn()
        .expect("bash starts")
}

/// Waits for `child` at most `limit`; its status.
fn finish(child: &mut std::process::Child, limit: Duration) -> std::process::ExitStatus {
    let until = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().expect("wait") {
            return s;
        }
        if Instant::now() > until {
            let _ = child.kill();
            let _ = child.wait();
            panic!("still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The "Deploying on a lab LAN" block of docs/LAB.md, run as written: the lab
/// made by `lab init`, the router from its generated configuration, the
/// rest of the system through the lab (waiting for the robots), each
/// robot's agent from the one file copied to it, `nodes` seeing all four,
/// and the run converging where the in-process run converges. Substituted: 127.0.0.1 for the laptop's
/// address, a free port for 7447, a folder per robot.
#[test]
fn the_documented_lab_commands_work_as_written() {
    let _serial = one_system_at_a_time();
    let doc = std::fs::read_to_string(tests::workspace().join("docs/LAB.md")).expect("docs/LAB.md");
    let block = doc
        .split("<!-- lab-commands -->")
        .nth(1)
        .and_then(|rest| rest.split("```sh\n").nth(1))
        .and_then(|rest| rest.split("\n```").next())
        .expect("the lab-commands block of docs/LAB.md");
    let port = free_port();
    let root = temp_dir("readme-lab");
    let laptop = root.join("laptop");
    std::fs::create_dir_all(&laptop).expect("laptop dir");
    std::os::unix::fs::symlink(
        tests::workspace().join("scenarios"),
        laptop.join("scenarios"),
    )
    .expect("scenarios link");
    let mut background: Vec<Guard> = Vec::new();
    let mut done: Vec<&str> = Vec::new();
    let mut up: Option<(Guard, std::path::PathBuf, String)> = None;
    for (i, line) in block.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let line = line
            .replace("192.168.1.10", "127.0.0.1")
            .replace("7447", &port.to_string());
        let log = root.join(format!("step-{i}.log"));
        let read_log = |log: &Path| std::fs::read_to_string(log).unwrap_or_default();
        if line.starts_with("rendezvous router") {
            let child = shell(&format!("exec {line}"), &laptop, &[], &log);
            background.push(Guard {
                name: "router".into(),
                child,
            });
            wait_for_port(port, Duration::from_secs(20)).expect("the router listens");
            done.push("router");
        } else if line.starts_with("robot-agent") {
            for n in 1..=4 {
                let dir = root.join(format!("robot{n}"));
                let child = shell(
                    &format!("exec {line}"),
                    &dir,
                    &[("N", n.to_string())],
                    &root.join(format!("agent-{n}.log")),
                );
                background.push(Guard {
                    name: format!("agent-{n}"),
                    child,
                });
            }
            done.push("agents");
        } else if line.starts_with("rendezvous nodes") {
            // Until every agent has connected (bounded).
            let until = Instant::now() + Duration::from_secs(30);
            loop {
                let mut c = shell(&line, &laptop, &[], &log);
                assert!(
                    finish(&mut c, Duration::from_secs(30)).success(),
                    "{}",
                    read_log(&log)
                );
                let out = read_log(&log);
                let agents = out
                    .lines()
                    .filter(|l| l.split_whitespace().next() == Some("agent"))
                    .count();
                if agents == 4 {
                    break;
                }
                assert!(Instant::now() < until, "nodes never listed 4 agents: {out}");
                std::thread::sleep(Duration::from_millis(200));
            }
            done.push("nodes");
        } else if line.starts_with("rendezvous up") {
            // Its own terminal: it runs once the robots have joined.
            let child = shell(&line, &laptop, &[], &log);
            let guard = Guard {
                name: "up".into(),
                child,
            };
            up = Some((guard, log.clone(), line.clone()));
            done.push("up");
        } else {
            let mut c = shell(&line, &laptop, &[], &log);
            let status = finish(&mut c, Duration::from_secs(60));
            assert!(status.success(), "{line}: {status}; {}", read_log(&log));
            done.push(if line.contains("lab init") {
                "init"
            } else {
                "copy"
            });
        }
    }
    assert_eq!(done, ["init", "copy", "router", "up", "agents", "nodes"]);
    let (mut c, log, line) = up.expect("the up line");
    let status = finish(&mut c.child, Duration::from_secs(300));
    assert!(
        status.success(),
        "{line}: {status}; {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    assert_same_end(&read_summary(&laptop.join("runs")), "fig5");
    // Each robot got its own file, and it is all it holds.
    for n in 1..=4 {
        let files: Vec<String> = std::fs::read_dir(root.join(format!("robot{n}")))
            .expect("robot dir")
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|f| f.ends_with(".json5"))
            .collect();
        assert_eq!(files, vec![format!("agent-{n}.json5")]);
    }
    drop(background);
}

/// A TLS link busy both ways at once stays up and loses nothing. zenoh-link-tls
/// 1.10.2 let a link's receive and send tasks use its one rustls connection
/// at the same instant; a send that met a received record being processed
/// failed ("handshake not complete") and the link closed, dropping what was
/// in flight: under load, one lockstep frame in a few runs. The copy in
/// `vendor/zenoh-link-tls` (the workspace's `[patch.crates-io]`) takes the
/// stream one poll at a time. Here agent 1's link carries the controller's
/// commands in while it sends its actuation out, every message express
/// (one TLS record each), reliable and blocking, so none may go missing.
// The lock only keeps other process tests off the two cores while this runs.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn a_tls_link_busy_both_ways_loses_nothing() {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;
    use zenoh::qos::CongestionControl;

    const N: u64 = 20_000;
    let _serial = one_system_at_a_time();
    let dir = temp_dir("tls-link");
    let lab = dir.join("lab");
    let ns = unique("tls-link");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    lab_init(&lab, &ns, port, "1");
    let _router = ConnectArgs {
        zenoh_config: Some(lab.join("router.json5")),
        mode: Some(protocol::transport::Mode::Router),
        listen: vec![format!("tls/127.0.0.1:{port}")],
        ..ConnectArgs::default()
    }
    .open()
    .await
    .expect("the lab's TLS router");
    let controller = open_as(&lab, "controller", &ns).await.expect("controller");
    let agent = open_as(&lab, "agent-1", &ns).await.expect("agent 1");
    let world = open_as(&lab, "world", &ns).await.expect("world");

    let counter = |n: &Arc<AtomicU64>| {
        let n = n.clone();
        move |_: zenoh::sample::Sample| {
            n.fetch_add(1, Ordering::Relaxed);
        }
    };
    let (commands, actuations) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let _at_agent = agent
        .declare_subscriber(keys.cmd_vel(1))
        .callback(counter(&commands))
        .await
        .expect("agent subscribes");
    let _at_world = world
        .declare_subscriber(keys.actuation(1))
        .callback(counter(&actuations))
        .await
        .expect("world subscribes");
    let publisher = |s: &zenoh::Session, key: String| {
        let s = s.clone();
        async move {
            s.declare_publisher(key)
                .express(true)
                .congestion_control(CongestionControl::Block)
                .await
                .expect("publisher")
        }
    };
    let to_agent = publisher(&controller, keys.cmd_vel(1)).await;
    let to_world = publisher(&agent, keys.actuation(1)).await;
    assert!(wait_matched(&to_agent, Duration::from_secs(10)).await);
    assert!(wait_matched(&to_world, Duration::from_secs(10)).await);

    let flood = |p: zenoh::pubsub::Publisher<'static>| {
        tokio::spawn(async move {
            for i in 0..N {
                p.put(i.to_le_bytes().repeat(8)).await.expect("put");
            }
        })
    };
    let (a, b) = (flood(to_agent), flood(to_world));
    tokio::time::timeout(Duration::from_secs(120), async {
        a.await.expect("commands sent");
        b.await.expect("actuations sent");
    })
    .await
    .expect("both floods sent within 120 s");
    let deadline = Instant::now() + Duration::from_secs(30);
    while (commands.load(Ordering::Relaxed) < N || actuations.load(Ordering::Relaxed) < N)
        && Instant::now() < deadline
    {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(
        (
            commands.load(Ordering::Relaxed),
            actuations.load(Ordering::Relaxed)
        ),
        (N, N),
        "(commands at agent 1, actuations at the world) of {N} each: a link closed"
    );
}

/// The emergency stop in a lab: agent 2's certificate may not put it (the
/// router denies it and robot 1 drives on), the operator's may
/// (`rendezvous stop --lab`: robot 1 stops at once while the controller's
/// commands go on); agent 2 started during the latch asks agent 1's latch
/// through the router and starts stopped; `rendezvous resume --lab`
/// releases both.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn in_a_lab_only_the_operator_stops_and_resumes() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("lab-estop");
    let lab = dir.join("lab");
    let ns = unique("lab-estop");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    lab_init(&lab, &ns, port, "1,2");
    let router_log = dir.join("router.log");
    let (mut router, endpoint) = lab_router(&lab, port, &router_log);
    // The robots' actuation, as the recorder sees it.
    let recorder = open_as(&lab, "recorder", &ns).await.expect("recorder");
    let (_actuation, seen) = record_arrivals::<Actuation>(&recorder, keys.all_actuation()).await;
    // The controller's commands at 30 Hz, with its own certificate.
    let controller = open_as(&lab, "controller", &ns)
        .await
        .expect("controller's certificate");
    let sender = send_commands(controller, keys.clone(), vec![1, 2], 0.1);
    let agent = |id: u32| {
        lab_agent(
            &lab,
            &format!("agent-{id}"),
            &ns,
            &endpoint,
            &["--id", &id.to_string(), "--driver", "sim"],
            &dir.join(format!("agent-{id}.log")),
        )
    };
    let moving_since = |id: u32, from: Instant| {
        seen.lock()
            .unwrap()
            .iter()
            .filter(|(t, a)| *t >= from && a.robot_id == id && a.wheels != WheelSpeeds::STOP)
            .count()
    };
    let logs = || {
        ["agent-1.log", "agent-2.log"]
            .iter()
            .map(|f| std::fs::read_to_string(dir.join(f)).unwrap_or_default())
            .collect::<Vec<_>>()
            .join("\n---\n")
    };
    let _agent1 = agent(1);
    let start = Instant::now();
    while moving_since(1, start) < 10 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "robot 1 never drove:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Agent 2's certificate: denied; robot 1 drives on.
    let agent2 = open_as(&lab, "agent-2", &ns).await.expect("agent-2");
    let forged = agent2
        .declare_publisher(keys.estop())
        .await
        .expect("publisher");
    let forged_at = put_stops(&forged, "forged").await;
    assert!(
        moving_since(1, forged_at) >= 15,
        "agent 2's stop reached agent 1:\n{}",
        logs()
    );
    let stopped_at = |from: Instant| {
        seen.lock()
            .unwrap()
            .iter()
            .find(|(t, a)| *t >= from && a.robot_id == 1 && a.wheels == WheelSpeeds::STOP)
            .map(|(t, _)| *t)
    };
    assert_eq!(
        stopped_at(forged_at),
        None,
        "robot 1 stopped on a forged stop"
    );
    // The read-only observer: `rendezvous nodes --lab` (its credentials)
    // sees the agent; its stop is denied too, and its console token does
    // not make it an operator.
    // `rendezvous VERB --lab` (stop and resume with the operator's
    // credentials, nodes with the observer's).
    let operator = |verb: &'static str| {
        let a = args(&[
            verb,
            "--lab",
            &s(&lab),
            "--connect",
            &endpoint,
            "--namespace",
            &ns,
        ]);
        tokio::task::spawn_blocking(move || run_status("rendezvous", &a, Duration::from_secs(30)))
    };
    let (status, listed, stderr) = operator("nodes").await.expect("rendezvous nodes");
    assert!(status.success(), "{status}: {stderr}");
    assert!(
        listed
            .lines()
            .any(|l| l.starts_with("agent") && l.trim_end().ends_with(" 1")),
        "{listed}"
    );
    let observer = open_as(&lab, "observer", &ns).await.expect("observer");
    let _console = observer
        .liveliness()
        .declare_token(keys.console("observer"))
        .await
        .expect("a token (denied at the router)");
    let observer_stop = observer
        .declare_publisher(keys.estop())
        .await
        .expect("publisher");
    let observed_at = put_stops(&observer_stop, "an observer's").await;
    assert_eq!(
        stopped_at(observed_at),
        None,
        "robot 1 stopped on an observer's stop"
    );

    // The operator's: latched, confirmed.
    let asked = Instant::now();
    let (status, _, stderr) = operator("stop").await.expect("rendezvous stop");
    assert!(status.success(), "{status}: {stderr}\n{}", logs());
    assert!(stderr.contains("agent/1: latched"), "{stderr}");
    let stop = stopped_at(asked).expect("robot 1 stopped");
    eprintln!(
        "lab e-stop: robot 1 stopped {:?} after `rendezvous stop` started",
        stop.duration_since(asked)
    );
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(
        moving_since(1, stop + Duration::from_millis(50)),
        0,
        "robot 1 drove while latched"
    );
    // Agent 2 starts during the latch: stopped, though commanded.
    let _agent2 = agent(2);
    let started = Instant::now();
    while seen
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, a)| *t >= started && a.robot_id == 2)
        .count()
        < 30
    {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "agent 2 never ticked:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert_eq!(moving_since(2, started), 0, "robot 2 drove while latched");
    assert!(logs().contains("starting stopped"), "{}", logs());

    let (status, _, stderr) = operator("resume").await.expect("rendezvous resume");
    assert!(status.success(), "{status}: {stderr}");
    let resumed = Instant::now();
    while moving_since(1, resumed) < 5 || moving_since(2, resumed) < 5 {
        assert!(
            resumed.elapsed() < Duration::from_secs(10),
            "the robots did not drive after the resume:\n{}",
            logs()
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    sender.abort();
    let _ = agent2.close().await;
    let _ = observer.close().await;
    let _ = recorder.close().await;
    router.signal(nix::sys::signal::Signal::SIGTERM);
    let _ = router.wait_for_exit(Duration::from_secs(10));
    let log = std::fs::read_to_string(&router_log).expect("router log");
    assert!(
        log.lines()
            .any(|l| l.contains("unauthorized") && l.contains("Put") && l.contains(&keys.estop())),
        "the router logged no denial of agent 2's stop"
    );
    for who in ["agent-2", "observer"] {
        assert!(
            log.lines().any(|l| l.contains("unauthorized")
                && l.contains(&format!("CertCommonName({who})"))
                && l.contains(&keys.estop())),
            "the router logged no denial of the {who}'s stop"
        );
    }
    assert!(
        log.lines().any(|l| l.contains("unauthorized")
            && l.contains("CertCommonName(observer)")
            && l.contains(&keys.console("observer"))),
        "the router logged no denial of the observer's console token"
    );
}

// ---- the lab's live view ----------------------------------------------------

type Wss =
    tokio_tungstenite::WebSocketStream<tokio_rustls::client::TlsStream<tokio::net::TcpStream>>;

/// A TLS client that trusts the CA of the lab in `lab` only.
fn trusting(lab: &Path) -> tokio_rustls::TlsConnector {
    use rustls::pki_types::pem::PemObject;
    let mut roots = rustls::RootCertStore::empty();
    let ca = std::fs::read(lab.join("ca/ca.pem")).expect("ca.pem");
    for cert in rustls::pki_types::CertificateDer::pem_slice_iter(&ca) {
        roots.add(cert.expect("a PEM certificate")).expect("a CA");
    }
    #[allow(deprecated)]
    let provider = std::sync::Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("TLS versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    tokio_rustls::TlsConnector::from(std::sync::Arc::new(config))
}

/// A Foxglove client of the view on 127.0.0.2:`port` over TLS (server name
/// `localhost`), asking for `path`, from a page of `origin` if given,
/// offering the protocol's older name.
async fn wss(
    tls: &tokio_rustls::TlsConnector,
    port: u16,
    path: &str,
    origin: Option<&str>,
) -> anyhow::Result<Result<Wss, (u16, String)>> {
    use tokio_tungstenite::tungstenite::client::IntoClientRequest;
    use tokio_tungstenite::tungstenite::http::HeaderValue;
    let tcp = tokio::net::TcpStream::connect(("127.0.0.2", port)).await?;
    let name = rustls::pki_types::ServerName::try_from("localhost")?;
    let stream = tls.connect(name, tcp).await?;
    let mut req = format!("wss://localhost:{port}{path}").into_client_request()?;
    let h = req.headers_mut();
    h.insert(
        "sec-websocket-protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    if let Some(o) = origin {
        h.insert("origin", HeaderValue::from_str(o)?);
    }
    match tokio_tungstenite::client_async(req, stream).await {
        Ok((ws, resp)) => {
            let chosen = resp.headers().get("sec-websocket-protocol");
            anyhow::ensure!(
                chosen.is_some_and(|v| v == "foxglove.websocket.v1"),
                "answered {chosen:?}"
            );
            Ok(Ok(ws))
        }
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => {
            let body = resp
                .body()
                .as_ref()
                .map(|b| String::from_utf8_lossy(b).into_owned())
                .unwrap_or_default();
            Ok(Err((resp.status().as_u16(), body)))
        }
        Err(e) => Err(e.into()),
    }
}

/// `view --lab`: `wss://` with the lab's view certificate (a client that
/// trusts another lab's CA, or speaks plain `ws://`, gets no session); a
/// client without the lab's token, with another token, or from a page of an
/// unknown origin is refused with the reason before the Foxglove server
/// sees it; with the token, a legacy-named client gets its session
/// (`serverInfo` first).
#[tokio::test(flavor = "multi_thread")]
async fn the_labs_view_serves_wss_and_admits_only_the_labs_token() {
    use futures_util::StreamExt;
    use tokio_tungstenite::tungstenite::Message;
    let dir = temp_dir("lab-view");
    let (lab, other) = (dir.join("lab"), dir.join("other"));
    let ns = unique("lab-view");
    let port = free_port();
    lab_init(&lab, &ns, port, "1");
    lab_init(&other, &ns, port, "1");
    let token = std::fs::read_to_string(lab.join("view-token")).expect("view-token");
    let token = token.trim();
    assert!(
        token.len() == 64 && token.bytes().all(|b| b.is_ascii_hexdigit()),
        "{token}"
    );
    assert_eq!(mode(&lab.join("view-token")), 0o600);
    assert_eq!(mode(&lab.join("keys/view.key")), 0o600);
    let other_token = std::fs::read_to_string(other.join("view-token")).expect("token");
    assert_ne!(other_token.trim(), token);
    let (_router, _) = lab_router(&lab, port, &dir.join("router.log"));
    let port_file = dir.join("view.port");
    let log = dir.join("view.log");
    let _view = Guard::spawn(
        "view",
        "rendezvous",
        &args(&[
            "view",
            "--lab",
            &s(&lab),
            "--namespace",
            &ns,
            "--host",
            "127.0.0.2",
            "--port",
            "0",
            "--port-file",
            &s(&port_file),
        ]),
        &log,
    )
    .expect("view starts");
    let view_port = tests::wait_for_port_file(&port_file, &log, Duration::from_secs(30));
    let tls = trusting(&lab);
    // Refused, each with its status and reason.
    for (path, origin, status, says) in [
        ("/", None, 401, "view-token"),
        ("/?token=00", None, 401, "not this lab's"),
        (
            &format!("/?token={}", other_token.trim()) as &str,
            None,
            401,
            "not this lab's",
        ),
        (
            &format!("/?token={token}"),
            Some("https://evil.example"),
            403,
            "--allow-origin https://evil.example",
        ),
    ] {
        let answer =
            tokio::time::timeout(Duration::from_secs(10), wss(&tls, view_port, path, origin))
                .await
                .expect("answered in time")
                .expect("a TLS session");
        let Err((got, body)) = answer else {
            panic!("{path} {origin:?}: admitted");
        };
        assert_eq!(got, status, "{path} {origin:?}: {body}");
        assert!(body.contains(says), "{path} {origin:?}: {body}");
    }
    // Another lab's CA does not trust the view's certificate.
    let refused = wss(
        &trusting(&other),
        view_port,
        &format!("/?token={token}"),
        None,
    )
    .await;
    let Err(e) = refused else {
        panic!("a certificate of another CA was trusted");
    };
    assert!(e.to_string().to_lowercase().contains("certificate"), "{e}");
    // Plain WebSocket to the TLS port: no session.
    let plain = tokio::time::timeout(
        Duration::from_secs(10),
        tokio_tungstenite::connect_async(format!("ws://127.0.0.2:{view_port}/?token={token}")),
    )
    .await
    .expect("answered in time");
    assert!(plain.is_err(), "plain ws:// got a session");
    // The lab's token (in the URL; a page of the Foxglove app): a session.
    for (path, origin) in [
        (format!("/?token={token}"), None),
        (format!("/?token={token}"), Some("https://app.foxglove.dev")),
    ] {
        let mut ws = wss(&tls, view_port, &path, origin)
            .await
            .expect("TLS")
            .unwrap_or_else(|(status, body)| panic!("{origin:?}: refused {status}: {body}"));
        let first = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a first message in time")
            .expect("a message")
            .expect("a frame");
        let Message::Text(t) = first else {
            panic!("{first:?}")
        };
        let v: Value = serde_json::from_str(t.as_str()).expect("JSON");
        assert_eq!(v["op"], "serverInfo", "{v}");
        assert!(v["name"].as_str().unwrap_or("").contains(&ns), "{v}");
    }
    // Foxglove's own protocol library (Node.js's TLS, trusting the lab's
    // CA): refused without the token, a session with it.
    let ca = s(&lab.join("ca/ca.pem"));
    let flags = ["--ca", &ca, "--servername", "localhost"];
    let url = format!("wss://127.0.0.2:{view_port}/");
    let refused = crate::foxglove::ws_protocol_client(&url, 20, &flags).await;
    assert_eq!(refused["ok"], false, "{refused}");
    assert_eq!(refused["status"], 401, "{refused}");
    assert!(
        refused["body"]
            .as_str()
            .unwrap_or("")
            .contains("view-token"),
        "{refused}"
    );
    let url = format!("wss://127.0.0.2:{view_port}/?token={token}");
    let mut with_token = flags.to_vec();
    with_token.extend(["--exit-on-info", "1"]);
    let admitted = crate::foxglove::ws_protocol_client(&url, 20, &with_token).await;
    assert_eq!(admitted["ok"], true, "{admitted}");
    assert_eq!(admitted["protocol"], "foxglove.websocket.v1", "{admitted}");
    assert_eq!(admitted["firstOp"], "serverInfo", "{admitted}");
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(text.contains("wss://127.0.0.2:"), "{text}");
}

// ---- base stations, ROS 2 robots and the replay in a lab -------------------

/// What `robot-agent` as node `name` of `lab` is started with, beside
/// `extra`.
fn lab_agent(
    lab: &Path,
    name: &str,
    ns: &str,
    endpoint: &str,
    extra: &[&str],
    log: &Path,
) -> Guard {
    let connection = system::nodes::Connection {
        peer_links: false,
        endpoint: endpoint.to_string(),
        namespace: ns.to_string(),
        exit_with_parent: true,
        lab: Some(lab.to_path_buf()),
    };
    let mut a = args(extra);
    a.extend(connection.args(name));
    Guard::spawn(name, "robot-agent", &a, log).expect("agent starts")
}

/// `lab init --base-station rack=1-2 --ros2 bridge --ros2-topic
/// /robot{id}/cmd_vel`, through the lab's router: the base station drives
/// robots 1 and 2 with its one certificate and cannot drive robot 3 (the
/// router denies it robot 3's commands); robot 3's agent puts its ROS 2
/// commands, which the `ros2` identity receives, and another agent's forged
/// ROS 2 command does not arrive; the replay identity may put camera points
/// and not commands.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn a_labs_base_station_ros2_robots_and_replay_have_their_rights_only() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("lab-more");
    let lab = dir.join("lab");
    let ns = unique("lab-more");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    run_to_end(
        "rendezvous",
        &args(&[
            "lab",
            "init",
            "--robots",
            "1,2,3",
            "--router",
            &format!("tls/127.0.0.1:{port}"),
            "--namespace",
            &ns,
            "--out",
            &s(&lab),
            "--base-station",
            "rack=1-2",
            "--ros2",
            "bridge",
            "--ros2-topic",
            "/robot{id}/cmd_vel",
        ]),
        Duration::from_secs(30),
    );
    for f in [
        "clients/base-rack.json5",
        "clients/ros2.json5",
        "clients/replay.json5",
    ] {
        assert!(lab.join(f).is_file(), "{f}");
        assert_eq!(mode(&lab.join(f)), 0o600, "{f}");
    }
    let (_router, endpoint) = lab_router(&lab, port, &dir.join("router.log"));
    let recorder = open_as(&lab, "recorder", &ns).await.expect("recorder");
    let (_actuation, seen) = record_arrivals::<Actuation>(&recorder, keys.all_actuation()).await;
    // The camera points' samples, whatever they hold.
    let points = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counter = points.clone();
    let _points = recorder
        .declare_subscriber(keys.all_camera_points())
        .callback(move |_| {
            counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        })
        .await
        .expect("subscribe");
    let (_cmds, cmds) = record_arrivals::<VelocityCommand>(&recorder, keys.all_cmd_vel()).await;
    // The ROS 2 side: what arrives on robot 3's velocity key.
    let ros2 = open_as(&lab, "ros2", &ns).await.expect("the ros2 identity");
    let twists: std::sync::Arc<std::sync::Mutex<Vec<protocol::agent_to_ros2::Twist>>> =
        Default::default();
    let sink = twists.clone();
    let _twist_sub = ros2
        .declare_subscriber("robot3/cmd_vel")
        .callback(move |s| {
            let bytes = s.payload().to_bytes();
            // A forged payload that is not CDR counts too.
            let t = protocol::agent_to_ros2::decode_twist(&bytes).unwrap_or(
                protocol::agent_to_ros2::Twist {
                    linear: [f64::NAN; 3],
                    angular: [f64::NAN; 3],
                },
            );
            sink.lock().unwrap().push(t);
        })
        .await
        .expect("subscribe");
    let controller = open_as(&lab, "controller", &ns).await.expect("controller");
    let sender = send_commands(controller, keys.clone(), vec![1, 2, 3], 0.1);
    let _base = lab_agent(
        &lab,
        "base-rack",
        &ns,
        &endpoint,
        &["--ids", "1-2", "--driver", "sim"],
        &dir.join("base.log"),
    );
    let _ros = lab_agent(
        &lab,
        "agent-3",
        &ns,
        &endpoint,
        &[
            "--id",
            "3",
            "--driver",
            "ros2-bridge",
            "--topic",
            "/robot{id}/cmd_vel",
        ],
        &dir.join("agent-3.log"),
    );
    // The base station's certificate for robot 3 (a simulated robot): denied
    // its commands and its actuation (only a simulated robot's agent puts
    // actuation, so robot 3's is this one's alone).
    let _wrong = lab_agent(
        &lab,
        "base-rack",
        &ns,
        &endpoint,
        &["--id", "3", "--driver", "sim"],
        &dir.join("wrong.log"),
    );
    let driving = |id: u32| {
        seen.lock()
            .unwrap()
            .iter()
            .filter(|(_, a)| a.robot_id == id && a.wheels != WheelSpeeds::STOP)
            .count()
    };
    let until = Instant::now() + Duration::from_secs(20);
    while driving(1) < 10 || driving(2) < 10 || twists.lock().unwrap().len() < 10 {
        assert!(
            Instant::now() < until,
            "robots 1, 2 drove {} and {} times, robot 3 got {} ROS 2 commands\n{}\n{}",
            driving(1),
            driving(2),
            twists.lock().unwrap().len(),
            std::fs::read_to_string(dir.join("base.log")).unwrap_or_default(),
            std::fs::read_to_string(dir.join("agent-3.log")).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    // Robot 3's commands, as the agent sent them: 0.02 m/s, 0.1 rad/s.
    for t in twists.lock().unwrap().iter().filter(|t| t.linear[0] != 0.0) {
        assert!((t.linear[0] - 0.02).abs() < 1e-12, "{t:?}");
        assert!((t.angular[2] - 0.1).abs() < 1e-12, "{t:?}");
    }
    // Another agent's forged ROS 2 command, the replay's forged command
    // and its (allowed) camera points.
    let agent1 = open_as(&lab, "agent-1", &ns).await.expect("agent-1");
    let replay = open_as(&lab, "replay", &ns).await.expect("replay");
    let forged_ros2 = agent1.declare_publisher("robot3/cmd_vel").await.unwrap();
    let forged_cmd = replay.declare_publisher(keys.cmd_vel(3)).await.unwrap();
    let camera = replay
        .declare_publisher(keys.camera_points("cam0"))
        .await
        .unwrap();
    let n_twists = twists.lock().unwrap().len();
    sender.abort();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let quiet_twists = twists.lock().unwrap().len();
    let controller_cmds = cmds.lock().unwrap().len();
    for i in 0..20u64 {
        let _ = forged_ros2.put(vec![0u8, 1, 0, 0, 0xde, 0xad]).await;
        let cmd = VelocityCommand {
            robot_id: 3,
            sequence: 1_000_000 + i,
            frame: 1_000_000 + i,
            stamp_s: protocol::transport::unix_time_s(),
            valid_for_s: 0.5,
            linear_mps: 0.3,
            angular_radps: 0.0,
        };
        let _ = forged_cmd.put(encode(&cmd)).await;
        let _ = camera.put(vec![1u8, 2, 3]).await;
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(n_twists <= quiet_twists);
    // Robot 3's agent stops putting once the commands stop (its watchdog
    // stop), so what arrived after is its stop, never the forged bytes.
    for t in twists.lock().unwrap()[quiet_twists..].iter() {
        assert!(!t.linear[0].is_nan(), "a forged ROS 2 command arrived");
    }
    assert_eq!(
        seen.lock()
            .unwrap()
            .iter()
            .filter(|(_, a)| a.robot_id == 3)
            .count(),
        0,
        "the base station's certificate drove robot 3"
    );
    assert_eq!(
        cmds.lock().unwrap().len(),
        controller_cmds,
        "the replay's command arrived"
    );
    let points = points.load(std::sync::atomic::Ordering::Relaxed);
    assert!(points >= 15, "the replay's camera points: {points}");
    let _ = (
        recorder.close().await,
        ros2.close().await,
        agent1.close().await,
    );
    let _ = replay.close().await;
}

/// The agent-2 row of `rendezvous nodes --lab`'s denials: how many puts
/// of its the router's access control dropped (0 when none).
fn denied_puts_of_agent_2(lab: &Path, ns: &str) -> u64 {
    let out = run_to_end(
        "rendezvous",
        &args(&[
            "nodes",
            "--lab",
            &s(lab),
            "--namespace",
            ns,
            "--wait-ms",
            "300",
        ]),
        Duration::from_secs(20),
    );
    assert!(out.contains("denied by the lab's access control"), "{out}");
    out.lines()
        .filter_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.first() == Some(&"agent-2") && w.get(2) == Some(&"put"))
                .then(|| w[1].parse::<u64>().ok())
                .flatten()
        })
        .sum()
}

/// Denials counted: a put on robot 1's commands with agent 2's
/// certificate is dropped by the router's access control, and `rendezvous
/// nodes --lab` (the observer's credentials, reading the router's metrics
/// in its admin space) counts it under `agent-2` within a second; a
/// controller's certificate may not read those metrics.
// The lock only keeps timed systems off the cores while this runs.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn a_forged_put_is_counted_in_nodes() {
    let _short = tests::short_processes();
    let dir = temp_dir("lab-denials");
    let lab = dir.join("lab");
    let ns = unique("denials");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    lab_init(&lab, &ns, port, "1,2");
    let (_router, _) = lab_router(&lab, port, &dir.join("router.log"));
    let agent2 = open_as(&lab, "agent-2", &ns).await.expect("agent-2");
    let before = denied_puts_of_agent_2(&lab, &ns);
    let cmd = VelocityCommand {
        robot_id: 1,
        sequence: 1,
        frame: 0,
        stamp_s: 0.0,
        valid_for_s: 1.0,
        linear_mps: 0.01,
        angular_radps: 0.0,
    };
    let forged = Instant::now();
    for _ in 0..3 {
        agent2
            .put(keys.cmd_vel(1), encode(&cmd))
            .await
            .expect("put");
    }
    // The first `nodes` after the puts counts them (a `nodes` takes about
    // half a second; a second look, should the first start too early).
    let mut after = denied_puts_of_agent_2(&lab, &ns);
    if after < before + 3 {
        after = denied_puts_of_agent_2(&lab, &ns);
    }
    assert!(
        after >= before + 3,
        "the forged puts were not counted: {before} before, {after} after"
    );
    eprintln!(
        "3 forged puts counted under agent-2 ({before} -> {after}) {:.2} s after they were sent",
        forged.elapsed().as_secs_f64()
    );
    // The controller's certificate: no answer from the admin space.
    let controller = open_as(&lab, "controller", &ns).await.expect("controller");
    let replies = controller
        .get("@/*/router/metrics")
        .timeout(Duration::from_millis(500))
        .await
        .expect("query");
    let mut answered = 0;
    while let Ok(reply) = replies.recv_async().await {
        answered += reply.result().is_ok() as u32;
    }
    assert_eq!(answered, 0, "a controller read the router's metrics");
}

/// Several cameras in a lab (`lab init --cameras a,b`), through the real
/// TLS router's access control: camera a's unit reads camera a's points
/// and puts motion vectors that robot 1's agent receives; a vector under
/// camera b's name or a velocity command from that unit never arrive, nor
/// a vector for camera a put by camera b's unit.
// The lock only keeps timed systems off the cores while this runs.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn a_cameras_unit_may_drive_robots_under_its_own_name_only() {
    let _short = tests::short_processes();
    let dir = temp_dir("lab-units");
    let lab = dir.join("lab");
    let ns = unique("lab-units");
    let keys = Keys::new(&ns).expect("namespace");
    let port = free_port();
    lab_init_with(&lab, &ns, port, "1,2", &["--cameras", "a,b"]);
    let (_router, _) = lab_router(&lab, port, &dir.join("router.log"));
    let agent = open_as(&lab, "agent-1", &ns).await.expect("agent-1");
    let unit_a = open_as(&lab, "unit-a", &ns).await.expect("unit-a");
    let unit_b = open_as(&lab, "unit-b", &ns).await.expect("unit-b");
    let camera_a = open_as(&lab, "camera-a", &ns).await.expect("camera-a");
    let (_m, motions) =
        record_arrivals::<protocol::UnitMotion>(&agent, keys.all_unit_motions(1)).await;
    let (_c, commands) = record_arrivals::<VelocityCommand>(&agent, keys.cmd_vel(1)).await;
    let (_p, points) =
        record_arrivals::<protocol::ImagePoints>(&unit_a, keys.camera_points("a")).await;
    let vector = |camera: &str, frame: u64| protocol::UnitMotion {
        robot_id: 1,
        frame,
        stamp_s: 1.0,
        valid_for_s: 0.5,
        ahead_m: 0.1,
        left_m: 0.0,
        camera_id: camera.into(),
        scale_refs: vec![],
        neighbours: vec![],
    };
    let frame = protocol::ImagePoints {
        camera_id: "a".into(),
        frame: 3,
        capture_time_s: 1.0,
        observations: protocol::ImageObservations {
            image_size: protocol::ImageSize::new(640, 480),
            robots: vec![],
            landmarks: vec![],
        },
    };
    let cmd = VelocityCommand {
        robot_id: 1,
        sequence: 1,
        frame: 0,
        stamp_s: 0.0,
        valid_for_s: 1.0,
        linear_mps: 0.01,
        angular_radps: 0.0,
    };
    let start = Instant::now();
    while motions.lock().unwrap().is_empty() || points.lock().unwrap().is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the unit's vector or its camera's frame never arrived"
        );
        for (session, key, bytes) in [
            (&unit_a, keys.unit_motion(1, "a"), encode(&vector("a", 3))),
            (&unit_a, keys.unit_motion(1, "b"), encode(&vector("b", 3))),
            (&unit_a, keys.cmd_vel(1), encode(&cmd)),
            // Unit b forging a's vector (told apart by its frame).
            (&unit_b, keys.unit_motion(1, "a"), encode(&vector("a", 99))),
            (&camera_a, keys.camera_points("a"), encode(&frame)),
        ] {
            session.put(key, bytes).await.expect("put");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // What was denied would have arrived by now with the allowed ones.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let got = motions.lock().unwrap().clone();
    assert!(
        got.iter().all(|(_, m)| m.camera_id == "a" && m.frame == 3),
        "{got:?}"
    );
    assert!(
        commands.lock().unwrap().is_empty(),
        "a unit's command arrived"
    );
}
