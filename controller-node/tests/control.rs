//! The two-step control law: unit cases, a single unicycle from many starts,
//! and whole formations driven through a fixed tilted camera.

mod common;

use std::f64::consts::PI;

use common::{observe, Pinhole, LANDMARKS};
use controller_node::control::{
    step_one, step_two, CommandStatus, ControlConfig, FormationController, Gains, Limits, Step,
    Target,
};
use controller_node::error::GeometryError;
use controller_node::geometry::{direction_angle, wrap_angle};
use controller_node::rectify::{RectangleLayout, RectangleMethod, RectificationMode};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIDE: f64 = 0.8;

fn mode(method: RectangleMethod) -> RectificationMode {
    RectificationMode::Rectangle {
        layout: RectangleLayout {
            ids: LANDMARKS,
            width: SIDE,
            height: SIDE,
        },
        method,
    }
}

/// Exact unicycle motion (eq. 13) over `dt` with constant `(v, omega)`.
fn integrate(pose: &mut (f64, f64, f64), v: f64, w: f64, dt: f64) {
    let (x, y, phi) = *pose;
    if w.abs() < 1e-12 {
        *pose = (x - v * dt * phi.sin(), y + v * dt * phi.cos(), phi);
    } else {
        let phi2 = phi + w * dt;
        // x' = -v sin(phi), y' = v cos(phi) integrated in closed form.
        *pose = (
            x + v / w * (phi2.cos() - phi.cos()),
            y + v / w * (phi2.sin() - phi.sin()),
            phi2,
        );
    }
}

#[test]
fn law_is_zero_at_the_goal_and_straight_when_facing_it() {
    let g = Gains::default();
    assert_eq!(step_one(0.0, PI, &g), (0.0, 0.0));
    // Robot at (0, -1) heading +y (phi = 0) with its goal at the origin:
    // psi = angle of (robot - goal) = (0, -1) -> pi, alpha = pi.
    let psi = direction_angle(0.0, -1.0);
    let (v, w) = step_one(1.0, wrap_angle(psi - 0.0), &g);
    assert!(v > 0.0);
    assert!(w.abs() < 1e-12, "omega = {w}");
    // Goal to the robot's left: it must turn left (omega > 0). Robot at the
    // origin heading +y, goal at (-1, 0): psi = angle of (1, 0) = -pi/2,
    // alpha = -pi/2, alpha - pi wraps to pi/2.
    let (_, w) = step_one(1.0, wrap_angle(direction_angle(1.0, 0.0)), &g);
    assert!((w - g.k_w * PI / 2.0).abs() < 1e-12);
    assert_eq!(step_two(0.3, 0.1, 0.5, 0.3, &g), (0.0, 0.0));
    let (v, w) = step_two(0.4, 0.0, 0.0, 0.0, &g);
    assert_eq!(v, 0.0);
    assert!((w + g.k_w * 0.4).abs() < 1e-12);
}

#[test]
fn saturation_keeps_curvature() {
    let l = Limits {
        max_linear: Some(0.03),
        max_angular: Some(0.5),
    };
    let (v, w) = l.saturate(0.06, 0.4);
    assert!((v - 0.03).abs() < 1e-15 && (w - 0.2).abs() < 1e-15);
    let (v, w) = l.saturate(0.01, -2.0);
    assert!((w + 0.5).abs() < 1e-15 && (v - 0.0025).abs() < 1e-15);
    assert_eq!(Limits::default().saturate(5.0, 9.0), (5.0, 9.0));
}

/// One unicycle driven by step 1 toward a fixed goal from 100 random seeded
/// starts reaches within 1% of its initial distance.
#[test]
fn single_unicycle_converges_from_random_starts() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let g = Gains::default();
    let dt = 0.01;
    for trial in 0..100 {
        let mut pose: (f64, f64, f64) = (
            rng.random_range(-2.0..2.0),
            rng.random_range(-2.0..2.0),
            rng.random_range(-PI..PI),
        );
        let d0 = pose.0.hypot(pose.1);
        let mut reached = false;
        for _ in 0..20_000 {
            let rho = pose.0.hypot(pose.1);
            if rho < 0.01 * d0 {
                reached = true;
                break;
            }
            let alpha = wrap_angle(direction_angle(pose.0, pose.1) - pose.2);
            let (v, w) = step_one(rho, alpha, &g);
            integrate(&mut pose, v, w, dt);
        }
        assert!(
            reached,
            "trial {trial}: ended at {pose:?} from distance {d0}"
        );
    }
}

