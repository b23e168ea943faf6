//! The collision-avoidance filter (`controller_node::safety`, on by
//! default) on the shipped scenarios and on seeded random starts, against
//! the paper's law alone (`[controller.safety] enabled = false`) on the
//! same seeds. Ground truth from the simulated world: it counts every new
//! contact of two robots' discs itself.

use system::study::{self, Comparison, FAMILIES};
use system::Scenario;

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
    // The bound: every run within 1.3x. Measured: median 1.013x,
    // 90th percentile 1.074x, worst 1.216x, none above 1.3x. Without the
    // give-way rule (`give_way_m = 0`): 1.017x, 1.122x, 1.601x, 2 above;
    // with equal QP weights as well: 1.026x, 1.141x, 1.504x, 4. The median
    // and 90th percentile bounds are about twice the measured excess.
    assert!(r.median <= 1.03, "median {:.3}", r.median);
    assert!(r.p90 <= 1.15, "90th percentile {:.3}", r.p90);
    assert_eq!(
        r.above, 0,
        "{} runs over 1.3x (worst {:.3})",
        r.above, r.worst
    );
    assert!(r.worst <= 1.3, "worst {:.3}", r.worst);
}
