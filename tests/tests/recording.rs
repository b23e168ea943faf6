//! Recordings, replay and figures, with real binaries: a recorded fig5 run
//! read back with the `mcap` crate against the nodes' own counters and the
//! JSON Schemas (checked by the `jsonschema` crate); a recorder killed with
//! SIGKILL leaves a readable file; a replay into a fresh controller
//! reproduces the recorded commands exactly; the figures' CSVs hold the
//! recording's numbers; the noise sweep over processes.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use protocol::transport::decode_sample;
use protocol::{
    decode, ControllerStatus, ImagePoints, Keys, NodeStatus, VelocityCommand, WorldState,
};
use serde_json::Value;
use tests::{
    binaries, client_args, client_connect, lockstep_systems, one_system_at_a_time, scenario_path,
    start_router, temp_dir, unique, Guard,
};

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Every message of an MCAP file, with the `mcap` crate; the file may be
/// cut off (reading stops at the first bad record).
struct Msg {
    topic: String,
    encoding: String,
    schema: Option<(String, Vec<u8>)>,
    data: Vec<u8>,
}

fn read_mcap(bytes: &[u8]) -> (Vec<Msg>, bool) {
    let mut out = Vec::new();
    let stream = mcap::MessageStream::new_with_options(
        bytes,
        enumset::enum_set!(mcap::read::Options::IgnoreEndMagic),
    )
    .expect("MCAP magic");
    for m in stream {
        match m {
            Ok(m) => out.push(Msg {
                topic: m.channel.topic.clone(),
                encoding: m.channel.message_encoding.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.data.to_vec())),
                data: m.data.to_vec(),
            }),
            Err(_) => return (out, true),
        }
    }
    (out, false)
}

