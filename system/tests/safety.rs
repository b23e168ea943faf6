//! The collision-avoidance filter (`controller_node::safety`, on by
//! default) on the shipped scenarios and on seeded random starts, against
//! the paper's law alone (`[controller.safety] enabled = false`) on the
//! same seeds. Ground truth from the simulated world: it counts every new
//! contact of two robots' discs itself.

use controller_node::config::AssignmentMode;
use system::study::{self, Comparison, Family, Form};
use system::Scenario;

/// The margin and look-ahead at 2 cm each, the filter's defaults until
/// the study of docs/SIMULATION.md lowered them (what a user with noisier
/// tracking sets): the tests of rules that free robots the wider
/// inflation jammed run with it.
const WIDE: &str = "margin_m = 0.02\nprojection_m = 0.02";

fn shipped(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::parse(&std::fs::read_to_string(path).expect("scenario")).expect("valid")
}

/// Every shipped virtual-camera scenario converges with the filter, with
/// no collision, within 1.3x the paper's law's time.
#[test]
fn the_shipped_scenarios_converge_without_a_collision() {
    let mut runs: Vec<Comparison> = Vec::new();
    for name in ["fig5", "fig6", "fig7", "fig8", "fixed-camera", "hand-held"] {
        let c = study::compare(&shipped(name)).expect("runs");
        let (on, off) = (&c.with, &c.without);
        assert!(on.converged, "{name} with the filter: {on:?}");
        assert!(off.converged, "{name} without the filter: {off:?}");
        eprintln!(
            "{name}: {:.2} s, {} collisions with the filter; {:.2} s, {} without",
            on.convergence_time_s.expect("converged"),
            on.collisions,
            off.convergence_time_s.expect("converged"),
            off.collisions
        );
        assert_eq!(on.collisions, 0, "{name}");
        // Where no two robots come near each other (fixed-camera), the
        // filter changes nothing: the same final formation error.
        if name == "fixed-camera" {
            let (a, b) = (
                on.final_formation_error_percent,
                off.final_formation_error_percent,
            );
            assert!((a - b).abs() < 0.05, "{a} vs {b}");
        }
        runs.push(c);
    }
    let r = study::ratios(&runs, 1.3).expect("converged runs");
    let before: u64 = runs.iter().map(|c| c.without.collisions).sum();
    eprintln!(
        "{} runs: collisions {before} without the filter, 0 with it; \
         convergence time ratio median {:.3}, worst {:.3}",
        runs.len(),
        r.median,
        r.worst
    );
    assert!(r.worst <= 1.3, "convergence {:.3}x slower", r.worst);
    // The paper's law alone does collide in these scenarios (what the
    // filter is for): the comparison is not vacuous.
    assert!(before > 0);
}

/// The dense starts of the test: the lines (7 robots about 18 cm
/// apart) and circles (12 robots about 21 cm apart) and the densest the
/// study has (1.2 diameters, rims 2.6 cm apart), a grid and a random
/// shape; 4 seeds each.
fn dense_starts() -> Vec<(Family, u64)> {
    let fam = |robots, form, spacing| Family {
        robots,
        form,
        spacing,
        fill: 0.6,
    };
    let families = [
        fam(7, Form::Line, 1.38),
        fam(12, Form::Circle, 1.6),
        fam(7, Form::Line, 1.2),
        fam(12, Form::Circle, 1.2),
        fam(9, Form::Grid, 1.2),
        fam(8, Form::Random, 1.2),
    ];
    families
        .iter()
        .flat_map(|&f| (0..4).map(move |k| (f, 2000 + k)))
        .collect()
}

