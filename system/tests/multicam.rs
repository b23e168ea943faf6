//! Two cameras with partial views, closed loop, in-process (issue 26's
//! first case, T-RO 2015 section V: S1 = {1, 2, 3}, S2 = {2, 3, 4}): each
//! unit (`controller_node::multicam::unit_motions`) sees its three robots
//! on a floor frame of its own (a rigid motion of the ground, as two
//! cameras' rectified images are), each robot sums its units' vectors and
//! drives by the paper's law (`robot_agent::combine`), unicycles
//! integrated here. Checked against the ground truth: every pairwise
//! distance of the team ends at the template's (an independent measure:
//! no fit), and the Lyapunov function `V = sum_j V_j` never grows.

use std::collections::BTreeMap;

use controller_node::geometry::RectifiedPoint;
use controller_node::multicam::{unit_motions, CameraGraph, SeenRobot};
use rand::{Rng, SeedableRng};
use robot_agent::combine::{Combiner, MotionGains, UnitVector};

const DT: f64 = 0.01;
const GAINS: MotionGains = MotionGains { k_v: 0.5, k_w: 2.0 };

/// One camera's floor frame: a rotation and a shift of the ground.
struct Frame {
    turn: f64,
    shift: (f64, f64),
}

impl Frame {
    fn see(&self, id: u32, p: (f64, f64, f64)) -> SeenRobot {
        let (s, c) = self.turn.sin_cos();
        SeenRobot {
            id,
            point: RectifiedPoint::new(
                self.shift.0 + c * p.0 - s * p.1,
                self.shift.1 + s * p.0 + c * p.1,
            ),
            heading: p.2 + self.turn,
        }
    }
}

/// The run's result: the worst pairwise distance error at the end
/// (metres), the largest step up of V (relative), V at the start and at
/// the end, and the time V first fell under 1e-8 of its start.
struct Run {
    worst_distance_m: f64,
    worst_rise: f64,
    v0: f64,
    v_end: f64,
    settled_s: Option<f64>,
    poses: Vec<(f64, f64, f64)>,
}

fn run(
    template: &[(u32, f64, f64)],
    views: &[(u32, Vec<u32>, Frame)],
    start: &[(f64, f64, f64)],
    duration_s: f64,
) -> Run {
    let shape: BTreeMap<u32, RectifiedPoint> = template
        .iter()
        .map(|&(id, x, y)| (id, RectifiedPoint::new(x, y)))
        .collect();
    let mut poses = start.to_vec();
    let mut combiners = vec![Combiner::default(); template.len()];
    let (mut worst_rise, mut last_v, mut v0, mut settled_s) = (0.0f64, f64::NAN, f64::NAN, None);
    let steps = (duration_s / DT).round() as usize;
    for step in 0..=steps {
        let t = step as f64 * DT;
        let mut v = 0.0;
        for (camera, sees, frame) in views {
            let seen: Vec<SeenRobot> = sees
                .iter()
                .map(|&id| frame.see(id, poses[(id - 1) as usize]))
                .collect();
            let u = unit_motions(&seen, &shape).expect("the unit places its robots");
            v += u.cost;
            for m in u.motions {
                combiners[(m.id - 1) as usize].receive(UnitVector {
                    camera: camera.to_string(),
                    frame: step as u64,
                    stamp_s: t,
                    valid_for_s: 0.05,
                    ahead: m.ahead,
                    left: m.left,
                    neighbours: Vec::new(),
                    scale_refs: Vec::new(),
                });
            }
        }
        if step == 0 {
            v0 = v;
        } else {
            worst_rise = worst_rise.max((v - last_v) / v0);
        }
        if settled_s.is_none() && v < 1e-8 * v0 {
            settled_s = Some(t);
        }
        last_v = v;
        for (k, p) in poses.iter_mut().enumerate() {
            // No fresh vector: no command (the agent's watchdog stops it).
            let (lin, ang) = combiners[k].law_at(t, GAINS).unwrap_or((0.0, 0.0));
            p.0 += lin * p.2.cos() * DT;
            p.1 += lin * p.2.sin() * DT;
            p.2 += ang * DT;
        }
    }
    let mut worst_distance_m = 0.0f64;
    for (a, &(_, ax, ay)) in template.iter().enumerate() {
        for (b, &(_, bx, by)) in template.iter().enumerate().skip(a + 1) {
            let want = (ax - bx).hypot(ay - by);
            let got = (poses[a].0 - poses[b].0).hypot(poses[a].1 - poses[b].1);
            worst_distance_m = worst_distance_m.max((want - got).abs());
        }
    }
    Run {
        worst_distance_m,
        worst_rise,
        v0,
        v_end: last_v,
        settled_s,
        poses,
    }
}