fn count_csv_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .take_while(|l| !l.is_empty())
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn a_recorded_run_has_every_message_its_nodes_counted() {
    let _lockstep = lockstep_systems();
    // The suite's one fig5 run (lockstep, recorded), read only.
    let dir = tests::fig5_lockstep_run();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let (all, cut) = read_mcap(&bytes);
    assert!(!cut, "a finished recording reads to its end");
    // The system's own channels (the Foxglove ones, `/floor/scene` and
    // the like, are tests/tests/foxglove.rs's).
    let messages: Vec<Msg> = all
        .into_iter()
        .filter(|m| !m.topic.starts_with('/'))
        .collect();

    // Counts per topic, JSON and raw channels alike.
    let mut json: BTreeMap<&str, u64> = BTreeMap::new();
    let mut raw: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &messages {
        match m.encoding.as_str() {
            "json" => *json.entry(m.topic.as_str()).or_default() += 1,
            "rendezvous-postcard" => {
                *raw.entry(m.topic.strip_prefix("raw/").unwrap())
                    .or_default() += 1
            }
            other => panic!("unexpected encoding {other}"),
        }
    }
    assert_eq!(json, raw, "every message on both channels");
    let nodes = &summary["nodes"];
    let sent = |node: &str| {
        nodes[node]["counters"]["sent"]
            .as_u64()
            .unwrap_or_else(|| panic!("{node}: {nodes}"))
    };
    let frames = summary["frames"].as_u64().unwrap();
    assert_eq!(json["camera/cam0/points"], sent("camera-cam0"));
    assert_eq!(json["camera/cam0/points"], frames);
    assert_eq!(json["world/state"], frames);
    let commands: u64 = (1..=4)
        .map(|r| json[format!("robot/{r}/cmd_vel").as_str()])
        .sum();
    assert_eq!(commands, sent("controller-0"));
    for r in 1..=4 {
        assert_eq!(
            json[format!("robot/{r}/actuation").as_str()],
            sent(&format!("agent-{r}")),
            "agent {r}"
        );
    }
    assert!(json.keys().any(|k| k.starts_with("node/")), "{json:?}");
    assert_eq!(json["controller/status"], frames);

    // JSON messages validate against the schema stored with their channel,
    // and equal their raw twins decoded.
    let mut validators: BTreeMap<String, jsonschema::Validator> = BTreeMap::new();
    let mut checked = 0;
    let raw_by_topic: BTreeMap<&str, Vec<&Msg>> = messages
        .iter()
        .filter(|m| m.encoding != "json")
        .fold(BTreeMap::new(), |mut acc, m| {
            acc.entry(m.topic.strip_prefix("raw/").unwrap())
                .or_default()
                .push(m);
            acc
        });
    let mut index: BTreeMap<&str, usize> = BTreeMap::new();
    for m in messages.iter().filter(|m| m.encoding == "json") {
        let (name, schema) = m.schema.as_ref().expect("JSON channels carry a schema");
        let validator = validators.entry(name.clone()).or_insert_with(|| {
            let schema: Value = serde_json::from_slice(schema).expect("schema JSON");
            jsonschema::validator_for(&schema).unwrap_or_else(|e| panic!("{name}: {e}"))
        });
        let value: Value = serde_json::from_slice(&m.data).unwrap();
        if let Err(e) = validator.validate(&value) {
            panic!("{} ({name}) does not validate: {e}", m.topic);
        }
        let k = index.entry(m.topic.as_str()).or_default();
        let twin = raw_by_topic[m.topic.as_str()][*k];
        *k += 1;
        let again = match name.as_str() {
            "rendezvous.ImagePoints" => {
                serde_json::to_value(decode::<ImagePoints>(&twin.data).unwrap())
            }
            "rendezvous.WorldState" => {
                serde_json::to_value(decode::<WorldState>(&twin.data).unwrap())
            }
            "rendezvous.VelocityCommand" => {
                serde_json::to_value(decode::<VelocityCommand>(&twin.data).unwrap())
            }
            "rendezvous.ControllerStatus" => {
                serde_json::to_value(decode::<ControllerStatus>(&twin.data).unwrap())
            }
            "rendezvous.NodeStatus" => {
                serde_json::to_value(decode::<NodeStatus>(&twin.data).unwrap())
            }
            "rendezvous.Actuation" => {
                serde_json::to_value(decode::<protocol::Actuation>(&twin.data).unwrap())
            }
            other => panic!("unexpected schema {other}"),
        }
        .unwrap();
        assert_eq!(again, value, "{}", m.topic);
        checked += 1;
    }
    assert_eq!(checked, json.values().sum::<u64>());
    assert!(validators.len() >= 6, "{:?}", validators.keys());

    // A wrong message does not validate (the schemas constrain something).
    let v = &validators["rendezvous.VelocityCommand"];
    assert!(!v.is_valid(&serde_json::json!({"robot_id": "one"})));

    // The figures and their CSVs, against the recording.
    let figures = dir.join("figures");
    for panel in [
        "a-top-view",
        "b-image-traces",
        "c-homography",
        "d-velocities",
        "e-formation-error",
    ] {
        for ext in ["png", "svg", "csv"] {
            let f = figures.join(format!("{panel}.{ext}"));
            let len = std::fs::metadata(&f)
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()))
                .len();
            assert!(len > 1000, "{} is {len} bytes", f.display());
        }
    }
    let png = std::fs::read(figures.join("a-top-view.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let decoded = |topic: &str| -> Vec<&Msg> { raw_by_topic[topic].clone() };
    let points: Vec<ImagePoints> = decoded("camera/cam0/points")
        .iter()
        .map(|m| decode(&m.data).unwrap())
        .collect();
    let world: Vec<WorldState> = decoded("world/state")
        .iter()
        .map(|m| decode(&m.data).unwrap())
        .collect();
    let status: Vec<ControllerStatus> = decoded("controller/status")
        .iter()
        .map(|m| decode(&m.data).unwrap())
        .collect();
    let b = count_csv_rows(&figures.join("b-image-traces.csv"));
    assert_eq!(
        b.len(),
        points
            .iter()
            .map(|p| p.observations.robots.len())
            .sum::<usize>()
    );
    let first = &points[0].observations.robots[0];
    assert_eq!(b[0][2].parse::<u32>().unwrap(), first.id);
    assert_eq!(b[0][3].parse::<f64>().unwrap(), first.pixel.u);
    let a = count_csv_rows(&figures.join("a-top-view.csv"));
    assert_eq!(a.len(), world.len() * 4);
    let last = world.last().unwrap();
    let row = &a[a.len() - 1];
    assert_eq!(row[2].parse::<f64>().unwrap(), last.robots[3].pose.x_m);
    let c = count_csv_rows(&figures.join("c-homography.csv"));
    assert_eq!(c.len(), status.len());
    let mid = status.len() / 2;
    assert_eq!(
        c[mid][2].parse::<f64>().unwrap(),
        status[mid].homography.unwrap()[0]
    );
    assert_eq!(
        c[mid][9].parse::<f64>().unwrap(),
        status[mid].target_homography.unwrap()[3]
    );
    let e = count_csv_rows(&figures.join("e-formation-error.csv"));
    assert_eq!(e.len(), status.len());
    assert_eq!(
        e[mid][3].parse::<f64>().unwrap(),
        status[mid].formation_error_percent.unwrap()
    );
    let d = count_csv_rows(&figures.join("d-velocities.csv"));
    assert_eq!(
        d.len(),
        status.iter().map(|s| s.robots.len()).sum::<usize>()
    );
    // `rendezvous plot` on the same file writes the same CSV.
    let again = temp_dir("replot");
    let out = std::process::Command::new(binaries().join("rendezvous"))
        .args(["plot", &s(&dir.join("run.mcap")), "--out", &s(&again)])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        std::fs::read(again.join("c-homography.csv")).unwrap(),
        std::fs::read(figures.join("c-homography.csv")).unwrap()
    );

    // Replay the camera's points into a fresh controller: it answers every
    // frame with exactly the recorded commands.
    replay_into_fresh_controller(dir, &raw_by_topic);
    replay_never_drives_robots_by_default(dir, &raw_by_topic);
}

