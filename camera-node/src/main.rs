//! `camera-node`: turns images into image points. `virtual` is the simulated
//! camera (world state in); with the `opencv` feature, `capture` reads a real
//! camera, video, folder or stream, `rendered` renders the simulated world
//! and detects its markers, `detect` prints one image's observations and
//! `print-markers` writes printable marker sheets.

use std::process::ExitCode;

use anyhow::{ensure, Result};
use camera_node::{node, MarkerGeometry, VirtualCamera, VirtualCameraConfig};
use clap::Parser;
use protocol::transport::{init_logging, shutdown_requested, Delivery};

use camera_node::cli::{Cli, Command};

fn run(cli: Cli) -> Result<()> {
    init_logging();
    match cli.command {
        Command::Virtual {
            camera_id,
            noise_px,
            dropout,
            seed,
            marker_height_m,
            front_offset_m,
            frame_loss,
            occlude,
            lockstep,
            exit_with_parent,
            connect,
        } => {
            ensure!(
                noise_px >= 0.0 && noise_px.is_finite(),
                "--noise-px must be zero or positive"
            );
            ensure!((0.0..1.0).contains(&dropout), "--dropout must be in [0, 1)");
            ensure!(
                (0.0..1.0).contains(&frame_loss),
                "--frame-loss must be in [0, 1)"
            );
            ensure!(front_offset_m > 0.0, "--front-offset-m must be positive");
            let delivery = if lockstep {
                Delivery::Every
            } else {
                Delivery::Latest
            };
            let camera = VirtualCamera::new(
                VirtualCameraConfig {
                    noise_sigma_px: noise_px,
                    dropout_probability: dropout,
                    frame_loss_probability: frame_loss,
                    marker: MarkerGeometry {
                        height_m: marker_height_m,
                        front_offset_m,
                    },
                },
                seed,
            );
            protocol::transport::run_node(&connect, |session, keys| async move {
                node::run_virtual(
                    &session,
                    &keys,
                    &camera_id,
                    camera,
                    occlude,
                    delivery,
                    shutdown_requested(exit_with_parent),
                )
                .await
                .map(|_| ())
            })
        }
        #[cfg(feature = "opencv")]
        Command::Vision(v) => camera_node::vision_cli::run(v),
    }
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
