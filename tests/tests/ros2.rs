//! ROS 2 robots in the loop, emulated at their wire format: four agents
//! drive their robots with `--driver ros2-bridge` (Twist, TwistStamped) and
//! `--driver rmw-zenoh` (Twist, TwistStamped, with rmw_zenoh's attachment).
//! A fake ROS 2 robot per robot, in this test, subscribes the key a
//! `zenoh-bridge-ros2dds` or an `rmw_zenoh` subscriber would declare,
//! decodes the serialized message by the byte offsets of the OMG CDR rules
//! (not with `protocol`'s decoder), checks the attachment, turns the body
//! velocity into wheel speeds with the Khepera III's geometry and feeds the
//! simulated world as its actuation. fig5 in real time (4x) converges
//! through it, and a stopped agent's last message is a stop.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use protocol::codec::encode;
use protocol::{Actuation, Keys, WheelSpeeds};
use tests::{
    agent_commands, agent_id, binaries, client_connect, converged_run, one_system_at_a_time,
    scenario, scenario_path, spawn_without_agents, start_router, temp_dir, unique, with_driver,
    Guard,
};

/// What a fake robot saw.
#[derive(Debug, Default, Clone)]
struct Seen {
    decoded: u64,
    bad: Vec<String>,
    last: Option<(f64, f64)>,
    last_sequence: i64,
    /// Sequence numbers skipped: messages zenoh dropped on congestion (the
    /// agent publishes real-time commands drop-on-congestion; under load a
    /// put can be dropped). rmw_zenoh counts a gap as lost messages and
    /// takes the next one, and so does the fake robot.
    skipped: i64,
}

/// `(v, omega)` from a serialized Twist or TwistStamped, by the CDR rules:
/// the encapsulation header `00 01 00 00`, then the body, each f64 aligned
/// to 8 from the body's start. Twist: six f64 at body 0..48. TwistStamped:
/// `int32 sec` @0, `uint32 nanosec` @4, the frame id's length @8 (1: only
/// the NUL, @12), padding to 16, then the Twist at body 16..64.
fn body_velocity(bytes: &[u8], stamped: bool) -> Result<(f64, f64), String> {
    let (len, twist_at) = if stamped { (68, 4 + 16) } else { (52, 4) };
    if bytes.len() != len {
        return Err(format!("{} bytes, want {len}", bytes.len()));
    }
    if bytes[..4] != [0x00, 0x01, 0x00, 0x00] {
        return Err(format!("header {:02x?}", &bytes[..4]));
    }
    if stamped && bytes[4 + 8..4 + 13] != [1, 0, 0, 0, 0] {
        return Err("frame id not empty".into());
    }
    let f = |at: usize| f64::from_le_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    let others = [
        f(twist_at + 8),
        f(twist_at + 16),
        f(twist_at + 24),
        f(twist_at + 32),
    ];
    if others.iter().any(|x| *x != 0.0) {
        return Err(format!(
            "a ground robot moves in x and turns about z: {others:?}"
        ));
    }
    Ok((f(twist_at), f(twist_at + 40)))
}

/// rmw_zenoh's attachment: i64 LE sequence, i64 LE time (ns), 0x10, GID.
fn check_attachment(a: &[u8], last_sequence: i64) -> Result<i64, String> {
    if a.len() != 33 {
        return Err(format!("attachment of {} bytes, want 33", a.len()));
    }
    let sequence = i64::from_le_bytes(a[..8].try_into().expect("8"));
    let time_ns = i64::from_le_bytes(a[8..16].try_into().expect("8"));
    if sequence <= last_sequence {
        return Err(format!("sequence {sequence} after {last_sequence}"));
    }
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .expect("clock")
        .as_nanos() as i64;
    if (now_ns - time_ns).abs() > 5_000_000_000 {
        return Err(format!("source time {time_ns} ns, now {now_ns} ns"));
    }
    if a[16] != 16 {
        return Err(format!("GID length byte {}", a[16]));
    }
    Ok(sequence)
}

/// A ground robot's wheel speeds for `(v, omega)`: the Khepera III's
/// 88.4 mm axle and 20.5 mm wheels, worked out here.
fn wheels(v: f64, omega: f64) -> WheelSpeeds {
    WheelSpeeds {
        left_radps: (v - omega * 0.0442) / 0.0205,
        right_radps: (v + omega * 0.0442) / 0.0205,
    }
}

