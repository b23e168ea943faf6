//! Foxglove's view of a run, with real binaries and independent decoders:
//!
//! - a recorded fig5 run: every Foxglove channel decodes with the protobuf
//!   descriptors stored in the file (`prost-reflect`, not the SDK's types)
//!   or validates against its JSON Schema; the robots of the floor scene and
//!   the transforms equal the world's ground truth, the image annotations
//!   equal the camera's observations, the plots equal the controller's
//!   status, and the desired points of the converged run lie on the robots;
//! - the live view: every subprotocol offer of Foxglove's clients gets a
//!   session, and a WebSocket client written here that offers only the
//!   protocol's old name (`foxglove.websocket.v1`, as Foxglove Studio and
//!   older Lichtblick do) speaks the Foxglove WebSocket protocol,
//!   subscribes to the scene, the transforms and the plots, and receives
//!   exactly what the run published while it converges;
//! - killing the viewer and the recorder mid-run changes nothing: the run
//!   ends where the in-process run ends.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use base64::Engine as _;
use futures_util::{SinkExt, StreamExt};
use nix::sys::signal::Signal;
use prost_reflect::{
    DescriptorPool, DynamicMessage, MessageDescriptor, ReflectMessage, Value as PV,
};
use protocol::camera_model::{pixel_to_floor, project};
use protocol::transport::decode_sample;
use protocol::{decode, ControllerStatus, ImagePoints, RobotPose, VelocityCommand, WorldState};
use serde_json::Value;
use tests::{
    client_args, client_connect, lockstep_systems, one_system_at_a_time, scenario_path,
    start_router, temp_dir, unique, Guard,
};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Message as WsMessage;

fn s(p: &Path) -> String {
    p.display().to_string()
}

// ---- protobuf through reflection -------------------------------------------

pub(crate) fn field(m: &DynamicMessage, name: &str) -> PV {
    m.get_field_by_name(name)
        .unwrap_or_else(|| panic!("{} has no field {name}", m.descriptor().full_name()))
        .into_owned()
}

pub(crate) fn msg(v: PV) -> DynamicMessage {
    match v {
        PV::Message(m) => m,
        other => panic!("not a message: {other:?}"),
    }
}

pub(crate) fn list(v: PV) -> Vec<PV> {
    match v {
        PV::List(l) => l,
        other => panic!("not a list: {other:?}"),
    }
}

fn num(v: PV) -> f64 {
    match v {
        PV::F64(x) => x,
        other => panic!("not a double: {other:?}"),
    }
}

pub(crate) fn text(v: PV) -> String {
    match v {
        PV::String(x) => x,
        other => panic!("not a string: {other:?}"),
    }
}

fn at(m: &DynamicMessage, path: &[&str]) -> f64 {
    let mut cur = m.clone();
    for p in &path[..path.len() - 1] {
        cur = msg(field(&cur, p));
    }
    num(field(&cur, path[path.len() - 1]))
}

pub(crate) fn metadata(m: &DynamicMessage) -> BTreeMap<String, String> {
    list(field(m, "metadata"))
        .into_iter()
        .map(|kv| {
            let kv = msg(kv);
            (text(field(&kv, "key")), text(field(&kv, "value")))
        })
        .collect()
}

/// A message descriptor from the schema bytes stored with a channel
/// (a serialized `FileDescriptorSet`).
pub(crate) fn descriptor(schema: &[u8], name: &str) -> MessageDescriptor {
    let pool = DescriptorPool::decode(schema).unwrap_or_else(|e| panic!("{name}: {e}"));
    pool.get_message_by_name(name)
        .unwrap_or_else(|| panic!("{name} not in its own schema"))
}

/// Decodes strictly: no bytes the schema does not know.
pub(crate) fn decode_proto(desc: &MessageDescriptor, data: &[u8]) -> DynamicMessage {
    let m = DynamicMessage::decode(desc.clone(), data)
        .unwrap_or_else(|e| panic!("{}: {e}", desc.full_name()));
    assert_eq!(m.unknown_fields().count(), 0, "{}", desc.full_name());
    m
}

/// Yaw of a quaternion about +z (x = y = 0).
fn yaw_of(q: &DynamicMessage) -> f64 {
    assert!(at(q, &["x"]).abs() < 1e-15 && at(q, &["y"]).abs() < 1e-15);
    2.0 * at(q, &["z"]).atan2(at(q, &["w"]))
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// `q v q*` by hand.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let t = cross(u, v).map(|c| 2.0 * c);
    let ut = cross(u, t);
    [
        v[0] + w * t[0] + ut[0],
        v[1] + w * t[1] + ut[1],
        v[2] + w * t[2] + ut[2],
    ]
}