/// `rendezvous replay` leaves the commands and the target out unless asked
/// (`--commands`), and refuses a namespace where an agent is alive unless
/// told `--into-live-agents`, before it publishes anything.
fn replay_never_drives_robots_by_default(run: &Path, recorded: &BTreeMap<&str, Vec<&Msg>>) {
    let dir = temp_dir("replay-safe");
    let namespace = format!("test/{}", unique("replay-safe"));
    let (_router, endpoint) = start_router(&dir).expect("router");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let replay = |extra: &[&str], log: &str| -> (bool, String) {
        // The keys nobody here reads wait 3 s for a reader, then go anyway.
        let mut args = vec![
            "replay".to_string(),
            s(&run.join("run.mcap")),
            "--fast".into(),
            "--wait-readers-s".into(),
            "3".into(),
        ];
        args.extend(extra.iter().map(|a| a.to_string()));
        args.extend(client_args(&endpoint, &namespace));
        let log = dir.join(log);
        let mut p = Guard::spawn("replay", "rendezvous", &args, &log).unwrap();
        let status = p
            .wait_for_exit(Duration::from_secs(120))
            .expect("replay ends");
        (
            status.success(),
            std::fs::read_to_string(&log).unwrap_or_default(),
        )
    };
    runtime.block_on(async {
        let session = client_connect(&endpoint, &namespace).open().await.unwrap();
        // Only the keys that tell (this process shares the machine with
        // the timed tests: the whole namespace at --fast is a burst).
        let subscribe = |key: String| {
            let session = session.clone();
            async move {
                session
                    .declare_subscriber(key)
                    .with(zenoh::handlers::FifoChannel::new(100_000))
                    .await
                    .unwrap()
            }
        };
        let subs = [
            subscribe(format!("{namespace}/robot/*/cmd_vel")).await,
            subscribe(format!("{namespace}/target")).await,
            subscribe(format!("{namespace}/camera/*/points")).await,
        ];
        // Counts by relative key of what arrived until 3 s without any.
        let drain = || async {
            let mut got: BTreeMap<String, usize> = BTreeMap::new();
            loop {
                let sample = tokio::select! {
                    s = subs[0].recv_async() => s,
                    s = subs[1].recv_async() => s,
                    s = subs[2].recv_async() => s,
                    _ = tokio::time::sleep(Duration::from_secs(3)) => break,
                };
                let Ok(sample) = sample else { break };
                let key = sample.key_expr().as_str();
                let rel = key.strip_prefix(&format!("{namespace}/")).unwrap_or(key);
                *got.entry(rel.to_string()).or_default() += 1;
            }
            got
        };
        let moving = |k: &str| k == "target" || k.ends_with("/cmd_vel");
        // By default: everything but the commands and the target.
        let (ok, log) = replay(&[], "default.log");
        assert!(ok, "{log}");
        let got = drain().await;
        assert!(got.keys().all(|k| !moving(k)), "{got:?}");
        assert_eq!(
            got.get("camera/cam0/points").copied(),
            recorded.get("camera/cam0/points").map(|m| m.len()),
            "{got:?}"
        );
        // An agent alive in the namespace: refused, with the way out.
        let token = session
            .liveliness()
            .declare_token(format!("{namespace}/alive/agent/7"))
            .await
            .unwrap();
        let (ok, log) = replay(&["--commands"], "live.log");
        assert!(!ok, "replayed into a live agent: {log}");
        assert!(
            log.contains("agents are alive")
                && log.contains("(robots 7)")
                && log.contains("--into-live-agents"),
            "{log}"
        );
        assert!(drain().await.is_empty(), "published before refusing");
        // Asked for both: the commands and the target too.
        let (ok, log) = replay(&["--commands", "--into-live-agents"], "asked.log");
        assert!(ok, "{log}");
        let got = drain().await;
        for (key, msgs) in recorded.iter().filter(|(k, _)| moving(k)) {
            assert_eq!(got.get(*key).copied(), Some(msgs.len()), "{key}: {got:?}");
        }
        drop(token);
        let _ = session.close().await;
    });
}

