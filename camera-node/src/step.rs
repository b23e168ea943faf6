//! The world-driven camera's pure step: one world state in, one frame of
//! image points out, without a network or a clock. The Zenoh shell
//! ([`crate::node`], feature `node`) receives the world state, calls
//! [`CameraNode::on_world_state`] and publishes; the in-process runner
//! (`system::runner`) calls the very same method, both through the one
//! step shape ([`protocol::Step`]: a [`CameraInput`] and the time in, the
//! frame to publish and the status when due out; the capture camera's
//! `CaptureNode` takes a `CaptureInput` the same way).
//!
//! Frames are numbered by the world's tick, so that a lockstep world can
//! match answers to frames, and stamped with the world's time in lockstep
//! (the caller's UNIX time in real time).

use protocol::step::{Level, Now, Outputs, Step};
use protocol::{
    CameraDetail, Counters, ImageObservations, ImagePoints, NodeDetail, NodeStatus, RobotId,
    RobotPose, Role, WorldState,
};
use serde::{Deserialize, Serialize};

pub use crate::jpeg::Jpeg;
use crate::virtual_camera::VirtualCamera;

/// A camera that turns the world's ground truth into one frame's
/// observations.
pub trait WorldCamera {
    /// What this frame shows; an error drops the frame (counted).
    fn observe(&mut self, state: &WorldState) -> Result<ImageObservations, String>;
    /// Role-specific counts for the status report.
    fn detail(&self) -> CameraDetail {
        CameraDetail::default()
    }
    /// Name for the logs.
    fn kind(&self) -> &'static str;
    /// The last observed frame's pixels as JPEG at `quality` (width,
    /// height, bytes); `None` for a camera without pixels (the virtual
    /// one) or before the first frame.
    fn jpeg(&mut self, quality: i32) -> Option<Result<Jpeg, String>> {
        let _ = quality;
        None
    }
}

/// A robot hidden from the camera from `from_s` to `to_s` (world time,
/// seconds): `ID:FROM-TO` on the command line, e.g. `2:30-32`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Occlusion {
    /// The robot.
    pub robot: RobotId,
    /// From (inclusive), seconds.
    pub from_s: f64,
    /// To (exclusive), seconds.
    pub to_s: f64,
}

impl Occlusion {
    /// Hidden at `t`.
    pub fn hides(&self, robot: RobotId, t: f64) -> bool {
        robot == self.robot && t >= self.from_s && t < self.to_s
    }
}

impl std::str::FromStr for Occlusion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("occlusion `{s}`: expected ROBOT:FROM-TO in seconds, e.g. 2:30-32");
        let (robot, window) = s.split_once(':').ok_or_else(bad)?;
        let (from, to) = window.split_once('-').ok_or_else(bad)?;
        let o = Occlusion {
            robot: robot.trim().parse().map_err(|_| bad())?,
            from_s: from.trim().parse().map_err(|_| bad())?,
            to_s: to.trim().parse().map_err(|_| bad())?,
        };
        if !(o.from_s.is_finite() && o.to_s.is_finite() && o.from_s < o.to_s) {
            return Err(bad());
        }
        Ok(o)
    }
}

impl std::fmt::Display for Occlusion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}-{}", self.robot, self.from_s, self.to_s)
    }
}

/// The virtual camera as a [`WorldCamera`], with robots hidden in their
/// occlusion windows (the noise is drawn as if they were seen, so hiding
/// one robot changes nothing else).
#[derive(Debug)]
pub struct Virtual {
    camera: VirtualCamera,
    poses: Vec<RobotPose>,
    occlusions: Vec<Occlusion>,
}

impl Virtual {
    /// Wraps a virtual camera.
    pub fn new(camera: VirtualCamera) -> Self {
        Self::with_occlusions(camera, Vec::new())
    }

    /// Wraps a virtual camera that does not see robots in `occlusions`.
    pub fn with_occlusions(camera: VirtualCamera, occlusions: Vec<Occlusion>) -> Self {
        Self {
            camera,
            poses: Vec::new(),
            occlusions,
        }
    }
}

