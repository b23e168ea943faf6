//! The collision-avoidance study over any seeds and filter settings: each
//! seeded random start (`system::study`) run with the safety filter and
//! with the paper's law alone, in-process, on every core.
//!
//! ```text
//! cargo run --release -p system --example safety_study -- \
//!     [--family triangle|square|line|circle|grid|star|random|all] \
//!     [--starts 0-700] [--safety 'margin_m = 0.005'] [--bound 1.5] [--each] [--dense] \
//!     [--assignment fixed|free] [--write DIR]
//! ```
//!
//! `--starts A-B` runs the study's starts `A .. B` (`system::study::family`,
//! seed `1000 + k`; the forms in turn, 4 to 24 robots, 1.2 to 3 diameters
//! apart, arenas filled 30 % to 70 %); `--safety` is the body of a
//! `[controller.safety]` table (newlines as `;`); `--each` prints every
//! run; `--dense` keeps only the dense starts (places under 1.5 diameters
//! apart). It prints, per form, the contacts both ways and the
//! convergence-time ratios (median, 90th percentile, worst, runs above
//! the bound), then the same over the dense starts and over all.
//! `--write DIR` also writes each start as a scenario file
//! (`DIR/<name>.toml`), to run one alone (`rendezvous local`, `up`).

use std::process::ExitCode;

use controller_node::config::AssignmentMode;
use system::study::{self, Comparison, Family, FORMS};

/// A start is dense when its nearest two places are under this many
/// diameters apart.
const DENSE: f64 = 1.5;

struct Args {
    forms: Vec<&'static str>,
    starts: std::ops::Range<u64>,
    safety: String,
    bound: f64,
    each: bool,
    dense: bool,
    free: bool,
    write: Option<std::path::PathBuf>,
}

fn names() -> Vec<&'static str> {
    FORMS.iter().map(|f| f.name()).collect()
}

fn parse(mut it: impl Iterator<Item = String>) -> Result<Args, String> {
    let mut a = Args {
        forms: names(),
        starts: 0..700,
        safety: String::new(),
        bound: 1.5,
        each: false,
        dense: false,
        free: false,
        write: None,
    };
    while let Some(flag) = it.next() {
        if flag == "--each" {
            a.each = true;
            continue;
        }
        if flag == "--dense" {
            a.dense = true;
            continue;
        }
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--family" if value == "all" => {}
            "--family" => {
                let bad = || format!("--family {value}: give {} or all", names().join(", "));
                let form = FORMS.iter().find(|f| f.name() == value).ok_or_else(bad)?;
                a.forms = vec![form.name()];
            }
            "--starts" => {
                let bad = || format!("--starts {value}: give A-B with A < B, e.g. 0-700");
                let (x, y) = value.split_once('-').ok_or_else(bad)?;
                let (x, y): (u64, u64) =
                    (x.parse().map_err(|_| bad())?, y.parse().map_err(|_| bad())?);
                if x >= y {
                    return Err(bad());
                }
                a.starts = x..y;
            }
            "--safety" => a.safety = value.replace(';', "\n"),
            "--write" => a.write = Some(value.into()),
            "--assignment" => {
                a.free = match value.as_str() {
                    "fixed" => false,
                    "free" => true,
                    _ => return Err(format!("--assignment {value}: give fixed or free")),
                }
            }
            "--bound" => {
                a.bound = value
                    .parse()
                    .map_err(|_| format!("--bound {value}: give a number, e.g. 1.5"))?
            }
            _ => return Err(format!("unknown flag {flag} (see the file's header)")),
        }
    }
    Ok(a)
}

fn run(
    starts: &[(u64, Family)],
    safety: &str,
    free: bool,
    write: Option<&std::path::Path>,
) -> Result<Vec<(Family, Comparison)>, String> {
    starts
        .iter()
        .map(|&(k, f)| {
            let mut scn = study::random_start(f, 1000 + k, safety).map_err(|e| e.to_string())?;
            if free {
                scn.controller.assignment = AssignmentMode::Free;
            }
            if let Some(dir) = write {
                let text = toml::to_string(&scn).map_err(|e| e.to_string())?;
                let path = dir.join(format!("{}.toml", scn.name));
                std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
            }
            Ok((f, study::compare(&scn).map_err(|e| e.to_string())?))
        })
        .collect()
}

fn report(label: &str, runs: &[&Comparison], bound: f64) {
    let unconverged = runs.iter().filter(|c| !c.with.converged).count();
    let contacts: (u64, u64) = runs.iter().fold((0, 0), |(a, b), c| {
        (a + c.with.collisions, b + c.without.collisions)
    });
    let owned: Vec<Comparison> = runs.iter().map(|c| (*c).clone()).collect();
    match study::ratios(&owned, bound) {
        Some(r) => println!(
            "{label} ({} runs): contacts {} with the filter, {} without; not converged with it \
             {unconverged}; ratio median {:.3}, p90 {:.3}, worst {:.3}, {} above {bound}",
            runs.len(),
            contacts.0,
            contacts.1,
            r.median,
            r.p90,
            r.worst,
            r.above,
        ),
        None => println!("{label}: no run converged both ways"),
    }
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
    let starts: Vec<(u64, Family)> = args
        .starts
        .clone()
        .map(|k| (k, study::family(k)))
        .filter(|(_, f)| args.forms.contains(&f.form.name()))
        .filter(|(_, f)| !args.dense || f.spacing < DENSE)
        .collect();
    let chunk = starts.len().div_ceil(threads).max(1);
    let parts: Vec<Result<Vec<(Family, Comparison)>, String>> = std::thread::scope(|s| {
        let handles: Vec<_> = starts
            .chunks(chunk)
            .map(|c| s.spawn(|| run(c, &args.safety, args.free, args.write.as_deref())))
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
        for (f, c) in &runs {
            let time = |t: Option<f64>| t.map_or("never".into(), |t| format!("{t:.2} s"));
            println!(
                "{} (spacing {:.2}, fill {:.2}): {} with the filter ({:.2} %), {} without, ratio {}, contacts {} / {}",
                c.name,
                f.spacing,
                f.fill,
                time(c.with.convergence_time_s),
                c.with.final_formation_error_percent,
                time(c.without.convergence_time_s),
                c.ratio().map_or("-".into(), |r| format!("{r:.3}")),
                c.with.collisions,
                c.without.collisions
            );
        }
    }
    for form in &args.forms {
        let of: Vec<&Comparison> = runs
            .iter()
            .filter(|(f, _)| f.form.name() == *form)
            .map(|(_, c)| c)
            .collect();
        report(form, &of, args.bound);
    }
    let dense: Vec<&Comparison> = runs
        .iter()
        .filter(|(f, _)| f.spacing < DENSE)
        .map(|(_, c)| c)
        .collect();
    report("dense (spacing under 1.5 diameters)", &dense, args.bound);
    let all: Vec<&Comparison> = runs.iter().map(|(_, c)| c).collect();
    report("all", &all, args.bound);
    ExitCode::SUCCESS
}