fn shape(points: &[(f64, f64)], centre: (f64, f64), heading: f64) -> Vec<(u32, f64, f64, f64)> {
    points
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| (i as u32 + 1, centre.0 + x, centre.1 + y, heading))
        .collect()
}

/// Ground truth error: RMS distance after the best rigid alignment of the
/// final floor positions onto the target shape, percent of its RMS radius.
fn rigid_error_percent(current: &[(f64, f64)], target: &[(f64, f64)]) -> f64 {
    let n = current.len() as f64;
    let c = current
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let t = target
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (px, py, qx, qy) = (p.0 - c.0, p.1 - c.1, q.0 - t.0, q.1 - t.1);
        dot += qx * px + qy * py;
        cross += qx * py - qy * px;
    }
    let phi = cross.atan2(dot);
    let (mut err, mut rad) = (0.0, 0.0);
    for (p, q) in current.iter().zip(target) {
        let (qx, qy) = (q.0 - t.0, q.1 - t.1);
        let (rx, ry) = (
            phi.cos() * qx - phi.sin() * qy,
            phi.sin() * qx + phi.cos() * qy,
        );
        err += (p.0 - c.0 - rx).powi(2) + (p.1 - c.1 - ry).powi(2);
        rad += qx * qx + qy * qy;
    }
    100.0 * (err / rad).sqrt()
}

struct Outcome {
    error_percent: f64,
    heading_spread: f64,
    step: Step,
    controller_error: f64,
}

/// Drives robots to the target through a fixed tilted camera in a plain loop:
/// true poses -> camera -> controller -> exact unicycle motion.
fn drive(
    target_cam: &Pinhole,
    cam: &Pinhole,
    target: &[(u32, f64, f64, f64)],
    start: &[(u32, f64, f64, f64)],
    method: RectangleMethod,
    seconds: f64,
) -> Outcome {
    let mode = mode(method);
    let target_obs = observe(target_cam, target, SIDE, SIDE);
    let tgt = Target::new(&target_obs, &mode).expect("target rectifies");
    let config = ControlConfig {
        limits: Limits {
            max_linear: Some(0.03),
            max_angular: Some(1.0),
        },
        ..ControlConfig::default()
    };
    let mut ctl = FormationController::new(config, mode, tgt);
    let mut poses: Vec<(f64, f64, f64)> = start.iter().map(|r| (r.1, r.2, r.3)).collect();
    let dt = 0.1;
    for _ in 0..(seconds / dt) as usize {
        let robots: Vec<_> = start
            .iter()
            .zip(&poses)
            .map(|(r, p)| (r.0, p.0, p.1, p.2))
            .collect();
        let out = ctl
            .update(&observe(cam, &robots, SIDE, SIDE))
            .expect("frame usable");
        let cmds: Vec<_> = out.commands.iter().map(|c| (c.linear, c.angular)).collect();
        for (p, (v, w)) in poses.iter_mut().zip(cmds) {
            integrate(p, v, w, dt);
        }
    }
    let robots: Vec<_> = start
        .iter()
        .zip(&poses)
        .map(|(r, p)| (r.0, p.0, p.1, p.2))
        .collect();
    let controller_error = ctl
        .update(&observe(cam, &robots, SIDE, SIDE))
        .expect("frame usable")
        .formation_error_percent;
    let current: Vec<_> = poses.iter().map(|p| (p.0, p.1)).collect();
    let want: Vec<_> = target.iter().map(|t| (t.1, t.2)).collect();
    // Relative headings: phi_i - phi'_i must be the same for all robots.
    let rel: Vec<f64> = poses
        .iter()
        .zip(target)
        .map(|(p, t)| wrap_angle(p.2 - t.3))
        .collect();
    let spread = rel
        .iter()
        .map(|r| wrap_angle(r - rel[0]).abs())
        .fold(0.0, f64::max);
    let error_percent = rigid_error_percent(&current, &want);
    eprintln!("final formation error {error_percent:.4}% (controller {controller_error:.4}%), heading spread {spread:.2e} rad");
    Outcome {
        error_percent,
        heading_spread: spread,
        step: ctl.step(),
        controller_error,
    }
}

