//! The collision-avoidance study: seeded random starts in the scenario
//! format, each run with the safety filter (the default) and with the
//! paper's law alone (`[controller.safety] enabled = false`) on the same
//! seed, and the convergence-time ratios summarised. `system/tests/safety.rs`
//! asserts on it; `system/examples/safety_study.rs` runs it over any seeds
//! and filter settings (docs/SIMULATION.md has the figures).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_world::GroundTruth;

use crate::runner::{run_local, RunError};
use crate::scenario::{along_perimeter, Scenario, ScenarioError};

/// A formation's shape in the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// Evenly along an equilateral triangle's perimeter.
    Triangle,
    /// Evenly along a square's perimeter.
    Square,
    /// Evenly on a segment.
    Line,
    /// Evenly on a circle.
    Circle,
    /// Rows of a square grid, filled row by row.
    Grid,
    /// A centre and five rays, filled ring by ring.
    Star,
    /// Random points at least a unit apart in a disc (seeded).
    Random,
}

/// Every form, in the order the study cycles through them.
pub const FORMS: [Form; 7] = [
    Form::Triangle,
    Form::Square,
    Form::Line,
    Form::Circle,
    Form::Grid,
    Form::Star,
    Form::Random,
];

impl Form {
    /// Its name (`--family` of the example).
    pub fn name(self) -> &'static str {
        match self {
            Form::Triangle => "triangle",
            Form::Square => "square",
            Form::Line => "line",
            Form::Circle => "circle",
            Form::Grid => "grid",
            Form::Star => "star",
            Form::Random => "random",
        }
    }

    /// `n` places of this form at some scale (seeded for [`Form::Random`]).
    fn places(self, n: usize, seed: u64) -> Vec<(f64, f64)> {
        use std::f64::consts::PI;
        match self {
            Form::Triangle => {
                let h = 3f64.sqrt() / 2.0;
                along_perimeter(
                    &[(-0.5, -h / 3.0), (0.5, -h / 3.0), (0.0, 2.0 * h / 3.0)],
                    n,
                )
            }
            Form::Square => {
                along_perimeter(&[(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)], n)
            }
            Form::Line => (0..n).map(|k| (k as f64, 0.0)).collect(),
            Form::Circle => (0..n)
                .map(|k| {
                    let a = 2.0 * PI * k as f64 / n as f64;
                    (a.cos(), a.sin())
                })
                .collect(),
            Form::Grid => {
                let cols = (n as f64).sqrt().ceil() as usize;
                (0..n)
                    .map(|k| ((k % cols) as f64, (k / cols) as f64))
                    .collect()
            }
            Form::Star => std::iter::once((0.0, 0.0))
                .chain((0..n.saturating_sub(1)).map(|k| {
                    let (ray, ring) = (k % 5, k / 5 + 1);
                    let a = PI / 2.0 + 2.0 * PI * ray as f64 / 5.0;
                    (ring as f64 * a.cos(), ring as f64 * a.sin())
                }))
                .collect(),
            Form::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_F0A4);
                let radius = (n as f64).sqrt() * 0.9;
                let mut out: Vec<(f64, f64)> = Vec::with_capacity(n);
                while out.len() < n {
                    let (x, y) = (
                        rng.random_range(-radius..radius),
                        rng.random_range(-radius..radius),
                    );
                    if x.hypot(y) <= radius && out.iter().all(|p| (p.0 - x).hypot(p.1 - y) >= 1.0) {
                        out.push((x, y));
                    }
                }
                out
            }
        }
    }
}

/// The smallest distance between two of `places`.
pub fn nearest_pair(places: &[(f64, f64)]) -> f64 {
    let mut best = f64::INFINITY;
    for (i, a) in places.iter().enumerate() {
        for b in &places[i + 1..] {
            best = best.min((a.0 - b.0).hypot(a.1 - b.1));
        }
    }
    best
}

/// One family of random starts: `robots` robots to a `form` whose nearest
/// two places are `spacing` robot diameters apart, in a square arena that
/// the formation's bounding disc fills to `fill` (or less, where the
/// robots' random start needs more room).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Family {
    /// How many robots.
    pub robots: usize,
    /// The target's shape.
    pub form: Form,
    /// The nearest two places' distance over the robots' diameter.
    pub spacing: f64,
    /// The formation's bounding disc over the arena's area.
    pub fill: f64,
}

/// A robot's radius in the study (a Khepera III, 13 cm across).
pub const RADIUS_M: f64 = 0.065;

/// The least distance between two robots' centres at the start, metres.
pub const START_SPACING_M: f64 = 0.2;

/// The family of study start `k`: the forms in turn, and from `k`'s seed
/// 4 to 24 robots, a spacing of 1.2 to 3 diameters (dense starts as
/// likely as loose ones: uniform in its logarithm) and a fill of 30 % to 70 %.
pub fn family(k: u64) -> Family {
    let mut rng = ChaCha8Rng::seed_from_u64(0xF4A1_1E50 ^ k);
    Family {
        robots: rng.random_range(4..=24),
        form: FORMS[(k % FORMS.len() as u64) as usize],
        spacing: (rng.random_range(1.2f64.ln()..3f64.ln())).exp(),
        fill: rng.random_range(0.3..0.7),
    }
}