/// Dense formations arrive: 24 starts whose neighbours stand closer than
/// the filter's full margin plus look-ahead of its first defaults (17
/// cm), without a contact. Measured: 24 of 24 converge (one line of 7 at
/// 1.2 diameters stalled at 3.3 % until the places were kept within the
/// arena's reach, docs/SIMULATION.md); convergence time against the
/// paper's law alone on the same seed median 1.078x, 90th percentile
/// 1.174x, worst 1.237x (with the margin and look-ahead at 2 cm each, the
/// defaults until the study lowered them: 1.119x, 1.354x and 1.937x;
/// before the centres' barrier's linear term, the held count's release,
/// the deadlock bias's flip and the stop of a held robot near another on
/// an unusable frame: 1.230x, 1.611x and 1.859x). With the margin kept in full (`settle_m = 0`,
/// the filter before the pair distances) every one sampled stalled
/// (`a_stalled_formation_is_reported`).
#[test]
fn dense_formations_converge_without_a_collision() {
    let starts = dense_starts();
    let runs: Vec<Comparison> = starts
        .iter()
        .map(|&(f, seed)| {
            let scn = study::random_start(f, seed, "").expect("random start");
            study::compare(&scn).expect("runs")
        })
        .collect();
    let on_collisions: u64 = runs.iter().map(|c| c.with.collisions).sum();
    let off_collisions: u64 = runs.iter().map(|c| c.without.collisions).sum();
    let not_converged: Vec<(&str, f64)> = runs
        .iter()
        .filter(|c| !c.with.converged)
        .map(|c| (c.name.as_str(), c.with.final_formation_error_percent))
        .collect();
    let r = study::ratios(&runs, 1.5).expect("converged runs");
    eprintln!(
        "{} dense starts: collisions {off_collisions} without the filter, {on_collisions} with it; \
         not converged with it: {not_converged:?}; time ratio median {:.3}, p90 {:.3}, worst {:.3}, \
         {} over 1.5",
        runs.len(),
        r.median,
        r.p90,
        r.worst,
        r.above
    );
    assert!(
        off_collisions >= 24,
        "{off_collisions}: the comparison must mean something"
    );
    assert_eq!(on_collisions, 0);
    assert_eq!(not_converged, Vec::<(&str, f64)>::new());
    // About twice the measured excess over 1 (the worst: the issue's
    // bound).
    assert!(r.median <= 1.16, "median {:.3}", r.median);
    assert!(r.worst <= 1.5, "worst {:.3}", r.worst);
}

/// Three of the dense starts (lines of 7 at 1.38 and 1.2 diameters, a
/// grid of 9 at 1.2) with the margin kept in full
/// (`settle_m = 0`, the filter before this fix): the robots stop short,
/// and the controller says so (the summary's `stalled`, counted
/// `stalls`). Measured: every one of the six sampled then stalled.
#[test]
fn a_stalled_formation_is_reported() {
    let mut stalled = 0;
    let mut runs = 0;
    for &(f, seed) in dense_starts().iter().step_by(8) {
        let scn = study::random_start(f, seed, "settle_m = 0.0").expect("random start");
        let s = system::run_local(&scn).expect("runs").summary;
        runs += 1;
        eprintln!(
            "{}: converged {}, {:.2} %, stalled {} ({} stalls)",
            scn.name,
            s.ground_truth.converged,
            s.ground_truth.final_formation_error_percent,
            s.stalled,
            s.stalls
        );
        if !s.ground_truth.converged {
            assert!(
                s.stalled && s.stalls >= 1,
                "{}: not converged, not reported",
                scn.name
            );
            stalled += 1;
        }
        // A converged run ends in step 2, never stalled.
        if s.ground_truth.converged {
            assert!(!s.stalled, "{}", scn.name);
        }
    }
    assert!(
        stalled >= 1,
        "{stalled} of {runs}: the old margin should stall"
    );
}