impl WorldCamera for Virtual {
    fn observe(&mut self, state: &WorldState) -> Result<ImageObservations, String> {
        self.poses.clear();
        self.poses.extend(state.robots.iter().map(|r| r.pose));
        let mut obs = self.camera.observe(
            &state.camera,
            &state.intrinsics,
            &self.poses,
            &state.landmarks,
        );
        if !self.occlusions.is_empty() {
            let t = state.time_s;
            obs.robots
                .retain(|r| !self.occlusions.iter().any(|o| o.hides(r.id, t)));
        }
        Ok(obs)
    }
    fn kind(&self) -> &'static str {
        "virtual"
    }
}

/// A world-driven camera node.
#[derive(Debug)]
pub struct CameraNode<C> {
    id: String,
    camera: C,
    counters: Counters,
    problem: Option<String>,
}

/// What a world-driven camera's step takes ([`Step`] for [`CameraNode`]).
#[derive(Debug, Clone, PartialEq)]
pub enum CameraInput {
    /// The world's ground truth of a frame.
    World(Box<WorldState>),
    /// A message that did not decode (what and why, for the log).
    Invalid(String),
    /// The periodic status is due.
    Status,
}

impl<C: WorldCamera> Step for CameraNode<C> {
    type Input = CameraInput;
    type Message = ImagePoints;

    /// One input at `now` (`now.unix_s` stamps real-time frames).
    fn step(&mut self, now: Now, input: CameraInput) -> Outputs<ImagePoints> {
        match input {
            CameraInput::World(state) => match self.on_world_state(&state, now.unix_s) {
                Some(points) => Outputs::messages([points]),
                None => Outputs::none().log(
                    Level::Warn,
                    format!(
                        "frame {} dropped: {}",
                        state.tick,
                        self.problem().unwrap_or("")
                    ),
                ),
            },
            CameraInput::Invalid(why) => {
                self.on_invalid();
                Outputs::none().log(Level::Warn, why)
            }
            CameraInput::Status => Outputs::status(self.status(false)),
        }
    }

    fn status(&self, final_report: bool) -> NodeStatus {
        CameraNode::status(self, final_report)
    }
}

impl<C: WorldCamera> CameraNode<C> {
    /// Camera `id` (the key's `<ns>/camera/<id>/points`).
    pub fn new(id: &str, camera: C) -> Self {
        Self {
            id: id.to_string(),
            camera,
            counters: Counters::default(),
            problem: None,
        }
    }

    /// Its id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The camera.
    pub fn camera(&self) -> &C {
        &self.camera
    }

    /// The camera, mutably (for its pixels).
    pub fn camera_mut(&mut self) -> &mut C {
        &mut self.camera
    }

    /// The camera, the node taken apart.
    pub fn into_camera(self) -> C {
        self.camera
    }

    /// One world state: the frame to publish, or `None` when the camera
    /// could not make one (counted as dropped, the reason kept for the
    /// status). `now_unix_s` stamps real-time frames.
    pub fn on_world_state(&mut self, state: &WorldState, now_unix_s: f64) -> Option<ImagePoints> {
        self.counters.received += 1;
        // With several cameras, this one's view of the world.
        let state = match state.seen_by(&self.id) {
            Ok(own) => own,
            Err(e) => {
                self.counters.dropped += 1;
                self.problem = Some(e.to_string());
                return None;
            }
        };
        let state = state.as_ref();
        match self.camera.observe(state) {
            Ok(observations) => {
                self.counters.sent += 1;
                Some(ImagePoints {
                    camera_id: self.id.clone(),
                    frame: state.tick,
                    capture_time_s: if state.lockstep {
                        state.time_s
                    } else {
                        now_unix_s
                    },
                    observations,
                })
            }
            Err(e) => {
                self.counters.dropped += 1;
                self.problem = Some(e);
                None
            }
        }
    }

    /// A message that did not decode.
    pub fn on_invalid(&mut self) {
        self.counters.received += 1;
        self.counters.invalid += 1;
    }

    /// The last problem, if any.
    pub fn problem(&self) -> Option<&str> {
        self.problem.as_deref()
    }