fn random_start(rng: &mut ChaCha8Rng, n: usize) -> Vec<(u32, f64, f64, f64)> {
    let mut out: Vec<(u32, f64, f64, f64)> = Vec::new();
    while out.len() < n {
        let (x, y) = (rng.random_range(0.1..0.7), rng.random_range(0.1..0.7));
        if out.iter().all(|r| (r.1 - x).hypot(r.2 - y) > 0.15) {
            out.push((out.len() as u32 + 1, x, y, rng.random_range(-PI..PI)));
        }
    }
    out
}

/// 4 robots to a square through a fixed tilted camera (target image from
/// another camera): below 0.5% formation error, relative headings aligned.
#[test]
fn four_robots_reach_a_square_through_a_tilted_camera() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let square = [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)];
    let target = shape(&square, (0.4, 0.4), 0.0);
    let target_cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.5, 0.2, 0.0, 0.0, 8.0);
    let cam = Pinhole::looking_at(
        Vector3::new(0.4, 0.35, 0.0),
        2.0,
        50f64.to_radians(),
        0.7,
        0.3,
        6.0,
    );
    for method in [RectangleMethod::FourPoint, RectangleMethod::Stratified] {
        let start = random_start(&mut rng, 4);
        let out = drive(&target_cam, &cam, &target, &start, method, 200.0);
        assert!(
            out.error_percent < 0.5,
            "{method:?}: {}%",
            out.error_percent
        );
        assert!(
            (out.controller_error - out.error_percent).abs() < 0.05,
            "{} vs {}",
            out.controller_error,
            out.error_percent
        );
        assert_eq!(out.step, Step::Align);
        assert!(
            out.heading_spread < 1e-3,
            "heading spread {}",
            out.heading_spread
        );
    }
}

/// 6 robots to a triangle through a fixed tilted, mirrored camera.
#[test]
fn six_robots_reach_a_triangle_through_a_mirrored_tilted_camera() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let h = 0.3 * 3f64.sqrt() / 2.0;
    let tri = [
        (-0.15, 0.0),
        (0.0, 0.0),
        (0.15, 0.0),
        (-0.075, h / 2.0),
        (0.075, h / 2.0),
        (0.0, h),
    ];
    let target = shape(&tri, (0.4, 0.3), 0.5);
    let target_cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 3.0, 0.4, 2.0, -0.5, 10.0);
    let mut cam = Pinhole::looking_at(
        Vector3::new(0.4, 0.4, 0.0),
        1.8,
        45f64.to_radians(),
        -1.0,
        0.5,
        5.0,
    );
    cam.mirrored = true;
    let start = random_start(&mut rng, 6);
    let out = drive(
        &target_cam,
        &cam,
        &target,
        &start,
        RectangleMethod::FourPoint,
        250.0,
    );
    assert!(out.error_percent < 0.5, "{}%", out.error_percent);
    assert_eq!(out.step, Step::Align);
    assert!(
        out.heading_spread < 1e-3,
        "heading spread {}",
        out.heading_spread
    );
}

/// Step 2 alone: robots already in formation with random headings end with
/// the target's relative headings.
#[test]
fn step_two_aligns_relative_headings() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let square = [(-0.1, -0.1), (0.1, -0.1), (0.1, 0.1), (-0.1, 0.1)];
    let target = shape(&square, (0.4, 0.4), 1.0);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.6, 0.2, 0.1, 6.0);
    let start: Vec<_> = target
        .iter()
        .map(|t| (t.0, t.1, t.2, rng.random_range(-PI..PI)))
        .collect();
    let out = drive(
        &cam,
        &cam,
        &target,
        &start,
        RectangleMethod::FourPoint,
        30.0,
    );
    assert_eq!(out.step, Step::Align);
    assert!(out.heading_spread < 1e-4, "{}", out.heading_spread);
    assert!(out.error_percent < 1e-6);
}

