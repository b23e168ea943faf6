//! The agent node's Zenoh shell (feature `node`): its robot's commands in
//! (1-deep ring, latest wins), the simulation driver out (wheel speeds
//! published as [`protocol::Actuation`] for the world, with the async API,
//! so the runtime's workers never block). What the agent does with each
//! command and tick is all in [`crate::step`].

use std::future::Future;
use std::time::Duration;

use anyhow::{anyhow, Result};
use protocol::transport::{
    data_publisher, decode_sample, put, status_publisher, unix_time_s, wait_matched, Delivery,
    READERS_WAIT, STATUS_PERIOD,
};
use protocol::{Counters, Keys, Role, VelocityCommand};
use tokio::time::{interval, MissedTickBehavior};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::Session;

use crate::agent::AgentConfig;
use crate::step::{AgentMode, AgentNode};

/// The agent's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AgentClock {
    /// Wall clock, ticking every `tick`.
    Realtime {
        /// Control tick.
        tick: Duration,
    },
    /// Simulated time carried by the commands.
    Lockstep,
}

/// Runs the agent until `shutdown` resolves; the robot is stopped first.
pub async fn run(
    session: &Session,
    keys: &Keys,
    config: AgentConfig,
    clock: AgentClock,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let id = config.robot_id;
    let (mode, delivery, tick) = match clock {
        AgentClock::Realtime { tick } => (AgentMode::Realtime, Delivery::Latest, Some(tick)),
        AgentClock::Lockstep => (AgentMode::Lockstep, Delivery::Every, None),
    };
    let mut node = AgentNode::new(config, mode);
    let actuation = data_publisher(session, keys.actuation(id), delivery).await?;
    let commands = session
        .declare_subscriber(keys.cmd_vel(id))
        .with(RingChannel::new(1))
        .await
        .map_err(|e| anyhow!("subscribe commands: {e}"))?;
    let status = status_publisher(session, keys.node_status(Role::Agent, &id.to_string())).await?;
    if !wait_matched(&actuation, READERS_WAIT).await {
        warn!(robot = id, "nothing listens to the actuation yet");
    }
    let _token = session
        .liveliness()
        .declare_token(keys.alive(Role::Agent, &id.to_string()))
        .await
        .map_err(|e| anyhow!("liveliness: {e}"))?;
    // Lockstep never ticks: the timer is there but disabled below.
    let mut ticker = interval(tick.unwrap_or(Duration::from_secs(3600)));
    ticker.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut status_ticker = interval(STATUS_PERIOD);
    tokio::pin!(shutdown);
    info!(robot = id, "agent up");
    loop {
        let out = tokio::select! {
            _ = &mut shutdown => break,
            sample = commands.recv_async() => {
                let Ok(sample) = sample else { break };
                match decode_sample::<VelocityCommand>(&sample) {
                    Ok(cmd) => node.on_command(&cmd, unix_time_s()),
                    Err(e) => { node.on_invalid(); warn!(robot = id, "dropped command: {e}"); None }
                }
            }
            _ = ticker.tick(), if tick.is_some() => Some(node.on_timer(unix_time_s())),
            _ = status_ticker.tick() => { put(&status, &node.status(false)).await?; None }
        };
        if let Some(a) = out {
            put(&actuation, &a).await?;
        }
    }
    // Stop the robot before anything else.
    let halted = put(&actuation, &node.halt()).await;
    put(&status, &node.status(true)).await?;
    halted?;
    info!(robot = id, "agent down, robot stopped");
    Ok(node.counters())
}
