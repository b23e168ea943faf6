//! Detection cost per 1280x960 frame (`cargo bench -p camera-node --features
//! opencv --bench detection`): our detector (ArUco + roles, centres and
//! front points through each marker's homography) against a bare OpenCV
//! `detectMarkers` call with the same parameters on the same frame; and
//! the rendered camera's frame synthesis.

use std::path::PathBuf;

use camera_node::markers::MarkerConfig;
use camera_node::vision::detect::{read_image, Detector};
use camera_node::vision::render::{RenderOptions, Renderer, Scene};
use criterion::{criterion_main, Criterion};
use opencv::core::{Mat, Point2f, Vector};
use opencv::prelude::*;
use opencv::{aruco, imgproc};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn detection(c: &mut Criterion) {
    let mut group = c.benchmark_group("detect_1280x960");
    for sample in ["fig5-start", "hand-held-start"] {
        let frame = read_image(&data(&format!("{sample}.png"))).unwrap();
        let mut grey = Mat::default();
        imgproc::cvt_color(&frame, &mut grey, imgproc::COLOR_BGR2GRAY, 0).unwrap();
        let mut detector = Detector::new(MarkerConfig::default()).unwrap();
        group.bench_function(format!("{sample}/ours"), |b| {
            b.iter(|| detector.detect(&grey).unwrap())
        });
        let dictionary =
            aruco::get_predefined_dictionary(aruco::PREDEFINED_DICTIONARY_NAME::DICT_4X4_50)
                .unwrap();
        let mut params = aruco::DetectorParameters::create().unwrap();
        params.set_corner_refinement_method(aruco::CORNER_REFINE_SUBPIX);
        params.set_corner_refinement_win_size(4);
        params.set_corner_refinement_min_accuracy(0.01);
        params.set_min_marker_perimeter_rate(0.02);
        let mut corners = Vector::<Vector<Point2f>>::new();
        let mut rejected = Vector::<Vector<Point2f>>::new();
        let mut ids = Vector::<i32>::new();
        group.bench_function(format!("{sample}/bare_detectMarkers"), |b| {
            b.iter(|| {
                aruco::detect_markers(
                    &grey,
                    &dictionary,
                    &mut corners,
                    &mut ids,
                    &params,
                    &mut rejected,
                )
                .unwrap();
                ids.len()
            })
        });
    }
    group.finish();

    // Frame synthesis for the rendered camera: the fig5 start view.
    // 2.6 m up, 1 m back, looking at the workspace centre (the fig5 start).
    let eye = nalgebra::Vector3::new(0.5, -0.5, 2.6);
    let z = (nalgebra::Vector3::new(0.5, 0.5, 0.0) - eye).normalize();
    let x = z.cross(&nalgebra::Vector3::z()).normalize();
    let y = z.cross(&x);
    let pose = protocol::CameraPose {
        position_m: eye.into(),
        world_to_camera: [x.into(), y.into(), z.into()],
    };
    let intrinsics = protocol::Intrinsics {
        focal_px: 1600.0,
        principal_point: [640.0, 480.0],
        image_size: protocol::ImageSize::new(1280, 960),
        radial_k1: 0.0,
    };
    let robots: Vec<protocol::RobotPose> = (0..4)
        .map(|i| protocol::RobotPose {
            id: i + 1,
            x_m: 0.3 + 0.15 * f64::from(i),
            y_m: 0.5,
            heading_rad: f64::from(i),
        })
        .collect();
    let landmarks = [
        (100, [0.0, 0.0]),
        (101, [1.0, 0.0]),
        (102, [1.0, 1.0]),
        (103, [0.0, 1.0]),
    ];
    for (name, options) in [
        ("render_1280x960/sharp", RenderOptions::default()),
        (
            "render_1280x960/blur_noise_light",
            RenderOptions {
                blur_sigma_px: 0.7,
                noise_sigma: 3.0,
                lighting: 0.2,
                ..RenderOptions::default()
            },
        ),
    ] {
        let mut renderer = Renderer::new(MarkerConfig::default(), options).unwrap();
        let scene = Scene {
            camera: &pose,
            intrinsics: &intrinsics,
            robots: &robots,
            landmarks: &landmarks,
            time_s: 5.0,
        };
        let frame = renderer.render(&scene).unwrap().clone();
        let (seen, _) = Detector::new(MarkerConfig::default())
            .unwrap()
            .detect(&frame)
            .unwrap();
        assert_eq!(
            (seen.robots.len(), seen.landmarks.len()),
            (4, 4),
            "every marker in view"
        );
        c.bench_function(name, |b| b.iter(|| renderer.render(&scene).unwrap().rows()));
    }
}

#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::detection);
}
use group::benches;
criterion_main!(benches);
