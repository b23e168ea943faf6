//! Every shipped scenario, run in-process, against the world's ground truth.

use std::path::PathBuf;

use system::{run_local, Scenario, ScenarioError};

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("scenario file");
    Scenario::parse(&text).expect("valid scenario")
}

/// Noise-free scenarios converge below 0.5% formation error with the
/// relative headings aligned, and the controller never loses a frame.
#[test]
fn noise_free_scenarios_converge() {
    for name in ["fig5", "fig6", "fig8", "fixed-camera", "hand-held"] {
        let r = run_local(&scenario(name)).expect("runs");
        let s = &r.summary;
        assert!(s.ground_truth.converged, "{name}: {s:?}");
        assert!(
            s.ground_truth.final_formation_error_percent < 0.5,
            "{name}: {}",
            s.ground_truth.final_formation_error_percent
        );
        assert!(
            s.ground_truth.final_heading_error_deg < 1.0,
            "{name}: {}",
            s.ground_truth.final_heading_error_deg
        );
        assert_eq!(s.controller_errors, 0, "{name}");
        assert_eq!(s.agent_rejections, 0, "{name}");
        // The controller's own desired points agree with the ground truth:
        // the last frame's step is step 2.
        assert_eq!(r.trajectory.last().and_then(|t| t.step), Some(2), "{name}");
    }
}

/// Fig. 7: 3 px noise, seed 5. Measured (docs/SIMULATION.md, "Results"):
/// final formation error 1.536 %, distance error 0.934 %, headings 2.07
/// deg; the bounds are about twice that.
#[test]
fn fig7_with_noise_stays_within_its_measured_bound() {
    let r = run_local(&scenario("fig7")).expect("runs");
    let s = &r.summary;
    assert!(s.ground_truth.converged, "{s:?}");
    assert!(s.ground_truth.final_formation_error_percent < 3.1, "{s:?}");
    assert!(s.ground_truth.final_distance_error_percent < 1.9, "{s:?}");
    assert!(s.ground_truth.final_heading_error_deg < 4.2, "{s:?}");
}

/// The method does not depend on the camera: without noise, fig8 (zoom
/// 12 -> 6 mm, a higher helix) drives the robots exactly as fig5 does.
#[test]
fn camera_motion_and_zoom_do_not_change_the_robots_paths() {
    let a = run_local(&scenario("fig5")).expect("runs").summary;
    let b = run_local(&scenario("fig8")).expect("runs").summary;
    for (p, q) in a
        .ground_truth
        .final_poses
        .iter()
        .zip(&b.ground_truth.final_poses)
    {
        assert!(
            (p.x_m - q.x_m).abs() < 1e-6 && (p.y_m - q.y_m).abs() < 1e-6,
            "{p:?} vs {q:?}"
        );
        assert!((p.heading_rad - q.heading_rad).abs() < 1e-6);
    }
}

/// Same seed, bit-identical runs (noise and dropout included).
#[test]
fn same_seed_gives_bit_identical_runs() {
    let mut scn = scenario("fig7");
    scn.camera.dropout = 0.05;
    scn.duration_s = 60.0;
    let (a, b) = (
        run_local(&scn).expect("runs"),
        run_local(&scn).expect("runs"),
    );
    assert_eq!(a.trajectory, b.trajectory);
    assert_eq!(a.summary, b.summary);
    scn.seed += 1;
    let c = run_local(&scn).expect("runs");
    assert_ne!(a.trajectory, c.trajectory);
}

/// The paper's Fig. 7 sweep in small: the final distance error of the
/// paper's law (no measurement filter) grows with the image noise (means
/// over three seeds). The filtered curve: `tests/filter.rs`.
#[test]
fn distance_error_grows_with_noise() {
    let mut base = scenario("fig5");
    base.controller.filter.enabled = Some(false);
    let mean_error = |sigma: f64| {
        let mut total = 0.0;
        for k in 0..3 {
            let mut scn = base.clone();
            scn.camera.noise_px = sigma;
            scn.seed = base.seed + k;
            scn.convergence.stop_when_converged = false;
            total += run_local(&scn)
                .expect("runs")
                .summary
                .ground_truth
                .final_distance_error_percent;
        }
        total / 3.0
    };
    let (e0, e4, e8) = (mean_error(0.0), mean_error(4.0), mean_error(8.0));
    assert!(e0 < e4 && e4 < e8, "{e0} {e4} {e8}");
    assert!(e8 < 3.0, "{e8}");
}

#[test]
fn bad_scenarios_name_the_key() {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/fig5.toml"),
    )
    .expect("scenario file");
    let err = |t: &str| Scenario::parse(t).expect_err("invalid").to_string();
    assert!(err(&text.replace("fps = 10.0", "fps = -1.0")).starts_with("camera.fps:"));
    assert!(err(&text.replace("fps = 10.0", "fps = 10.0\nframerate = 3")).contains("framerate"));
    assert!(err(&text.replace("size_m = 0.4 ", "size_m = 0.0 ")).starts_with("target.size_m:"));
    assert!(
        err(&text.replace("ids = [1, 2, 3, 4]", "ids = [1, 1, 3, 4]")).starts_with("robots.ids:")
    );
    assert!(err(&text.replace("kind = \"helix\"", "kind = \"spiral\"")).contains("spiral"));
    let e = Scenario::parse(&text.replace("min_spacing_m = 0.25", "min_spacing_m = 0.9"))
        .expect_err("cannot place");
    assert!(
        matches!(
            e,
            ScenarioError::Invalid {
                field: "robots.random",
                ..
            }
        ),
        "{e}"
    );
}

/// The rendered scenarios parse, name their bad render values, and refuse
/// the virtual in-process runner rather than silently projecting.
#[test]
fn rendered_scenarios_parse_and_refuse_the_virtual_runner() {
    use system::scenario::CameraMode;
    for name in [
        "fig5-rendered",
        "hand-held-rendered",
        "two-cameras-rendered",
    ] {
        let scn = scenario(name);
        assert_eq!(scn.camera.mode, CameraMode::Rendered, "{name}");
        assert!(
            matches!(run_local(&scn), Err(system::RunError::RenderedNeedsCamera)),
            "{name}"
        );
    }
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/hand-held-rendered.toml"),
    )
    .expect("scenario file");
    let err = |t: &str| Scenario::parse(t).expect_err("invalid").to_string();
    assert!(err(&text.replace("lighting = 0.2", "lighting = 1.5"))
        .starts_with("camera.render.lighting:"));
    assert!(
        err(&text.replace("robot_marker_m = 0.08", "robot_marker_m = 0"))
            .starts_with("camera.render.robot_marker_m:")
    );
    assert!(
        err(&text.replace("mode = \"rendered\"", "mode = \"photographed\""))
            .contains("photographed")
    );
}
