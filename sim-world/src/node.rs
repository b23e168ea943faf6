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
use protocol::step::{Now, Step};
use protocol::transport::{data_publisher, decoded, put, wait_matched, Delivery, ZenohContext};
use protocol::{Keys, Role};
use tokio::time::{interval, sleep_until, Instant, MissedTickBehavior};
use tracing::{info, warn};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::setup::WorldSetup;
use crate::step::{Advance, Clock, WorldInput, WorldNode, WorldReport};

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

/// One message of interest to the world, as the step's input.
fn input(keys: &Keys, sample: &Sample) -> Option<WorldInput> {
    let key = sample.key_expr().as_str();
    if let Some((role, id)) = keys.alive_of(key) {
        let alive = sample.kind() == SampleKind::Put;
        let id = id.to_string();
        return Some(WorldInput::Liveliness { role, id, alive });
    }
    let robot = keys.robot_of(key)?;
    Some(decoded(
        sample,
        |actuation| WorldInput::Actuation { robot, actuation },
        WorldInput::Invalid,
    ))
}

/// What the world listens to: the agents' wheel speeds and every node's
/// liveliness.
struct Inputs {
    actuation: Fifo,
    alive: Fifo,
    epoch: Instant,
}

/// What waiting for messages ended with.
enum Waited {
    /// A message was taken.
    Took,
    /// The wait's time is up.
    Timeout,
    /// Shutdown, or a channel closed.
    End,
}

impl Inputs {
    async fn open(session: &Session, keys: &Keys) -> Result<Self> {
        Ok(Self {
            actuation: session
                .declare_subscriber(keys.all_actuation())
                .await
                .zenoh_context("subscribe actuation")?,
            alive: session
                .liveliness()
                .declare_subscriber(format!("{}/alive/**", keys.namespace()))
                .history(true)
                .await
                .zenoh_context("watch liveliness")?,
            epoch: Instant::now(),
        })
    }

    /// The world's clock for the step (seconds since the world opened).
    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    /// Takes one message into the world, or waits until `until` / a tick
    /// of `ticker` (whichever is given) or the shutdown.
    async fn take(
        &self,
        keys: &Keys,
        world: &mut WorldNode,
        until: impl Future<Output = ()>,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Waited {
        let sample = tokio::select! {
            _ = shutdown.as_mut() => return Waited::End,
            _ = until => return Waited::Timeout,
            s = self.actuation.recv_async() => s,
            s = self.alive.recv_async() => s,
        };
        let Ok(sample) = sample else {
            return Waited::End;
        };
        if let Some(i) = input(keys, &sample) {
            for line in world.step(Now::same(self.now_s()), i).log {
                warn!("{}", line.text);
            }
        }
        Waited::Took
    }
}

/// Start-up: every node of the loop alive and a camera subscribed, by
/// `startup_timeout`.
async fn start(
    keys: &Keys,
    world: &mut WorldNode,
    inputs: &Inputs,
    state_pub: &Publisher<'static>,
    startup_timeout: Duration,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> Result<()> {
    let deadline = Instant::now() + startup_timeout;
    while !world.missing_nodes().is_empty() {
        match inputs
            .take(keys, world, sleep_until(deadline), shutdown)
            .await
        {
            Waited::Took => {}
            Waited::End => bail!("shut down before start"),
            Waited::Timeout => bail!(
                "start-up: nodes not alive after {startup_timeout:?}: {}",
                world.missing_nodes().join(", ")
            ),
        }
    }
    if !wait_matched(
        state_pub,
        deadline.saturating_duration_since(Instant::now()),
    )
    .await
    {
        bail!("start-up: no camera subscribed to the world state");
    }
    Ok(())
}

/// The world's loop until it ends or `shutdown` resolves: in real time a
/// step per tick (taking messages meanwhile), in lockstep as fast as the
/// answers come; each step through the one tick driver.
async fn drive(
    keys: &Keys,
    world: &mut WorldNode,
    inputs: &Inputs,
    state_pub: &Publisher<'static>,
    clock: WorldClock,
    dt_s: f64,
    shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
) -> Result<()> {
    let (mut ticker, step_timeout) = match clock {
        WorldClock::Lockstep { step_timeout } => (None, step_timeout),
        WorldClock::Realtime { speed } => {
            let mut t = interval(Duration::from_secs_f64(dt_s / speed));
            t.set_missed_tick_behavior(MissedTickBehavior::Burst);
            (Some(t), Duration::ZERO)
        }
    };
    let mut answers_by = Instant::now();
    loop {
        // Real time: wait for the next step, taking messages meanwhile.
        while let Some(t) = ticker.as_mut() {
            let tick = async {
                t.tick().await;
            };
            match inputs.take(keys, world, tick, shutdown).await {
                Waited::Took => {}
                Waited::Timeout => break,
                Waited::End => return Ok(()),
            }
        }
        // The one tick driver: the frame, its answers, the step.
        loop {
            match world.advance(inputs.now_s()) {
                Advance::Finished => return Ok(()),
                Advance::Frame(state) => {
                    put(state_pub, state.as_ref()).await?;
                    answers_by = Instant::now() + step_timeout;
                }
                Advance::Await => match inputs
                    .take(keys, world, sleep_until(answers_by), shutdown)
                    .await
                {
                    Waited::Took => {}
                    Waited::Timeout => {
                        world.on_answer_timeout();
                        warn!(
                            tick = world.awaited_tick(),
                            "lockstep: not every agent answered in time; their robots stop"
                        );
                    }
                    Waited::End => return Ok(()),
                },
                Advance::Stepped => break,
            }
        }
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
    let inputs = Inputs::open(session, keys).await?;
    shell.declare_alive().await?;
    tokio::pin!(shutdown);
    start(
        keys,
        &mut world,
        &inputs,
        &state_pub,
        startup_timeout,
        &mut shutdown,
    )
    .await?;
    info!(robots = world.robots().len(), ?clock, "world running");
    let loop_started = Instant::now();
    drive(
        keys,
        &mut world,
        &inputs,
        &state_pub,
        clock,
        setup.dt_s,
        &mut shutdown,
    )
    .await?;
    let status = world.status(None, true);
    shell.finish(&status).await?;
    Ok(WorldReport {
        ground_truth: world.ground_truth(),
        status,
        loop_wall_time_s: loop_started.elapsed().as_secs_f64(),
    })
}
