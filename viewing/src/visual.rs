//! Foxglove's view of a run, pure: the system's messages in, Foxglove's
//! well-known messages out (protobuf, encoded by the `foxglove` crate with
//! its own schemas), plus plain JSON channels Foxglove plots directly.
//! The recorder writes the output into the run's MCAP file beside the
//! project's own channels; `rendezvous view` serves the same output live
//! over Foxglove's WebSocket protocol. Times are passed in (the reception
//! time of the message that caused an output); nothing here reads a clock
//! or does I/O.
//!
//! Channels (frame tree and contents in `docs/RECORDING.md`):
//!
//! | topic | schema | from |
//! |---|---|---|
//! | `/floor/scene` | `foxglove.SceneUpdate` | world state (robots, landmarks, the camera's frustum and footprint, and with several cameras each one's as `camera/<id>`; the paths once per world second), controller status (desired points, target formation) |
//! | `/floor/tf` | `foxglove.FrameTransforms` | `floor` -> `camera` (and `camera/<id>` for each further camera), `floor` -> `robot/N` |
//! | `/camera/image` | `foxglove.CompressedImage` | the camera's own JPEG frames (`camera/<id>/image`: rendered or real camera), else a PNG drawn from the observations (rate-limited) |
//! | `/camera/annotations` | `foxglove.ImageAnnotations` | detected points, front points, landmark outline, desired pixels; with several cameras, the unit's robots driven and its `V_j` |
//! | `/camera/<id>/image`, `/camera/<id>/annotations` | the same | each further camera of several ([`Visualizer::camera_topics`]) |
//! | `/plot/controller` | JSON | formation and distance error, scale, rotation, step |
//! | `/plot/robot/N` | JSON | commanded v and omega (from the status), frame -> status latency |
//!
//! In a simulation the floor scene is the world's ground truth, and the
//! desired points are the controller's desired pixels cast through the
//! true camera onto the floor. Without a world (a real lab), the floor
//! frame is the controller's rectified frame and the robots are where the
//! controller has them.

use std::collections::{BTreeMap, HashMap, VecDeque};

use foxglove::messages::{
    ArrowPrimitive, CircleAnnotation, Color, CompressedImage, CylinderPrimitive, FrameTransform,
    FrameTransforms, ImageAnnotations, LinePrimitive, Point2, Point3, PointsAnnotation, Pose,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextAnnotation, TextPrimitive,
    Timestamp, Vector3,
};
use foxglove::{Encode, Schema};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3 as V3};
use protocol::camera_model::pixel_to_floor;
use protocol::{CameraPose, ControllerStatus, ImagePoints, Intrinsics, RobotId, WorldState};
use serde::Serialize;

use crate::message::AnyMessage;

/// The floor scene's topic.
pub const SCENE: &str = "/floor/scene";
/// The frame transforms' topic.
pub const TF: &str = "/floor/tf";
/// The camera image's topic.
pub const IMAGE: &str = "/camera/image";
/// The image annotations' topic.
pub const ANNOTATIONS: &str = "/camera/annotations";
/// The controller's plot channel.
pub const PLOT_CONTROLLER: &str = "/plot/controller";
/// The per-robot plot channels' prefix (`/plot/robot/3`).
pub const PLOT_ROBOT: &str = "/plot/robot/";

/// World seconds between two sends of the robots' paths.
const PATHS_PERIOD_S: f64 = 1.0;

/// How long after the first image points the view starts drawing images
/// of its own (a camera with pixels has sent one by then).
const DRAW_AFTER_NS: u64 = 500_000_000;

/// The root frame: the floor (the world's frame in a simulation, the
/// controller's rectified frame otherwise).
pub const FLOOR_FRAME: &str = "floor";
/// The camera's optical frame: x right, y down, z forward.
pub const CAMERA_FRAME: &str = "camera";

/// Which topics and frame one camera's images go to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraTopics {
    /// Its images' topic.
    pub image: String,
    /// Its annotations' topic.
    pub annotations: String,
    /// Its optical frame.
    pub frame: String,
}

impl CameraTopics {
    /// The first (or only) camera's: [`IMAGE`], [`ANNOTATIONS`],
    /// [`CAMERA_FRAME`].
    pub fn first() -> Self {
        Self {
            image: IMAGE.into(),
            annotations: ANNOTATIONS.into(),
            frame: CAMERA_FRAME.into(),
        }
    }

    /// A further camera's: `/camera/<id>/image`, `/camera/<id>/annotations`,
    /// frame `camera/<id>`.
    pub fn further(id: &str) -> Self {
        Self {
            image: format!("/camera/{id}/image"),
            annotations: format!("/camera/{id}/annotations"),
            frame: format!("{CAMERA_FRAME}/{id}"),
        }
    }
}

/// What the view keeps of each camera's images.
#[derive(Debug, Clone, Default)]
struct CameraImages {
    last_image_ns: Option<u64>,
    // It sends pixels of its own: nothing is drawn for it.
    pixels: bool,
    first_points_ns: Option<u64>,
}

/// A robot's frame id.
pub fn robot_frame(id: RobotId) -> String {
    format!("robot/{id}")
}

/// One Foxglove message, encoded, with what a sink needs to make its
/// channel.
#[derive(Debug, Clone)]
pub struct Output {
    /// Channel topic.
    pub topic: String,
    /// Message encoding (`protobuf` or `json`).
    pub encoding: String,
    /// Its schema (Foxglove's own for the well-known types).
    pub schema: Schema,
    /// The encoded message.
    pub data: Vec<u8>,
    /// Log time, UNIX nanoseconds (the reception time of its cause).
    pub log_time_ns: u64,
}

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Drawn camera images per second of log time at most; 0 for none.
    pub image_hz: f64,
    /// The discs' radius, metres.
    pub robot_radius_m: f64,
    /// Path samples kept per robot (one per 0.1 s of world time).
    pub path_points: usize,
    /// Messages per second of log time at most on each topic; 0 for all
    /// (the recorder keeps all; the live view needs no more than a screen
    /// shows).
    pub max_hz: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            image_hz: 5.0,
            robot_radius_m: 0.0625,
            path_points: 3000,
            max_hz: 0.0,
        }
    }
}

/// The controller's numbers, one message per status.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct ControllerPlot {
    /// The frame answered.
    pub frame: u64,
    /// 1 or 2; 0 for an unusable frame.
    pub step: u8,
    /// Formation error, percent.
    pub formation_error_percent: Option<f64>,
    /// Inter-robot distance error, percent.
    pub distance_error_percent: Option<f64>,
    /// The robots' similarity's scale `s`.
    pub scale: Option<f64>,
    /// Its rotation `theta`, radians.
    pub rotation_rad: Option<f64>,
    /// Robots commanded.
    pub robots: usize,
    /// Target robots not seen.
    pub missing: usize,
    /// The operator's emergency stop is latched (every robot stopped).
    pub estopped: bool,
}

/// One robot's command, from each controller status.
#[derive(Debug, Clone, Serialize, schemars::JsonSchema)]
pub struct RobotPlot {
    /// Robot id.
    pub robot_id: RobotId,
    /// The frame it answers.
    pub frame: u64,
    /// Commanded linear speed, m/s.
    pub linear_mps: f64,
    /// Commanded angular speed, rad/s.
    pub angular_radps: f64,
    /// From the frame's points to the controller's status for it
    /// (published after its commands), both as received here,
    /// milliseconds.
    pub latency_ms: Option<f64>,
}

/// Counts of what was drawn and skipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Messages in.
    pub messages: u64,
    /// Foxglove messages out.
    pub outputs: u64,
    /// Images drawn.
    pub images: u64,
    /// Images skipped because the sink was under pressure.
    pub images_dropped: u64,
}

