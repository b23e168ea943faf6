//! The controller node's pure step on the example observation files: one
//! command per target robot per frame, sequence numbers per robot, offline
//! agents, a refused target that keeps the old one, the emergency stop,
//! stops on shutdown.

use controller_node::config::ControllerFile;
use controller_node::step::{ControllerNode, NodeConfig, SHUTDOWN_FRAME};
use protocol::{CommandState, ImageObservations, ImagePoints, NodeDetail, TargetImage};

fn observations(name: &str) -> ImageObservations {
    let path = format!("{}/../examples/solve/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).expect("example")).expect("observations")
}

fn node() -> ControllerNode {
    let text = std::fs::read_to_string(format!(
        "{}/../examples/solve/controller.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("example settings");
    let settings = ControllerFile::parse(&text)
        .expect("toml")
        .validate()
        .expect("valid");
    ControllerNode::new(NodeConfig {
        settings,
        target: TargetImage {
            observations: observations("target.json"),
            layout: None,
        },
        command_valid_s: 0.5,
    })
    .expect("a usable target")
}

fn frame(k: u64) -> ImagePoints {
    ImagePoints {
        camera_id: "cam0".into(),
        frame: k,
        capture_time_s: 0.1 * k as f64,
        observations: observations("current.json"),
    }
}

#[test]
fn frames_get_one_command_per_robot_with_rising_sequences() {
    let mut n = node();
    let robots = n.robots();
    assert_eq!(robots.len(), 4);
    for k in 1..=3 {
        let (commands, status) = n.on_frame(&frame(k), 7.0);
        assert_eq!(commands.len(), robots.len());
        for (c, id) in commands.iter().zip(&robots) {
            assert_eq!(
                (c.robot_id, c.sequence, c.frame, c.stamp_s),
                (*id, k, k, 7.0)
            );
            assert_eq!(c.valid_for_s, 0.5);
        }
        assert_eq!(status.frame, k);
        assert_eq!(status.step, 1);
        assert!(status
            .robots
            .iter()
            .all(|r| r.status == CommandState::Active));
        assert_eq!(status.counters.received, k);
        assert_eq!(status.counters.sent, 4 * k);
    }
    // An agent that was alive and left: offline, stopped, left out.
    n.on_agent(robots[1], true);
    n.on_agent(robots[1], false);
    let (commands, status) = n.on_frame(&frame(4), 7.0);
    assert_eq!(status.offline, vec![robots[1]]);
    let line = status
        .robots
        .iter()
        .find(|r| r.id == robots[1])
        .expect("its line");
    assert_eq!(line.status, CommandState::Offline);
    let c = commands
        .iter()
        .find(|c| c.robot_id == robots[1])
        .expect("its command");
    assert_eq!((c.linear_mps, c.angular_radps), (0.0, 0.0));
    // A target without landmarks is refused and the old one kept.
    let mut bad = observations("target.json");
    bad.landmarks.clear();
    assert!(n
        .on_target(TargetImage {
            observations: bad,
            layout: None
        })
        .is_err());
    assert_eq!(n.target().observations, observations("target.json"));
    // A frame without landmarks 0.1 s after the last: the filter predicts
    // them (for up to hold_s = 1 s) and the robots are driven on.
    let mut blind = frame(5);
    blind.observations.landmarks.clear();
    let (commands, status) = n.on_frame(&blind, 7.0);
    assert_eq!(status.error, None);
    assert_eq!(
        commands.iter().filter(|c| c.linear_mps != 0.0).count(),
        3,
        "{commands:?}"
    );
    // Blind past hold_s: every robot halted, counted as a frame error.
    let mut blind = frame(20);
    blind.observations.landmarks.clear();
    let (commands, status) = n.on_frame(&blind, 7.0);
    assert!(status.error.is_some() && status.step == 0);
    assert!(status
        .robots
        .iter()
        .all(|r| matches!(r.status, CommandState::Halted | CommandState::Offline)));
    assert!(commands
        .iter()
        .all(|c| c.linear_mps == 0.0 && c.angular_radps == 0.0));
    // Shutdown: a stop per robot, answering no frame, sequences still rising.
    let stops = n.stop_all(9.0);
    assert_eq!(stops.len(), 4);
    assert!(stops
        .iter()
        .all(|c| c.frame == SHUTDOWN_FRAME && c.sequence == 7));
    let NodeDetail::Controller(d) = n.status(true).detail else {
        panic!("a controller detail");
    };
    assert_eq!((d.frames, d.frame_errors, d.offline_agents), (6, 1, 1));
}

/// The emergency stop: while latched every command is a stop, every robot
/// is `e-stopped` and the status says `estopped`, a new target keeps the
/// latch; after the resume the law drives again.
#[test]
fn the_emergency_stop_stops_every_command_until_resumed() {
    let mut n = node();
    let (driven, _) = n.on_frame(&frame(1), 7.0);
    assert!(driven.iter().any(|c| c.linear_mps != 0.0));
    let stop = protocol::EmergencyStop {
        engaged: true,
        stamp_s: 7.0,
        reason: "test".into(),
    };
    n.on_estop(&stop);
    assert_eq!(n.latch(), &stop);
    for k in 2..=4 {
        let (commands, status) = n.on_frame(&frame(k), 7.0);
        assert!(status.estopped);
        assert_eq!(commands.len(), 4);
        assert!(commands
            .iter()
            .all(|c| c.linear_mps == 0.0 && c.angular_radps == 0.0));
        assert!(status
            .robots
            .iter()
            .all(|r| r.status == CommandState::EStopped && r.linear_mps == 0.0));
        // The law keeps estimating.
        assert!(status.formation_error_percent.is_some());
        assert_eq!(status.stalled_s, None);
    }
    n.on_target(TargetImage {
        observations: observations("target.json"),
        layout: None,
    })
    .expect("the same target");
    assert!(n.on_frame(&frame(5), 7.0).1.estopped);
    n.on_estop(&protocol::EmergencyStop {
        engaged: false,
        ..stop
    });
    let (commands, status) = n.on_frame(&frame(6), 7.0);
    assert!(!status.estopped);
    assert!(status
        .robots
        .iter()
        .all(|r| r.status == CommandState::Active));
    assert!(commands.iter().any(|c| c.linear_mps != 0.0));
}