/// Checks a scene's ground-truth robots against the world state of the
/// same tick; returns how many robots it checked.
fn check_scene_robots(scene: &DynamicMessage, worlds: &BTreeMap<u64, WorldState>) -> usize {
    let mut checked = 0;
    for e in list(field(scene, "entities")) {
        let e = msg(e);
        let id = text(field(&e, "id"));
        let Some(robot) = id.strip_prefix("robot/") else {
            continue;
        };
        let robot: u32 = robot.parse().unwrap();
        let meta = metadata(&e);
        assert_eq!(meta["pose"], "ground truth");
        let tick: u64 = meta["tick"].parse().unwrap();
        let w = worlds
            .get(&tick)
            .unwrap_or_else(|| panic!("no world state of tick {tick}"));
        let truth = w.robots.iter().find(|r| r.pose.id == robot).unwrap().pose;
        let disc = msg(list(field(&e, "cylinders")).remove(0));
        let pose = msg(field(&disc, "pose"));
        assert_eq!(at(&pose, &["position", "x"]), truth.x_m);
        assert_eq!(at(&pose, &["position", "y"]), truth.y_m);
        let h = yaw_of(&msg(field(&pose, "orientation")));
        assert!(
            wrap(h - truth.heading_rad).abs() < 1e-12,
            "{h} vs {truth:?}"
        );
        let label = msg(list(field(&e, "texts")).remove(0));
        assert_eq!(text(field(&label, "text")), robot.to_string());
        checked += 1;
    }
    checked
}

/// Checks the transforms against the world state (camera and robots).
fn check_transforms(tf: &DynamicMessage, w: &WorldState) {
    let transforms = list(field(tf, "transforms"));
    assert_eq!(transforms.len(), 1 + w.robots.len());
    for t in transforms {
        let t = msg(t);
        assert_eq!(text(field(&t, "parent_frame_id")), "floor");
        let child = text(field(&t, "child_frame_id"));
        let q = msg(field(&t, "rotation"));
        let q = [
            at(&q, &["x"]),
            at(&q, &["y"]),
            at(&q, &["z"]),
            at(&q, &["w"]),
        ];
        let tr = [
            at(&t, &["translation", "x"]),
            at(&t, &["translation", "y"]),
            at(&t, &["translation", "z"]),
        ];
        if child == "camera" {
            assert_eq!(tr, w.camera.position_m);
            // The optical axis (camera +z) on the floor frame is the third
            // row of the world-to-camera rotation; +x the first.
            let z = rotate(q, [0.0, 0.0, 1.0]);
            let x = rotate(q, [1.0, 0.0, 0.0]);
            for k in 0..3 {
                assert!(
                    (z[k] - w.camera.world_to_camera[2][k]).abs() < 1e-9,
                    "{z:?}"
                );
                assert!(
                    (x[k] - w.camera.world_to_camera[0][k]).abs() < 1e-9,
                    "{x:?}"
                );
            }
        } else {
            let id: u32 = child.strip_prefix("robot/").unwrap().parse().unwrap();
            let p = w.robots.iter().find(|r| r.pose.id == id).unwrap().pose;
            assert_eq!(tr, [p.x_m, p.y_m, 0.0]);
            let h = 2.0 * q[2].atan2(q[3]);
            assert!(wrap(h - p.heading_rad).abs() < 1e-12);
        }
    }
}

/// The circles of an annotation message by their metadata `kind -> id`.
pub(crate) fn circles(a: &DynamicMessage) -> BTreeMap<(String, String), [f64; 2]> {
    list(field(a, "circles"))
        .into_iter()
        .map(|c| {
            let c = msg(c);
            let (k, v) = metadata(&c)
                .into_iter()
                .next()
                .expect("a circle says what it is");
            (
                (k, v),
                [at(&c, &["position", "x"]), at(&c, &["position", "y"])],
            )
        })
        .collect()
}

/// A recorded MCAP message.
struct Rec {
    topic: String,
    encoding: String,
    schema: Option<(String, String, Vec<u8>)>,
    data: Vec<u8>,
}

/// Every message of a recording, in log-time order.
fn read_mcap(bytes: &[u8]) -> Vec<Rec> {
    let mut all: Vec<(u64, Rec)> = mcap::MessageStream::new(bytes)
        .expect("MCAP")
        .map(|m| {
            let m = m.expect("a finished recording reads to its end");
            let rec = Rec {
                topic: m.channel.topic.clone(),
                encoding: m.channel.message_encoding.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone(), s.data.to_vec())),
                data: m.data.to_vec(),
            };
            (m.log_time, rec)
        })
        .collect();
    // In log-time order, as Foxglove plays a recording (a lockstep run's
    // recorder draws its Foxglove channels after the run, at the end of
    // the file, each at its cause's time; a stable sort keeps a cause
    // before what was drawn from it).
    all.sort_by_key(|(t, _)| *t);
    all.into_iter().map(|(_, r)| r).collect()
}

#[test]
fn a_recording_shows_the_floor_the_image_and_the_errors_in_foxglove() {
    check_recording("fig5", "png", 0.0025);
}

/// The rendered camera's own pixels: JPEG frames on `/camera/image`.
#[cfg(feature = "opencv")]
#[test]
fn a_rendered_recording_has_the_cameras_own_frames() {
    check_recording("fig5-rendered", "jpeg", 0.0025);
}

