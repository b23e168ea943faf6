//! The collision-avoidance study: seeded random starts in the scenario
//! format, each run with the safety filter (the default) and with the
//! paper's law alone (`[controller.safety] enabled = false`) on the same
//! seed, and the convergence-time ratios summarised. `system/tests/safety.rs`
//! asserts on it; `system/examples/safety_study.rs` runs it over any seeds
//! and filter settings (docs/SIMULATION.md has the figures).

use sim_world::GroundTruth;

use crate::runner::{run_local, RunError};
use crate::scenario::{Scenario, ScenarioError};

/// One family of random starts: `robots` robots placed at random to a
/// target `shape` of `size_m`, with a random target heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Family {
    /// How many robots.
    pub robots: usize,
    /// The target shape, as in a scenario's `[target] shape`.
    pub shape: &'static str,
    /// The target's size, metres.
    pub size_m: f64,
}

/// The study's three families: 6 robots to a triangle of 1 m, 12 to a
/// circle of 1.4 m, 7 to a line of 1.8 m.
pub const FAMILIES: [Family; 3] = [
    Family {
        robots: 6,
        shape: "triangle",
        size_m: 1.0,
    },
    Family {
        robots: 12,
        shape: "circle",
        size_m: 1.4,
    },
    Family {
        robots: 7,
        shape: "line",
        size_m: 1.8,
    },
];

/// The scenario of one random start: the family's robots placed at random
/// (seed `seed`) in a 2 m landmark square at least 22 cm apart, a target
/// heading drawn from the seed, fig6's flying camera, the agents capped at
/// 3 cm/s. `safety` is the body of a `[controller.safety]` table (empty:
/// the defaults).
pub fn random_start(family: Family, seed: u64, safety: &str) -> Result<Scenario, ScenarioError> {
    let ids: Vec<String> = (1..=family.robots).map(|i| i.to_string()).collect();
    let heading =
        (seed as f64 * 2.399_963).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let text = format!(
        r#"
name = "random-{n}-{shape}-{seed}"
duration_s = 300.0
dt_s = 0.01
seed = {seed}
[robots]
ids = [{ids}]
random = {{ area = [[0.15, 0.15], [1.85, 1.85]], min_spacing_m = 0.22 }}
[target]
shape = "{shape}"
size_m = {size_m}
centre = [1.0, 1.0]
heading_rad = {heading}
[landmarks]
ids = [100, 101, 102, 103]
size_m = [2.0, 2.0]
[camera]
fps = 10.0
motion = {{ kind = "circle", centre = [1.0, 1.0], radius = 1.2, height = 5.0, height_amplitude = 0.4, height_period_s = 45.0, period_s = 70.0 }}
aim = {{ kind = "look-at", point = [1.0, 1.0, 0.0] }}
intrinsics = {{ focal_mm = 6.0 }}
[agent]
max_linear_mps = 0.03
[controller.safety]
{safety}
"#,
        n = family.robots,
        shape = family.shape,
        size_m = family.size_m,
        ids = ids.join(", ")
    );
    Scenario::parse(&text)
}

/// One scenario run with the safety filter as configured and without it.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The scenario's name.
    pub name: String,
    /// The run with the filter.
    pub with: GroundTruth,
    /// The run with the paper's law alone.
    pub without: GroundTruth,
}

impl Comparison {
    /// Convergence time with the filter over the time without it (None if
    /// either run did not converge).
    pub fn ratio(&self) -> Option<f64> {
        Some(self.with.convergence_time_s? / self.without.convergence_time_s?)
    }
}

/// Runs `scn` in-process as it is and with `[controller.safety] enabled =
/// false`.
pub fn compare(scn: &Scenario) -> Result<Comparison, RunError> {
    let mut off = scn.clone();
    off.controller.safety.enabled = Some(false);
    Ok(Comparison {
        name: scn.name.clone(),
        with: run_local(scn)?.summary.ground_truth,
        without: run_local(&off)?.summary.ground_truth,
    })
}

/// The ratios of many comparisons, summarised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ratios {
    /// Runs with both converged.
    pub runs: usize,
    /// The median ratio.
    pub median: f64,
    /// The 90th percentile.
    pub p90: f64,
    /// The largest.
    pub worst: f64,
    /// Runs above `bound`.
    pub above: usize,
}

/// Summarises the converged comparisons' ratios against `bound` (None:
/// no comparison converged both ways).
pub fn ratios(comparisons: &[Comparison], bound: f64) -> Option<Ratios> {
    let mut r: Vec<f64> = comparisons.iter().filter_map(Comparison::ratio).collect();
    r.sort_by(f64::total_cmp);
    let n = r.len();
    Some(Ratios {
        runs: n,
        median: *r.get(n / 2)?,
        p90: r[n * 9 / 10],
        worst: r[n - 1],
        above: r.iter().filter(|x| **x > bound).count(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gt(time: Option<f64>) -> GroundTruth {
        GroundTruth {
            scenario: String::new(),
            converged: time.is_some(),
            convergence_time_s: time,
            final_formation_error_percent: 0.0,
            final_distance_error_percent: 0.0,
            final_heading_error_deg: 0.0,
            heading_jitter_deg: 0.0,
            collisions: 0,
            wall_hits: 0,
            sim_time_s: 0.0,
            final_poses: Vec::new(),
        }
    }

    fn pair(with: Option<f64>, without: Option<f64>) -> Comparison {
        Comparison {
            name: String::new(),
            with: gt(with),
            without: gt(without),
        }
    }

    /// Ratios by hand: 10 runs of 1.0 .. 1.9 and one that did not converge.
    #[test]
    fn ratios_by_hand() {
        let mut runs: Vec<Comparison> = (0..10)
            .map(|k| pair(Some(100.0 + 10.0 * k as f64), Some(100.0)))
            .collect();
        runs.push(pair(None, Some(80.0)));
        let r = ratios(&runs, 1.3).unwrap();
        assert_eq!(r.runs, 10);
        assert!((r.median - 1.5).abs() < 1e-12);
        assert!((r.p90 - 1.9).abs() < 1e-12);
        assert!((r.worst - 1.9).abs() < 1e-12);
        assert_eq!(r.above, 6); // 1.4 .. 1.9
        assert_eq!(ratios(&[pair(None, None)], 1.3), None);
    }

    /// Every family's start is a valid scenario with its robots, and the
    /// safety settings reach the scenario.
    #[test]
    fn random_starts_parse() {
        for f in FAMILIES {
            let scn = random_start(f, 1000, "margin_m = 0.01").unwrap();
            assert_eq!(scn.initial_poses().unwrap().len(), f.robots);
            assert_eq!(scn.controller.safety.margin_m, Some(0.01));
        }
        assert!(random_start(FAMILIES[0], 1, "margin = 1").is_err());
    }
}
