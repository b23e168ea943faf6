//! Formations that travel (`[target.motion]`), run in-process against the
//! world's ground truth: the path is evaluated by the world with its own
//! arithmetic (`sim_world::travel`), so a tracking error near zero is the
//! controller's table and the robots agreeing with an independent path.
//! Bounds are about twice the worst of seeds 1-10 (docs/SIMULATION.md,
//! "Formations that travel").

use std::path::PathBuf;

use sim_world::travel::TravelTruth;
use system::{run_local, Scenario, Summary};

fn text(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    std::fs::read_to_string(path).expect("scenario file")
}

/// The robots' centroid, by hand.
fn centroid(poses: &[protocol::RobotPose]) -> (f64, f64) {
    let n = poses.len() as f64;
    poses
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.x_m / n, y + p.y_m / n))
}

fn run(text: &str, seed: u64, noise_px: f64) -> (Summary, TravelTruth) {
    let mut scn = Scenario::parse(text).expect("valid scenario");
    scn.seed = seed;
    scn.camera.noise_px = noise_px;
    let s = run_local(&scn).expect("runs").summary;
    let t = s.ground_truth.travel.clone().expect("travel measures");
    (s, t)
}

/// The case: fig5's camera, four robots, once round a 0.5 m
/// circle at 2 cm/s. Noise-free over ten random starts (worst measured:
/// RMS formation error while moving 0.21 %, centre's tracking error 0.05
/// cm RMS), then with 3 px of noise (1.28 %, 0.30 cm); zero contacts.
#[test]
fn moving_circle_tracks_its_path_over_random_starts() {
    let t = text("moving-circle");
    for seed in 1..=10 {
        let (s, m) = run(&t, seed, 0.0);
        let g = &s.ground_truth;
        assert!(g.converged, "seed {seed}: {g:?}");
        assert_eq!((g.collisions, g.wall_hits), (0, 0), "seed {seed}");
        assert!(
            m.moving_formation_error_rms_percent < 0.45,
            "seed {seed}: {m:?}"
        );
        assert!(m.tracking_error_rms_m < 0.001, "seed {seed}: {m:?}");
        assert!(m.tracking_error_max_m < 0.007, "seed {seed}: {m:?}");
        // The motion: 100 s to form, then 2 pi 0.25 m at 0.02 m/s.
        assert_eq!(m.motion_s[0], 100.0);
        assert!((m.motion_s[1] - 100.0 - 78.539_816).abs() < 1e-5, "{m:?}");
        // Converged at the path's end, not before it.
        assert!(g.convergence_time_s.expect("converged") >= m.motion_s[1]);
    }
    for seed in 1..=10 {
        let (s, m) = run(&t, seed, 3.0);
        assert_eq!(s.ground_truth.collisions, 0, "seed {seed}");
        assert!(
            m.moving_formation_error_rms_percent < 2.6,
            "seed {seed}: {m:?}"
        );
        assert!(m.tracking_error_rms_m < 0.006, "seed {seed}: {m:?}");
    }
}

/// Six robots on a figure eight, turning with it, under the hand-held
/// camera: back under 0.5 % within 30 s of the motion's end (measured:
/// at once, the formation arrives formed), with the headings aligned.
#[test]
fn moving_lemniscate_reforms_at_its_end() {
    let t = text("moving-lemniscate");
    for seed in [21, 1, 2, 3, 4] {
        let (s, m) = run(&t, seed, 0.0);
        let g = &s.ground_truth;
        assert!(g.converged, "seed {seed}: {g:?}");
        assert!(g.final_heading_error_deg < 1.0, "seed {seed}: {g:?}");
        assert_eq!(g.collisions, 0, "seed {seed}");
        assert!(m.re_form_s.expect("re-formed") < 30.0, "seed {seed}: {m:?}");
        assert!(
            m.moving_formation_error_rms_percent < 0.35,
            "seed {seed}: {m:?}"
        );
        assert!(m.tracking_error_rms_m < 0.0003, "seed {seed}: {m:?}");
    }
}