/// The scenario of one random start: the family's robots placed at random
/// (seed `seed`) in the arena at least [`START_SPACING_M`] apart with
/// random headings, the target turned by a random angle and every robot's
/// target heading random, the landmarks at the arena's corners (the
/// filter's boundary on), a flying camera circling above, the agents
/// capped at 3 cm/s. `safety` is the body of a `[controller.safety]`
/// table (empty: the defaults).
pub fn random_start(family: Family, seed: u64, safety: &str) -> Result<Scenario, ScenarioError> {
    let n = family.robots;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rotation = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let heading = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let raw = family.form.places(n, seed);
    let scale = family.spacing * 2.0 * RADIUS_M / nearest_pair(&raw);
    let (cx, cy) = raw.iter().fold((0.0, 0.0), |(x, y), p| {
        (x + p.0 / n as f64, y + p.1 / n as f64)
    });
    let local: Vec<(f64, f64)> = raw
        .iter()
        .map(|p| ((p.0 - cx) * scale, (p.1 - cy) * scale))
        .collect();
    let reach = local.iter().fold(0.0_f64, |m, p| m.max(p.0.hypot(p.1)));
    // The arena: filled as asked, else as small as still holds the
    // formation with a border and the robots' random start.
    let side = (std::f64::consts::PI * reach * reach / family.fill)
        .sqrt()
        .max(2.0 * reach + 2.0 * RADIUS_M + 0.1)
        .max((0.09 * n as f64).sqrt() + 2.0 * RADIUS_M + 0.1);
    let (s, c) = rotation.sin_cos();
    let points: Vec<String> = local
        .iter()
        .map(|(x, y)| {
            format!(
                "[{}, {}, {heading}]",
                side / 2.0 + c * x - s * y,
                side / 2.0 + s * x + c * y
            )
        })
        .collect();
    let ids: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    let edge = RADIUS_M + 0.05;
    let text = format!(
        r#"
name = "random-{n}-{form}-{seed}"
duration_s = 600.0
dt_s = 0.01
seed = {seed}
[robots]
ids = [{ids}]
random = {{ area = [[{edge}, {edge}], [{far}, {far}]], min_spacing_m = {START_SPACING_M} }}
[target]
shape = "custom"
points = [{points}]
[landmarks]
ids = [100, 101, 102, 103]
size_m = [{side}, {side}]
[camera]
fps = 10.0
motion = {{ kind = "circle", centre = [{mid}, {mid}], radius = {orbit}, height = {height}, height_amplitude = {bob}, height_period_s = 45.0, period_s = 70.0 }}
aim = {{ kind = "look-at", point = [{mid}, {mid}, 0.0] }}
intrinsics = {{ focal_mm = 6.0 }}
[world]
robot_radius_m = {RADIUS_M}
boundary = [[0.0, 0.0], [{side}, {side}]]
[agent]
max_linear_mps = 0.03
[controller.safety]
boundary = true
{safety}
"#,
        form = family.form.name(),
        ids = ids.join(", "),
        far = side - edge,
        points = points.join(", "),
        mid = side / 2.0,
        orbit = 0.6 * side,
        height = 2.5 * side,
        bob = 0.2 * side,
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
            travel: None,
            positioning: None,
            leader: None,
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

    /// Every form's start is a valid scenario with its robots: the target's
    /// nearest two places (measured on the scenario's own floor places) are
    /// the family's spacing in diameters, every place and start lies in the
    /// landmark square, and the safety settings reach the scenario.
    #[test]
    fn random_starts_parse() {
        for (k, form) in FORMS.iter().enumerate() {
            let f = Family {
                robots: 4 + 3 * k,
                form: *form,
                spacing: 1.2 + 0.3 * k as f64,
                fill: 0.7,
            };
            let scn = random_start(f, 1000 + k as u64, "margin_m = 0.01").unwrap();
            let starts = scn.initial_poses().unwrap();
            let places = scn.target_poses();
            assert_eq!((starts.len(), places.len()), (f.robots, f.robots));
            let xy: Vec<(f64, f64)> = places.iter().map(|p| (p.x_m, p.y_m)).collect();
            let nearest = nearest_pair(&xy);
            assert!(
                (nearest - f.spacing * 0.13).abs() < 1e-9,
                "{form:?}: {nearest}"
            );
            let side = scn.landmarks.size_m[0];
            for p in starts.iter().chain(&places) {
                assert!(
                    p.x_m > RADIUS_M && p.x_m < side - RADIUS_M,
                    "{form:?} {p:?}"
                );
                assert!(
                    p.y_m > RADIUS_M && p.y_m < side - RADIUS_M,
                    "{form:?} {p:?}"
                );
            }
            assert_eq!(scn.controller.safety.margin_m, Some(0.01));
        }
        assert!(random_start(family(1), 1, "margin = 1").is_err());
    }

    /// The study's families span what it says: every form, 4 to 24
    /// robots, spacings from 1.2 to 3 diameters, fills from 0.3 to 0.7.
    #[test]
    fn the_families_span_the_study() {
        let fams: Vec<Family> = (0..700).map(family).collect();
        for form in FORMS {
            assert_eq!(fams.iter().filter(|f| f.form == form).count(), 100);
        }
        let robots = |f: &Family| f.robots;
        assert_eq!(fams.iter().map(robots).min(), Some(4));
        assert_eq!(fams.iter().map(robots).max(), Some(24));
        assert!(fams.iter().all(|f| (1.2..3.0).contains(&f.spacing)));
        assert!(fams.iter().any(|f| f.spacing < 1.3) && fams.iter().any(|f| f.spacing > 2.8));
        assert!(fams.iter().all(|f| (0.3..0.7).contains(&f.fill)));
    }
}
