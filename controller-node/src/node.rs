//! The controller node: image points and the target in, velocity commands
//! and status out, over Zenoh. The control law is [`crate::control`]; this
//! module only moves messages.
//!
//! - Subscribes to every camera's points: in real time through a 1-deep
//!   ring (the newest frame wins), in lockstep through a deep one
//!   ([`LOCKSTEP_BACKLOG`] frames), so that every frame is answered in order
//!   even when frames come faster than they are answered (a replay).
//! - Serves the current target on `<ns>/target` (queryable) and replaces it
//!   when a [`TargetImage`] is put there.
//! - Watches the agents' liveliness: a robot whose agent was alive and is
//!   gone is reported offline and left out of the formation.
//! - Publishes one command per target robot per frame, then a status.
//! - On shutdown, sends every robot a stop.

use std::collections::{HashMap, HashSet};
use std::future::Future;

use anyhow::{anyhow, Result};
use protocol::transport::{
    command_publisher, decode_sample, put, status_publisher, unix_time_s, wait_matched, Delivery,
    READERS_WAIT, STATUS_PERIOD,
};
use protocol::{
    encode, ControllerStatus, Counters, ImagePoints, Keys, NodeStatus, RobotId, RobotStatus, Role,
    TargetImage, VelocityCommand,
};
use tokio::time::interval;
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::pubsub::Publisher;
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::config::ControllerSettings;
use crate::control::{CommandStatus, FormationController, Target};
use crate::rectify::{RectangleLayout, RectificationMode};

/// Which clock stamps the commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandClock {
    /// The system clock (UNIX seconds) at issue.
    Realtime,
    /// The frame's capture time (simulated seconds, lockstep).
    Lockstep,
}

/// The node's configuration.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    /// Validated controller settings.
    pub settings: ControllerSettings,
    /// The initial target.
    pub target: TargetImage,
    /// How long a command stays valid, seconds.
    pub command_valid_s: f64,
    /// Which clock stamps the commands.
    pub clock: CommandClock,
}

fn status_code(s: CommandStatus) -> u8 {
    match s {
        CommandStatus::Active => 0,
        CommandStatus::Missing => 1,
        CommandStatus::NoHeading => 2,
        CommandStatus::OffFloor => 3,
        CommandStatus::Halted => 4,
        CommandStatus::Offline => 5,
    }
}

/// The rectification a target message asks for (its layout, or the configured one).
fn mode_for(target: &TargetImage, settings: &ControllerSettings) -> RectificationMode {
    match (target.layout, settings.rectification) {
        (Some(l), RectificationMode::Rectangle { method, .. }) => {
            let layout = match l.size_m {
                Some([w, h]) => RectangleLayout {
                    ids: l.ids,
                    width: w,
                    height: h,
                },
                None => RectangleLayout::with_aspect_ratio(l.ids, l.aspect_ratio),
            };
            RectificationMode::Rectangle { layout, method }
        }
        (_, mode) => mode,
    }
}

/// How many unanswered frames a lockstep controller keeps (real time keeps
/// one, the newest). A lockstep world sends one frame at a time; a replay
/// with `--fast` sends them all at once and needs them all answered.
pub const LOCKSTEP_BACKLOG: usize = 4096;