fn replay_into_fresh_controller(run: &Path, recorded: &BTreeMap<&str, Vec<&Msg>>) {
    let dir = temp_dir("replay");
    let namespace = format!("test/{}", unique("replay"));
    let (_router, endpoint) = start_router(&dir).expect("router");
    let mut args = vec![
        "run".into(),
        "--target".into(),
        s(&run.join("target.json")),
        "--settings".into(),
        s(&run.join("controller.toml")),
        "--clock".into(),
        "lockstep".into(),
    ];
    args.extend(client_args(&endpoint, &namespace));
    let _controller = Guard::spawn(
        "controller",
        "controller-node",
        &args,
        &dir.join("controller.log"),
    )
    .unwrap();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    let got: BTreeMap<String, Vec<Vec<u8>>> = runtime.block_on(async {
        let session = client_connect(&endpoint, &namespace).open().await.unwrap();
        let keys = Keys::new(&namespace).unwrap();
        let sub = session
            .declare_subscriber(format!("{}/robot/*/cmd_vel", keys.namespace()))
            .with(zenoh::handlers::FifoChannel::new(100_000))
            .await
            .unwrap();
        // The controller declares itself alive once its command publishers
        // reach this reader; before that its first commands can go
        // nowhere (a publisher that knows no subscriber yet sends
        // nothing), and the replay waits only for its subscription.
        let alive = session
            .liveliness()
            .declare_subscriber(keys.alive(protocol::Role::Controller, "0"))
            .history(true)
            .await
            .unwrap();
        tokio::time::timeout(Duration::from_secs(30), alive.recv_async())
            .await
            .expect("the controller alive within 30 s")
            .expect("a liveliness sample");
        // As fast as it goes: the replay waits for the controller's
        // subscription, and a lockstep controller answers every frame in
        // order however fast they come (a real-time one keeps the newest).
        let mut replay_args = vec![
            "replay".to_string(),
            s(&run.join("run.mcap")),
            "--only".into(),
            "camera".into(),
            "--fast".into(),
        ];
        replay_args.extend(client_args(&endpoint, &namespace));
        let mut replay = Guard::spawn(
            "replay",
            "rendezvous",
            &replay_args,
            &dir.join("replay.log"),
        )
        .unwrap();
        let status = replay
            .wait_for_exit(Duration::from_secs(120))
            .expect("replay ends");
        assert!(
            status.success(),
            "{}",
            std::fs::read_to_string(dir.join("replay.log")).unwrap_or_default()
        );
        let mut got: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
        let expected: usize = (1..=4)
            .map(|r| recorded[format!("robot/{r}/cmd_vel").as_str()].len() - 1)
            .sum();
        let mut n = 0;
        // The controller may still be answering the last frames when the
        // fast replay has ended; under load a gap of more than 5 s was seen
        // once (CI at f46c1d8: one command short), so each wait is 30 s.
        while n < expected {
            let Ok(Ok(sample)) =
                tokio::time::timeout(Duration::from_secs(30), sub.recv_async()).await
            else {
                break;
            };
            let key = sample
                .key_expr()
                .as_str()
                .strip_prefix(&format!("{namespace}/"))
                .unwrap()
                .to_string();
            let _: VelocityCommand = decode_sample(&sample).expect("a command");
            got.entry(key)
                .or_default()
                .push(sample.payload().to_bytes().to_vec());
            n += 1;
        }
        let _ = session.close().await;
        got
    });
    for r in 1..=4 {
        let key = format!("robot/{r}/cmd_vel");
        // The recorded run ends with the controller's shutdown stop (frame
        // u64::MAX, wall-clock stamp): one per robot, not an answer to a frame.
        let (stops, answers): (Vec<&&Msg>, Vec<&&Msg>) = recorded[key.as_str()]
            .iter()
            .partition(|m| decode::<VelocityCommand>(&m.data).unwrap().frame == u64::MAX);
        assert_eq!(stops.len(), 1, "{key}: one shutdown stop");
        let stop: VelocityCommand = decode(&stops[0].data).unwrap();
        assert_eq!((stop.linear_mps, stop.angular_radps), (0.0, 0.0));
        let want: Vec<Vec<u8>> = answers.iter().map(|m| m.data.clone()).collect();
        let have = got.get(&key).cloned().unwrap_or_default();
        assert_eq!(
            have.len(),
            want.len(),
            "{key}: {} commands, recorded {}",
            have.len(),
            want.len()
        );
        assert!(
            have == want,
            "{key}: the replayed controller's commands differ from the recording"
        );
    }
}