/// The paper's free places carried along by the path's velocity
/// (`tracking = "free-rotation"`) hold the shape but not the journey:
/// the formation forms where the robots are (a median 8.6 cm off the path
/// over seeds 1-10 of the figure eight), and where its fitted rotation
/// lags the path's turn its displacement drifts off the path's (worst
/// 3.15 cm against 0.11 cm, and 3.99 % RMS formation error against
/// 0.16 %). Hence the virtual structure is the default.
#[test]
fn the_virtual_structure_keeps_the_path_and_free_rotation_does_not() {
    let lem = text("moving-lemniscate");
    let free = lem.replace(
        "[target.motion]\n",
        "[target.motion]\ntracking = \"free-rotation\"\n",
    );
    let (mut vs, mut fr): (Vec<TravelTruth>, Vec<TravelTruth>) = (Vec::new(), Vec::new());
    for seed in 1..=10 {
        vs.push(run(&lem, seed, 0.0).1);
        fr.push(run(&free, seed, 0.0).1);
    }
    let worst = |v: &[TravelTruth], f: fn(&TravelTruth) -> f64| v.iter().map(f).fold(0.0, f64::max);
    let mut off: Vec<f64> = fr.iter().map(|m| m.tracking_error_rms_m).collect();
    off.sort_by(f64::total_cmp);
    assert!(worst(&vs, |m| m.tracking_error_rms_m) < 0.001, "{vs:?}");
    assert!(off[5] > 0.03, "{off:?}");
    let drift = |v: &[TravelTruth]| worst(v, |m| m.displacement_error_rms_m);
    assert!(
        drift(&fr) > 5.0 * drift(&vs),
        "{} {}",
        drift(&fr),
        drift(&vs)
    );
    let shape = |v: &[TravelTruth]| worst(v, |m| m.moving_formation_error_rms_percent);
    assert!(
        shape(&fr) > 5.0 * shape(&vs),
        "{} {}",
        shape(&fr),
        shape(&vs)
    );
}

/// A virtual leader's profile: straight, a left quarter turn of 0.2 m
/// radius, straight; the formation turns with it and ends where the
/// leader's arcs end (the world's own arithmetic).
#[test]
fn a_virtual_leader_is_followed() {
    let t = text("moving-circle").replace(
        "kind = \"circle\"\ncentre = [0.5, 0.5]\nradius_m = 0.25\nspeed_mps = 0.02\nheading = \"fixed\"\n",
        "kind = \"leader\"\nstart = [0.3, 0.3, -1.5707963267948966]\n\
         profile = [[30.0, 0.01, 0.0], [31.41592653589793, 0.01, 0.05], [20.0, 0.01, 0.0]]\n\
         heading = \"tangent\"\n",
    );
    assert!(t.contains("\"leader\""));
    let (s, m) = run(&t, 3, 0.0);
    let g = &s.ground_truth;
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0);
    assert!(m.tracking_error_rms_m < 0.002, "{m:?}");
    // It ends at (0.8, 0.7): the robots' centroid there.
    let (x, y) = centroid(&g.final_poses);
    assert!(
        (x - 0.8).abs() < 0.005 && (y - 0.7).abs() < 0.005,
        "({x}, {y})"
    );
}

/// A path the robots cannot follow is refused before anything runs, with
/// where, what it asks and the cap: turning with its tangent the square's
/// far corner (0.212 m out) would go 0.02 + 0.08 x 0.212 = 0.037 m/s.
#[test]
fn a_path_too_fast_for_the_robots_is_refused_with_the_numbers() {
    let t = text("moving-circle").replace("heading = \"fixed\"", "heading = \"tangent\"");
    let scn = Scenario::parse(&t).expect("parses");
    let e = run_local(&scn).expect_err("refused").to_string();
    assert!(e.starts_with("target.motion:"), "{e}");
    assert!(e.contains("asks 0.0370 m/s, above 0.0270 m/s"), "{e}");
    assert!(e.contains("max_linear_mps 0.0300"), "{e}");
    assert!(e.contains("0.212 m from the formation's centre"), "{e}");
    // A bad field is named.
    let e = Scenario::parse(&text("moving-circle").replace("radius_m = 0.25", "radius_m = -1.0"))
        .map(|s| run_local(&s).map(|_| ()))
        .map_or_else(|e| e.to_string(), |r| r.expect_err("refused").to_string());
    assert!(e.contains("motion.radius_m"), "{e}");
}

