//! In-process control cycles per second (camera frame -> controller ->
//! agents -> ten 10 ms world steps), for N = 6, 100 and 1000 robots: the
//! same node steps the processes run, called directly.

use std::hint::black_box;

use criterion::{criterion_main, BenchmarkId, Criterion, Throughput};
use system::{run_local, Scenario};

/// A scenario with `n` robots on a 40 m square seen from 60 m above.
fn scenario(n: usize) -> Scenario {
    let ids: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    let text = format!(
        r#"
name = "bench-{n}"
duration_s = 10.0
dt_s = 0.01
seed = 1
[robots]
ids = [{ids}]
random = {{ area = [[0.5, 0.5], [39.5, 39.5]], min_spacing_m = 0.4 }}
[target]
shape = "circle"
size_m = 30.0
centre = [20.0, 20.0]
[landmarks]
size_m = [40.0, 40.0]
[camera]
fps = 10.0
motion = {{ kind = "static", position = [20.0, 19.0, 60.0] }}
aim = {{ kind = "look-at", point = [20.0, 20.0, 0.0] }}
intrinsics = {{ focal_mm = 4.0 }}
[convergence]
stop_when_converged = false
"#,
        ids = ids.join(", ")
    );
    Scenario::parse(&text).expect("bench scenario")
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
