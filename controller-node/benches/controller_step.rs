//! One full controller step (rectify the landmarks and every robot, fit the
//! robots' homography, the target homography, desired points and commands)
//! for N = 4 to 16384 robots seen through a fixed tilted camera; and the
//! collision-avoidance filter alone at N = 6 to 200 robots crowded on a
//! grid (0.2 m apart: both rows of every neighbour in the QP), by each way
//! of solving its QP: one crowded frame again and again
//! (`safety_filter`), and a run of 60 frames of the crowd driving to its
//! places (`safety_run`, the warm start's case; also without settled
//! robots making way, `dual-warm-no-make-way`, its baseline);
//! and the step with and without the measurement filter
//! (`measurement_filter`) at N = 6, 12, 100.

use std::hint::black_box;

use controller_node::control::{ControlConfig, FormationController, Target};
use controller_node::rectify::{RectangleLayout, RectangleMethod, RectificationMode};
use criterion::{criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Matrix3;
use protocol::{ImageObservations, ImageSize, LandmarkObservation, PixelPoint, RobotObservation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A floor-to-image homography of a tilted camera (from a pinhole model).
fn camera() -> Matrix3<f64> {
    Matrix3::new(900.0, -250.0, 400.0, 120.0, 500.0, 300.0, 0.05, 0.35, 1.0)
}

fn project(h: &Matrix3<f64>, x: f64, y: f64) -> PixelPoint {
    let p = h * nalgebra::Vector3::new(x, y, 1.0);
    PixelPoint::new(p.x / p.z, p.y / p.z)
}

fn observations(h: &Matrix3<f64>, rng: &mut ChaCha8Rng, n: usize) -> ImageObservations {
    let robots = (0..n as u32)
        .map(|id| {
            let (x, y, phi) = (
                rng.random_range(0.0..1.0),
                rng.random_range(0.0..1.0),
                rng.random_range(-3.0..3.0f64),
            );
            RobotObservation {
                id,
                pixel: project(h, x, y),
                front: Some(project(h, x - 0.01 * phi.sin(), y + 0.01 * phi.cos())),
            }
        })
        .collect();
    let corners = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)];
    let landmarks = corners
        .iter()
        .enumerate()
        .map(|(i, &(x, y))| LandmarkObservation {
            id: 100 + i as u32,
            pixel: project(h, x, y),
        })
        .collect();
    ImageObservations {
        image_size: ImageSize::new(1280, 960),
        robots,
        landmarks,
    }
}

fn bench(c: &mut Criterion) {
    let h = camera();
    let mut group = c.benchmark_group("controller_step");
    for method in [RectangleMethod::FourPoint, RectangleMethod::Stratified] {
        let mode = RectificationMode::Rectangle {
            layout: RectangleLayout {
                ids: [100, 101, 102, 103],
                width: 1.0,
                height: 1.0,
            },
            method,
        };
        for n in [4usize, 64, 1024, 16384] {
            let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
            let target = Target::new(&observations(&h, &mut rng, n), &mode).expect("target");
            let current = observations(&h, &mut rng, n);
            let mut ctl = FormationController::new(ControlConfig::default(), mode, target);
            group.throughput(Throughput::Elements(n as u64));
            group.bench_with_input(
                BenchmarkId::new(format!("{method:?}"), n),
                &current,
                |b, obs| {
                    b.iter(|| {
                        let out = ctl.update(black_box(obs)).expect("usable");
                        black_box(out.commands.len());
                    })
                },
            );
        }
    }
    group.finish();
}