/// Runs `scenario` recorded (lockstep) and checks every Foxglove channel
/// of its file; `format` is the camera image's; `desired_m` bounds the
/// distance from each converged robot to its desired point on the floor.
fn check_recording(scenario: &str, format: &str, desired_m: f64) {
    let _lockstep = lockstep_systems();
    let runs = temp_dir("fox-runs");
    let dir = if scenario == "fig5" {
        // The suite's one fig5 run (lockstep, recorded), read only.
        tests::fig5_lockstep_run().to_path_buf()
    } else {
        tests::up_to_end(&scenario_path(scenario), &runs, &[])
    };
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["converged"], Value::Bool(true));
    let recorder_log = std::fs::read_to_string(dir.join("logs/recorder.log")).unwrap();
    let messages = read_mcap(&std::fs::read(dir.join("run.mcap")).unwrap());

    // Every status and world state of the file, by frame.
    let mut all_statuses: BTreeMap<u64, ControllerStatus> = BTreeMap::new();
    let mut all_worlds: BTreeMap<u64, WorldState> = BTreeMap::new();
    for m in &messages {
        match m.topic.as_str() {
            "raw/controller/status" => {
                let st: ControllerStatus = decode(&m.data).unwrap();
                all_statuses.insert(st.frame, st);
            }
            "raw/world/state" => {
                let w: WorldState = decode(&m.data).unwrap();
                all_worlds.insert(w.tick, w);
            }
            _ => {}
        }
    }
    let mut descriptors: BTreeMap<String, MessageDescriptor> = BTreeMap::new();
    let mut validators: BTreeMap<String, jsonschema::Validator> = BTreeMap::new();
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut worlds: BTreeMap<u64, WorldState> = BTreeMap::new();
    let mut last_world: Option<WorldState> = None;
    let mut last_points: Option<ImagePoints> = None;
    let mut last_status: Option<ControllerStatus> = None;
    let mut statuses: Vec<ControllerStatus> = Vec::new();
    let mut commands = 0usize;
    let (mut robots_checked, mut annotations_checked, mut desired_checked) = (0, 0, 0);
    let mut floor_desired_checked = 0usize;
    let mut plots: Vec<Value> = Vec::new();
    let mut robot_plots = 0usize;
    let mut plots_by_robot: BTreeMap<u32, Value> = BTreeMap::new();
    let mut images = 0usize;
    let (mut n_world, mut n_points) = (0usize, 0usize);
    for m in &messages {
        // The system's own channels, for reference.
        match m.topic.as_str() {
            "raw/world/state" => {
                let w: WorldState = decode(&m.data).unwrap();
                worlds.insert(w.tick, w.clone());
                last_world = Some(w);
                n_world += 1;
            }
            "raw/camera/cam0/points" => {
                last_points = Some(decode(&m.data).unwrap());
                n_points += 1;
            }
            "raw/controller/status" => {
                let st: ControllerStatus = decode(&m.data).unwrap();
                statuses.push(st.clone());
                last_status = Some(st);
            }
            t if t.starts_with("raw/robot/") && t.ends_with("/cmd_vel") => {
                let _: VelocityCommand = decode(&m.data).unwrap();
                commands += 1;
            }
            _ => {}
        }
        if !m.topic.starts_with('/') {
            continue;
        }
        *counts.entry(m.topic.clone()).or_default() += 1;
        let (name, encoding, schema) = m.schema.as_ref().expect("Foxglove channels carry a schema");
        if m.encoding == "json" {
            assert_eq!(encoding, "jsonschema");
            let v = validators.entry(name.clone()).or_insert_with(|| {
                jsonschema::validator_for(&serde_json::from_slice(schema).unwrap()).unwrap()
            });
            let value: Value = serde_json::from_slice(&m.data).unwrap();
            assert!(v.is_valid(&value), "{}: {value}", m.topic);
            if m.topic == "/plot/controller" {
                plots.push(value);
            } else {
                let n: u32 = m
                    .topic
                    .strip_prefix("/plot/robot/")
                    .unwrap()
                    .parse()
                    .unwrap();
                plots_by_robot.insert(n, value);
                robot_plots += 1;
            }
            continue;
        }
        assert_eq!(
            (m.encoding.as_str(), encoding.as_str()),
            ("protobuf", "protobuf")
        );
        let desc = descriptors
            .entry(name.clone())
            .or_insert_with(|| descriptor(schema, name))
            .clone();
        let decoded = decode_proto(&desc, &m.data);
        match (m.topic.as_str(), name.as_str()) {
            ("/floor/scene", "foxglove.SceneUpdate") => {
                robots_checked += check_scene_robots(&decoded, &worlds);
                for e in list(field(&decoded, "entities")) {
                    let e = msg(e);
                    if text(field(&e, "id")) == "desired" {
                        // The target formation's outline: the desired points.
                        let outline = list(field(&e, "lines"))
                            .into_iter()
                            .map(msg)
                            .find(|l| list(field(l, "points")).len() == 4)
                            .expect("the formation outline");
                        let drawn: Vec<[f64; 2]> = list(field(&outline, "points"))
                            .into_iter()
                            .map(|p| {
                                let p = msg(p);
                                [at(&p, &["x"]), at(&p, &["y"])]
                            })
                            .collect();
                        // Each is where the true camera of the frame the
                        // status answers sees its desired pixel (projected
                        // forward: the view casts backward), whatever
                        // camera the world has moved to since.
                        let frame: u64 = metadata(&e)["frame"].parse().unwrap();
                        // Looked up in the whole file: in log-time order a
                        // late status (it came after a later frame's world
                        // state, under load) can sort after a scene the
                        // recorder drew from it.
                        let st = all_statuses.get(&frame).unwrap_or_else(|| {
                            panic!("the desired points of frame {frame}, whose status is not in the recording")
                        });
                        let w = all_worlds.get(&frame).unwrap_or_else(|| {
                            panic!("the desired points of frame {frame}, whose world state is not in the recording")
                        });
                        let pixels: Vec<[f64; 2]> =
                            st.robots.iter().filter_map(|r| r.desired_px).collect();
                        assert_eq!(drawn.len(), pixels.len());
                        for (d, px) in drawn.iter().zip(&pixels) {
                            let seen = project(&w.camera, &w.intrinsics, [d[0], d[1], 0.0])
                                .expect("a drawn desired point in the image");
                            let off = (seen.u - px[0]).hypot(seen.v - px[1]);
                            assert!(off < 1e-6, "frame {}: {off} px", st.frame);
                        }
                        floor_desired_checked += 1;
                    }
                }
            }
            ("/floor/tf", "foxglove.FrameTransforms") => {
                check_transforms(&decoded, last_world.as_ref().expect("world first"));
            }
            ("/camera/annotations", "foxglove.ImageAnnotations") => {
                let p = last_points.as_ref().expect("points first");
                assert_eq!(metadata(&decoded)["frame"], p.frame.to_string());
                let c = circles(&decoded);
                for r in &p.observations.robots {
                    assert_eq!(
                        c[&("robot".to_string(), r.id.to_string())],
                        [r.pixel.u, r.pixel.v]
                    );
                }
                for l in &p.observations.landmarks {
                    assert_eq!(
                        c[&("landmark".to_string(), l.id.to_string())],
                        [l.pixel.u, l.pixel.v]
                    );
                }
                let n_robots = c.keys().filter(|k| k.0 == "robot").count();
                assert_eq!(n_robots, p.observations.robots.len());
                if last_status.is_some() {
                    // The desired pixels drawn are a recent status's: in
                    // log-time order a late status can sort after the
                    // annotation drawn from the one before it, and under
                    // load (the other test binaries run beside this one)
                    // the controller's statuses lag the camera's points,
                    // or a status overtakes the points it follows (two
                    // publishers), so any status from the last 30 frames
                    // (3 s) to the next may be the one. A CI run failed
                    // with the last 5.
                    let drawn = |st: &ControllerStatus| {
                        st.robots.iter().all(|r| match r.desired_px {
                            Some(d) => {
                                c.get(&("desired".to_string(), r.id.to_string())) == Some(&d)
                            }
                            None => true,
                        })
                    };
                    let from = all_statuses
                        .range(p.frame.saturating_sub(30)..=p.frame + 1)
                        .rev()
                        .map(|(_, st)| st)
                        .find(|st| drawn(st))
                        .unwrap_or_else(|| {
                            panic!(
                                "frame {}: the desired pixels drawn are no recent status's",
                                p.frame
                            )
                        });
                    desired_checked += from
                        .robots
                        .iter()
                        .filter(|r| r.desired_px.is_some())
                        .count();
                }
                annotations_checked += 1;
            }
            ("/camera/image", "foxglove.CompressedImage") => {
                assert_eq!(text(field(&decoded, "format")), format);
                assert_eq!(text(field(&decoded, "frame_id")), "camera");
                let PV::Bytes(data) = field(&decoded, "data") else {
                    panic!("image data")
                };
                let size = last_points.as_ref().unwrap().observations.image_size;
                assert_eq!(image_size(&data, format), (size.width, size.height));
                images += 1;
            }
            other => panic!("unexpected Foxglove channel {other:?}"),
        }
    }
    let frames = summary["frames"].as_u64().unwrap() as usize;
    assert_eq!(n_world, frames);
    assert_eq!(counts["/floor/scene"], n_world, "{counts:?}");
    assert_eq!(counts["/floor/tf"], n_world);
    assert_eq!(counts["/camera/annotations"], n_points);
    assert_eq!(plots.len(), statuses.len());
    assert_eq!(
        robot_plots,
        statuses.iter().map(|s| s.robots.len()).sum::<usize>()
    );
    assert!(commands >= robot_plots, "{commands}");
    assert_eq!(robots_checked, 4 * n_world);
    assert_eq!(annotations_checked, n_points);
    assert!(
        desired_checked > 3 * n_points,
        "{desired_checked} of {n_points}"
    );
    // Every scene after the first status has the desired points (a
    // status answers a frame whose world state came before it).
    assert!(
        floor_desired_checked + 2 >= n_world,
        "{floor_desired_checked} of {n_world}"
    );
    for (p, st) in plots.iter().zip(&statuses) {
        assert_eq!(p["frame"].as_u64(), Some(st.frame));
        assert_eq!(
            p["formation_error_percent"].as_f64(),
            st.formation_error_percent
        );
        assert_eq!(
            p["distance_error_percent"].as_f64(),
            st.distance_error_percent
        );
        assert_eq!(p["scale"].as_f64(), st.scale);
        assert_eq!(p["step"].as_u64(), Some(u64::from(st.step)));
    }
    // At most 5 images per second of the run's wall time (+1).
    let wall_s = summary["loop_wall_time_s"]
        .as_f64()
        .expect("the loop's wall time");
    assert!(images >= 1, "{counts:?}");
    assert!(
        images as f64 <= 5.0 * wall_s + 2.0,
        "{images} in {wall_s} s"
    );
    assert!(
        recorder_log.contains("images dropped under pressure"),
        "{recorder_log}"
    );
    // Every topic the shipped layout opens is one the file has (robots
    // beyond this scenario's aside), and every field it plots exists.
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(tests::workspace().join("docs/foxglove-layout.json")).unwrap(),
    )
    .unwrap();
    let mut referenced = Vec::new();
    strings(&layout, &mut referenced);
    let robot_plot = &plots_by_robot;
    for r in referenced.iter().filter(|r| r.starts_with('/')) {
        let (topic, path) = r.split_once('.').unwrap_or((r.as_str(), ""));
        if let Some(n) = topic.strip_prefix("/plot/robot/") {
            let n: u32 = n.parse().unwrap();
            if let Some(sample) = robot_plot.get(&n) {
                assert!(sample.get(path).is_some(), "{r}: {sample}");
            }
            continue;
        }
        assert!(
            counts.contains_key(topic),
            "the layout opens {topic}: {counts:?}"
        );
        if topic == "/plot/controller" {
            assert!(plots[0].get(path).is_some(), "{r}");
        }
    }
    // The converged run: the desired points of its last frame (the
    // controller's desired pixels through that frame's true camera) lie on
    // the robots. (The last scene may carry the frame before: the last
    // status can reach the router after the last world state.)
    let final_poses: Vec<RobotPose> =
        serde_json::from_value(summary["final_poses"].clone()).unwrap();
    let st = last_status.as_ref().expect("a status");
    let w = &worlds[&st.frame];
    let last_desired: Vec<[f64; 2]> = st
        .robots
        .iter()
        .filter_map(|r| r.desired_px)
        .map(|[u, v]| {
            pixel_to_floor(&w.camera, &w.intrinsics, u, v)
                .0
                .expect("on the floor")
        })
        .collect();
    assert_eq!(last_desired.len(), final_poses.len());
    let worst = last_desired
        .iter()
        .zip(&final_poses)
        .map(|(d, p)| (d[0] - p.x_m).hypot(d[1] - p.y_m))
        .fold(0.0, f64::max);
    eprintln!("desired points to the converged robots: worst {worst:.4} m");
    assert!(worst < desired_m, "{worst}");
}