/// The state the view needs across messages.
#[derive(Debug)]
pub struct Visualizer {
    options: Options,
    world: Option<WorldState>,
    status: Option<ControllerStatus>,
    // Robot id -> rank (colour), in order of first appearance.
    ranks: BTreeMap<RobotId, usize>,
    paths: BTreeMap<RobotId, VecDeque<[f64; 2]>>,
    last_path_time: Option<f64>,
    last_paths_time: Option<f64>,
    // A travelling formation's reference centre so far, on the landmark
    // frame (from the controller's status), one point per 2 mm.
    reference: VecDeque<[f64; 2]>,
    // Frame number -> reception time of its points, for latencies.
    frames: VecDeque<(u64, u64)>,
    // World tick -> the true camera then, the latest last: the controller's
    // desired pixels of a frame are cast through the camera that took it
    // (its status can arrive after the next world state).
    cameras: VecDeque<(u64, CameraPose, Intrinsics)>,
    image_encoding_failed: bool,
    // Camera id -> its images' state.
    images: HashMap<String, CameraImages>,
    // The camera on the first topics: the world's first of several, else
    // the first heard (`None`: one camera, or none heard yet).
    first_camera: Option<String>,
    // Each camera's control unit's last view (several cameras).
    units: BTreeMap<String, protocol::UnitStatus>,
    unwanted: Vec<String>,
    last_sent: HashMap<String, u64>,
    schemas: HashMap<&'static str, Schema>,
    counts: Counts,
}

/// World states whose camera is kept for casting desired pixels: a status
/// answers one of the last few frames.
const CAMERAS_KEPT: usize = 64;

/// The reference trail's spacing, metres.
const REFERENCE_STEP_M: f64 = 0.002;

fn timestamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

fn rgba(c: plotters::style::RGBColor, a: f64) -> Option<Color> {
    Some(Color {
        r: f64::from(c.0) / 255.0,
        g: f64::from(c.1) / 255.0,
        b: f64::from(c.2) / 255.0,
        a,
    })
}

fn grey(v: f64, a: f64) -> Option<Color> {
    Some(Color {
        r: v,
        g: v,
        b: v,
        a,
    })
}

fn yaw(angle: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (angle / 2.0).sin(),
        w: (angle / 2.0).cos(),
    }
}

fn pose(x: f64, y: f64, z: f64, q: Quaternion) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(q),
    })
}

/// The camera's colour in the scene.
fn camera_colour(a: f64) -> Option<Color> {
    Some(Color {
        r: 1.0,
        g: 0.85,
        b: 0.2,
        a,
    })
}

/// A line on the floor frame (scale-invariant thickness, pixels).
fn line(
    kind: foxglove::messages::line_primitive::Type,
    thickness: f64,
    points: Vec<Point3>,
    color: Option<Color>,
) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: pose(0.0, 0.0, 0.0, yaw(0.0)),
        thickness,
        scale_invariant: true,
        points,
        color,
        ..Default::default()
    }
}

fn p3(x: f64, y: f64, z: f64) -> Point3 {
    Point3 { x, y, z }
}

/// The points in counter-clockwise order around their centroid (a convex
/// polygon's outline from its corners in any order).
fn around(mut points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    let n = points.len().max(1) as f64;
    let cx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let cy = points.iter().map(|p| p[1]).sum::<f64>() / n;
    points.sort_by(|a, b| {
        let ta = (a[1] - cy).atan2(a[0] - cx);
        let tb = (b[1] - cy).atan2(b[0] - cx);
        ta.total_cmp(&tb)
    });
    points
}

/// The camera's rotation from its optical frame to the floor's.
fn camera_to_floor(pose: &CameraPose) -> Rotation3<f64> {
    // Orthonormal by construction (the world builds it so): taken as it
    // is, not re-orthogonalised (an iterative fit from the identity fails
    // on the half-turn of a camera looking straight down).
    let r = Matrix3::from_row_slice(&pose.world_to_camera.concat());
    Rotation3::from_matrix_unchecked(r.transpose())
}

impl Visualizer {
    /// A view with nothing seen yet.
    pub fn new(options: Options) -> Self {
        let mut schemas = HashMap::new();
        let json_schema = |v: schemars::Schema, name: &str| Schema {
            name: name.to_string(),
            encoding: "jsonschema".into(),
            data: serde_json::to_vec(&v).unwrap_or_default().into(),
        };
        schemas.insert(
            "ControllerPlot",
            json_schema(
                schemars::schema_for!(ControllerPlot),
                "rendezvous.ControllerPlot",
            ),
        );
        schemas.insert(
            "RobotPlot",
            json_schema(schemars::schema_for!(RobotPlot), "rendezvous.RobotPlot"),
        );
        Self {
            options,
            world: None,
            status: None,
            ranks: BTreeMap::new(),
            paths: BTreeMap::new(),
            last_path_time: None,
            last_paths_time: None,
            reference: VecDeque::new(),
            frames: VecDeque::new(),
            cameras: VecDeque::new(),
            image_encoding_failed: false,
            images: HashMap::new(),
            first_camera: None,
            units: BTreeMap::new(),
            unwanted: Vec::new(),
            last_sent: HashMap::new(),
            schemas,
            counts: Counts::default(),
        }
    }

    /// What it has done so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// The topics of camera `id`'s images: the first topics
    /// ([`CameraTopics::first`]) for the world's first camera of several
    /// (or its only one), and without a world for the first camera heard;
    /// every other camera's of its own ([`CameraTopics::further`]).
    pub fn camera_topics(&mut self, id: &str) -> CameraTopics {
        if self.is_first_camera(id) {
            CameraTopics::first()
        } else {
            CameraTopics::further(id)
        }
    }

    fn is_first_camera(&mut self, id: &str) -> bool {
        if let Some(w) = &self.world {
            return w.views.first().is_none_or(|v| v.id == id);
        }
        self.first_camera.get_or_insert_with(|| id.to_string()) == id
    }

    fn rank(&mut self, id: RobotId) -> usize {
        let n = self.ranks.len();
        *self.ranks.entry(id).or_insert(n)
    }

    fn colour(&self, id: RobotId) -> plotters::style::RGBColor {
        crate::palette::colour(self.ranks.get(&id).copied().unwrap_or(0))
    }

    fn proto<M: Encode>(&mut self, topic: &str, m: &M, t: u64, out: &mut Vec<Output>) {
        if !self.admit(topic, t) {
            return;
        }
        let mut data = Vec::with_capacity(m.encoded_len().unwrap_or(256));
        if m.encode(&mut data).is_err() {
            return;
        }
        let Some(schema) = M::get_schema() else {
            return;
        };
        self.counts.outputs += 1;
        out.push(Output {
            topic: topic.to_string(),
            encoding: M::get_message_encoding(),
            schema,
            data,
            log_time_ns: t,
        });
    }

    fn json<M: Serialize>(
        &mut self,
        topic: String,
        kind: &'static str,
        m: &M,
        t: u64,
        out: &mut Vec<Output>,
    ) {
        if !self.admit(&topic, t) {
            return;
        }
        let (Ok(data), Some(schema)) = (serde_json::to_vec(m), self.schemas.get(kind)) else {
            return;
        };
        self.counts.outputs += 1;
        out.push(Output {
            topic,
            encoding: "json".into(),
            schema: schema.clone(),
            data,
            log_time_ns: t,
        });
    }

    /// Whether a message on `topic` at `t` goes out: someone reads the
    /// topic, and its rate limit allows it (which then counts it sent).
    fn admit(&mut self, topic: &str, t: u64) -> bool {
        if !self.wants(topic) {
            return false;
        }
        if self.options.max_hz > 0.0 {
            let period = (1e9 / self.options.max_hz) as u64;
            match self.last_sent.get_mut(topic) {
                Some(last) if t.saturating_sub(*last) < period => return false,
                Some(last) => *last = t,
                None => {
                    self.last_sent.insert(topic.to_string(), t);
                }
            }
        }
        true
    }

    fn wants(&self, topic: &str) -> bool {
        self.unwanted.is_empty() || !self.unwanted.iter().any(|u| u == topic)
    }

    /// Topics nobody reads now (the live view without a subscriber): they
    /// are not encoded, and no image is drawn for them; the state (paths,
    /// last status) is kept up all the same.
    pub fn set_unwanted(&mut self, topics: Vec<String>) {
        self.unwanted = topics;
    }

