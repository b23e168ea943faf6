//! The virtual camera against a hand-built `K [R | t]`, and its noise model.

use camera_node::{project, MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use protocol::{CameraPose, ImageSize, Intrinsics, RobotPose};

/// Camera 2 m above the origin looking straight down, image x = world X,
/// image y = world -Y: R = diag(1, -1, -1), t = -R C.
fn down_camera() -> CameraPose {
    CameraPose {
        position_m: [0.0, 0.0, 2.0],
        world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    }
}

fn intrinsics(focal_mm: f64) -> Intrinsics {
    Intrinsics {
        focal_px: focal_mm * 1e-3 / 3.75e-6,
        principal_point: [640.0, 480.0],
        image_size: ImageSize::new(1280, 960),
        radial_k1: 0.0,
    }
}

#[test]
#[allow(clippy::needless_range_loop)] // index notation mirrors the matrix product
fn matches_a_hand_built_projection_matrix() {
    // A tilted camera: rotation about X by 30 degrees of the looking-down one.
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    // world_to_camera = R_down * Rx(-30deg)^T ... written out by hand:
    // rows are the camera axes in world coordinates.
    let x_axis = [1.0, 0.0, 0.0];
    let z_axis = [0.0, s, -c]; // optical axis tilted towards +Y
    let y_axis = [0.0, -c, -s]; // z cross x
    let pose = CameraPose {
        position_m: [0.2, -1.0, 2.5],
        world_to_camera: [x_axis, y_axis, z_axis],
    };
    let k = intrinsics(8.0);
    // P = K [R | -R C] as a 3x4 matrix.
    let f = k.focal_px;
    let rc: Vec<f64> = (0..3)
        .map(|i| {
            -(0..3)
                .map(|j| pose.world_to_camera[i][j] * pose.position_m[j])
                .sum::<f64>()
        })
        .collect();
    let kmat = [[f, 0.0, 640.0], [0.0, f, 480.0], [0.0, 0.0, 1.0]];
    let mut p = [[0.0; 4]; 3];
    for i in 0..3 {
        for j in 0..4 {
            p[i][j] = (0..3)
                .map(|m| {
                    kmat[i][m]
                        * if j < 3 {
                            pose.world_to_camera[m][j]
                        } else {
                            rc[m]
                        }
                })
                .sum();
        }
    }
    for world in [[0.0, 0.0, 0.0], [0.3, 0.4, 0.0], [-0.2, 0.8, 0.1]] {
        let h: Vec<f64> = (0..3)
            .map(|i| p[i][0] * world[0] + p[i][1] * world[1] + p[i][2] * world[2] + p[i][3])
            .collect();
        let want = (h[0] / h[2], h[1] / h[2]);
        let got = project(&pose, &k, world).expect("in view");
        assert!(
            (got.u - want.0).abs() < 1e-9 && (got.v - want.1).abs() < 1e-9,
            "{got:?} vs {want:?}"
        );
    }
}

#[test]
fn zoom_scales_pixel_offsets_with_focal_length() {
    let pose = down_camera();
    let a = project(&pose, &intrinsics(6.0), [0.1, 0.05, 0.0]).expect("in view");
    let b = project(&pose, &intrinsics(12.0), [0.1, 0.05, 0.0]).expect("in view");
    assert!(((b.u - 640.0) / (a.u - 640.0) - 2.0).abs() < 1e-12);
    assert!(((b.v - 480.0) / (a.v - 480.0) - 2.0).abs() < 1e-12);
    // By hand: f = 1600 px at 6 mm, depth 2 m: u = 640 + 1600 * 0.1 / 2.
    assert!((a.u - 720.0).abs() < 1e-9 && (a.v - (480.0 - 40.0)).abs() < 1e-9);
}

#[test]
fn off_image_and_behind_camera_are_not_seen() {
    let pose = down_camera();
    let k = intrinsics(8.0);
    assert!(
        project(&pose, &k, [5.0, 0.0, 0.0]).is_none(),
        "outside the image"
    );
    assert!(
        project(&pose, &k, [0.0, 0.0, 3.0]).is_none(),
        "behind the camera"
    );
    let mut cam = VirtualCamera::new(VirtualCameraConfig::default(), 1);
    let robots = [
        RobotPose {
            id: 1,
            x_m: 0.0,
            y_m: 0.0,
            heading_rad: 0.0,
        },
        RobotPose {
            id: 2,
            x_m: 9.0,
            y_m: 0.0,
            heading_rad: 0.0,
        },
    ];
    let obs = cam.observe(&pose, &k, &robots, &[(100, [0.1, 0.1]), (101, [0.0, 7.0])]);
    assert_eq!(obs.robots.iter().map(|r| r.id).collect::<Vec<_>>(), vec![1]);
    assert_eq!(
        obs.landmarks.iter().map(|l| l.id).collect::<Vec<_>>(),
        vec![100]
    );
    // Heading 0 points along +y: the front point is up the image (smaller v).
    let r = obs.robots[0];
    let front = r.front.expect("front seen");
    assert!((front.u - r.pixel.u).abs() < 1e-9 && front.v < r.pixel.v);
}

#[test]
fn noise_has_the_configured_mean_and_sigma() {
    let sigma = 3.0;
    let config = VirtualCameraConfig {
        noise_sigma_px: sigma,
        ..VirtualCameraConfig::default()
    };
    let mut cam = VirtualCamera::new(config, 42);
    let pose = down_camera();
    let k = intrinsics(8.0);
    let truth = project(&pose, &k, [0.1, 0.2, 0.0]).expect("in view");
    let robots = [RobotPose {
        id: 1,
        x_m: 0.1,
        y_m: 0.2,
        heading_rad: 0.0,
    }];
    let n = 10_000;
    let (mut sum, mut sum2) = (0.0, 0.0);
    for _ in 0..n {
        let obs = cam.observe(&pose, &k, &robots, &[]);
        let e = obs.robots[0].pixel.u - truth.u;
        sum += e;
        sum2 += e * e;
    }
    let mean = sum / n as f64;
    let sd = (sum2 / n as f64 - mean * mean).sqrt();
    assert!(mean.abs() < 0.02 * sigma, "mean {mean}");
    assert!((sd - sigma).abs() < 0.02 * sigma, "sd {sd}");
}

#[test]
fn same_seed_same_frames_and_dropout_rate() {
    let config = VirtualCameraConfig {
        noise_sigma_px: 1.0,
        dropout_probability: 0.2,
        frame_loss_probability: 0.0,
        marker: MarkerGeometry {
            height_m: 0.07,
            front_offset_m: 0.03,
        },
    };
    let pose = down_camera();
    let k = intrinsics(8.0);
    let robots: Vec<_> = (0..5)
        .map(|i| RobotPose {
            id: i,
            x_m: 0.05 * i as f64,
            y_m: 0.0,
            heading_rad: 1.0,
        })
        .collect();
    let (mut a, mut b) = (VirtualCamera::new(config, 9), VirtualCamera::new(config, 9));
    let mut seen = 0;
    for _ in 0..2000 {
        let (oa, ob) = (
            a.observe(&pose, &k, &robots, &[]),
            b.observe(&pose, &k, &robots, &[]),
        );
        assert_eq!(oa, ob);
        seen += oa.robots.len();
    }
    let rate = 1.0 - seen as f64 / 10_000.0;
    assert!((rate - 0.2).abs() < 0.02, "dropout rate {rate}");
}