/// A formation the robots do not fit in is refused before the run, with
/// the numbers: 1.0 diameter apart (13 cm) against 2 r + clearance = 14 cm.
#[test]
fn an_infeasible_formation_is_refused_before_the_run() {
    let f = Family {
        robots: 7,
        form: Form::Line,
        spacing: 1.0,
        fill: 0.6,
    };
    let scn = study::random_start(f, 3000, "").expect("random start");
    let e = system::run_local(&scn).expect_err("refused").to_string();
    eprintln!("{e}");
    assert!(e.starts_with("target: robots "), "{e}");
    assert!(
        e.contains("0.130 m apart") && e.contains("need 0.140 m"),
        "{e}"
    );
    assert!(e.contains("1.08x larger"), "{e}");
    // Feasible at 1.1 diameters (14.3 cm): accepted.
    let ok = study::random_start(Family { spacing: 1.1, ..f }, 3000, "").expect("random start");
    assert!(system::nodes::NodeSettings::from_scenario(&ok).is_ok());
    // With the filter off the user takes the risk: not refused.
    let off = study::random_start(f, 3000, "enabled = false").expect("random start");
    assert!(system::nodes::NodeSettings::from_scenario(&off).is_ok());
}

/// 21 random starts of the study (`system::study::family`: the seven forms
/// in turn, 4 to 24 robots, 1.2 to 3 diameters apart, arenas filled 30 %
/// to 70 %), with and without the filter: no contact with it (198
/// without), every one converged.
#[test]
fn random_starts_converge_without_a_collision() {
    let runs: Vec<Comparison> = (0..21u64)
        .map(|k| {
            let scn = study::random_start(study::family(k), 1000 + k, "").expect("random start");
            study::compare(&scn).expect("runs")
        })
        .collect();
    let on_collisions: u64 = runs.iter().map(|c| c.with.collisions).sum();
    let off_collisions: u64 = runs.iter().map(|c| c.without.collisions).sum();
    let not_converged: Vec<&str> = runs
        .iter()
        .filter(|c| !c.with.converged)
        .map(|c| c.name.as_str())
        .collect();
    let r = study::ratios(&runs, 1.5).expect("converged runs");
    eprintln!(
        "21 random starts: collisions {off_collisions} without the filter, {on_collisions} with it; \
         not converged with it: {not_converged:?}; time ratio median {:.3}, p90 {:.3}, worst {:.3}, \
         {} over 1.5",
        r.median, r.p90, r.worst, r.above
    );
    assert!(off_collisions >= 100, "{off_collisions}");
    assert_eq!(on_collisions, 0);
    assert_eq!(not_converged, Vec::<&str>::new());
    // Measured: median 1.065x, 90th percentile 1.166x, worst 1.397x
    // (with the margin and look-ahead at 2 cm each, the old defaults:
    // 1.081x, 1.222x and 1.635x; 1.082x, 1.228x and 1.328x before the
    // centres' barrier's linear term and the rules that came with it:
    // over the whole study they cut the starts above 1.5x, but the runs
    // are chaotic one by one). About twice the measured excess over 1.
    assert!(r.median <= 1.13, "median {:.3}", r.median);
    assert!(r.worst <= 1.8, "worst {:.3}", r.worst);
}

/// Places by a wall are brought within reach: the fitted formation's
/// position is free, and where a place lay within a robot's radius (plus
/// the filter's point ahead and clearance) of the arena's side its robot
/// was held at the wall while the others waited for the fit to slide
/// inward, one robot in N at a time. Seven unseen starts of the study
/// that did not converge in 600 s that way (18 to 22 robots, loose) now
/// do, without a contact; each within twice its measured time (119.9,
/// 102.2, 132.3, 162.7, 122.2, 95.0 and 94.1 s; with the old 2 cm margin
/// and look-ahead 101.4, 102.9, 136.9, 163.1, 122.8, 94.3 and 94.8 s; the
/// paper's law alone, which knows no arena, takes 287 to 592 s where it
/// converges).
#[test]
fn places_by_a_wall_are_brought_within_reach() {
    for (k, measured) in [
        (430, 119.90),
        (444, 102.15),
        (461, 132.29),
        (568, 162.70),
        (589, 122.16),
        (290, 95.00),
        (411, 94.13),
    ] {
        let scn = study::random_start(study::family(k), 1000 + k, "").expect("random start");
        let g = system::run_local(&scn).expect("runs").summary.ground_truth;
        assert!(g.converged, "{}: {g:?}", scn.name);
        assert_eq!(g.collisions, 0, "{}", scn.name);
        let t = g.convergence_time_s.expect("converged");
        assert!(t < 2.0 * measured, "{}: {t:.2} s", scn.name);
    }
}