/// Waypoints (`kind = "path"`, `scenarios/moving-square.toml`): four legs
/// of 0.4 m, and at each corner the centre stands while the formation
/// turns a quarter (heading "tangent"; with "fixed" only the robots turn),
/// every leg and turn ramped up and down over 5 s, with 4 s standing at
/// each waypoint for the robots to turn in place to where their places go
/// next. Seeds 1-10 noise-free, both headings (worst measured: RMS
/// formation error while moving 0.18 %, largest 1.39 % as the motion
/// starts; centre's tracking error RMS 0.03 cm, largest 0.20 cm); with 3
/// px of noise the RMS stays under 3.7 %.
#[test]
fn a_path_through_waypoints_stops_and_turns_at_its_corners() {
    let tangent = text("moving-square");
    let fixed = tangent.replace("heading = \"tangent\"", "heading = \"fixed\"");
    assert_ne!(tangent, fixed);
    for t in [&tangent, &fixed] {
        for seed in 1..=10 {
            let (s, m) = run(t, seed, 0.0);
            let g = &s.ground_truth;
            assert!(g.converged, "seed {seed}: {g:?}");
            assert_eq!((g.collisions, g.wall_hits), (0, 0), "seed {seed}");
            assert!(
                m.moving_formation_error_rms_percent < 0.4,
                "seed {seed}: {m:?}"
            );
            assert!(
                m.moving_formation_error_max_percent < 2.8,
                "seed {seed}: {m:?}"
            );
            assert!(m.tracking_error_rms_m < 0.0006, "seed {seed}: {m:?}");
            assert!(m.tracking_error_max_m < 0.004, "seed {seed}: {m:?}");
            // 100 s to form; four legs of 20 s + 5 s of ramps; three
            // corners of 4 + (15.71 + 5) + 4 s.
            let want = 100.0 + 4.0 * 25.0 + 3.0 * (8.0 + 5.0 + std::f64::consts::FRAC_PI_2 / 0.1);
            assert!((m.motion_s[1] - want).abs() < 1e-6, "{m:?}");
            // The formation ends where the path does, the square's
            // centre back at (0.3, 0.3).
            let (x, y) = centroid(&g.final_poses);
            assert!(
                (x - 0.3).abs() < 0.003 && (y - 0.3).abs() < 0.003,
                "seed {seed}: ({x}, {y})"
            );
        }
    }
    for seed in 1..=10 {
        let (s, m) = run(&tangent, seed, 3.0);
        assert_eq!(s.ground_truth.collisions, 0, "seed {seed}");
        assert!(
            m.moving_formation_error_rms_percent < 7.5,
            "seed {seed}: {m:?}"
        );
        assert!(m.tracking_error_rms_m < 0.007, "seed {seed}: {m:?}");
    }
}

/// The robots' centres and headings against `scn`'s start poses on the
/// floor (`robots.start` plus the landmarks' origin), by hand: the
/// largest distance (m) and heading error (degrees).
fn off_start(scn: &Scenario, poses: &[protocol::RobotPose]) -> (f64, f64) {
    let start = scn.robots.start.as_ref().expect("start poses");
    let [x0, y0] = scn.landmarks.origin;
    let (mut d, mut h) = (0.0f64, 0.0f64);
    for (id, q) in scn.robots.ids.iter().zip(start) {
        let p = poses.iter().find(|p| p.id == *id).expect("every robot");
        d = d.max((p.x_m - x0 - q[0]).hypot(p.y_m - y0 - q[1]));
        let e = (p.heading_rad - q[2])
            .sin()
            .atan2((p.heading_rad - q[2]).cos());
        h = h.max(e.abs().to_degrees());
    }
    (d, h)
}

