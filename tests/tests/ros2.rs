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
    let runs = dir.join("runs");
    let mut up = spawn_without_agents(
        &scenario_path("fig5"),
        &endpoint,
        &ns,
        4.0,
        &runs,
        &dir.join("up.log"),
    )
    .expect("up starts");
    let mut agents = BTreeMap::new();
    for cmd in agent_commands(&scenario("fig5"), &endpoint, &ns, 4.0, &dir) {
        let id = agent_id(&cmd);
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
        let args = with_driver(&cmd.args, driver, &extra);
        let log = dir.join(format!("{}.log", cmd.name));
        agents.insert(
            id,
            Guard::spawn(&cmd.name, cmd.program, &args, &log).expect("agent"),
        );
    }
    assert!(binaries().join("robot-agent").exists());

    let summary = converged_run(
        &mut up,
        &dir.join("up.log"),
        &runs,
        Duration::from_secs(240),
    );
    let formation = summary["final_formation_error_percent"]
        .as_f64()
        .expect("error");
    eprintln!(
        "converged at {} s, final formation error {formation:.3} %",
        summary["convergence_time_s"]
    );
    assert!(formation < 0.5, "{summary}");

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
