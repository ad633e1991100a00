//! Criterion benchmark of one simulator step (a random action and a 300x300 RGB, depth and
//! instance render) and of the five-view panorama, in a procedural kitchen, one thread.

use criterion::{criterion_group, criterion_main, Criterion};
use hacr_sim::{RoomType, SimBench};

fn sim_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("sim");
    let mut bench = SimBench::new(RoomType::Kitchen, 1, 300);
    group.bench_function("step_render_300", |b| b.iter(|| bench.step()));
    group.bench_function("panorama_300", |b| b.iter(|| bench.panorama()));
    group.finish();
}

criterion_group!(benches, sim_step);
criterion_main!(benches);
