//! The navigation policy: teacher forcing, subtask switching, the monitors' targets, padding,
//! both cell kernels, the detached network of inference, gradients, resume and bad input, on
//! small synthetic episodes.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor};
use hacr_language::{TokenBatch, Vocab};
use hacr_master_policy::{
    step_inputs, CellKernel, LearnedNavigator, MemoryFeatures, NavAction, NavConfig, NavEpisode,
    NavModel, NavNet, NavOutput, NavPreset, NavSizes, NavStep, NavTrainConfig, Navigator,
    ObjectSource, SubgoalTarget, MANIPULATE_INDEX, NAV_START_INDEX, NAV_STOP_INDEX,
};
use hacr_types::{LowAction, ObjectClass, SeededRng};

const CHANNELS: usize = 4;
const CELLS: usize = 49;

fn mv(a: LowAction, state: usize, subtask: usize, subgoal: usize) -> NavStep {
    NavStep {
        state,
        action: NavAction::Move(a),
        subtask,
        subgoal,
        executed: None,
    }
}

fn manipulate(state: usize, subtask: usize, subgoal: usize) -> NavStep {
    NavStep {
        state,
        action: NavAction::Manipulate,
        subtask,
        subgoal,
        executed: None,
    }
}

/// Two GotoLocations (plan: Goto, Pickup, Goto, Put): two moves and MANIPULATE, then one move
/// and MANIPULATE. States 3 and 6 are the interactions' frames.
fn episode(key: &str, texts: [&str; 2]) -> NavEpisode {
    NavEpisode {
        key: key.into(),
        states: 8,
        subgoals: 4,
        steps: vec![
            mv(LowAction::MoveAhead, 0, 0, 0),
            mv(LowAction::RotateLeft, 1, 0, 0),
            manipulate(2, 0, 1),
            mv(LowAction::MoveAhead, 4, 1, 2),
            manipulate(5, 1, 3),
        ],
        objects: vec![
            ObjectClass::from_index(5).unwrap(),
            ObjectClass::from_index(9).unwrap(),
        ],
        annotations: vec![texts.iter().map(|t| t.to_string()).collect()],
        predicted: Vec::new(),
    }
}

fn features(keys: &[&str], states: usize, seed: u64) -> MemoryFeatures {
    let mut rng = SeededRng::new(seed);
    let stacks = keys
        .iter()
        .map(|k| {
            let values: Vec<f32> = (0..states * 5 * CHANNELS * CELLS)
                .map(|_| rng.normal() as f32)
                .collect();
            let t = Tensor::from_vec(values, (states, 5, CHANNELS, CELLS), &Device::Cpu).unwrap();
            (k.to_string(), vec![t])
        })
        .collect();
    MemoryFeatures {
        channels: CHANNELS,
        stacks,
    }
}

fn vocab() -> Vocab {
    Vocab::build(
        [
            "walk to the counter and pick up the apple",
            "turn around and go to the fridge then put the apple inside",
        ],
        1,
    )
}

fn config(preset: NavPreset, kernel: CellKernel) -> NavConfig {
    let mut c = NavConfig::new(preset, NavSizes::TINY, vocab().len(), CHANNELS);
    c.kernel = kernel;
    c
}

#[test]
fn teacher_forcing_feeds_the_previous_label_and_subtasks_switch_after_manipulate() {
    let e = episode("a", ["walk to the counter", "go to the fridge"]);
    let inputs = step_inputs(&e, &config(NavPreset::Paper, CellKernel::Fused));
    let previous: Vec<usize> = inputs.iter().map(|i| i.previous).collect();
    let labels: Vec<usize> = inputs.iter().map(|i| i.label).collect();
    assert_eq!(labels, vec![0, 1, MANIPULATE_INDEX, 0, MANIPULATE_INDEX]);
    assert_eq!(previous, vec![NAV_START_INDEX, 0, 1, MANIPULATE_INDEX, 0]);
    // The step emitting MANIPULATE still reads subtask 0; the next reads subtask 1.
    let subtasks: Vec<usize> = inputs.iter().map(|i| i.subtask).collect();
    assert_eq!(subtasks, vec![0, 0, 0, 1, 1]);
    assert_eq!(
        inputs.iter().map(|i| i.state).collect::<Vec<_>>(),
        vec![0, 1, 2, 4, 5]
    );
}

