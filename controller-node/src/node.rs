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

use std::collections::btree_map::Entry;
use std::collections::BTreeMap;
use std::future::Future;

use anyhow::Result;
use protocol::shell::{NodeShell, ShellTick};
use protocol::step::Step;
use protocol::transport::{
    command_publisher, decoded, latched_estop, now_since, put, status_publisher, Delivery,
    ZenohContext, LATCH_QUERY_WAIT, READERS_WAIT,
};
use protocol::{encode, Counters, Keys, RobotId, Role};
use tracing::{info, warn};
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{Query, Queryable};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

pub use crate::step::NodeConfig;
use crate::step::{ControllerInput, ControllerMessage, ControllerNode};

/// Which clock stamps the commands: real time, the system clock (UNIX
/// seconds) at issue; lockstep, the frame's capture time (simulated
/// seconds).
pub use protocol::Clock;

/// How many unanswered frames a lockstep controller keeps (real time keeps
/// one, the newest). A lockstep world sends one frame at a time; a replay
/// with `--fast` sends them all at once and needs them all answered.
pub const LOCKSTEP_BACKLOG: usize = 4096;

/// Where the controller's messages go: each robot's command publisher
/// (declared for a robot not seen before) and the frames' status.
struct Outbox {
    session: Session,
    keys: Keys,
    delivery: Delivery,
    publishers: BTreeMap<RobotId, Publisher<'static>>,
    status: Publisher<'static>,
}

impl Outbox {
    async fn open(
        session: &Session,
        keys: &Keys,
        delivery: Delivery,
        robots: &[RobotId],
    ) -> Result<Self> {
        let mut publishers = BTreeMap::new();
        for &id in robots {
            publishers.insert(
                id,
                command_publisher(session, keys.cmd_vel(id), delivery).await?,
            );
        }
        Ok(Self {
            session: session.clone(),
            keys: keys.clone(),
            delivery,
            publishers,
            status: status_publisher(session, keys.controller_status()).await?,
        })
    }

    async fn publish(&mut self, messages: &[ControllerMessage]) -> Result<()> {
        for m in messages {
            match m {
                ControllerMessage::Command(cmd) => {
                    let publisher = match self.publishers.entry(cmd.robot_id) {
                        Entry::Occupied(e) => e.into_mut(),
                        Entry::Vacant(e) => e.insert(
                            command_publisher(
                                &self.session,
                                self.keys.cmd_vel(cmd.robot_id),
                                self.delivery,
                            )
                            .await?,
                        ),
                    };
                    put(publisher, cmd).await?;
                }
                ControllerMessage::Frame(status) => put(&self.status, status.as_ref()).await?,
            }
        }
        Ok(())
    }
}

/// What the controller's loop listens to.
struct Inputs {
    points: Subscriber<RingChannelHandler<Sample>>,
    target_puts: Subscriber<FifoChannelHandler<Sample>>,
    target_queries: Queryable<FifoChannelHandler<Query>>,
    agents: Subscriber<FifoChannelHandler<Sample>>,
    estops: Subscriber<FifoChannelHandler<Sample>>,
    latch_queries: Queryable<FifoChannelHandler<Query>>,
}

/// One thing the loop got.
enum Event {
    /// Shutdown, or a channel closed.
    End,
    /// An input for the step.
    Input(ControllerInput),
    /// A query for the latch, to answer.
    Latch(Query),
    /// A query for the target, to answer.
    Target(Query),
    /// Time to look whether every agent listens.
    Readers,
    /// Nothing for the step (a liveliness sample of no agent).
    Nothing,
}

impl Inputs {
    /// Image points (`backlog` deep), the target (puts and queries), the
    /// agents' liveliness, the emergency stop and its latch's queryable.
    async fn open(session: &Session, keys: &Keys, backlog: usize) -> Result<Self> {
        Ok(Self {
            points: session
                .declare_subscriber(keys.all_camera_points())
                .with(RingChannel::new(backlog))
                .await
                .zenoh_context("subscribe points")?,
            target_puts: session
                .declare_subscriber(keys.target())
                .await
                .zenoh_context("subscribe target")?,
            target_queries: session
                .declare_queryable(keys.target())
                .await
                .zenoh_context("queryable target")?,
            agents: session
                .liveliness()
                .declare_subscriber(keys.all_alive(Role::Agent))
                .history(true)
                .await
                .zenoh_context("watch agents")?,
            estops: session
                .declare_subscriber(keys.estop())
                .await
                .zenoh_context("subscribe the emergency stop")?,
            latch_queries: session
                .declare_queryable(keys.estop_latch(Role::Controller, "0"))
                .await
                .zenoh_context("queryable of the emergency-stop latch")?,
        })
    }

