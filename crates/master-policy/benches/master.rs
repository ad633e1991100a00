//! One training step of the master (batch 16, 40 navigation steps, two subtasks of 20 tokens,
//! five views of the compact encoder's 64 x 49 features, Adam): small sizes with both cell
//! kernels, and the paper's sizes with the fused cell.

use criterion::{criterion_group, criterion_main, Criterion};
use hacr_master_policy::{CellKernel, MasterStepBench, MasterStepShape, NavSizes};

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("master-step");
    group.sample_size(10);
    let cases = [
        ("small-fused", NavSizes::SMALL, CellKernel::Fused),
        ("small-composed", NavSizes::SMALL, CellKernel::Composed),
        ("paper-fused", NavSizes::PAPER, CellKernel::Fused),
    ];
    for (name, sizes, kernel) in cases {
        let mut step = MasterStepBench::new(sizes, kernel, MasterStepShape::default()).unwrap();
        group.bench_function(name, |b| b.iter(|| step.step().unwrap()));
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
