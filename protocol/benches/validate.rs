//! `ImageObservations::validate` (run on every received frame) for N = 10,
//! 100, 1 000 and 10 000 robots, against the pairwise duplicate scan it
//! replaced (`pairwise`, kept here as the reference): the time per robot of
//! `validate` stays nearly flat (O(N log N)), the scan's grows with N.
//! And the codec's cost as N grows (`codec`): one frame's `ImagePoints`
//! encoded and decoded (with its validation), and a frame's N
//! `VelocityCommand`s encoded and decoded, for the scale notes.

use std::hint::black_box;

use criterion::{criterion_main, BenchmarkId, Criterion, Throughput};
use protocol::{
    decode, encode, ImageObservations, ImagePoints, ImageSize, LandmarkObservation, PixelPoint,
    RobotObservation, VelocityCommand,
};

fn observations(n: u32) -> ImageObservations {
    ImageObservations {
        image_size: ImageSize::new(1280, 960),
        robots: (0..n)
            .map(|id| RobotObservation {
                id: id.wrapping_mul(2_654_435_761),
                pixel: PixelPoint::new(f64::from(id % 1280), f64::from(id % 960)),
                front: Some(PixelPoint::new(1.0, 2.0)),
            })
            .collect(),
        landmarks: (100..104)
            .map(|id| LandmarkObservation {
                id,
                pixel: PixelPoint::new(10.0, 10.0),
            })
            .collect(),
    }
}

/// The former check: each id against every earlier one.
fn pairwise(obs: &ImageObservations) -> bool {
    obs.robots
        .iter()
        .enumerate()
        .all(|(i, r)| r.pixel.is_finite() && !obs.robots[..i].iter().any(|o| o.id == r.id))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("validate");
    for n in [10u32, 100, 1_000, 10_000] {
        let obs = observations(n);
        assert_eq!(obs.validate(), Ok(()));
        g.throughput(Throughput::Elements(u64::from(n)));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| black_box(&obs).validate())
        });
    }
    g.finish();
    let mut g = c.benchmark_group("pairwise");
    for n in [10u32, 100, 1_000, 10_000] {
        let obs = observations(n);
        assert!(pairwise(&obs));
        g.throughput(Throughput::Elements(u64::from(n)));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| pairwise(black_box(&obs)))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("codec");
    for n in [10u32, 100, 200, 1_000] {
        let frame = ImagePoints {
            camera_id: "cam0".into(),
            frame: 7,
            capture_time_s: 1.5,
            observations: observations(n),
        };
        let bytes = encode(&frame);
        assert_eq!(decode::<ImagePoints>(&bytes).as_ref(), Ok(&frame));
        g.throughput(Throughput::Elements(u64::from(n)));
        g.bench_function(BenchmarkId::new("frame", n), |b| {
            b.iter(|| decode::<ImagePoints>(&encode(black_box(&frame))))
        });
        let commands: Vec<VelocityCommand> = (0..n)
            .map(|id| VelocityCommand {
                robot_id: id,
                sequence: 9,
                frame: 7,
                stamp_s: 1.5,
                valid_for_s: 0.5,
                linear_mps: 0.02,
                angular_radps: -0.1,
            })
            .collect();
        g.bench_function(BenchmarkId::new("commands", n), |b| {
            b.iter(|| {
                for c in black_box(&commands) {
                    let _ = black_box(decode::<VelocityCommand>(&encode(c)));
                }
            })
        });
    }
    g.finish();
}

#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
use group::benches;
criterion_main!(benches);