#[test]
fn missing_unknown_and_too_few_robots() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let target = shape(&[(-0.1, 0.0), (0.1, 0.0), (0.0, 0.1)], (0.4, 0.4), 0.0);
    let tgt = Target::new(&observe(&cam, &target, SIDE, SIDE), &m).expect("target");
    let mut ctl = FormationController::new(ControlConfig::default(), m, tgt);
    // Robot 3 missing, robot 9 unknown.
    let current = [(1, 0.2, 0.2, 0.0), (2, 0.5, 0.3, 1.0), (9, 0.6, 0.6, 0.0)];
    let out = ctl
        .update(&observe(&cam, &current, SIDE, SIDE))
        .expect("two common robots suffice");
    assert_eq!(out.unknown, vec![9]);
    assert_eq!(out.commands.len(), 3);
    assert_eq!(out.commands[2].status, CommandStatus::Missing);
    assert_eq!(
        (out.commands[2].linear, out.commands[2].angular),
        (0.0, 0.0)
    );
    assert_eq!(out.commands[0].status, CommandStatus::Active);
    assert!(out.commands[0].linear > 0.0);
    // Only one common robot: an error, and everyone stopped.
    let err = ctl
        .update(&observe(&cam, &current[..1], SIDE, SIDE))
        .expect_err("one robot");
    assert_eq!(err, GeometryError::TooFewCommonRobots { found: 1 });
    assert!(ctl
        .output()
        .commands
        .iter()
        .all(|c| c.linear == 0.0 && c.angular == 0.0));
    assert!(ctl
        .output()
        .commands
        .iter()
        .all(|c| c.status == CommandStatus::Halted));
}

/// Free assignment: the robots stand exactly on the target's places, but
/// labelled in another order (robot 1 on robot 3's place, ...). With fixed
/// places the formation error is large; with `assignment` free the
/// controller takes the permutation (known by construction) and every
/// robot is at its place at once, nothing to drive.
#[test]
fn free_assignment_takes_the_places_the_robots_stand_on() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let places = [(-0.15, -0.1), (0.15, -0.1), (0.15, 0.1), (-0.1, 0.12)];
    let target = shape(&places, (0.4, 0.4), 0.0);
    let tgt = Target::new(&observe(&cam, &target, SIDE, SIDE), &m).expect("target");
    // Robot k + 1 stands on place perm[k].
    let perm = [2usize, 0, 3, 1];
    let current: Vec<(u32, f64, f64, f64)> = perm
        .iter()
        .enumerate()
        .map(|(k, &p)| (k as u32 + 1, target[p].1, target[p].2, target[p].3))
        .collect();
    let mut fixed = FormationController::new(ControlConfig::default(), m, tgt.clone());
    let e = fixed
        .update(&observe(&cam, &current, SIDE, SIDE))
        .expect("usable")
        .formation_error_percent;
    assert!(e > 30.0, "{e}");
    let config = ControlConfig {
        assignment: Some(0.1),
        ..ControlConfig::default()
    };
    let mut free = FormationController::new(config, m, tgt);
    let out = free
        .update(&observe(&cam, &current, SIDE, SIDE))
        .expect("usable");
    assert!(
        out.formation_error_percent < 1e-6,
        "{}",
        out.formation_error_percent
    );
    assert!(
        out.commands.iter().all(|c| c.rho < 1e-6),
        "{:?}",
        out.commands
    );
    assert_eq!(free.places(), &perm);
}

