//! The `camera-node` command line (feature `node`): its flags and subcommands, in the
//! library so that the launcher's tests (`system::nodes`) parse the
//! command lines they build with the binary's own parser, no process
//! spawned.

use clap::{Parser, Subcommand};
use protocol::transport::ConnectArgs;

/// Camera node: observations of robots and floor landmarks from a camera.
#[derive(Debug, Parser)]
#[command(name = "camera-node", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The virtual camera: projects the simulated world's ground truth.
    Virtual {
        /// Camera id in the key `<ns>/camera/<id>/points`.
        #[arg(long, default_value = "cam0")]
        camera_id: String,
        /// Gaussian pixel noise, standard deviation in pixels.
        #[arg(long, default_value_t = 0.0)]
        noise_px: f64,
        /// Per-detection dropout probability.
        #[arg(long, default_value_t = 0.0)]
        dropout: f64,
        /// Seed of the noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Marker height above the floor, metres.
        #[arg(long, default_value_t = 0.0)]
        marker_height_m: f64,
        /// Distance from a marker's centre to its front point, metres.
        #[arg(long, default_value_t = 0.05)]
        front_offset_m: f64,
        /// Probability that a whole frame is lost (published with nothing detected).
        #[arg(long, default_value_t = 0.0)]
        frame_loss: f64,
        /// Hide a robot for a while: ROBOT:FROM-TO in world seconds (repeatable).
        #[arg(long, value_name = "ROBOT:FROM-TO")]
        occlude: Vec<crate::step::Occlusion>,
        /// Lockstep world: every frame must arrive (no dropping on congestion).
        #[arg(long)]
        lockstep: bool,
        /// Exit when standard input closes (the launcher died).
        #[arg(long)]
        exit_with_parent: bool,
        #[allow(missing_docs)] // flattened: its flags carry their own help
        #[command(flatten)]
        connect: ConnectArgs,
    },
    #[cfg(feature = "opencv")]
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    Vision(crate::vision_cli::VisionCommand),
}
