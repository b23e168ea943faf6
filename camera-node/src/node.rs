//! The camera node's Zenoh shells (feature `node`). World-driven cameras
//! (the virtual camera and, with OpenCV, the rendered camera) run
//! [`CameraNode`] (the pure step, [`crate::step`]) on each world state. The
//! capture loop (OpenCV) reads a real frame source on its own thread,
//! detects markers and publishes each frame stamped with its capture time;
//! a lost camera is reported and reopened.

use std::future::Future;

use anyhow::Result;
use protocol::shell::NodeShell;
use protocol::transport::{
    data_publisher, decode_sample, put, unix_time_s, Delivery, ZenohContext, READERS_WAIT,
};
use protocol::{Counters, Keys, Role, WorldState};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::Session;

pub use crate::step::{CameraNode, Virtual, WorldCamera};
use crate::virtual_camera::VirtualCamera;

/// Runs a world-driven camera until `shutdown` resolves. `delivery` is
/// [`Delivery::Every`] for a lockstep world.
pub async fn run_world_camera<C: WorldCamera>(
    session: &Session,
    keys: &Keys,
    camera_id: &str,
    camera: C,
    delivery: Delivery,
    images: ImageOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    let states = session
        .declare_subscriber(keys.world_state())
        .with(RingChannel::new(1))
        .await
        .zenoh_context("subscribe world state")?;
    let points = data_publisher(session, keys.camera_points(camera_id), delivery).await?;
    let mut shell = NodeShell::open(session, keys, Role::Camera, camera_id).await?;
    // Pixels for whoever watches: dropped under congestion, never waited for.
    let image_pub = data_publisher(session, keys.camera_image(camera_id), Delivery::Latest).await?;
    let mut images_due = images.period();
    if !shell.alive_after_readers(&[&points], READERS_WAIT).await? {
        warn!("no controller listens to the image points yet");
    }
    let mut node = CameraNode::new(camera_id, camera);
    tokio::pin!(shutdown);
    info!(camera = camera_id, kind = node.camera().kind(), "camera up");
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            sample = states.recv_async() => {
                let Ok(sample) = sample else { break };
                let state: WorldState = match decode_sample(&sample) {
                    Ok(s) => s,
                    Err(e) => { node.on_invalid(); warn!("dropped world state: {e}"); continue; }
                };
                // Rendering and detection take milliseconds of CPU: keep
                // them off the runtime's other tasks.
                let frame = tokio::task::block_in_place(|| node.on_world_state(&state, unix_time_s()));
                match frame {
                    Some(msg) => {
                        put(&points, &msg).await?;
                        if images_due.as_mut().is_some_and(|d| d.due()) {
                            let jpeg = tokio::task::block_in_place(|| node.camera_mut().jpeg(images.jpeg_quality));
                            match jpeg {
                                Some(Ok(jpeg)) => put(&image_pub, &jpeg.into_image(&msg)).await?,
                                Some(Err(e)) => warn!("image not encoded: {e}"),
                                None => images_due = None,
                            }
                        }
                    }
                    None => warn!(frame = state.tick, "frame dropped: {}", node.problem().unwrap_or("")),
                }
            }
            _ = shell.tick() => shell.report(&node.status(false)).await?,
        }
    }
    shell.finish(&node.status(true)).await?;
    Ok(node.counters())
}

/// How often a camera with pixels publishes them (`camera/<id>/image`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageOptions {
    /// Images per second of wall time at most; 0 for none.
    pub hz: f64,
    /// JPEG quality, 1-100.
    pub jpeg_quality: i32,
}

impl ImageOptions {
    /// No images.
    pub const NONE: ImageOptions = ImageOptions {
        hz: 0.0,
        jpeg_quality: 80,
    };

    fn period(&self) -> Option<RateLimit> {
        (self.hz > 0.0 && self.hz.is_finite()).then(|| RateLimit {
            period: std::time::Duration::from_secs_f64(1.0 / self.hz),
            next: std::time::Instant::now(),
        })
    }
}

/// A wall-clock rate limit (the shell's clock; the pure step has none).
struct RateLimit {
    period: std::time::Duration,
    next: std::time::Instant,
}

