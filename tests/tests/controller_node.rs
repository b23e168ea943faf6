//! The controller node in-process over loopback Zenoh (unix socket, no
//! multicast): malformed messages are counted and dropped, valid frames get
//! one command per robot, the target is served to queries.

use std::time::Duration;

use controller_node::config::ControllerFile;
use controller_node::node::{run, Clock, NodeConfig};
use protocol::transport::{decode_sample, ConnectArgs, Mode};
use protocol::{
    decode, encode, ControllerStatus, ImageObservations, ImagePoints, Keys, TargetImage,
    VelocityCommand,
};
use tests::{temp_dir, unique, workspace};

fn observations(name: &str) -> ImageObservations {
    let text =
        std::fs::read_to_string(workspace().join("examples/solve").join(name)).expect("example");
    serde_json::from_str(&text).expect("observations")
}

// The guard is held across awaits on purpose: it orders whole tests (a
// blocking lock, on its own test thread), not tasks.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn malformed_input_is_dropped_and_valid_frames_are_answered() {
    let _short = tests::short_processes();
    let dir = temp_dir("zenoh");
    let endpoint = format!("unixsock-stream/{}", dir.join("peer.sock").display());
    let namespace = format!("test/{}", unique("controller"));
    let keys = Keys::new(&namespace).expect("ns");
    let a = ConnectArgs {
        mode: Some(Mode::Peer),
        listen: vec![endpoint.clone()],
        namespace: namespace.clone(),
        ..ConnectArgs::default()
    };
    let node_session = a.open().await.expect("peer A");
    let b = ConnectArgs {
        mode: Some(Mode::Peer),
        connect: vec![endpoint],
        namespace,
        ..ConnectArgs::default()
    };
    let test_session = b.open().await.expect("peer B");

    let settings = ControllerFile::parse(
        "[rectification]\nsize_m = [0.8, 0.8]\n[limits]\nmax_linear = 0.03\n",
    )
    .expect("toml")
    .validate()
    .expect("valid");
    let config = NodeConfig {
        settings,
        target: TargetImage {
            observations: observations("target.json"),
            layout: None,
        },
        command_valid_s: 0.5,
    };
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let node = {
        let keys = keys.clone();
        tokio::spawn(async move {
            run(&node_session, &keys, config, Clock::Lockstep, async {
                let _ = stop_rx.await;
            })
            .await
        })
    };
    let commands = test_session
        .declare_subscriber(keys.cmd_vel(1))
        .await
        .expect("sub");
    let status = test_session
        .declare_subscriber(keys.controller_status())
        .await
        .expect("sub");
    let points = test_session
        .declare_publisher(keys.camera_points("cam0"))
        .await
        .expect("pub");

    // The node is up when it answers the target query.
    let mut served = None;
    for _ in 0..100 {
        assert!(!node.is_finished(), "the node stopped early");
        tokio::time::sleep(Duration::from_millis(50)).await;
        let replies = test_session.get(keys.target()).await.expect("get");
        if let Ok(Ok(reply)) =
            tokio::time::timeout(Duration::from_millis(200), replies.recv_async()).await
        {
            if let Ok(sample) = reply.result() {
                served = Some(
                    decode::<TargetImage>(&sample.payload().to_bytes()).expect("target decodes"),
                );
                break;
            }
        }
    }
    let served = served.expect("the controller serves its target");
    assert_eq!(served.observations, observations("target.json"));

    // Garbage, a wrong version and a truncated frame: counted, dropped.
    let frame = ImagePoints {
        camera_id: "cam0".into(),
        frame: 7,
        capture_time_s: 3.0,
        observations: observations("current.json"),
    };
    let good = encode(&frame);
    // (In lockstep the node reads through a ring of LOCKSTEP_BACKLOG frames:
    // none of the four is lost, however fast they come.)
    let mut wrong = good.clone();
    wrong[0] = 9;
    for bad in [
        vec![0xde, 0xad, 0xbe, 0xef],
        wrong,
        good[..good.len() - 3].to_vec(),
    ] {
        points.put(bad).await.expect("put");
    }
    points.put(good).await.expect("put");

    let sample = tokio::time::timeout(Duration::from_secs(10), commands.recv_async())
        .await
        .expect("a command")
        .expect("sample");
    let cmd: VelocityCommand = decode_sample(&sample).expect("command decodes");
    assert_eq!((cmd.robot_id, cmd.frame, cmd.stamp_s), (1, 7, 3.0));
    assert!(
        cmd.linear_mps > 0.0 && cmd.linear_mps <= 0.03 + 1e-12,
        "{cmd:?}"
    );
    let sample = tokio::time::timeout(Duration::from_secs(10), status.recv_async())
        .await
        .expect("a status")
        .expect("sample");
    let st: ControllerStatus = decode_sample(&sample).expect("status decodes");
    assert_eq!(st.step, 1);
    // The three bad samples were counted and dropped, the good one answered.
    assert_eq!(st.counters.invalid, 3, "{:?}", st.counters);
    assert_eq!(st.counters.received, 4, "{:?}", st.counters);
    assert_eq!(st.robots.len(), 4);

    stop_tx.send(()).expect("node running");
    let counters = tokio::time::timeout(Duration::from_secs(10), node)
        .await
        .expect("node stops")
        .expect("joins")
        .expect("ok");
    assert_eq!(counters.invalid, st.counters.invalid);
    let _ = test_session.close().await;
}