#[test]
fn a_dagger_state_feeds_the_action_that_ran_not_its_label() {
    let mut e = episode("a", ["walk to the counter", "go to the fridge"]);
    // At step 1 the master turned right where the teacher says MoveAhead (label 0).
    e.steps[1].action = NavAction::Move(LowAction::MoveAhead);
    e.steps[1].executed = Some(NavAction::Move(LowAction::RotateRight));
    let inputs = step_inputs(&e, &config(NavPreset::Paper, CellKernel::Fused));
    assert_eq!(
        inputs[1].label,
        NavAction::Move(LowAction::MoveAhead).index()
    );
    assert_eq!(
        inputs[2].previous,
        NavAction::Move(LowAction::RotateRight).index()
    );
    assert_eq!(inputs[1].previous, inputs[0].label);
}

#[test]
fn the_monitors_targets_follow_the_preset() {
    let e = episode("a", ["walk to the counter", "go to the fridge"]);
    let paper = step_inputs(&e, &config(NavPreset::Paper, CellKernel::Fused));
    let progress: Vec<f32> = paper.iter().map(|i| i.progress_target).collect();
    assert_eq!(progress, vec![0.2, 0.4, 0.6, 0.8, 1.0]);
    // The paper's subgoal target: the subgoal's index over the plan's 4 subgoals.
    let sub: Vec<f32> = paper.iter().map(|i| i.subgoal_target).collect();
    assert_eq!(sub, vec![0.0, 0.0, 0.25, 0.5, 0.75]);
    // The public code's: ALFRED's index over 25.
    let parity = step_inputs(&e, &config(NavPreset::McrParity, CellKernel::Fused));
    assert_eq!(parity[4].subgoal_target, 3.0 / 25.0);
    assert_eq!(SubgoalTarget::AlfredIndexOver25.value(5, 9), 0.2);
    let c = config(NavPreset::Paper, CellKernel::Fused);
    assert_eq!(
        (c.subgoal_weight, c.progress_weight, c.actions()),
        (0.2, 0.3, 6)
    );
    let c = config(NavPreset::McrParity, CellKernel::Fused);
    assert_eq!(
        (c.subgoal_weight, c.progress_weight, c.actions()),
        (0.2, 0.2, 7)
    );
}

/// Runs the navigator over episode `e`'s steps teacher-forced and returns each step's scores
/// ranking, for comparing runs.
fn navigate(model: &NavModel, e: &NavEpisode, stack: &Tensor) -> Vec<Vec<NavAction>> {
    let mut nav = LearnedNavigator::new(model.clone());
    nav.reset(&e.annotations[0], &e.objects).unwrap();
    let mut out = Vec::new();
    for s in &e.steps {
        let d = nav.act(&stack.get(s.state).unwrap()).unwrap();
        out.push(d.ranked);
        nav.executed(s.action);
        if s.action == NavAction::Manipulate {
            nav.next_subtask();
        }
    }
    out
}

#[test]
fn the_fused_and_composed_cells_give_the_same_master() {
    let e = episode("a", ["walk to the counter", "go to the fridge"]);
    let f = features(&["a"], 8, 3);
    let fused =
        NavModel::untrained(&config(NavPreset::Paper, CellKernel::Fused), vocab(), 7).unwrap();
    let composed =
        NavModel::untrained(&config(NavPreset::Paper, CellKernel::Composed), vocab(), 7).unwrap();
    let stack = f.stacks["a"][0].clone();
    assert_eq!(
        navigate(&fused, &e, &stack),
        navigate(&composed, &e, &stack)
    );
}

