//! The controller node's Zenoh shell (feature `node`): receives image
//! points, targets and agents' liveliness, calls [`ControllerNode`], and
//! publishes commands and status. What the node does with each message is
//! all in [`crate::step`].
//!
//! - Image points arrive through a 1-deep ring in real time (the newest
//!   frame wins) and a deep one in lockstep ([`LOCKSTEP_BACKLOG`] frames),
//!   so that every frame is answered in order even when frames come faster
//!   than they are answered (a replay).
//! - The target is served on `<ns>/target` (queryable) and replaced by a
//!   [`TargetImage`] put there.
//! - The node declares itself alive once every robot's agent listens (or
//!   after `READERS_WAIT`), which is what a lockstep world waits for.
//! - The emergency stop on `<ns>/estop` (subscribed before the latches
//!   are asked, so a controller started while it is latched starts
//!   latched); its own latch answers on `<ns>/estop/latch/controller/0`.
//! - On shutdown, every robot gets a stop.

use std::collections::BTreeMap;
use std::future::Future;

use anyhow::Result;
use protocol::shell::{NodeShell, ShellTick};
use protocol::transport::{
    command_publisher, decode_sample, latched_estop, put, status_publisher, unix_time_s, Delivery,
    ZenohContext, LATCH_QUERY_WAIT, READERS_WAIT,
};
use protocol::{
    encode, Counters, EmergencyStop, ImagePoints, Keys, RobotId, Role, TargetImage, VelocityCommand,
};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::pubsub::Publisher;
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::step::ControllerNode;
pub use crate::step::NodeConfig;

/// Which clock stamps the commands: real time, the system clock (UNIX
/// seconds) at issue; lockstep, the frame's capture time (simulated
/// seconds).
pub use protocol::Clock;

/// How many unanswered frames a lockstep controller keeps (real time keeps
/// one, the newest). A lockstep world sends one frame at a time; a replay
/// with `--fast` sends them all at once and needs them all answered.
pub const LOCKSTEP_BACKLOG: usize = 4096;

/// Commands to their robots' publishers, declaring one for a robot not seen before.
async fn send(
    session: &Session,
    keys: &Keys,
    delivery: Delivery,
    publishers: &mut BTreeMap<RobotId, Publisher<'static>>,
    commands: &[VelocityCommand],
) -> Result<()> {
    for cmd in commands {
        let publisher = match publishers.entry(cmd.robot_id) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                e.insert(command_publisher(session, keys.cmd_vel(cmd.robot_id), delivery).await?)
            }
        };
        put(publisher, cmd).await?;
    }
    Ok(())
}