fn bench_safety(c: &mut Criterion) {
    use controller_node::safety::{QpMethod, SafetyConfig, SafetyFilter};
    // The margin and look-ahead the filter had by default when these
    // figures began (2 cm each, BENCHMARKS.md): wider distances than
    // today's defaults, so more rows bind in the crowd, the harder case.
    let config = SafetyConfig {
        max_speed_mps: 0.03,
        margin_m: 0.02,
        projection_m: 0.02,
        ..SafetyConfig::default()
    };
    let methods = [
        ("whole", QpMethod::Whole),
        ("groups", QpMethod::Groups),
        ("dual-cold", QpMethod::Dual { warm: false }),
        ("dual-warm", QpMethod::Dual { warm: true }),
    ];
    // One crowded frame, filtered again and again: the cold methods' cost
    // per frame (the warm start would start from its own solution there).
    let mut group = c.benchmark_group("safety_filter");
    for n in [6usize, 12, 24, 100, 200] {
        let bodies = crowded(n);
        for (name, method) in &methods[..3] {
            let mut filter = SafetyFilter::new(config)
                .expect("valid")
                .with_method(*method);
            let out = filter.apply(&bodies);
            let changed = out
                .iter()
                .zip(&bodies)
                .filter(|(o, b)| o.linear != b.linear)
                .count();
            assert!(changed > 0, "the set-up must make the filter work");
            group.bench_with_input(BenchmarkId::new(*name, n), &bodies, |b, bodies| {
                b.iter(|| black_box(filter.apply(black_box(bodies)).len()))
            });
        }
    }
    group.finish();
    // A run: the crowd driving to its places for 60 frames of 50 ms, each
    // frame filtered after the one before (the warm start's case), per
    // frame.
    let mut group = c.benchmark_group("safety_run");
    for n in [6usize, 12, 24, 100, 200] {
        let frames = crowd_run(config, n, 60);
        // The default, against the same without settled robots making
        // way (its own baseline).
        let still = SafetyConfig {
            make_way_frames: 0,
            ..config
        };
        // And without the centres' linear term and the held count's
        // release (the cube alone, any free frame ends a hold).
        let cube = SafetyConfig {
            centre_gain: 0.0,
            release_frames: 1,
            ..config
        };
        let runs = methods
            .iter()
            .map(|&(name, method)| (name, method, config))
            .chain([
                ("dual-warm-no-make-way", QpMethod::default(), still),
                ("dual-warm-cube", QpMethod::default(), cube),
            ]);
        for (name, method, config) in runs {
            group.throughput(Throughput::Elements(frames.len() as u64));
            group.bench_with_input(BenchmarkId::new(name, n), &frames, |b, frames| {
                let mut filter = SafetyFilter::new(config)
                    .expect("valid")
                    .with_method(method);
                b.iter(|| {
                    for f in frames {
                        black_box(filter.apply(black_box(f)).len());
                    }
                })
            });
        }
    }
    group.finish();
}

/// `n` robots crowded on a grid 0.2 m apart, each with its place a random
/// distance (0 to 1 m) away in a random direction (the per-pair
/// distances come from the places), random headings, 0.03 m/s asked.
fn crowded(n: usize) -> Vec<controller_node::safety::Body> {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n)
        .map(|i| {
            let (x, y) = (0.2 * (i % side) as f64, 0.2 * (i / side) as f64);
            let (to_go, dir): (f64, f64) =
                (rng.random_range(0.0..1.0), rng.random_range(-3.0..3.0));
            controller_node::safety::Body {
                x,
                y,
                heading: Some(rng.random_range(-3.0..3.0)),
                linear: 0.03,
                angular: rng.random_range(-0.5..0.5),
                moving: true,
                drift: [0.0, 0.0],
                to_go_m: to_go,
                goal: Some([x + to_go * dir.cos(), y + to_go * dir.sin()]),
            }
        })
        .collect()
}