/// A shipped scenario's text (`scenarios/NAME.toml`).
fn shipped_text(name: &str) -> String {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A shipped scenario, parsed.
fn shipped(name: &str) -> system::Scenario {
    system::Scenario::parse(&shipped_text(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// The two views of the paper's first case, each on a floor frame of its
/// own (turned and shifted differently: the vectors, in each robot's own
/// frame, do not depend on it).
fn two_views() -> Vec<(u32, Vec<u32>, Frame)> {
    vec![
        (
            0,
            vec![1, 2, 3],
            Frame {
                turn: 0.4,
                shift: (1.0, -2.0),
            },
        ),
        (
            1,
            vec![2, 3, 4],
            Frame {
                turn: -1.9,
                shift: (-0.5, 3.0),
            },
        ),
    ]
}

/// The paper's first case meets Corollary 1 (a tree, two robots shared,
/// none in three views): it converges from any start. To a square and to
/// a T, from 20 seeded random starts each (2 m by 2 m, any headings,
/// starts at least 0.2 m apart), 240 s at 10 ms steps. Measured: every
/// pairwise distance ends within 2.1e-13 m (square) and 7.4e-8 m (T) of
/// the template's; V's worst step up 9e-28 of V(0) (round-off: it never
/// grew); V under 1e-8 of its start by 70.8 s (square) and 136.1 s (T),
/// the slowest start. Bounds: 2e-7 m, 1e-12 of V(0), V under 1e-8 V(0)
/// at the end.
#[test]
fn two_cameras_sharing_two_robots_form_a_square_and_a_t() {
    let square = [(1, 0.0, 0.0), (2, 0.5, 0.0), (3, 0.5, 0.5), (4, 0.0, 0.5)];
    let tee = [(1, 0.0, 0.6), (2, 0.3, 0.6), (3, 0.6, 0.6), (4, 0.3, 0.0)];
    let g = CameraGraph::new(two_views().into_iter().map(|(c, s, _)| (c, s)));
    let c = g.conditions(&[1, 2, 3, 4]);
    assert!(c.globally_convergent(), "{c:?}");
    for (name, template) in [("square", square), ("T", tee)] {
        let (mut worst, mut rise, mut slowest) = (0.0f64, 0.0f64, 0.0f64);
        for seed in 0..20u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut start: Vec<(f64, f64, f64)> = Vec::new();
            while start.len() < 4 {
                let p = (
                    rng.random_range(0.0..2.0),
                    rng.random_range(0.0..2.0),
                    rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
                );
                if start.iter().all(|q| (p.0 - q.0).hypot(p.1 - q.1) >= 0.2) {
                    start.push(p);
                }
            }
            let r = run(&template, &two_views(), &start, 240.0);
            assert!(
                r.v0 > 0.0 && r.v_end < 1e-8 * r.v0,
                "{name} seed {seed}: V {} -> {}",
                r.v0,
                r.v_end
            );
            worst = worst.max(r.worst_distance_m);
            rise = rise.max(r.worst_rise);
            slowest = slowest.max(r.settled_s.unwrap_or(f64::INFINITY));
        }
        eprintln!(
            "{name}: worst end distance error {worst:.2e} m, V's worst step up {rise:.2e} of V(0), V under 1e-8 V(0) by {slowest:.1} s"
        );
        assert!(worst < 2e-7, "{name}: {worst}");
        assert!(
            rise < 1e-12,
            "{name}: V grew by {rise} of its start in one step"
        );
    }
}

/// A robot no unit sees is never driven (no vector, no command); the
/// others still form their part: with camera 1 gone, robot 4 stays where
/// it is and robots 1 to 3 take the template's shape among themselves.
#[test]
fn a_robot_no_camera_sees_is_not_driven() {
    let square = [(1, 0.0, 0.0), (2, 0.5, 0.0), (3, 0.5, 0.5), (4, 0.0, 0.5)];
    let mut views = two_views();
    views.truncate(1);
    let start = [
        (0.2, 0.1, 0.3),
        (1.4, 0.3, 2.0),
        (1.1, 1.5, -1.0),
        (0.3, 1.2, 0.5),
    ];
    let g = CameraGraph::new(views.iter().map(|(c, s, _)| (*c, s.clone())));
    assert_eq!(g.conditions(&[1, 2, 3, 4]).uncovered, vec![4]);
    // Robot 4 unseen: its pose, integrated from no command, is unchanged,
    // and V (camera 0's alone) still goes to zero.
    let r = run(&square, &views, &start, 120.0);
    assert!(r.v_end < 1e-6 * r.v0, "{} -> {}", r.v0, r.v_end);
    assert_eq!(r.poses[3], start[3]);
    for (a, b) in [(0, 1), (1, 2), (0, 2)] {
        let want = (square[a].1 - square[b].1).hypot(square[a].2 - square[b].2);
        let got = (r.poses[a].0 - r.poses[b].0).hypot(r.poses[a].1 - r.poses[b].1);
        assert!(
            (want - got).abs() < 1e-3,
            "robots {} and {}: {got} m, want {want}",
            a + 1,
            b + 1
        );
    }
}

/// A camera straight down from `height` m above `(x, y)`, turned `turn`
/// about the vertical; 800 px focal length, 1280 x 960.
fn down(x: f64, y: f64, height: f64, turn: f64) -> (protocol::CameraPose, protocol::Intrinsics) {
    let (s, c) = turn.sin_cos();
    (
        protocol::CameraPose {
            position_m: [x, y, height],
            // diag(1, -1, -1) Rz(turn)^T, rows.
            world_to_camera: [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]],
        },
        protocol::Intrinsics {
            focal_px: 800.0,
            principal_point: [640.0, 480.0],
            image_size: protocol::ImageSize::new(1280, 960),
            radial_k1: 0.0,
        },
    )
}

/// The rectangle of landmarks `first..first + 4` with corner `c0` at
/// `origin`, `width` by `height`, counter-clockwise seen from above.
fn landmarks(first: u32, origin: [f64; 2], width: f64, height: f64) -> Vec<(u32, [f64; 2])> {
    let [x, y] = origin;
    vec![
        (first, [x, y]),
        (first + 1, [x + width, y]),
        (first + 2, [x + width, y + height]),
        (first + 3, [x, y + height]),
    ]
}

/// The whole pipeline of two units with partial views, in-process: two
/// virtual cameras (different poses, each with landmarks of its own)
/// see S1 = {1, 2, 3} and S2 = {2, 3, 4}; each unit
/// (`controller_node::unit::ControlUnit`) rectifies its frame, places its
/// robots on the target formation (rectified from a target image) and
/// sends the wire vectors; each robot's real agent step
/// (`robot_agent::step::AgentNode`, real time on the simulated clock)
/// sums them and drives by the gains of the test above through its caps
/// (0.03 m/s) and watchdog; unicycles
/// integrated here from the wheel speeds. Checked against the ground
/// truth: every pairwise distance ends at the target's (a 0.3 m square),
/// from ten random starts.
#[test]
fn two_units_through_cameras_rectification_and_agents_reach_the_square() {
    use controller_node::control::Target;
    use controller_node::rectify::{RectangleLayout, RectangleMethod, RectificationMode};
    use controller_node::unit::{ControlUnit, UnitConfig};
    use protocol::{ImagePoints, RobotPose, Step as _};
    use robot_agent::agent::AgentConfig;
    use robot_agent::step::{AgentInput, AgentNode};
    use robot_agent::DiffDrive;

    let square = [
        (1, 0.35, 0.35),
        (2, 0.65, 0.35),
        (3, 0.65, 0.65),
        (4, 0.35, 0.65),
    ];
    let mode = |first: u32, w: f64, h: f64| RectificationMode::Rectangle {
        layout: RectangleLayout {
            ids: [first, first + 1, first + 2, first + 3],
            width: w,
            height: h,
        },
        method: RectangleMethod::FourPoint,
    };
    let views = [
        (
            "a",
            down(0.4, 0.45, 2.5, 0.0),
            landmarks(100, [0.0, 0.0], 1.0, 1.0),
            mode(100, 1.0, 1.0),
            vec![1, 2, 3],
        ),
        (
            "b",
            down(0.6, 0.55, 2.2, 0.7),
            landmarks(200, [0.2, 0.1], 1.0, 0.8),
            mode(200, 1.0, 0.8),
            vec![2, 3, 4],
        ),
    ];
    // The target image: the square seen by camera a.
    let target_poses: Vec<RobotPose> = square
        .iter()
        .map(|&(id, x, y)| RobotPose {
            id,
            x_m: x,
            y_m: y,
            heading_rad: 0.0,
        })
        .collect();
    let (pose_a, k_a) = &views[0].1;
    let target_obs = camera_node::virtual_camera::VirtualCamera::new(Default::default(), 0)
        .observe(pose_a, k_a, &target_poses, &views[0].2);
    let target = Target::new(&target_obs, &views[0].3).expect("the target rectifies");
    let drive = DiffDrive::KHEPERA_III;
    let mut rng = rand::rngs::StdRng::seed_from_u64(26);
    let mut worst = 0.0f64;
    for start in 0..10 {
        let mut units: Vec<ControlUnit> = views
            .iter()
            .map(|(cam, _, _, mode, _)| {
                ControlUnit::new(
                    UnitConfig {
                        camera: cam.to_string(),
                        rectification: *mode,
                        valid_for_s: 0.3,
                        scale_free: false,
                        min_scale: 0.0,
                        dwell_s: 0.0,
                        marker_front_m: None,
                    },
                    &target,
                )
            })
            .collect();
        let mut cameras: Vec<_> = (0..2)
            .map(|i| camera_node::virtual_camera::VirtualCamera::new(Default::default(), i))
            .collect();
        let mut agents: Vec<AgentNode> = (1..=4)
            .map(|id| {
                let config = AgentConfig {
                    motion_gains: GAINS,
                    ..AgentConfig::khepera(id)
                };
                AgentNode::new(config, protocol::Clock::Realtime)
            })
            .collect();
        let mut poses: Vec<RobotPose> = (1..=4)
            .map(|id| RobotPose {
                id,
                x_m: rng.random_range(0.3..0.7),
                y_m: rng.random_range(0.3..0.7),
                heading_rad: rng.random_range(-3.1..3.1),
            })
            .collect();
        let (dt, frame_every) = (0.02, 5);
        for step in 0..(240.0 / dt) as u64 {
            let t = step as f64 * dt;
            let now = protocol::Now::same(t);
            if step % frame_every == 0 {
                for (i, (cam, (pose, k), marks, _, sees)) in views.iter().enumerate() {
                    let in_view: Vec<RobotPose> = poses
                        .iter()
                        .filter(|p| sees.contains(&p.id))
                        .copied()
                        .collect();
                    let points = ImagePoints {
                        camera_id: cam.to_string(),
                        frame: step,
                        capture_time_s: t,
                        observations: cameras[i].observe(pose, k, &in_view, marks),
                    };
                    let frame = units[i]
                        .on_points(&points)
                        .expect("the unit places its robots");
                    assert_eq!(frame.motions.len(), 3);
                    for m in frame.motions {
                        let agent = &mut agents[(m.robot_id - 1) as usize];
                        let out = agent.step(
                            now,
                            AgentInput::Motion {
                                camera: cam.to_string(),
                                motion: m,
                            },
                        );
                        assert!(out.log.is_empty(), "{:?}", out.log);
                    }
                }
            }
            for (a, p) in agents.iter_mut().zip(poses.iter_mut()) {
                let w = a.on_timer(t).wheels;
                let r = drive.wheel_radius_m;
                let v = r * (w.left_radps + w.right_radps) / 2.0;
                let omega = r * (w.right_radps - w.left_radps) / drive.wheel_base_m;
                // The world's heading: the robot moves along heading + pi/2.
                p.x_m -= v * p.heading_rad.sin() * dt;
                p.y_m += v * p.heading_rad.cos() * dt;
                p.heading_rad += omega * dt;
            }
        }
        for a in 0..4 {
            for b in a + 1..4 {
                let want = (square[a].1 - square[b].1).hypot(square[a].2 - square[b].2);
                let got = (poses[a].x_m - poses[b].x_m).hypot(poses[a].y_m - poses[b].y_m);
                worst = worst.max((want - got).abs());
            }
        }
        // Noise-free: 4.4e-14 m measured (floating point).
        assert!(worst < 1e-10, "start {start}: {worst} m, {poses:?}");
    }
    eprintln!("two units through cameras and agents: worst distance error {worst:.2e} m");
}

/// The shipped scenarios of the paper's first case (a fixed and a
/// hand-held camera, S1 = {1, 2, 3}, S2 = {2, 3, 4} at the start, to a
/// square and to a T) in-process (`run_local`: a virtual camera and a
/// control unit per camera, the agents' real steps, lockstep), against
/// the world's ground truth: both converge (0.5 %) without a contact,
/// every pairwise distance ends near the template's, the camera graph
/// ends connected and covered with V near zero, and the run is
/// deterministic. Each unit runs the safety filter on what its camera
/// sees. Measured: square 89.6 s, worst distance error 2.8 mm (56.4 s and
/// 1.7 mm without the filter); T 80.3 s, 2.2 mm (bounds 6 and 4.5 mm).
#[test]
fn the_two_camera_scenarios_converge_in_process() {
    for (name, bound_m) in [("two-cameras", 6e-3), ("two-cameras-t", 4.5e-3)] {
        let scn = shipped(name);
        let r = system::run_local(&scn).expect("runs");
        let g = &r.summary.ground_truth;
        assert!(g.converged, "{name}: {g:?}");
        assert_eq!(g.collisions, 0, "{name}");
        assert_eq!(r.summary.lockstep_timeouts, 0, "{name}");
        let target = scn.target_poses();
        let worst = worst_distance_error(&target, &g.final_poses);
        let cams = r.cameras.as_ref().expect("the camera graph");
        eprintln!(
            "{name}: converged at {:?} s, worst distance error {:.2} mm, {} of {} views not connected",
            g.convergence_time_s,
            worst * 1e3,
            cams.disconnected,
            cams.views
        );
        assert!(worst < bound_m, "{name}: {worst} m");
        assert!(cams.connected && cams.covered, "{name}: {cams:?}");
        assert!(cams.cost_m2 < 1e-4, "{name}: V = {}", cams.cost_m2);
        assert!(!cams.timeline.is_empty() && cams.timeline[0].cost_m2 > 100.0 * cams.cost_m2);
        let again = system::run_local(&scn).expect("runs");
        assert_eq!(
            again.summary.ground_truth.final_poses, g.final_poses,
            "{name}: deterministic"
        );
    }
}

/// The scale-free case (`scenarios/two-cameras-scale-free.toml`, TCST
/// 2019): two cameras of different resolutions, one flying and zooming,
/// units told no scale. In-process, against the ground truth: the team
/// reaches the square's shape (0.5 % after the best similarity) at a size
/// of its own, not the template's (the paper's measure against the
/// template, its inter-robot distances, is far off); the views switch on
/// the way (the camera graph's links change); deterministic. Measured:
/// converged at 31.5 s, 0.27 % of shape, the square 0.72 times the
/// template's size (28 % off its distances), the cameras sharing 2, then
/// 3, then 4 robots, no contact (the agents' floor, the units' metres
/// from the markers; asserted).
#[test]
fn the_scale_free_scenario_reaches_the_square_at_a_size_of_its_own() {
    let scn = shipped("two-cameras-scale-free");
    let r = system::run_local(&scn).expect("runs");
    let g = &r.summary.ground_truth;
    assert!(g.converged, "{g:?}");
    assert!(g.final_formation_error_percent < 0.5);
    // The size: the mean inter-robot distance over the template's.
    let mean_distance = |p: &[protocol::RobotPose]| {
        let mut sum = 0.0;
        for (i, a) in p.iter().enumerate() {
            for b in &p[i + 1..] {
                sum += (a.x_m - b.x_m).hypot(a.y_m - b.y_m);
            }
        }
        sum / (p.len() * (p.len() - 1) / 2) as f64
    };
    let size = mean_distance(&g.final_poses) / mean_distance(&scn.target_poses());
    let cams = r.cameras.as_ref().expect("the camera graph");
    let mut shared: Vec<u32> = cams
        .timeline
        .iter()
        .flat_map(|e| e.links.iter().map(|l| l.2))
        .collect();
    shared.dedup();
    eprintln!(
        "converged at {:?} s, {:.3} % of shape, {:.1} % off the template's distances, size {size:.3}, shared over time {shared:?}, {} contacts",
        g.convergence_time_s, g.final_formation_error_percent, g.final_distance_error_percent, g.collisions
    );
    assert!(size > 0.5 && size < 0.9, "{size}");
    assert_eq!(g.collisions, 0, "the agents' floor");
    assert!(g.final_distance_error_percent > 10.0);
    assert!(shared.len() >= 3, "the views switch: {shared:?}");
    assert!(cams.connected && cams.covered, "{cams:?}");
    let again = system::run_local(&scn).expect("runs");
    assert_eq!(
        again.summary.ground_truth.final_poses, g.final_poses,
        "deterministic"
    );
    // With a floor of 0.8 on the size it does not end below it (measured:
    // converged at 39.4 s, 0.91 times the template's size; 34.9 s and
    // 1.05 without the agents' floor: the floor pushes the units' partial
    // fits out, and the size is free above it).
    let text = shipped_text("two-cameras-scale-free");
    let floored = text.replace("scale = \"free\"\n", "scale = \"free\"\nmin_scale = 0.8\n");
    let scn = system::Scenario::parse(&floored).expect("parses");
    let r = system::run_local(&scn).expect("runs");
    let g = &r.summary.ground_truth;
    let size = mean_distance(&g.final_poses) / mean_distance(&scn.target_poses());
    eprintln!(
        "floor 0.8: converged at {:?} s, {:.3} % of shape, size {size:.3}, {} contacts",
        g.convergence_time_s, g.final_formation_error_percent, g.collisions
    );
    assert!(g.converged, "{g:?}");
    assert!(size > 0.78, "{size}");
    assert_eq!(g.collisions, 0, "the agents' floor");
}

/// Issue 26's noise goal, where one camera can see the whole team: with
/// sigma = 1 px in every camera, the two-camera square
/// (`scenarios/two-cameras.toml`) ends no farther from its formation than
/// 1.5 times the same team seen whole by one camera above it (the
/// centralised controller of the seed paper), over the same 10 seeds,
/// 200 s each without stopping at convergence. Ground truth: the world's
/// formation error at the end. Measured: median 0.035 % (two cameras)
/// against 0.199 % (one camera), 0.18 times.
#[test]
fn with_one_pixel_of_noise_two_cameras_end_within_1_5_times_one_cameras_error() {
    use sim_world::motion::{Aim, Motion};
    let mut two = shipped("two-cameras");
    two.camera.noise_px = 1.0;
    two.duration_s = 200.0;
    two.convergence.stop_when_converged = false;
    // The same team, floor and landmarks, seen whole from 1.8 m.
    let mut one = two.clone();
    one.cameras.clear();
    one.camera.motion = Motion::Static {
        position: [0.5, 0.45, 1.8],
    };
    one.camera.aim = Aim::LookAt {
        point: [0.5, 0.5, 0.0],
        roll_rad: std::f64::consts::FRAC_PI_2,
        roll_wobble_rad: 0.0,
        tilt_wobble_rad: 0.0,
        wobble_period_s: 1.0,
    };
    let median = |scn: &system::Scenario| -> f64 {
        let mut e: Vec<f64> = (1..=10)
            .map(|seed| {
                let mut s = scn.clone();
                s.seed = seed;
                let g = system::run_local(&s).expect("runs").summary.ground_truth;
                assert!(g.converged, "seed {seed}: {g:?}");
                g.final_formation_error_percent
            })
            .collect();
        e.sort_by(f64::total_cmp);
        (e[4] + e[5]) / 2.0
    };
    let (e2, e1) = (median(&two), median(&one));
    eprintln!(
        "sigma 1 px: two cameras {e2:.3} %, one camera {e1:.3} %: {:.2} times",
        e2 / e1
    );
    assert!(e2 <= 1.5 * e1, "{e2} % against {e1} %");
}

/// Twelve robots to a circle 2 m across under three drones in a row that
/// keep their robots in view (`scenarios/three-cameras-circle.toml`,
/// T-RO 2015 Algorithm 1 as the world flies it), in-process, against the
/// ground truth: it converges, no robot is ever left unseen and the
/// graph never comes apart, every pairwise distance ends near the
/// template's, and the drones moved (each its own way, none under its
/// lowest height), without a contact: each unit's filter steers what
/// its camera sees, and each agent keeps the floor on its own whole
/// command (`robot_agent::avoid`). Measured (seed 312): converged (0.5 %,
/// held 2 s) at 64.9 s, worst distance error 10.0 mm over 2 m
/// (bound 25 mm), no contact (1 with the agents' filter off); the left
/// drone climbed from 1.9 m to 3.3 m.
#[test]
fn three_drones_that_keep_their_robots_in_view_bring_twelve_to_a_circle() {
    let scn = shipped("three-cameras-circle");
    let r = system::run_local(&scn).expect("runs");
    let g = &r.summary.ground_truth;
    assert!(g.converged, "{g:?}");
    let cams = r.cameras.as_ref().expect("the camera graph");
    assert_eq!(
        (cams.disconnected, cams.uncovered_views),
        (0, 0),
        "{cams:?}"
    );
    assert!(cams.views > 1000, "{cams:?}");
    let target = scn.target_poses();
    let worst = worst_distance_error(&target, &g.final_poses);
    // The first drone's path, from the frames' own camera.
    let (first, last) = (
        r.trajectory.first().expect("frames").camera.position_m,
        r.trajectory.last().expect("frames").camera.position_m,
    );
    eprintln!(
        "three drones: converged at {:?} s, worst distance error {:.2} mm, {} contacts; the left drone from {first:?} to {last:?}",
        g.convergence_time_s,
        worst * 1e3,
        g.collisions
    );
    assert!(worst < 0.025, "{worst} m");
    assert_eq!(g.collisions, 0, "{g:?}");
    let moved = (first[0] - last[0])
        .hypot(first[1] - last[1])
        .hypot(first[2] - last[2]);
    assert!(
        moved > 0.05 && last[2] >= 1.0 - 1e-9,
        "{first:?} -> {last:?}"
    );
}

/// A random several-camera start: `2 + k % 4` keep-shared drones in a row
/// 0.9 m apart (each with its own landmarks under it), 8 to 40 robots
/// (three to ten per drone) spread at random over the row's floor, to
/// a grid of 2 to 4 rows along the row. The target image is one high
/// picture of everything. The filter is on unless `filtered` is false.
/// The start meets the paper's conditions: the team is drawn again until
/// the cameras' first views make a connected graph that sees every robot.
fn random_several_camera_start(k: u64, filtered: bool) -> (usize, usize, system::Scenario) {
    random_start(k, filtered, None)
}

/// A random start (`random_several_camera_start`'s); `free`: scale-free
/// units (`[target] scale = "free"`, the filter off) with this floor on
/// the size (`min_scale`, 0 for none), and every other drone with a
/// coarser camera (640x480 behind a 2 mm lens: half the pixels per metre
/// of a 4 mm lens on 1280x960, the same view).
fn random_start(k: u64, filtered: bool, free: Option<f64>) -> (usize, usize, system::Scenario) {
    // A start the paper's conditions hold for (TC1: the camera graph
    // connected, every robot seen): the team drawn again from another
    // seed until they do.
    for attempt in 0..50 {
        let (cameras, n, scn) = random_start_drawn(k, 1000 * attempt + k, filtered, free);
        if start_meets_the_conditions(&scn) {
            return (cameras, n, scn);
        }
    }
    panic!("start {k}: no draw of 50 met the conditions");
}

/// The cameras' first views of a scenario (each camera's image of the
/// world at t = 0, noise-free): is the camera graph connected and every
/// robot seen?
fn start_meets_the_conditions(scn: &system::Scenario) -> bool {
    let setup = scn.world_setup().expect("a world");
    let mut sim = sim_world::simulation::Simulation::new(&setup).expect("a simulation");
    let first = sim.take_frame().expect("a frame at t = 0");
    let state = sim.world_state(&first, false);
    let poses: Vec<protocol::RobotPose> = state.robots.iter().map(|r| r.pose).collect();
    let mut eye = camera_node::VirtualCamera::new(
        camera_node::VirtualCameraConfig {
            marker: system::target::marker(scn),
            ..Default::default()
        },
        0,
    );
    let views = state.views.iter().enumerate().map(|(i, v)| {
        let seen = eye.observe(&v.camera, &v.intrinsics, &poses, &state.landmarks);
        let mut ids: Vec<u32> = seen.robots.iter().map(|r| r.id).collect();
        ids.sort_unstable();
        (i as u32, ids)
    });
    let team: Vec<u32> = poses.iter().map(|p| p.id).collect();
    let c = CameraGraph::new(views).conditions(&team);
    c.connected() && c.covered()
}

/// [`random_start`]'s draw: start `k`'s cameras and formation, the team
/// placed at random from `seed`.
fn random_start_drawn(
    k: u64,
    seed: u64,
    filtered: bool,
    free: Option<f64>,
) -> (usize, usize, system::Scenario) {
    let floor = free.filter(|m| *m > 0.0);
    let free = free.is_some();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + k);
    let cameras = 2 + (k % 4) as usize;
    let n = rng.random_range((3 * cameras).max(8)..=(10 * cameras).min(40));
    let xs: Vec<f64> = (0..cameras).map(|j| 0.6 + 0.9 * j as f64).collect();
    let (first, last) = (xs[0], xs[cameras - 1]);
    let width = last - first + 0.6;
    let rows = if n <= 16 {
        2
    } else if n <= 27 {
        3
    } else {
        4
    };
    let cols = n.div_ceil(rows);
    let points: Vec<String> = (0..n)
        .map(|i| {
            let (r, c) = (i / cols, i % cols);
            let x = first - 0.3 + width * c as f64 / (cols - 1) as f64;
            let y = 0.75 - 0.15 * (rows - 1) as f64 + 0.3 * r as f64;
            format!("[{x:.4}, {y:.4}, 0.0]")
        })
        .collect();
    let ids: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    let centre = (first + last) / 2.0;
    let drone = |x: f64, j: usize| {
        let (radius, lens) = if free && j % 2 == 1 {
            (200.0, "focal_mm = 2.0, image_size = [640, 480]")
        } else {
            (400.0, "focal_mm = 4.0")
        };
        format!(
            "motion = {{ kind = \"keep-shared\", position = [{x}, 0.75, 1.9], min_height_m = 1.0, image_radius_px = {radius:.1}, gain_per_s = 0.2 }}\n\
             aim = {{ kind = \"explicit\", yaw_rad = 0.0, tilt_rad = 0.0, roll_rad = 1.5707963267948966 }}\n\
             intrinsics = {{ {lens} }}\n"
        )
    };
    // Each drone's landmarks, keys and values (a table's lines, or an
    // inline table's entries).
    let marks = |j: usize, x: f64, sep: &str| {
        let a = 100 + 10 * j;
        [
            format!("ids = [{a}, {}, {}, {}]", a + 1, a + 2, a + 3),
            "size_m = [0.6, 1.0]".to_string(),
            format!("origin = [{:.3}, 0.25]", x - 0.3),
        ]
        .join(sep)
    };
    let mut text = format!(
        "name = \"study-{k}\"\nduration_s = 600.0\ndt_s = 0.01\nseed = {seed}\n\n\
         [robots]\nids = [{}]\nrandom = {{ area = [[{:.2}, 0.2], [{:.2}, 1.3]], min_spacing_m = 0.22 }}\n\n\
         [target]\nshape = \"custom\"\ncentre = [0.0, 0.0]\npoints = [{}]\n{}\n\
         [target.camera]\nmotion = {{ kind = \"static\", position = [{centre}, 0.75, {:.3}] }}\n\
         aim = {{ kind = \"look-at\", point = [{centre}, 0.75, 0.0] }}\nintrinsics = {{ focal_mm = 4.0 }}\n\n\
         [landmarks]\n{}\n\n[camera]\nid = \"c0\"\nfps = 10.0\n{}\n",
        ids.join(", "),
        first - 0.4,
        last + 0.4,
        points.join(", "),
        match (free, floor) {
            (true, Some(m)) => format!("scale = \"free\"\nmin_scale = {m}\n"),
            (true, None) => "scale = \"free\"\n".to_string(),
            _ => String::new(),
        },
        (width + 1.2) / 1.1,
        marks(0, first, "\n"),
        drone(first, 0),
    );
    for (j, &x) in xs.iter().enumerate().skip(1) {
        text += &format!(
            "[[cameras]]\nid = \"c{j}\"\n{}landmarks = {{ {} }}\n\n",
            drone(x, j),
            marks(j, x, ", ")
        );
    }
    text += &format!(
        "[convergence]\nheading_error_deg = 180.0\n\n[world]\nboundary = [[-3.0, -3.0], [{:.2}, 4.5]]\n\n[agent]\nmax_linear_mps = 0.03\n",
        last + 3.0
    );
    if !filtered {
        text += "\n[controller.safety]\nenabled = false\n";
    }
    // `STUDY_DUMP=DIR` keeps each start's scenario, to run it on its own
    // (`rendezvous local DIR/study-K.toml`).
    if let Ok(dir) = std::env::var("STUDY_DUMP") {
        std::fs::write(format!("{dir}/study-{k}.toml"), &text).expect("STUDY_DUMP is a folder");
    }
    let scn = system::Scenario::parse(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    (cameras, n, scn)
}

/// The several-camera method from random starts (2 to 5 keep-shared
/// drones in a row, 8 to 40 robots, a grid along the row), in-process,
/// against the ground truth: with the units' safety filter off, every
/// start converges (0.5 %); contacts and robots left unseen for a while
/// are counted. Measured over these 8 starts: all converged, median
/// 87.1 s, slowest 145.8 s, 134 contacts (dense random starts, robots
/// driving through each other), no robot unseen. `STUDY_STARTS=100`
/// runs the study (23 s): all 100 converged, median 89.5 s,
/// slowest 186.7 s, 1,942 contacts, a robot unseen for a while in 2.
/// `STUDY_FILTERED=1` turns the units' filter on (docs/SIMULATION.md).
#[test]
fn random_several_camera_starts_converge_without_the_filter() {
    let mut contacts = 0;
    let starts: u64 = std::env::var("STUDY_STARTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let filtered = std::env::var("STUDY_FILTERED").is_ok();
    let (mut failed, mut uncovered, mut times) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..starts {
        let (cameras, n, scn) = random_several_camera_start(k, filtered);
        let r = system::run_local(&scn).expect("runs");
        let g = &r.summary.ground_truth;
        let cams = r.cameras.as_ref().expect("the camera graph");
        eprintln!(
            "start {k}: {cameras} drones, {n} robots: converged {} at {:?} s ({:.2} %), {} contacts, {} wall hits, {} of {} views not connected, {} uncovered",
            g.converged,
            g.convergence_time_s,
            g.final_formation_error_percent,
            g.collisions,
            g.wall_hits,
            cams.disconnected,
            cams.views,
            cams.uncovered_views
        );
        if !g.converged {
            failed.push(k);
        }
        if cams.uncovered_views > 0 {
            uncovered.push(k);
        }
        times.extend(g.convergence_time_s);
        contacts += g.collisions;
    }
    times.sort_by(f64::total_cmp);
    eprintln!(
        "{starts} starts: {} converged, median {:.1} s, slowest {:.1} s; {contacts} contacts; a robot unseen for a while in starts {uncovered:?}",
        times.len(),
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
        times.last().copied().unwrap_or(f64::NAN)
    );
    assert!(
        failed.is_empty(),
        "not converged, or a robot unseen: {failed:?}"
    );
}

/// The same random starts with the safety filter on (the units' filters
/// steer, each agent keeps the floor on its own command,
/// `robot_agent::avoid`), against the ground truth: not one contact, at
/// most 6 % of the starts left short (twice the 3 % measured), and a
/// start that does not converge is never silent (the summary says
/// stalled, or counts the stalls: a unit's cost stopped falling with
/// robots short of their places). Measured over these 8 starts: all 8
/// converged, 0 contacts. `STUDY_STARTS=100`: 99 of 100 converged
/// (median 101.5 s, slowest 236.0 s; before the centralised filter's
/// margin was lowered, the units keeping theirs: median 124.0 s, slowest
/// 502.9 s), 0 contacts, the other said it stalled (docs/SIMULATION.md;
/// 98 before settled robots made way; 92 with the units at the lowered
/// margin). Before the units' filter
/// took a robot the law drives backwards as turned round (its point
/// behind it), 18 of 40: two robots backing apart held each other, each
/// nose swinging into the other's point.
#[test]
fn random_several_camera_starts_with_the_filter_never_touch() {
    let starts: u64 = std::env::var("STUDY_STARTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let (mut converged, mut contacts, mut silent) = (0, 0, Vec::new());
    for k in 0..starts {
        let (cameras, n, scn) = random_several_camera_start(k, true);
        let r = system::run_local(&scn).expect("runs");
        let g = &r.summary.ground_truth;
        eprintln!(
            "start {k}: {cameras} drones, {n} robots: converged {} at {:?} s ({:.2} %), {} contacts, stalled {} ({} stalls)",
            g.converged,
            g.convergence_time_s,
            g.final_formation_error_percent,
            g.collisions,
            r.summary.stalled,
            r.summary.stalls
        );
        contacts += g.collisions;
        if g.converged {
            converged += 1;
        } else if !r.summary.stalled && r.summary.stalls == 0 {
            silent.push(k);
        }
    }
    eprintln!("{starts} starts: {converged} converged, {contacts} contacts");
    assert_eq!(contacts, 0);
    assert!(silent.is_empty(), "not converged, and not said: {silent:?}");
    assert!(
        100 * (starts - converged) <= 6 * starts,
        "{converged} of {starts}"
    );
}

/// The scale-free study over `STUDY_STARTS` (default 8) of the random
/// starts, with this floor on the size (0 for none): the starts that did
/// not converge though their camera graph was connected at the start
/// (the paper's condition TC1), each formation's final size over the
/// template's (the ratio of their RMS radii), the contacts.
fn scale_free_study(
    floor: f64,
    filtered: bool,
    default_starts: u64,
) -> (Vec<u64>, Vec<f64>, u64, Vec<u64>) {
    let starts: u64 = std::env::var("STUDY_STARTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default_starts);
    let (mut failed, mut times, mut contacts, mut sizes) = (Vec::new(), Vec::new(), 0, Vec::new());
    let mut apart = Vec::new();
    let mut silent = Vec::new();
    let radius = |p: &[protocol::RobotPose]| {
        let (cx, cy) = p.iter().fold((0.0, 0.0), |a, q| (a.0 + q.x_m, a.1 + q.y_m));
        let (cx, cy) = (cx / p.len() as f64, cy / p.len() as f64);
        (p.iter()
            .map(|q| (q.x_m - cx).powi(2) + (q.y_m - cy).powi(2))
            .sum::<f64>()
            / p.len() as f64)
            .sqrt()
    };
    for k in 0..starts {
        let (cameras, n, scn) = random_start(k, filtered, Some(floor));
        let r = system::run_local(&scn).expect("runs");
        let g = &r.summary.ground_truth;
        let size = radius(&g.final_poses) / radius(&scn.target_poses());
        eprintln!(
            "start {k}: {cameras} drones, {n} robots: converged {} at {:?} s ({:.3} % of shape), size {size:.3} of the template's, {} contacts",
            g.converged, g.convergence_time_s, g.final_formation_error_percent, g.collisions
        );
        let cams = r.cameras.as_ref().expect("the camera graph");
        let connected = cams.timeline.first().is_some_and(|e| e.connected);
        if !connected {
            apart.push(k);
        }
        if !g.converged && connected {
            failed.push(k);
        }
        if !g.converged && !r.summary.stalled && r.summary.stalls == 0 {
            silent.push(k);
        }
        times.extend(g.convergence_time_s);
        sizes.push(size);
        contacts += g.collisions;
    }
    times.sort_by(f64::total_cmp);
    let mut sorted = sizes.clone();
    sorted.sort_by(f64::total_cmp);
    eprintln!(
        "floor {floor}, filtered {filtered}, {starts} starts: {} converged, median {:.1} s, slowest {:.1} s; sizes {:.3} to {:.3}; {contacts} contacts; the graph apart at the start in {apart:?}; not converged though connected {failed:?}",
        times.len(),
        times.get(times.len() / 2).copied().unwrap_or(f64::NAN),
        times.last().copied().unwrap_or(f64::NAN),
        sorted[0],
        sorted[sorted.len() - 1]
    );
    (failed, sizes, contacts, silent)
}

/// The scale-free units (TCST 2019) from the same random starts, every
/// other drone with a coarser camera, in-process, against the ground
/// truth, the paper's method (no floor on the size): the starts reach
/// the template's shape at a size of their own (0.5 % after the best
/// similarity); contacts are counted (no filter without metres).
/// Every start whose camera graph is connected at the start (TC1)
/// converges. Measured over these 8 starts: all converged (median
/// 54.4 s, slowest 73.6 s), the formations 0.076 to 0.244 times the
/// template's size, 1,205 contacts. The least-squares
/// similarity shrinks a formation while its shape is off (`sum (p_d -
/// p).(p - c) <= 0`), and a random start is far off, so the teams end
/// small and the robots touch (docs/SIMULATION.md; a floor on the size:
/// `a_floor_keeps_the_scale_free_formations_from_shrinking`).
/// `STUDY_STARTS=100`: docs/SIMULATION.md.
#[test]
fn random_scale_free_starts_reach_the_shape() {
    let (failed, _, _, _) = scale_free_study(0.0, false, 8);
    assert!(
        failed.is_empty(),
        "not converged, the graph connected: {failed:?}"
    );
}

/// The same with a floor of 0.6 on each unit's scale (`[target]
/// min_scale`): no formation ends smaller than the floor allows (0.55 of
/// the template's RMS radius, the units' partial fits and the shape's
/// residue aside). Measured over these 8 starts: all converged (median
/// 67.1 s, slowest 114.4 s), sizes 0.600 to 0.623, 178 contacts (1,205
/// without the floor). `STUDY_STARTS=100`: docs/SIMULATION.md.
#[test]
fn a_floor_keeps_the_scale_free_formations_from_shrinking() {
    let (failed, sizes, _, _) = scale_free_study(0.6, false, 8);
    assert!(
        failed.is_empty(),
        "not converged, the graph connected: {failed:?}"
    );
    for (k, size) in sizes.iter().enumerate() {
        assert!(*size > 0.55, "start {k}: {size}");
    }
}

/// The same with the agents' safety floor (`robot_agent::avoid`, the
/// scale-free units' metres from the robots' markers; the units steer
/// nothing) and a floor of 0.6 on the size: not one contact, and a start
/// that does not converge says it stalled (4 starts; `STUDY_STARTS` for
/// more). Measured over 30 starts: 0
/// contacts, but 5 converged: a floor that only brakes, with no unit
/// making robots go round each other, jams dense teams (as it did the
/// metric units without their own filter); the others stalled and said
/// so.
#[test]
fn scale_free_agents_keep_the_floor() {
    let (_, _, contacts, silent) = scale_free_study(0.6, true, 4);
    assert_eq!(contacts, 0);
    assert!(silent.is_empty(), "not converged, and not said: {silent:?}");
}

/// The paper's 40-robot, five-camera case (`scenarios/five-cameras-grid.toml`):
/// five keep-shared drones on a ring over a team going to a grid of 5 by
/// 8, in-process, against the ground truth. At the start the camera
/// graph is a cycle (each drone shares robots with its two neighbours on
/// the ring only); the run converges with no robot unseen, and with the
/// safety filters (the units steering, the agents keeping the floor) no
/// robot touches another. Measured: a 5-cycle at the start, converged at
/// 190.1 s (216.5 s before settled robots made way), 0 contacts (with the filters off: 92.0 s, 82 contacts); at
/// the end every drone sees all 40 robots.
#[test]
fn five_drones_on_a_ring_bring_forty_robots_to_a_grid() {
    let scn = shipped("five-cameras-grid");
    let r = system::run_local(&scn).expect("runs");
    let g = &r.summary.ground_truth;
    let cams = r.cameras.as_ref().expect("the camera graph");
    eprintln!(
        "five drones: converged {} at {:?} s, {} contacts; links at the start {:?}",
        g.converged, g.convergence_time_s, g.collisions, cams.timeline[0].links
    );
    assert!(g.converged, "{g:?}");
    assert_eq!(g.collisions, 0, "{g:?}");
    assert_eq!(cams.uncovered_views, 0, "{cams:?}");
    let start: Vec<(u32, u32)> = cams.timeline[0]
        .links
        .iter()
        .map(|&(a, b, _)| (a, b))
        .collect();
    assert_eq!(
        start,
        vec![(0, 1), (0, 4), (1, 2), (2, 3), (3, 4)],
        "a cycle"
    );
    assert!(cams.timeline[0].links.iter().all(|&(_, _, n)| n >= 2));
}

/// The worst difference between a pairwise distance of `target` and the
/// same pair's in `poses` (matched by id), metres: the formation's own
/// measure, no fit.
fn worst_distance_error(target: &[protocol::RobotPose], poses: &[protocol::RobotPose]) -> f64 {
    let at = |id| {
        poses
            .iter()
            .find(|p| p.id == id)
            .expect("every robot's pose")
    };
    let mut worst = 0.0f64;
    for (i, a) in target.iter().enumerate() {
        for b in &target[i + 1..] {
            let (pa, pb) = (at(a.id), at(b.id));
            let want = (a.x_m - b.x_m).hypot(a.y_m - b.y_m);
            let got = (pa.x_m - pb.x_m).hypot(pa.y_m - pb.y_m);
            worst = worst.max((want - got).abs());
        }
    }
    worst
}
