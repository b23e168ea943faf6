//! `rendezvous sweep`: the paper's noise sweep (Fig. 7) over processes.
//! For each sigma and seed the scenario runs with `rendezvous up` (lockstep,
//! no recording) with `camera.noise_px = sigma` and `seed = base + k`; the
//! final distance errors go into `sweep.csv`, a Markdown table `sweep.md`
//! and panel (f) in `figures/`.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use serde_json::Value;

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
}

/// Parses `start:stop:step` (inclusive, within rounding).
pub fn parse_range(s: &str) -> Result<Vec<f64>> {
    let parts: Vec<f64> = s
        .split(':')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--sigma {s:?}: write start:stop:step, e.g. 0:10:1"))?;
    let [a, b, step] = parts[..] else {
        bail!("--sigma {s:?}: write start:stop:step, e.g. 0:10:1");
    };
    if !(a >= 0.0 && b >= a && step > 0.0 && a.is_finite() && b.is_finite()) {
        bail!("--sigma {s:?}: need 0 <= start <= stop and step > 0");
    }
    let n = ((b - a) / step + 1e-9).floor() as usize;
    if n > 1000 {
        bail!("--sigma {s:?}: more than 1000 levels");
    }
    Ok((0..=n).map(|k| a + step * k as f64).collect())
}

/// Runs the sweep; true when every run ended without a failure.
pub fn sweep(o: SweepOptions) -> Result<bool> {
    let sigmas = parse_range(&o.sigma)?;
    anyhow::ensure!(o.seeds >= 1, "--seeds must be at least 1");
    let text = std::fs::read_to_string(&o.scenario)
        .with_context(|| format!("read {}", o.scenario.display()))?;
    let scn = sim_world::Scenario::parse(&text)
        .with_context(|| format!("scenario {}", o.scenario.display()))?;
    let out = o.out.clone().unwrap_or_else(|| {
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%S");
        PathBuf::from("runs").join(format!("{stamp}-sweep-{}", scn.name))
    });
    let scenarios = out.join("scenarios");
    std::fs::create_dir_all(&scenarios)?;
    let mut rows = Vec::new();
    let mut all_ok = true;
    let mut table = String::from(
        "| sigma (px) | runs | converged | mean | min | max |\n|---:|---:|---:|---:|---:|---:|\n",
    );
    for &sigma in &sigmas {
        let mut errors = Vec::new();
        let mut converged = 0;
        for k in 0..o.seeds {
            let mut v: toml::Table = toml::from_str(&text)?;
            v.insert(
                "seed".into(),
                toml::Value::Integer(scn.seed as i64 + i64::from(k)),
            );
            v.insert(
                "name".into(),
                toml::Value::String(format!("{}-s{sigma}-k{k}", scn.name)),
            );
            v.get_mut("camera")
                .and_then(toml::Value::as_table_mut)
                .context("the scenario has no [camera] table")?
                .insert("noise_px".into(), toml::Value::Float(sigma));
            let path = scenarios.join(format!("sigma{sigma}-seed{k}.toml"));
            std::fs::write(&path, toml::to_string(&v)?)?;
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
            };
            let (ok, dir) = protocol::transport::block_on(up_run(opt))?;
            let summary: Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json"))?)?;
            let e = summary["final_distance_error_percent"]
                .as_f64()
                .with_context(|| format!("{}: no final distance error", dir.display()))?;
            if summary["failures"]
                .as_array()
                .is_some_and(|f| !f.is_empty())
            {
                all_ok = false;
            }
            converged += usize::from(ok);
            eprintln!("sigma {sigma} px, seed {k}: final distance error {e:.3} %");
            errors.push(e);
        }
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let min = errors.iter().copied().fold(f64::INFINITY, f64::min);
        let max = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let _ = writeln!(
            table,
            "| {sigma} | {} | {converged} | {mean:.3} | {min:.3} | {max:.3} |",
            errors.len()
        );
        rows.push(SweepRow {
            sigma_px: sigma,
            distance_error_percent: errors,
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
    Ok(all_ok)
}

#[cfg(test)]
mod tests {
    use super::parse_range;

    #[test]
    fn ranges() {
        assert_eq!(parse_range("0:10:1").unwrap().len(), 11);
        assert_eq!(
            parse_range("0:1:0.25").unwrap(),
            vec![0.0, 0.25, 0.5, 0.75, 1.0]
        );
        assert_eq!(parse_range("2:2:1").unwrap(), vec![2.0]);
        for bad in ["1:0:1", "0:1:0", "0:1", "a:b:c", "-1:2:1"] {
            assert!(parse_range(bad).is_err(), "{bad}");
        }
    }
}
