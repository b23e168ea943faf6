//! The agent node's Zenoh shell (feature `node`): its robot's commands in
//! (1-deep ring, latest wins), the wheel speeds out through its [`Output`]:
//! the simulation (published as [`protocol::Actuation`] for the world), or
//! a ROS 2 robot (a `geometry_msgs` Twist or TwistStamped on the robot's
//! topic, through `zenoh-bridge-ros2dds` or to `rmw_zenoh` with its
//! attachment; [`protocol::agent_to_ros2`]; its `nav_msgs/Odometry` read
//! back into its status when asked), always with the async API, so
//! the runtime's workers never block. What the agent does with each
//! command and tick is all in [`crate::step`].
//!
//! The emergency stop: the agent subscribes to `<ns>/estop` first, then
//! asks every latch (`<ns>/estop/latch/**`) and starts latched if any
//! answer is engaged; it answers for its own latch
//! (`<ns>/estop/latch/agent/<id>`). An engaged stop is sent to the robot
//! at once, not at the next tick. With `require_operator` it watches the
//! operator consoles' tokens (`<ns>/alive/operator/console-*`).

use std::future::Future;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use protocol::agent_to_ros2::{
    decode_odometry, encode_twist, encode_twist_stamped, rmw_attachment, Time, Twist,
};
use protocol::keys::CONSOLE_PREFIX;
use protocol::shell::NodeShell;
use protocol::step::{Now, Step};
use protocol::transport::{
    data_publisher, decode_sample, decoded, latched_estop, now_since, put, status_publisher,
    unix_time_s, wait_matched, Delivery, ZenohContext, LATCH_QUERY_WAIT, READERS_WAIT,
};
use protocol::{
    encode, Actuation, AgentDetail, Counters, Keys, NodeDetail, NodeStatus, Role, UnitStatus,
};
use tokio::time::{interval, MissedTickBehavior};
use tracing::{error, info, warn};
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::Publisher;
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

use crate::agent::AgentConfig;
use crate::drive::DiffDrive;
use crate::serial::RobotProfile;
use crate::serial_link::{LinkState, SerialLink};
use crate::step::{AgentInput, AgentNode, Clock};

/// The agent's clock.
#[derive(Debug, Clone, PartialEq)]
pub enum AgentClock {
    /// Wall clock, ticking every `tick`.
    Realtime {
        /// Control tick.
        tick: Duration,
    },
    /// Simulated time carried by the commands (or the units' vectors).
    Lockstep {
        /// Several cameras: the control units that answer every frame;
        /// a frame is answered once each one's view of it came
        /// (`unit/<cam>/status`). Empty: one answer per message.
        units: Vec<String>,
    },
}

/// Where the agent's wheel speeds go.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// The simulated world: [`protocol::Actuation`] on the robot's
    /// `actuation` key.
    Sim,
    /// A ROS 2 robot: the body velocity the wheel speeds make, as a
    /// `geometry_msgs` message on `key` (built by
    /// [`protocol::agent_to_ros2`], outside this project's namespace).
    Ros2 {
        /// The Zenoh key of the robot's topic.
        key: String,
        /// TwistStamped rather than Twist (Jazzy's `diff_drive_controller`).
        stamped: bool,
        /// With rmw_zenoh's attachment on every sample (a robot running
        /// `rmw_zenoh`; without it the bridge's plain samples).
        rmw_zenoh: bool,
        /// The key expression of the robot's `nav_msgs/Odometry`, read
        /// into its status; `None` for none.
        odometry: Option<String>,
    },
    /// A serial lab robot (Khepera III, e-puck) on a port: its text
    /// commands in its units ([`crate::serial`]), each acknowledgement
    /// awaited; while it does not answer the agent's liveliness token is
    /// withdrawn (the controller sees it offline) and the status says why.
    Serial {
        /// The port, e.g. `/dev/ttyUSB0`.
        port: String,
        /// The robot.
        profile: RobotProfile,
        /// The `robot-agent` binary, to run as the port's stop guard
        /// ([`crate::guard`]); `None` for none (then a robot whose agent is
        /// killed keeps driving).
        guard: Option<std::path::PathBuf>,
    },
}

