//! `sim-world`: the world node over Zenoh (`run`), scenarios in one process
//! (`run-local`) and noise sweeps (`sweep`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use protocol::transport::{init_logging, shutdown_requested, ConnectArgs};
use sim_world::node::{self, WorldClock};
use sim_world::{run_local, Scenario, Summary};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Clock {
    Realtime,
    Lockstep,
}

/// Simulated world of unicycle robots and a flying uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "sim-world", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The world node: publishes ground truth per camera frame, applies the agents' actuation.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Lockstep (deterministic) or real time.
        #[arg(long, value_enum, default_value = "lockstep")]
        clock: Clock,
        /// Real time only: simulated seconds per wall second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Lockstep only: longest wait for the agents' answers to one frame, milliseconds.
        #[arg(long, default_value_t = 2000)]
        step_timeout_ms: u64,
        /// Longest wait for the camera, the controller and every agent at start, milliseconds.
        #[arg(long, default_value_t = 60_000)]
        startup_timeout_ms: u64,
        /// Write the run's summary (JSON) here at the end.
        #[arg(long)]
        summary_out: Option<PathBuf>,
        /// Exit when standard input closes (the launcher died).
        #[arg(long)]
        exit_with_parent: bool,
        #[command(flatten)]
        connect: ConnectArgs,
    },
    /// Runs a scenario in one process (world, camera, controller, agents) and prints a summary.
    RunLocal {
        /// Scenario file (TOML), e.g. scenarios/fig5.toml.
        scenario: PathBuf,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        /// Also write the trajectory (one JSON object per camera frame, one per line) here.
        #[arg(long)]
        trajectory: Option<PathBuf>,
    },
    /// Runs a scenario for a range of image noise levels and seeds; prints a Markdown table.
    Sweep {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Noise levels `start:end:step` in pixels, e.g. 0:10:1.
        #[arg(long, default_value = "0:10:1")]
        sigma: String,
        /// Seeds per noise level.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
    },
}

fn load(path: &Path) -> Result<Scenario> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    Scenario::parse(&text).with_context(|| format!("scenario {}", path.display()))
}

fn print_summary(s: &Summary) {
    println!("scenario                      {}", s.scenario);
    println!("converged                     {}", s.converged);
    match s.convergence_time_s {
        Some(t) => println!("convergence_time_s            {t:.2}"),
        None => println!("convergence_time_s            -"),
    }
    println!(
        "final_formation_error_percent {:.4}",
        s.final_formation_error_percent
    );
    println!(
        "final_distance_error_percent  {:.4}",
        s.final_distance_error_percent
    );
    println!(
        "final_heading_error_deg       {:.4}",
        s.final_heading_error_deg
    );
    println!("collisions                    {}", s.collisions);
    println!("sim_time_s                    {:.2}", s.sim_time_s);
    println!(
        "wall_time_s                   {:.3}",
        s.wall_time_s.unwrap_or(f64::NAN)
    );
    println!("cycles                        {}", s.cycles);
    println!("controller_errors             {}", s.controller_errors);
    println!("final poses (id: x_m y_m heading_rad)");
    for p in &s.final_poses {
        println!("  {}: {:.4} {:.4} {:.4}", p.id, p.x_m, p.y_m, p.heading_rad);
    }
}

fn parse_range(text: &str) -> Result<Vec<f64>> {
    let parts: Vec<f64> = text
        .split(':')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .with_context(|| format!("--sigma: `{p}` is not a number"))
        })
        .collect::<Result<_>>()?;
    let [start, end, step] = parts[..] else {
        bail!("--sigma: give start:end:step, e.g. 0:10:1")
    };
    if !(step > 0.0) || end < start {
        bail!("--sigma: need step > 0 and end >= start");
    }
    let n = ((end - start) / step + 1e-9).floor() as usize;
    Ok((0..=n).map(|k| start + step * k as f64).collect())
}

fn run(cli: Cli) -> Result<bool> {
    match cli.command {
        Command::Run {
            scenario,
            clock,
            speed,
            step_timeout_ms,
            startup_timeout_ms,
            summary_out,
            exit_with_parent,
            connect,
        } => {
            init_logging();
            let scn = load(&scenario)?;
            ensure!(speed > 0.0 && speed.is_finite(), "--speed must be positive");
            let clock = match clock {
                Clock::Lockstep => WorldClock::Lockstep {
                    step_timeout: std::time::Duration::from_millis(step_timeout_ms),
                },
                Clock::Realtime => WorldClock::Realtime { speed },
            };
            let started = Instant::now();
            let startup = std::time::Duration::from_millis(startup_timeout_ms);
            let report = protocol::transport::run_node(&connect, |session, keys| async move {
                node::run(
                    &session,
                    &keys,
                    &scn,
                    clock,
                    startup,
                    shutdown_requested(exit_with_parent),
                )
                .await
            })?;
            let mut summary = report.summary;
            summary.wall_time_s = Some(started.elapsed().as_secs_f64());
            let value = serde_json::json!({
                "summary": summary,
                "frames": report.frames,
                "lockstep_timeouts": report.lockstep_timeouts,
                "loop_wall_time_s": report.loop_wall_time_s,
                "counters": { "received": report.counters.received, "invalid": report.counters.invalid,
                              "dropped": report.counters.dropped, "sent": report.counters.sent },
            });
            let text = serde_json::to_string_pretty(&value)?;
            match summary_out {
                Some(path) => std::fs::write(&path, text)
                    .with_context(|| format!("cannot write {}", path.display()))?,
                None => println!("{text}"),
            }
            Ok(summary.converged)
        }
        Command::RunLocal {
            scenario,
            json,
            trajectory,
        } => {
            let scn = load(&scenario)?;
            let started = Instant::now();
            let mut result =
                run_local(&scn).with_context(|| format!("scenario {}", scenario.display()))?;
            result.summary.wall_time_s = Some(started.elapsed().as_secs_f64());
            if let Some(path) = trajectory {
                let mut text = String::new();
                for sample in &result.trajectory {
                    text.push_str(&serde_json::to_string(sample)?);
                    text.push('\n');
                }
                std::fs::write(&path, text)
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            if json {
                println!("{}", serde_json::to_string_pretty(&result.summary)?);
            } else {
                print_summary(&result.summary);
            }
            Ok(result.summary.converged)
        }
        Command::Sweep {
            scenario,
            sigma,
            seeds,
        } => {
            let base = load(&scenario)?;
            let sigmas = parse_range(&sigma)?;
            println!("| sigma (px) | final distance error (%) mean | min | max | final formation error (%) mean |");
            println!("|---:|---:|---:|---:|---:|");
            for s in sigmas {
                let mut dist = Vec::new();
                let mut form = Vec::new();
                for k in 0..seeds {
                    let mut scn = base.clone();
                    scn.camera.noise_px = s;
                    scn.seed = base.seed.wrapping_add(k);
                    scn.convergence.stop_when_converged = false;
                    let r =
                        run_local(&scn).with_context(|| format!("sigma {s}, seed {}", scn.seed))?;
                    dist.push(r.summary.final_distance_error_percent);
                    form.push(r.summary.final_formation_error_percent);
                }
                let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
                let min = dist.iter().cloned().fold(f64::INFINITY, f64::min);
                let max = dist.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                println!(
                    "| {s} | {:.3} | {min:.3} | {max:.3} | {:.3} |",
                    mean(&dist),
                    mean(&form)
                );
            }
            Ok(true)
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(2),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
