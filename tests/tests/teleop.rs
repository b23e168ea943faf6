//! `rendezvous teleop`, as a person (keys on its standard input) and as a
//! ROS 2 teleop (a `geometry_msgs/Twist` on a Zenoh key, as the bridge
//! puts a topic) drive a leader: the commands that reach the robot's key,
//! decoded by the protocol, and the stop when the input ends or falls
//! silent.

use std::io::Write as _;
use std::time::{Duration, Instant};

use protocol::{Keys, VelocityCommand};
use tests::{client_connect, record_arrivals, start_router, temp_dir, unique, Guard};

/// Waits (bounded) until a command on `seen` satisfies `want`.
async fn wait_for(
    seen: &tests::Arrivals<VelocityCommand>,
    limit: Duration,
    want: impl Fn(&VelocityCommand) -> bool,
) -> bool {
    let until = Instant::now() + limit;
    while Instant::now() < until {
        if seen.lock().unwrap().iter().any(|(_, c)| want(c)) {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    false
}

/// A CDR `Twist` by hand: the little-endian encapsulation header, then
/// linear x y z and angular x y z as f64.
fn twist_cdr(v: f64, w: f64) -> Vec<u8> {
    let mut b = vec![0x00, 0x01, 0x00, 0x00];
    for x in [v, 0.0, 0.0, 0.0, 0.0, w] {
        b.extend_from_slice(&x.to_le_bytes());
    }
    b
}

/// A router, a session in a fresh namespace recording robot `robot`'s
/// commands, and `rendezvous teleop --robot <robot> <extra>` with `{ns}`
/// in `extra` replaced by the namespace.
struct Rig {
    _dir: tests::Scratch,
    _router: Guard,
    _sub: zenoh::pubsub::Subscriber<()>,
    session: zenoh::Session,
    ns: String,
    seen: tests::Arrivals<VelocityCommand>,
    teleop: Guard,
    log: std::path::PathBuf,
}

async fn rig(name: &str, robot: u32, extra: &[&str]) -> Rig {
    let dir = temp_dir(name);
    let (router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("teleop");
    let keys = Keys::new(&ns).expect("keys");
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let (sub, seen) = record_arrivals::<VelocityCommand>(&session, keys.cmd_vel(robot)).await;
    let mut args: Vec<String> = vec!["teleop".into(), "--robot".into(), robot.to_string()];
    args.extend(extra.iter().map(|a| a.replace("{ns}", &ns)));
    args.extend([
        "--connect".into(),
        endpoint,
        "--namespace".into(),
        ns.clone(),
    ]);
    let log = dir.join("teleop.log");
    let teleop = Guard::spawn("teleop", "rendezvous", &args, &log).expect("rendezvous teleop");
    Rig {
        _dir: dir,
        _router: router,
        _sub: sub,
        session,
        ns,
        seen,
        teleop,
        log,
    }
}

/// Keys typed into its standard input: `w w a` is 2 cm/s and 0.05 rad/s
/// on robot 7's command key, numbered one by one, valid 250 ms, at about
/// 20 a second; the end of the input sends a stop and ends it cleanly.
#[tokio::test(flavor = "multi_thread")]
async fn keys_drive_the_robot_and_the_end_of_input_stops_it() {
    // Bound whole: the router and the subscriber live to the end.
    let mut r = rig("teleop-keys", 7, &[]).await;
    let (seen, log) = (r.seen.clone(), r.log.clone());
    let teleop = &mut r.teleop;
    assert!(
        wait_for(&seen, Duration::from_secs(15), |c| c.linear_mps == 0.0).await,
        "no command from the teleop: {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let stdin = teleop.child.stdin.as_mut().expect("stdin");
    stdin.write_all(b"wwa").expect("keys");
    stdin.flush().expect("flush");
    assert!(
        wait_for(&seen, Duration::from_secs(5), |c| {
            c.linear_mps == 0.02 && c.angular_radps == 0.05
        })
        .await
    );
    // The rate, over a second of the stream.
    let before = seen.lock().unwrap().len();
    tokio::time::sleep(Duration::from_secs(1)).await;
    let per_s = seen.lock().unwrap().len() - before;
    assert!((15..=25).contains(&per_s), "{per_s} commands in 1 s");
    drop(teleop.child.stdin.take());
    let status = teleop
        .wait_for_exit(Duration::from_secs(10))
        .expect("teleop ends with its input");
    assert!(status.success(), "{status:?}");
    let got = seen.lock().unwrap().clone();
    let last = &got.last().expect("commands").1;
    assert_eq!(
        (last.linear_mps, last.angular_radps),
        (0.0, 0.0),
        "{last:?}"
    );
    for w in got.windows(2) {
        assert_eq!(w[1].1.sequence, w[0].1.sequence + 1);
    }
    assert!(got
        .iter()
        .all(|(_, c)| c.robot_id == 7 && c.valid_for_s == 0.25));
}

/// A ROS 2 `Twist` on the key (hand-encoded CDR) sets the velocity, capped
/// at the teleop's 5 cm/s; half a second without one stops the robot.
#[tokio::test(flavor = "multi_thread")]
async fn a_ros2_twist_drives_the_robot_until_it_falls_silent() {
    let r = rig(
        "teleop-twist",
        3,
        &["--twist-key", "{ns}/ros2/teleop/cmd_vel"],
    )
    .await;
    let (session, seen) = (&r.session, &r.seen);
    let twist_key = format!("{}/ros2/teleop/cmd_vel", r.ns);
    assert!(wait_for(seen, Duration::from_secs(15), |c| c.linear_mps == 0.0).await);
    let publisher = session
        .declare_publisher(twist_key.clone())
        .await
        .expect("publisher");
    // A teleop's stream while a key is held: 10 Twists over a second.
    let sent_at = Instant::now();
    for _ in 0..10 {
        publisher.put(twist_cdr(0.2, -0.3)).await.expect("twist");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let got = seen.lock().unwrap().clone();
    let driven: Vec<&VelocityCommand> = got
        .iter()
        .filter(|(t, _)| *t >= sent_at)
        .map(|(_, c)| c)
        .collect();
    assert!(
        driven
            .iter()
            .any(|c| c.linear_mps == 0.05 && c.angular_radps == -0.3),
        "{driven:?}"
    );
    // Silent: stopped within the timeout (500 ms) and a command period.
    let silent = Instant::now();
    assert!(
        wait_for(seen, Duration::from_secs(2), |c| c.linear_mps == 0.0
            && c.sequence > driven.last().map_or(0, |d| d.sequence))
        .await
    );
    let stopped_after = seen
        .lock()
        .unwrap()
        .iter()
        .find(|(t, c)| *t >= silent && c.linear_mps == 0.0)
        .map(|(t, _)| t.duration_since(silent))
        .expect("a stop");
    assert!(
        stopped_after < Duration::from_millis(700),
        "{stopped_after:?}"
    );
}