/// SIGKILL of a recorder mid-stream: the file reads up to its last
/// complete chunk, every message in it intact.
#[tokio::test(flavor = "multi_thread")]
// Each test has its own runtime; holding the serialising lock across awaits
// only makes the other process tests wait, which is its purpose.
#[allow(clippy::await_holding_lock)]
async fn a_killed_recording_reads_up_to_its_last_chunk() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("rec-kill");
    let namespace = format!("test/{}", unique("rec-kill"));
    let (_router, endpoint) = start_router(&dir).expect("router");
    let file = dir.join("cut.mcap");
    let session = client_connect(&endpoint, &namespace).open().await.unwrap();
    let keys = Keys::new(&namespace).unwrap();
    let recorder = tests::start_recorder(
        &session,
        &endpoint,
        &namespace,
        &file,
        &dir.join("recorder.log"),
    )
    .await
    .expect("recorder up");
    let publisher = protocol::transport::data_publisher(
        &session,
        keys.node_status(protocol::Role::Camera, "cam0"),
        protocol::transport::Delivery::Every,
    )
    .await
    .unwrap();
    // 3.5 s of status messages at 1 kHz, then SIGKILL mid-chunk.
    let start = Instant::now();
    let mut n = 0u64;
    while start.elapsed() < Duration::from_millis(3500) {
        let msg = NodeStatus {
            role: protocol::Role::Camera,
            id: "cam0".into(),
            counters: protocol::Counters {
                sent: n,
                ..Default::default()
            },
            detail: protocol::NodeDetail::Camera(protocol::CameraDetail {
                frames_detected: n,
                ..Default::default()
            }),
            problem: None,
            final_report: false,
        };
        protocol::transport::put(&publisher, &msg).await.unwrap();
        n += 1;
        tokio::time::sleep(Duration::from_millis(1)).await;
    }
    recorder.signal(Signal::SIGKILL);
    drop(recorder);
    let bytes = std::fs::read(&file).expect("the file exists");
    let (messages, _cut) = read_mcap(&bytes);
    let statuses: Vec<NodeStatus> = messages
        .iter()
        .filter(|m| m.encoding == "rendezvous-postcard")
        .map(|m| decode(&m.data).expect("intact"))
        .collect();
    // Chunks close at 256 KiB or every second: at least the first 2 s.
    let kept = statuses.len() as u64;
    assert!(kept * 2 >= n, "only {kept} of {n} messages readable");
    assert!(kept <= n);
    for (k, st) in statuses.iter().enumerate() {
        assert_eq!(
            st.counters.sent, k as u64,
            "messages in order, none missing"
        );
    }
    eprintln!("SIGKILL after {n} messages: {kept} readable");
    let _ = session.close().await;
}

