//! The load path every checkpointed component shares (`open_checkpoint`, then
//! `OpenCheckpoint::load`): a saved model comes back exactly, and every way a folder can fail
//! to fit is refused naming the file and the field or tensor.

use std::path::Path;

use candle_core::Device;
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use hacr_nn::checkpoint::{open_checkpoint, save_checkpoint, write_json, CONFIG_FILE};
use hacr_nn::seeded_var_builder;
use hacr_types::Manifest;
use serde::{Deserialize, Serialize};

/// The toy component's `config.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Config {
    inputs: usize,
    outputs: usize,
}

const CONFIG: Config = Config {
    inputs: 3,
    outputs: 2,
};

fn build(config: &Config, vb: VarBuilder) -> candle_core::Result<Linear> {
    candle_nn::linear(config.inputs, config.outputs, vb.pp("probe"))
}

/// A folder holding the component "probe" (vocabulary hash "abc") with seeded weights.
fn saved() -> (tempfile::TempDir, Linear) {
    let dir = tempfile::tempdir().unwrap();
    let varmap = VarMap::new();
    let model = build(&CONFIG, seeded_var_builder(&varmap, 7, &Device::Cpu)).unwrap();
    let manifest = Manifest::new(
        "probe",
        "abc".into(),
        Default::default(),
        Default::default(),
    );
    save_checkpoint(dir.path(), &varmap, &CONFIG, &manifest).unwrap();
    (dir, model)
}

/// Opening `dir` as `component` and loading it with `build_with` fails with a message that
/// contains every one of `expected`.
fn check_refused(
    dir: &Path,
    component: &str,
    build_with: impl FnOnce(&Config, VarBuilder<'static>) -> candle_core::Result<Linear>,
    expected: &[&str],
) {
    let loaded = open_checkpoint::<Config>(dir, component, Some("abc"))
        .and_then(|opened| opened.load(build_with));
    let Err(err) = loaded else {
        panic!("{} loaded", dir.display())
    };
    let err = err.to_string();
    for part in expected {
        assert!(err.contains(part), "{part:?} is not in: {err}");
    }
}

#[test]
fn a_saved_model_loads_back_exactly() {
    let (dir, original) = saved();
    let opened = open_checkpoint::<Config>(dir.path(), "probe", Some("abc")).unwrap();
    assert_eq!(opened.config, CONFIG);
    assert_eq!(opened.manifest.component, "probe");
    assert_eq!(opened.dir, dir.path());
    let (loaded, varmap) = opened.load(build).unwrap();
    assert_eq!(varmap.all_vars().len(), 2);
    let x = candle_core::Tensor::new(&[[0.5f32, -1.0, 2.0]], &Device::Cpu).unwrap();
    let (a, b): (Vec<Vec<f32>>, Vec<Vec<f32>>) = (
        original.forward(&x).unwrap().to_vec2().unwrap(),
        loaded.forward(&x).unwrap().to_vec2().unwrap(),
    );
    assert_eq!(a, b);
}

#[test]
fn another_component_or_vocabulary_is_refused_naming_the_manifest() {
    let (dir, _) = saved();
    check_refused(
        dir.path(),
        "encoder",
        build,
        &["manifest.json", "\"probe\"", "\"encoder\""],
    );
    let err = open_checkpoint::<Config>(dir.path(), "probe", Some("def"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("manifest.json") && err.contains("def"),
        "{err}"
    );
}

#[test]
fn a_folder_without_a_manifest_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    check_refused(dir.path(), "probe", build, &["manifest.json is missing"]);
}

#[test]
fn a_config_without_a_field_is_refused_naming_the_file_and_field() {
    let (dir, _) = saved();
    write_json(
        &dir.path().join(CONFIG_FILE),
        &serde_json::json!({"inputs": 3}),
    )
    .unwrap();
    check_refused(dir.path(), "probe", build, &[CONFIG_FILE, "outputs"]);
}

#[test]
fn a_config_of_other_sizes_is_refused_naming_the_tensor_and_both_shapes() {
    let (dir, _) = saved();
    write_json(
        &dir.path().join(CONFIG_FILE),
        &Config {
            inputs: 4,
            outputs: 2,
        },
    )
    .unwrap();
    check_refused(
        dir.path(),
        "probe",
        build,
        &["model.safetensors", "probe.weight", "[2, 3]", "[2, 4]"],
    );
}

#[test]
fn a_model_built_with_fewer_tensors_is_refused_naming_the_extra_one() {
    let (dir, _) = saved();
    let without_bias = |config: &Config, vb: VarBuilder| {
        candle_nn::linear_no_bias(config.inputs, config.outputs, vb.pp("probe"))
    };
    check_refused(
        dir.path(),
        "probe",
        without_bias,
        &["model.safetensors", "probe.bias", "not part of the model"],
    );
}

#[test]
fn a_model_that_cannot_be_built_is_refused_naming_the_config() {
    let (dir, _) = saved();
    let failing = |_: &Config, _: VarBuilder| -> candle_core::Result<Linear> {
        candle_core::bail!("no layer of that kind")
    };
    check_refused(
        dir.path(),
        "probe",
        failing,
        &[CONFIG_FILE, "cannot be built", "no layer of that kind"],
    );
}