    /// One message received at `log_time_ns` (UNIX ns); `pressure`: the
    /// sink is behind, so an image that is due is skipped (and counted).
    /// Returns the Foxglove messages it gives.
    pub fn on_message(
        &mut self,
        msg: &AnyMessage,
        log_time_ns: u64,
        pressure: bool,
    ) -> Vec<Output> {
        self.counts.messages += 1;
        let mut out = Vec::new();
        match msg {
            AnyMessage::World(w) => self.on_world(w, log_time_ns, &mut out),
            AnyMessage::Points(p) => self.on_points(p, log_time_ns, pressure, &mut out),
            AnyMessage::Status(s) => self.on_status(s, log_time_ns, &mut out),
            AnyMessage::Image(i) => {
                // A camera with pixels: its images replace the drawn ones.
                let topics = self.camera_topics(&i.camera_id);
                self.images.entry(i.camera_id.clone()).or_default().pixels = true;
                self.counts.images += 1;
                let image = CompressedImage {
                    timestamp: timestamp(log_time_ns),
                    frame_id: topics.frame,
                    data: i.data.clone().into(),
                    format: i.format.as_str().into(),
                };
                self.proto(&topics.image, &image, log_time_ns, &mut out);
            }
            AnyMessage::Unit(u) => {
                for r in &u.seen {
                    self.rank(*r);
                }
                self.units.insert(u.camera_id.clone(), u.clone());
            }
            _ => {}
        }
        out
    }

    fn on_world(&mut self, w: &WorldState, t: u64, out: &mut Vec<Output>) {
        for r in &w.robots {
            self.rank(r.pose.id);
        }
        // Paths: one sample per 0.1 s of world time.
        let sample = match self.last_path_time {
            Some(last) => w.time_s < last || w.time_s - last >= 0.1 - 1e-9,
            None => true,
        };
        if sample {
            if self.last_path_time.is_some_and(|last| w.time_s < last) {
                self.paths.clear(); // a new run
            }
            self.last_path_time = Some(w.time_s);
            for r in &w.robots {
                let path = self.paths.entry(r.pose.id).or_default();
                path.push_back([r.pose.x_m, r.pose.y_m]);
                while path.len() > self.options.path_points.max(2) {
                    path.pop_front();
                }
            }
        }
        // Transforms.
        let mut transforms = vec![camera_transform(&w.camera, CAMERA_FRAME, t)];
        for v in w.views.iter().skip(1) {
            transforms.push(camera_transform(
                &v.camera,
                &CameraTopics::further(&v.id).frame,
                t,
            ));
        }
        for r in &w.robots {
            transforms.push(FrameTransform {
                timestamp: timestamp(t),
                parent_frame_id: FLOOR_FRAME.into(),
                child_frame_id: robot_frame(r.pose.id),
                translation: Some(Vector3 {
                    x: r.pose.x_m,
                    y: r.pose.y_m,
                    z: 0.0,
                }),
                rotation: Some(yaw(r.pose.heading_rad)),
            });
        }
        self.proto(TF, &FrameTransforms { transforms }, t, out);
        // The scene.
        let mut entities: Vec<SceneEntity> = w
            .robots
            .iter()
            .map(|r| {
                self.robot_entity(
                    r.pose.id,
                    [r.pose.x_m, r.pose.y_m, r.pose.heading_rad],
                    vec![kv("pose", "ground truth"), kv("tick", w.tick)],
                    t,
                )
            })
            .collect();
        entities.push(self.landmark_entity(&w.landmarks, t));
        entities.push(camera_entity(&w.camera, &w.intrinsics, "camera", t));
        // Several cameras: each further one's footprint too (the first is
        // `camera` above).
        for v in w.views.iter().skip(1) {
            entities.push(camera_entity(
                &v.camera,
                &v.intrinsics,
                &format!("camera/{}", v.id),
                t,
            ));
        }
        // The paths grow with the run: sent once per second of world time
        // (an entity stays until replaced), not with every frame.
        let paths_due = match self.last_paths_time {
            Some(last) => w.time_s < last || w.time_s - last >= PATHS_PERIOD_S - 1e-9,
            None => true,
        };
        if paths_due {
            self.last_paths_time = Some(w.time_s);
            entities.push(self.paths_entity(t));
        }
        if self.cameras.back().is_some_and(|(tick, ..)| *tick > w.tick) {
            // A new run (ticks start again).
            self.cameras.clear();
        }
        self.cameras.push_back((w.tick, w.camera, w.intrinsics));
        while self.cameras.len() > CAMERAS_KEPT {
            self.cameras.pop_front();
        }
        self.world = Some(w.clone());
        if let Some(d) = self.desired_entity(t) {
            entities.push(d);
        }
        entities.extend(self.reference_entity(w, t));
        let scene = SceneUpdate {
            deletions: Vec::new(),
            entities,
        };
        self.proto(SCENE, &scene, t, out);
    }

    /// One robot: a disc, an arrow along its heading and its id;
    /// `metadata` says where the pose comes from.
    fn robot_entity(
        &self,
        id: RobotId,
        pose3: [f64; 3],
        metadata: Vec<foxglove::messages::KeyValuePair>,
        t: u64,
    ) -> SceneEntity {
        let c = self.colour(id);
        let r = self.options.robot_radius_m;
        let [x, y, h] = pose3;
        SceneEntity {
            timestamp: timestamp(t),
            frame_id: FLOOR_FRAME.into(),
            id: robot_frame(id),
            frame_locked: false,
            metadata,
            cylinders: vec![CylinderPrimitive {
                pose: pose(x, y, 0.01, yaw(h)),
                size: Some(Vector3 {
                    x: 2.0 * r,
                    y: 2.0 * r,
                    z: 0.02,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba(c, 0.8),
            }],
            arrows: vec![ArrowPrimitive {
                pose: pose(x, y, 0.025, yaw(h)),
                shaft_length: 1.2 * r,
                shaft_diameter: 0.2 * r,
                head_length: 0.6 * r,
                head_diameter: 0.5 * r,
                color: grey(0.05, 1.0),
            }],
            texts: vec![TextPrimitive {
                pose: pose(x, y, 0.06, yaw(0.0)),
                billboard: true,
                font_size: 14.0,
                scale_invariant: true,
                color: grey(1.0, 1.0),
                text: id.to_string(),
            }],
            ..Default::default()
        }
    }

    fn landmark_entity(&self, landmarks: &[(u32, [f64; 2])], t: u64) -> SceneEntity {
        let outline = around(landmarks.iter().map(|l| l.1).collect());
        SceneEntity {
            timestamp: timestamp(t),
            frame_id: FLOOR_FRAME.into(),
            id: "landmarks".into(),
            spheres: landmarks
                .iter()
                .map(|(_, p)| SpherePrimitive {
                    pose: pose(p[0], p[1], 0.0, yaw(0.0)),
                    size: Some(Vector3 {
                        x: 0.06,
                        y: 0.06,
                        z: 0.06,
                    }),
                    color: grey(0.95, 1.0),
                })
                .collect(),
            texts: landmarks
                .iter()
                .map(|(id, p)| TextPrimitive {
                    pose: pose(p[0], p[1], 0.08, yaw(0.0)),
                    billboard: true,
                    font_size: 12.0,
                    scale_invariant: true,
                    color: grey(0.8, 1.0),
                    text: format!("L{id}"),
                })
                .collect(),
            lines: vec![line(
                foxglove::messages::line_primitive::Type::LineLoop,
                2.0,
                outline.iter().map(|p| p3(p[0], p[1], 0.001)).collect(),
                grey(0.9, 0.8),
            )],
            ..Default::default()
        }
    }

    fn paths_entity(&self, t: u64) -> SceneEntity {
        SceneEntity {
            timestamp: timestamp(t),
            frame_id: FLOOR_FRAME.into(),
            id: "paths".into(),
            lines: self
                .paths
                .iter()
                .map(|(id, path)| {
                    line(
                        foxglove::messages::line_primitive::Type::LineStrip,
                        1.5,
                        path.iter().map(|p| p3(p[0], p[1], 0.002)).collect(),
                        rgba(self.colour(*id), 0.7),
                    )
                })
                .collect(),
            ..Default::default()
        }
    }

    /// A travelling formation's reference so far (a white trail) and now
    /// (a ring), on the world's floor: the landmark frame's points
    /// shifted by the first landmark's floor position (the scenario's
    /// `c0`). None without a motion.
    fn reference_entity(&self, w: &WorldState, t: u64) -> Option<SceneEntity> {
        let now = self.status.as_ref()?.motion?.centre_m;
        let [x0, y0] = w.landmarks.first().map_or([0.0, 0.0], |l| l.1);
        let mut trail: Vec<Point3> = self
            .reference
            .iter()
            .map(|p| p3(x0 + p[0], y0 + p[1], 0.0025))
            .collect();
        trail.push(p3(x0 + now[0], y0 + now[1], 0.0025));
        let ring: Vec<Point3> = (0..=24)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 24.0;
                p3(
                    x0 + now[0] + 0.02 * a.cos(),
                    y0 + now[1] + 0.02 * a.sin(),
                    0.0025,
                )
            })
            .collect();
        Some(SceneEntity {
            timestamp: timestamp(t),
            frame_id: FLOOR_FRAME.into(),
            id: "reference".into(),
            lines: vec![
                line(
                    foxglove::messages::line_primitive::Type::LineStrip,
                    1.0,
                    trail,
                    grey(1.0, 0.6),
                ),
                line(
                    foxglove::messages::line_primitive::Type::LineStrip,
                    1.5,
                    ring,
                    grey(1.0, 0.9),
                ),
            ],
            ..Default::default()
        })
    }