/// The noise sweep over processes: at sigma 0 the final distance error is
/// the noise-free lockstep run's (which equals the in-process run's), and
/// it grows with sigma; table, CSV and panel (f) are written.
#[test]
fn the_sweep_runs_over_processes() {
    let _lockstep = lockstep_systems();
    let out = temp_dir("sweep");
    let log = out.join("sweep.log");
    let args = [
        "sweep".into(),
        s(&scenario_path("fig5")),
        "--sigma".into(),
        "0:4:4".into(),
        "--seeds".into(),
        "2".into(),
        "--out".into(),
        s(&out),
    ];
    let mut sweep = Guard::spawn("sweep", "rendezvous", &args, &log).unwrap();
    let status = sweep.wait_for_exit(Duration::from_secs(300)).expect("ends");
    assert!(
        status.success(),
        "{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let rows = count_csv_rows(&out.join("sweep.csv"));
    assert_eq!(
        rows.len(),
        8,
        "two levels, two seeds, raw and filtered: {rows:?}"
    );
    let at = |sigma: &str, filter: &str, seed: &str| -> f64 {
        rows.iter()
            .find(|r| r[0] == sigma && r[1] == filter && r[2] == seed)
            .map(|r| r[3].parse().unwrap())
            .unwrap_or_else(|| panic!("no row for sigma {sigma}, {filter}, seed {seed}: {rows:?}"))
    };
    // The in-process sweep runs the same scenarios through the same node
    // steps: the same numbers, exactly (both run the whole duration).
    let text = std::fs::read_to_string(scenario_path("fig5")).unwrap();
    let reference = system::sweep::sweep_in_process(&text, &[0.0, 4.0], 2).unwrap();
    assert_eq!(reference.len(), 4);
    for level in &reference {
        let filter = system::sweep::curve(level.filtered);
        for (k, want) in level.distance_error_percent.iter().enumerate() {
            let got = at(&level.sigma_px.to_string(), filter, &k.to_string());
            assert_eq!(got, *want, "sigma {}, {filter}, seed {k}", level.sigma_px);
        }
    }
    // The paper's law: noise raises the error. (Filtered, 4 px can end
    // below 0 px: the noise-free run stops at step 2's 0.4% threshold.)
    for seed in ["0", "1"] {
        assert!(
            at("4", "raw", seed) > at("0", "raw", seed),
            "seed {seed}: noise did not raise the error"
        );
    }
    assert!(out.join("sweep.md").exists());
    assert!(
        std::fs::metadata(out.join("figures/f-noise-sweep.png"))
            .unwrap()
            .len()
            > 1000
    );
    assert!(
        std::fs::metadata(out.join("figures/f-noise-sweep.svg"))
            .unwrap()
            .len()
            > 1000
    );
}
