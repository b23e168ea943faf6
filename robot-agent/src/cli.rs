//! The `robot-agent` command line (feature `node`): its flags and subcommands, in the
//! library so that the launcher's tests (`system::nodes`) parse the
//! command lines they build with the binary's own parser, no process
//! spawned.

use clap::{Parser, ValueEnum};
use protocol::transport::ConnectArgs;
use protocol::Clock;

use crate::node;

/// Where a robot's wheel speeds go.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Driver {
    /// A simulated robot: wheel speeds are published for `sim-world`.
    Sim,
    /// A ROS 2 robot behind `zenoh-bridge-ros2dds`: a Twist (or
    /// TwistStamped) on the bridge's key of `--topic`.
    Ros2Bridge,
    /// A ROS 2 robot running `rmw_zenoh` (rmw_zenoh_cpp 0.2.4 or later): a
    /// Twist (or TwistStamped) with rmw_zenoh's attachment on its key.
    RmwZenoh,
    /// A serial lab robot (Khepera III, e-puck) on `--port`.
    Serial,
}

/// Applies velocity commands to one robot safely: validation, limits,
/// watchdog; or, as a base station (`--ids`), to several robots, each with
/// its own.
#[derive(Debug, Parser)]
#[command(name = "robot-agent", version, about)]
pub struct Cli {
    /// The robot's id.
    #[arg(long, required_unless_present = "ids", conflicts_with = "ids")]
    pub id: Option<u32>,
    /// A base station: one agent process for these robots (`1-20`,
    /// `1,2,5-7`), each with its own watchdog, sequence numbers, liveliness
    /// and status. With a ROS or serial driver, `{id}` in `--topic` or
    /// `--port` is each robot's id.
    #[arg(long, value_parser = parse_ids)]
    pub ids: Option<Ids>,
    /// Where wheel speeds go.
    #[arg(long, value_enum, default_value = "sim")]
    pub driver: Driver,
    /// The robot's ROS 2 velocity topic (ros2-bridge, rmw-zenoh), e.g.
    /// `/robot1/cmd_vel`, `/diff_drive_controller/cmd_vel`, or for a base
    /// station `/robot{id}/cmd_vel`.
    #[arg(long)]
    pub topic: Option<String>,
    /// Send `geometry_msgs/msg/TwistStamped` (Jazzy's `diff_drive_controller`)
    /// instead of `Twist`.
    #[arg(long)]
    pub stamped: bool,
    /// The serial port (serial), e.g. `/dev/ttyUSB0`; `{id}` is the robot's
    /// id (a base station).
    #[arg(long)]
    pub port: Option<String>,
    /// The serial robot's protocol (serial): khepera3 or epuck.
    #[arg(long)]
    pub protocol: Option<crate::serial::SerialProtocol>,
    /// A robot profile file (serial; default `config/robots/<protocol>.toml`
    /// as shipped): geometry, speed unit, limits, baud, reply timeout.
    #[arg(long)]
    pub profile: Option<std::path::PathBuf>,
    /// The robot's ROS 2 odometry topic (`nav_msgs/msg/Odometry`;
    /// ros2-bridge, rmw-zenoh), e.g. `/robot1/odom` or for a base station
    /// `/robot{id}/odom`: its latest pose and speed go in the agent's
    /// status, beside the camera's estimate in the controller's.
    #[arg(long)]
    pub odom_topic: Option<String>,
    /// The bridge's `--namespace` (ros2-bridge).
    #[arg(long, default_value = "/")]
    pub ros_namespace: String,
    /// The ROS domain id (rmw-zenoh; `ROS_DOMAIN_ID` is not read).
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
    /// Real time (own watchdog timer) or lockstep (time from the commands).
    #[arg(long, value_enum, default_value = "realtime")]
    pub clock: Clock,
    /// Stop when no valid command arrived for this long, milliseconds.
    #[arg(long, default_value_t = 250.0)]
    pub watchdog_ms: f64,
    /// Refuse commands stamped more than this ahead of this machine's
    /// clock, milliseconds (the controller's clock and the robot's
    /// disagree; the status reports the offset measured).
    #[arg(long, default_value_t = 1000.0)]
    pub max_clock_ahead_ms: f64,
    /// Largest linear speed, m/s (the paper's Khepera III cap: 0.03).
    #[arg(long)]
    pub max_linear_mps: Option<f64>,
    /// Largest angular speed, rad/s.
    #[arg(long)]
    pub max_angular_radps: Option<f64>,
    /// Several cameras: the law's `k_v`, 1/s, by which the robot turns the
    /// sum of the control units' motion vectors into its speed
    /// (`robot/<id>/motion/<cam>`, docs/PROTOCOL.md).
    #[arg(long, default_value_t = 0.1)]
    pub motion_k_v: f64,
    /// Several cameras: the law's `k_w`, 1/s.
    #[arg(long, default_value_t = 1.0)]
    pub motion_k_w: f64,
    /// Lockstep with several cameras: the control units (camera ids,
    /// comma-separated) that answer every frame; the agent answers a frame
    /// once each one's view of it came (`unit/<cam>/status`) and each that
    /// drove this robot sent its vector.
    #[arg(long, value_delimiter = ',')]
    pub lockstep_units: Vec<String>,
    /// Several cameras: run the safety filter on the robot's own command
    /// (`robot_agent::avoid`) with these settings (TOML, the fields of
    /// `safety::SafetyConfig`, the units' `[safety]` resolved; those left
    /// out take their defaults). The units tell each robot of its
    /// neighbours when their own filter is on. Without it the units'
    /// vectors are applied as they come.
    #[arg(long, value_name = "FILE")]
    pub safety: Option<std::path::PathBuf>,
    /// Control tick in real time, milliseconds.
    #[arg(long, default_value_t = 20)]
    pub tick_ms: u64,
    /// A dead-man option: hold the robot stopped while no operator console
    /// (`rendezvous up`, `rendezvous view`) is alive, and latch the stop
    /// when the last one goes (released by `rendezvous resume`).
    #[arg(long)]
    pub require_operator: bool,
    /// Exit (stopping the robot) when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    /// For the fault table's tests only: robot ID's loop panics after N
    /// commands (`ID:N`), as a bug would.
    #[arg(long, hide = true, value_parser = parse_injected_panic)]
    pub inject_panic: Option<node::InjectedPanic>,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// `ID:N` of `--inject-panic`.
pub fn parse_injected_panic(text: &str) -> Result<node::InjectedPanic, String> {
    let (robot, after) = text
        .split_once(':')
        .ok_or_else(|| format!("{text:?}: write ID:N (robot ID panics after N commands)"))?;
    Ok(node::InjectedPanic {
        robot: robot
            .parse()
            .map_err(|_| format!("{robot:?} is not a robot id"))?,
        after_commands: after
            .parse()
            .map_err(|_| format!("{after:?} is not a number of commands"))?,
    })
}

/// Robot ids of a base station.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ids(pub Vec<u32>);

/// `1-20`, `1,2,5-7`: distinct ids, in the order given
/// ([`protocol::keys::parse_robot_ids`]).
pub fn parse_ids(text: &str) -> Result<Ids, String> {
    protocol::keys::parse_robot_ids(text).map(Ids)
}

impl Cli {
    /// The robots this process serves.
    pub fn robots(&self) -> Vec<u32> {
        match (&self.ids, self.id) {
            (Some(ids), _) => ids.0.clone(),
            (None, Some(id)) => vec![id],
            (None, None) => Vec::new(),
        }
    }
}