/// fig5's world, camera and controller (`rendezvous up --only`, real time
/// at 4x, its runs in `dir/runs`), and its agents, each with the driver
/// and the extra flags `flags(id)` gives.
fn fig5_with_ros_agents(
    dir: &std::path::Path,
    endpoint: &str,
    ns: &str,
    flags: impl Fn(u32) -> (String, Vec<String>),
) -> (Guard, BTreeMap<u32, Guard>) {
    let up = spawn_without_agents(
        &scenario_path("fig5"),
        endpoint,
        ns,
        4.0,
        &dir.join("runs"),
        &dir.join("up.log"),
    )
    .expect("up starts");
    let mut agents = BTreeMap::new();
    for cmd in agent_commands(&scenario("fig5"), endpoint, ns, 4.0, dir) {
        let id = agent_id(&cmd);
        let (driver, extra) = flags(id);
        let args = with_driver(&cmd.args, &driver, &extra);
        let log = dir.join(format!("{}.log", cmd.name));
        agents.insert(
            id,
            Guard::spawn(&cmd.name, cmd.program, &args, &log).expect("agent"),
        );
    }
    (up, agents)
}

/// Waits for [`fig5_with_ros_agents`]'s run to end converged, with no
/// collision and under 0.5 % formation error (`how`: for the message).
fn fig5_converged(up: &mut Guard, dir: &std::path::Path, how: &str) {
    let runs = dir.join("runs");
    let summary = converged_run(up, &dir.join("up.log"), &runs, Duration::from_secs(240));
    let formation = summary["final_formation_error_percent"]
        .as_f64()
        .expect("error");
    eprintln!(
        "{how}: converged at {} s, final formation error {formation:.3} %",
        summary["convergence_time_s"]
    );
    assert!(formation < 0.5, "{summary}");
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn fig5_converges_through_ros2_robots() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("ros2");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("ros2");
    let keys = Keys::new(&ns).expect("namespace");
    // A ROS namespace of this test's own (ROS names: letters, digits, '_').
    let ros_ns = format!("/t{}", ns.replace('-', "_"));
    // Robot -> (driver, stamped, the key its fake robot subscribes).
    let drivers: BTreeMap<u32, (&str, bool, String)> = [
        (1, ("ros2-bridge", false)),
        (2, ("ros2-bridge", true)),
        (3, ("rmw-zenoh", false)),
        (4, ("rmw-zenoh", true)),
    ]
    .into_iter()
    .map(|(id, (driver, stamped))| {
        let key = if driver == "ros2-bridge" {
            // The bridge maps /robotN/cmd_vel under its namespace.
            format!("{}/robot{id}/cmd_vel", &ros_ns[1..])
        } else {
            let (ty, hash) = if stamped {
                (
                    "geometry_msgs::msg::dds_::TwistStamped_",
                    "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
                )
            } else {
                (
                    "geometry_msgs::msg::dds_::Twist_",
                    "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
                )
            };
            format!("0{ros_ns}/robot{id}/cmd_vel/{ty}/{hash}")
        };
        (id, (driver, stamped, key))
    })
    .collect();

    // The fake robots.
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let seen: Arc<Mutex<BTreeMap<u32, Seen>>> = Arc::default();
    let mut fakes = Vec::new();
    for (&id, (driver, stamped, key)) in &drivers {
        let sub = session
            .declare_subscriber(key.clone())
            .await
            .expect("subscribe");
        let world = session
            .declare_publisher(keys.actuation(id))
            .await
            .expect("publisher");
        let (rmw, stamped, seen) = (*driver == "rmw-zenoh", *stamped, seen.clone());
        fakes.push(tokio::spawn(async move {
            let mut sequence = 0;
            while let Ok(sample) = sub.recv_async().await {
                let bytes = sample.payload().to_bytes();
                let mut result = body_velocity(&bytes, stamped);
                let last = seen.lock().unwrap().entry(id).or_default().last_sequence;
                if rmw && result.is_ok() {
                    match sample.attachment() {
                        None => result = Err("no attachment: rmw_zenoh drops it".into()),
                        Some(a) => match check_attachment(&a.to_bytes(), last) {
                            Ok(sq) => {
                                let mut all = seen.lock().unwrap();
                                let entry = all.get_mut(&id).unwrap();
                                entry.skipped += sq - last - 1;
                                entry.last_sequence = sq;
                            }
                            Err(e) => result = Err(e),
                        },
                    }
                }
                let drive = {
                    let mut all = seen.lock().unwrap();
                    let entry = all.get_mut(&id).unwrap();
                    match result {
                        Ok((v, w)) => {
                            entry.decoded += 1;
                            entry.last = Some((v, w));
                            Some((v, w))
                        }
                        Err(e) => {
                            entry.bad.push(e);
                            None
                        }
                    }
                };
                if let Some((v, w)) = drive {
                    sequence += 1;
                    let a = Actuation {
                        robot_id: id,
                        sequence,
                        frame: None,
                        wheels: wheels(v, w),
                    };
                    let _ = world.put(encode(&a)).await;
                }
            }
        }));
    }

    // World, camera and controller; the agents with their ROS drivers.
    let (mut up, mut agents) = fig5_with_ros_agents(&dir, &endpoint, &ns, |id| {
        let (driver, stamped, _) = &drivers[&id];
        // The bridge's namespace is in its key; rmw_zenoh's key is the topic's.
        let mut extra = vec!["--topic".to_string()];
        if *driver == "ros2-bridge" {
            extra.extend([
                format!("/robot{id}/cmd_vel"),
                "--ros-namespace".into(),
                ros_ns.clone(),
            ]);
        } else {
            extra.push(format!("{ros_ns}/robot{id}/cmd_vel"));
        }
        if *stamped {
            extra.push("--stamped".into());
        }
        (driver.to_string(), extra)
    });
    assert!(binaries().join("robot-agent").exists());

    fig5_converged(&mut up, &dir, "through fake ROS 2 robots");

    // Agent 2 stopped (SIGTERM): its last message is a stop.
    agents[&2].signal(Signal::SIGTERM);
    let until = Instant::now() + Duration::from_secs(10);
    while agents
        .get_mut(&2)
        .unwrap()
        .child
        .try_wait()
        .expect("wait")
        .is_none()
    {
        assert!(Instant::now() < until, "agent 2 did not exit");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let seen = seen.lock().unwrap().clone();
    for (id, s) in &seen {
        eprintln!(
            "robot {id}: {} messages decoded, {} bad, {} skipped in the sequence",
            s.decoded,
            s.bad.len(),
            s.skipped
        );
        assert!(
            s.bad.is_empty(),
            "robot {id}: {:?}",
            &s.bad[..s.bad.len().min(5)]
        );
        assert!(s.decoded > 200, "robot {id}: only {} messages", s.decoded);
        // Numbered one by one: a few dropped under load at most (none
        // measured in a quiet run).
        assert!(
            s.skipped * 20 < s.decoded as i64,
            "robot {id}: {} skipped, {} decoded",
            s.skipped,
            s.decoded
        );
    }
    assert_eq!(seen.len(), 4);
    assert_eq!(seen[&2].last, Some((0.0, 0.0)), "agent 2's last message");
    for f in fakes {
        f.abort();
    }
}

/// `nav_msgs/Odometry` by the CDR rules, read here by offsets (not with
/// `protocol`'s decoder): the stamp (`int32`, `uint32`), two strings (a
/// `uint32` length with the NUL, then the bytes; each length aligned to 4),
/// then 8-aligned f64 from the body's start: position (3), orientation
/// (4), 36 covariances, linear (3), angular (3), 36 covariances.
/// `(stamp s, x, y, qz, qw, v, omega)`.
fn odometry(bytes: &[u8]) -> Result<[f64; 7], String> {
    let body = bytes.get(4..).ok_or("no header")?;
    if bytes[..4] != [0x00, 0x01, 0x00, 0x00] {
        return Err(format!("header {:02x?}", &bytes[..4]));
    }
    let u32_at = |at: usize| -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            body.get(at..at + 4).ok_or("truncated")?.try_into().unwrap(),
        ))
    };
    let sec = u32_at(0)? as f64;
    let nanosec = u32_at(4)? as f64;
    let mut at: usize = 8;
    for _ in 0..2 {
        at = at.next_multiple_of(4);
        at += 4 + u32_at(at)? as usize;
    }
    let f64_at = |i: usize| -> Result<f64, String> {
        let o = at.next_multiple_of(8) + 8 * i;
        Ok(f64::from_le_bytes(
            body.get(o..o + 8).ok_or("truncated")?.try_into().unwrap(),
        ))
    };
    let expected = at.next_multiple_of(8) + 8 * (3 + 4 + 36 + 6 + 36);
    if body.len() != expected {
        return Err(format!("{} body bytes, want {expected}", body.len()));
    }
    Ok([
        sec + nanosec * 1e-9,
        f64_at(0)?,
        f64_at(1)?,
        f64_at(5)?,
        f64_at(6)?,
        f64_at(43)?,
        f64_at(48)?,
    ])
}