/// The (B, 6) action logits of every step of `episodes` in one batch through `net` (the
/// model's own network or another over its weights), row `row`'s kept.
fn batch_logits(
    model: &NavModel,
    net: &NavNet,
    episodes: &[&NavEpisode],
    stacks: &[Tensor],
    row: usize,
) -> Vec<Vec<f32>> {
    let texts: Vec<Vec<u32>> = episodes
        .iter()
        .flat_map(|e| e.annotations[0].iter().map(|t| model.vocab.encode(t)))
        .collect();
    let refs: Vec<&[u32]> = texts.iter().map(Vec::as_slice).collect();
    let tokens = TokenBatch::new(&refs, 0, &Device::Cpu).unwrap();
    let objects: Vec<u32> = episodes
        .iter()
        .flat_map(|e| e.objects.iter().map(|o| o.index() as u32))
        .collect();
    let offsets: Vec<u32> = episodes
        .iter()
        .scan(0u32, |acc, e| {
            let o = *acc;
            *acc += e.objects.len() as u32;
            Some(o)
        })
        .collect();
    let u32s = |v: Vec<u32>| Tensor::from_vec(v.clone(), v.len(), &Device::Cpu).unwrap();
    let mut state = net
        .start(&tokens, &u32s(objects), &u32s(offsets.clone()))
        .unwrap();
    let inputs: Vec<_> = episodes
        .iter()
        .map(|e| step_inputs(e, model.config()))
        .collect();
    let t = inputs.iter().map(Vec::len).max().unwrap();
    let mut out = Vec::new();
    for step in 0..t {
        let subtask = u32s(
            inputs
                .iter()
                .zip(&offsets)
                .map(|(i, &o)| o + i.get(step).or(i.last()).unwrap().subtask as u32)
                .collect(),
        );
        let previous = u32s(
            inputs
                .iter()
                .map(|i| i.get(step).map_or(NAV_START_INDEX, |x| x.previous) as u32)
                .collect(),
        );
        let views: Vec<Tensor> = inputs
            .iter()
            .zip(stacks)
            .map(|(i, s)| {
                let state = i.get(step).map_or(0, |x| x.state);
                s.get(state).unwrap()
            })
            .collect();
        let views = Tensor::stack(&views, 0).unwrap();
        let o = net
            .step(&mut state, &subtask, &views, &previous, None)
            .unwrap();
        if step < inputs[row].len() {
            out.push(o.action.get(row).unwrap().to_vec1::<f32>().unwrap());
        }
    }
    out
}

#[test]
fn padding_in_the_language_and_in_the_sequence_changes_no_output() {
    let short = episode("a", ["walk to the counter", "go to the fridge"]);
    let mut long = episode(
        "b",
        [
            "walk to the counter and pick up the apple",
            "turn around and go to the fridge then put the apple inside",
        ],
    );
    long.steps.insert(0, mv(LowAction::RotateRight, 6, 0, 0));
    long.steps.insert(0, mv(LowAction::LookDown, 7, 0, 0));
    let f = features(&["a", "b"], 8, 4);
    let stacks = [f.stacks["a"][0].clone(), f.stacks["b"][0].clone()];
    for kernel in [CellKernel::Fused, CellKernel::Composed] {
        let model = NavModel::untrained(&config(NavPreset::Paper, kernel), vocab(), 2).unwrap();
        let alone = batch_logits(&model, &model.net, &[&short], &stacks[..1], 0);
        let padded = batch_logits(&model, &model.net, &[&short, &long], &stacks, 0);
        assert_eq!(alone.len(), 5);
        for (a, p) in alone.iter().zip(&padded) {
            for (x, y) in a.iter().zip(p) {
                assert!((x - y).abs() < 1e-5, "{kernel:?}: {a:?} against {p:?}");
            }
        }
    }
}

/// Two episodes of different lengths and text lengths, and their feature stacks.
fn two_episodes(seed: u64) -> ([NavEpisode; 2], [Tensor; 2]) {
    let short = episode("a", ["walk to the counter", "go to the fridge"]);
    let mut long = episode(
        "b",
        [
            "walk to the counter and pick up the apple",
            "turn around and go to the fridge then put the apple inside",
        ],
    );
    long.steps.insert(0, mv(LowAction::RotateRight, 6, 0, 0));
    let f = features(&["a", "b"], 8, seed);
    let stacks = [f.stacks["a"][0].clone(), f.stacks["b"][0].clone()];
    ([short, long], stacks)
}

