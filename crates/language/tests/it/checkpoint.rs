//! Checkpoint writing and the errors of loading a checkpoint that does not fit.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor};
use hacr_language::{init_classifier, ClassifierConfig, EncoderConfig, LstmKernel};
use hacr_nn::checkpoint::{load_weights, read_manifest, save_checkpoint, save_tensors};
use hacr_types::{Manifest, MANIFEST_FORMAT_VERSION};

fn config(hidden: usize) -> ClassifierConfig {
    ClassifierConfig {
        encoder: EncoderConfig {
            vocab_size: 12,
            embedding: 4,
            hidden,
            kernel: LstmKernel::Fused,
        },
        head_hidden: vec![6],
        n_classes: 3,
    }
}

fn manifest(component: &str) -> Manifest {
    Manifest {
        component: component.into(),
        format_version: MANIFEST_FORMAT_VERSION,
        vocab_hash: "00000000000000aa".into(),
        training_data: BTreeMap::new(),
        metrics: BTreeMap::new(),
        hacr_version: "test".into(),
    }
}

fn saved(hidden: usize) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let (varmap, _) = init_classifier(&config(hidden), "pcc", 1).unwrap();
    save_checkpoint(dir.path(), &varmap, &config(hidden), &manifest("pcc")).unwrap();
    dir
}

#[test]
fn weights_round_trip_exactly() {
    let dir = saved(5);
    let (original, _) = init_classifier(&config(5), "pcc", 1).unwrap();
    let (loaded, _) = init_classifier(&config(5), "pcc", 99).unwrap();
    load_weights(dir.path(), &loaded).unwrap();
    let a = original.data().lock().unwrap();
    let b = loaded.data().lock().unwrap();
    for (name, var) in a.iter() {
        let diff = (var.as_tensor() - b[name].as_tensor())
            .unwrap()
            .abs()
            .unwrap()
            .sum_all()
            .unwrap();
        assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0, "{name}");
    }
    assert!(!dir.path().join("model.safetensors.tmp").exists());
}

#[test]
fn shape_mismatch_names_the_tensor_and_both_shapes() {
    let dir = saved(5);
    let (other, _) = init_classifier(&config(7), "pcc", 1).unwrap();
    let err = load_weights(dir.path(), &other).unwrap_err().to_string();
    assert!(err.contains("model.safetensors"), "{err}");
    assert!(
        err.contains("pcc.") && err.contains("has shape") && err.contains("expects"),
        "{err}"
    );
}

#[test]
fn missing_tensor_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (varmap, _) = init_classifier(&config(5), "pcc", 1).unwrap();
    let mut tensors: std::collections::HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
        .collect();
    tensors.remove("pcc.head.0.weight");
    save_tensors(&dir.path().join("model.safetensors"), &tensors).unwrap();
    let err = load_weights(dir.path(), &varmap).unwrap_err().to_string();
    assert!(err.contains("pcc.head.0.weight is missing"), "{err}");
}

#[test]
fn extra_tensor_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (varmap, _) = init_classifier(&config(5), "pcc", 1).unwrap();
    let mut tensors: std::collections::HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
        .collect();
    tensors.insert(
        "pcc.surprise".into(),
        Tensor::zeros(3, candle_core::DType::F32, &Device::Cpu).unwrap(),
    );
    save_tensors(&dir.path().join("model.safetensors"), &tensors).unwrap();
    let err = load_weights(dir.path(), &varmap).unwrap_err().to_string();
    assert!(
        err.contains("pcc.surprise is not part of the model"),
        "{err}"
    );
}

#[test]
fn missing_weights_file_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let (varmap, _) = init_classifier(&config(5), "pcc", 1).unwrap();
    let err = load_weights(dir.path(), &varmap).unwrap_err().to_string();
    assert!(err.contains("model.safetensors is missing"), "{err}");
}

#[test]
fn manifest_of_another_component_is_refused() {
    let dir = saved(5);
    let err = read_manifest(dir.path(), "oem", None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("holds component \"pcc\", expected \"oem\""),
        "{err}"
    );
}

#[test]
fn manifest_with_another_vocabulary_is_refused() {
    let dir = saved(5);
    assert!(read_manifest(dir.path(), "pcc", Some("00000000000000aa")).is_ok());
    let err = read_manifest(dir.path(), "pcc", Some("00000000000000bb"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("vocabulary"), "{err}");
}

#[test]
fn missing_manifest_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let err = read_manifest(dir.path(), "pcc", None)
        .unwrap_err()
        .to_string();
    assert!(err.contains("manifest.json is missing"), "{err}");
}
