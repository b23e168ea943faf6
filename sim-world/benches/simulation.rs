//! World steps per second for N = 6, 100 and 1000 robots. The in-process
//! control loop's cycles are benchmarked in `system/benches/in_process.rs`.

use std::hint::black_box;

use criterion::{criterion_main, BenchmarkId, Criterion, Throughput};
use protocol::RobotPose;
use sim_world::world::{Chassis, World, WorldConfig};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("world_step");
    for n in [6usize, 100, 1000] {
        let poses: Vec<RobotPose> = (0..n)
            .map(|i| RobotPose {
                id: i as u32,
                x_m: (i % 40) as f64,
                y_m: (i / 40) as f64,
                heading_rad: i as f64,
            })
            .collect();
        let mut world = World::new(WorldConfig::default(), &poses);
        for i in 0..n {
            world.set_wheels_at(i, Chassis::KHEPERA_III.wheels_for(0.03, 0.1));
        }
        g.throughput(Throughput::Elements(1));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| black_box(&mut world).step())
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