/// The first step of episode `e` alone through `net`.
fn first_step(model: &NavModel, net: &NavNet, e: &NavEpisode, stack: &Tensor) -> NavOutput {
    let ids: Vec<Vec<u32>> = e.annotations[0]
        .iter()
        .map(|t| model.vocab.encode(t))
        .collect();
    let refs: Vec<&[u32]> = ids.iter().map(Vec::as_slice).collect();
    let tokens = TokenBatch::new(&refs, 0, &Device::Cpu).unwrap();
    let u32s = |v: &[u32]| Tensor::from_vec(v.to_vec(), v.len(), &Device::Cpu).unwrap();
    let objects: Vec<u32> = e.objects.iter().map(|o| o.index() as u32).collect();
    let mut state = net.start(&tokens, &u32s(&objects), &u32s(&[0])).unwrap();
    let views = stack.get(e.steps[0].state).unwrap().unsqueeze(0).unwrap();
    net.step(
        &mut state,
        &u32s(&[0]),
        &views,
        &u32s(&[NAV_START_INDEX as u32]),
        None,
    )
    .unwrap()
}

#[test]
fn the_detached_master_gives_the_varmap_masters_logits_and_records_no_graph() {
    let (episodes, stacks) = two_episodes(8);
    let cases = [
        (NavPreset::Paper, CellKernel::Fused),
        (NavPreset::Paper, CellKernel::Composed),
        (NavPreset::McrParity, CellKernel::Fused),
    ];
    for (preset, kernel) in cases {
        let model = NavModel::untrained(&config(preset, kernel), vocab(), 11).unwrap();
        let detached = NavNet::detached(model.config(), &model.varmap).unwrap();
        for row in 0..2 {
            let batch = [&episodes[0], &episodes[1]];
            assert_eq!(
                batch_logits(&model, &detached, &batch, &stacks, row),
                batch_logits(&model, &model.net, &batch, &stacks, row),
                "{preset:?} {kernel:?} row {row}"
            );
        }
        // Any op with a variable among its inputs records itself: outputs that record nothing
        // were computed from no variable.
        let tracked = first_step(&model, &model.net, &episodes[0], &stacks[0]);
        let plain = first_step(&model, &detached, &episodes[0], &stacks[0]);
        for (name, varmap, detached) in [
            ("action", &tracked.action, &plain.action),
            ("subgoal", &tracked.subgoal, &plain.subgoal),
            ("progress", &tracked.progress, &plain.progress),
        ] {
            assert!(varmap.track_op(), "{preset:?} {kernel:?}: {name}");
            assert!(!detached.track_op(), "{preset:?} {kernel:?}: {name}");
            assert!(!detached.is_variable(), "{preset:?} {kernel:?}: {name}");
        }
    }
}

#[test]
fn the_detached_master_shares_the_variables_storage() {
    let (episodes, stacks) = two_episodes(9);
    let model =
        NavModel::untrained(&config(NavPreset::Paper, CellKernel::Fused), vocab(), 12).unwrap();
    let detached = NavNet::detached(model.config(), &model.varmap).unwrap();
    let logits = |net: &NavNet| {
        first_step(&model, net, &episodes[1], &stacks[1])
            .action
            .to_vec2::<f32>()
            .unwrap()
    };
    let before = logits(&detached);
    // An update of a variable in place (what Adam does) shows in the detached network.
    let bias = model.varmap.data().lock().unwrap()["head.bias"].clone();
    bias.set(&(bias.as_tensor() + 1.5).unwrap()).unwrap();
    let after = logits(&detached);
    assert_eq!(after, logits(&model.net));
    for (b, a) in before[0].iter().zip(&after[0]) {
        assert!((a - b - 1.5).abs() < 1e-5, "{before:?} -> {after:?}");
    }
}

/// The navigator's ranking of one step's logits: every action but STOP, best first, ties to the
/// lower index.
fn ranked(logits: &[f32]) -> Vec<NavAction> {
    let mut order: Vec<usize> = (0..logits.len()).filter(|&i| i != NAV_STOP_INDEX).collect();
    order.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]).then(a.cmp(&b)));
    order
        .into_iter()
        .map(|i| NavAction::from_index(i).unwrap())
        .collect()
}

