//! The virtual camera node: the world's ground truth in, image points out.
//! One frame per world state, numbered by the world's tick so that the
//! lockstep world can match answers to frames.

use std::future::Future;

use anyhow::{anyhow, Result};
use protocol::transport::{
    data_publisher, decode_sample, put, status_publisher, unix_time_s, wait_matched, Delivery,
    READERS_WAIT, STATUS_PERIOD,
};
use protocol::{Counters, ImagePoints, Keys, NodeStatus, RobotPose, Role, WorldState};
use tokio::time::interval;
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::Session;

use crate::virtual_camera::VirtualCamera;

/// Runs the virtual camera until `shutdown` resolves. `delivery` is
/// [`Delivery::Every`] for a lockstep world.
pub async fn run_virtual(
    session: &Session,
    keys: &Keys,
    camera_id: &str,
    mut camera: VirtualCamera,
    delivery: Delivery,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let states = session
        .declare_subscriber(keys.world_state())
        .with(RingChannel::new(1))
        .await
        .map_err(|e| anyhow!("subscribe world state: {e}"))?;
    let points = data_publisher(session, keys.camera_points(camera_id), delivery).await?;
    let status = status_publisher(session, keys.node_status(Role::Camera, camera_id)).await?;
    if !wait_matched(&points, READERS_WAIT).await {
        warn!("no controller listens to the image points yet");
    }
    let _token = session
        .liveliness()
        .declare_token(keys.alive(Role::Camera, camera_id))
        .await
        .map_err(|e| anyhow!("liveliness: {e}"))?;
    let mut counters = Counters::default();
    let mut ticker = interval(STATUS_PERIOD);
    let mut poses: Vec<RobotPose> = Vec::new();
    let report = |counters, final_report| NodeStatus {
        role: Role::Camera.as_str().into(),
        id: camera_id.to_string(),
        counters,
        extra: vec![],
        problem: None,
        final_report,
    };
    tokio::pin!(shutdown);
    info!(camera = camera_id, "virtual camera up");
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            sample = states.recv_async() => {
                let Ok(sample) = sample else { break };
                counters.received += 1;
                let state: WorldState = match decode_sample(&sample) {
                    Ok(s) => s,
                    Err(e) => {
                        counters.invalid += 1;
                        warn!("dropped world state: {e}");
                        continue;
                    }
                };
                poses.clear();
                poses.extend(state.robots.iter().map(|r| r.pose));
                let observations = camera.observe(&state.camera, &state.intrinsics, &poses, &state.landmarks);
                let msg = ImagePoints {
                    camera_id: camera_id.to_string(),
                    frame: state.tick,
                    capture_time_s: if state.lockstep { state.time_s } else { unix_time_s() },
                    observations,
                };
                put(&points, &msg).await?;
                counters.sent += 1;
            }
            _ = ticker.tick() => put(&status, &report(counters, false)).await?,
        }
    }
    put(&status, &report(counters, true)).await?;
    Ok(counters)
}