/// How long the agent waits for the robot to acknowledge the final stop.
const STOP_WAIT: Duration = Duration::from_secs(1);

/// The publisher behind an [`Output`].
enum Sink {
    Sim(Publisher<'static>),
    Serial {
        link: SerialLink,
        profile: RobotProfile,
    },
    Ros2 {
        publisher: Publisher<'static>,
        stamped: bool,
        // rmw_zenoh: the last sequence number and the publisher's GID.
        rmw: Option<(i64, [u8; 16])>,
    },
}

impl Sink {
    async fn send(&mut self, a: &Actuation, drive: &DiffDrive) -> Result<()> {
        if let Some(twist) = self.twist_put(a, drive) {
            return twist.await.zenoh_context("put twist");
        }
        match self {
            Sink::Sim(p) => put(p, a).await,
            Sink::Serial { link, profile } => {
                link.send(profile.units(a.wheels));
                Ok(())
            }
            Sink::Ros2 { .. } => unreachable!("put above"),
        }
    }

    /// A ROS 2 robot's put of `a` (with rmw_zenoh's attachment, its
    /// sequence number advanced, when it has one); `None` for another sink.
    fn twist_put(
        &mut self,
        a: &Actuation,
        drive: &DiffDrive,
    ) -> Option<zenoh::pubsub::PublisherPutBuilder<'_>> {
        let Sink::Ros2 {
            publisher,
            stamped,
            rmw,
        } = self
        else {
            return None;
        };
        let (v, w) = drive.body(a.wheels);
        let twist = Twist::planar(v, w);
        let now_ns = (unix_time_s() * 1e9) as i64;
        let bytes = if *stamped {
            encode_twist_stamped(Time::from_unix_ns(now_ns), "", &twist)
        } else {
            encode_twist(&twist)
        };
        let mut put = publisher.put(bytes);
        if let Some((sequence, gid)) = rmw {
            *sequence += 1;
            put = put.attachment(rmw_attachment(*sequence, now_ns, *gid).to_vec());
        }
        Some(put)
    }

    /// The stop at once, from synchronous code (a drop while unwinding):
    /// put without awaiting for the world or a ROS 2 robot, handed to the
    /// serial link's thread for a serial robot.
    fn stop_now(&mut self, a: &Actuation, drive: &DiffDrive) -> Result<()> {
        use zenoh::Wait;
        if let Some(twist) = self.twist_put(a, drive) {
            return twist.wait().zenoh_context("put the stop twist");
        }
        match self {
            Sink::Sim(p) => p.put(encode(a)).wait().zenoh_context("put the stop"),
            // Sent by the link's thread; not awaited (the link's drop then
            // waits for its thread).
            Sink::Serial { link, .. } => link
                .request_stop()
                .map(|_| ())
                .ok_or_else(|| anyhow!("the serial link thread is gone")),
            Sink::Ros2 { .. } => unreachable!("put above"),
        }
    }

    fn publisher(&self) -> Option<&Publisher<'static>> {
        match self {
            Sink::Sim(p) | Sink::Ros2 { publisher: p, .. } => Some(p),
            Sink::Serial { .. } => None,
        }
    }

    /// The final stop: sent, and for a serial robot acknowledged.
    async fn halt(&mut self, a: &Actuation, drive: &DiffDrive) -> Result<()> {
        match self {
            Sink::Serial { link, .. } => {
                let answer = link.request_stop();
                let until = tokio::time::Instant::now() + STOP_WAIT;
                loop {
                    match answer.as_ref().map(|r| r.try_recv()) {
                        Some(Ok(r)) => return r.map_err(|e| anyhow!("stop: {e}")),
                        Some(Err(std::sync::mpsc::TryRecvError::Empty))
                            if tokio::time::Instant::now() < until =>
                        {
                            tokio::time::sleep(Duration::from_millis(2)).await;
                        }
                        _ => return Err(anyhow!("stop: no acknowledgement within {STOP_WAIT:?}")),
                    }
                }
            }
            _ => self.send(a, drive).await,
        }
    }
}

