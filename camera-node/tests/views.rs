//! Several cameras (a world state with `views`): a camera node takes its
//! own camera's pose and intrinsics, so its pixels are the projection
//! through its view and not the first camera's; a robot outside its image
//! is not in its frame; a node whose id the world does not list drops the
//! state and says why. Checked against `protocol::camera_model::project`
//! by hand-picked poses.

use camera_node::step::{CameraNode, Virtual};
use camera_node::{MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use protocol::camera_model::project;
use protocol::{CameraPose, CameraView, ImageSize, Intrinsics, RobotPose, RobotState, WorldState};

/// Straight down from `(x, y, z)`, image `x` along the floor's `x`, image
/// `y` along the floor's `-y`.
fn down_from(x: f64, y: f64, z: f64) -> CameraPose {
    CameraPose {
        position_m: [x, y, z],
        world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    }
}

fn intrinsics() -> Intrinsics {
    Intrinsics {
        focal_px: 1000.0,
        principal_point: [640.0, 480.0],
        image_size: ImageSize::new(1280, 960),
        radial_k1: 0.0,
    }
}

fn robot(id: u32, x: f64, y: f64) -> RobotState {
    RobotState {
        pose: RobotPose {
            id,
            x_m: x,
            y_m: y,
            heading_rad: 0.0,
        },
        linear_mps: 0.0,
        angular_radps: 0.0,
    }
}

fn node(id: &str) -> CameraNode<Virtual> {
    let camera = VirtualCamera::new(
        VirtualCameraConfig {
            noise_sigma_px: 0.0,
            dropout_probability: 0.0,
            frame_loss_probability: 0.0,
            marker: MarkerGeometry {
                height_m: 0.0,
                front_offset_m: 0.05,
            },
        },
        1,
    );
    CameraNode::new(id, Virtual::new(camera))
}

#[test]
fn each_camera_node_sees_through_its_own_view() {
    // Two cameras 1 m up over x = 0 and x = 1: each sees 0.64 m either
    // side in x. Robot 1 at x = 0.1 (left only), 2 at x = 0.5 (both), 3
    // at x = 0.9 (right only).
    let (left, right) = (down_from(0.0, 0.5, 1.0), down_from(1.0, 0.5, 1.0));
    let state = WorldState {
        tick: 7,
        time_s: 0.7,
        robots: vec![robot(1, 0.1, 0.5), robot(2, 0.5, 0.6), robot(3, 0.9, 0.4)],
        camera: left,
        intrinsics: intrinsics(),
        landmarks: vec![(100, [-0.2, 0.2]), (110, [1.2, 0.2])],
        lockstep: true,
        views: vec![
            CameraView {
                id: "left".into(),
                camera: left,
                intrinsics: intrinsics(),
            },
            CameraView {
                id: "right".into(),
                camera: right,
                intrinsics: intrinsics(),
            },
        ],
    };
    for (id, pose, seen, landmark) in [("left", left, [1, 2], 100), ("right", right, [2, 3], 110)] {
        let points = node(id).on_world_state(&state, 0.0).expect("a frame");
        assert_eq!((points.camera_id.as_str(), points.frame), (id, 7));
        let ids: Vec<u32> = points.observations.robots.iter().map(|r| r.id).collect();
        assert_eq!(ids, seen, "camera {id}");
        for r in &points.observations.robots {
            let truth = state.robots.iter().find(|s| s.pose.id == r.id).unwrap();
            let want = project(&pose, &intrinsics(), [truth.pose.x_m, truth.pose.y_m, 0.0])
                .expect("in view");
            assert_eq!((r.pixel.u, r.pixel.v), (want.u, want.v), "camera {id}");
        }
        // By hand: robot 2 at (0.5, 0.6) from a camera 1 m up over
        // (0 or 1, 0.5) is 0.5 m to the right or left and 0.1 m up the
        // image: u = 640 +- 500, v = 480 - 100.
        let two = points.observations.robot(2).unwrap();
        let u = if id == "left" { 1140.0 } else { 140.0 };
        assert!((two.pixel.u - u).abs() < 1e-9 && (two.pixel.v - 380.0).abs() < 1e-9);
        let lids: Vec<u32> = points.observations.landmarks.iter().map(|l| l.id).collect();
        assert_eq!(lids, [landmark], "camera {id}");
    }
    // A node that is none of the world's cameras makes no frame.
    let mut stranger = node("cam0");
    assert!(stranger.on_world_state(&state, 0.0).is_none());
    let status = stranger.status(false);
    assert_eq!(status.counters.dropped, 1);
    let problem = status.problem.expect("a problem");
    assert!(
        problem.contains("cam0") && problem.contains("left, right"),
        "{problem}"
    );
    // One camera (no views): any id takes `camera`.
    let one = WorldState {
        views: vec![],
        ..state.clone()
    };
    let points = node("cam0").on_world_state(&one, 0.0).expect("a frame");
    let ids: Vec<u32> = points.observations.robots.iter().map(|r| r.id).collect();
    assert_eq!(ids, [1, 2]);
}