/// Dense grids that jammed: a robot whose place is inside the grid held
/// back by settled neighbours (random-24-grid-1760 and random-21-grid-1977,
/// 1.23 and 1.26 diameters apart, rims 3.0 and 3.4 cm apart). Before
/// settled robots made way (`make_way_frames = 0`) they ended at 21.0 %
/// and 9.2 % after 600 s, reported stalled; making way alone (the places
/// not spread, `spread = false`) they converge at 329.3 and 217.2 s (321.5
/// and 292.6 s with the centres' barrier the cube alone; the paper's law
/// alone 90.3 and 87.2 s, with 57 and 33 contacts), without a contact;
/// all that with the old 2 cm margin and look-ahead; with today's
/// defaults 180.5 and 145.7 s. Bound about twice the measured time,
/// within the run's 600 s.
#[test]
fn settled_robots_make_way_into_a_dense_grid() {
    for (k, measured) in [(760, 180.48f64), (977, 145.66)] {
        let scn = study::random_start(study::family(k), 1000 + k, "spread = false")
            .expect("random start");
        let g = system::run_local(&scn).expect("runs").summary.ground_truth;
        assert!(g.converged, "{}: {g:?}", scn.name);
        assert_eq!(g.collisions, 0, "{}", scn.name);
        let t = g.convergence_time_s.expect("converged");
        assert!(t < (2.0 * measured).min(590.0), "{}: {t:.2} s", scn.name);
    }
}

/// Study start `k` with `safety` (a `[controller.safety]` body; empty: the
/// defaults), run alone: it converges without a contact; its name and
/// convergence time.
fn converges_alone(k: u64, safety: &str) -> (String, f64) {
    let scn = study::random_start(study::family(k), 1000 + k, safety).expect("random start");
    let g = system::run_local(&scn).expect("runs").summary.ground_truth;
    assert!(g.converged, "{}: {g:?}", scn.name);
    assert_eq!(g.collisions, 0, "{}", scn.name);
    (scn.name, g.convergence_time_s.expect("converged"))
}

/// Dense grids reached spread out, then closed in (the controller's
/// `spread`, on by default): the two grids above and the two slowest
/// dense grids of the study without the spread (random-19-grid-1284 and
/// random-20-grid-2908, 1.21 and 1.25 diameters). Measured with the
/// spread 127.3, 109.1, 107.9 and 105.8 s; without it (making way only)
/// 180.5, 145.7, 128.7 and 137.3 s (with the old 2 cm margin and
/// look-ahead 154.7, 150.6, 122.7 and 138.7 s against 329.3, 217.2,
/// 203.6 and 200.8 s); the paper's law alone 90.3, 87.2, 87.4 and 86.6
/// s. Each converges without a contact, within twice its measured time,
/// and sooner than without the spread.
#[test]
fn dense_grids_are_reached_spread_then_closed_in() {
    for (k, measured, unspread) in [
        (760, 127.32f64, 180.48f64),
        (977, 109.11, 145.66),
        (284, 107.86, 128.68),
        (1908, 105.78, 137.33),
    ] {
        let (name, t) = converges_alone(k, "");
        eprintln!("{name}: {t:.2} s with the spread");
        assert!(t < 2.0 * measured && t < unspread, "{name}: {t:.2} s");
    }
}

