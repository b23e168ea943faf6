//! `controller-node`: the controller's command line. `solve` applies the
//! control core to observation files offline.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use controller_node::config::ControllerFile;
use controller_node::solve::solve;
use protocol::ImageObservations;

/// Homography-based formation control from an uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "controller-node", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// One controller step on a target and a current observation file; prints JSON.
    Solve {
        /// Target observation file (the reference image of the formation).
        #[arg(long)]
        target: PathBuf,
        /// Current observation file.
        #[arg(long)]
        current: PathBuf,
        /// Controller configuration (TOML); defaults when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override gains.k_v (1/s).
        #[arg(long)]
        kv: Option<f64>,
        /// Override gains.k_w (1/s).
        #[arg(long)]
        kw: Option<f64>,
    },
}

/// Reads an observation file, naming the file and the field on error.
fn read_observations(path: &Path) -> Result<ImageObservations> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    let obs: ImageObservations = serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        anyhow::anyhow!("{}: field `{}`: {}", path.display(), field, e.inner())
    })?;
    obs.validate()
        .with_context(|| format!("{}: invalid observations", path.display()))?;
    Ok(obs)
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Solve {
            target,
            current,
            config,
            kv,
            kw,
        } => {
            let mut file = match &config {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("cannot read {}", p.display()))?;
                    ControllerFile::parse(&text).with_context(|| format!("{}", p.display()))?
                }
                None => ControllerFile::default(),
            };
            if let Some(k) = kv {
                file.gains.k_v = k;
            }
            if let Some(k) = kw {
                file.gains.k_w = k;
            }
            let origin = config
                .as_ref()
                .map_or("defaults".to_string(), |p| p.display().to_string());
            let settings = file
                .validate()
                .with_context(|| format!("configuration ({origin})"))?;
            let t = read_observations(&target)?;
            let c = read_observations(&current)?;
            let report = solve(&t, &c, &settings).with_context(|| {
                format!(
                    "cannot solve {} against target {}",
                    current.display(),
                    target.display()
                )
            })?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