impl RateLimit {
    fn due(&mut self) -> bool {
        let now = std::time::Instant::now();
        if now < self.next {
            return false;
        }
        self.next = now + self.period;
        true
    }
}

/// Runs the virtual camera until `shutdown` resolves.
pub async fn run_virtual(
    session: &Session,
    keys: &Keys,
    camera_id: &str,
    camera: VirtualCamera,
    occlusions: Vec<crate::step::Occlusion>,
    delivery: Delivery,
    shutdown: impl Future<Output = ()>,
) -> Result<Counters> {
    run_world_camera(
        session,
        keys,
        camera_id,
        Virtual::with_occlusions(camera, occlusions),
        delivery,
        ImageOptions::NONE,
        shutdown,
    )
    .await
}

#[cfg(feature = "opencv")]
pub use self::opencv_nodes::*;

#[cfg(feature = "opencv")]
mod opencv_nodes {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use super::*;
    use crate::step::{CaptureInput, CaptureNode, CapturedFrame};
    use crate::vision::capture::{FrameSource, Grab, SourceSpec};
    use crate::vision::detect::Detector;

    /// How the capture loop paces and recovers.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct CaptureOptions {
        /// Frames per second for files and folders (live sources run at
        /// their own rate); `None`: as fast as detection goes.
        pub file_fps: Option<f64>,
        /// Start a file or folder again at its end instead of stopping.
        pub repeat: bool,
        /// Wait between attempts to reopen a lost camera.
        pub retry: Duration,
        /// The frames' pixels for whoever watches.
        pub images: ImageOptions,
    }

    impl Default for CaptureOptions {
        fn default() -> Self {
            Self {
                file_fps: Some(10.0),
                repeat: false,
                retry: Duration::from_millis(500),
                images: ImageOptions::NONE,
            }
        }
    }

    /// The capture thread: grab, stamp, detect, hand over; reopen a lost
    /// live source every `retry` until `stop`.
    fn capture_thread(
        spec: SourceSpec,
        mut detector: Detector,
        options: CaptureOptions,
        stop: Arc<AtomicBool>,
        tx: tokio::sync::mpsc::Sender<CaptureInput>,
    ) {
        let sleep_until_stop = |d: Duration| {
            let until = Instant::now() + d;
            while Instant::now() < until && !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(20).min(d));
            }
        };
        let mut source: Option<FrameSource> = None;
        let mut lost = false;
        let period = options.file_fps.map(|f| Duration::from_secs_f64(1.0 / f));
        let mut next_due = Instant::now();
        let mut images_due = options.images.period();
        while !stop.load(Ordering::Relaxed) {
            let src = match &mut source {
                Some(s) => s,
                None => match FrameSource::open(&spec) {
                    Ok(s) => {
                        if lost {
                            lost = false;
                            let _ = tx.blocking_send(CaptureInput::Back);
                        }
                        source.insert(s)
                    }
                    Err(e) if spec.is_live() => {
                        if !lost {
                            lost = true;
                            let _ = tx.blocking_send(CaptureInput::Lost(e.to_string()));
                        }
                        sleep_until_stop(options.retry);
                        continue;
                    }
                    Err(e) => {
                        let _ = tx.blocking_send(CaptureInput::Failed(e.to_string()));
                        return;
                    }
                },
            };
            if !spec.is_live() {
                if let Some(p) = period {
                    let now = Instant::now();
                    if next_due > now {
                        sleep_until_stop(next_due - now);
                    }
                    next_due = next_due.max(now) + p;
                }
            }
            match src.grab() {
                Ok(Grab::Frame(frame)) => {
                    let stamp = unix_time_s();
                    let t0 = Instant::now();
                    match detector.detect(&frame) {
                        Ok((obs, stats)) => {
                            let took = t0.elapsed();
                            // The pixels, now and then, after the detection.
                            let due = images_due.as_mut().is_some_and(|d| d.due());
                            let jpeg = match due {
                                true => match crate::vision::encode_jpeg(
                                    &frame,
                                    options.images.jpeg_quality,
                                ) {
                                    Ok(j) => Some(j),
                                    Err(e) => {
                                        tracing::warn!("image not encoded: {e}");
                                        None
                                    }
                                },
                                false => None,
                            };
                            // Newest first: a full queue drops this frame.
                            let _ = tx.try_send(CaptureInput::Frame(CapturedFrame {
                                observations: obs,
                                capture_time_s: stamp,
                                stats,
                                detect: took,
                                jpeg,
                            }));
                        }
                        Err(e) => {
                            let _ = tx.blocking_send(CaptureInput::Failed(e.to_string()));
                            return;
                        }
                    }
                }
                Ok(Grab::End) if options.repeat => source = None,
                Ok(Grab::End) => {
                    let _ = tx.blocking_send(CaptureInput::End);
                    return;
                }
                Err(e) if spec.is_live() => {
                    source = None;
                    lost = true;
                    let _ = tx.blocking_send(CaptureInput::Lost(e.to_string()));
                    sleep_until_stop(options.retry);
                }
                Err(e) => {
                    let _ = tx.blocking_send(CaptureInput::Failed(e.to_string()));
                    return;
                }
            }
        }
    }

    /// Runs the capture camera until `shutdown` resolves or a file source
    /// ends. A lost live camera is reported (status `problem`, the
    /// `camera_lost` counter) and reopened; meanwhile no points are
    /// published, so the robots stop through their watchdogs.
    pub async fn run_capture(
        session: &Session,
        keys: &Keys,
        camera_id: &str,
        spec: SourceSpec,
        detector: Detector,
        options: CaptureOptions,
        shutdown: impl Future<Output = ()>,
    ) -> Result<Counters> {
        let points =
            data_publisher(session, keys.camera_points(camera_id), Delivery::Latest).await?;
        let image_pub =
            data_publisher(session, keys.camera_image(camera_id), Delivery::Latest).await?;
        let mut shell = NodeShell::open(session, keys, Role::Camera, camera_id).await?;
        shell.declare_alive().await?;
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, mut rx) = tokio::sync::mpsc::channel(2);
        let thread = {
            let stop = stop.clone();
            let spec = spec.clone();
            std::thread::Builder::new()
                .name("capture".into())
                .spawn(move || capture_thread(spec, detector, options, stop, tx))?
        };
        let mut node = CaptureNode::new(camera_id);
        tokio::pin!(shutdown);
        info!(camera = camera_id, source = %spec, "capture camera up");
        let done = loop {
            tokio::select! {
                _ = &mut shutdown => break Ok(()),
                input = rx.recv() => {
                    let input = input.unwrap_or(CaptureInput::End);
                    log_input(camera_id, &input);
                    let out = node.on_input(input);
                    if let Some(p) = &out.points {
                        put(&points, p).await?;
                    }
                    if let Some(i) = &out.image {
                        put(&image_pub, i).await?;
                    }
                    if let Some(s) = &out.status {
                        shell.report(s).await?;
                    }
                    if let Some(done) = out.done {
                        break done;
                    }
                }
                _ = shell.tick() => shell.report(&node.status(false)).await?,
            }
        };
        stop.store(true, Ordering::Relaxed);
        drop(rx);
        shell.finish(&node.status(true)).await?;
        // The thread notices `stop` within a read timeout.
        let _ = tokio::task::spawn_blocking(move || thread.join()).await;
        done.map_err(|f| anyhow::anyhow!(f))?;
        Ok(node.counters())
    }

    /// The shell's log line for what the capture thread said.
    fn log_input(camera_id: &str, input: &CaptureInput) {
        match input {
            CaptureInput::Frame(f) => tracing::debug!(
                detect_us = f.detect.as_micros() as u64,
                markers = f.stats.markers,
                "frame detected"
            ),
            CaptureInput::Lost(why) => warn!(camera = camera_id, "camera lost, retrying: {why}"),
            CaptureInput::Back => info!(camera = camera_id, "camera back"),
            CaptureInput::End => info!(camera = camera_id, "end of the source"),
            CaptureInput::Failed(why) => warn!(camera = camera_id, "camera failed: {why}"),
        }
    }
}