/// A star's centre is reached first (the controller's `order`): the
/// three slowest dense stars of the study, whose first ring walls the
/// centre in (rims 3 to 4 cm apart) in arenas too full to spread them
/// (random-24-star-1075, random-18-star-1649, random-24-star-3287), with
/// the margin and look-ahead at 2 cm each (the defaults until the study
/// lowered them, what a user with noisier tracking sets). Measured with
/// the order 117.0, 110.7 and 121.6 s; without it (`order = false`)
/// 161.2, 140.0 and 194.7 s, the centre's robot held outside the ring;
/// the paper's law alone 93.6, 78.0 and 86.8 s. Each converges without a
/// contact, sooner than without the order and within a quarter over its
/// measured time. With today's defaults the ring no longer shuts the
/// centre's robot out for long (without the order 105.4, 96.3 and 135.7
/// s): with the order 102.5, 98.3 and 131.5 s, each bound a quarter over.
#[test]
fn a_stars_centre_is_reached_first() {
    for (k, measured, unordered, default) in [
        (75, 117.0f64, 161.2f64, 102.53f64),
        (649, 110.7, 140.0, 98.26),
        (2287, 121.6, 194.7, 131.54),
    ] {
        let (name, t) = converges_alone(k, WIDE);
        eprintln!("{name}: {t:.2} s with the order, 2 cm margin");
        assert!(t < (1.25 * measured).min(unordered), "{name}: {t:.2} s");
        let (_, t) = converges_alone(k, "");
        eprintln!("{name}: {t:.2} s with the order, the defaults");
        assert!(t < 1.25 * default, "{name}: {t:.2} s");
    }
}

/// A stalled formation lets the margin fade farther from the places
/// (`stalled_settle_m`, 0.2 m, against `settle_m`, 0.1 m, while the
/// error has not fallen for `stall_s`): random-4-grid-4217, four robots
/// to a square of 1.22 diameters in an arena of 0.83 m, with the margin
/// and look-ahead a user raises for noisier tracking (2 cm each, the
/// defaults until the study of docs/SIMULATION.md lowered them), stood in
/// a chain across the square, each 0.16 m from its place and held there
/// by the next one's margin, for the whole 600 s (144 % formation error
/// at the end). Measured: converged at 157.75 s (the law alone 70.95 s);
/// with `stalled_settle_m = 0` never. With the defaults it does not jam:
/// 82.79 s. No contact in any.
#[test]
fn a_stalled_formation_lets_its_margin_fade() {
    let k = 3217;
    let run = |safety: &str| {
        let scn = study::random_start(study::family(k), 1000 + k, safety).expect("random start");
        system::run_local(&scn).expect("runs").summary.ground_truth
    };
    let g = run(WIDE);
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0);
    let t = g.convergence_time_s.expect("converged");
    assert!(t < 2.0 * 157.75, "{t:.2} s");
    let stuck = run(&format!("{WIDE}\nstalled_settle_m = 0"));
    assert!(!stuck.converged, "{stuck:?}");
    assert_eq!(stuck.collisions, 0);
    assert!(
        stuck.final_formation_error_percent > 50.0,
        "{:.2} %",
        stuck.final_formation_error_percent
    );
    let d = run("");
    assert!(d.converged, "{d:?}");
    assert_eq!(d.collisions, 0);
    let t = d.convergence_time_s.expect("converged");
    assert!(t < 2.0 * 82.79, "{t:.2} s");
}

/// A robot that starts in a corner of the arena facing into it turns out
/// of it (the filter's rows on its point ahead forbid both turns; held
/// there for `deadlock_frames`, it turns in place): random-19-circle-1759
/// took 494 s while its place came round to it, now 119.9 s (the paper's
/// law alone 92.1 s); bound twice that, no contact.
#[test]
fn a_robot_facing_into_a_corner_gets_out() {
    let scn = study::random_start(study::family(759), 1759, "").expect("random start");
    let g = system::run_local(&scn).expect("runs").summary.ground_truth;
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0);
    assert!(g.convergence_time_s.expect("converged") < 215.0, "{g:?}");
}