/// Runs the controller node until `shutdown` resolves.
pub async fn run(
    session: &Session,
    keys: &Keys,
    config: NodeConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let delivery = match config.clock {
        CommandClock::Realtime => Delivery::Latest,
        CommandClock::Lockstep => Delivery::Every,
    };
    let mut current_target = config.target.clone();
    let mode = mode_for(&current_target, &config.settings);
    let target =
        Target::new(&current_target.observations, &mode).map_err(|e| anyhow!("target: {e}"))?;
    let mut controller = FormationController::new(config.settings.control, mode, target);

    let backlog = match delivery {
        Delivery::Latest => 1,
        Delivery::Every => LOCKSTEP_BACKLOG,
    };
    let points = session
        .declare_subscriber(keys.all_camera_points())
        .with(RingChannel::new(backlog))
        .await
        .map_err(|e| anyhow!("subscribe points: {e}"))?;
    let target_puts = session
        .declare_subscriber(keys.target())
        .await
        .map_err(|e| anyhow!("subscribe target: {e}"))?;
    let target_queries = session
        .declare_queryable(keys.target())
        .await
        .map_err(|e| anyhow!("queryable target: {e}"))?;
    let agents = session
        .liveliness()
        .declare_subscriber(keys.all_alive(Role::Agent))
        .history(true)
        .await
        .map_err(|e| anyhow!("watch agents: {e}"))?;
    let status_pub = status_publisher(session, keys.controller_status()).await?;
    let node_pub = status_publisher(session, keys.node_status(Role::Controller, "0")).await?;
    // One command publisher per target robot; alive only once each reaches
    // its agent (bounded: agents may come later).
    let mut publishers: HashMap<RobotId, Publisher<'static>> = HashMap::new();
    for r in controller.target().robots() {
        publishers.insert(
            r.id,
            command_publisher(session, keys.cmd_vel(r.id), delivery).await?,
        );
    }
    // The node works from the start; it declares itself alive once every
    // robot's agent listens (or after READERS_WAIT), which is what a
    // lockstep world waits for.
    let ready_by = tokio::time::Instant::now() + READERS_WAIT;
    let mut token = None;
    let mut ready_check = interval(std::time::Duration::from_millis(20));

    let mut sequence: HashMap<RobotId, u64> = HashMap::new();
    let mut seen_alive: HashSet<RobotId> = HashSet::new();
    let mut offline: Vec<RobotId> = Vec::new();
    let mut counters = Counters::default();
    let mut problem: Option<String> = None;
    let mut ticker = interval(STATUS_PERIOD);
    tokio::pin!(shutdown);
    info!(
        namespace = keys.namespace(),
        robots = controller.target().robots().len(),
        "controller up"
    );

    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            sample = points.recv_async() => {
                let Ok(sample) = sample else { break };
                counters.received += 1;
                let frame: ImagePoints = match decode_sample(&sample) {
                    Ok(f) => f,
                    Err(e) => {
                        counters.invalid += 1;
                        warn!("dropped image points: {e}");
                        continue;
                    }
                };
                let result = controller.update(&frame.observations);
                let error = result.as_ref().err().map(|e| e.to_string());
                if let Some(e) = &error {
                    problem = Some(e.clone());
                }
                let out = controller.output();
                let stamp = match config.clock {
                    CommandClock::Realtime => unix_time_s(),
                    CommandClock::Lockstep => frame.capture_time_s,
                };
                let mut robots = Vec::with_capacity(out.commands.len());
                for c in &out.commands {
                    let seq = sequence.entry(c.id).or_insert(0);
                    *seq += 1;
                    let cmd = VelocityCommand {
                        robot_id: c.id,
                        sequence: *seq,
                        frame: frame.frame,
                        stamp_s: stamp,
                        valid_for_s: config.command_valid_s,
                        linear_mps: c.linear,
                        angular_radps: c.angular,
                    };
                    if let std::collections::hash_map::Entry::Vacant(e) = publishers.entry(c.id) {
                        e.insert(command_publisher(session, keys.cmd_vel(c.id), delivery).await?);
                    }
                    if let Some(p) = publishers.get(&c.id) {
                        put(p, &cmd).await?;
                        counters.sent += 1;
                    }
                    robots.push(RobotStatus {
                        id: c.id,
                        status: status_code(c.status),
                        linear_mps: c.linear,
                        angular_radps: c.angular,
                        rho: c.rho.is_finite().then_some(c.rho),
                        alpha: c.alpha.is_finite().then_some(c.alpha),
                    });
                }
                let h = out.homography;
                let status = ControllerStatus {
                    frame: frame.frame,
                    capture_time_s: frame.capture_time_s,
                    step: if h.is_some() { out.step.map_or(0, |s| s.number()) } else { 0 },
                    homography: h.map(|h| [h.h.h11, h.h.h12, h.h.h13, h.h.h23]),
                    target_homography: out.target_homography.map(|t| [t.h11, t.h12, t.h13, t.h23]),
                    scale: h.map(|h| h.scale),
                    rotation: h.map(|h| h.rotation),
                    formation_error_percent: out.formation_error_percent.is_finite().then_some(out.formation_error_percent),
                    missing: out.commands.iter().filter(|c| c.status == CommandStatus::Missing).map(|c| c.id).collect(),
                    unknown: out.unknown.clone(),
                    offline: offline.clone(),
                    robots,
                    error,
                    counters,
                };
                put(&status_pub, &status).await?;
            }
            sample = target_puts.recv_async() => {
                let Ok(sample) = sample else { break };
                counters.received += 1;
                match decode_sample::<TargetImage>(&sample) {
                    Ok(t) => {
                        let mode = mode_for(&t, &config.settings);
                        match Target::new(&t.observations, &mode) {
                            Ok(target) => {
                                controller = FormationController::new(config.settings.control, mode, target);
                                controller.set_offline(&offline);
                                current_target = t;
                                info!("target replaced");
                            }
                            Err(e) => {
                                counters.dropped += 1;
                                warn!("refused new target: {e}");
                                problem = Some(format!("refused new target: {e}"));
                            }
                        }
                    }
                    Err(e) => {
                        counters.invalid += 1;
                        warn!("dropped target message: {e}");
                    }
                }
            }
            query = target_queries.recv_async() => {
                let Ok(query) = query else { break };
                if let Err(e) = query.reply(keys.target(), encode(&current_target)).await {
                    warn!("target query: {e}");
                }
            }
            sample = agents.recv_async() => {
                let Ok(sample) = sample else { break };
                let Ok(id) = protocol::Keys::last_chunk(sample.key_expr().as_str()).parse::<RobotId>() else { continue };
                match sample.kind() {
                    SampleKind::Put => {
                        seen_alive.insert(id);
                        offline.retain(|&o| o != id);
                    }
                    SampleKind::Delete => {
                        if seen_alive.contains(&id) && !offline.contains(&id) {
                            warn!(robot = id, "agent went offline");
                            offline.push(id);
                        }
                    }
                }
                controller.set_offline(&offline);
            }
            _ = ready_check.tick(), if token.is_none() => {
                let mut all = true;
                for p in publishers.values() {
                    all &= wait_matched(p, std::time::Duration::ZERO).await;
                }
                if all || tokio::time::Instant::now() >= ready_by {
                    if !all {
                        warn!("not every robot's agent listens to its commands; declaring alive anyway");
                    }
                    token = Some(
                        session
                            .liveliness()
                            .declare_token(keys.alive(Role::Controller, "0"))
                            .await
                            .map_err(|e| anyhow!("liveliness: {e}"))?,
                    );
                }
            }
            _ = ticker.tick() => {
                let report = node_status(counters, &offline, problem.clone(), false);
                put(&node_pub, &report).await?;
            }
        }
    }
    // Stop every robot before leaving.
    for (id, p) in &publishers {
        let seq = sequence.entry(*id).or_insert(0);
        *seq += 1;
        let stop = VelocityCommand {
            robot_id: *id,
            sequence: *seq,
            frame: u64::MAX,
            stamp_s: unix_time_s(),
            valid_for_s: config.command_valid_s,
            linear_mps: 0.0,
            angular_radps: 0.0,
        };
        if put(p, &stop).await.is_ok() {
            counters.sent += 1;
        }
    }
    put(&node_pub, &node_status(counters, &offline, problem, true)).await?;
    info!(?counters, "controller down");
    Ok(counters)
}

fn node_status(
    counters: Counters,
    offline: &[RobotId],
    problem: Option<String>,
    final_report: bool,
) -> NodeStatus {
    NodeStatus {
        role: Role::Controller.as_str().into(),
        id: "0".into(),
        counters,
        extra: vec![("offline_agents".into(), offline.len() as u64)],
        problem,
        final_report,
    }
}