/// Start poses (`[robots] start`, `rendezvous start`): from random
/// placements to four poses in a line 0.2 m apart, and six to a 3 x 2
/// grid 0.2 m apart (Khepera III, 0.13 m across), through the safety
/// filter, its deadlock breaker and the positioning's detours; the run
/// ends once the world has every robot within 2 cm and 5 degrees and at
/// rest (the controller done), held for 2 s. Measured over 30 starts
/// each: all there, within 0.25 cm and 1.8 degrees (four) and 0.99 cm
/// and 1.8 degrees (six), zero contacts, the slowest 168 s and 143 s.
#[test]
fn start_poses_are_reached_from_random_placements() {
    let line = text("start-poses");
    let grid = line
        .replace("ids = [1, 2, 3, 4]", "ids = [1, 2, 3, 4, 5, 6]")
        .replace(
            "start = [[0.2, 0.2, -1.5707963], [0.2, 0.4, -1.5707963], [0.2, 0.6, -1.5707963], [0.2, 0.8, -1.5707963]]",
            "start = [[0.3, 0.3, 0.0], [0.5, 0.3, 0.0], [0.7, 0.3, 0.0], [0.3, 0.5, 3.14159], [0.5, 0.5, 3.14159], [0.7, 0.5, 3.14159]]",
        )
        .replace("shape = \"square\"", "shape = \"circle\"")
        .replace("min_spacing_m = 0.25", "min_spacing_m = 0.22")
        .replace("duration_s = 300.0\n", "duration_s = 400.0\n");
    assert!(grid.contains("[0.7, 0.5, 3.14159]") && grid.contains("duration_s = 400.0"));
    for (t, seeds) in [(&line, 1..=20), (&grid, 1..=10)] {
        for seed in seeds {
            let mut scn = Scenario::parse(t)
                .expect("valid")
                .for_positioning()
                .expect("positions");
            scn.seed = seed;
            let before = scn.initial_poses().expect("placed");
            let (d0, _) = off_start(&scn, &before);
            assert!(d0 > 0.1, "seed {seed}: starts {d0} m from its poses");
            let s = run_local(&scn).expect("runs").summary;
            let g = &s.ground_truth;
            assert!(g.converged, "seed {seed}: {g:?}");
            assert_eq!((g.collisions, g.wall_hits), (0, 0), "seed {seed}");
            let (d, h) = off_start(&scn, &g.final_poses);
            assert!(d < 0.02 && h < 3.6, "seed {seed}: {d} m, {h} deg");
            let p = g.positioning.expect("the positioning's measures");
            assert!((p.worst_distance_m - d).abs() < 1e-9, "{p:?} against {d}");
        }
    }
}

/// A trial with `[robots] start` begins at its start poses (the simulated
/// world places the robots there) and forms as any other; start poses
/// two robots cannot both stand on, or as many as the robots not, are
/// refused by name.
#[test]
fn a_trial_begins_at_its_start_poses_and_bad_ones_are_refused() {
    let t = text("start-poses");
    let scn = Scenario::parse(&t).expect("valid");
    let r = run_local(&scn).expect("runs");
    let (d, h) = off_start(&scn, &r.trajectory[0].poses);
    assert!(d < 1e-12 && h < 1e-9, "{d} {h}");
    assert!(
        r.summary.ground_truth.converged,
        "{:?}",
        r.summary.ground_truth
    );
    assert!(r.summary.ground_truth.positioning.is_none());
    // 0.1 m apart: the two robots (0.13 m across) would overlap.
    let overlap = t.replace("[0.2, 0.4, -1.5707963]", "[0.2, 0.3, -1.5707963]");
    let e = Scenario::parse(&overlap).expect_err("refused").to_string();
    assert!(
        e.contains("robots.start") && e.contains("robots 1 and 2 would stand 0.100 m apart"),
        "{e}"
    );
    // 0.135 m apart: they fit, but not with the safety filter's clearance
    // (2 x 0.065 + 0.01 m): the controller refuses to drive them there.
    let close = t.replace("[0.2, 0.4, -1.5707963]", "[0.2, 0.335, -1.5707963]");
    let scn = Scenario::parse(&close)
        .expect("parses")
        .for_positioning()
        .expect("valid");
    let e = run_local(&scn)
        .map(|_| ())
        .expect_err("refused")
        .to_string();
    assert!(
        e.contains("start.poses")
            && e.contains("robots 1 and 2 are 0.135 m apart, closer than 0.140 m"),
        "{e}"
    );
    let three = t.replace(", [0.2, 0.8, -1.5707963]]", "]");
    let e = Scenario::parse(&three).expect_err("refused").to_string();
    assert!(
        e.contains("robots.start") && e.contains("3 poses for 4 ids"),
        "{e}"
    );
    let none = text("fig5");
    let e = Scenario::parse(&none)
        .expect("valid")
        .for_positioning()
        .expect_err("refused");
    assert!(e.to_string().contains("robots.start"), "{e}");
}

