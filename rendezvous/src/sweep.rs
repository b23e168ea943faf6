//! `rendezvous sweep`: the paper's noise sweep (Fig. 7), over processes
//! (each run with `rendezvous up`, lockstep, no recording) or, with
//! `--in-process`, in one process. The runs are the same either way
//! (`system::sweep::variant`: `camera.noise_px = sigma`, `seed = base + k`,
//! the whole duration), so both give the same numbers. The final distance
//! errors go into `sweep.csv`, a Markdown table `sweep.md` and panel (f)
//! in `figures/`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use serde_json::Value;
use system::sweep::{parse_range, sweep_in_process, variant, SweepLevel};

use crate::launcher::{up_run, UpOptions};
use viewing::plot::{plot_sweep, SweepRow};

/// `rendezvous sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepOptions {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Noise levels `start:stop:step` in pixels, e.g. `0:10:1`.
    #[arg(long, default_value = "0:10:1")]
    pub sigma: String,
    /// Seeds per level.
    #[arg(long, default_value_t = 5)]
    pub seeds: u32,
    /// Output folder (default `runs/<time>-sweep-<scenario>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Where the binaries are (default: next to this one).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Run every scenario in this process instead of over processes.
    #[arg(long)]
    pub in_process: bool,
    /// Runs over processes side by side (default: one per core). A
    /// lockstep run's numbers do not depend on it.
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// Runs the sweep; an error when a run failed.
pub fn sweep(o: SweepOptions) -> Result<bool> {
    let sigmas = parse_range(&o.sigma)?;
    anyhow::ensure!(o.seeds >= 1, "--seeds must be at least 1");
    let text = std::fs::read_to_string(&o.scenario)
        .with_context(|| format!("read {}", o.scenario.display()))?;
    let scn = system::Scenario::parse(&text)
        .with_context(|| format!("scenario {}", o.scenario.display()))?;
    let out = o.out.clone().unwrap_or_else(|| {
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%S");
        PathBuf::from("runs").join(format!("{stamp}-sweep-{}", scn.name))
    });
    std::fs::create_dir_all(&out)?;
    let levels = if o.in_process {
        sweep_in_process(&text, &sigmas, u64::from(o.seeds))?
    } else {
        over_processes(&o, &text, &sigmas, &out)?
    };
    let table = sweep_table(&levels);
    let rows: Vec<SweepRow> = levels
        .iter()
        .map(|l| SweepRow {
            sigma_px: l.sigma_px,
            filtered: l.filtered,
            distance_error_percent: l.distance_error_percent.clone(),
            heading_jitter_deg: l.heading_jitter_deg.clone(),
        })
        .collect();
    std::fs::write(out.join("sweep.md"), &table)?;
    let files = plot_sweep(&rows, &out.join("figures"))?;
    std::fs::copy(
        out.join("figures").join("f-noise-sweep.csv"),
        out.join("sweep.csv"),
    )?;
    println!("{table}");
    for f in files {
        println!("{}", f.display());
    }
    Ok(true)
}

/// The Markdown table: per noise level, the raw law's and the filtered
/// runs side by side (final distance error mean, min, max in percent;
/// heading jitter mean in degrees; runs converged).
fn sweep_table(levels: &[SweepLevel]) -> String {
    let mut table = String::from(
        "| sigma (px) | runs | raw mean | raw min | raw max | filtered mean | filtered min | filtered max | jitter raw (deg) | jitter filtered (deg) | converged raw / filtered |\n\
         |---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let stats = |e: &[f64]| {
        (
            SweepLevel::mean(e),
            e.iter().copied().fold(f64::INFINITY, f64::min),
            e.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        )
    };
    let mut sigmas: Vec<f64> = levels.iter().map(|l| l.sigma_px).collect();
    sigmas.dedup();
    for sigma in sigmas {
        let find = |f: bool| {
            levels
                .iter()
                .find(|l| l.sigma_px == sigma && l.filtered == f)
        };
        let (Some(raw), Some(filt)) = (find(false), find(true)) else {
            continue;
        };
        let (rm, rlo, rhi) = stats(&raw.distance_error_percent);
        let (fm, flo, fhi) = stats(&filt.distance_error_percent);
        let _ = writeln!(
            table,
            "| {sigma} | {} | {rm:.3} | {rlo:.3} | {rhi:.3} | {fm:.3} | {flo:.3} | {fhi:.3} | {:.2} | {:.2} | {} / {} |",
            raw.distance_error_percent.len(),
            SweepLevel::mean(&raw.heading_jitter_deg),
            SweepLevel::mean(&filt.heading_jitter_deg),
            raw.converged,
            filt.converged,
        );
    }
    table
}

