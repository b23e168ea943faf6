//! What the safety filter and the measurement filter cost a whole
//! in-process run, against the paper's law alone on the same scenario, in
//! one run of this binary: fig6 (60 s, 600 cycles) and a 100-robot run
//! (20 s, 200 cycles, the distributed bench's). The two variants
//! alternate, run after run, so that a slower spell of the machine falls
//! on both; the figure is the median over pairs of filters / law.
//!
//! `cargo bench -p system --bench filters_cost [-- PAIRS] [fig6|n100]`
//! (default 15 pairs of each).

use std::time::Instant;

use system::{run_local, Scenario};

/// fig6 as shipped, run for 60 s whether or not it has converged.
fn fig6() -> Scenario {
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/fig6.toml");
    let text = std::fs::read_to_string(file).expect("scenarios/fig6.toml");
    let mut scn = Scenario::parse(&text).expect("fig6 scenario");
    scn.duration_s = 60.0;
    scn.convergence.stop_when_converged = false;
    scn
}

/// A hundred robots on a 20 m square driving to a circle, 20 s (the
/// distributed bench's 100-robot run).
fn hundred() -> Scenario {
    Scenario::spread_team(100, 20.0, 0.5, 20.0).expect("a valid spread team")
}

/// `scn` with the safety filter and the measurement filter off.
fn law_alone(mut scn: Scenario) -> Scenario {
    scn.controller.safety.enabled = Some(false);
    scn.controller.filter.enabled = Some(false);
    scn
}

/// One whole run's wall time, seconds, and its cycles.
fn timed(scn: &Scenario) -> (f64, u64) {
    let t = Instant::now();
    let r = run_local(std::hint::black_box(scn)).expect("runs");
    (t.elapsed().as_secs_f64(), r.summary.cycles)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    // `cargo bench` passes `--bench`; a number among the arguments is the
    // pairs to run.
    let pairs = std::env::args()
        .skip(1)
        .find_map(|a| a.parse::<usize>().ok())
        .unwrap_or(15);
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-') && a.parse::<usize>().is_err())
        .collect();
    for (name, filtered) in [("fig6", fig6()), ("n100", hundred())] {
        if !only.is_empty() && !only.iter().any(|o| o == name) {
            continue;
        }
        let law = law_alone(filtered.clone());
        // One of each first: caches and pages warm, and the cycles known.
        let (_, c_law) = timed(&law);
        let (_, c_filt) = timed(&filtered);
        assert_eq!(c_law, c_filt, "both variants run the same cycles");
        let (mut t_law, mut t_filt, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..pairs {
            // Alternate which goes first.
            let (a, b) = if k % 2 == 0 {
                let a = timed(&law).0;
                (a, timed(&filtered).0)
            } else {
                let b = timed(&filtered).0;
                (timed(&law).0, b)
            };
            t_law.push(a);
            t_filt.push(b);
            ratio.push(b / a);
        }
        let (ml, mf) = (median(t_law), median(t_filt));
        let per = |t: f64| t / c_law as f64 * 1e6;
        println!(
            "{name}: {c_law} cycles; law alone {ml:.4} s ({:.1} us a cycle), filters on {mf:.4} s ({:.1} us a cycle); filters / law, median of {pairs} pairs: {:.3} (range {:.3} to {:.3})",
            per(ml),
            per(mf),
            median(ratio.clone()),
            ratio.iter().copied().fold(f64::INFINITY, f64::min),
            ratio.iter().copied().fold(0.0, f64::max),
        );
    }
}