    /// Message counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The status report.
    pub fn status(&self, final_report: bool) -> NodeStatus {
        NodeStatus {
            role: Role::Camera,
            id: self.id.clone(),
            counters: self.counters,
            detail: NodeDetail::Camera(self.camera.detail()),
            problem: self.problem.clone(),
            final_report,
        }
    }
}

#[cfg(feature = "opencv")]
pub use self::rendered::*;

/// The rendered camera: a world-driven camera through OpenCV.
#[cfg(feature = "opencv")]
mod rendered {
    use std::time::{Duration, Instant};

    use super::*;
    use crate::vision::detect::{DetectionStats, Detector};
    use crate::vision::render::{Renderer, Scene};

    /// The largest image side the rendered camera renders, pixels: a world
    /// state asking for more is refused (counted), never allocated.
    pub const MAX_RENDER_SIDE: u64 = 8192;
    /// The largest image the rendered camera renders, pixels (16 MP).
    pub const MAX_RENDER_PIXELS: u64 = 4096 * 4096;

    /// Running totals of a detecting camera, reported in its status.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct DetectionTotals {
        /// Frames detected.
        pub frames: u64,
        /// Sum of detection times, microseconds.
        pub detect_us: u64,
        /// Sum of render times, microseconds (rendered camera).
        pub render_us: u64,
        /// Markers decoded.
        pub markers: u64,
        /// Markers with no role.
        pub unknown: u64,
        /// Ids seen twice in a frame.
        pub duplicates: u64,
        /// World states refused for an image above [`MAX_RENDER_PIXELS`].
        pub oversize: u64,
    }

    impl DetectionTotals {
        /// Adds one detected frame.
        pub fn add(&mut self, s: DetectionStats, detect: Duration) {
            self.frames += 1;
            self.detect_us += detect.as_micros() as u64;
            self.markers += u64::from(s.markers);
            self.unknown += u64::from(s.unknown);
            self.duplicates += u64::from(s.duplicates);
        }

        /// As status counts.
        pub fn detail(&self) -> CameraDetail {
            let mean = |t: u64| t.checked_div(self.frames).unwrap_or(0);
            CameraDetail {
                frames_detected: self.frames,
                detect_us_mean: mean(self.detect_us),
                render_us_mean: mean(self.render_us),
                markers: self.markers,
                unknown_markers: self.unknown,
                duplicate_markers: self.duplicates,
                camera_lost: 0,
                oversize_frames: self.oversize,
            }
        }
    }

    /// The rendered camera: synthetic frames of the world state through
    /// the true camera, then the same detector a real camera uses.
    pub struct Rendered {
        renderer: Renderer,
        detector: Detector,
        poses: Vec<RobotPose>,
        totals: DetectionTotals,
    }

    impl std::fmt::Debug for Rendered {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.debug_struct("Rendered")
                .field("totals", &self.totals)
                .finish_non_exhaustive()
        }
    }

    impl Rendered {
        /// A rendered camera from its parts.
        pub fn new(renderer: Renderer, detector: Detector) -> Self {
            Self {
                renderer,
                detector,
                poses: Vec::new(),
                totals: DetectionTotals::default(),
            }
        }
    }

    impl WorldCamera for Rendered {
        fn observe(&mut self, state: &WorldState) -> Result<ImageObservations, String> {
            let size = state.intrinsics.image_size;
            let (w, h) = (u64::from(size.width), u64::from(size.height));
            if w > MAX_RENDER_SIDE || h > MAX_RENDER_SIDE || w * h > MAX_RENDER_PIXELS {
                self.totals.oversize += 1;
                return Err(format!(
                    "world state {}: a {}x{} image is larger than the rendered camera renders ({MAX_RENDER_SIDE} px a side, {MAX_RENDER_PIXELS} pixels)",
                    state.tick, size.width, size.height
                ));
            }
            self.poses.clear();
            self.poses.extend(state.robots.iter().map(|r| r.pose));
            // The clock is read for the timing figures of the status only.
            let t0 = Instant::now();
            let frame = self
                .renderer
                .render(&Scene {
                    camera: &state.camera,
                    intrinsics: &state.intrinsics,
                    robots: &self.poses,
                    landmarks: &state.landmarks,
                    time_s: state.time_s,
                })
                .map_err(|e| e.to_string())?;
            let t1 = Instant::now();
            let (obs, stats) = self.detector.detect(frame).map_err(|e| e.to_string())?;
            self.totals.add(stats, t1.elapsed());
            tracing::debug!(
                frame = state.tick,
                render_us = (t1 - t0).as_micros() as u64,
                detect_us = t1.elapsed().as_micros() as u64,
                markers = stats.markers,
                "frame rendered and detected"
            );
            self.totals.render_us += (t1 - t0).as_micros() as u64;
            Ok(obs)
        }
        fn detail(&self) -> CameraDetail {
            self.totals.detail()
        }
        fn kind(&self) -> &'static str {
            "rendered"
        }
        fn jpeg(&mut self, quality: i32) -> Option<Result<Jpeg, String>> {
            let frame = self.renderer.last_frame()?;
            Some(crate::vision::encode_jpeg(frame, quality).map_err(|e| e.to_string()))
        }
    }
}

