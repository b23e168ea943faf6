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