/// What an agent runs with besides its robot's settings.
#[derive(Debug, Clone, Copy, Default)]
pub struct AgentOptions {
    /// Several cameras: the safety filter on its own command
    /// (`--safety`, [`crate::avoid`]).
    pub safety: Option<safety::SafetyConfig>,
    /// A fault to inject (`--inject-panic`, tests only).
    pub inject: Option<InjectedPanic>,
}

/// A fault to inject, for the fault table's tests (`robot-agent
/// --inject-panic ID:N`, hidden): robot `robot`'s task panics once it has
/// received `after_commands` commands, as a bug in its loop would.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedPanic {
    /// The robot whose task panics.
    pub robot: u32,
    /// After this many commands received.
    pub after_commands: u64,
}

impl InjectedPanic {
    /// Panics once `received` commands reach the fault's count.
    fn fire_after(self, received: u64) {
        if received >= self.after_commands {
            panic!(
                "injected (--inject-panic {}:{}) after {received} commands",
                self.robot, self.after_commands
            );
        }
    }
}

/// Runs one agent per `(config, output)` in this process until `shutdown`
/// resolves (a base station: each robot with its own subscriber, watchdog,
/// sequence numbers, liveliness token and status, on one session); every
/// robot is stopped first. One robot's loop that ends on its own (its
/// error, a panic) stops that robot (its final stop, or its sink's drop
/// guard), reports it (its final status names the failure, its liveliness
/// goes) and leaves the others running; the failures are the error once
/// all have ended.
pub async fn run_all(
    session: &Session,
    keys: &Keys,
    robots: Vec<(AgentConfig, Output)>,
    clock: AgentClock,
    options: AgentOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<Vec<Counters>> {
    let (stop, stopped) = tokio::sync::watch::channel(false);
    let mut agents = tokio::task::JoinSet::new();
    let mut task_robot = std::collections::HashMap::new();
    let total = robots.len();
    for (config, output) in robots {
        let id = config.robot_id;
        let (session, keys, mut stopped) = (session.clone(), keys.clone(), stopped.clone());
        let options = AgentOptions {
            inject: options.inject.filter(|p| p.robot == id),
            ..options
        };
        let clock = clock.clone();
        let task = agents.spawn(async move {
            let shutdown = async move {
                let _ = stopped.wait_for(|s| *s).await;
            };
            (
                id,
                run(&session, &keys, config, clock, output, options, shutdown).await,
            )
        });
        task_robot.insert(task.id(), id);
    }
    drop(stopped);
    tokio::pin!(shutdown);
    let mut results = Vec::new();
    let mut failed = Vec::new();
    loop {
        tokio::select! {
            _ = &mut shutdown, if !*stop.borrow() => { let _ = stop.send(true); }
            done = agents.join_next() => match done {
                Some(Ok((id, Ok(counters)))) => results.push((id, counters)),
                Some(Ok((id, Err(e)))) => {
                    error!(robot = id, "the robot's agent ended: {e:#}; its robot was stopped, the others go on");
                    failed.push(format!("robot {id}: {e:#}"));
                }
                Some(Err(e)) => {
                    let id = task_robot.get(&e.id()).copied().unwrap_or_default();
                    let why = match e.try_into_panic() {
                        Ok(panic) => format!("its task panicked: {}", panic_text(&*panic)),
                        Err(e) => format!("its task failed: {e}"),
                    };
                    error!(robot = id, "the robot's agent failed, {why}; its robot was stopped, the others go on");
                    report_failed(session, keys, id, &why).await;
                    failed.push(format!("robot {id}: {why}"));
                }
                None => break,
            },
        }
    }
    if !failed.is_empty() {
        return Err(anyhow!(
            "{} of {total} robots' agents failed (each robot was stopped): {}",
            failed.len(),
            failed.join("; ")
        ));
    }
    results.sort_by_key(|(i, _)| *i);
    Ok(results.into_iter().map(|(_, r)| r).collect())
}

/// A panic's message.
fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".into())
}