    /// The desired points on the floor: in a simulation, the controller's
    /// desired pixels cast through the world's true camera of the frame
    /// they answer (none while that camera is unknown: a cast through
    /// another frame's camera would move them with the camera); else the
    /// controller's floor frame.
    fn desired_points(&self) -> Vec<(RobotId, [f64; 2])> {
        let Some(s) = &self.status else {
            return Vec::new();
        };
        let camera = match &self.world {
            Some(_) => match self
                .cameras
                .iter()
                .rev()
                .find(|(tick, ..)| *tick == s.frame)
            {
                Some((_, pose, k)) => Some((pose, k)),
                None => return Vec::new(),
            },
            None => None,
        };
        s.robots
            .iter()
            .filter_map(|r| {
                let p = match camera {
                    Some((pose, k)) => {
                        let [u, v] = r.desired_px?;
                        pixel_to_floor(pose, k, u, v).0?
                    }
                    None => r.desired_floor?,
                };
                Some((r.id, p))
            })
            .collect()
    }

    fn desired_entity(&self, t: u64) -> Option<SceneEntity> {
        let desired = self.desired_points();
        if desired.is_empty() {
            return None;
        }
        let r = self.options.robot_radius_m;
        // A translucent disc of the robot's size and colour at each.
        let discs: Vec<CylinderPrimitive> = desired
            .iter()
            .map(|(id, p)| CylinderPrimitive {
                pose: pose(p[0], p[1], 0.003, yaw(0.0)),
                size: Some(Vector3 {
                    x: 2.0 * r,
                    y: 2.0 * r,
                    z: 0.004,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: rgba(self.colour(*id), 0.35),
            })
            .collect();
        let mut lines = Vec::new();
        // The target formation: its points joined in target order.
        if desired.len() >= 2 {
            lines.push(line(
                foxglove::messages::line_primitive::Type::LineLoop,
                1.0,
                desired.iter().map(|(_, p)| p3(p[0], p[1], 0.003)).collect(),
                grey(1.0, 0.5),
            ));
        }
        let frame = self.status.as_ref().map_or(0, |s| s.frame);
        Some(SceneEntity {
            timestamp: timestamp(t),
            frame_id: FLOOR_FRAME.into(),
            id: "desired".into(),
            // The camera frame whose status they are.
            metadata: vec![kv("frame", frame)],
            cylinders: discs,
            lines,
            ..Default::default()
        })
    }

    fn on_points(&mut self, p: &ImagePoints, t: u64, pressure: bool, out: &mut Vec<Output>) {
        self.frames.push_back((p.frame, t));
        while self.frames.len() > 256 {
            self.frames.pop_front();
        }
        for r in &p.observations.robots {
            self.rank(r.id);
        }
        // A camera with pixels sends its first image with its first frame:
        // nothing is drawn for the first half second, nor once one came.
        let topics = self.camera_topics(&p.camera_id);
        let image_hz = self.options.image_hz;
        let wanted = self.wants(&topics.image);
        let cam = self.images.entry(p.camera_id.clone()).or_default();
        let first = *cam.first_points_ns.get_or_insert(t);
        let due = image_hz > 0.0
            && !cam.pixels
            && t.saturating_sub(first) >= DRAW_AFTER_NS
            && cam
                .last_image_ns
                .is_none_or(|last| t.saturating_sub(last) as f64 >= 1e9 / image_hz);
        if due && pressure {
            cam.last_image_ns = Some(t);
            self.counts.images_dropped += 1;
        } else if due && wanted {
            cam.last_image_ns = Some(t);
            if let Some(png) = self.draw(p) {
                self.counts.images += 1;
                let image = CompressedImage {
                    timestamp: timestamp(t),
                    frame_id: topics.frame.clone(),
                    data: png.into(),
                    format: "png".into(),
                };
                self.proto(&topics.image, &image, t, out);
            }
        }
        let first_camera = topics.image == IMAGE;
        let annotations = self.camera_annotations(p, t, first_camera);
        self.proto(&topics.annotations, &annotations, t, out);
    }

    /// The annotations of one frame: landmarks and their outline, robots'
    /// centres and front points with their ids, and the controller's last
    /// desired pixels joined to the robots.
    pub fn annotations(&self, p: &ImagePoints, t: u64) -> ImageAnnotations {
        self.camera_annotations(p, t, true)
    }

    /// [`Visualizer::annotations`] of one camera's frame: the
    /// controller's desired pixels only on the first camera's (the
    /// centralised controller's camera); with several cameras, the robots
    /// the camera's unit drives ringed and its `V_j` written.
    fn camera_annotations(&self, p: &ImagePoints, t: u64, first_camera: bool) -> ImageAnnotations {
        let o = &p.observations;
        let mut circles = Vec::new();
        let mut points = Vec::new();
        let mut texts = Vec::new();
        let outline = around(o.landmarks.iter().map(|l| [l.pixel.u, l.pixel.v]).collect());
        if outline.len() >= 3 {
            points.push(PointsAnnotation {
                timestamp: timestamp(t),
                r#type: foxglove::messages::points_annotation::Type::LineLoop as i32,
                points: outline
                    .iter()
                    .map(|q| Point2 { x: q[0], y: q[1] })
                    .collect(),
                outline_color: grey(0.9, 1.0),
                thickness: 2.0,
                ..Default::default()
            });
        }
        for l in &o.landmarks {
            circles.push(CircleAnnotation {
                timestamp: timestamp(t),
                position: Some(Point2 {
                    x: l.pixel.u,
                    y: l.pixel.v,
                }),
                diameter: 14.0,
                thickness: 2.0,
                outline_color: grey(1.0, 1.0),
                metadata: vec![kv("landmark", l.id)],
                ..Default::default()
            });
        }
        for r in &o.robots {
            let c = self.colour(r.id);
            circles.push(CircleAnnotation {
                timestamp: timestamp(t),
                position: Some(Point2 {
                    x: r.pixel.u,
                    y: r.pixel.v,
                }),
                diameter: 12.0,
                thickness: 2.0,
                fill_color: rgba(c, 0.9),
                outline_color: rgba(c, 1.0),
                metadata: vec![kv("robot", r.id)],
            });
            if let Some(f) = r.front {
                points.push(PointsAnnotation {
                    timestamp: timestamp(t),
                    r#type: foxglove::messages::points_annotation::Type::LineStrip as i32,
                    points: vec![
                        Point2 {
                            x: r.pixel.u,
                            y: r.pixel.v,
                        },
                        Point2 { x: f.u, y: f.v },
                    ],
                    outline_color: rgba(c, 1.0),
                    thickness: 2.0,
                    metadata: vec![kv("front", r.id)],
                    ..Default::default()
                });
            }
            texts.push(TextAnnotation {
                timestamp: timestamp(t),
                position: Some(Point2 {
                    x: r.pixel.u + 8.0,
                    y: r.pixel.v - 8.0,
                }),
                text: r.id.to_string(),
                font_size: 14.0,
                text_color: grey(1.0, 1.0),
                background_color: grey(0.0, 0.5),
                ..Default::default()
            });
        }
        if let Some(s) = self.status.as_ref().filter(|s| s.estopped) {
            texts.push(TextAnnotation {
                timestamp: timestamp(t),
                position: Some(Point2 { x: 12.0, y: 32.0 }),
                text: format!(
                    "EMERGENCY STOP latched (frame {}): rendezvous resume",
                    s.frame
                ),
                font_size: 28.0,
                text_color: rgba(plotters::style::RGBColor(255, 255, 255), 1.0),
                background_color: rgba(plotters::style::RGBColor(200, 0, 0), 0.85),
                ..Default::default()
            });
        }
        if let Some(u) = self.units.get(&p.camera_id) {
            texts.push(TextAnnotation {
                timestamp: timestamp(t),
                position: Some(Point2 { x: 12.0, y: 20.0 }),
                text: format!(
                    "unit {}: frame {}, drives {} of {} seen, V_j = {:.2e} m^2",
                    u.camera_id,
                    u.frame,
                    u.driven.len(),
                    u.seen.len(),
                    u.cost_m2
                ),
                font_size: 16.0,
                text_color: grey(1.0, 1.0),
                background_color: grey(0.0, 0.6),
                ..Default::default()
            });
            for r in o.robots.iter().filter(|r| u.driven.contains(&r.id)) {
                circles.push(CircleAnnotation {
                    timestamp: timestamp(t),
                    position: Some(Point2 {
                        x: r.pixel.u,
                        y: r.pixel.v,
                    }),
                    diameter: 22.0,
                    thickness: 1.5,
                    outline_color: grey(1.0, 0.9),
                    metadata: vec![kv("driven", r.id)],
                    ..Default::default()
                });
            }
        }
        if let Some(s) = self.status.as_ref().filter(|_| first_camera) {
            for r in &s.robots {
                let Some([u, v]) = r.desired_px else { continue };
                let c = self.colour(r.id);
                circles.push(CircleAnnotation {
                    timestamp: timestamp(t),
                    position: Some(Point2 { x: u, y: v }),
                    diameter: 16.0,
                    thickness: 1.5,
                    outline_color: rgba(c, 1.0),
                    metadata: vec![kv("desired", r.id)],
                    ..Default::default()
                });
                if let Some(seen) = o.robots.iter().find(|x| x.id == r.id) {
                    points.push(PointsAnnotation {
                        timestamp: timestamp(t),
                        r#type: foxglove::messages::points_annotation::Type::LineList as i32,
                        points: vec![
                            Point2 {
                                x: seen.pixel.u,
                                y: seen.pixel.v,
                            },
                            Point2 { x: u, y: v },
                        ],
                        outline_color: rgba(c, 0.5),
                        thickness: 1.0,
                        metadata: vec![kv("to_desired", r.id)],
                        ..Default::default()
                    });
                }
            }
        }
        ImageAnnotations {
            timestamp: timestamp(t),
            circles,
            points,
            texts,
            metadata: vec![kv("frame", p.frame)],
        }
    }

    /// A PNG of the virtual camera's view: the floor inside the landmarks
    /// lighter than the rest, the robots as discs. `None` if encoding
    /// fails (reported once).
    fn draw(&mut self, p: &ImagePoints) -> Option<Vec<u8>> {
        use plotters::prelude::*;
        let size = p.observations.image_size;
        let (w, h) = (size.width.clamp(1, 8192), size.height.clamp(1, 8192));
        let mut buf = vec![0u8; w as usize * h as usize * 3];
        let drawn = (|| -> Result<(), Box<dyn std::error::Error + '_>> {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.fill(&RGBColor(40, 44, 52))?;
            let quad = around(
                p.observations
                    .landmarks
                    .iter()
                    .map(|l| [l.pixel.u, l.pixel.v])
                    .collect(),
            );
            if quad.len() >= 3 {
                let pts: Vec<(i32, i32)> =
                    quad.iter().map(|q| (q[0] as i32, q[1] as i32)).collect();
                root.draw(&Polygon::new(pts, RGBColor(92, 98, 110).filled()))?;
            }
            for r in &p.observations.robots {
                let c = self.colour(r.id);
                root.draw(&Circle::new(
                    (r.pixel.u as i32, r.pixel.v as i32),
                    7,
                    c.filled(),
                ))?;
            }
            root.present()?;
            Ok(())
        })();
        if drawn.is_err() {
            return None;
        }
        let mut png = Vec::new();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            &mut png,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        );
        match image::ImageEncoder::write_image(enc, &buf, w, h, image::ColorType::Rgb8) {
            Ok(()) => Some(png),
            Err(e) => {
                if !self.image_encoding_failed {
                    self.image_encoding_failed = true;
                    tracing::warn!("camera image not drawn: {e}");
                }
                None
            }
        }
    }