/// Every string in a JSON value.
fn strings(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(s) => out.push(s.clone()),
        Value::Array(a) => a.iter().for_each(|x| strings(x, out)),
        Value::Object(o) => o.iter().for_each(|(k, x)| {
            out.push(k.clone());
            strings(x, out)
        }),
        _ => {}
    }
}

/// Width and height from a PNG's header or a JPEG's start-of-frame.
fn image_size(data: &[u8], format: &str) -> (u32, u32) {
    match format {
        "png" => {
            assert_eq!(&data[..8], b"\x89PNG\r\n\x1a\n");
            let be = |k: usize| u32::from_be_bytes(data[k..k + 4].try_into().unwrap());
            (be(16), be(20))
        }
        "jpeg" => {
            assert_eq!(&data[..2], [0xff, 0xd8], "SOI");
            // Segments until a baseline or progressive start-of-frame.
            let mut k = 2;
            loop {
                assert_eq!(data[k], 0xff, "a marker at {k}");
                let marker = data[k + 1];
                let len = usize::from(u16::from_be_bytes([data[k + 2], data[k + 3]]));
                if marker == 0xc0 || marker == 0xc2 {
                    let h = u16::from_be_bytes([data[k + 5], data[k + 6]]);
                    let w = u16::from_be_bytes([data[k + 7], data[k + 8]]);
                    break (u32::from(w), u32::from(h));
                }
                k += 2 + len;
            }
        }
        other => panic!("format {other}"),
    }
}