#[cfg(feature = "opencv")]
pub use self::capture::*;

/// The capture camera's pure step: the frames the capture thread detected
/// (or its news of a lost, recovered, ended or failed source) in, the
/// messages to publish out. The frame numbering, the counters, the
/// detection totals and the lost-camera state live here; the shell only
/// runs the thread, logs and publishes.
#[cfg(feature = "opencv")]
mod capture {
    use std::time::Duration;

    use protocol::CameraImage;

    use super::*;
    use crate::vision::detect::DetectionStats;

    /// One detected frame, as the capture thread hands it over.
    #[derive(Debug, Clone, PartialEq)]
    pub struct CapturedFrame {
        /// What the detector saw.
        pub observations: ImageObservations,
        /// When the frame was grabbed (UNIX seconds).
        pub capture_time_s: f64,
        /// The detector's counts for it.
        pub stats: DetectionStats,
        /// How long the detection took.
        pub detect: Duration,
        /// Its pixels, when an image was due.
        pub jpeg: Option<Jpeg>,
    }

    /// What the capture camera's step takes.
    #[derive(Debug, Clone, PartialEq)]
    pub enum CaptureInput {
        /// A detected frame.
        Frame(CapturedFrame),
        /// A live source was lost (why); it is being reopened.
        Lost(String),
        /// The lost source is back.
        Back,
        /// A file or folder source ended.
        End,
        /// The source or the detector failed for good (why).
        Failed(String),
        /// The periodic status is due.
        Status,
    }

    /// What the capture camera publishes.
    #[derive(Debug, Clone, PartialEq)]
    pub enum CaptureMessage {
        /// A frame's image points.
        Points(ImagePoints),
        /// A frame's pixels, for the operator.
        Image(CameraImage),
    }

    impl Step for CaptureNode {
        type Input = CaptureInput;
        type Message = CaptureMessage;

        /// One input (the frames carry their own capture time).
        fn step(&mut self, _now: Now, input: CaptureInput) -> Outputs<CaptureMessage> {
            let line = match &input {
                CaptureInput::Frame(_) | CaptureInput::Status => None,
                CaptureInput::Lost(why) => {
                    Some((Level::Warn, format!("camera lost, retrying: {why}")))
                }
                CaptureInput::Back => Some((Level::Info, "camera back".to_string())),
                CaptureInput::End => Some((Level::Info, "end of the source".to_string())),
                CaptureInput::Failed(why) => Some((Level::Warn, format!("camera failed: {why}"))),
            };
            let o = self.on_input(input);
            let mut out = Outputs::messages(o.points.map(CaptureMessage::Points));
            out.messages.extend(o.image.map(CaptureMessage::Image));
            out.status = o.status;
            out.end = o.done;
            match line {
                Some((level, text)) => out.log(level, text),
                None => out,
            }
        }

        fn status(&self, final_report: bool) -> NodeStatus {
            CaptureNode::status(self, final_report)
        }
    }