    /// The next event.
    async fn next(
        &self,
        keys: &Keys,
        shell: &mut NodeShell,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Event {
        use ControllerInput as I;
        tokio::select! {
            _ = shutdown.as_mut() => Event::End,
            s = self.points.recv_async() => input(s, |s| decoded(s, I::Frame, I::Invalid)),
            s = self.target_puts.recv_async() => input(s, |s| decoded(s, I::Target, I::Invalid)),
            s = self.estops.recv_async() => input(s, |s| decoded(s, I::EStop, I::Invalid)),
            q = self.latch_queries.recv_async() => q.map_or(Event::End, Event::Latch),
            q = self.target_queries.recv_async() => q.map_or(Event::End, Event::Target),
            s = self.agents.recv_async() => match s {
                Ok(s) => match keys.alive_of(s.key_expr().as_str()) {
                    Some((Role::Agent, id)) => match id.parse::<RobotId>() {
                        Ok(id) => Event::Input(ControllerInput::Agent { id, alive: s.kind() == SampleKind::Put }),
                        Err(_) => Event::Nothing,
                    },
                    _ => Event::Nothing,
                },
                Err(_) => Event::End,
            },
            tick = shell.tick() => match tick {
                ShellTick::Status => Event::Input(ControllerInput::Status),
                ShellTick::Readers => Event::Readers,
            },
        }
    }
}

/// A received sample as the step's input; a closed channel is the end.
fn input<E>(s: Result<Sample, E>, f: impl FnOnce(&Sample) -> ControllerInput) -> Event {
    match s {
        Ok(s) => Event::Input(f(&s)),
        Err(_) => Event::End,
    }
}

/// Answers a query with `message` on `key`.
async fn answer<M: protocol::Message>(query: Query, key: String, message: &M) {
    if let Err(e) = query.reply(key, encode(message)).await {
        warn!("{} query: {e}", M::NAME);
    }
}

/// What the shell does itself: the latch's and the target's queries
/// answered, the readers looked at (alive once every agent listens).
async fn aside(
    keys: &Keys,
    node: &ControllerNode,
    shell: &mut NodeShell,
    outbox: &Outbox,
    event: Event,
) -> Result<()> {
    match event {
        Event::Latch(q) => answer(q, keys.estop_latch(Role::Controller, "0"), node.latch()).await,
        Event::Target(q) => answer(q, keys.target(), node.target()).await,
        Event::Readers => {
            if let Some(false) = shell.alive_once_matched(outbox.publishers.values()).await? {
                warn!("not every robot's agent listens to its commands; declaring alive anyway");
            }
        }
        Event::End | Event::Input(_) | Event::Nothing => {}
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
    let mut node = ControllerNode::new(config)?.with_clock(clock);
    let inputs = Inputs::open(session, keys, backlog).await?;
    if let Some(stop) = latched_estop(session, keys, LATCH_QUERY_WAIT).await? {
        warn!(reason = %stop.reason, "the emergency stop is latched: every robot is commanded to stop");
        node.on_estop(&stop);
    }
    let mut outbox = Outbox::open(session, keys, delivery, &node.robots()).await?;
    let mut shell = NodeShell::open(session, keys, Role::Controller, "0").await?;
    shell.watch_readers(READERS_WAIT);
    tokio::pin!(shutdown);
    info!(
        namespace = keys.namespace(),
        robots = node.robots().len(),
        "controller up"
    );
    let origin = std::time::Instant::now();
    loop {
        let input = match inputs.next(keys, &mut shell, &mut shutdown).await {
            Event::End => break,
            Event::Input(i) => i,
            other => {
                aside(keys, &node, &mut shell, &outbox, other).await?;
                continue;
            }
        };
        let out = node.step(now_since(origin), input);
        outbox.publish(&out.messages).await?;
        shell.carry(out).await?;
    }
    let mut out = node.step(now_since(origin), ControllerInput::Shutdown);
    if let Err(e) = outbox.publish(&out.messages).await {
        warn!("stops on shutdown: {e}");
    }
    shell
        .finish(&out.status.take().unwrap_or_else(|| node.status(true)))
        .await?;
    info!(counters = ?node.counters(), "controller down");
    Ok(node.counters())
}