/// The real bridge's and the CycloneDDS robots' programs exist (built by
/// `scripts/ros2-fake.sh`, a step of `scripts/test.sh`); the robots'.
fn ros2_peers_built() -> std::path::PathBuf {
    let (bridge, robots) = (
        binaries().join("ros2dds-bridge"),
        binaries().join("ros2-fake-robot"),
    );
    assert!(
        bridge.exists() && robots.exists(),
        "{} and {}: run `bash scripts/ros2-fake.sh` (scripts/test.sh does)",
        bridge.display(),
        robots.display()
    );
    robots
}

/// Per robot, filled by a task.
type Shared<T> = Arc<Mutex<BTreeMap<u32, T>>>;

/// What the CycloneDDS robot printed, a line each: its matches, then each
/// command as CycloneDDS decoded it.
#[derive(Debug, Default)]
struct DdsRobotLog {
    matched: std::collections::BTreeSet<u32>,
    commands: BTreeMap<u32, Vec<(f64, f64)>>,
    bad: Vec<String>,
}

/// The real peers of a ROS 2 robot: upstream's `zenoh-plugin-ros2dds`
/// (the bridge, `tests/ros2dds-bridge`) and a ROS 2 robot's DDS layer
/// written with CycloneDDS's Python binding (`tests/python/ros2_robot.py`),
/// both on DDS confined to the loopback interface (no multicast, the one
/// unicast peer 127.0.0.1) in a domain of this test's own. Four agents
/// drive it with `--driver ros2-bridge` (robots 1 and 2 Twist, 3 and 4
/// TwistStamped) and `--odom-topic`; the robot answers each command with
/// its `nav_msgs/Odometry`, which the bridge carries back to Zenoh, where
/// this test reads its twist (by offsets) into the simulated world's
/// wheels. fig5 in real time converges through it; every command the
/// agents published reached the robot through DDS unchanged; the agents'
/// status reports the robot's odometry as it sent it; and each stopped
/// agent's last message is a stop.
#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn fig5_converges_through_the_real_bridge_and_a_cyclonedds_robot() {
    use std::io::BufRead;
    let _serial = one_system_at_a_time();
    let robot_program = ros2_peers_built();
    let dir = temp_dir("ros2dds");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("ros2dds");
    let keys = Keys::new(&ns).expect("namespace");
    let ros_ns = format!("/t{}", ns.replace('-', "_"));
    // A domain of this test's own (0-232 are valid; others' tests keep to 0).
    let domain = 100 + std::process::id() % 100;

    // DDS on the loopback interface only: no multicast, the one peer.
    let dds_xml = dir.join("cyclonedds.xml");
    std::fs::write(
        &dds_xml,
        r#"<CycloneDDS><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces><AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>
    <Peers><Peer address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"#,
    )
    .expect("write the DDS settings");

    // The bridge: a client of the test's router, scouting off.
    let _bridge = Guard::spawn(
        "bridge",
        "ros2dds-bridge",
        &[
            "--connect".into(),
            endpoint.clone(),
            "--namespace".into(),
            ros_ns.clone(),
            "--domain".into(),
            domain.to_string(),
            "--dds-config".into(),
            dds_xml.display().to_string(),
            "--exit-with-parent".into(),
        ],
        &dir.join("bridge.log"),
    )
    .expect("the bridge starts");

    // The robot, its lines read as they come.
    let mut robot = std::process::Command::new(&robot_program)
        .args(["--domain", &domain.to_string(), "--robots", "1,2,3,4"])
        .args(["--stamped", "3,4", "--exit-with-parent"])
        .arg("--dds-config")
        .arg(&dds_xml)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(dir.join("robot.log")).expect("log"))
        .spawn()
        .expect("the CycloneDDS robot starts");
    let log: Arc<Mutex<DdsRobotLog>> = Arc::default();
    let out = robot.stdout.take().expect("stdout");
    let reader = {
        let log = log.clone();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(out).lines() {
                let Ok(line) = line else { break };
                let mut log = log.lock().unwrap();
                match serde_json::from_str::<serde_json::Value>(&line) {
                    Ok(v) if v["event"] == "cmd_matched" => {
                        log.matched.insert(v["robot"].as_u64().unwrap_or(0) as u32);
                    }
                    Ok(v) if v["v"].is_f64() => {
                        let id = v["robot"].as_u64().unwrap_or(0) as u32;
                        let pair = (v["v"].as_f64().unwrap(), v["omega"].as_f64().unwrap());
                        log.commands.entry(id).or_default().push(pair);
                    }
                    Ok(_) => {}
                    Err(e) => log.bad.push(format!("{line}: {e}")),
                }
            }
        })
    };
    // The bridge routes a topic once it discovered the robot's node: then
    // DDS matches its writer with the robot's reader.
    let until = Instant::now() + Duration::from_secs(60);
    while log.lock().unwrap().matched.len() < 4 {
        assert!(
            Instant::now() < until,
            "the bridge never matched the robot's readers ({:?}); bridge log: {}",
            log.lock().unwrap().matched,
            std::fs::read_to_string(dir.join("bridge.log")).unwrap_or_default()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // What the agents publish, as the bridge's Zenoh subscriber gets it;
    // and the robot's odometry back, driving the simulated world.
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let sent: Shared<Vec<(f64, f64)>> = Arc::default();
    let odoms: Shared<Vec<[f64; 7]>> = Arc::default();
    let bad: Arc<Mutex<Vec<String>>> = Arc::default();
    let mut tasks = Vec::new();
    for id in 1..=4u32 {
        let stamped = id >= 3;
        let commands = session
            .declare_subscriber(format!("{}/robot{id}/cmd_vel", &ros_ns[1..]))
            .await
            .expect("subscribe");
        let (sent, bad2) = (sent.clone(), bad.clone());
        tasks.push(tokio::spawn(async move {
            while let Ok(s) = commands.recv_async().await {
                match body_velocity(&s.payload().to_bytes(), stamped) {
                    Ok(pair) => sent.lock().unwrap().entry(id).or_default().push(pair),
                    Err(e) => bad2
                        .lock()
                        .unwrap()
                        .push(format!("robot {id} command: {e}")),
                }
            }
        }));
        let odom = session
            .declare_subscriber(format!("{}/robot{id}/odom", &ros_ns[1..]))
            .await
            .expect("subscribe");
        let world = session
            .declare_publisher(keys.actuation(id))
            .await
            .expect("publisher");
        let (odoms, bad2) = (odoms.clone(), bad.clone());
        tasks.push(tokio::spawn(async move {
            let mut sequence = 0;
            while let Ok(s) = odom.recv_async().await {
                match odometry(&s.payload().to_bytes()) {
                    Ok(o) => {
                        odoms.lock().unwrap().entry(id).or_default().push(o);
                        sequence += 1;
                        let a = Actuation {
                            robot_id: id,
                            sequence,
                            frame: None,
                            wheels: wheels(o[5], o[6]),
                        };
                        let _ = world.put(encode(&a)).await;
                    }
                    Err(e) => bad2
                        .lock()
                        .unwrap()
                        .push(format!("robot {id} odometry: {e}")),
                }
            }
        }));
    }
    // The agents' status, the last of each.
    let statuses = session
        .declare_subscriber(keys.all_node_status())
        .await
        .expect("subscribe");
    let agent_status: Shared<protocol::NodeStatus> = Arc::default();
    tasks.push({
        let agent_status = agent_status.clone();
        tokio::spawn(async move {
            while let Ok(s) = statuses.recv_async().await {
                if let Ok(st) = protocol::transport::decode_sample::<protocol::NodeStatus>(&s) {
                    if st.role == protocol::Role::Agent {
                        if let Ok(id) = st.id.parse() {
                            agent_status.lock().unwrap().insert(id, st);
                        }
                    }
                }
            }
        })
    });

    let (mut up, mut agents) = fig5_with_ros_agents(&dir, &endpoint, &ns, |id| {
        let mut extra = vec![
            "--topic".to_string(),
            format!("/robot{id}/cmd_vel"),
            "--odom-topic".into(),
            format!("/robot{id}/odom"),
            "--ros-namespace".into(),
            ros_ns.clone(),
        ];
        if id >= 3 {
            extra.push("--stamped".into());
        }
        ("ros2-bridge".to_string(), extra)
    });

    fig5_converged(&mut up, &dir, "through the real bridge");

    // Every agent stopped (SIGTERM): each robot's last command is a stop.
    for agent in agents.values() {
        agent.signal(Signal::SIGTERM);
    }
    for (id, agent) in &mut agents {
        let status = agent
            .wait_for_exit(Duration::from_secs(10))
            .unwrap_or_else(|e| panic!("agent {id}: {e}"));
        assert!(status.success(), "agent {id}: {status}");
    }
    // The last commands through DDS, then the robot's end.
    tokio::time::sleep(Duration::from_millis(500)).await;
    drop(robot.stdin.take());
    let _ = robot.kill();
    let _ = robot.wait();
    reader.join().expect("reader");
    for t in tasks {
        t.abort();
    }

    let log = log.lock().unwrap();
    let sent = sent.lock().unwrap().clone();
    let odoms = odoms.lock().unwrap().clone();
    let agent_status = agent_status.lock().unwrap().clone();
    assert!(log.bad.is_empty(), "{:?}", log.bad);
    let bad = bad.lock().unwrap().clone();
    assert!(bad.is_empty(), "{:?}", &bad[..bad.len().min(5)]);
    for id in 1..=4u32 {
        let got = log.commands.get(&id).cloned().unwrap_or_default();
        let want = sent.get(&id).cloned().unwrap_or_default();
        eprintln!(
            "robot {id}: {} commands published, {} decoded by CycloneDDS, {} odometry messages back",
            want.len(),
            got.len(),
            odoms.get(&id).map_or(0, Vec::len)
        );
        assert!(want.len() > 200, "robot {id}: only {} commands", want.len());
        // The commands in order and bit for bit: what DDS delivered is
        // what was sent, less at most a few. A command is published drop
        // on congestion (a fresher one follows within a frame, and the
        // agent's watchdog stops a robot left without one), so a loaded
        // machine may drop one: 1 of 983 once, in a CI run. The drop is
        // per subscriber, so this test's own record of what was published
        // may miss one the bridge got (978 recorded, 977 delivered; 981
        // recorded, 982 delivered, in CI runs). So the two sequences are
        // matched as a whole (their longest common subsequence, not a
        // greedy search, which a repeated value such as a stop sends far
        // ahead): all but 1 % of what DDS delivered was sent, in order.
        let common = longest_common_subsequence(&got, &want);
        let unrecorded = got.len() - common;
        assert!(
            unrecorded * 100 <= got.len(),
            "robot {id}: DDS delivered {unrecorded} of {} commands that were not sent, or out of order",
            got.len()
        );
        assert!(
            got.len() * 100 >= want.len() * 99,
            "robot {id}: {} of {} commands delivered",
            got.len(),
            want.len()
        );
        assert_eq!(got.last(), Some(&(0.0, 0.0)), "robot {id}'s last command");
        // The agent's status carries the robot's odometry as the robot
        // sent it (one of its messages, exactly), and counts it.
        let st = &agent_status[&id];
        let protocol::NodeDetail::Agent(detail) = st.detail else {
            panic!("an agent's detail");
        };
        let o = detail.odometry.expect("the agent read odometry");
        assert_eq!(detail.odometry_invalid, 0);
        let sent_odoms = &odoms[&id];
        let same = sent_odoms.iter().find(|m| (m[0] - o.stamp_s).abs() < 1e-6);
        let m = same.unwrap_or_else(|| panic!("robot {id}: {o:?} is none of its messages"));
        let yaw = 2.0 * m[3].atan2(m[4]);
        assert_eq!((o.x_m, o.y_m), (m[1], m[2]), "robot {id}");
        assert!((o.yaw_rad - yaw).abs() < 1e-9, "robot {id}: {o:?} {m:?}");
        assert_eq!((o.linear_mps, o.angular_radps), (m[5], m[6]));
        assert!(o.messages * 10 >= sent_odoms.len() as u64 * 9, "{o:?}");
    }
}

/// The ROS 2 demo in one command: `rendezvous up
/// scenarios/fig5-ros2-fake.toml` starts the real bridge, the CycloneDDS
/// robots and their odometry's way back to the simulated world, and the
/// ROS 2 bridge agents (real time, as the launcher says); the run converges
/// with no collision, every agent drove its robot through the bridge and
/// stopped it, and every robot's odometry reached its agent's status.
#[test]
fn the_ros2_fake_scenario_runs_the_real_bridge_path_in_one_command() {
    ros2_peers_built();
    let _serial = one_system_at_a_time();
    let dir = temp_dir("ros2-fake");
    let runs = dir.join("runs");
    let up = tests::Up::start(
        &scenario_path("fig5-ros2-fake"),
        &runs,
        &["--speed", "4", "--no-keys", "--no-record"],
    );
    let log = up.log.clone();
    let summary = up.finish(Duration::from_secs(240));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(text.contains("ROS 2 robots run in real time"), "{text}");
    assert_eq!(summary["converged"], true, "{summary}");
    assert_eq!(summary["collisions"], 0, "{summary}");
    let run = tests::run_dir(&runs);
    let commands = std::fs::read_to_string(run.join("commands.txt")).expect("commands.txt");
    assert!(commands.contains("ros2dds-bridge --connect"), "{commands}");
    assert!(commands.contains("ros2-fake-robot --domain"), "{commands}");
    assert!(
        commands.contains("fake-ros2-wheels --ids 1,2,3,4"),
        "{commands}"
    );
    let bridge = std::fs::read_to_string(run.join("logs/ros2-bridge.log")).unwrap();
    for id in 1..=4 {
        let agent = std::fs::read_to_string(run.join(format!("logs/agent-{id}.log"))).unwrap();
        assert!(
            agent.contains("Ros2 { key:") && agent.contains(&format!("/robot{id}/cmd_vel")),
            "agent {id}: {agent}"
        );
        assert!(agent.contains("robot stopped"), "agent {id}: {agent}");
        // The bridge routed the robot's both ways.
        for route in [
            format!("ROS:/robot{id}/cmd_vel) created"),
            format!("ROS:/robot{id}/odom -> Zenoh:"),
        ] {
            assert!(bridge.contains(&route), "{route}: {bridge}");
        }
    }
    // The agents read their robots' odometry all along (a message per
    // command, about 50 a second a robot), none bad.
    let odometry = summary["odometry_messages"].as_u64().unwrap_or(0);
    assert!(odometry > 4 * 200, "{summary}");
    assert_eq!(summary["odometry_invalid"], 0, "{summary}");
}

/// The length of the longest common subsequence of `a` and `b` (the
/// textbook dynamic programme, two rows).
fn longest_common_subsequence<T: PartialEq>(a: &[T], b: &[T]) -> usize {
    let mut prev = vec![0usize; b.len() + 1];
    let mut row = vec![0usize; b.len() + 1];
    for x in a {
        for (j, y) in b.iter().enumerate() {
            row[j + 1] = if x == y {
                prev[j] + 1
            } else {
                row[j].max(prev[j + 1])
            };
        }
        std::mem::swap(&mut prev, &mut row);
    }
    prev[b.len()]
}

#[test]
fn the_longest_common_subsequence_by_hand() {
    // One value missing from each side, and a repeated value (the stops)
    // at both ends, which a greedy match would skip to.
    let sent = [0, 1, 2, 3, 4, 5, 0, 0];
    let got = [0, 1, 9, 2, 4, 5, 0, 0];
    assert_eq!(longest_common_subsequence(&got, &sent), 7);
    assert_eq!(longest_common_subsequence(&sent, &sent), 8);
    assert_eq!(longest_common_subsequence::<i32>(&[], &sent), 0);
    assert_eq!(longest_common_subsequence(&[3, 2, 1], &[1, 2, 3]), 1);
}
