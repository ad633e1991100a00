//! Criterion benchmark of one paper-sized PCC training step (batch 64, 16 tokens), fused and
//! composed BiLSTM kernels side by side.

use criterion::{criterion_group, criterion_main, Criterion};
use hacr_language::LstmKernel;
use hacr_pcc::StepBench;

fn pcc_step(c: &mut Criterion) {
    // As `cargo xtask` does: keep freed memory in the heap, so steps do not page-fault it back in.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
    let mut group = c.benchmark_group("pcc_step_b64_t16");
    group.sample_size(10);
    for (name, kernel) in [
        ("fused", LstmKernel::Fused),
        ("composed", LstmKernel::Composed),
    ] {
        let mut bench = StepBench::paper(64, 16, kernel).expect("build the benchmark network");
        group.bench_function(name, |b| b.iter(|| bench.step().expect("training step")));
    }
    group.finish();
}

criterion_group!(benches, pcc_step);
criterion_main!(benches);
