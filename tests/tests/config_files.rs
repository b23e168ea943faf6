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
    for name in ["fig5-rendered", "hand-held-rendered"] {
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
