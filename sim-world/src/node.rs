//! The world node: the simulation over Zenoh. It publishes the ground truth
//! once per camera frame (the virtual camera turns it into image points) and
//! applies the agents' actuation.
//!
//! - Lockstep: after publishing frame k the world waits until every live
//!   agent has answered frame k (bounded: `step_timeout`), then integrates up
//!   to the next frame. A run over processes is then reproducible and goes
//!   as fast as the machine allows; it matches `sim-world run-local` for a
//!   scenario without camera latency.
//! - Real time: the world steps on the wall clock (times a speed factor) with
//!   the latest actuation of each robot; an actuation older than
//!   `ACTUATION_TIMEOUT` counts as a stop (the robot's own link watchdog).

use std::collections::{HashMap, HashSet};
use std::future::Future;
use std::time::Duration;

use anyhow::{anyhow, bail, Result};
use protocol::transport::{
    data_publisher, decode_sample, put, status_publisher, wait_matched, Delivery,
};
use protocol::{Actuation, Counters, Keys, NodeStatus, RobotId, Role, WheelSpeeds};
use tokio::time::{interval, sleep_until, Instant, MissedTickBehavior};
use tracing::{info, warn};
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::runner::Summary;
use crate::scenario::Scenario;
use crate::simulation::Simulation;

/// In real time, an actuation older than this is treated as a stop.
pub const ACTUATION_TIMEOUT: Duration = Duration::from_millis(500);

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

/// What the world node reports at the end.
#[derive(Debug, Clone)]
pub struct WorldReport {
    /// The run's summary (controller and agent counts are the launcher's to fill).
    pub summary: Summary,
    /// Frames published.
    pub frames: u64,
    /// Lockstep frames whose answers did not all arrive in time.
    pub lockstep_timeouts: u64,
    /// Message counters.
    pub counters: Counters,
    /// Wall time from the first frame to the end (start-up excluded), seconds.
    pub loop_wall_time_s: f64,
}

struct Liveliness {
    agents: HashSet<RobotId>,
    camera: bool,
    controller: bool,
}

impl Liveliness {
    fn update(&mut self, keys: &Keys, key: &str, alive: bool) {
        let rest = key
            .strip_prefix(keys.namespace())
            .and_then(|k| k.strip_prefix("/alive/"))
            .unwrap_or("");
        let mut parts = rest.split('/');
        match (parts.next(), parts.next()) {
            (Some("agent"), Some(id)) => {
                if let Ok(id) = id.parse() {
                    if alive {
                        self.agents.insert(id);
                    } else {
                        self.agents.remove(&id);
                    }
                }
            }
            (Some("camera"), Some(_)) => self.camera = alive,
            (Some("controller"), Some(_)) => self.controller = alive,
            _ => {}
        }
    }
}