/// The final status of a robot whose task is gone (its own went with it).
async fn report_failed(session: &Session, keys: &Keys, id: u32, why: &str) {
    let status = NodeStatus {
        role: Role::Agent,
        id: id.to_string(),
        counters: Counters::default(),
        detail: NodeDetail::Agent(AgentDetail::default()),
        problem: Some(format!("the agent failed ({why}); robot stopped")),
        final_report: true,
    };
    match status_publisher(session, keys.node_status(Role::Agent, &id.to_string())).await {
        Ok(p) => {
            if let Err(e) = put(&p, &status).await {
                warn!(robot = id, "final status: {e}");
            }
        }
        Err(e) => warn!(robot = id, "final status: {e}"),
    }
}

/// A robot's sink that stops the robot when it is dropped without its
/// final stop (its task unwinding from a panic, or dropped): the stop put
/// at once for the world or a ROS 2 robot, the serial link's own stop as
/// its thread ends.
struct Guarded {
    sink: Sink,
    drive: DiffDrive,
    last: Option<Actuation>,
    halted: bool,
}

impl Guarded {
    async fn send(&mut self, a: &Actuation) -> Result<()> {
        self.last = Some(*a);
        self.sink.send(a, &self.drive).await
    }

    async fn halt(&mut self, a: &Actuation) -> Result<()> {
        self.halted = true;
        self.sink.halt(a, &self.drive).await
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        let Some(last) = self.last.filter(|_| !self.halted) else {
            return;
        };
        let stop = Actuation {
            sequence: last.sequence + 1,
            frame: None,
            wheels: protocol::WheelSpeeds::STOP,
            ..last
        };
        match self.sink.stop_now(&stop, &self.drive) {
            Ok(()) => error!(
                robot = stop.robot_id,
                "the agent's loop ended without its final stop: the robot's stop sent"
            ),
            Err(e) => error!(
                robot = stop.robot_id,
                "the agent's loop ended without its final stop, and the stop failed: {e}"
            ),
        }
    }
}

/// Opens the sink of `output` behind its drop guard.
async fn open_sink(
    session: &Session,
    keys: &Keys,
    config: &AgentConfig,
    output: &Output,
    delivery: Delivery,
) -> Result<Guarded> {
    let id = config.robot_id;
    let sink = match output {
        Output::Sim => Sink::Sim(data_publisher(session, keys.actuation(id), delivery).await?),
        Output::Ros2 {
            key,
            stamped,
            rmw_zenoh,
            ..
        } => {
            // A GID of this session's id and the robot: unique per publisher.
            let mut gid = session.zid().to_le_bytes();
            for (g, b) in gid.iter_mut().zip(id.to_le_bytes()) {
                *g ^= b;
            }
            Sink::Ros2 {
                publisher: data_publisher(session, key.clone(), delivery).await?,
                stamped: *stamped,
                rmw: rmw_zenoh.then_some((0, gid)),
            }
        }
        Output::Serial {
            port,
            profile,
            guard,
        } => Sink::Serial {
            link: SerialLink::start(port.clone(), profile.clone(), guard.clone())
                .map_err(|e| anyhow!("serial link thread for {port}: {e}"))?,
            profile: profile.clone(),
        },
    };
    Ok(Guarded {
        sink,
        drive: config.drive,
        last: None,
        halted: false,
    })
}

