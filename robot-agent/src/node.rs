//! The agent node: its robot's commands in (1-deep ring, latest wins), the
//! driver out. With the simulation driver, wheel speeds are published as
//! [`Actuation`] for the world. The safety logic is [`crate::agent`].
//!
//! Real time: the agent ticks on its own timer, so the watchdog stops the
//! robot when commands stop coming. Lockstep: time advances only through
//! commands (their stamps are simulated time), and every command is answered
//! with one actuation naming its frame, which the world waits for.

use std::future::Future;
use std::time::Duration;

use anyhow::{anyhow, Result};
use protocol::transport::{
    data_publisher, decode_sample, put, status_publisher, unix_time_s, wait_matched, Delivery,
    READERS_WAIT, STATUS_PERIOD,
};
use protocol::{encode, Actuation, Counters, Keys, NodeStatus, Role, VelocityCommand, WheelSpeeds};
use tokio::time::{interval, MissedTickBehavior};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::pubsub::Publisher;
use zenoh::{Session, Wait};

use crate::agent::{Agent, AgentConfig};
use crate::driver::{DriverError, RobotDriver};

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

/// A simulated robot's driver over Zenoh: publishes actuation.
pub struct ActuationDriver {
    publisher: Publisher<'static>,
    robot: protocol::RobotId,
    sequence: u64,
    frame: Option<u64>,
    sent: u64,
}

impl ActuationDriver {
    /// A driver publishing on `<ns>/robot/<id>/actuation`.
    pub async fn new(
        session: &Session,
        keys: &Keys,
        robot: protocol::RobotId,
        delivery: Delivery,
    ) -> Result<Self> {
        let publisher = data_publisher(session, keys.actuation(robot), delivery).await?;
        Ok(Self {
            publisher,
            robot,
            sequence: 0,
            frame: None,
            sent: 0,
        })
    }
}

impl RobotDriver for ActuationDriver {
    fn apply(&mut self, wheels: WheelSpeeds) -> Result<(), DriverError> {
        self.sequence += 1;
        let msg = Actuation {
            robot_id: self.robot,
            sequence: self.sequence,
            frame: self.frame,
            wheels,
        };
        // A synchronous put: the driver trait is synchronous (real drivers
        // write to a serial port or a socket); an express put does not block.
        self.publisher
            .put(encode(&msg))
            .wait()
            .map_err(|e| DriverError::Link {
                robot: self.robot,
                reason: e.to_string(),
            })?;
        self.sent += 1;
        Ok(())
    }
}

fn report(
    agent: &Agent,
    counters: Counters,
    problem: Option<String>,
    final_report: bool,
) -> NodeStatus {
    let c = agent.counters();
    NodeStatus {
        role: Role::Agent.as_str().into(),
        id: agent.config().robot_id.to_string(),
        counters,
        extra: vec![
            ("accepted".into(), c.accepted),
            ("stale".into(), c.stale),
            ("out_of_order".into(), c.out_of_order),
            ("invalid".into(), c.invalid),
            ("wrong_robot".into(), c.wrong_robot),
            ("watchdog_stops".into(), c.watchdog_stops),
        ],
        problem,
        final_report,
    }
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
    let mut agent = Agent::new(config);
    let delivery = match clock {
        AgentClock::Realtime { .. } => Delivery::Latest,
        AgentClock::Lockstep => Delivery::Every,
    };
    let mut driver = ActuationDriver::new(session, keys, id, delivery).await?;
    let commands = session
        .declare_subscriber(keys.cmd_vel(id))
        .with(RingChannel::new(1))
        .await
        .map_err(|e| anyhow!("subscribe commands: {e}"))?;
    let status = status_publisher(session, keys.node_status(Role::Agent, &id.to_string())).await?;
    if !wait_matched(&driver.publisher, READERS_WAIT).await {
        warn!(robot = id, "nothing listens to the actuation yet");
    }
    let _token = session
        .liveliness()
        .declare_token(keys.alive(Role::Agent, &id.to_string()))
        .await
        .map_err(|e| anyhow!("liveliness: {e}"))?;
    let mut counters = Counters::default();
    let mut problem = None;
    let tick_period = match clock {
        AgentClock::Realtime { tick } => tick,
        AgentClock::Lockstep => Duration::from_secs(3600),
    };
    let mut ticker = interval(tick_period);
    ticker.set_missed_tick_behavior(MissedTickBehavior::Skip);
    let mut status_ticker = interval(STATUS_PERIOD);
    tokio::pin!(shutdown);
    info!(robot = id, "agent up");
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            sample = commands.recv_async() => {
                let Ok(sample) = sample else { break };
                counters.received += 1;
                let cmd: VelocityCommand = match decode_sample(&sample) {
                    Ok(c) => c,
                    Err(e) => {
                        counters.invalid += 1;
                        warn!(robot = id, "dropped command: {e}");
                        continue;
                    }
                };
                let now = match clock {
                    AgentClock::Realtime { .. } => unix_time_s(),
                    AgentClock::Lockstep => cmd.stamp_s,
                };
                if let Err(r) = agent.on_command(&cmd, now) {
                    counters.dropped += 1;
                    problem = Some(r.to_string());
                }
                if clock == AgentClock::Lockstep {
                    driver.frame = Some(cmd.frame);
                    agent.drive(now, &mut driver)?;
                }
            }
            _ = ticker.tick(), if clock != AgentClock::Lockstep => {
                agent.drive(unix_time_s(), &mut driver)?;
            }
            _ = status_ticker.tick() => {
                counters.sent = driver.sent;
                put(&status, &report(&agent, counters, problem.clone(), false)).await?;
            }
        }
    }
    // Stop the robot before anything else.
    driver.frame = None;
    let halted = agent.halt(&mut driver);
    counters.sent = driver.sent;
    put(&status, &report(&agent, counters, problem, true)).await?;
    halted?;
    info!(robot = id, "agent down, robot stopped");
    Ok(counters)
}