// ---- the live view ----------------------------------------------------------

/// A `rendezvous view` on a free port; its guard and port.
fn start_view(dir: &Path, endpoint: &str, ns: &str) -> (Guard, u16) {
    let port_file = dir.join(format!("{}.port", unique("view")));
    // Every message (no rate limit): the test compares them all.
    let mut args = vec![
        "view".to_string(),
        "--max-hz".into(),
        "0".into(),
        "--port".into(),
        "0".into(),
        "--port-file".into(),
        s(&port_file),
    ];
    args.extend(client_args(endpoint, ns));
    let guard = Guard::spawn("view", "rendezvous", &args, &dir.join("view.log")).expect("view");
    let port =
        tests::wait_for_port_file(&port_file, &dir.join("view.log"), Duration::from_secs(30));
    (guard, port)
}

/// `rendezvous up SCENARIO` as a client of the router at `endpoint` in
/// `ns`, unrecorded, with `extra` flags; its guard and runs directory.
fn spawn_up(
    dir: &Path,
    scenario: &str,
    endpoint: &str,
    ns: &str,
    extra: &[&str],
) -> (Guard, std::path::PathBuf) {
    let runs = dir.join("runs");
    let mut args = vec!["--connect", endpoint, "--namespace", ns, "--no-record"];
    args.extend_from_slice(extra);
    let up = tests::Up::start(&scenario_path(scenario), &runs, &args);
    (up.guard, runs)
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Connects offering `subprotocols`.
async fn ws_connect(
    port: u16,
    subprotocols: &str,
) -> Result<(Ws, Option<String>), tokio_tungstenite::tungstenite::Error> {
    let mut req = format!("ws://127.0.0.1:{port}/").into_client_request()?;
    req.headers_mut().insert(
        "sec-websocket-protocol",
        HeaderValue::from_str(subprotocols).unwrap(),
    );
    let (ws, resp) = tokio_tungstenite::connect_async(req).await?;
    let chosen = resp
        .headers()
        .get("sec-websocket-protocol")
        .map(|v| v.to_str().unwrap().to_string());
    Ok((ws, chosen))
}

/// What `@foxglove/ws-protocol`'s client (tests/js/foxglove-client.mjs, run
/// by Node.js) saw of the view at `url`, with its flags: its JSON line.
/// Bounded by the script's own `seconds`.
pub(crate) async fn ws_protocol_client(url: &str, seconds: u32, flags: &[&str]) -> Value {
    let js = Path::new(env!("CARGO_MANIFEST_DIR")).join("js");
    assert!(
        js.join("node_modules/@foxglove/ws-protocol").is_dir(),
        "the real Foxglove client is not installed: npm ci --prefix tests/js (scripts/test.sh does it)"
    );
    let mut cmd = std::process::Command::new("node");
    cmd.arg(js.join("foxglove-client.mjs"))
        .arg(url)
        .arg(seconds.to_string())
        .args(flags);
    let out = tokio::task::spawn_blocking(move || cmd.output())
        .await
        .unwrap()
        .expect("node runs (Node.js 18 or later)");
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).unwrap_or_else(|e| {
        panic!(
            "the client's line: {e}: {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// A channel the server advertised.
struct Channel {
    topic: String,
    decode: Option<MessageDescriptor>,
}

/// What the test's client received, by topic.
#[derive(Default)]
struct Received {
    scenes: Vec<DynamicMessage>,
    transforms: Vec<DynamicMessage>,
    plots: Vec<Value>,
    robot_plots: usize,
    server_info: Option<Value>,
}

/// Reads the socket until `until`, until it has been quiet for 3 s after
/// the first message data, or once it holds `enough_scenes` scenes:
/// answers every advertisement of a wanted channel with a subscription
/// and decodes what arrives.
async fn client_loop(
    ws: &mut Ws,
    wanted: &[&str],
    until: Instant,
    enough_scenes: usize,
) -> Received {
    let mut channels: BTreeMap<u64, Channel> = BTreeMap::new();
    // subscription id -> channel id
    let mut subs: BTreeMap<u32, u64> = BTreeMap::new();
    let mut out = Received::default();
    let mut next_sub = 1u32;
    while out.scenes.len() < enough_scenes {
        let mut left = until.saturating_duration_since(Instant::now());
        if !out.scenes.is_empty() {
            left = left.min(Duration::from_secs(3));
        }
        let Ok(Some(Ok(m))) = tokio::time::timeout(left, ws.next()).await else {
            break;
        };
        match m {
            WsMessage::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => out.server_info = Some(v),
                    Some("advertise") => {
                        let mut subscriptions = Vec::new();
                        for c in v["channels"].as_array().unwrap() {
                            let topic = c["topic"].as_str().unwrap().to_string();
                            let id = c["id"].as_u64().unwrap();
                            let decode = (c["schemaEncoding"] == "protobuf").then(|| {
                                let bytes = base64::engine::general_purpose::STANDARD
                                    .decode(c["schema"].as_str().unwrap())
                                    .unwrap();
                                descriptor(&bytes, c["schemaName"].as_str().unwrap())
                            });
                            let want = wanted.iter().any(|w| topic.starts_with(w));
                            channels.insert(id, Channel { topic, decode });
                            if want {
                                subs.insert(next_sub, id);
                                subscriptions
                                    .push(serde_json::json!({"id": next_sub, "channelId": id}));
                                next_sub += 1;
                            }
                        }
                        if !subscriptions.is_empty() {
                            let m = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
                            ws.send(WsMessage::Text(m.to_string().into()))
                                .await
                                .unwrap();
                        }
                    }
                    // No asking again on `Unknown channel ID: N`: like
                    // `@foxglove/ws-protocol`, this client subscribes once,
                    // and the view's proxy mends the SDK's advertising race
                    // (`viewing::resubscribe`).
                    _ => {}
                }
            }
            WsMessage::Binary(b) => {
                // Message data: opcode 1, subscription id (u32 LE), log time
                // (u64 LE), payload.
                if b.first() != Some(&1) {
                    continue;
                }
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let payload = &b[13..];
                let ch = &channels[&subs[&sub]];
                match (&ch.decode, ch.topic.as_str()) {
                    (Some(d), "/floor/scene") => out.scenes.push(decode_proto(d, payload)),
                    (Some(d), "/floor/tf") => out.transforms.push(decode_proto(d, payload)),
                    (None, "/plot/controller") => {
                        out.plots.push(serde_json::from_slice(payload).unwrap())
                    }
                    (None, t) if t.starts_with("/plot/robot/") => out.robot_plots += 1,
                    _ => {}
                }
            }
            _ => {}
        }
    }
    out
}

/// What `@foxglove/ws-protocol`'s client read of a fig5 run of `frames`
/// frames: a session under its own name that began with `serverInfo`, the
/// view's channels, nine in ten scenes, and a last controller plot (parsed
/// by the client) equal to the controller's status of that frame.
fn check_ws_protocol_client(
    real: &Value,
    ns: &str,
    frames: usize,
    statuses: &BTreeMap<u64, ControllerStatus>,
) {
    assert_eq!(real["ok"], true, "{real}");
    assert_eq!(real["protocol"], "foxglove.websocket.v1", "{real}");
    assert_eq!(real["firstOp"], "serverInfo", "{real}");
    assert!(
        real["serverInfo"]["name"]
            .as_str()
            .unwrap_or("")
            .contains(ns),
        "{}",
        real["serverInfo"]
    );
    let topics: Vec<&str> = real["channels"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|c| c["topic"].as_str())
        .collect();
    for t in ["/floor/scene", "/floor/tf", "/plot/controller"] {
        assert!(topics.contains(&t), "{t} not advertised: {topics:?}");
    }
    // No subscription refused reached it (the proxy asks again).
    let refused: Vec<&Value> = real["statuses"]
        .as_array()
        .expect("the statuses")
        .iter()
        .filter(|s| {
            s["message"]
                .as_str()
                .unwrap_or("")
                .starts_with("Unknown channel")
        })
        .collect();
    assert!(refused.is_empty(), "{refused:?}");
    let scenes = real["messages"]["/floor/scene"].as_u64().unwrap_or(0) as usize;
    eprintln!("ws-protocol client: {scenes} scenes of {frames} frames, topics {topics:?}");
    assert!(scenes * 10 >= frames * 9, "{scenes} scenes of {frames}");
    let plot = &real["json"]["/plot/controller"];
    let st = &statuses[&plot["frame"].as_u64().expect("a frame")];
    assert_eq!(
        plot["formation_error_percent"].as_f64(),
        st.formation_error_percent
    );
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn the_live_view_serves_what_the_run_publishes() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("fox-live");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("fox");
    let (_view, port) = start_view(&dir, &endpoint, &ns);

    // Every subprotocol offer a Foxglove client makes gets a session,
    // answered with a name it offered, and the session starts with the
    // server's `serverInfo`.
    for (offer, want) in [
        ("foxglove.sdk.v1", "foxglove.sdk.v1"),
        ("foxglove.sdk.v1.1", "foxglove.sdk.v1.1"),
        ("foxglove.websocket.v1, foxglove.sdk.v1", "foxglove.sdk.v1"),
        ("foxglove.sdk.v1, foxglove.sdk.v1.1", "foxglove.sdk.v1.1"),
        ("foxglove.websocket.v1", "foxglove.websocket.v1"),
    ] {
        let (mut ws, chosen) = ws_connect(port, offer).await.expect(offer);
        assert_eq!(chosen.as_deref(), Some(want), "{offer}");
        let first = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .expect("a first message within 10 s")
            .expect("open")
            .expect("a message");
        let info: Value = serde_json::from_str(first.to_text().expect("text")).unwrap();
        assert_eq!(info["op"], "serverInfo", "{offer}: {info}");
    }
    // A name the server does not speak is refused (HTTP 400).
    assert!(ws_connect(port, "graphql-ws").await.is_err());
    // The client that reads the run offers only the protocol's old name,
    // as Foxglove Studio, Lichtblick up to 1.21 and `@foxglove/ws-protocol`
    // clients do: the view's proxy maps it to the SDK's `foxglove.sdk.v1`
    // (the same wire protocol) and answers with the client's own name.
    let (mut ws, chosen) = ws_connect(port, "foxglove.websocket.v1")
        .await
        .expect("connects");
    assert_eq!(chosen.as_deref(), Some("foxglove.websocket.v1"));

    // What the run publishes, seen by the test's own session.
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let keys = protocol::Keys::new(&ns).unwrap();
    let world_sub = session
        .declare_subscriber(keys.world_state())
        .with(zenoh::handlers::FifoChannel::new(100_000))
        .await
        .unwrap();
    let status_sub = session
        .declare_subscriber(keys.controller_status())
        .with(zenoh::handlers::FifoChannel::new(100_000))
        .await
        .unwrap();

    // Beside it, Foxglove's own protocol library, a client written by
    // others: it subscribes to every channel and reads until the run has
    // been quiet for 3 s.
    let url = format!("ws://127.0.0.1:{port}/");
    let real = tokio::spawn(async move { ws_protocol_client(&url, 120, &["--quiet", "3"]).await });

    let (mut up, runs) = spawn_up(
        &dir,
        "fig5",
        &endpoint,
        &ns,
        &["--clock", "realtime", "--speed", "8"],
    );
    // The run ends on its own (converged); the client reads until then.
    let received = client_loop(
        &mut ws,
        &["/floor/scene", "/floor/tf", "/plot/"],
        Instant::now() + Duration::from_secs(90),
        usize::MAX,
    )
    .await;
    let real = real.await.expect("the client's task");
    let status = tokio::task::spawn_blocking(move || up.wait_for_exit(Duration::from_secs(120)))
        .await
        .unwrap()
        .expect("up ends");
    assert!(status.success(), "{status}");
    let summary = tests::read_summary(&runs);
    assert_eq!(summary["converged"], Value::Bool(true));

    let mut worlds: BTreeMap<u64, WorldState> = BTreeMap::new();
    while let Ok(Some(s)) = world_sub.try_recv() {
        let w: WorldState = decode_sample(&s).unwrap();
        worlds.insert(w.tick, w);
    }
    let mut statuses: BTreeMap<u64, ControllerStatus> = BTreeMap::new();
    while let Ok(Some(s)) = status_sub.try_recv() {
        let st: ControllerStatus = decode_sample(&s).unwrap();
        statuses.insert(st.frame, st);
    }
    assert!(received.server_info.is_some());
    let frames = summary["frames"].as_u64().unwrap() as usize;
    eprintln!(
        "frames {frames}: client got {} scenes, {} transforms, {} controller plots, {} robot plots",
        received.scenes.len(),
        received.transforms.len(),
        received.plots.len(),
        received.robot_plots
    );
    assert!(
        received.scenes.len() * 10 >= frames * 9,
        "{}",
        received.scenes.len()
    );
    let mut robots = 0;
    for scene in &received.scenes {
        robots += check_scene_robots(scene, &worlds);
    }
    assert_eq!(robots, 4 * received.scenes.len());
    // Each transform set equals some world state's (the one with its
    // camera position and first robot's place).
    for tf in &received.transforms {
        let all = list(field(tf, "transforms"));
        let (cam, robot) = (msg(all[0].clone()), msg(all[1].clone()));
        let c = [
            at(&cam, &["translation", "x"]),
            at(&cam, &["translation", "y"]),
            at(&cam, &["translation", "z"]),
        ];
        let r = [
            at(&robot, &["translation", "x"]),
            at(&robot, &["translation", "y"]),
        ];
        let w = worlds
            .values()
            .find(|w| w.camera.position_m == c && [w.robots[0].pose.x_m, w.robots[0].pose.y_m] == r)
            .expect("a published world state");
        check_transforms(tf, w);
    }
    assert!(received.plots.len() * 10 >= frames * 9);
    for p in &received.plots {
        let st = &statuses[&p["frame"].as_u64().unwrap()];
        assert_eq!(
            p["formation_error_percent"].as_f64(),
            st.formation_error_percent
        );
        assert_eq!(
            p["distance_error_percent"].as_f64(),
            st.distance_error_percent
        );
    }
    assert!(received.robot_plots >= 4 * frames * 9 / 10);
    check_ws_protocol_client(&real, &ns, frames, &statuses);
    let _ = session.close().await;
}

#[tokio::test(flavor = "multi_thread")]
#[allow(clippy::await_holding_lock)]
async fn killing_the_viewer_and_the_recorder_mid_run_changes_nothing() {
    let _serial = one_system_at_a_time();
    let dir = temp_dir("fox-kill");
    let (_router, endpoint) = start_router(&dir).expect("router");
    let ns = unique("foxkill");
    let (view, port) = start_view(&dir, &endpoint, &ns);
    let (mut ws, _) = ws_connect(port, "foxglove.sdk.v1").await.expect("connects");
    // Both subscribed before the run starts.
    let session = client_connect(&endpoint, &ns)
        .open()
        .await
        .expect("session");
    let keys = protocol::Keys::new(&ns).unwrap();
    let recorder = tests::start_recorder(
        &session,
        &endpoint,
        &ns,
        &dir.join("killed.mcap"),
        &dir.join("record.log"),
    )
    .await
    .expect("the recorder comes up");
    // The world's tick, from a callback that never holds the run up (an
    // unread subscriber queue would: lockstep messages are never dropped).
    let tick = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let latest = tick.clone();
    let _world_sub = session
        .declare_subscriber(keys.world_state())
        .callback(move |s| {
            if let Ok(w) = decode_sample::<WorldState>(&s) {
                latest.fetch_max(w.tick, std::sync::atomic::Ordering::Relaxed);
            }
        })
        .await
        .unwrap();

    let (mut up, runs) = spawn_up(&dir, "fig6", &endpoint, &ns, &[]);
    // The client is subscribed and receives the run's first scenes (the
    // processes may take seconds to start on a loaded machine); the run
    // goes on to a quarter in (fig6 has about 750 frames); then both die.
    let received = client_loop(
        &mut ws,
        &["/floor/scene", "/camera/", "/plot/"],
        Instant::now() + Duration::from_secs(60),
        5,
    )
    .await;
    let until = Instant::now() + Duration::from_secs(120);
    while tick.load(std::sync::atomic::Ordering::Relaxed) < 200 {
        assert!(Instant::now() < until, "the run never got to tick 200");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let killed_at = tick.load(std::sync::atomic::Ordering::Relaxed);
    view.signal(Signal::SIGKILL);
    recorder.signal(Signal::SIGKILL);
    drop(ws);
    let status = tokio::task::spawn_blocking(move || up.wait_for_exit(Duration::from_secs(300)))
        .await
        .unwrap()
        .expect("up ends");
    assert!(status.success(), "{status}");
    eprintln!(
        "killed at tick {killed_at}; before, the client had {} scenes",
        received.scenes.len()
    );
    assert!(
        killed_at < 600,
        "the run was nearly over at the kill: {killed_at}"
    );
    assert!(!received.scenes.is_empty());
    let distributed = tests::read_summary(&runs);
    let local = system::run_local(&tests::scenario("fig6"))
        .expect("runs")
        .summary;
    eprintln!(
        "cycles {} (in-process {}), lockstep timeouts {}",
        distributed["cycles"], local.cycles, distributed["lockstep_timeouts"]
    );
    assert_eq!(distributed["converged"], Value::Bool(true));
    assert_eq!(distributed["lockstep_timeouts"].as_u64(), Some(0));
    assert_eq!(distributed["failures"], serde_json::json!([]));
    let poses: Vec<RobotPose> = serde_json::from_value(distributed["final_poses"].clone()).unwrap();
    for (p, q) in poses.iter().zip(&local.ground_truth.final_poses) {
        assert!(
            (p.x_m - q.x_m).abs() <= 1e-6
                && (p.y_m - q.y_m).abs() <= 1e-6
                && (p.heading_rad - q.heading_rad).abs() <= 1e-6,
            "{p:?} vs {q:?}"
        );
    }
    assert_eq!(distributed["cycles"].as_u64(), Some(local.cycles));
    let _ = session.close().await;
}