/// Motion vectors held per robot between two reads of the loop: more than
/// the units that see one robot.
const MOTION_RING: usize = 16;

/// What the agent's loop listens to.
struct Inputs {
    commands: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    motions: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    // Lockstep with several units: their views of each frame, every one.
    views: Option<zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>>,
    estops: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    latch_key: String,
    latch_queries: zenoh::query::Queryable<FifoChannelHandler<Query>>,
    operators: Option<zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>>,
    consoles: std::collections::BTreeSet<String>,
    link: Option<tokio::sync::watch::Receiver<LinkState>>,
    odometry: Option<zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>>,
    ticker: Option<tokio::time::Interval>,
}

/// One thing the loop got.
enum Event {
    /// Shutdown, or a channel closed.
    End,
    /// An input for the step.
    Input(AgentInput),
    /// A query for the latch, to answer.
    Latch(Query),
}

impl Inputs {
    /// The robot's commands (1-deep ring), the units' motion vectors
    /// ([`MOTION_RING`]), the emergency stop (its key
    /// first, then the latches, so that no stop falls between the two),
    /// the latch's queryable, the operator consoles (`require_operator`),
    /// the serial link's state, the robot's odometry (latest wins), and
    /// the real-time control tick.
    async fn open(
        session: &Session,
        keys: &Keys,
        config: &AgentConfig,
        output: &Output,
        sink: &Guarded,
        tick: Option<Duration>,
    ) -> Result<Self> {
        let id = config.robot_id.to_string();
        let commands = session
            .declare_subscriber(keys.cmd_vel(config.robot_id))
            .with(RingChannel::new(1))
            .await
            .zenoh_context("subscribe commands")?;
        // Several cameras' control units: one vector each per frame, so a
        // ring deep enough for every unit's (the step keeps the newest of
        // each).
        let motions = session
            .declare_subscriber(keys.all_unit_motions(config.robot_id))
            .with(RingChannel::new(MOTION_RING))
            .await
            .zenoh_context("subscribe the units' motion vectors")?;
        let estops = session
            .declare_subscriber(keys.estop())
            .await
            .zenoh_context("subscribe the emergency stop")?;
        let latch_key = keys.estop_latch(Role::Agent, &id);
        let latch_queries = session
            .declare_queryable(latch_key.clone())
            .await
            .zenoh_context("queryable of the emergency-stop latch")?;
        let operators = match config.require_operator {
            true => Some(
                session
                    .liveliness()
                    .declare_subscriber(keys.all_alive(Role::Operator))
                    .history(true)
                    .await
                    .zenoh_context("watch the operator consoles")?,
            ),
            false => None,
        };
        let odometry = match output {
            Output::Ros2 {
                odometry: Some(key),
                ..
            } => Some(
                session
                    .declare_subscriber(key.clone())
                    .with(RingChannel::new(1))
                    .await
                    .zenoh_context("subscribe the robot's odometry")?,
            ),
            _ => None,
        };
        let ticker = tick.map(|t| {
            let mut ticker = interval(t);
            ticker.set_missed_tick_behavior(MissedTickBehavior::Skip);
            ticker
        });
        Ok(Self {
            commands,
            motions,
            views: None,
            estops,
            latch_key,
            latch_queries,
            operators,
            consoles: Default::default(),
            link: match &sink.sink {
                Sink::Serial { link, .. } => Some(link.state()),
                _ => None,
            },
            odometry,
            ticker,
        })
    }

