//! One camera's control unit's Zenoh shell (feature `node`,
//! `controller-node run --camera ID`): frames of its camera in, each
//! robot's motion vector out. What it does with a frame is all in
//! [`crate::unit`].
//!
//! - Frames on `<ns>/camera/<ID>/points`, through a 1-deep ring in real
//!   time (the newest wins) and a [`LOCKSTEP_BACKLOG`]-deep one in lockstep.
//! - Vectors on `<ns>/robot/<r>/motion/<ID>`, with the commands' QoS (a
//!   publisher declared for each robot the first time it is seen).
//! - Its view of each frame of its camera (the robots seen and driven, its
//!   cost `V_j`; nobody for a frame it could not use) on
//!   `<ns>/unit/<ID>/status`, newest wins in real time, every one in
//!   lockstep (the agents answer a frame once every unit's view came).
//! - Alive as `controller/<ID>`; its status on
//!   `<ns>/node/controller/<ID>/status` every period and at the end.
//! - The other units' views on `<ns>/unit/*/status`: which robots each
//!   drives, for its safety filter (a shared robot moves by the sum).
//! - While the operator's emergency stop is engaged it sends nothing (the
//!   agents hold their robots whatever they get).
//! - Nothing to send on shutdown: the vectors run out (`valid_for_s`) and
//!   the agents' watchdogs stop the robots.

use std::collections::btree_map::Entry;
use std::collections::BTreeMap;
use std::future::Future;

use anyhow::Result;
use protocol::shell::{NodeShell, ShellTick};
use protocol::transport::{
    command_publisher, decode_sample, latched_estop, put, status_publisher, Delivery, ZenohContext,
    LATCH_QUERY_WAIT,
};
use protocol::{Counters, EmergencyStop, ImagePoints, Keys, RobotId, Role, UnitStatus};
use tracing::{info, warn};
use zenoh::handlers::{FifoChannelHandler, RingChannel, RingChannelHandler};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::Session;

pub use crate::node::{Clock, LOCKSTEP_BACKLOG};
use crate::unit::ControlUnit;

/// Runs `unit` until `shutdown` resolves.
pub async fn run(
    session: &Session,
    keys: &Keys,
    mut unit: ControlUnit,
    clock: Clock,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let camera = unit.config().camera.clone();
    let (delivery, backlog) = match clock {
        Clock::Realtime => (Delivery::Latest, 1),
        Clock::Lockstep => (Delivery::Every, LOCKSTEP_BACKLOG),
    };
    let points: Subscriber<RingChannelHandler<Sample>> = session
        .declare_subscriber(keys.camera_points(&camera))
        .with(RingChannel::new(backlog))
        .await
        .zenoh_context("subscribe the camera's points")?;
    // The other units' views: which robots they drive (the safety
    // filter's count of a shared robot's vectors).
    let peers: Subscriber<FifoChannelHandler<Sample>> = session
        .declare_subscriber(keys.all_unit_status())
        .await
        .zenoh_context("subscribe the other units' views")?;
    let estops: Subscriber<FifoChannelHandler<Sample>> = session
        .declare_subscriber(keys.estop())
        .await
        .zenoh_context("subscribe the emergency stop")?;
    let mut estopped = latched_estop(session, keys, LATCH_QUERY_WAIT)
        .await?
        .is_some_and(|s| s.engaged);
    if estopped {
        warn!("the emergency stop is latched: no vectors until it is released");
    }
    let mut publishers: BTreeMap<RobotId, Publisher<'static>> = BTreeMap::new();
    // In lockstep the agents wait for every view: sent as reliably as
    // the vectors.
    let views = match clock {
        Clock::Realtime => status_publisher(session, keys.unit_status(&camera)).await?,
        Clock::Lockstep => command_publisher(session, keys.unit_status(&camera), delivery).await?,
    };
    let mut shell = NodeShell::open(session, keys, Role::Controller, &camera).await?;
    shell.declare_alive().await?;
    tokio::pin!(shutdown);
    info!(namespace = keys.namespace(), camera = %camera, "control unit up");
    loop {
        // In this order when several are ready: an emergency stop before
        // anything else, and the other units' views before the next frame
        // (a frame counts the robots they drive from their views taken
        // before it, `ControlUnit::on_peer_view`: so a view that came
        // first is always in, and a lockstep run ends where the in-process
        // run ends).
        tokio::select! {
            biased;
            _ = shutdown.as_mut() => break,
            s = estops.recv_async() => {
                let Ok(s) = s else { break };
                match decode_sample::<EmergencyStop>(&s) {
                    Ok(stop) => {
                        estopped = stop.engaged;
                        info!(engaged = stop.engaged, reason = %stop.reason, "emergency stop");
                    }
                    Err(e) => {
                        unit.on_invalid();
                        warn!("dropped EmergencyStop: {e}");
                    }
                }
            }
            s = peers.recv_async() => {
                let Ok(s) = s else { break };
                let key = keys.unit_status_camera(s.key_expr().as_str()).map(str::to_string);
                match decode_sample::<UnitStatus>(&s) {
                    Ok(v) if key.as_deref() == Some(v.camera_id.as_str()) => unit.on_peer_view(&v),
                    Ok(v) => {
                        unit.on_invalid();
                        warn!("dropped a view of camera {} on {}", v.camera_id, s.key_expr());
                    }
                    Err(e) => {
                        unit.on_invalid();
                        warn!("dropped UnitStatus: {e}");
                    }
                }
            }
            s = points.recv_async() => {
                let Ok(s) = s else { break };
                let frame = match decode_sample::<ImagePoints>(&s) {
                    Ok(p) => {
                        let f = unit.on_points(&p);
                        if let Some(view) = crate::unit::view_of(&p, &f) {
                            put(&views, &view).await?;
                        }
                        f
                    }
                    Err(e) => {
                        unit.on_invalid();
                        warn!("dropped ImagePoints: {e}");
                        continue;
                    }
                };
                match frame {
                    Ok(f) if !estopped => {
                        for m in &f.motions {
                            let publisher = match publishers.entry(m.robot_id) {
                                Entry::Occupied(e) => e.into_mut(),
                                Entry::Vacant(e) => e.insert(
                                    command_publisher(
                                        session,
                                        keys.unit_motion(m.robot_id, &camera),
                                        delivery,
                                    )
                                    .await?,
                                ),
                            };
                            put(publisher, m).await?;
                        }
                    }
                    Ok(_) => {}
                    Err(e) => warn!("frame not used: {e}"),
                }
            }
            tick = shell.tick() => {
                if let ShellTick::Status = tick {
                    shell.report(&unit.status(false)).await?;
                }
            }
        }
    }
    shell.finish(&unit.status(true)).await?;
    info!(counters = ?unit.counters(), "control unit down");
    Ok(unit.counters())
}