/// Runs the scenario's world until it ends (converged or time limit) or
/// `shutdown` resolves.
pub async fn run(
    session: &Session,
    keys: &Keys,
    scenario: &Scenario,
    clock: WorldClock,
    startup_timeout: Duration,
    shutdown: impl Future<Output = ()>,
) -> Result<WorldReport> {
    let mut sim = Simulation::new(scenario)?;
    let robots: Vec<RobotId> = sim.poses().iter().map(|p| p.id).collect();
    let delivery = match clock {
        WorldClock::Lockstep { .. } => Delivery::Every,
        WorldClock::Realtime { .. } => Delivery::Latest,
    };
    let state_pub = data_publisher(session, keys.world_state(), delivery).await?;
    let status_pub = status_publisher(session, keys.node_status(Role::World, "0")).await?;
    let actuation = session
        .declare_subscriber(keys.all_actuation())
        .await
        .map_err(|e| anyhow!("subscribe actuation: {e}"))?;
    let alive = session
        .liveliness()
        .declare_subscriber(format!("{}/alive/**", keys.namespace()))
        .history(true)
        .await
        .map_err(|e| anyhow!("watch liveliness: {e}"))?;
    let _token = session
        .liveliness()
        .declare_token(keys.alive(Role::World, "0"))
        .await
        .map_err(|e| anyhow!("liveliness: {e}"))?;
    let mut live = Liveliness {
        agents: HashSet::new(),
        camera: false,
        controller: false,
    };
    let mut counters = Counters::default();
    tokio::pin!(shutdown);

    // Start-up: every node of the loop must be there.
    let deadline = Instant::now() + startup_timeout;
    while !(live.camera && live.controller && robots.iter().all(|r| live.agents.contains(r))) {
        tokio::select! {
            _ = &mut shutdown => bail!("shut down before start"),
            _ = sleep_until(deadline) => {
                let missing: Vec<String> = robots.iter().filter(|r| !live.agents.contains(r)).map(|r| format!("agent {r}")).collect();
                bail!(
                    "start-up: nodes not alive after {:?}: {}{}{}",
                    startup_timeout,
                    if live.camera { "" } else { "camera " },
                    if live.controller { "" } else { "controller " },
                    missing.join(" ")
                );
            }
            s = alive.recv_async() => {
                let s = s.map_err(|e| anyhow!("liveliness: {e}"))?;
                live.update(keys, s.key_expr().as_str(), s.kind() == SampleKind::Put);
            }
        }
    }
    let left = deadline.saturating_duration_since(Instant::now());
    if !wait_matched(&state_pub, left).await {
        bail!("start-up: no camera subscribed to the world state");
    }
    info!(robots = robots.len(), ?clock, "world running");
    let loop_started = Instant::now();

    let mut frames = 0u64;
    let mut timeouts = 0u64;
    let mut wheels: HashMap<RobotId, (WheelSpeeds, Instant)> = HashMap::new();
    let lockstep = matches!(clock, WorldClock::Lockstep { .. });
    let (mut ticker, step_timeout) = match clock {
        WorldClock::Lockstep { step_timeout } => (None, step_timeout),
        WorldClock::Realtime { speed } => {
            let mut t = interval(Duration::from_secs_f64(scenario.dt_s / speed));
            t.set_missed_tick_behavior(MissedTickBehavior::Burst);
            (Some(t), Duration::ZERO)
        }
    };

    'run: loop {
        if let Some(t) = ticker.as_mut() {
            // Real time: wait for the next step, taking actuation meanwhile.
            loop {
                tokio::select! {
                    _ = &mut shutdown => break 'run,
                    _ = t.tick() => break,
                    s = actuation.recv_async() => {
                        let Ok(s) = s else { break 'run };
                        counters.received += 1;
                        match decode_sample::<Actuation>(&s) {
                            Ok(a) => { wheels.insert(a.robot_id, (a.wheels, Instant::now())); }
                            Err(e) => { counters.invalid += 1; warn!("dropped actuation: {e}"); }
                        }
                    }
                    s = alive.recv_async() => {
                        let Ok(s) = s else { break 'run };
                        live.update(keys, s.key_expr().as_str(), s.kind() == SampleKind::Put);
                    }
                }
            }
        }
        if sim.check_end() {
            break;
        }
        if let Some(frame) = sim.take_frame() {
            put(&state_pub, &sim.world_state(&frame, lockstep)).await?;
            counters.sent += 1;
            frames += 1;
            if lockstep {
                let mut answered: HashSet<RobotId> = HashSet::new();
                let deadline = Instant::now() + step_timeout;
                while !robots
                    .iter()
                    .filter(|r| live.agents.contains(r))
                    .all(|r| answered.contains(r))
                {
                    tokio::select! {
                        _ = &mut shutdown => break 'run,
                        _ = sleep_until(deadline) => {
                            timeouts += 1;
                            warn!(tick = frame.tick, "lockstep: not every agent answered in time; their robots stop");
                            break;
                        }
                        s = actuation.recv_async() => {
                            let Ok(s) = s else { break 'run };
                            counters.received += 1;
                            match decode_sample::<Actuation>(&s) {
                                Ok(a) if a.frame == Some(frame.tick) => {
                                    wheels.insert(a.robot_id, (a.wheels, Instant::now()));
                                    answered.insert(a.robot_id);
                                }
                                Ok(_) => counters.dropped += 1,
                                Err(e) => { counters.invalid += 1; warn!("dropped actuation: {e}"); }
                            }
                        }
                        s = alive.recv_async() => {
                            let Ok(s) = s else { break 'run };
                            live.update(keys, s.key_expr().as_str(), s.kind() == SampleKind::Put);
                        }
                    }
                }
                for r in &robots {
                    if !answered.contains(r) {
                        wheels.insert(*r, (WheelSpeeds::STOP, Instant::now()));
                    }
                }
            }
        }
        let now = Instant::now();
        for (i, r) in robots.iter().enumerate() {
            let w = match wheels.get(r) {
                Some((w, at)) if lockstep || now.duration_since(*at) <= ACTUATION_TIMEOUT => *w,
                _ => WheelSpeeds::STOP,
            };
            sim.world_mut().set_wheels_at(i, w);
        }
        sim.step();
    }
    let summary = sim.summary(frames, 0, 0, 0);
    let report = NodeStatus {
        role: Role::World.as_str().into(),
        id: "0".into(),
        counters,
        extra: vec![
            ("frames".into(), frames),
            ("lockstep_timeouts".into(), timeouts),
        ],
        problem: None,
        final_report: true,
    };
    put(&status_pub, &report).await?;
    Ok(WorldReport {
        summary,
        frames,
        lockstep_timeouts: timeouts,
        counters,
        loop_wall_time_s: loop_started.elapsed().as_secs_f64(),
    })
}