    /// The next event.
    async fn next(
        &mut self,
        keys: &Keys,
        shell: &mut NodeShell,
        shutdown: &mut std::pin::Pin<&mut impl Future<Output = ()>>,
    ) -> Event {
        let invalid = AgentInput::Invalid;
        let input = tokio::select! {
            _ = shutdown.as_mut() => return Event::End,
            s = self.commands.recv_async() => match s {
                Ok(s) => decoded(&s, AgentInput::Command, invalid),
                Err(_) => return Event::End,
            },
            s = self.motions.recv_async() => match s {
                Ok(s) => match keys.motion_camera(s.key_expr().as_str()) {
                    Some(camera) => {
                        let camera = camera.to_string();
                        decoded(&s, |motion| AgentInput::Motion { camera, motion }, invalid)
                    }
                    None => invalid(format!("dropped a motion vector on {}", s.key_expr())),
                },
                Err(_) => return Event::End,
            },
            s = async { self.views.as_ref().expect("guarded").recv_async().await }, if self.views.is_some() => match s {
                Ok(s) => match keys.unit_status_camera(s.key_expr().as_str()) {
                    Some(camera) => {
                        let camera = camera.to_string();
                        match decode_sample::<UnitStatus>(&s) {
                            Ok(v) if v.camera_id == camera => AgentInput::UnitView(v),
                            Ok(v) => invalid(format!("dropped a view of camera {} on camera {camera}'s key", v.camera_id)),
                            Err(e) => invalid(format!("dropped UnitStatus: {e}")),
                        }
                    }
                    None => invalid(format!("dropped a unit's view on {}", s.key_expr())),
                },
                Err(_) => return Event::End,
            },
            _ = async { self.ticker.as_mut().expect("guarded").tick().await }, if self.ticker.is_some() => AgentInput::Timer,
            s = self.estops.recv_async() => match s {
                Ok(s) => decoded(&s, AgentInput::EStop, invalid),
                Err(_) => return Event::End,
            },
            q = self.latch_queries.recv_async() => match q {
                Ok(q) => return Event::Latch(q),
                Err(_) => return Event::End,
            },
            s = async { self.operators.as_ref().expect("guarded").recv_async().await }, if self.operators.is_some() => match s {
                Ok(s) => AgentInput::Operator(self.console(keys, &s)),
                Err(_) => return Event::End,
            },
            changed = async { self.link.as_mut().expect("guarded").changed().await }, if self.link.is_some() => {
                let state = match changed {
                    Ok(()) => self.link.as_mut().expect("guarded").borrow_and_update().clone(),
                    Err(_) => {
                        self.link = None;
                        LinkState { problem: Some("the serial link thread ended".into()), ..LinkState::default() }
                    }
                };
                AgentInput::Link { up: state.up, problem: state.problem }
            },
            s = async { self.odometry.as_ref().expect("guarded").recv_async().await }, if self.odometry.is_some() => match s {
                Ok(s) => AgentInput::Odometry(
                    decode_odometry(&s.payload().to_bytes()).map_err(|e| e.to_string()),
                ),
                Err(_) => return Event::End,
            },
            _ = shell.tick() => AgentInput::Status,
        };
        Event::Input(input)
    }

    /// An operator console's token came or went: whether one is alive.
    fn console(&mut self, keys: &Keys, sample: &Sample) -> bool {
        if let Some((Role::Operator, who)) = keys.alive_of(sample.key_expr().as_str()) {
            if who.starts_with(CONSOLE_PREFIX) {
                if sample.kind() == SampleKind::Put {
                    self.consoles.insert(who.to_string());
                } else {
                    self.consoles.remove(who);
                }
            }
        }
        !self.consoles.is_empty()
    }
}

/// The agent's start: latched if a latch answers engaged, the wheel
/// speeds' readers waited for, alive at once unless its robot is behind a
/// link that must answer first.
async fn start(
    session: &Session,
    keys: &Keys,
    node: &mut AgentNode,
    shell: &mut NodeShell,
    sink: &Guarded,
    inputs: &Inputs,
) -> Result<()> {
    let id = node.robot();
    if let Some(stop) = latched_estop(session, keys, LATCH_QUERY_WAIT).await? {
        warn!(robot = id, reason = %stop.reason, "the emergency stop is latched: starting stopped");
        node.on_estop(&stop);
    }
    if let Some(p) = sink.sink.publisher() {
        if !wait_matched(p, READERS_WAIT).await {
            warn!(
                robot = id,
                "nothing listens to the robot's wheel speeds yet"
            );
        }
    }
    if inputs.link.is_some() {
        *node = node.clone().behind_link();
    }
    if node.online() {
        shell.declare_alive().await?;
    }
    Ok(())
}

