//! The OpenCV path against ground truth: frames rendered through random
//! camera poses are detected, and the detections are compared with the
//! true projections of the markers' centres and front points (computed by
//! the virtual camera's `project`, independent of OpenCV).
#![cfg(feature = "opencv")]

use camera_node::markers::MarkerConfig;
use camera_node::project;
use camera_node::vision::detect::{read_image, Detector};
use camera_node::vision::render::{RenderOptions, Renderer, Scene};
use camera_node::vision::sheets::{markers_for, png_px_per_mm, write_sheets};
use camera_node::vision::VisionError;
use nalgebra::{Matrix3, Vector3};
use opencv::core::{self, Mat, Scalar};
use opencv::imgproc;
use opencv::prelude::*;
use protocol::{CameraPose, ImageSize, Intrinsics, PixelPoint, RobotPose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const LANDMARKS: [(u32, [f64; 2]); 4] = [
    (100, [0.0, 0.0]),
    (101, [1.0, 0.0]),
    (102, [1.0, 1.0]),
    (103, [0.0, 1.0]),
];

/// A camera at `eye` looking at `at`, rolled by `roll` about its axis.
fn camera(eye: Vector3<f64>, at: Vector3<f64>, roll: f64) -> CameraPose {
    let z = (at - eye).normalize();
    let mut x = z.cross(&Vector3::z());
    if x.norm() < 1e-9 {
        x = Vector3::x();
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let (c, s) = (roll.cos(), roll.sin());
    let (xr, yr) = (x * c + y * s, y * c - x * s);
    let r = Matrix3::from_rows(&[xr.transpose(), yr.transpose(), z.transpose()]);
    CameraPose {
        position_m: eye.into(),
        world_to_camera: [
            [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
            [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
            [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
        ],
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

/// True when the marker with its quiet zone (side `size * 8/6` for 4x4
/// markers) lies wholly inside the image, 3 px from the border.
fn fully_in_view(
    pose: &CameraPose,
    k: &Intrinsics,
    centre: [f64; 3],
    ex: [f64; 2],
    ey: [f64; 2],
    size: f64,
) -> bool {
    let half = size * 8.0 / 6.0 / 2.0;
    [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
        .iter()
        .all(|&(a, b)| {
            let p = [
                centre[0] + half * (a * ex[0] + b * ey[0]),
                centre[1] + half * (a * ex[1] + b * ey[1]),
                centre[2],
            ];
            project(pose, k, p).is_some_and(|q| {
                q.u > 3.0
                    && q.v > 3.0
                    && q.u < k.image_size.width as f64 - 3.0
                    && q.v < k.image_size.height as f64 - 3.0
            })
        })
}

fn dist(a: PixelPoint, b: PixelPoint) -> f64 {
    (a.u - b.u).hypot(a.v - b.v)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Errors {
    centre_px: Vec<f64>,
    heading_deg: Vec<f64>,
    expected: usize,
    found: usize,
}

/// Renders `poses` random views and detects them.
fn run_poses(seed: u64, poses: usize, options: RenderOptions) -> Errors {
    let config = MarkerConfig::default();
    let mut renderer = Renderer::new(config.clone(), options).unwrap();
    let mut detector = Detector::new(config.clone()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut e = Errors {
        centre_px: vec![],
        heading_deg: vec![],
        expected: 0,
        found: 0,
    };
    let h = options.marker_height_m;
    for _ in 0..poses {
        // Robots on a 3x2 grid with jitter, random headings.
        let robots: Vec<RobotPose> = (0..6)
            .map(|i| RobotPose {
                id: i + 1,
                x_m: 0.25 + 0.25 * (i % 3) as f64 + rng.random_range(-0.04..0.04),
                y_m: 0.3 + 0.4 * (i / 3) as f64 + rng.random_range(-0.04..0.04),
                heading_rad: rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
            })
            .collect();
        let focal_mm = rng.random_range(4.0..12.0);
        let tilt = rng.random_range(0.0f64..50.0).to_radians();
        let yaw = rng.random_range(0.0..std::f64::consts::TAU);
        // Closer for longer lenses so that the workspace stays in view.
        let range = 0.35 * focal_mm * rng.random_range(0.8..1.1);
        let at = Vector3::new(
            0.5 + rng.random_range(-0.1..0.1),
            0.5 + rng.random_range(-0.1..0.1),
            0.0,
        );
        let eye = at
            + Vector3::new(
                range * tilt.sin() * yaw.cos(),
                range * tilt.sin() * yaw.sin(),
                range * tilt.cos(),
            );
        let pose = camera(eye, at, rng.random_range(-0.5..0.5));
        let k = intrinsics(focal_mm);
        let scene = Scene {
            camera: &pose,
            intrinsics: &k,
            robots: &robots,
            landmarks: &LANDMARKS,
            time_s: rng.random_range(0.0..20.0),
        };
        let frame = renderer.render(&scene).unwrap().clone();
        let (obs, stats) = detector.detect(&frame).unwrap();
        assert_eq!(stats.unknown, 0, "a marker id that is not in the scene");
        assert_eq!(stats.duplicates, 0);
        for r in &robots {
            let (s, c) = r.heading_rad.sin_cos();
            let inview = fully_in_view(
                &pose,
                &k,
                [r.x_m, r.y_m, h],
                [c, s],
                [-s, c],
                config.robot_size_m,
            );
            let seen = obs.robot(r.id);
            if !inview {
                continue;
            }
            e.expected += 1;
            let Some(seen) = seen else { continue };
            e.found += 1;
            let truth = project(&pose, &k, [r.x_m, r.y_m, h]).unwrap();
            let f = config.front_offset_m;
            let tf = project(&pose, &k, [r.x_m - f * s, r.y_m + f * c, h]).unwrap();
            e.centre_px.push(dist(seen.pixel, truth));
            let front = seen.front.expect("front point in view");
            let a = (front.v - seen.pixel.v).atan2(front.u - seen.pixel.u);
            let b = (tf.v - truth.v).atan2(tf.u - truth.u);
            let d = (a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            e.heading_deg.push(d.abs().to_degrees());
        }
        for &(id, [x, y]) in &LANDMARKS {
            if !fully_in_view(
                &pose,
                &k,
                [x, y, 0.0],
                [1.0, 0.0],
                [0.0, 1.0],
                config.landmark_size_m,
            ) {
                continue;
            }
            e.expected += 1;
            if let Some(seen) = obs.landmark(id) {
                e.found += 1;
                let truth = project(&pose, &k, [x, y, 0.0]).unwrap();
                e.centre_px.push(dist(seen.pixel, truth));
            }
        }
    }
    e
}

#[test]
fn rendered_random_views_are_detected_at_sub_pixel_accuracy() {
    let mut e = run_poses(
        11,
        40,
        RenderOptions {
            marker_height_m: 0.05,
            ..RenderOptions::default()
        },
    );
    assert!(e.expected > 300, "only {} markers in view", e.expected);
    assert_eq!(e.found, e.expected, "every marker fully in view is found");
    let c = median(&mut e.centre_px);
    let hd = median(&mut e.heading_deg);
    let worst = e.centre_px.last().copied().unwrap();
    eprintln!(
        "{} markers: median centre error {c:.3} px (worst {worst:.3}), median heading error {hd:.3} deg",
        e.expected
    );
    // Measured: 0.050 px and 0.175 deg (docs/SIMULATION.md); about twice that.
    assert!(c < 0.1, "median centre error {c} px");
    assert!(hd < 0.35, "median heading error {hd} deg");
}

#[test]
fn blur_noise_and_lighting_still_give_sub_pixel_centres() {
    let mut e = run_poses(
        12,
        20,
        RenderOptions {
            marker_height_m: 0.05,
            blur_sigma_px: 0.8,
            noise_sigma: 4.0,
            lighting: 0.3,
            seed: 3,
            ..RenderOptions::default()
        },
    );
    assert!(
        e.found as f64 >= 0.98 * e.expected as f64,
        "{} of {}",
        e.found,
        e.expected
    );
    let c = median(&mut e.centre_px);
    let hd = median(&mut e.heading_deg);
    eprintln!(
        "degraded: {} of {}, median centre {c:.3} px, heading {hd:.3} deg",
        e.found, e.expected
    );
    // Measured: 0.053 px and 0.060 deg; about twice that.
    assert!(c < 0.11 && hd < 0.12, "centre {c} px, heading {hd} deg");
}

#[test]
fn noise_images_give_no_detections() {
    let mut detector = Detector::new(MarkerConfig::default()).unwrap();
    let mut rng = core::RNG::new(77).unwrap();
    let mut markers = 0;
    for k in 0..30 {
        let mut img =
            Mat::new_rows_cols_with_default(960, 1280, core::CV_8UC1, Scalar::all(0.0)).unwrap();
        if k % 2 == 0 {
            rng.fill(
                &mut img,
                core::RNG_UNIFORM,
                &Scalar::all(0.0),
                &Scalar::all(256.0),
                false,
            )
            .unwrap();
        } else {
            rng.fill(
                &mut img,
                core::RNG_NORMAL,
                &Scalar::all(128.0),
                &Scalar::all(60.0),
                true,
            )
            .unwrap();
        }
        if k % 3 == 0 {
            // Blobs: blurred noise has structure at several scales.
            let mut b = Mat::default();
            imgproc::gaussian_blur(
                &img,
                &mut b,
                core::Size::new(0, 0),
                1.0 + k as f64 / 5.0,
                0.0,
                core::BORDER_REFLECT,
            )
            .unwrap();
            img = b;
        }
        markers += detector.markers(&img).unwrap().len();
    }
    assert_eq!(markers, 0, "false detections on noise");
}

#[test]
fn printed_sheets_have_every_marker_at_its_size() {
    let dir = std::env::temp_dir().join(format!("rdv-sheets-{}", std::process::id()));
    let config = MarkerConfig::default();
    let markers = markers_for(&config, &[1, 2, 3, 4, 5, 6]);
    let files = write_sheets(&config, &markers, &dir, "markers").unwrap();
    assert!(files.iter().any(|f| f.extension().unwrap() == "svg"));
    let mut detector = Detector::new(config.clone()).unwrap();
    let mut seen = Vec::new();
    for png in files.iter().filter(|f| f.extension().unwrap() == "png") {
        let img = read_image(png).unwrap();
        let found = detector.markers(&img).unwrap().to_vec();
        for m in found {
            let side = (m.corners[0][0] - m.corners[1][0]).hypot(m.corners[0][1] - m.corners[1][1]);
            let expect_mm = if m.marker_id >= 46 { 100.0 } else { 80.0 };
            let mm = side / png_px_per_mm();
            assert!(
                (mm - expect_mm).abs() < 0.5,
                "marker {} is {mm} mm",
                m.marker_id
            );
            seen.push(m.marker_id);
        }
        let svg = std::fs::read_to_string(png.with_extension("svg")).unwrap();
        assert!(
            svg.contains("width=\"210mm\""),
            "{}: not A4 wide",
            png.display()
        );
        assert!(
            svg.contains("robot") || svg.contains("landmark"),
            "{}: no marker labels",
            png.display()
        );
    }
    seen.sort();
    assert_eq!(seen, vec![1, 2, 3, 4, 5, 6, 46, 47, 48, 49]);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_image_files_give_clear_errors() {
    let dir = std::env::temp_dir().join(format!("rdv-badimg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let empty = dir.join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    let text = dir.join("notes.png");
    std::fs::write(&text, b"this is not an image\n").unwrap();
    let corrupt = dir.join("corrupt.png");
    let mut png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR".to_vec();
    png.extend_from_slice(&[0xde; 40]);
    std::fs::write(&corrupt, png).unwrap();
    let cases = [
        (dir.join("missing.png"), "No such file"),
        (empty, "empty"),
        (text, "not an image"),
        (corrupt, "not an image"),
    ];
    for (path, words) in cases {
        match read_image(&path) {
            Err(e @ VisionError::File { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(words) && msg.contains(path.to_str().unwrap()),
                    "{msg}"
                );
            }
            other => panic!("{}: {other:?}", path.display()),
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A world state that asks the rendered camera for a huge frame is refused
/// and counted (`oversize_frames`, a dropped frame), never allocated; the
/// camera goes on with the next, normal frame.
#[test]
fn an_oversize_world_state_is_refused_and_counted() {
    use camera_node::step::{CameraNode, Rendered};
    use protocol::{NodeDetail, RobotState, WorldState};
    let config = MarkerConfig::default();
    let rendered = Rendered::new(
        Renderer::new(config.clone(), RenderOptions::default()).unwrap(),
        Detector::new(config).unwrap(),
    );
    let mut node = CameraNode::new("cam0", rendered);
    let mut state = WorldState {
        tick: 0,
        time_s: 0.0,
        robots: vec![RobotState {
            pose: RobotPose {
                id: 1,
                x_m: 0.5,
                y_m: 0.5,
                heading_rad: 0.0,
            },
            linear_mps: 0.0,
            angular_radps: 0.0,
        }],
        camera: camera(
            Vector3::new(0.5, 0.45, 2.5),
            Vector3::new(0.5, 0.5, 0.0),
            0.0,
        ),
        intrinsics: Intrinsics {
            image_size: ImageSize::new(100_000, 100_000),
            ..intrinsics(6.0)
        },
        landmarks: LANDMARKS.to_vec(),
        lockstep: true,
        views: vec![],
    };
    assert!(node.on_world_state(&state, 0.0).is_none());
    let detail = |n: &CameraNode<Rendered>| match n.status(false).detail {
        NodeDetail::Camera(d) => d,
        other => panic!("{other:?}"),
    };
    assert_eq!(detail(&node).oversize_frames, 1);
    assert_eq!(node.counters().dropped, 1);
    assert!(node.problem().unwrap().contains("100000x100000"));
    // One side too long, though the pixel count would pass.
    state.intrinsics.image_size = ImageSize::new(20_000, 10);
    assert!(node.on_world_state(&state, 0.0).is_none());
    assert_eq!(detail(&node).oversize_frames, 2);
    // The next frame of a normal size is rendered and detected.
    state.tick = 1;
    state.intrinsics = intrinsics(6.0);
    let points = node.on_world_state(&state, 0.0).expect("a normal frame");
    assert_eq!(points.frame, 1);
    assert_eq!(points.observations.landmarks.len(), 4);
    assert_eq!(detail(&node).frames_detected, 1);
}
