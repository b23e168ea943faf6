//! In-process control cycles per second (camera frame -> controller ->
//! agents -> ten 10 ms world steps), for N = 6, 100 and 1000 robots: the
//! same node steps the processes run, called directly.

use std::hint::black_box;

use criterion::{criterion_main, BenchmarkId, Criterion, Throughput};
use system::{run_local, Scenario};

/// A scenario with `n` robots on a 40 m square seen from 60 m above.
fn scenario(n: usize) -> Scenario {
    Scenario::spread_team(n, 40.0, 0.4, 10.0).expect("a valid spread team")
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("in_process_10s_100_cycles");
    g.sample_size(10);
    for n in [6usize, 100, 1000] {
        let scn = scenario(n);
        g.throughput(Throughput::Elements(100));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| {
                let r = run_local(black_box(&scn)).expect("runs");
                assert_eq!(r.summary.cycles, 100);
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