/// The agent's end, whatever ended its loop (`ended`): the robot's stop
/// (acknowledged, for a serial robot), the liveliness withdrawn, the final
/// status; the loop's error first, then the stop's, then the report's.
async fn halt(
    node: &mut AgentNode,
    sink: &mut Guarded,
    mut shell: NodeShell,
    now: Now,
    ended: Result<()>,
) -> Result<()> {
    let error = ended.as_ref().err().map(|e| format!("{e:#}"));
    let mut out = node.step(now, AgentInput::Halt { error });
    let halted = match out.messages.pop() {
        Some(stop) => sink.halt(&stop).await,
        None => Ok(()),
    };
    shell.withdraw().await;
    let reported = match out.status.take() {
        Some(last) => shell.finish(&last).await,
        None => Ok(()),
    };
    ended?;
    halted?;
    reported
}

/// Runs the agent until `shutdown` resolves; the robot is stopped first.
pub async fn run(
    session: &Session,
    keys: &Keys,
    config: AgentConfig,
    clock: AgentClock,
    output: Output,
    options: AgentOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let AgentOptions { safety, inject } = options;
    let id = config.robot_id;
    let (mode, delivery, tick) = match clock {
        AgentClock::Realtime { tick } => (Clock::Realtime, Delivery::Latest, Some(tick)),
        AgentClock::Lockstep { .. } => (Clock::Lockstep, Delivery::Every, None),
    };
    let units = match &clock {
        AgentClock::Lockstep { units } => units.clone(),
        AgentClock::Realtime { .. } => Vec::new(),
    };
    let mut sink = open_sink(session, keys, &config, &output, delivery).await?;
    let mut inputs = Inputs::open(session, keys, &config, &output, &sink, tick).await?;
    if !units.is_empty() {
        inputs.views = Some(
            session
                .declare_subscriber(keys.all_unit_status())
                .await
                .zenoh_context("subscribe the units' views")?,
        );
    }
    let mut shell = NodeShell::open(session, keys, Role::Agent, &id.to_string()).await?;
    let mut node = AgentNode::new(config, mode).with_lockstep_units(units);
    if let Some(s) = safety {
        node = node.with_safety(s).context("--safety")?;
    }
    start(session, keys, &mut node, &mut shell, &sink, &inputs).await?;
    tokio::pin!(shutdown);
    // The watchdog's clock: monotonic, from the agent's start.
    let origin = std::time::Instant::now();
    let now = move || now_since(origin);
    info!(robot = id, ?output, "agent up");
    // Every way out of the loop, its errors included, goes through the
    // final stop below.
    let ended: Result<()> = async {
        loop {
            let input = match inputs.next(keys, &mut shell, &mut shutdown).await {
                Event::End => return Ok(()),
                Event::Input(i) => i,
                Event::Latch(query) => {
                    let latch = encode(node.latch());
                    if let Err(e) = query.reply(inputs.latch_key.clone(), latch).await {
                        warn!(robot = id, "latch query: {e}");
                    }
                    continue;
                }
            };
            let out = node.step(now(), input);
            for a in &out.messages {
                sink.send(a).await?;
            }
            shell.carry(out).await?;
            if let Some(p) = inject {
                p.fire_after(node.counters().received);
            }
        }
    }
    .await;
    // Stop the robot before anything else.
    halt(&mut node, &mut sink, shell, now(), ended).await?;
    info!(robot = id, "agent down, robot stopped");
    Ok(node.counters())
}