    fn on_status(&mut self, s: &ControllerStatus, t: u64, out: &mut Vec<Output>) {
        for r in &s.robots {
            self.rank(r.id);
        }
        self.status = Some(s.clone());
        if let Some(m) = s.motion {
            let far = self.reference.back().is_none_or(|q| {
                (q[0] - m.centre_m[0]).hypot(q[1] - m.centre_m[1]) >= REFERENCE_STEP_M
            });
            if far {
                self.reference.push_back(m.centre_m);
                while self.reference.len() > self.options.path_points.max(2) {
                    self.reference.pop_front();
                }
            }
        }
        let plot = ControllerPlot {
            frame: s.frame,
            step: s.step,
            formation_error_percent: s.formation_error_percent,
            distance_error_percent: s.distance_error_percent,
            scale: s.scale,
            rotation_rad: s.rotation,
            robots: s.robots.len(),
            missing: s.missing.len(),
            estopped: s.estopped,
        };
        self.json(PLOT_CONTROLLER.to_string(), "ControllerPlot", &plot, t, out);
        // Each robot's command, from the status (one message a frame, not
        // one per robot: the view need not subscribe to the commands).
        let latency_ms = self
            .frames
            .iter()
            .rev()
            .find(|(f, _)| *f == s.frame)
            .map(|(_, at)| t.saturating_sub(*at) as f64 * 1e-6);
        for r in &s.robots {
            let plot = RobotPlot {
                robot_id: r.id,
                frame: s.frame,
                linear_mps: r.linear_mps,
                angular_radps: r.angular_radps,
                latency_ms,
            };
            self.json(format!("{PLOT_ROBOT}{}", r.id), "RobotPlot", &plot, t, out);
        }
        // Without a world, the floor is the controller's.
        if self.world.is_none() {
            let mut entities: Vec<SceneEntity> = s
                .robots
                .iter()
                .filter_map(|r| {
                    let [x, y] = r.floor?;
                    Some(self.robot_entity(
                        r.id,
                        [x, y, r.heading_rad.unwrap_or(0.0)],
                        vec![kv("pose", "controller"), kv("frame", s.frame)],
                        t,
                    ))
                })
                .collect();
            entities.extend(self.desired_entity(t));
            self.proto(
                SCENE,
                &SceneUpdate {
                    deletions: Vec::new(),
                    entities,
                },
                t,
                out,
            );
        }
    }
}

fn kv(key: &str, value: impl std::fmt::Display) -> foxglove::messages::KeyValuePair {
    foxglove::messages::KeyValuePair {
        key: key.into(),
        value: value.to_string(),
    }
}

