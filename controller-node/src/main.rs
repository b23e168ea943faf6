//! `controller-node`: the controller's command line. `solve` applies the
//! control core to observation files offline; `run` is the node over Zenoh.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;
use controller_node::config::{ControllerFile, ControllerSettings};
use controller_node::node::{self, NodeConfig};
use controller_node::solve::solve;
use protocol::transport::{init_logging, shutdown_requested};
use protocol::{ImageObservations, TargetImage};

use controller_node::cli::{Cli, Command};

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

fn read_settings(
    path: Option<&Path>,
    kv: Option<f64>,
    kw: Option<f64>,
) -> Result<ControllerSettings> {
    let mut file = match path {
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
    let origin = path.map_or("defaults".to_string(), |p| p.display().to_string());
    file.validate()
        .with_context(|| format!("configuration ({origin})"))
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
            let settings = read_settings(config.as_deref(), kv, kw)?;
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
        Command::Run {
            target,
            settings,
            clock,
            command_valid_ms,
            camera,
            scale_free,
            min_scale,
            marker_front_m,
            exit_with_parent,
            connect,
        } => {
            init_logging();
            let settings = read_settings(settings.as_deref(), None, None)?;
            anyhow::ensure!(
                command_valid_ms > 0.0,
                "--command-valid-ms must be positive"
            );
            if let Some(camera) = camera {
                return run_unit(
                    UnitArgs {
                        camera,
                        scale_free,
                        min_scale,
                        marker_front_m,
                    },
                    &target,
                    &settings,
                    command_valid_ms / 1000.0,
                    clock,
                    exit_with_parent,
                    &connect,
                );
            }
            match settings.control.safety {
                Some(s) => tracing::info!(
                    "safety filter on: robots {:.3} m in radius, {:.3} m apart at least",
                    s.robot_radius_m,
                    2.0 * s.robot_radius_m + s.margin_m
                ),
                None if !settings.metric => tracing::warn!(
                    "safety filter off: the landmark rectangle's size is not known \
                     (rectification.size_m), so there are no metres to keep robots apart in"
                ),
                None => tracing::info!("safety filter off ([safety] enabled = false)"),
            }
            let observations = read_observations(&target)?;
            let config = NodeConfig {
                settings,
                target: TargetImage {
                    observations,
                    layout: None,
                },
                command_valid_s: command_valid_ms / 1000.0,
            };
            protocol::transport::run_node(&connect, |session, keys| async move {
                node::run(
                    &session,
                    &keys,
                    config,
                    clock,
                    shutdown_requested(exit_with_parent),
                )
                .await
                .map(|_| ())
            })
        }
    }
}

/// `run --camera ID [--scale-free ...]`: what the unit is.
struct UnitArgs {
    camera: String,
    scale_free: bool,
    min_scale: Option<f64>,
    marker_front_m: Option<f64>,
}

/// `run --camera ID`: that camera's control unit.
fn run_unit(
    UnitArgs {
        camera,
        scale_free,
        min_scale,
        marker_front_m,
    }: UnitArgs,
    target: &Path,
    settings: &controller_node::config::ControllerSettings,
    valid_for_s: f64,
    clock: protocol::Clock,
    exit_with_parent: bool,
    connect: &protocol::transport::ConnectArgs,
) -> Result<()> {
    anyhow::ensure!(
        protocol::keys::valid_chunk(&camera),
        "--camera {camera}: use letters, digits, `-`, `_` or `.`"
    );
    // Its liveliness and status are `controller/<camera>`: `0` is the
    // centralised controller's.
    anyhow::ensure!(
        camera != "0",
        "--camera 0: `controller/0` is the centralised controller's name; give the camera another id (e.g. cam0)"
    );
    anyhow::ensure!(
        settings.metric || scale_free,
        "--camera {camera}: a control unit places robots in metres; give the landmarks' size (rectification.size_m) in --settings, or run it scale-free (--scale-free: the formation's size is then free)"
    );
    let min_scale = min_scale.unwrap_or(0.0);
    anyhow::ensure!(
        min_scale.is_finite() && min_scale >= 0.0,
        "--min-scale {min_scale}: give a ratio of at least 0 (0.5: the formation no smaller than half the template)"
    );
    let observations = read_observations(target)?;
    let target = controller_node::control::Target::new(&observations, &settings.rectification)
        .with_context(|| format!("target {}", target.display()))?;
    let unit = controller_node::unit::ControlUnit::new(
        controller_node::unit::UnitConfig {
            camera,
            rectification: settings.rectification,
            valid_for_s,
            scale_free,
            min_scale,
            dwell_s: settings.unit_dwell_s,
            marker_front_m,
        },
        &target,
    );
    // The safety filter on what its camera sees, predicting the agents'
    // law by their default gains; each vector tells of its robot's
    // neighbours, for the agents' own filter.
    // A scale-free unit told its markers: the agents' floor only, in
    // metres from the markers.
    let safety = match (scale_free, marker_front_m) {
        (true, Some(_)) => settings.marker_safety,
        _ => settings.control.safety,
    };
    if let Some(m) = marker_front_m {
        anyhow::ensure!(
            m > 0.0 && m.is_finite(),
            "--marker-front-m {m}: give the markers' front offset in metres (0.05: 5 cm)"
        );
    }
    let unit = match safety {
        Some(safety) => unit
            .with_safety(safety, protocol::MotionGains::default())
            .context("[safety]")?,
        None => unit,
    };
    protocol::transport::run_node(connect, |session, keys| async move {
        controller_node::unit_node::run(
            &session,
            &keys,
            unit,
            clock,
            shutdown_requested(exit_with_parent),
        )
        .await
        .map(|_| ())
    })
}

fn main() -> ExitCode {
    protocol::transport::exit_code(run(Cli::parse()))
}

#[cfg(test)]
mod tests {
    /// clap's own consistency checks on every subcommand (a flag declared
    /// twice, say, panics here rather than in a user's debug build).
    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
