//! The world node's Zenoh shell (feature `node`): it receives actuation and
//! liveliness, calls [`WorldNode`], and publishes the ground truth and its
//! status. What the world does with messages is all in [`crate::step`].
//!
//! - Lockstep: after publishing frame k the world waits (bounded by
//!   `step_timeout`) while [`WorldNode::awaiting`] says a live agent has not
//!   answered, then steps. A run over processes is reproducible and ends
//!   where the in-process runner ends.
//! - Real time: the world steps on the wall clock (times a speed factor).

use std::future::Future;
use std::time::Duration;

use anyhow::{bail, Result};
use protocol::shell::NodeShell;
use protocol::transport::{
    data_publisher, decode_sample, put, wait_matched, Delivery, ZenohContext,
};
use protocol::{Actuation, Keys, Role};
use tokio::time::{interval, sleep_until, Instant, MissedTickBehavior};
use tracing::{info, warn};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::setup::WorldSetup;
use crate::step::{ActuationOutcome, Clock, WorldNode, WorldReport};

/// How the world keeps time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WorldClock {
    /// Deterministic: wait for every live agent's answer to each frame.
    Lockstep {
        /// Longest wait for the answers to one frame.
        step_timeout: Duration,
    },
    /// Wall clock times `speed`.
    Realtime {
        /// Simulated seconds per wall second.
        speed: f64,
    },
}

type Fifo = Subscriber<FifoChannelHandler<Sample>>;

/// One message of interest to the world, handed to the step.
fn handle(world: &mut WorldNode, keys: &Keys, sample: &Sample, clock: Instant) {
    let key = sample.key_expr().as_str();
    if let Some((role, id)) = keys.alive_of(key) {
        world.on_liveliness(role, id, sample.kind() == SampleKind::Put);
        return;
    }
    let Some(robot) = keys.robot_of(key) else {
        return;
    };
    match decode_sample::<Actuation>(sample) {
        Ok(a) => {
            if world.on_actuation(robot, &a, clock.elapsed().as_secs_f64())
                == ActuationOutcome::Mismatched
            {
                warn!(
                    robot,
                    payload = a.robot_id,
                    "refused actuation naming another robot than its key"
                );
            }
        }
        Err(e) => {
            world.on_invalid();
            warn!("dropped actuation: {e}");
        }
    }
}

/// The next actuation or liveliness sample, or `None` when a channel closed.
async fn next(actuation: &Fifo, alive: &Fifo) -> Option<Sample> {
    tokio::select! {
        s = actuation.recv_async() => s.ok(),
        s = alive.recv_async() => s.ok(),
    }
}

/// Runs the world until it ends (converged or time limit) or `shutdown`
/// resolves.
pub async fn run(
    session: &Session,
    keys: &Keys,
    setup: &WorldSetup,
    clock: WorldClock,
    startup_timeout: Duration,
    shutdown: impl Future<Output = ()>,
) -> Result<WorldReport> {
    let (mode, delivery) = match clock {
        WorldClock::Lockstep { .. } => (Clock::Lockstep, Delivery::Every),
        WorldClock::Realtime { .. } => (Clock::Realtime, Delivery::Latest),
    };
    let mut world = WorldNode::new(setup, mode)?;
    let state_pub = data_publisher(session, keys.world_state(), delivery).await?;
    let mut shell = NodeShell::open(session, keys, Role::World, "0").await?;
    let actuation: Fifo = session
        .declare_subscriber(keys.all_actuation())
        .await
        .zenoh_context("subscribe actuation")?;
    let alive: Fifo = session
        .liveliness()
        .declare_subscriber(format!("{}/alive/**", keys.namespace()))
        .history(true)
        .await
        .zenoh_context("watch liveliness")?;
    shell.declare_alive().await?;
    let epoch = Instant::now();
    tokio::pin!(shutdown);

    // Start-up: every node of the loop must be there.
    let deadline = Instant::now() + startup_timeout;
    while !world.missing_nodes().is_empty() {
        tokio::select! {
            _ = &mut shutdown => bail!("shut down before start"),
            _ = sleep_until(deadline) => bail!("start-up: nodes not alive after {startup_timeout:?}: {}", world.missing_nodes().join(", ")),
            s = next(&actuation, &alive) => match s {
                Some(s) => handle(&mut world, keys, &s, epoch),
                None => bail!("subscriptions closed"),
            },
        }
    }
    if !wait_matched(
        &state_pub,
        deadline.saturating_duration_since(Instant::now()),
    )
    .await
    {
        bail!("start-up: no camera subscribed to the world state");
    }
    info!(robots = world.robots().len(), ?clock, "world running");
    let loop_started = Instant::now();
    let (mut ticker, step_timeout) = match clock {
        WorldClock::Lockstep { step_timeout } => (None, step_timeout),
        WorldClock::Realtime { speed } => {
            let mut t = interval(Duration::from_secs_f64(setup.dt_s / speed));
            t.set_missed_tick_behavior(MissedTickBehavior::Burst);
            (Some(t), Duration::ZERO)
        }
    };
    'run: loop {
        // Real time: wait for the next step, taking messages meanwhile.
        while let Some(t) = ticker.as_mut() {
            tokio::select! {
                _ = &mut shutdown => break 'run,
                _ = t.tick() => break,
                s = next(&actuation, &alive) => match s {
                    Some(s) => handle(&mut world, keys, &s, epoch),
                    None => break 'run,
                },
            }
        }
        if world.finished() {
            break;
        }
        if let Some(state) = world.begin_frame() {
            put(&state_pub, &state).await?;
        }
        // Lockstep: the answers to the frame due now.
        let wait_until = Instant::now() + step_timeout;
        while world.awaiting() {
            tokio::select! {
                _ = &mut shutdown => break 'run,
                _ = sleep_until(wait_until) => {
                    world.on_answer_timeout();
                    warn!(tick = world.awaited_tick(), "lockstep: not every agent answered in time; their robots stop");
                    break;
                }
                s = next(&actuation, &alive) => match s {
                    Some(s) => handle(&mut world, keys, &s, epoch),
                    None => break 'run,
                },
            }
        }
        world.step(epoch.elapsed().as_secs_f64());
    }
    let status = world.status(None, true);
    shell.finish(&status).await?;
    Ok(WorldReport {
        ground_truth: world.ground_truth(),
        status,
        loop_wall_time_s: loop_started.elapsed().as_secs_f64(),
    })
}
