//! The camera node's Zenoh shells (feature `node`). World-driven cameras
//! (the virtual camera and, with OpenCV, the rendered camera) run
//! [`CameraNode`] (the pure step, [`crate::step`]) on each world state. The
//! capture loop (OpenCV) reads a real frame source on its own thread,
//! detects markers and publishes each frame stamped with its capture time;
//! a lost camera is reported and reopened.

use std::future::Future;

use anyhow::Result;
use protocol::shell::NodeShell;
use protocol::step::Step;
use protocol::transport::{
    data_publisher, decoded, now_since, put, Delivery, ZenohContext, READERS_WAIT,
};
use protocol::{Counters, Keys, Role};
use tracing::{info, warn};
use zenoh::handlers::RingChannel;
use zenoh::Session;

pub use crate::step::{CameraInput, CameraNode, Virtual, WorldCamera};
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
    let origin = std::time::Instant::now();
    info!(camera = camera_id, kind = node.camera().kind(), "camera up");
    loop {
        let input = tokio::select! {
            _ = &mut shutdown => break,
            s = states.recv_async() => match s {
                Ok(s) => decoded(&s, |w| CameraInput::World(Box::new(w)), CameraInput::Invalid),
                Err(_) => break,
            },
            _ = shell.tick() => CameraInput::Status,
        };
        // Rendering and detection take milliseconds of CPU: keep them off
        // the runtime's other tasks.
        let out = tokio::task::block_in_place(|| node.step(now_since(origin), input));
        for msg in &out.messages {
            put(&points, msg).await?;
            if images_due.as_mut().is_some_and(|d| d.due()) {
                let jpeg =
                    tokio::task::block_in_place(|| node.camera_mut().jpeg(images.jpeg_quality));
                match jpeg {
                    Some(Ok(jpeg)) => put(&image_pub, &jpeg.into_image(msg)).await?,
                    Some(Err(e)) => warn!("image not encoded: {e}"),
                    None => images_due = None,
                }
            }
        }
        shell.carry(out).await?;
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
    use crate::step::{CaptureInput, CaptureMessage, CaptureNode, CapturedFrame};
    use crate::vision::capture::{FrameSource, Grab, SourceSpec};
    use crate::vision::detect::Detector;
    use protocol::step::Now;
    use protocol::transport::unix_time_s;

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

    /// The capture thread's state: grab, stamp, detect, hand over; reopen
    /// a lost live source every `retry` until `stop`.
    struct Capture {
        spec: SourceSpec,
        detector: Detector,
        options: CaptureOptions,
        stop: Arc<AtomicBool>,
        tx: tokio::sync::mpsc::Sender<CaptureInput>,
        source: Option<FrameSource>,
        lost: bool,
        next_due: Instant,
        images_due: Option<RateLimit>,
    }

    impl Capture {
        /// The thread's body.
        fn run(mut self) {
            while !self.stop.load(Ordering::Relaxed) {
                match self.open() {
                    Some(true) => {}
                    Some(false) => continue,
                    None => return,
                }
                self.pace();
                if !self.grab() {
                    return;
                }
            }
        }

        fn say(&self, input: CaptureInput) {
            let _ = self.tx.blocking_send(input);
        }

        fn sleep_until_stop(&self, d: Duration) {
            let until = Instant::now() + d;
            while Instant::now() < until && !self.stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(20).min(d));
            }
        }

        /// The source open: `Some(true)`, or `Some(false)` to try again
        /// (a live source, after `retry`), or `None` when it failed for good.
        fn open(&mut self) -> Option<bool> {
            if self.source.is_some() {
                return Some(true);
            }
            match FrameSource::open(&self.spec) {
                Ok(s) => {
                    if std::mem::take(&mut self.lost) {
                        self.say(CaptureInput::Back);
                    }
                    self.source = Some(s);
                    Some(true)
                }
                Err(e) if self.spec.is_live() => {
                    if !std::mem::replace(&mut self.lost, true) {
                        self.say(CaptureInput::Lost(e.to_string()));
                    }
                    self.sleep_until_stop(self.options.retry);
                    Some(false)
                }
                Err(e) => {
                    self.say(CaptureInput::Failed(e.to_string()));
                    None
                }
            }
        }

        /// Files and folders: wait for the next frame's time.
        fn pace(&mut self) {
            let period = self
                .options
                .file_fps
                .map(|f| Duration::from_secs_f64(1.0 / f));
            if let (false, Some(p)) = (self.spec.is_live(), period) {
                let now = Instant::now();
                if self.next_due > now {
                    self.sleep_until_stop(self.next_due - now);
                }
                self.next_due = self.next_due.max(now) + p;
            }
        }

        /// One frame grabbed and handed over; `false` once the thread is done.
        fn grab(&mut self) -> bool {
            let Some(src) = self.source.as_mut() else {
                return true;
            };
            match src.grab() {
                Ok(Grab::Frame(frame)) => match self.detect(&frame) {
                    Ok(f) => {
                        // Newest first: a full queue drops this frame.
                        let _ = self.tx.try_send(CaptureInput::Frame(f));
                        true
                    }
                    Err(e) => {
                        self.say(CaptureInput::Failed(e));
                        false
                    }
                },
                Ok(Grab::End) if self.options.repeat => {
                    self.source = None;
                    true
                }
                Ok(Grab::End) => {
                    self.say(CaptureInput::End);
                    false
                }
                Err(e) if self.spec.is_live() => {
                    self.source = None;
                    self.lost = true;
                    self.say(CaptureInput::Lost(e.to_string()));
                    self.sleep_until_stop(self.options.retry);
                    true
                }
                Err(e) => {
                    self.say(CaptureInput::Failed(e.to_string()));
                    false
                }
            }
        }

        /// A grabbed frame stamped and detected, with its pixels when due.
        fn detect(&mut self, frame: &opencv::core::Mat) -> Result<CapturedFrame, String> {
            let stamp = unix_time_s();
            let t0 = Instant::now();
            let (observations, stats) = self.detector.detect(frame).map_err(|e| e.to_string())?;
            let detect = t0.elapsed();
            // The pixels, now and then, after the detection.
            let due = self.images_due.as_mut().is_some_and(|d| d.due());
            let jpeg = match due {
                true => crate::vision::encode_jpeg(frame, self.options.images.jpeg_quality)
                    .map_err(|e| tracing::warn!("image not encoded: {e}"))
                    .ok(),
                false => None,
            };
            Ok(CapturedFrame {
                observations,
                capture_time_s: stamp,
                stats,
                detect,
                jpeg,
            })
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
                .spawn(move || {
                    Capture {
                        spec,
                        detector,
                        options,
                        stop,
                        tx,
                        source: None,
                        lost: false,
                        next_due: Instant::now(),
                        images_due: options.images.period(),
                    }
                    .run()
                })?
        };
        let mut node = CaptureNode::new(camera_id);
        tokio::pin!(shutdown);
        info!(camera = camera_id, source = %spec, "capture camera up");
        let done = loop {
            let input = tokio::select! {
                _ = &mut shutdown => break Ok(()),
                input = rx.recv() => input.unwrap_or(CaptureInput::End),
                _ = shell.tick() => CaptureInput::Status,
            };
            if let CaptureInput::Frame(f) = &input {
                tracing::debug!(
                    detect_us = f.detect.as_micros() as u64,
                    markers = f.stats.markers,
                    "frame detected"
                );
            }
            let out = node.step(Now::default(), input);
            for m in &out.messages {
                match m {
                    CaptureMessage::Points(p) => put(&points, p).await?,
                    CaptureMessage::Image(i) => put(&image_pub, i).await?,
                }
            }
            if let Some(done) = shell.carry(out).await? {
                break done;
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
}
