//! `robot-agent fake-ros2-wheels` (feature `node`): the simulated robots'
//! side of the ROS 2 demo (`[agent] driver = "ros2-fake"` in a scenario),
//! where the robots are ROS 2 robots' DDS layers (CycloneDDS participants,
//! `tests/python/ros2_robot.py`) behind the real `zenoh-bridge-ros2dds`.
//!
//! Each of those robots answers every command with its
//! `nav_msgs/Odometry`; this node reads it from the bridge's key of
//! `--odom-topic` and puts the body velocity it reports, as the Khepera
//! III's wheel speeds, as the robot's actuation, which the simulated world
//! moves the robot by. So the world sees what came back through DDS, not
//! the agent's intent. It holds the last odometry's speed: a robot whose
//! odometry stops keeps moving as it last said (the agent's own stop, which
//! comes back as a zero twist, is what stops it). Never a physical device.

use anyhow::{anyhow, Result};
use clap::Parser;
use protocol::agent_to_ros2::{bridge_key, decode_odometry};
use protocol::transport::{data_publisher, shutdown_requested, ConnectArgs, Delivery};
use protocol::{Actuation, RobotId};

use crate::drive::DiffDrive;

/// The subcommand's name on the agent's command line.
pub const SUBCOMMAND: &str = "fake-ros2-wheels";

/// `robot-agent fake-ros2-wheels`.
#[derive(Debug, Parser)]
#[command(
    name = "robot-agent fake-ros2-wheels",
    about = "The simulated robots' wheels from ROS 2 robots' odometry (the ros2-fake demo)"
)]
pub struct FakeRos2WheelsArgs {
    /// The robots (`1-4`, `1,2,5-7`).
    #[arg(long, value_parser = crate::cli::parse_ids)]
    pub ids: crate::cli::Ids,
    /// The bridge's `--namespace`.
    #[arg(long, default_value = "/")]
    pub ros_namespace: String,
    /// The robots' odometry topic, `{id}` for the robot's id.
    #[arg(long, default_value = "/robot{id}/odom")]
    pub odom_topic: String,
    /// Exit when standard input closes (the launcher died).
    #[arg(long)]
    pub exit_with_parent: bool,
    #[allow(missing_docs)] // flattened: its flags carry their own help
    #[command(flatten)]
    pub connect: ConnectArgs,
}

/// Runs `robot-agent fake-ros2-wheels ARGS` (`args`: what follows the
/// subcommand).
pub fn serve(args: &[String]) -> std::process::ExitCode {
    let parsed = FakeRos2WheelsArgs::parse_from(
        std::iter::once(format!("robot-agent {SUBCOMMAND}")).chain(args.iter().cloned()),
    );
    protocol::transport::exit_code(run(parsed))
}

/// Robot `id`'s odometry key through the bridge.
fn odom_key(a: &FakeRos2WheelsArgs, id: RobotId) -> Result<String> {
    let topic = a.odom_topic.replace("{id}", &id.to_string());
    bridge_key(&a.ros_namespace, &topic).map_err(|e| anyhow!("--odom-topic / --ros-namespace: {e}"))
}

fn run(a: FakeRos2WheelsArgs) -> Result<()> {
    protocol::transport::init_logging();
    anyhow::ensure!(
        a.ids.0.len() < 2 || a.odom_topic.contains("{id}"),
        "--odom-topic {}: the robots need a topic each; put {{id}} in it",
        a.odom_topic
    );
    let robots: Vec<(RobotId, String)> = a
        .ids
        .0
        .iter()
        .map(|&id| Ok((id, odom_key(&a, id)?)))
        .collect::<Result<_>>()?;
    let exit_with_parent = a.exit_with_parent;
    protocol::transport::run_node(&a.connect, |session, keys| async move {
        let mut relays = tokio::task::JoinSet::new();
        for (id, key) in robots {
            let odometry = session
                .declare_subscriber(key.clone())
                .await
                .map_err(|e| anyhow!("subscribe {key}: {e}"))?;
            let world = data_publisher(&session, keys.actuation(id), Delivery::Latest).await?;
            tracing::info!("robot {id}: its wheels from {key}");
            relays.spawn(async move {
                let (mut sequence, mut invalid) = (0u64, 0u64);
                while let Ok(sample) = odometry.recv_async().await {
                    let o = match decode_odometry(&sample.payload().to_bytes()) {
                        Ok(o) => o,
                        Err(e) => {
                            invalid += 1;
                            if invalid % 100 == 1 {
                                tracing::warn!(
                                    "robot {id}: odometry dropped ({invalid} so far): {e}"
                                );
                            }
                            continue;
                        }
                    };
                    sequence += 1;
                    let a = Actuation {
                        robot_id: id,
                        sequence,
                        frame: None,
                        wheels: DiffDrive::KHEPERA_III
                            .wheels(o.twist.linear[0], o.twist.angular[2]),
                    };
                    if let Err(e) = world.put(protocol::encode(&a)).await {
                        tracing::warn!("robot {id}: put the actuation: {e}");
                    }
                }
            });
        }
        shutdown_requested(exit_with_parent).await;
        relays.shutdown().await;
        Ok(())
    })
}