/// One run of the sweep: its noise level, law and seed, and its scenario file.
struct SweepRun {
    sigma: f64,
    filtered: bool,
    seed: u64,
    scenario: PathBuf,
}

/// What a run gave: final distance and formation errors, heading jitter,
/// converged.
type RunResult = (f64, f64, f64, bool);

/// Every run with `rendezvous up`, `--jobs` at a time; a run with a failure
/// makes the sweep fail.
fn over_processes(
    o: &SweepOptions,
    text: &str,
    sigmas: &[f64],
    out: &std::path::Path,
) -> Result<Vec<SweepLevel>> {
    let scenarios = out.join("scenarios");
    std::fs::create_dir_all(&scenarios)?;
    let mut runs = Vec::new();
    for (&sigma, filtered) in sigmas.iter().flat_map(|s| [(s, false), (s, true)]) {
        for seed in 0..u64::from(o.seeds) {
            let path = scenarios.join(format!(
                "sigma{sigma}-seed{seed}-{}.toml",
                system::sweep::curve(filtered)
            ));
            std::fs::write(&path, variant(text, sigma, seed, filtered)?)?;
            runs.push(SweepRun {
                sigma,
                filtered,
                seed,
                scenario: path,
            });
        }
    }
    let jobs = match o.jobs {
        Some(0) => anyhow::bail!("--jobs must be at least 1"),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    }
    .min(runs.len());
    // Workers take the next run in order; each result goes in its run's slot.
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<std::sync::Mutex<Option<Result<RunResult>>>> =
        runs.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(run) = runs.get(i) else { break };
                let result = one_run(o, run, out);
                let failed = result.is_err();
                *results[i].lock().unwrap_or_else(|p| p.into_inner()) = Some(result);
                if failed {
                    // No new run starts after a failure.
                    next.store(runs.len(), std::sync::atomic::Ordering::Relaxed);
                }
            });
        }
    });
    let mut levels: Vec<SweepLevel> = Vec::new();
    for (run, slot) in runs.iter().zip(results) {
        let result = slot
            .into_inner()
            .unwrap_or_else(|p| p.into_inner())
            .unwrap_or_else(|| Err(anyhow::anyhow!("not run: an earlier run failed")));
        let (e, formation, jitter, ok) = result.with_context(|| {
            format!(
                "sigma {} px, seed {}, {}",
                run.sigma,
                run.seed,
                system::sweep::curve(run.filtered)
            )
        })?;
        let fresh = levels
            .last()
            .is_none_or(|l| l.sigma_px != run.sigma || l.filtered != run.filtered);
        if fresh {
            levels.push(SweepLevel::new(run.sigma, run.filtered));
        }
        if let Some(level) = levels.last_mut() {
            level.add(e, formation, jitter, ok);
        }
    }
    Ok(levels)
}

/// One lockstep run of the sweep with `rendezvous up`, in a runtime of its own.
fn one_run(o: &SweepOptions, run: &SweepRun, out: &std::path::Path) -> Result<RunResult> {
    let opt = UpOptions {
        scenario: run.scenario.clone(),
        positioning: false,
        clock: crate::Clock::Lockstep,
        speed: 1.0,
        connect: None,
        only: None,
        namespace: None,
        runs_dir: out.join("runs"),
        bin_dir: o.bin_dir.clone(),
        timeout_s: None,
        record: false,
        no_record: true,
        view: false,
        view_port: 8765,
        secure: false,
        peer_links: false,
        lab: None,
        no_keys: true,
    };
    let (ok, dir) = protocol::transport::block_on(up_run(opt))?;
    let summary: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
    let failures = summary["failures"].as_array().map_or(0, Vec::len);
    anyhow::ensure!(failures == 0, "{}: {}", dir.display(), summary["failures"]);
    let number = |key: &str| {
        summary[key]
            .as_f64()
            .with_context(|| format!("{}: no {key}", dir.display()))
    };
    let e = number("final_distance_error_percent")?;
    eprintln!(
        "sigma {} px, seed {}, {}: final distance error {e:.3} %",
        run.sigma,
        run.seed,
        system::sweep::curve(run.filtered)
    );
    Ok((
        e,
        number("final_formation_error_percent")?,
        number("heading_jitter_deg")?,
        ok,
    ))
}
