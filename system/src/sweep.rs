//! The noise sweep of the paper's Fig. 7: the scenario run for a range of
//! image noise levels and seeds. One module builds every run of a sweep
//! ([`variant`]), whether the runs go in-process ([`sweep_in_process`]) or
//! over processes (`rendezvous sweep`), so both sweeps run the same
//! scenarios and give the same numbers.
//!
//! Run k at noise sigma is the scenario with `camera.noise_px = sigma`,
//! `seed = seed + k`, the name `<name>-s<sigma>-k<k>-raw` or `-filtered`,
//! `controller.filter.enabled` off (the paper's law on each frame) or on,
//! and `convergence.stop_when_converged = false`: every run lasts the whole
//! duration, so the final error is the error at the same time for all.
//! Every level runs both ways, so the two curves share their seeds.

use thiserror::Error;

use crate::runner::{run_local, RunError};
use crate::scenario::{Scenario, ScenarioError};

/// Why a sweep cannot run.
#[derive(Debug, Error)]
pub enum SweepError {
    /// A bad `--sigma` range.
    #[error("--sigma {text:?}: {problem}")]
    Range {
        /// What was given.
        text: String,
        /// What is wrong and how to fix it.
        problem: &'static str,
    },
    /// The scenario text is not a TOML table with a `[camera]` table.
    #[error("sweep scenario: {0}")]
    Scenario(String),
    /// A run's scenario is invalid.
    #[error(transparent)]
    Invalid(#[from] ScenarioError),
    /// A run failed.
    #[error("sigma {sigma} px, seed {k}: {source}")]
    Run {
        /// The noise level.
        sigma: f64,
        /// The seed offset.
        k: u64,
        /// Why.
        source: RunError,
    },
}

/// Parses `start:stop:step` in pixels (inclusive, within rounding).
pub fn parse_range(text: &str) -> Result<Vec<f64>, SweepError> {
    let err = |problem| SweepError::Range {
        text: text.to_string(),
        problem,
    };
    let parts: Vec<f64> = text
        .split(':')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| err("write start:stop:step, e.g. 0:10:1"))?;
    let [a, b, step] = parts[..] else {
        return Err(err("write start:stop:step, e.g. 0:10:1"));
    };
    if !(a >= 0.0 && b >= a && step > 0.0 && a.is_finite() && b.is_finite()) {
        return Err(err("need 0 <= start <= stop and step > 0"));
    }
    let n = ((b - a) / step + 1e-9).floor() as usize;
    if n > 1000 {
        return Err(err("more than 1000 levels"));
    }
    Ok((0..=n).map(|k| a + step * k as f64).collect())
}

/// The scenario text of run `k` at noise `sigma`, with the measurement
/// filter on or off (see the module's rules).
pub fn variant(text: &str, sigma: f64, k: u64, filtered: bool) -> Result<String, SweepError> {
    let bad = |why: &str| SweepError::Scenario(why.to_string());
    let mut v: toml::Table = toml::from_str(text).map_err(|e| bad(&e.to_string()))?;
    let base = Scenario::parse(text)?;
    v.insert(
        "seed".into(),
        toml::Value::Integer(base.seed.wrapping_add(k) as i64),
    );
    v.insert(
        "name".into(),
        toml::Value::String(format!("{}-s{sigma}-k{k}-{}", base.name, curve(filtered))),
    );
    let controller = v
        .entry("controller")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| bad("controller is not a table"))?;
    controller
        .entry("filter")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| bad("controller.filter is not a table"))?
        .insert("enabled".into(), toml::Value::Boolean(filtered));
    v.get_mut("camera")
        .and_then(toml::Value::as_table_mut)
        .ok_or_else(|| bad("no [camera] table"))?
        .insert("noise_px".into(), toml::Value::Float(sigma));
    let conv = v
        .entry("convergence")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()))
        .as_table_mut()
        .ok_or_else(|| bad("convergence is not a table"))?;
    conv.insert("stop_when_converged".into(), toml::Value::Boolean(false));
    toml::to_string(&v).map_err(|e| bad(&e.to_string()))
}

/// `raw` or `filtered`: the curve's name in files and run names.
pub fn curve(filtered: bool) -> &'static str {
    if filtered {
        "filtered"
    } else {
        "raw"
    }
}

/// One noise level's runs, with the filter on or off.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepLevel {
    /// Noise, pixels.
    pub sigma_px: f64,
    /// The measurement filter was on.
    pub filtered: bool,
    /// Final distance error per seed, percent.
    pub distance_error_percent: Vec<f64>,
    /// Final formation error per seed, percent.
    pub formation_error_percent: Vec<f64>,
    /// Heading jitter over the last 10 s per seed, degrees.
    pub heading_jitter_deg: Vec<f64>,
    /// Runs that converged.
    pub converged: usize,
}

impl SweepLevel {
    /// A level with no run yet.
    pub fn new(sigma_px: f64, filtered: bool) -> Self {
        Self {
            sigma_px,
            filtered,
            distance_error_percent: Vec::new(),
            formation_error_percent: Vec::new(),
            heading_jitter_deg: Vec::new(),
            converged: 0,
        }
    }

    /// One run's final errors, percent, and its heading jitter, degrees.
    pub fn add(&mut self, distance: f64, formation: f64, jitter: f64, converged: bool) {
        self.distance_error_percent.push(distance);
        self.formation_error_percent.push(formation);
        self.heading_jitter_deg.push(jitter);
        self.converged += usize::from(converged);
    }

    /// The mean of some per-seed values.
    pub fn mean(values: &[f64]) -> f64 {
        values.iter().sum::<f64>() / values.len().max(1) as f64
    }
}

/// The sweep in-process: per noise level, the raw law's runs then the
/// filtered ones.
pub fn sweep_in_process(
    text: &str,
    sigmas: &[f64],
    seeds: u64,
) -> Result<Vec<SweepLevel>, SweepError> {
    let mut out = Vec::new();
    for &sigma in sigmas {
        for filtered in [false, true] {
            let mut level = SweepLevel::new(sigma, filtered);
            for k in 0..seeds {
                let scn = Scenario::parse(&variant(text, sigma, k, filtered)?)?;
                let r = run_local(&scn).map_err(|source| SweepError::Run { sigma, k, source })?;
                let g = &r.summary.ground_truth;
                level.add(
                    g.final_distance_error_percent,
                    g.final_formation_error_percent,
                    g.heading_jitter_deg,
                    g.converged,
                );
            }
            out.push(level);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        assert_eq!(parse_range("0:10:1").unwrap().len(), 11);
        assert_eq!(
            parse_range("0:1:0.25").unwrap(),
            vec![0.0, 0.25, 0.5, 0.75, 1.0]
        );
        assert_eq!(parse_range("2:2:1").unwrap(), vec![2.0]);
        for bad in ["1:0:1", "0:1:0", "0:1", "a:b:c", "-1:2:1", "0:5000:1"] {
            assert!(parse_range(bad).is_err(), "{bad}");
        }
    }
}