/// An offline robot (its agent gone) is out of the formation but still on
/// the floor: it is an obstacle to the others' safety filter. Robot 1
/// drives +x toward its desired point; offline robot 3 stands 16 cm
/// ahead on its path. Robot 1 is braked (the centres' barrier keeps 15
/// cm); with robot 3 out of the image it is not.
#[test]
fn an_offline_robot_is_an_obstacle() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let target = shape(&[(-0.1, 0.0), (0.1, 0.0), (0.0, 0.2)], (0.4, 0.4), 0.0);
    let tgt = Target::new(&observe(&cam, &target, SIDE, SIDE), &m).expect("target");
    let config = ControlConfig {
        safety: Some(controller_node::safety::SafetyConfig::default()),
        ..ControlConfig::default()
    };
    let east = -PI / 2.0;
    let with = [
        (1, 0.1, 0.4, east),
        (2, 0.7, 0.4, east),
        (3, 0.26, 0.4, 0.0),
    ];
    let run = |robots: &[(u32, f64, f64, f64)]| {
        let mut ctl = FormationController::new(config, m, tgt.clone());
        ctl.set_offline(&[3]);
        let out = ctl
            .update_at(&observe(&cam, robots, SIDE, SIDE), 1.0)
            .expect("usable");
        if robots.len() == 3 {
            assert_eq!(out.commands[2].status, CommandStatus::Offline);
        }
        out.commands[0].linear
    };
    let (blocked, free) = (run(&with), run(&with[..2]));
    eprintln!("robot 1: {blocked} m/s with offline robot 3 ahead, {free} without it");
    // Measured: 0.020 m/s without it, -0.0021 m/s (backing off) with it.
    assert!(free > 0.015, "{free}");
    assert!(blocked.abs() < 0.2 * free, "{blocked} vs {free}");
}

/// A frame the controller cannot use holds the robots on their last
/// commands for `hold_s`, but a command was filtered for its own frame
/// only. With the safety filter on, robots 1 and 2 (0.17 m apart: 0.035 m
/// above the floor of 0.135 m, which the two could close at 0.2 m/s in
/// the 0.2 s from their sighting to the next frame, one frame interval
/// on) are stopped, while robot 3, 0.6 m from both, keeps its command;
/// without the filter all three keep theirs.
#[test]
fn an_unusable_frame_stops_held_robots_near_another() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let target = shape(&[(-0.1, 0.0), (0.1, 0.0), (0.0, 0.2)], (0.4, 0.5), 0.0);
    let tgt = Target::new(&observe(&cam, &target, SIDE, SIDE), &m).expect("target");
    // Each robot facing the formation's centre, so that it drives.
    let at = |id: u32, x: f64, y: f64| (id, x, y, (-(0.4 - x)).atan2(0.55 - y));
    let robots = [at(1, 0.1, 0.1), at(2, 0.27, 0.1), at(3, 0.8, 0.7)];
    for (safety, stopped) in [
        (Some(controller_node::safety::SafetyConfig::default()), 2),
        (None, 0),
    ] {
        let config = ControlConfig {
            safety,
            hold_s: 1.0,
            ..ControlConfig::default()
        };
        let mut ctl = FormationController::new(config, m, tgt.clone());
        ctl.update_at(&observe(&cam, &robots, SIDE, SIDE), 0.9)
            .expect("usable");
        let out = ctl
            .update_at(&observe(&cam, &robots, SIDE, SIDE), 1.0)
            .expect("usable");
        let driven: Vec<(f64, f64)> = out.commands.iter().map(|c| (c.linear, c.angular)).collect();
        assert!(driven.iter().all(|c| c.0 > 0.0), "{driven:?}");
        // One robot seen: unusable.
        let err = ctl
            .update_at(&observe(&cam, &robots[2..], SIDE, SIDE), 1.1)
            .expect_err("one robot");
        assert_eq!(err, GeometryError::TooFewCommonRobots { found: 1 });
        let held = &ctl.output().commands;
        let halted = held
            .iter()
            .filter(|c| c.status == CommandStatus::Halted && c.linear == 0.0)
            .count();
        assert_eq!(halted, stopped, "{held:?}");
        assert_eq!((held[2].linear, held[2].angular), driven[2]);
        assert_eq!(held[2].status, CommandStatus::Predicted);
        if stopped == 0 {
            assert_eq!((held[0].linear, held[0].angular), driven[0]);
        }
    }
}

