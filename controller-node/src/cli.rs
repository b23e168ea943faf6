//! The `controller-node` command line (feature `node`): its flags and subcommands, in the
//! library so that the launcher's tests (`system::nodes`) parse the
//! command lines they build with the binary's own parser, no process
//! spawned.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use protocol::transport::ConnectArgs;
use protocol::Clock;

/// Homography-based formation control from an uncalibrated camera.
#[derive(Debug, Parser)]
#[command(name = "controller-node", version, about)]
pub struct Cli {
    /// What to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// One controller step on a target and a current observation file; prints JSON.
    Solve {
        /// Target observation file (the reference image of the formation).
        #[arg(long)]
        target: PathBuf,
        /// Current observation file.
        #[arg(long)]
        current: PathBuf,
        /// Controller configuration (TOML, as `run --settings`); defaults when absent.
        #[arg(long = "settings", value_name = "CONTROLLER.toml")]
        config: Option<PathBuf>,
        /// Override gains.k_v (1/s).
        #[arg(long)]
        kv: Option<f64>,
        /// Override gains.k_w (1/s).
        #[arg(long)]
        kw: Option<f64>,
    },
    /// The controller node: image points and the target in, commands and status out.
    Run {
        /// Target observation file; replaceable at run time by a put on <ns>/target.
        #[arg(long)]
        target: PathBuf,
        /// Controller configuration (TOML); defaults when absent.
        #[arg(long)]
        settings: Option<PathBuf>,
        /// Which clock stamps the commands.
        #[arg(long, value_enum, default_value = "realtime")]
        clock: Clock,
        /// How long a command stays valid, milliseconds (with `--camera`:
        /// how long a motion vector counts).
        #[arg(long, default_value_t = 500.0)]
        command_valid_ms: f64,
        /// Run the control unit of this camera only (several cameras with
        /// partial views, T-RO 2015): its frames in, each robot's motion
        /// vector out on `robot/<id>/motion/<ID>`; the robots' agents sum
        /// the units' vectors. The settings' landmarks must be this
        /// camera's, with their size (`rectification.size_m`) unless
        /// `--scale-free`.
        #[arg(long, value_name = "ID")]
        camera: Option<String>,
        /// With `--camera`: the scale-free unit (Aranda et al., IEEE
        /// TCST 2019): the formation's size is free, and the landmarks'
        /// shape alone (`rectification.aspect_ratio`) rectifies the image;
        /// every unit of the team must be scale-free, and the safety
        /// filter is off (it needs metres).
        #[arg(long, requires = "camera")]
        scale_free: bool,
        /// With `--scale-free`: the formation is never made smaller than
        /// this many times the template (a floor on the least-squares
        /// similarity's scale; the template's picture and the unit's
        /// frames are rectified by the same landmarks, so this is a size
        /// ratio without metres). Default: no floor.
        #[arg(long, requires = "scale_free", value_name = "RATIO")]
        min_scale: Option<f64>,
        /// With `--scale-free`: the robots' markers' front point is this
        /// far ahead of their centre, metres. The unit then has metres
        /// (from the front points it sees) for the agents' safety floor:
        /// each vector lists its robot's neighbours in metres. Its fit
        /// does not use them.
        #[arg(long, requires = "scale_free", value_name = "METRES")]
        marker_front_m: Option<f64>,
        /// Exit when standard input closes (the launcher died).
        #[arg(long)]
        exit_with_parent: bool,
        #[allow(missing_docs)] // flattened: its flags carry their own help
        #[command(flatten)]
        connect: ConnectArgs,
    },
}