/// Runs the controller node until `shutdown` resolves.
pub async fn run(
    session: &Session,
    keys: &Keys,
    config: NodeConfig,
    clock: Clock,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let (delivery, backlog) = match clock {
        Clock::Realtime => (Delivery::Latest, 1),
        Clock::Lockstep => (Delivery::Every, LOCKSTEP_BACKLOG),
    };
    let mut node = ControllerNode::new(config)?;
    let points = session
        .declare_subscriber(keys.all_camera_points())
        .with(RingChannel::new(backlog))
        .await
        .zenoh_context("subscribe points")?;
    let target_puts = session
        .declare_subscriber(keys.target())
        .await
        .zenoh_context("subscribe target")?;
    let target_queries = session
        .declare_queryable(keys.target())
        .await
        .zenoh_context("queryable target")?;
    let agents = session
        .liveliness()
        .declare_subscriber(keys.all_alive(Role::Agent))
        .history(true)
        .await
        .zenoh_context("watch agents")?;
    let estops = session
        .declare_subscriber(keys.estop())
        .await
        .zenoh_context("subscribe the emergency stop")?;
    let latch_key = keys.estop_latch(Role::Controller, "0");
    let latch_queries = session
        .declare_queryable(latch_key.clone())
        .await
        .zenoh_context("queryable of the emergency-stop latch")?;
    if let Some(stop) = latched_estop(session, keys, LATCH_QUERY_WAIT).await? {
        warn!(reason = %stop.reason, "the emergency stop is latched: every robot is commanded to stop");
        node.on_estop(&stop);
    }
    let status_pub = status_publisher(session, keys.controller_status()).await?;
    let mut shell = NodeShell::open(session, keys, Role::Controller, "0").await?;
    shell.watch_readers(READERS_WAIT);
    let mut publishers = BTreeMap::new();
    for id in node.robots() {
        publishers.insert(
            id,
            command_publisher(session, keys.cmd_vel(id), delivery).await?,
        );
    }
    tokio::pin!(shutdown);
    info!(
        namespace = keys.namespace(),
        robots = node.robots().len(),
        "controller up"
    );
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            sample = points.recv_async() => {
                let Ok(sample) = sample else { break };
                let frame: ImagePoints = match decode_sample(&sample) {
                    Ok(f) => f,
                    Err(e) => { node.on_invalid(); warn!("dropped image points: {e}"); continue; }
                };
                let stamp = match clock {
                    Clock::Realtime => unix_time_s(),
                    Clock::Lockstep => frame.capture_time_s,
                };
                let (commands, status) = node.on_frame(&frame, stamp);
                send(session, keys, delivery, &mut publishers, &commands).await?;
                put(&status_pub, &status).await?;
            }
            sample = target_puts.recv_async() => {
                let Ok(sample) = sample else { break };
                match decode_sample::<TargetImage>(&sample) {
                    Ok(t) => match node.on_target(t) {
                        Ok(()) => info!("target replaced"),
                        Err(e) => warn!("refused new target: {e}"),
                    },
                    Err(e) => { node.on_invalid(); warn!("dropped target message: {e}"); }
                }
            }
            sample = estops.recv_async() => {
                let Ok(sample) = sample else { break };
                match decode_sample::<EmergencyStop>(&sample) {
                    Ok(stop) => {
                        if stop.engaged {
                            warn!(reason = %stop.reason, "emergency stop: every robot is commanded to stop");
                        }
                        if stop.engaged && clock == Clock::Realtime {
                            // At once, not at the next frame (lockstep
                            // answers frames only).
                            let stops = node.stop_all(unix_time_s());
                            send(session, keys, delivery, &mut publishers, &stops).await?;
                        }
                        if !stop.engaged {
                            info!(reason = %stop.reason, "emergency stop released");
                        }
                        node.on_estop(&stop);
                    }
                    Err(e) => { node.on_invalid(); warn!("dropped emergency-stop message: {e}"); }
                }
            }
            query = latch_queries.recv_async() => {
                let Ok(query) = query else { break };
                if let Err(e) = query.reply(latch_key.clone(), encode(node.latch())).await {
                    warn!("latch query: {e}");
                }
            }
            query = target_queries.recv_async() => {
                let Ok(query) = query else { break };
                if let Err(e) = query.reply(keys.target(), encode(node.target())).await {
                    warn!("target query: {e}");
                }
            }
            sample = agents.recv_async() => {
                let Ok(sample) = sample else { break };
                if let Some((Role::Agent, id)) = keys.alive_of(sample.key_expr().as_str()) {
                    if let Ok(id) = id.parse::<RobotId>() {
                        let alive = sample.kind() == SampleKind::Put;
                        if !alive { warn!(robot = id, "agent went offline"); }
                        node.on_agent(id, alive);
                    }
                }
            }
            tick = shell.tick() => match tick {
                ShellTick::Status => shell.report(&node.status(false)).await?,
                ShellTick::Readers => {
                    if let Some(false) = shell.alive_once_matched(publishers.values()).await? {
                        warn!("not every robot's agent listens to its commands; declaring alive anyway");
                    }
                }
            },
        }
    }
    let stops = node.stop_all(unix_time_s());
    if let Err(e) = send(session, keys, delivery, &mut publishers, &stops).await {
        warn!("stops on shutdown: {e}");
    }
    shell.finish(&node.status(true)).await?;
    info!(counters = ?node.counters(), "controller down");
    Ok(node.counters())
}
