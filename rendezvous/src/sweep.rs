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
use crate::plot::{plot_sweep, SweepRow};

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
    let mut table = String::from(
        "| sigma (px) | runs | converged | mean | min | max |\n|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut rows = Vec::new();
    for l in &levels {
        let errors = &l.distance_error_percent;
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let min = errors.iter().copied().fold(f64::INFINITY, f64::min);
        let max = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            table,
            "| {} | {} | {} | {mean:.3} | {min:.3} | {max:.3} |",
            l.sigma_px,
            errors.len(),
            l.converged
        );
        rows.push(SweepRow {
            sigma_px: l.sigma_px,
            distance_error_percent: errors.clone(),
        });
    }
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

/// Every run with `rendezvous up`; a run with a failure makes the sweep fail.
fn over_processes(
    o: &SweepOptions,
    text: &str,
    sigmas: &[f64],
    out: &std::path::Path,
) -> Result<Vec<SweepLevel>> {
    let scenarios = out.join("scenarios");
    std::fs::create_dir_all(&scenarios)?;
    let mut levels = Vec::new();
    for &sigma in sigmas {
        let mut level = SweepLevel::new(sigma);
        for k in 0..u64::from(o.seeds) {
            let path = scenarios.join(format!("sigma{sigma}-seed{k}.toml"));
            std::fs::write(&path, variant(text, sigma, k)?)?;
            let opt = UpOptions {
                scenario: path,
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
                secure: false,
                lab: None,
            };
            let (ok, dir) = protocol::transport::block_on(up_run(opt))?;
            let summary: Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
            let failures = summary["failures"].as_array().map_or(0, Vec::len);
            anyhow::ensure!(failures == 0, "{}: {}", dir.display(), summary["failures"]);
            let number = |key: &str| {
                summary[key]
                    .as_f64()
                    .with_context(|| format!("{}: no {key}", dir.display()))
            };
            let e = number("final_distance_error_percent")?;
            level.distance_error_percent.push(e);
            level
                .formation_error_percent
                .push(number("final_formation_error_percent")?);
            level.converged += usize::from(ok);
            eprintln!("sigma {sigma} px, seed {k}: final distance error {e:.3} %");
        }
        levels.push(level);
    }
    Ok(levels)
}
