//! Temporary.
use std::time::Instant;
fn main() {
    for (m, n, k) in [(64, 2048, 512), (64, 2048, 100), (64, 512, 2048), (2048, 512, 1024)] {
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0f32; m * n];
        let reps = 20;
        let t0 = Instant::now();
        hacr_language::__sgemm_probe(m, n, k, &a, &b, &mut c, reps);
        let dt = t0.elapsed().as_secs_f64() / reps as f64;
        println!("{m}x{n}x{k}: {:.2} ms, {:.1} GFLOP/s", dt * 1e3, 2.0 * (m * n * k) as f64 / dt / 1e9);
    }
}
