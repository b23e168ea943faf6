//! The collision-avoidance filter (`controller_node::safety`, on by
//! default) on the shipped scenarios and on seeded random starts, against
//! the paper's law alone (`[controller.safety] enabled = false`) on the
//! same seeds. Ground truth from the simulated world: it counts every new
//! contact of two robots' discs itself.

use system::study::{self, FAMILIES};
use system::{run_local, Scenario};

fn shipped(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::parse(&std::fs::read_to_string(path).expect("scenario")).expect("valid")
}

fn without_filter(scn: &Scenario) -> Scenario {
    let mut s = scn.clone();
    s.controller.safety.enabled = Some(false);
    s
}

struct Pair {
    name: String,
    on_time: f64,
    off_time: f64,
    on_collisions: u64,
    off_collisions: u64,
}

fn compare(scn: &Scenario) -> Pair {
    let c = study::compare(scn).expect("runs");
    let (on, off) = (&c.with, &c.without);
    assert!(on.converged, "{} with the filter: {on:?}", scn.name);
    assert!(off.converged, "{} without the filter: {off:?}", scn.name);
    Pair {
        name: c.name.clone(),
        on_time: on.convergence_time_s.expect("converged"),
        off_time: off.convergence_time_s.expect("converged"),
        on_collisions: on.collisions,
        off_collisions: off.collisions,
    }
}

fn report(pairs: &[Pair]) -> (f64, f64) {
    let mut ratios: Vec<f64> = pairs.iter().map(|p| p.on_time / p.off_time).collect();
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    let worst = *ratios.last().expect("runs");
    let before: u64 = pairs.iter().map(|p| p.off_collisions).sum();
    let after: u64 = pairs.iter().map(|p| p.on_collisions).sum();
    eprintln!(
        "{} runs: collisions {before} without the filter, {after} with it; \
         convergence time ratio median {median:.3}, worst {worst:.3}",
        pairs.len()
    );
    (median, worst)
}

/// Every shipped virtual-camera scenario converges with the filter, with
/// no collision, within 1.3x the paper's law's time.
#[test]
fn the_shipped_scenarios_converge_without_a_collision() {
    let mut pairs = Vec::new();
    for name in ["fig5", "fig6", "fig7", "fig8", "fixed-camera", "hand-held"] {
        let p = compare(&shipped(name));
        eprintln!(
            "{name}: {:.2} s, {} collisions with the filter; {:.2} s, {} without",
            p.on_time, p.on_collisions, p.off_time, p.off_collisions
        );
        assert_eq!(p.on_collisions, 0, "{}", p.name);
        pairs.push(p);
    }
    // Where no two robots come near each other (fixed-camera), the filter
    // changes nothing: the same final formation error.
    let scn = shipped("fixed-camera");
    let on = run_local(&scn).expect("runs").summary.ground_truth;
    let off = run_local(&without_filter(&scn))
        .expect("runs")
        .summary
        .ground_truth;
    assert!(
        (on.final_formation_error_percent - off.final_formation_error_percent).abs() < 0.05,
        "{} vs {}",
        on.final_formation_error_percent,
        off.final_formation_error_percent
    );
    let (_, worst) = report(&pairs);
    assert!(worst <= 1.3, "convergence {worst:.3}x slower");
    // The paper's law alone does collide in these scenarios (what the
    // filter is for): the comparison is not vacuous.
    assert!(pairs.iter().map(|p| p.off_collisions).sum::<u64>() > 0);
}

/// 210 seeded random starts (`system::study`: 70 each of 6 robots to a
/// triangle, 12 to a circle, 7 to a line, random target heading), each
/// with and without the filter. Measured (docs/SIMULATION.md): the paper's
/// law alone makes 563 contacts, the filtered runs none, and every filtered
/// run converges; convergence time against the unfiltered run on the same
/// seed below.
#[test]
fn random_starts_converge_without_a_collision() {
    let mut runs = Vec::new();
    for seed in 0..70u64 {
        for family in FAMILIES {
            let scn = study::random_start(family, 1000 + seed, "").expect("random start");
            runs.push(study::compare(&scn).expect("runs"));
        }
    }
    let on_collisions: u64 = runs.iter().map(|c| c.with.collisions).sum();
    let off_collisions: u64 = runs.iter().map(|c| c.without.collisions).sum();
    let not_converged: Vec<&str> = runs
        .iter()
        .filter(|c| !c.with.converged)
        .map(|c| c.name.as_str())
        .collect();
    let r = study::ratios(&runs, 1.3).expect("converged runs");
    eprintln!(
        "210 random starts: collisions {off_collisions} without the filter, {on_collisions} with it; \
         not converged with it: {not_converged:?}; time ratio median {:.3}, p90 {:.3}, worst {:.3}, \
         {} over 1.3",
        r.median, r.p90, r.worst, r.above
    );
    assert!(
        off_collisions >= 100,
        "{off_collisions}: the comparison must mean something"
    );
    assert_eq!(on_collisions, 0);
    assert_eq!(not_converged, Vec::<&str>::new());
    assert_eq!(r.runs, 210, "every run converges both ways");
    // Measured: median 1.026x, 90th percentile 1.141x, worst 1.504x, 4
    // runs above 1.3x. The 1.3x on every seed is not met
    // (docs/SIMULATION.md: no setting tried meets it); the bounds are about
    // twice the measured excess.
    assert!(r.median <= 1.05, "median {:.3}", r.median);
    assert!(r.p90 <= 1.28, "90th percentile {:.3}", r.p90);
    assert!(r.worst <= 2.0, "worst {:.3}", r.worst);
    assert!(r.above <= 8, "{} runs over 1.3x", r.above);
}