/// Free assignment (`[controller] assignment = "free"`, identical robots):
/// on the same 21 study starts as the fixed runs above, every run
/// converges without a contact, and faster: the median time against the
/// fixed assignment's on the same seed is under the 0.8x. The
/// world's measures pair robots and places the same way (unlabelled).
#[test]
fn free_assignment_converges_sooner_without_a_collision() {
    let mut ratios = Vec::new();
    let mut contacts = 0;
    let mut never = Vec::new();
    for k in 0..21u64 {
        let fixed = study::random_start(study::family(k), 1000 + k, "").expect("random start");
        let mut free = fixed.clone();
        free.controller.assignment = AssignmentMode::Free;
        assert!(free.world_setup().expect("world").convergence.unlabelled);
        let a = system::run_local(&free).expect("runs").summary.ground_truth;
        let b = system::run_local(&fixed)
            .expect("runs")
            .summary
            .ground_truth;
        contacts += a.collisions;
        match (a.convergence_time_s, b.convergence_time_s) {
            (Some(x), Some(y)) => ratios.push(x / y),
            (None, _) => never.push(free.name.clone()),
            _ => {}
        }
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    eprintln!(
        "free against fixed, {} runs: median {median:.3}, best {:.3}, worst {:.3}; contacts {contacts}; not converged {never:?}",
        ratios.len(),
        ratios[0],
        ratios[ratios.len() - 1]
    );
    assert_eq!(contacts, 0);
    assert_eq!(never, Vec::<String>::new());
    assert!(median <= 0.8, "median {median:.3}");
}

/// fig6 with each robot missing from a frame with probability 0.3
/// (`camera.dropout`): it used to enter step 2 on a frame that saw part of
/// the team, whose fit put those robots within the bound while the others
/// were not, and ended at 0.605 %, never converged. Step 2 now waits for a
/// frame that sees every robot not given up. Measured (seeds 6, 11, 12):
/// converged at 88.4, 82.3, 78.7 s, 0.238 / 0.206 / 0.253 %, no contact
/// (90.4, 82.1, 80.1 s with the old 2 cm margin and look-ahead).
#[test]
fn fig6_with_lost_detections_converges() {
    for seed in [6, 11, 12] {
        let mut scn = shipped("fig6");
        scn.camera.dropout = 0.3;
        scn.seed = seed;
        let g = system::run_local(&scn).expect("runs").summary.ground_truth;
        eprintln!(
            "fig6, dropout 0.3, seed {seed}: converged {} at {:?} s, {:.3} %, {} contacts",
            g.converged, g.convergence_time_s, g.final_formation_error_percent, g.collisions
        );
        assert!(g.converged, "seed {seed}: {g:?}");
        assert_eq!(g.collisions, 0);
        assert!(g.final_formation_error_percent < 0.45, "{g:?}");
        assert!(g.convergence_time_s.expect("converged") < 150.0, "{g:?}");
    }
}

/// The geofence, against the world's ground truth: fig5 with a fence
/// that only one robot's path crosses (half way between where it goes
/// farthest along an axis and where the others ever go). The robot is
/// stopped by the command that answers the first frame seeing it past the
/// fence, and gets no farther than one frame's travel past it; without the
/// fence it goes on.
#[test]
fn a_robot_crossing_the_geofence_is_stopped() {
    let mut scn = shipped("fig5");
    assert_eq!(
        scn.landmarks.origin,
        [0.0, 0.0],
        "the floor frame is the world's"
    );
    let free = system::runner::run_local(&scn).expect("runs");
    // The robot, axis and direction in which one robot goes farthest
    // past where it starts and where every other robot ever is: the fence
    // half way there is crossed by it alone.
    let ids: Vec<u32> = free.trajectory[0].poses.iter().map(|p| p.id).collect();
    let reach = |id: u32, axis: usize, sign: f64| {
        free.trajectory
            .iter()
            .map(|s| {
                let p = s.poses.iter().find(|p| p.id == id).unwrap();
                sign * [p.x_m, p.y_m][axis]
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let (robot, axis, sign, edge, room) = ids
        .iter()
        .flat_map(|&id| [(id, 0, 1.0), (id, 0, -1.0), (id, 1, 1.0), (id, 1, -1.0)])
        .map(|(id, axis, sign)| {
            let p0 = free.trajectory[0]
                .poses
                .iter()
                .find(|p| p.id == id)
                .unwrap();
            let start = sign * [p0.x_m, p0.y_m][axis];
            let others = ids
                .iter()
                .filter(|&&o| o != id)
                .map(|&o| reach(o, axis, sign))
                .fold(start, f64::max);
            let r = reach(id, axis, sign);
            (id, axis, sign, sign * (others + r) / 2.0, r - others)
        })
        .max_by(|a, b| a.4.total_cmp(&b.4))
        .unwrap();
    assert!(room > 0.04, "no robot goes 4 cm past the others: {room}");
    eprintln!(
        "robot {robot}: axis {axis}, direction {sign}, fence at {edge:.3} m ({room:.3} m of room); {} samples, converged {}",
        free.trajectory.len(),
        free.summary.converged()
    );
    let mut fence = [-10.0, 10.0, -10.0, 10.0];
    fence[2 * axis + usize::from(sign > 0.0)] = edge;
    scn.controller.geofence = controller_node::config::GeofenceSection {
        enabled: true,
        arena_m: Some(fence),
        margin_m: None,
    };
    let fenced = system::runner::run_local(&scn).expect("runs");
    // How far past the fence the robot is in a sample (negative: inside).
    let past = |s: &system::runner::Sample| {
        let p = s.poses.iter().find(|p| p.id == robot).unwrap();
        sign * ([p.x_m, p.y_m][axis] - edge)
    };
    let crossed = fenced
        .trajectory
        .iter()
        .position(|s| past(s) > 0.0)
        .unwrap_or_else(|| {
            let p = fenced
                .trajectory
                .iter()
                .map(past)
                .fold(f64::NEG_INFINITY, f64::max);
            panic!(
                "the robot never reaches the fence: at most {p} m past it, {} samples",
                fenced.trajectory.len()
            )
        });
    let t_cross = fenced.trajectory[crossed].t_s;
    let commanded = |s: &system::runner::Sample| {
        let &(_, v, w) = s.commands.iter().find(|c| c.0 == robot).unwrap();
        v.abs() + w.abs() > 0.0
    };
    let stopped = fenced.trajectory[crossed..]
        .iter()
        .find(|s| !commanded(s))
        .map(|s| s.t_s - t_cross)
        .expect("stopped");
    let worst = fenced.trajectory[crossed..]
        .iter()
        .map(past)
        .fold(f64::NEG_INFINITY, f64::max);
    let free_past = free
        .trajectory
        .iter()
        .map(past)
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!(
        "robot {robot}: crossed at {t_cross:.2} s, stopped {stopped:.2} s later, at most {:.1} mm past the fence (without it {:.0} mm)",
        worst * 1e3,
        free_past * 1e3
    );
    // Measured: stopped by the command answering the first frame that
    // sees it past (0 s), 0.3 mm past. Bounds: one frame (0.1 s), and one
    // frame's travel at the agents' 3 cm/s (3 mm).
    assert!(stopped <= 0.1 + 1e-9, "{stopped} s");
    assert!(worst < 0.003, "{worst} m past the fence");
    assert!(
        free_past > 0.02,
        "without the fence it goes on: {free_past} m"
    );
}