    /// What one input makes the capture camera publish.
    #[derive(Debug, Clone, Default, PartialEq)]
    pub struct CaptureOutput {
        /// The frame's image points.
        pub points: Option<ImagePoints>,
        /// Its pixels, for the operator.
        pub image: Option<CameraImage>,
        /// A status report due now (the camera lost or back).
        pub status: Option<NodeStatus>,
        /// The node is done: cleanly (the source ended) or with this failure.
        pub done: Option<Result<(), String>>,
    }

    /// The capture camera node.
    #[derive(Debug, Clone)]
    pub struct CaptureNode {
        camera_id: String,
        counters: Counters,
        totals: DetectionTotals,
        lost: u64,
        problem: Option<String>,
        frame: u64,
    }

    impl CaptureNode {
        /// A camera publishing as `camera_id`, its first frame numbered 0.
        pub fn new(camera_id: &str) -> Self {
            Self {
                camera_id: camera_id.to_string(),
                counters: Counters::default(),
                totals: DetectionTotals::default(),
                lost: 0,
                problem: None,
                frame: 0,
            }
        }

        /// Takes one input.
        pub fn on_input(&mut self, input: CaptureInput) -> CaptureOutput {
            let mut out = CaptureOutput::default();
            match input {
                CaptureInput::Frame(f) => {
                    self.counters.received += 1;
                    self.totals.add(f.stats, f.detect);
                    let points = ImagePoints {
                        camera_id: self.camera_id.clone(),
                        frame: self.frame,
                        capture_time_s: f.capture_time_s,
                        observations: f.observations,
                    };
                    self.frame += 1;
                    self.counters.sent += 1;
                    out.image = f.jpeg.map(|j| j.into_image(&points));
                    out.points = Some(points);
                }
                CaptureInput::Lost(why) => {
                    self.lost += 1;
                    self.problem = Some(format!("camera lost: {why}"));
                    out.status = Some(self.status(false));
                }
                CaptureInput::Back => {
                    self.problem = None;
                    out.status = Some(self.status(false));
                }
                CaptureInput::End => out.done = Some(Ok(())),
                CaptureInput::Status => out.status = Some(self.status(false)),
                CaptureInput::Failed(why) => {
                    self.problem = Some(why.clone());
                    out.done = Some(Err(why));
                }
            }
            out
        }

        /// The node's status (`final_report` for the last one).
        pub fn status(&self, final_report: bool) -> NodeStatus {
            NodeStatus {
                role: Role::Camera,
                id: self.camera_id.clone(),
                counters: self.counters,
                detail: NodeDetail::Camera(CameraDetail {
                    camera_lost: self.lost,
                    ..self.totals.detail()
                }),
                problem: self.problem.clone(),
                final_report,
            }
        }

