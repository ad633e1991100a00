//! The fused BiLSTM against the composed reference, padding invariance and gradients.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use hacr_language::{
    bilstm, instruction_encoder, seeded_var_builder, EncoderConfig, LstmKernel, TokenBatch,
};

use crate::{max_abs, max_diff, prefix_mask, randn};

const KERNELS: [LstmKernel; 2] = [LstmKernel::Fused, LstmKernel::Composed];

fn build(input: usize, hidden: usize, seed: u64) -> (VarMap, hacr_language::BiLstm) {
    let varmap = VarMap::new();
    let lstm = bilstm(
        input,
        hidden,
        seeded_var_builder(&varmap, seed, &Device::Cpu).pp("lstm"),
    )
    .unwrap();
    (varmap, lstm)
}

/// Runs both kernels on the same input and compares outputs and every gradient.
fn check_kernels_agree(b: usize, t: usize, input: usize, hidden: usize, lengths: &[usize]) {
    let (varmap, lstm) = build(input, hidden, 3);
    let x = Var::from_tensor(&randn((b, t, input), 11)).unwrap();
    let mask = prefix_mask(lengths, t);
    // A loss that weighs every output differently, so every gradient path is exercised.
    let weights = randn((b, t, 2 * hidden), 12);
    let mut outputs = Vec::new();
    let mut grads = Vec::new();
    for kernel in KERNELS {
        let out = lstm.forward(x.as_tensor(), &mask, kernel).unwrap();
        let loss = (&out * &weights).unwrap().sum_all().unwrap();
        let g = loss.backward().unwrap();
        let mut per_var: Vec<(String, Tensor)> = varmap
            .data()
            .lock()
            .unwrap()
            .iter()
            .map(|(n, v)| {
                (
                    n.clone(),
                    g.get(v.as_tensor())
                        .expect("gradient for every weight")
                        .clone(),
                )
            })
            .collect();
        per_var.sort_by(|a, b| a.0.cmp(&b.0));
        per_var.push(("input".into(), g.get(x.as_tensor()).unwrap().clone()));
        outputs.push(out);
        grads.push(per_var);
    }
    let d = max_diff(&outputs[0], &outputs[1]);
    assert!(d < 1e-5, "outputs differ by {d}");
    for ((name, fused), (_, composed)) in grads[0].iter().zip(&grads[1]) {
        let scale = max_abs(composed).max(1.0);
        let d = max_diff(fused, composed);
        assert!(
            d / scale < 1e-4,
            "gradient of {name} differs by {d} (scale {scale})"
        );
    }
}

#[test]
fn fused_matches_composed_on_full_sequences() {
    check_kernels_agree(3, 5, 4, 6, &[5, 5, 5]);
}

#[test]
fn fused_matches_composed_with_padding() {
    check_kernels_agree(4, 7, 5, 8, &[7, 3, 1, 5]);
}

#[test]
fn fused_matches_composed_with_an_empty_row() {
    check_kernels_agree(3, 4, 3, 4, &[4, 0, 2]);
}

#[test]
fn fused_matches_composed_at_a_wider_size() {
    check_kernels_agree(6, 9, 16, 32, &[9, 8, 2, 6, 9, 1]);
}

#[test]
fn fused_matches_composed_across_several_panels() {
    // 11 rows, 4H = 160 and H + I = 61 span several 8-row tiles and 48-column strips with edges
    // (the last strips one vector wide; the wider size above ends on a two-vector strip).
    check_kernels_agree(11, 6, 21, 40, &[6, 5, 6, 1, 0, 3, 6, 2, 4, 6, 5]);
}

#[test]
fn padded_positions_output_zeros() {
    let (_, lstm) = build(3, 4, 5);
    let x = randn((2, 5, 3), 1);
    let mask = prefix_mask(&[2, 5], 5);
    for kernel in KERNELS {
        let out = lstm.forward(&x, &mask, kernel).unwrap();
        let tail = out.narrow(0, 0, 1).unwrap().narrow(1, 2, 3).unwrap();
        assert_eq!(
            tail.abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap(),
            0.0,
            "{kernel:?}"
        );
    }
}

#[test]
fn extra_padding_changes_no_output() {
    let (_, lstm) = build(3, 4, 7);
    let x = randn((2, 4, 3), 2);
    let mask = prefix_mask(&[4, 2], 4);
    // The same rows with three more padded steps holding garbage values.
    let garbage = (randn((2, 3, 3), 9) * 100.0).unwrap();
    let x_long = Tensor::cat(&[&x, &garbage], 1).unwrap();
    let mask_long = prefix_mask(&[4, 2], 7);
    for kernel in KERNELS {
        let short = lstm.forward(&x, &mask, kernel).unwrap();
        let long = lstm
            .forward(&x_long, &mask_long, kernel)
            .unwrap()
            .narrow(1, 0, 4)
            .unwrap();
        assert!(max_diff(&short, &long) < 1e-6, "{kernel:?}");
    }
}