/// The geofence: a robot seen outside it is stopped and reported
/// out-of-arena, whatever the law asks, while the others are driven; seen
/// inside again, it is driven again.
#[test]
fn a_robot_seen_outside_the_geofence_is_stopped() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let target = shape(&[(-0.1, 0.0), (0.1, 0.0), (0.0, 0.2)], (0.4, 0.4), 0.0);
    let tgt = Target::new(&observe(&cam, &target, SIDE, SIDE), &m).expect("target");
    let config = ControlConfig {
        geofence: Some([0.0, 0.6, 0.0, 0.8]),
        ..ControlConfig::default()
    };
    let mut ctl = FormationController::new(config, m, tgt);
    let frame = |x2: f64| [(1, 0.1, 0.4, 0.3), (2, x2, 0.3, 1.0), (3, 0.3, 0.6, -0.5)];
    // Robot 2 at x = 0.65, 5 cm past the fence.
    let out = ctl
        .update_at(&observe(&cam, &frame(0.65), SIDE, SIDE), 1.0)
        .expect("usable");
    let c2 = &out.commands[1];
    assert_eq!(c2.status, CommandStatus::OutOfArena);
    assert_eq!((c2.linear, c2.angular), (0.0, 0.0));
    for c in [&out.commands[0], &out.commands[2]] {
        assert_eq!(c.status, CommandStatus::Active);
        assert!(c.linear.abs() + c.angular.abs() > 1e-3, "{c:?}");
    }
    // Back inside, 5 cm from the fence: driven.
    let out = ctl
        .update_at(&observe(&cam, &frame(0.55), SIDE, SIDE), 1.1)
        .expect("usable");
    let c2 = &out.commands[1];
    assert_eq!(c2.status, CommandStatus::Active);
    assert!(c2.linear.abs() + c2.angular.abs() > 1e-3, "{c2:?}");
}

/// A dense formation is reached spread out, then closed in
/// (`controller_node::spread`): four places in a row 0.156 m apart (1.2
/// diameters of 13 cm robots) spread by k = (4 r + clearance) / 0.156 =
/// 0.27 / 0.156 about their centre, so that a robot fits between two.
/// Robots standing on the spread places have nothing to drive; the
/// farthest being within 0.1 m of its spread place, the places close in,
/// and on the next frame each robot's distance to go is its place's
/// (k - 1) |x_i|. The error reported is to the places themselves. With
/// free assignment the places are never spread.
#[test]
fn a_dense_formation_is_reached_spread_then_closed_in() {
    let m = mode(RectangleMethod::FourPoint);
    let cam = Pinhole::looking_at(Vector3::new(0.4, 0.4, 0.0), 2.0, 0.3, 0.0, 0.0, 6.0);
    let xs = [-0.234, -0.078, 0.078, 0.234];
    let places: Vec<(f64, f64)> = xs.iter().map(|&x| (x, 0.0)).collect();
    let tgt = Target::new(
        &observe(&cam, &shape(&places, (0.4, 0.4), 0.0), SIDE, SIDE),
        &m,
    )
    .expect("target");
    let k = 0.27 / 0.156;
    let spread: Vec<(f64, f64)> = xs.iter().map(|&x| (k * x, 0.0)).collect();
    let robots = observe(&cam, &shape(&spread, (0.4, 0.4), 0.0), SIDE, SIDE);
    let safety = controller_node::safety::SafetyConfig::default();
    let config = ControlConfig {
        safety: Some(safety),
        ..ControlConfig::default()
    };
    let mut ctl = FormationController::new(config, m, tgt.clone());
    let out = ctl.update_at(&robots, 0.0).expect("usable");
    assert!(
        out.commands.iter().all(|c| c.rho < 1e-6),
        "{:?}",
        out.commands
    );
    // The error reported is the formation's own: each robot (k - 1) |x_i|
    // from its place, (k - 1) of the target's RMS radius.
    let e = out.formation_error_percent;
    assert!((e - 100.0 * (k - 1.0)).abs() < 1e-6, "{e}");
    let s = *ctl.spread().expect("decided");
    assert!((s.start - k).abs() < 1e-9 && s.factor == 1.0, "{s:?}");
    let out = ctl.update_at(&robots, 0.1).expect("usable");
    for (c, x) in out.commands.iter().zip(xs) {
        assert!((c.rho - (k - 1.0) * x.abs()).abs() < 1e-6, "{c:?}");
    }
    let free = ControlConfig {
        assignment: Some(0.1),
        ..config
    };
    let mut ctl = FormationController::new(free, m, tgt);
    let out = ctl.update_at(&robots, 0.0).expect("usable");
    for (c, x) in out.commands.iter().zip(xs) {
        assert!((c.rho - (k - 1.0) * x.abs()).abs() < 1e-6, "{c:?}");
    }
    assert!(ctl.spread().is_none());
}