/// The frames of the [`crowded`] robots driving to their places with a
/// go-to-goal law through the filter, `frames` of 50 ms.
fn crowd_run(
    config: controller_node::safety::SafetyConfig,
    n: usize,
    frames: usize,
) -> Vec<Vec<controller_node::safety::Body>> {
    let mut filter = controller_node::safety::SafetyFilter::new(config).expect("valid");
    let mut bodies = crowded(n);
    let mut out = Vec::with_capacity(frames);
    for _ in 0..frames {
        for b in &mut bodies {
            let goal = b.goal.expect("a place");
            let (dx, dy) = (goal[0] - b.x, goal[1] - b.y);
            let phi = b.heading.expect("a heading");
            let alpha = ((-dx).atan2(dy) - phi + std::f64::consts::PI)
                .rem_euclid(2.0 * std::f64::consts::PI)
                - std::f64::consts::PI;
            b.to_go_m = dx.hypot(dy);
            b.linear = (0.5 * b.to_go_m).min(0.03) * alpha.cos().max(0.0);
            b.angular = alpha;
        }
        out.push(bodies.clone());
        let filtered = filter.apply(&bodies);
        for (b, f) in bodies.iter_mut().zip(&filtered) {
            let phi = b.heading.expect("a heading");
            b.x += -phi.sin() * f.linear * 0.05;
            b.y += phi.cos() * f.linear * 0.05;
            b.heading = Some(phi + f.angular * 0.05);
        }
    }
    out
}

#[allow(missing_docs)]
fn bench_measurement_filter(c: &mut Criterion) {
    use controller_node::filter::FilterConfig;
    let h = camera();
    let mut group = c.benchmark_group("measurement_filter");
    let mode = RectificationMode::Rectangle {
        layout: RectangleLayout {
            ids: [100, 101, 102, 103],
            width: 1.0,
            height: 1.0,
        },
        method: RectangleMethod::FourPoint,
    };
    for n in [6usize, 12, 100] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let target = Target::new(&observations(&h, &mut rng, n), &mode).expect("target");
        let current = observations(&h, &mut rng, n);
        for (name, filter) in [("off", None), ("on", Some(FilterConfig::default()))] {
            let config = ControlConfig {
                filter,
                hold_s: 1.0,
                ..ControlConfig::default()
            };
            let mut ctl = FormationController::new(config, mode, target.clone());
            let mut t = 0.0;
            group.bench_with_input(BenchmarkId::new(name, n), &current, |b, obs| {
                b.iter(|| {
                    t += 1.0 / 30.0;
                    let out = ctl.update_at(black_box(obs), t).expect("usable");
                    black_box(out.commands.len());
                })
            });
        }
    }
    group.finish();
}

/// The order of arrival's one-time peel of a target's places
/// (`Order::new`, on the first frame of a dense target whose spread the
/// arena caps), against the spread's own one-time decision on the same
/// places (`Spread::new`, the baseline): square grids 1.2 diameters
/// apart, the order's worst case (every inner place walled in).
fn bench_order(c: &mut Criterion) {
    use controller_node::geometry::RectifiedPoint;
    use controller_node::order::Order;
    use controller_node::safety::SafetyConfig;
    use controller_node::spread::Spread;
    let config = SafetyConfig::default();
    let mut group = c.benchmark_group("order_peel");
    for n in [24usize, 100, 200] {
        let side = (n as f64).sqrt().ceil() as usize;
        let places: Vec<RectifiedPoint> = (0..n)
            .map(|k| RectifiedPoint::new((k % side) as f64 * 0.156, (k / side) as f64 * 0.156))
            .collect();
        assert!(Order::new(&config, &places).layers().iter().any(|&l| l > 0));
        group.bench_with_input(BenchmarkId::new("order", n), &places, |b, p| {
            b.iter(|| black_box(Order::new(&config, black_box(p)).layers().len()))
        });
        group.bench_with_input(BenchmarkId::new("spread", n), &places, |b, p| {
            b.iter(|| black_box(Spread::new(&config, black_box(p)).start))
        });
    }
    group.finish();
}

mod group {
    criterion::criterion_group!(
        benches,
        super::bench,
        super::bench_order,
        super::bench_safety,
        super::bench_measurement_filter
    );
}
use group::benches;
criterion_main!(benches);