#[test]
fn backward_direction_starts_at_the_last_token() {
    // With masking, a row of length 2 padded to 5 must equal the same row alone at length 2.
    let (_, lstm) = build(3, 4, 8);
    let x = randn((1, 5, 3), 4);
    let short = lstm
        .forward(
            &x.narrow(1, 0, 2).unwrap(),
            &prefix_mask(&[2], 2),
            LstmKernel::Fused,
        )
        .unwrap();
    let long = lstm
        .forward(&x, &prefix_mask(&[2], 5), LstmKernel::Fused)
        .unwrap()
        .narrow(1, 0, 2)
        .unwrap();
    assert!(max_diff(&short, &long) < 1e-6);
}

#[test]
fn non_prefix_mask_is_an_error() {
    let (_, lstm) = build(2, 2, 1);
    let x = randn((1, 3, 2), 1);
    let mask = Tensor::new(&[[1f32, 0.0, 1.0]], &Device::Cpu).unwrap();
    let err = lstm
        .forward(&x, &mask, LstmKernel::Fused)
        .unwrap_err()
        .to_string();
    assert!(err.contains("prefix"), "{err}");
}

fn encoder(kernel: LstmKernel) -> (VarMap, hacr_language::InstructionEncoder) {
    let varmap = VarMap::new();
    let config = EncoderConfig {
        vocab_size: 20,
        embedding: 6,
        hidden: 5,
        kernel,
    };
    let enc = instruction_encoder(&config, seeded_var_builder(&varmap, 21, &Device::Cpu)).unwrap();
    (varmap, enc)
}

#[test]
fn encoder_output_ignores_padding() {
    for kernel in KERNELS {
        let (_, enc) = encoder(kernel);
        let a: &[u32] = &[3, 4, 5];
        let b: &[u32] = &[7, 8, 9, 10, 11, 12];
        let tight = enc
            .forward(&TokenBatch::new(&[a, b], 0, &Device::Cpu).unwrap())
            .unwrap();
        let loose = enc
            .forward(&TokenBatch::new(&[a, b], 15, &Device::Cpu).unwrap())
            .unwrap();
        assert!(max_diff(&tight.pooled, &loose.pooled) < 1e-6, "{kernel:?}");
        let alone = enc
            .forward(&TokenBatch::new(&[a], 0, &Device::Cpu).unwrap())
            .unwrap();
        let first = tight.pooled.narrow(0, 0, 1).unwrap();
        assert!(max_diff(&alone.pooled, &first) < 1e-6, "{kernel:?}");
    }
}

#[test]
fn attention_gives_padding_zero_weight() {
    let (_, enc) = encoder(LstmKernel::Fused);
    let a: &[u32] = &[3, 4];
    let out = enc
        .forward(&TokenBatch::new(&[a], 6, &Device::Cpu).unwrap())
        .unwrap();
    let weights = out
        .attention
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert!(weights[2..].iter().all(|&w| w == 0.0), "{weights:?}");
    assert!((weights[0] + weights[1] - 1.0).abs() < 1e-6);
}

#[test]
fn every_encoder_parameter_receives_a_gradient() {
    let (varmap, enc) = encoder(LstmKernel::Fused);
    let a: &[u32] = &[3, 4, 5, 6];
    let b: &[u32] = &[7, 2];
    let out = enc
        .forward(&TokenBatch::new(&[a, b], 0, &Device::Cpu).unwrap())
        .unwrap();
    let target = randn((1, 2, 10), 5).squeeze(0).unwrap();
    let loss = (&out.pooled * target).unwrap().sum_all().unwrap();
    let grads = loss.backward().unwrap();
    for (name, var) in varmap.data().lock().unwrap().iter() {
        let g = grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("{name} has no gradient"));
        let norm = g
            .sqr()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(norm > 0.0, "{name} has a zero gradient");
    }
}

#[test]
fn pad_embedding_row_gets_no_gradient() {
    let (varmap, enc) = encoder(LstmKernel::Fused);
    let a: &[u32] = &[3, 4];
    let out = enc
        .forward(&TokenBatch::new(&[a], 5, &Device::Cpu).unwrap())
        .unwrap();
    let grads = out.pooled.sum_all().unwrap().backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let emb = data.get("embedding.weight").unwrap();
    let g = grads
        .get(emb.as_tensor())
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap();
    let pad_row = g
        .narrow(0, 0, 1)
        .unwrap()
        .abs()
        .unwrap()
        .sum_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert_eq!(pad_row, 0.0);
}
