//! A robot hidden from the camera (`[camera] occlusions`): the controller
//! keeps its last command for `hold_s` (its place predicted from it, status
//! `predicted`), then stops it, and drives it again as soon as it is seen.
//! Ground truth from the simulated world.

use system::{run_local, Scenario};

fn fig5_with(extra: &str) -> Scenario {
    let path = format!("{}/../scenarios/fig5.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(path).expect("fig5");
    // Insert into [camera] / [controller] by appending whole tables.
    Scenario::parse(&format!("{text}\n{extra}")).expect("valid")
}

/// The commands robot 2 got in frames captured in `[from, to)`.
fn commands_of(r: &system::RunResult, robot: u32, from: f64, to: f64) -> Vec<(f64, f64)> {
    r.trajectory
        .iter()
        .filter(|s| s.t_s >= from && s.t_s < to)
        .filter_map(|s| s.commands.iter().find(|c| c.0 == robot).map(|c| (c.1, c.2)))
        .collect()
}

#[test]
fn a_hidden_robot_keeps_its_command_for_hold_s_then_stops_then_resumes() {
    let mut scn = fig5_with("");
    scn.camera.occlusions = vec![camera_node::step::Occlusion {
        robot: 2,
        from_s: 20.0,
        to_s: 22.0,
    }];
    let r = run_local(&scn).expect("runs");
    let g = &r.summary.ground_truth;
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0);
    // Seen until 20 s: driven.
    let before = commands_of(&r, 2, 19.0, 20.0);
    assert!(before.iter().all(|c| c.0 > 0.0), "{before:?}");
    // Hidden, up to hold_s = 1 s: the last command while it was seen, kept.
    let last_seen = *before.last().expect("frames");
    let held = commands_of(&r, 2, 20.0, 20.95);
    assert_eq!(held.len(), 10);
    assert!(
        held.iter().all(|c| *c == last_seen),
        "{held:?} vs {last_seen:?}"
    );
    // Past hold_s: stopped.
    let stopped = commands_of(&r, 2, 21.05, 22.0);
    assert!(
        !stopped.is_empty() && stopped.iter().all(|c| *c == (0.0, 0.0)),
        "{stopped:?}"
    );
    // Seen again: driven at once (the first frame after the window).
    let again = commands_of(&r, 2, 22.0, 22.15);
    assert!(again.iter().all(|c| c.0 > 0.0), "{again:?}");

    // Over processes the camera node gets the same window.
    let settings = system::nodes::NodeSettings::from_scenario(&scn).expect("settings");
    let files = system::nodes::NodeFiles::in_dir(std::path::Path::new("/tmp"));
    let launch = system::nodes::Launch {
        clock: system::nodes::Clock::Lockstep,
        speed: 1.0,
        connection: system::nodes::Connection {
            peer_links: false,
            endpoint: "tcp/127.0.0.1:7447".into(),
            namespace: "t".into(),
            exit_with_parent: false,
            lab: None,
        },
    };
    let camera = settings
        .commands(&files, &launch, &[system::nodes::NodeRole::Camera])
        .pop()
        .expect("camera");
    let at = camera
        .args
        .iter()
        .position(|a| a == "--occlude")
        .expect("--occlude");
    assert_eq!(camera.args[at + 1], "2:20-22");

    // hold_s = 0: stopped from the first frame it is hidden in.
    let mut at_once = scn.clone();
    at_once.controller.occlusion.hold_s = 0.0;
    let r0 = run_local(&at_once).expect("runs");
    let hidden = commands_of(&r0, 2, 20.0, 22.0);
    assert!(hidden.iter().all(|c| *c == (0.0, 0.0)), "{hidden:?}");
    assert!(r0.summary.ground_truth.converged);
}

#[test]
fn occlusion_windows_are_checked() {
    let bad = |extra: &str| {
        let path = format!("{}/../scenarios/fig5.toml", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(path).expect("fig5");
        let text = text.replace("[camera]\n", &format!("[camera]\nocclusions = [{extra}]\n"));
        Scenario::parse(&text).expect_err("refused").to_string()
    };
    let e = bad("{ robot = 9, from_s = 1.0, to_s = 2.0 }");
    assert!(
        e.contains("camera.occlusions") && e.contains("robot 9"),
        "{e}"
    );
    let e = bad("{ robot = 2, from_s = 3.0, to_s = 2.0 }");
    assert!(e.contains("from_s must be before to_s"), "{e}");
}

/// 30 % of the frames lost (nothing detected in them): the robots keep
/// their commands through the lost frames (each lost frame is within
/// `hold_s` of the last good one, or the robot is stopped), the run
/// converges without a collision, and no robot is ever stopped before the
/// formation has converged.
#[test]
fn lost_frames_are_not_a_stop_of_everybody() {
    let path = format!("{}/../scenarios/fig5.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(path).expect("fig5");
    let lossy = Scenario::parse(&text.replace("[camera]\n", "[camera]\nframe_loss = 0.3\n"))
        .expect("valid");
    let clean = Scenario::parse(&text).expect("valid");
    let r = run_local(&lossy).expect("runs");
    let g = &r.summary.ground_truth;
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0);
    let frames = r.trajectory.len();
    let lost = r
        .trajectory
        .iter()
        .filter(|s| s.image_points.is_empty())
        .count();
    let share = lost as f64 / frames as f64;
    eprintln!("{lost} of {frames} frames lost");
    assert!((0.27..0.33).contains(&share), "{lost} of {frames} lost");
    // Through every lost frame the robots keep driving (or turning).
    let mut held = 0;
    let first_good = r
        .trajectory
        .iter()
        .position(|s| !s.image_points.is_empty())
        .expect("a frame seen");
    for s in &r.trajectory[first_good..] {
        if g.convergence_time_s.is_some_and(|t| s.t_s >= t) {
            break;
        }
        for c in &s.commands {
            assert!(
                (c.1, c.2) != (0.0, 0.0),
                "t = {} s: robot {} stopped",
                s.t_s,
                c.0
            );
        }
        held += usize::from(s.image_points.is_empty());
    }
    assert!(held > 100, "{held} lost frames before convergence");
    let t_lossy = g.convergence_time_s.unwrap();
    let t_clean = run_local(&clean)
        .unwrap()
        .summary
        .ground_truth
        .convergence_time_s
        .unwrap();
    eprintln!("converged at {t_lossy} s with 30 % loss, {t_clean} s without");
    assert!(t_lossy < 1.2 * t_clean, "{t_lossy} vs {t_clean}");
}