/// Followers placed at random (seeded), clear of the leader and of each
/// other by 0.2 m, facing anywhere.
fn followers_at_random(scn: &mut Scenario, rng: &mut rand_chacha::ChaCha8Rng) {
    use rand::Rng;
    let mut poses = scn.robots.poses.clone().expect("the leader's pose");
    poses.truncate(1);
    while poses.len() < scn.robots.ids.len() {
        let p = [
            rng.random_range(0.1..0.9),
            rng.random_range(0.1..0.9),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        ];
        if poses
            .iter()
            .all(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= 0.2)
        {
            poses.push(p);
        }
    }
    scn.robots.poses = Some(poses);
}

/// The leader mode (`[target] leader`): robot 1 is driven by scripted
/// teleop keys only (straight 0.2 m, a left arc of 0.4 m radius through
/// 1 rad, 0.1 m straight: its end by hand), the followers start anywhere,
/// form around it and keep their places while it drives. Over 20 random
/// follower placements, noise-free and with 3 px of noise: the
/// followers' RMS spacing error (the world's, about the leader) at most
/// the 3 cm, zero contacts, and noise-free the formation ends
/// formed and aligned.
#[test]
fn followers_keep_their_places_around_a_leader_driven_by_keys() {
    use rand::SeedableRng;
    let base = Scenario::parse(&text("leader")).expect("valid scenario");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(27);
    // The leader's end by hand: from (0.3, 0.35) facing +x.
    let (s1, c1) = 1f64.sin_cos();
    let end = [0.5 + 0.4 * s1 + 0.1 * c1, 0.75 - 0.4 * c1 + 0.1 * s1];
    let (mut worst_rms, mut worst_max) = ([0.0f64; 2], [0.0f64; 2]);
    for trial in 0..20 {
        let mut scn = base.clone();
        followers_at_random(&mut scn, &mut rng);
        for (k, noise_px) in [0.0, 3.0].into_iter().enumerate() {
            let mut scn = scn.clone();
            scn.camera.noise_px = noise_px;
            scn.seed = trial;
            let g = run_local(&scn).expect("runs").summary.ground_truth;
            let l = g.leader.clone().expect("leader measures");
            let at = (trial, noise_px, &l);
            assert_eq!((g.collisions, g.wall_hits), (0, 0), "{at:?}");
            assert!((l.leader_travel_m - 0.7).abs() < 1e-3, "{at:?}");
            let p = &g.final_poses[0];
            assert!(
                (p.x_m - end[0]).hypot(p.y_m - end[1]) < 1e-3,
                "{at:?}: the leader at {p:?}, by hand {end:?}"
            );
            assert!(l.led_s[0] > 80.0 && l.led_s[0] < 80.5, "{at:?}");
            // Measured worst: 0.59 cm noise-free, 1.42 cm at 3 px.
            let bound = if noise_px == 0.0 { 0.012 } else { 0.03 };
            assert!(l.spacing_error_rms_m < bound, "{at:?}");
            if noise_px == 0.0 {
                assert!(g.converged, "{at:?}: {g:?}");
            }
            worst_rms[k] = worst_rms[k].max(l.spacing_error_rms_m);
            worst_max[k] = worst_max[k].max(l.spacing_error_max_m);
        }
    }
    eprintln!("worst spacing RMS {worst_rms:?} m, largest {worst_max:?} m");
}

/// A leader is a robot of the team, not with a path; keys need a leader.
#[test]
fn a_leader_with_a_path_or_keys_without_a_leader_are_refused() {
    let t = text("leader");
    let bad = |from: &str, to: &str, field: &str| {
        let e = Scenario::parse(&t.replace(from, to))
            .unwrap_err()
            .to_string();
        assert!(e.contains(field), "{e}");
    };
    bad("leader = 1", "leader = 9", "target.leader");
    bad("leader = 1\n", "", "teleop");
    bad(
        "leader = 1\n",
        "leader = 1\n[target.motion]\nkind = \"circle\"\ncentre = [0.5, 0.5]\nradius_m = 0.2\nspeed_mps = 0.02\n",
        "target.leader",
    );
    bad(
        "[80.0, \"up\"], [80.0",
        "[80.0, \"up\"], [70.0",
        "teleop.keys",
    );
}
