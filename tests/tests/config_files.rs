//! The shipped Zenoh configuration files parse, and the shared flags build
//! laptop-safe configurations.

use protocol::transport::{ConnectArgs, Mode};
use tests::workspace;

#[test]
fn shipped_zenoh_configs_parse_and_are_what_they_say() {
    for (file, mode) in [("router.json5", "router"), ("client.json5", "client")] {
        let path = workspace().join("config").join(file);
        let args = ConnectArgs {
            zenoh_config: Some(path.clone()),
            ..ConnectArgs::default()
        };
        let config = args
            .zenoh_config()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            config.get_json("mode").expect("key"),
            format!("\"{mode}\""),
            "{file}"
        );
        assert_eq!(
            config.get_json("scouting/multicast/enabled").expect("key"),
            "false",
            "{file}"
        );
    }
}

#[test]
fn default_flags_are_safe_on_a_laptop() {
    let config = ConnectArgs::default().zenoh_config().expect("config");
    assert_eq!(
        config.get_json("scouting/multicast/enabled").expect("key"),
        "false"
    );
    assert_eq!(config.get_json("mode").expect("key"), "\"client\"");
    assert_eq!(
        config.get_json("connect/endpoints").expect("key"),
        "[\"tcp/127.0.0.1:7447\"]"
    );
    let peer = ConnectArgs {
        mode: Some(Mode::Peer),
        ..ConnectArgs::default()
    }
    .zenoh_config()
    .expect("config");
    assert_eq!(
        peer.get_json("listen/endpoints").expect("key"),
        "[\"tcp/127.0.0.1:0\"]"
    );
}

/// The shipped camera configuration parses and states the defaults, and
/// the configuration `rendezvous up` writes for every rendered scenario
/// matches the scenario's markers.
#[test]
fn shipped_camera_config_is_the_defaults() {
    let path = workspace().join("config").join("camera.toml");
    let text = std::fs::read_to_string(&path).expect("config/camera.toml");
    let shipped = camera_node::MarkerConfig::from_toml(&text)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(shipped, camera_node::MarkerConfig::default());
    for name in [
        "fig5-rendered",
        "hand-held-rendered",
        "two-cameras-rendered",
    ] {
        let scn = tests::scenario(name);
        let config = camera_node::MarkerConfig::from_toml(&system::nodes::camera_file(&scn))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(config.robot_size_m, scn.camera.render.robot_marker_m);
        assert_eq!(config.landmark_size_m, scn.camera.render.landmark_marker_m);
        assert_eq!(config.front_offset_m, scn.marker.front_offset_m);
        for (k, id) in scn.landmarks.ids.iter().enumerate() {
            assert_eq!(
                config.role(46 + k as u32),
                Some(camera_node::MarkerRole::Landmark(*id))
            );
        }
        for id in &scn.robots.ids {
            assert_eq!(config.robot_marker(*id), Some(*id));
        }
    }
}

/// A free TCP port on loopback (bound, then released for the router).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// `rendezvous router` as a user starts it, once it says it is up.
fn router(args: &[String], log: &std::path::Path) -> tests::Guard {
    let guard = tests::Guard::spawn("router", "rendezvous", args, log).expect("router starts");
    let until = std::time::Instant::now() + std::time::Duration::from_secs(20);
    while !std::fs::read_to_string(log)
        .unwrap_or_default()
        .contains("router up")
    {
        assert!(
            std::time::Instant::now() < until,
            "router not up: {}",
            std::fs::read_to_string(log).unwrap_or_default()
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    guard
}

/// Whether a client reaches a router at `endpoint` (2 s to connect).
async fn reaches(endpoint: &str) -> bool {
    let args = ConnectArgs {
        mode: Some(Mode::Client),
        connect: vec![endpoint.to_string()],
        namespace: tests::unique("reach"),
        connect_timeout_ms: 2000,
        ..ConnectArgs::default()
    };
    match args.open().await {
        Ok(session) => {
            let _ = session.close().await;
            true
        }
        Err(_) => false,
    }
}

/// Through the real command line: the shipped router file (its port made
/// free) listens on all interfaces, so a client reaches it on another
/// loopback address, 127.0.0.2; `--listen` overrides the file; a router on
/// 127.0.0.1 alone is not reached on 127.0.0.2. Only loopback is used.
// The guard is held across awaits on purpose: it orders whole tests (a
// blocking lock, on its own test thread), not tasks.
#[allow(clippy::await_holding_lock)]
#[tokio::test(flavor = "multi_thread")]
async fn the_router_listens_where_its_file_or_flag_says() {
    let _short = tests::short_processes();
    let dir = tests::temp_dir("router-file");
    let shipped = std::fs::read_to_string(workspace().join("config/router.json5")).expect("file");
    assert!(shipped.contains("tcp/0.0.0.0:7447"), "{shipped}");
    let port = free_port();
    let file = dir.join("router.json5");
    std::fs::write(&file, shipped.replace("7447", &port.to_string())).expect("write");
    let from_file = router(
        &[
            "router".into(),
            "--config".into(),
            file.display().to_string(),
        ],
        &dir.join("file.log"),
    );
    assert!(
        reaches(&format!("tcp/127.0.0.2:{port}")).await,
        "the file's 0.0.0.0 listener"
    );
    drop(from_file);

    let port = free_port();
    let flag_over_file = router(
        &[
            "router".into(),
            "--config".into(),
            file.display().to_string(),
            "--listen".into(),
            format!("tcp/127.0.0.1:{port}"),
        ],
        &dir.join("flag.log"),
    );
    assert!(
        reaches(&format!("tcp/127.0.0.1:{port}")).await,
        "the flag's listener"
    );
    assert!(
        !reaches(&format!("tcp/127.0.0.2:{port}")).await,
        "a 127.0.0.1 listener must refuse 127.0.0.2"
    );
    drop(flag_over_file);
}