        /// The message counters.
        pub fn counters(&self) -> Counters {
            self.counters
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use protocol::{ImageFormat, ImageSize};

        fn frame(t: f64, markers: u32, jpeg: bool) -> CaptureInput {
            CaptureInput::Frame(CapturedFrame {
                observations: ImageObservations {
                    image_size: ImageSize::new(640, 480),
                    robots: vec![],
                    landmarks: vec![],
                },
                capture_time_s: t,
                stats: DetectionStats {
                    markers,
                    unknown: 1,
                    duplicates: 0,
                },
                detect: Duration::from_micros(300 * u64::from(markers)),
                jpeg: jpeg.then(|| Jpeg {
                    width: 640,
                    height: 480,
                    data: vec![0xff, 0xd8],
                }),
            })
        }

        fn detail(s: &NodeStatus) -> CameraDetail {
            match &s.detail {
                NodeDetail::Camera(d) => *d,
                other => panic!("not a camera's detail: {other:?}"),
            }
        }

        #[test]
        fn frames_are_numbered_counted_and_their_image_is_theirs() {
            let mut node = CaptureNode::new("cam3");
            let a = node.on_input(frame(10.0, 2, false));
            let b = node.on_input(frame(10.1, 4, true));
            let (pa, pb) = (a.points.unwrap(), b.points.unwrap());
            assert_eq!((pa.frame, pb.frame), (0, 1));
            assert_eq!((pa.camera_id.as_str(), pb.capture_time_s), ("cam3", 10.1));
            assert!(a.image.is_none());
            let image = b.image.unwrap();
            assert_eq!((image.frame, image.capture_time_s), (1, 10.1));
            assert_eq!((image.format, image.data.len()), (ImageFormat::Jpeg, 2));
            let s = node.status(false);
            assert_eq!((s.counters.received, s.counters.sent), (2, 2));
            let d = detail(&s);
            // 2 + 4 markers; (600 + 1200) / 2 us.
            assert_eq!((d.frames_detected, d.markers, d.unknown_markers), (2, 6, 2));
            assert_eq!(d.detect_us_mean, 900);
            assert!(a.status.is_none() && a.done.is_none());
        }

        #[test]
        fn a_lost_camera_is_reported_counted_and_cleared_when_back() {
            let mut node = CaptureNode::new("cam0");
            let lost = node.on_input(CaptureInput::Lost("no signal".into()));
            let s = lost.status.expect("reported at once");
            assert_eq!(s.problem.as_deref(), Some("camera lost: no signal"));
            assert_eq!(detail(&s).camera_lost, 1);
            assert!(lost.points.is_none());
            node.on_input(CaptureInput::Back);
            node.on_input(CaptureInput::Lost("again".into()));
            let back = node.on_input(CaptureInput::Back).status.unwrap();
            assert_eq!((back.problem.clone(), detail(&back).camera_lost), (None, 2));
            // Numbering goes on across the loss.
            node.on_input(frame(1.0, 1, false));
            assert_eq!(node.on_input(frame(1.1, 1, false)).points.unwrap().frame, 1);
        }

        #[test]
        fn the_end_is_clean_and_a_failure_is_the_last_reports_problem() {
            let mut node = CaptureNode::new("cam0");
            assert_eq!(node.on_input(CaptureInput::End).done, Some(Ok(())));
            let out = node.on_input(CaptureInput::Failed("detector: bad frame".into()));
            assert_eq!(out.done, Some(Err("detector: bad frame".into())));
            let last = node.status(true);
            assert!(last.final_report);
            assert_eq!(last.problem.as_deref(), Some("detector: bad frame"));
        }

        /// Through the one step: a frame with pixels is its points then
        /// its image, a loss is its status and a warning, the end ends.
        #[test]
        fn the_step_hands_the_shell_what_to_publish() {
            let mut node = CaptureNode::new("cam1");
            let now = Now::same(0.0);
            let out = node.step(now, frame(5.0, 1, true));
            match out.messages.as_slice() {
                [CaptureMessage::Points(p), CaptureMessage::Image(i)] => {
                    assert_eq!((p.frame, i.frame, i.capture_time_s), (0, 0, 5.0));
                }
                other => panic!("{other:?}"),
            }
            assert!(out.log.is_empty() && out.end.is_none());
            let lost = node.step(now, CaptureInput::Lost("unplugged".into()));
            assert!(lost.messages.is_empty());
            assert_eq!(lost.log[0].level, Level::Warn);
            assert_eq!(lost.log[0].text, "camera lost, retrying: unplugged");
            assert_eq!(lost.status.map(|s| detail(&s).camera_lost), Some(1));
            let due = node
                .step(now, CaptureInput::Status)
                .status
                .expect("the status");
            assert!(!due.final_report);
            assert_eq!(node.step(now, CaptureInput::End).end, Some(Ok(())));
        }
    }
}

#[cfg(test)]
mod occlusion_tests {
    use super::Occlusion;

    #[test]
    fn occlusions_parse_and_print_the_same() {
        let o: Occlusion = "2:20-22.5".parse().expect("parses");
        assert_eq!(
            o,
            Occlusion {
                robot: 2,
                from_s: 20.0,
                to_s: 22.5
            }
        );
        assert_eq!(o.to_string().parse::<Occlusion>(), Ok(o));
        assert!(o.hides(2, 20.0) && o.hides(2, 22.4) && !o.hides(2, 22.5) && !o.hides(1, 21.0));
        for bad in ["2", "2:20", "x:1-2", "2:3-1", "2:1-inf"] {
            assert!(bad.parse::<Occlusion>().is_err(), "{bad}");
        }
    }
}