#[test]
fn the_navigator_decides_as_the_varmap_master_scores() {
    let (episodes, stacks) = two_episodes(10);
    for preset in [NavPreset::Paper, NavPreset::McrParity] {
        let model = NavModel::untrained(&config(preset, CellKernel::Fused), vocab(), 13).unwrap();
        for (e, stack) in episodes.iter().zip(&stacks) {
            let want: Vec<Vec<NavAction>> =
                batch_logits(&model, &model.net, &[e], std::slice::from_ref(stack), 0)
                    .iter()
                    .map(|l| ranked(l))
                    .collect();
            assert_eq!(want.len(), e.steps.len());
            assert_eq!(navigate(&model, e, stack), want, "{preset:?} {}", e.key);
        }
    }
}

#[test]
fn training_lowers_the_loss_and_every_parameter_moves() {
    let episodes = vec![
        episode("a", ["walk to the counter", "go to the fridge"]),
        episode(
            "b",
            [
                "walk to the counter and pick up the apple",
                "go to the fridge",
            ],
        ),
    ];
    let f = features(&["a", "b"], 8, 5);
    let mut model =
        NavModel::untrained(&config(NavPreset::Paper, CellKernel::Fused), vocab(), 3).unwrap();
    let before: BTreeMap<String, Vec<f32>> = weights(&model);
    let run = tempfile::tempdir().unwrap();
    let train = NavTrainConfig {
        epochs: 8,
        batch: 2,
        lr: 1e-2,
        seed: 1,
        annotations_per_epoch: 0,
        object_source: ObjectSource::Gt,
    };
    let (epochs, _) = model
        .train_into(
            run.path(),
            &episodes,
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap();
    assert!(
        epochs.last().unwrap().loss < epochs[0].loss * 0.8,
        "{epochs:?}"
    );
    let after = weights(&model);
    // The object embedding rows of classes never used keep their values; everything else moves.
    for (name, b) in &before {
        if name.contains("embedding") {
            continue;
        }
        assert_ne!(b, &after[name], "{name} did not move");
    }
}

#[test]
fn a_master_trained_with_no_object_reads_the_background_class_only() {
    assert_eq!(ObjectSource::parse("none"), Some(ObjectSource::Blank));
    assert_eq!(ObjectSource::Blank.name(), "none");
    let episodes = vec![episode("a", ["walk to the counter", "go to the fridge"])];
    let f = features(&["a"], 8, 5);
    let mut model =
        NavModel::untrained(&config(NavPreset::Paper, CellKernel::Fused), vocab(), 3).unwrap();
    let before = weights(&model);
    let run = tempfile::tempdir().unwrap();
    let train = NavTrainConfig {
        epochs: 2,
        batch: 2,
        lr: 1e-2,
        seed: 1,
        annotations_per_epoch: 0,
        object_source: ObjectSource::Blank,
    };
    model
        .train_into(
            run.path(),
            &episodes,
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap();
    let after = weights(&model);
    let name = before
        .keys()
        .find(|k| k.contains("object.embedding"))
        .expect("an object embedding")
        .clone();
    let width = before[&name].len() / hacr_types::N_OBJECT_CLASSES;
    let row = |w: &[f32], class: ObjectClass| {
        w[class.index() * width..(class.index() + 1) * width].to_vec()
    };
    // Only the background row is ever read, so only it moves.
    for class in &episodes[0].objects {
        assert_ne!(*class, ObjectClass::BACKGROUND);
        assert_eq!(row(&before[&name], *class), row(&after[&name], *class));
    }
    assert_ne!(
        row(&before[&name], ObjectClass::BACKGROUND),
        row(&after[&name], ObjectClass::BACKGROUND)
    );
}

fn weights(model: &NavModel) -> BTreeMap<String, Vec<f32>> {
    model
        .varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                v.as_tensor()
                    .flatten_all()
                    .unwrap()
                    .to_dtype(DType::F32)
                    .unwrap()
                    .to_vec1()
                    .unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_resumed_run_gives_the_uninterrupted_weights_and_loads_back() {
    let episodes = vec![
        episode("a", ["walk to the counter", "go to the fridge"]),
        episode(
            "b",
            [
                "walk to the counter and pick up the apple",
                "go to the fridge",
            ],
        ),
    ];
    let f = features(&["a", "b"], 8, 6);
    let train = NavTrainConfig {
        epochs: 3,
        batch: 1,
        lr: 1e-2,
        seed: 4,
        annotations_per_epoch: 1,
        object_source: ObjectSource::Gt,
    };
    let c = config(NavPreset::McrParity, CellKernel::Fused);
    let whole = tempfile::tempdir().unwrap();
    let mut model = NavModel::untrained(&c, vocab(), 9).unwrap();
    model
        .train_into(
            &whole.path().join("master"),
            &episodes,
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap();
    // A run killed in its second epoch (after the first was saved), then resumed by a fresh
    // process.
    let parts = tempfile::tempdir().unwrap();
    let dir = parts.path().join("master");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut first = NavModel::untrained(&c, vocab(), 9).unwrap();
        let _ = first.train_into(
            &dir,
            &episodes,
            &f,
            train,
            false,
            &BTreeMap::new(),
            |epoch, step, _, _| {
                assert!(!(epoch == 1 && step == 1), "killed");
            },
        );
    }));
    assert!(killed.is_err());
    let mut again = NavModel::untrained(&c, vocab(), 9).unwrap();
    let (epochs, resumed) = again
        .train_into(
            &dir,
            &episodes,
            &f,
            train,
            true,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap();
    assert_eq!((epochs.len(), resumed), (3, 1));
    assert_eq!(weights(&again), weights(&model));
    let loaded = NavModel::load(parts.path()).unwrap();
    assert_eq!(weights(&loaded), weights(&model));
    // Another vocabulary cannot resume the run, and says which file differs.
    let other = Vocab::build(["something else entirely"], 1);
    let mut c2 = c.clone();
    c2.vocab_size = other.len();
    let mut stranger = NavModel::untrained(&c2, other, 9).unwrap();
    let err = stranger
        .train_into(
            &dir,
            &episodes,
            &f,
            train,
            true,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("vocab.json") && err.contains("vocabulary"),
        "{err}"
    );
}

#[test]
fn bad_input_is_refused_by_name() {
    let e = episode("a", ["walk to the counter", "go to the fridge"]);
    let c = config(NavPreset::Paper, CellKernel::Fused);
    let mut model = NavModel::untrained(&c, vocab(), 1).unwrap();
    let run = tempfile::tempdir().unwrap();
    let train = NavTrainConfig::default();
    // Features of another channel count.
    let mut f = features(&["a"], 8, 1);
    f.channels = CHANNELS + 1;
    let err = model
        .train_into(
            run.path(),
            std::slice::from_ref(&e),
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("channels"), "{err}");
    // A stack of fewer states than the episode has.
    let f = features(&["a"], 5, 1);
    let err = model
        .train_into(
            run.path(),
            std::slice::from_ref(&e),
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("the features of a"), "{err}");
    // An annotation whose texts do not match the subtasks.
    let mut bad = e.clone();
    bad.annotations[0].pop();
    let f = features(&["a"], 8, 1);
    let err = model
        .train_into(
            run.path(),
            &[bad],
            &f,
            train,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("episode a") && err.contains("subtask texts"),
        "{err}"
    );
    // An OEM-fed master without the OEM's predictions.
    let oem_fed = NavTrainConfig {
        object_source: ObjectSource::Oem,
        ..train
    };
    let err = model
        .train_into(
            run.path(),
            std::slice::from_ref(&e),
            &f,
            oem_fed,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("episode a") && err.contains("OEM"), "{err}");
    // No master in a run folder.
    let empty = tempfile::tempdir().unwrap();
    let err = NavModel::load(empty.path()).unwrap_err().to_string();
    assert!(
        err.contains("vocab.json") && err.contains("no trained master"),
        "{err}"
    );
}
