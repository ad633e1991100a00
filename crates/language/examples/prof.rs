//! Temporary profiling of the fused BiLSTM.
use candle_core::{Device, Tensor, Var};
use candle_nn::VarMap;
use hacr_language::*;
use std::time::Instant;
fn main() {
    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let lstm = bilstm(100, 512, seeded_var_builder(&varmap, 1, &dev)).unwrap();
    let x = Var::from_tensor(&Tensor::randn(0f32, 1., (64, 16, 100), &dev).unwrap()).unwrap();
    let mask = Tensor::ones((64, 16), candle_core::DType::F32, &dev).unwrap();
    for kernel in [LstmKernel::Fused, LstmKernel::Composed] {
        for _ in 0..3 {
            let t0 = Instant::now();
            let out = lstm.forward(x.as_tensor(), &mask, kernel).unwrap();
            let t1 = Instant::now();
            let loss = out.sum_all().unwrap();
            let _g = loss.backward().unwrap();
            let t2 = Instant::now();
            println!("{kernel:?} fwd {:?} bwd {:?}", t1 - t0, t2 - t1);
        }
    }
    // Raw gemm.
    let a = vec![1f32; 64 * 512];
    let w = vec![1f32; 2048 * 512];
    let mut c = vec![0f32; 64 * 2048];
    for par in [gemm::Parallelism::None, gemm::Parallelism::Rayon(2)] {
        let t0 = Instant::now();
        for _ in 0..32 {
            unsafe { gemm::gemm(64, 2048, 512, c.as_mut_ptr(), 1, 2048, true, a.as_ptr(), 1, 512, w.as_ptr(), 512, 1, 1.0, 1.0, false, false, false, par); }
        }
        println!("32 gemm 64x512x2048 (W^T strided) {:?}", t0.elapsed());
        let t0 = Instant::now();
        for _ in 0..32 {
            unsafe { gemm::gemm(64, 2048, 512, c.as_mut_ptr(), 1, 2048, true, a.as_ptr(), 1, 512, w.as_ptr(), 1, 2048, 1.0, 1.0, false, false, false, par); }
        }
        println!("32 gemm 64x512x2048 (W row-major KxN) {:?}", t0.elapsed());
    }
}
