//! The collision-avoidance study over any seeds and filter settings: each
//! seeded random start (`system::study`) run with the safety filter and
//! with the paper's law alone, in-process, on every core.
//!
//! ```text
//! cargo run --release -p system --example safety_study -- \
//!     [--family triangle|circle|line|all] [--seeds 0-70] \
//!     [--safety 'margin_m = 0.005'] [--bound 1.3] [--each]
//! ```
//!
//! `--seeds A-B` runs seeds `1000 + A .. 1000 + B` (0-70: the 210 runs of
//! `system/tests/safety.rs`); `--safety` is the body of a
//! `[controller.safety]` table (newlines as `;`); `--each` prints every
//! run. It prints, per family, the contacts both ways and the
//! convergence-time ratios (median, 90th percentile, worst, runs above
//! the bound), then the same over all the families' runs together.

use std::process::ExitCode;

use system::study::{self, Comparison, Family, FAMILIES};

struct Args {
    families: Vec<Family>,
    seeds: std::ops::Range<u64>,
    safety: String,
    bound: f64,
    each: bool,
}

fn parse(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut a = Args {
        families: FAMILIES.to_vec(),
        seeds: 0..70,
        safety: String::new(),
        bound: 1.3,
        each: false,
    };
    while let Some(flag) = it.next() {
        if flag == "--each" {
            a.each = true;
            continue;
        }
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--family" if value == "all" => a.families = FAMILIES.to_vec(),
            "--family" => {
                a.families = vec![*FAMILIES.iter().find(|f| f.shape == value).ok_or(format!(
                    "--family {value}: give triangle, circle, line or all"
                ))?]
            }
            "--seeds" => {
                let bad = || format!("--seeds {value}: give A-B with A < B, e.g. 0-70");
                let (x, y) = value.split_once('-').ok_or_else(bad)?;
                let (x, y): (u64, u64) =
                    (x.parse().map_err(|_| bad())?, y.parse().map_err(|_| bad())?);
                if x >= y {
                    return Err(bad());
                }
                a.seeds = x..y;
            }
            "--safety" => a.safety = value.replace(';', "\n"),
            "--bound" => {
                a.bound = value
                    .parse()
                    .map_err(|_| format!("--bound {value}: give a number, e.g. 1.3"))?
            }
            _ => return Err(format!("unknown flag {flag} (see the file's header)")),
        }
    }
    Ok(a)
}

fn run(family: Family, seeds: &[u64], safety: &str) -> Result<Vec<Comparison>, String> {
    seeds
        .iter()
        .map(|&s| {
            let scn = study::random_start(family, 1000 + s, safety).map_err(|e| e.to_string())?;
            study::compare(&scn).map_err(|e| e.to_string())
        })
        .collect()
}

fn main() -> ExitCode {
    let args = match parse(std::env::args().skip(1)) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("safety_study: {e}");
            return ExitCode::from(2);
        }
    };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut all = Vec::new();
    for family in &args.families {
        let seeds: Vec<u64> = args.seeds.clone().collect();
        let chunk = seeds.len().div_ceil(threads);
        let parts: Vec<Result<Vec<Comparison>, String>> = std::thread::scope(|s| {
            let handles: Vec<_> = seeds
                .chunks(chunk)
                .map(|c| s.spawn(|| run(*family, c, &args.safety)))
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err("a run panicked".into())))
                .collect()
        });
        let mut runs = Vec::new();
        for p in parts {
            match p {
                Ok(r) => runs.extend(r),
                Err(e) => {
                    eprintln!("safety_study: {e}");
                    return ExitCode::FAILURE;
                }
            }
        }
        if args.each {
            for c in &runs {
                let time = |t: Option<f64>| t.map_or("never".into(), |t| format!("{t:.2} s"));
                println!(
                    "{}: {} with the filter, {} without, ratio {}, contacts {} / {}",
                    c.name,
                    time(c.with.convergence_time_s),
                    time(c.without.convergence_time_s),
                    c.ratio().map_or("-".into(), |r| format!("{r:.3}")),
                    c.with.collisions,
                    c.without.collisions
                );
            }
        }
        let unconverged = runs.iter().filter(|c| !c.with.converged).count();
        let contacts: (u64, u64) = runs.iter().fold((0, 0), |(a, b), c| {
            (a + c.with.collisions, b + c.without.collisions)
        });
        match study::ratios(&runs, args.bound) {
            Some(r) => println!(
                "{} robots to a {} ({} runs): contacts {} with the filter, {} without; \
                 not converged with it {unconverged}; ratio median {:.3}, p90 {:.3}, worst {:.3}, \
                 {} above {}",
                family.robots,
                family.shape,
                runs.len(),
                contacts.0,
                contacts.1,
                r.median,
                r.p90,
                r.worst,
                r.above,
                args.bound
            ),
            None => println!(
                "{} robots to a {}: no run converged both ways",
                family.robots, family.shape
            ),
        }
        all.extend(runs);
    }
    if args.families.len() > 1 {
        if let Some(r) = study::ratios(&all, args.bound) {
            println!(
                "all {} runs: ratio median {:.3}, p90 {:.3}, worst {:.3}, {} above {}",
                all.len(),
                r.median,
                r.p90,
                r.worst,
                r.above,
                args.bound
            );
        }
    }
    ExitCode::SUCCESS
}