/// A camera (entity `id`): its centre and the rays through the image's
/// corners to the floor (or 3 m along them where they miss it), and its
/// footprint, the corners' outline on the floor, on the floor frame.
/// `floor` -> a camera's optical frame.
fn camera_transform(camera: &CameraPose, frame: &str, t: u64) -> FrameTransform {
    let q = UnitQuaternion::from_rotation_matrix(&camera_to_floor(camera));
    FrameTransform {
        timestamp: timestamp(t),
        parent_frame_id: FLOOR_FRAME.into(),
        child_frame_id: frame.into(),
        translation: Some(Vector3 {
            x: camera.position_m[0],
            y: camera.position_m[1],
            z: camera.position_m[2],
        }),
        rotation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

fn camera_entity(camera: &CameraPose, intrinsics: &Intrinsics, id: &str, t: u64) -> SceneEntity {
    let c = camera.position_m;
    let size = intrinsics.image_size;
    let (wd, ht) = (f64::from(size.width), f64::from(size.height));
    let corners: Vec<Point3> = [(0.0, 0.0), (wd, 0.0), (wd, ht), (0.0, ht)]
        .iter()
        .map(|&(u, v)| {
            let (hit, dir) = pixel_to_floor(camera, intrinsics, u, v);
            match hit {
                Some(p) => p3(p[0], p[1], 0.0),
                None => {
                    let d = V3::from(dir).normalize() * 3.0;
                    p3(c[0] + d.x, c[1] + d.y, c[2] + d.z)
                }
            }
        })
        .collect();
    let centre = p3(c[0], c[1], c[2]);
    let mut rays = Vec::new();
    for k in &corners {
        rays.push(centre);
        rays.push(*k);
    }
    SceneEntity {
        timestamp: timestamp(t),
        frame_id: FLOOR_FRAME.into(),
        id: id.into(),
        spheres: vec![SpherePrimitive {
            pose: pose(c[0], c[1], c[2], yaw(0.0)),
            size: Some(Vector3 {
                x: 0.08,
                y: 0.08,
                z: 0.08,
            }),
            color: camera_colour(1.0),
        }],
        lines: vec![
            line(
                foxglove::messages::line_primitive::Type::LineList,
                1.0,
                rays,
                camera_colour(0.6),
            ),
            line(
                foxglove::messages::line_primitive::Type::LineLoop,
                1.5,
                corners,
                camera_colour(0.9),
            ),
        ],
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{
        CameraImage, ImageFormat, ImageObservations, ImageSize, LandmarkObservation, PixelPoint,
        RobotObservation,
    };

    #[test]
    fn the_camera_transform_turns_its_optical_axis_onto_the_floor_frame() {
        // Straight down: a half turn, where an iterative fit from the
        // identity goes wrong.
        let pose = CameraPose {
            position_m: [0.0, 0.0, 3.0],
            world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
        };
        let q = UnitQuaternion::from_rotation_matrix(&camera_to_floor(&pose));
        let z = q * V3::new(0.0, 0.0, 1.0);
        let x = q * V3::new(1.0, 0.0, 0.0);
        assert!((z - V3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "{z}");
        assert!((x - V3::new(1.0, 0.0, 0.0)).norm() < 1e-12, "{x}");
    }

    #[test]
    fn corners_in_any_order_make_a_counter_clockwise_outline() {
        let out = around(vec![[1.0, 1.0], [0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]);
        assert_eq!(out, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
    }

    fn points(frame: u64) -> AnyMessage {
        AnyMessage::Points(ImagePoints {
            camera_id: "cam0".into(),
            frame,
            capture_time_s: frame as f64 * 0.01,
            observations: ImageObservations {
                image_size: ImageSize::new(320, 240),
                robots: vec![RobotObservation {
                    id: 3,
                    pixel: PixelPoint::new(100.0, 120.0),
                    front: Some(PixelPoint::new(104.0, 120.0)),
                }],
                landmarks: (0..4)
                    .map(|i| LandmarkObservation {
                        id: i,
                        pixel: PixelPoint::new(
                            [20.0, 300.0, 300.0, 20.0][i as usize],
                            [20.0, 20.0, 220.0, 220.0][i as usize],
                        ),
                    })
                    .collect(),
            },
        })
    }

    fn images(out: &[Output]) -> Vec<&Output> {
        out.iter().filter(|o| o.topic == IMAGE).collect()
    }

    #[test]
    fn images_are_drawn_at_the_rate_asked_and_skipped_under_pressure() {
        let mut v = Visualizer::new(Options::default());
        let ms = 1_000_000u64;
        let t0 = 1_700_000_000_000 * ms;
        let mut drawn = Vec::new();
        // 2 s of frames every 10 ms: nothing for 0.5 s, then one every 0.2 s.
        for k in 0..200 {
            let out = v.on_message(&points(k), t0 + k * 10 * ms, false);
            assert_eq!(out.iter().filter(|o| o.topic == ANNOTATIONS).count(), 1);
            drawn.extend(images(&out).iter().map(|o| (o.log_time_ns - t0) / ms));
        }
        assert_eq!(drawn, vec![500, 700, 900, 1100, 1300, 1500, 1700, 1900]);
        let png = images(&v.on_message(&points(500), t0 + 5000 * ms, false))[0].clone();
        assert_eq!(png.schema.name, "foxglove.CompressedImage");
        assert_eq!(png.encoding, "protobuf");
        // Under pressure the due image is skipped and counted.
        assert!(images(&v.on_message(&points(501), t0 + 6000 * ms, true)).is_empty());
        assert_eq!(v.counts().images_dropped, 1);
        assert_eq!(v.counts().images, 9);
        // A camera with pixels: its frames pass through, nothing is drawn.
        let jpeg = AnyMessage::Image(CameraImage {
            camera_id: "cam0".into(),
            frame: 502,
            capture_time_s: 5.02,
            width: 320,
            height: 240,
            format: ImageFormat::Jpeg,
            data: vec![0xff, 0xd8, 0xff, 0xd9],
        });
        let out = v.on_message(&jpeg, t0 + 7000 * ms, false);
        assert_eq!(images(&out).len(), 1);
        let back = <foxglove::messages::CompressedImage as foxglove::Decode>::decode(
            &mut out[0].data.as_slice(),
        )
        .unwrap();
        assert_eq!(
            (back.format.as_str(), &back.data[..]),
            ("jpeg", &[0xff, 0xd8, 0xff, 0xd9][..])
        );
        assert!(images(&v.on_message(&points(503), t0 + 9000 * ms, false)).is_empty());
    }

    #[test]
    fn without_a_world_the_floor_is_the_controllers() {
        let mut v = Visualizer::new(Options::default());
        let status = ControllerStatus {
            frame: 9,
            capture_time_s: 0.9,
            step: 1,
            homography: None,
            target_homography: None,
            scale: None,
            rotation: None,
            formation_error_percent: Some(4.0),
            distance_error_percent: Some(3.0),
            robots: vec![protocol::RobotStatus {
                id: 2,
                status: protocol::CommandState::Active,
                linear_mps: 0.05,
                angular_radps: 0.1,
                rho: Some(0.2),
                alpha: Some(0.1),
                desired_px: Some([10.0, 20.0]),
                desired_floor: Some([0.7, 0.4]),
                floor: Some([0.5, 0.3]),
                heading_rad: Some(1.0),
                held_by: None,
            }],
            missing: vec![],
            unknown: vec![],
            offline: vec![],
            error: None,
            stalled_s: None,
            estopped: true,
            motion: None,
            positioning: None,
            counters: protocol::Counters::default(),
        };
        let out = v.on_message(&AnyMessage::Status(status), 5, false);
        let plot: serde_json::Value = serde_json::from_slice(
            &out.iter()
                .find(|o| o.topic == PLOT_CONTROLLER)
                .unwrap()
                .data,
        )
        .unwrap();
        assert_eq!(plot["formation_error_percent"], 4.0);
        assert_eq!(plot["distance_error_percent"], 3.0);
        assert_eq!(plot["estopped"], true);
        let AnyMessage::Points(p) = points(10) else {
            unreachable!()
        };
        let texts = v.annotations(&p, 6).texts;
        assert!(
            texts
                .iter()
                .any(|x| x.text.starts_with("EMERGENCY STOP latched")),
            "{texts:?}"
        );
        let scene = out.iter().find(|o| o.topic == SCENE).expect("a scene");
        let scene = <SceneUpdate as foxglove::Decode>::decode(&mut scene.data.as_slice()).unwrap();
        let robot = scene.entities.iter().find(|e| e.id == "robot/2").unwrap();
        let p = robot.cylinders[0].pose.unwrap().position.unwrap();
        assert_eq!((p.x, p.y), (0.5, 0.3));
        let desired = scene.entities.iter().find(|e| e.id == "desired").unwrap();
        let d = desired.cylinders[0].pose.unwrap().position.unwrap();
        assert_eq!((d.x, d.y), (0.7, 0.4));
    }

    #[test]
    fn a_travelling_formations_reference_is_drawn_on_the_floor() {
        let mut v = Visualizer::new(Options::default());
        let mut status: ControllerStatus = serde_json::from_value(serde_json::json!({
            "frame": 1, "capture_time_s": 0.1, "step": 1, "homography": null,
            "target_homography": null, "scale": null, "rotation": null,
            "formation_error_percent": null, "distance_error_percent": null,
            "robots": [], "missing": [], "unknown": [], "offline": [], "error": null,
            "stalled_s": null, "estopped": false,
            "motion": {"phase": "moving", "path_time_s": 1.0, "centre_m": [0.5, 0.25], "rotation_rad": 0.0},
            "positioning": null,
            "counters": {"received": 0, "invalid": 0, "dropped": 0, "sent": 0}
        }))
        .expect("a status");
        v.on_message(&AnyMessage::Status(status.clone()), 1, false);
        // 1 mm on: not a new trail point; 1 cm on: one.
        status.motion.as_mut().unwrap().centre_m = [0.501, 0.25];
        v.on_message(&AnyMessage::Status(status.clone()), 2, false);
        status.motion.as_mut().unwrap().centre_m = [0.51, 0.25];
        v.on_message(&AnyMessage::Status(status), 3, false);
        let out = v.on_message(&AnyMessage::World(looking_down(0, 0.0)), 4, false);
        let scene = out.iter().find(|o| o.topic == SCENE).expect("a scene");
        let scene = <SceneUpdate as foxglove::Decode>::decode(&mut scene.data.as_slice()).unwrap();
        let r = scene
            .entities
            .iter()
            .find(|e| e.id == "reference")
            .expect("the reference");
        let trail: Vec<(f64, f64)> = r.lines[0].points.iter().map(|p| (p.x, p.y)).collect();
        assert_eq!(trail, vec![(1.5, 2.25), (1.51, 2.25), (1.51, 2.25)]);
        // The ring: 2 cm about the reference now.
        let q = r.lines[1].points[6];
        assert!(
            (q.x - 1.51).abs() < 1e-12 && (q.y - 2.27).abs() < 1e-12,
            "{q:?}"
        );
    }

    /// The world at `tick`: a camera 3 m above `(x, 0)` looking straight
    /// down (image x along floor x, image y along floor -y), f = 1000 px,
    /// principal point (640, 480); landmark c0 at (1, 2) on the floor.
    fn looking_down(tick: u64, x: f64) -> WorldState {
        WorldState {
            tick,
            time_s: tick as f64 * 0.1,
            robots: Vec::new(),
            camera: CameraPose {
                position_m: [x, 0.0, 3.0],
                world_to_camera: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
            },
            intrinsics: protocol::Intrinsics {
                focal_px: 1000.0,
                principal_point: [640.0, 480.0],
                image_size: protocol::ImageSize::new(1280, 960),
                radial_k1: 0.0,
            },
            landmarks: vec![(100, [1.0, 2.0]), (101, [2.0, 2.0])],
            lockstep: true,
            views: vec![],
        }
    }

    /// Several cameras: each further camera's footprint is drawn as its
    /// own entity (`camera/<id>`), the first stays `camera`. By hand, the
    /// camera 3 m above (2, 0) looking straight down with f = 1000 px and
    /// a 1280 x 960 image sees x in 2 -+ 0.64 * 3 and y in -+ 0.48 * 3.
    #[test]
    fn each_camera_of_several_has_its_footprint() {
        let mut w = looking_down(1, 0.0);
        let right = looking_down(1, 2.0);
        w.views = vec![
            protocol::CameraView {
                id: "left".into(),
                camera: w.camera,
                intrinsics: w.intrinsics,
            },
            protocol::CameraView {
                id: "right".into(),
                camera: right.camera,
                intrinsics: right.intrinsics,
            },
        ];
        let mut v = Visualizer::new(Options::default());
        let out = v.on_message(&AnyMessage::World(w), 1, false);
        let scene = out.iter().find(|o| o.topic == SCENE).expect("a scene");
        let scene = <SceneUpdate as foxglove::Decode>::decode(&mut scene.data.as_slice()).unwrap();
        let ids: Vec<&str> = scene
            .entities
            .iter()
            .filter(|e| e.id.starts_with("camera"))
            .map(|e| e.id.as_str())
            .collect();
        assert_eq!(ids, ["camera", "camera/right"]);
        let e = scene
            .entities
            .iter()
            .find(|e| e.id == "camera/right")
            .unwrap();
        let outline: Vec<(f64, f64)> = e.lines[1].points.iter().map(|p| (p.x, p.y)).collect();
        let (dx, dy) = (0.64 * 3.0, 0.48 * 3.0);
        let want = [
            (2.0 - dx, dy),
            (2.0 + dx, dy),
            (2.0 + dx, -dy),
            (2.0 - dx, -dy),
        ];
        assert_eq!(outline.len(), 4);
        for (g, w) in outline.iter().zip(want) {
            assert!(
                (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9,
                "{outline:?}"
            );
        }
    }

    fn points_of(camera: &str, frame: u64) -> AnyMessage {
        let AnyMessage::Points(mut p) = points(frame) else {
            unreachable!()
        };
        p.camera_id = camera.into();
        AnyMessage::Points(p)
    }

    fn topics(out: &[Output]) -> Vec<&str> {
        out.iter().map(|o| o.topic.as_str()).collect()
    }

    /// Several cameras: each camera's image and annotations on topics of
    /// its own, in its own optical frame (the world's first camera keeps
    /// `/camera/...`), drawn at the rate asked each, a camera's JPEGs
    /// stopping only its own drawing; its unit's view on its annotations.
    #[test]
    fn each_camera_of_several_has_its_own_image_and_annotations() {
        let mut w = looking_down(1, 0.0);
        let right = looking_down(1, 2.0);
        w.views = ["left", "right"]
            .iter()
            .zip([w.camera, right.camera])
            .map(|(id, camera)| protocol::CameraView {
                id: id.to_string(),
                camera,
                intrinsics: w.intrinsics,
            })
            .collect();
        let mut v = Visualizer::new(Options::default());
        let out = v.on_message(&AnyMessage::World(w), 1, false);
        let tf = out.iter().find(|o| o.topic == TF).expect("transforms");
        let tf = <FrameTransforms as foxglove::Decode>::decode(&mut tf.data.as_slice()).unwrap();
        let right_tf = tf
            .transforms
            .iter()
            .find(|f| f.child_frame_id == "camera/right")
            .expect("floor -> camera/right");
        let at = right_tf.translation.unwrap();
        assert_eq!((at.x, at.y, at.z), (2.0, 0.0, 3.0));
        assert_eq!(
            tf.transforms
                .iter()
                .filter(|f| f.child_frame_id.starts_with("camera"))
                .count(),
            2
        );
        v.on_message(
            &AnyMessage::Unit(protocol::UnitStatus {
                camera_id: "right".into(),
                frame: 7,
                stamp_s: 0.7,
                seen: vec![3, 4],
                driven: vec![3],
                cost_m2: 0.0125,
            }),
            2,
            false,
        );
        let ms = 1_000_000u64;
        let t0 = 1_700_000_000_000 * ms;
        let mut drawn: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        for k in 0..100 {
            for cam in ["left", "right"] {
                let out = v.on_message(&points_of(cam, k), t0 + k * 10 * ms, false);
                let (image, annotations) = match cam {
                    "left" => ("/camera/image", "/camera/annotations"),
                    _ => ("/camera/right/image", "/camera/right/annotations"),
                };
                assert_eq!(
                    topics(&out).iter().filter(|t| **t == annotations).count(),
                    1
                );
                assert!(out
                    .iter()
                    .all(|o| o.topic == image || o.topic == annotations));
                for o in out.iter().filter(|o| o.topic == image) {
                    let m = <CompressedImage as foxglove::Decode>::decode(&mut o.data.as_slice())
                        .unwrap();
                    let frame = if cam == "left" {
                        "camera"
                    } else {
                        "camera/right"
                    };
                    assert_eq!((m.frame_id.as_str(), m.format.as_str()), (frame, "png"));
                    drawn
                        .entry(cam.to_string())
                        .or_default()
                        .push((o.log_time_ns - t0) / ms);
                }
            }
        }
        assert_eq!(drawn["left"], vec![500, 700, 900]);
        assert_eq!(drawn["right"], vec![500, 700, 900]);
        // Right's annotations: its unit's view, robot 3 ringed as driven.
        let out = v.on_message(&points_of("right", 100), t0 + 1000 * ms, false);
        let a = out
            .iter()
            .find(|o| o.topic == "/camera/right/annotations")
            .unwrap();
        let a = <ImageAnnotations as foxglove::Decode>::decode(&mut a.data.as_slice()).unwrap();
        assert!(a
            .texts
            .iter()
            .any(|x| x.text == "unit right: frame 7, drives 1 of 2 seen, V_j = 1.25e-2 m^2"));
        let driven: Vec<&str> = a
            .circles
            .iter()
            .flat_map(|c| &c.metadata)
            .filter(|m| m.key == "driven")
            .map(|m| m.value.as_str())
            .collect();
        assert_eq!(driven, ["3"]);
        // Left's unit said nothing: no such text on its annotations.
        let out = v.on_message(&points_of("left", 100), t0 + 1000 * ms, false);
        let a = out.iter().find(|o| o.topic == ANNOTATIONS).unwrap();
        let a = <ImageAnnotations as foxglove::Decode>::decode(&mut a.data.as_slice()).unwrap();
        assert!(a.texts.iter().all(|x| !x.text.starts_with("unit ")));
        // Right's own JPEGs: passed through on its topic, its drawing stops,
        // left's goes on.
        let jpeg = AnyMessage::Image(CameraImage {
            camera_id: "right".into(),
            frame: 101,
            capture_time_s: 1.01,
            width: 320,
            height: 240,
            format: ImageFormat::Jpeg,
            data: vec![0xff, 0xd8, 0xff, 0xd9],
        });
        let out = v.on_message(&jpeg, t0 + 1010 * ms, false);
        assert_eq!(topics(&out), ["/camera/right/image"]);
        let m = <CompressedImage as foxglove::Decode>::decode(&mut out[0].data.as_slice()).unwrap();
        assert_eq!(
            (m.frame_id.as_str(), m.format.as_str()),
            ("camera/right", "jpeg")
        );
        let right = v.on_message(&points_of("right", 102), t0 + 2000 * ms, false);
        assert_eq!(topics(&right), ["/camera/right/annotations"]);
        let left = v.on_message(&points_of("left", 102), t0 + 2000 * ms, false);
        assert_eq!(topics(&left), ["/camera/image", "/camera/annotations"]);
    }

    /// Without a world (a lab), the first camera heard takes the first
    /// topics and keeps them; one camera alone has them whatever its id.
    #[test]
    fn without_a_world_the_first_camera_heard_has_the_first_topics() {
        let mut v = Visualizer::new(Options::default());
        assert_eq!(v.camera_topics("b"), CameraTopics::first());
        assert_eq!(v.camera_topics("a"), CameraTopics::further("a"));
        assert_eq!(v.camera_topics("b"), CameraTopics::first());
        assert_eq!(
            CameraTopics::further("a"),
            CameraTopics {
                image: "/camera/a/image".into(),
                annotations: "/camera/a/annotations".into(),
                frame: "camera/a".into(),
            }
        );
        let mut one = Visualizer::new(Options::default());
        one.on_message(&AnyMessage::World(looking_down(1, 0.0)), 1, false);
        assert_eq!(one.camera_topics("b"), CameraTopics::first());
        assert_eq!(one.camera_topics("a"), CameraTopics::first());
    }

    /// The desired entity's discs' centres in a drawn scene, if any.
    fn desired_in(out: &[Output]) -> Option<Vec<(f64, f64)>> {
        let scene = out.iter().find(|o| o.topic == SCENE).expect("a scene");
        let scene = <SceneUpdate as foxglove::Decode>::decode(&mut scene.data.as_slice()).unwrap();
        let d = scene.entities.iter().find(|e| e.id == "desired")?;
        assert_eq!(d.metadata[0].key, "frame");
        Some(
            d.cylinders
                .iter()
                .map(|c| {
                    let p = c.pose.unwrap().position.unwrap();
                    (p.x, p.y)
                })
                .collect(),
        )
    }

    #[test]
    fn desired_pixels_are_cast_through_the_camera_of_their_frame() {
        let mut v = Visualizer::new(Options::default());
        v.on_message(&AnyMessage::World(looking_down(10, 0.0)), 1, false);
        // Frame 10's status arrives after frame 11's world state: the
        // camera has moved 0.5 m meanwhile.
        v.on_message(&AnyMessage::World(looking_down(11, 0.5)), 2, false);
        let status = |frame: u64| -> ControllerStatus {
            serde_json::from_value(serde_json::json!({
                "frame": frame, "capture_time_s": frame as f64 * 0.1, "step": 2,
                "homography": null, "target_homography": null, "scale": null,
                "rotation": null, "formation_error_percent": null,
                "distance_error_percent": null,
                "robots": [{"id": 4, "status": "active", "linear_mps": 0.0,
                    "angular_radps": 0.0, "rho": null, "alpha": null,
                    "desired_px": [740.0, 430.0], "desired_floor": [9.0, 9.0],
                    "floor": null, "heading_rad": null, "held_by": null}],
                "missing": [], "unknown": [], "offline": [], "error": null,
                "stalled_s": null, "estopped": false, "motion": null,
                "positioning": null,
                "counters": {"received": 0, "invalid": 0, "dropped": 0, "sent": 0}
            }))
            .expect("a status")
        };
        v.on_message(&AnyMessage::Status(status(10)), 3, false);
        let out = v.on_message(&AnyMessage::World(looking_down(12, 1.0)), 4, false);
        // By hand, through frame 10's camera (above the origin): 100 px
        // right and 50 px up at 3 m and 1000 px is (0.3, 0.15); through
        // the camera now it would be (1.3, 0.15).
        let d = desired_in(&out).expect("the desired points");
        assert_eq!(d.len(), 1);
        assert!(
            (d[0].0 - 0.3).abs() < 1e-12 && (d[0].1 - 0.15).abs() < 1e-12,
            "{d:?}"
        );
        // A status for a frame whose camera was never seen draws none
        // (neither through another camera nor from the controller's floor).
        v.on_message(&AnyMessage::Status(status(99)), 5, false);
        let out = v.on_message(&AnyMessage::World(looking_down(13, 1.5)), 6, false);
        assert_eq!(desired_in(&out), None);
    }

    #[test]
    fn a_rate_limit_keeps_at_most_max_hz_per_topic() {
        let mut v = Visualizer::new(Options {
            max_hz: 60.0,
            image_hz: 0.0,
            ..Options::default()
        });
        let ms = 1_000_000u64;
        // 1 s of frames at 600 per second.
        let mut n = 0;
        for k in 0..600u64 {
            let out = v.on_message(&points(k), 10_000 * ms + k * ms * 10 / 6, false);
            n += out.iter().filter(|o| o.topic == ANNOTATIONS).count();
        }
        assert!((59..=61).contains(&n), "{n}");
    }
}
