//! Tests of the interaction policies: learning, acting through the trait, resuming, loading
//! checks, the loss, the presets' tensors and the detached network of inference.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor, D};
use hacr_interaction_policies::{
    ExpertReplay, InteractionPolicy, Invocation, LearnedPolicy, PolicyConfig, PolicyError,
    PolicyKind, PolicyModel, PolicyNet, PolicySample, PolicyStep, PolicyTrainConfig, Preset,
    RunFrames, Sizes, StepOutput,
};
use hacr_language::{TokenBatch, Vocab};
use hacr_types::{LowAction, ObjectClass, Observation, RgbFrame, SubgoalKind};
use hacr_vision::{Backbone, ChannelShuffle, EncoderConfig, Sampling, VisualEncoder};

const TINY_ENCODER: EncoderConfig = EncoderConfig {
    widths: [4, 4, 4, 4],
    channels: 8,
    sampling: Sampling::Point,
};

fn class(name: &str) -> ObjectClass {
    ObjectClass::from_name(name).unwrap()
}

fn frame(shade: u8) -> RgbFrame {
    RgbFrame {
        size: 300,
        pixels: (0..300 * 300)
            .map(|i| [shade, (i % 251) as u8, 255 - shade])
            .collect(),
    }
}

fn encoder() -> Backbone {
    Backbone::Compact(VisualEncoder::untrained(TINY_ENCODER, 3).unwrap())
}

/// The encoder's features of `frames`, flattened: one run's copy.
fn features_of(encoder: &Backbone, frames: &[RgbFrame]) -> Vec<f32> {
    let refs: Vec<&RgbFrame> = frames.iter().collect();
    encoder
        .encode(&refs, ChannelShuffle::IDENTITY)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
}

/// Two runs told apart by their instructions: take the apple (one step), or take the egg out
/// of the fridge (open, pick up, close).
fn samples(encoder: &Backbone) -> Vec<PolicySample> {
    let runs = [
        (
            "pick up the apple on the table",
            vec![(LowAction::Pickup, "Apple")],
        ),
        (
            "open the fridge take out the egg and close it",
            vec![
                (LowAction::Open, "Fridge"),
                (LowAction::Pickup, "Egg"),
                (LowAction::Close, "Fridge"),
            ],
        ),
    ];
    let mut out = Vec::new();
    for (i, (text, steps)) in runs.into_iter().enumerate() {
        let frames: Vec<RgbFrame> = (0..=steps.len())
            .map(|s| frame((40 * s + 10 * i) as u8))
            .collect();
        let features = features_of(encoder, &frames);
        let run = Arc::new(RunFrames {
            key: format!("traj-{i}"),
            subgoal: 1,
            kind: SubgoalKind::Pickup,
            actions: steps.iter().map(|(a, _)| *a).collect(),
            classes: steps.iter().map(|(_, c)| class(c)).collect(),
            held: ObjectClass::BACKGROUND,
            object: ObjectClass::BACKGROUND,
            features: vec![features],
        });
        for _ in 0..4 {
            out.push(PolicySample {
                run: Arc::clone(&run),
                instruction: text.to_string(),
            });
        }
    }
    out
}

fn model(preset: Preset, samples: &[PolicySample], seed: u64) -> PolicyModel {
    let vocab = Vocab::build(samples.iter().map(|s| s.instruction.as_str()), 1);
    let config = PolicyConfig::new(
        PolicyKind::One(SubgoalKind::Pickup),
        preset,
        Sizes::TINY,
        vocab.len(),
        8,
    );
    PolicyModel::untrained(&config, vocab, seed).unwrap()
}

const TRAIN: PolicyTrainConfig = PolicyTrainConfig {
    epochs: 60,
    batch: 4,
    lr: 1e-2,
    seed: 7,
};

/// Runs `policy` from a fresh invocation on `frames` (one per step) until STOP, empty-handed.
fn act_out(
    policy: &mut dyn InteractionPolicy,
    instruction: &str,
    frames: &[RgbFrame],
) -> Vec<PolicyStep> {
    act_out_from(policy, Invocation::bare(instruction), frames)
}

/// [`act_out`] from `invocation` (the object in hand and the plan's object as it says).
fn act_out_from(
    policy: &mut dyn InteractionPolicy,
    invocation: Invocation<'_>,
    frames: &[RgbFrame],
) -> Vec<PolicyStep> {
    policy.reset(invocation).unwrap();
    let mut steps = Vec::new();
    for f in frames {
        let observation = Observation {
            rgb: f.clone(),
            failure: None,
            instances: None,
        };
        let step = policy.act(&observation).unwrap();
        steps.push(step);
        if step.action == LowAction::Stop {
            break;
        }
    }
    steps
}

#[test]
fn a_trained_policy_tells_instructions_apart_and_acts_through_the_trait() {
    let encoder = encoder();
    let data = samples(&encoder);
    for preset in [Preset::Paper, Preset::McrParity] {
        let dir = tempfile::tempdir().unwrap();
        let mut m = model(preset, &data, 1);
        let (epochs, resumed) = m
            .train_into(
                dir.path(),
                &data,
                TRAIN,
                false,
                &BTreeMap::new(),
                |_, _, _, _| {},
            )
            .unwrap();
        assert_eq!((epochs.len(), resumed), (60, 0));
        assert!(
            epochs[59].loss < epochs[0].loss / 4.0,
            "{preset:?}: {:?} -> {:?}",
            epochs[0],
            epochs[59]
        );
        let mut policy = LearnedPolicy::new(Arc::new(m), Arc::new(self::encoder())).unwrap();
        let stop = |c| PolicyStep {
            action: LowAction::Stop,
            class: c,
        };
        let apple = act_out(
            &mut policy,
            "pick up the apple on the table",
            &[frame(0), frame(40), frame(80)],
        );
        assert_eq!(
            apple[0],
            PolicyStep {
                action: LowAction::Pickup,
                class: class("Apple")
            },
            "{preset:?}"
        );
        assert_eq!(apple[1].action, stop(class("Apple")).action, "{preset:?}");
        let egg = act_out(
            &mut policy,
            "open the fridge take out the egg and close it",
            &[frame(10), frame(50), frame(90), frame(130)],
        );
        let actions: Vec<(LowAction, ObjectClass)> =
            egg.iter().map(|s| (s.action, s.class)).collect();
        assert_eq!(
            actions[..3],
            [
                (LowAction::Open, class("Fridge")),
                (LowAction::Pickup, class("Egg")),
                (LowAction::Close, class("Fridge"))
            ],
            "{preset:?}"
        );
        assert_eq!(egg[3].action, LowAction::Stop);
    }
}

/// A Cool-like run: put the held object into the fridge, then take it back out. The
/// instruction and the frames are the same whatever is held, so only the object in hand can
/// name the class at the Pickup.
fn cool_samples(encoder: &Backbone, held: &[&str]) -> Vec<PolicySample> {
    let steps = [
        (LowAction::Open, "Fridge"),
        (LowAction::Put, "Fridge"),
        (LowAction::Close, "Fridge"),
        (LowAction::Open, "Fridge"),
        (LowAction::Pickup, ""),
        (LowAction::Close, "Fridge"),
    ];
    let frames: Vec<RgbFrame> = (0..=steps.len()).map(|s| frame(30 * s as u8)).collect();
    let features = features_of(encoder, &frames);
    held.iter()
        .enumerate()
        .map(|(i, name)| PolicySample {
            run: Arc::new(RunFrames {
                key: format!("cool-{i}"),
                subgoal: 2,
                kind: SubgoalKind::Cool,
                actions: steps.iter().map(|(a, _)| *a).collect(),
                classes: steps
                    .iter()
                    .map(|(_, c)| class(if c.is_empty() { name } else { c }))
                    .collect(),
                held: class(name),
                object: class("Fridge"),
                features: vec![features.clone()],
            }),
            instruction: "chill it in the fridge".into(),
        })
        .collect()
}

/// A policy of `kind` trained on `data` with `switch` applied to its config, read back from
/// its checkpoint folder (whose config must hold the switch, so `check` sees it).
fn trained_with(
    kind: SubgoalKind,
    data: &[PolicySample],
    switch: impl Fn(PolicyConfig) -> PolicyConfig,
    check: impl Fn(&PolicyConfig),
) -> LearnedPolicy {
    let vocab = Vocab::build(data.iter().map(|s| s.instruction.as_str()), 1);
    let config = PolicyConfig::new(
        PolicyKind::One(kind),
        Preset::Paper,
        Sizes::TINY,
        vocab.len(),
        8,
    );
    let config = switch(config);
    let mut m = PolicyModel::untrained(&config, vocab, 3).unwrap();
    let dir = tempfile::tempdir().unwrap();
    m.train_into(
        dir.path(),
        data,
        TRAIN,
        false,
        &BTreeMap::new(),
        |_, _, _, _| {},
    )
    .unwrap();
    let loaded = PolicyModel::load(dir.path(), config.kind).unwrap();
    check(loaded.config());
    LearnedPolicy::new(Arc::new(loaded), Arc::new(self::encoder())).unwrap()
}

#[test]
fn a_policy_with_memory_picks_back_what_it_put_in_and_one_without_cannot() {
    let encoder = encoder();
    let held = ["Apple", "Tomato", "Potato"];
    let data: Vec<PolicySample> = (0..4).flat_map(|_| cool_samples(&encoder, &held)).collect();
    let frames: Vec<RgbFrame> = (0..=6).map(|s| frame(30 * s as u8)).collect();
    let mut named = Vec::new();
    for memory in [true, false] {
        let mut policy = trained_with(
            SubgoalKind::Cool,
            &data,
            |c| c.with_memory(memory),
            |c| assert_eq!(c.memory, memory),
        );
        let mut right = 0;
        for name in held {
            let invocation = Invocation {
                held: class(name),
                object: class("Fridge"),
                ..Invocation::bare("chill it in the fridge")
            };
            let steps = act_out_from(&mut policy, invocation, &frames);
            let pickup = steps.get(4).map(|s| s.action);
            assert_eq!(pickup, Some(LowAction::Pickup), "memory {memory}");
            right += usize::from(steps[4].class == class(name));
        }
        named.push(right);
    }
    assert_eq!(named[0], 3, "with memory every held class is named back");
    assert!(
        named[1] <= 1,
        "without memory one class at most: {}",
        named[1]
    );
}

/// A Pickup whose words leave the object open ("the utensil"): the frames and the instruction
/// are the same for every class, so only the plan's object can name it.
fn utensil_samples(encoder: &Backbone, objects: &[&str]) -> Vec<PolicySample> {
    let frames: Vec<RgbFrame> = (0..2).map(|s| frame(50 * s as u8)).collect();
    let features = features_of(encoder, &frames);
    objects
        .iter()
        .enumerate()
        .map(|(i, name)| PolicySample {
            run: Arc::new(RunFrames {
                key: format!("utensil-{i}"),
                subgoal: 1,
                kind: SubgoalKind::Pickup,
                actions: vec![LowAction::Pickup],
                classes: vec![class(name)],
                held: ObjectClass::BACKGROUND,
                object: class(name),
                features: vec![features.clone()],
            }),
            instruction: "pick up the utensil".into(),
        })
        .collect()
}

#[test]
fn a_policy_reading_the_plan_object_names_it_where_the_words_leave_it_open() {
    let encoder = encoder();
    let objects = ["Spoon", "Ladle", "Knife"];
    let data: Vec<PolicySample> = (0..4)
        .flat_map(|_| utensil_samples(&encoder, &objects))
        .collect();
    let frames: Vec<RgbFrame> = (0..2).map(|s| frame(50 * s as u8)).collect();
    let mut named = Vec::new();
    for plan_object in [true, false] {
        let mut policy = trained_with(
            SubgoalKind::Pickup,
            &data,
            |c| c.with_plan_object(plan_object),
            |c| assert_eq!(c.plan_object, plan_object),
        );
        let mut right = 0;
        for name in objects {
            let invocation = Invocation {
                object: class(name),
                ..Invocation::bare("pick up the utensil")
            };
            let steps = act_out_from(&mut policy, invocation, &frames);
            assert_eq!(
                steps[0].action,
                LowAction::Pickup,
                "plan object {plan_object}"
            );
            right += usize::from(steps[0].class == class(name));
        }
        named.push(right);
    }
    assert_eq!(named[0], 3, "with the plan's object every class is named");
    assert!(named[1] <= 1, "without it one class at most: {}", named[1]);
}

fn copy_folder(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, to.join(path.file_name().unwrap())).unwrap();
    }
}

#[test]
fn an_interrupted_run_resumes_to_the_weights_of_an_uninterrupted_one() {
    let data = samples(&encoder());
    let train = PolicyTrainConfig { epochs: 4, ..TRAIN };
    let tmp = tempfile::tempdir().unwrap();
    let (whole, cut) = (tmp.path().join("whole"), tmp.path().join("cut"));
    let mut uninterrupted = model(Preset::Paper, &data, 1);
    uninterrupted
        .train_into(
            &whole,
            &data,
            train,
            false,
            &BTreeMap::new(),
            |epoch, step, _, _| {
                if epoch == 2 && step == 0 {
                    copy_folder(&whole, &cut);
                }
            },
        )
        .unwrap();
    let mut again = model(Preset::Paper, &data, 99);
    let (epochs, resumed) = again
        .train_into(
            &cut,
            &data,
            train,
            true,
            &BTreeMap::new(),
            |epoch, _, _, _| assert!(epoch >= 2, "epoch {epoch} trained again"),
        )
        .unwrap();
    assert_eq!((epochs.len(), resumed), (4, 2));
    assert_eq!(
        std::fs::read(cut.join("model.safetensors")).unwrap(),
        std::fs::read(whole.join("model.safetensors")).unwrap()
    );
    // Other settings are refused, naming the file.
    let mut other = model(Preset::Paper, &data, 1);
    let err = other
        .train_into(
            &cut,
            &data,
            PolicyTrainConfig { lr: 5e-3, ..train },
            true,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("train_state.json"), "{err}");
}

#[test]
fn loading_checks_the_policy_type_the_vocabulary_and_the_folder() {
    let data = samples(&encoder());
    let dir = tempfile::tempdir().unwrap();
    let mut m = model(Preset::McrParity, &data, 1);
    m.train_into(
        dir.path(),
        &data,
        PolicyTrainConfig { epochs: 1, ..TRAIN },
        false,
        &BTreeMap::new(),
        |_, _, _, _| {},
    )
    .unwrap();
    let loaded = PolicyModel::load(dir.path(), PolicyKind::One(SubgoalKind::Pickup)).unwrap();
    assert_eq!(loaded.config(), m.config());
    // Another type's folder name is looked for in the manifest.
    let err = PolicyModel::load(dir.path(), PolicyKind::One(SubgoalKind::Heat))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("subgoal-heat") && err.contains("subgoal-pickup"),
        "{err}"
    );
    // A vocabulary that is not the one trained with.
    Vocab::build(["another text entirely"], 1)
        .save(&dir.path().join("vocab.json"))
        .unwrap();
    let err = PolicyModel::load(dir.path(), PolicyKind::One(SubgoalKind::Pickup))
        .unwrap_err()
        .to_string();
    assert!(err.contains("vocabulary"), "{err}");
    // A folder with no policy.
    let empty = tempfile::tempdir().unwrap();
    let err = PolicyModel::load(empty.path(), PolicyKind::One(SubgoalKind::Pickup)).unwrap_err();
    assert!(
        matches!(err, PolicyError::Mismatch { .. }) && err.to_string().contains("vocab.json"),
        "{err}"
    );
}

#[test]
fn runs_of_the_wrong_shape_are_refused_naming_the_run() {
    let data = samples(&encoder());
    let mut bad = (*data[0].run).clone();
    bad.features[0].pop();
    let sample = PolicySample {
        run: Arc::new(bad),
        instruction: data[0].instruction.clone(),
    };
    let dir = tempfile::tempdir().unwrap();
    let err = model(Preset::Paper, &data, 1)
        .train_into(
            dir.path(),
            &[sample],
            TRAIN,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("traj-0") && err.contains("features"), "{err}");
    let err = model(Preset::Paper, &data, 1)
        .train_into(
            dir.path(),
            &[],
            TRAIN,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("no training samples"), "{err}");
}

#[test]
fn the_presets_build_the_streams_they_name() {
    let data = samples(&encoder());
    let names = |preset| {
        let m = model(preset, &data, 1);
        let mut names: Vec<String> = m.varmap.data().lock().unwrap().keys().cloned().collect();
        names.sort();
        names
    };
    let paper = names(Preset::Paper);
    let parity = names(Preset::McrParity);
    assert!(
        paper.iter().any(|n| n.starts_with("action.cell"))
            && paper.iter().any(|n| n.starts_with("class.cell"))
    );
    assert!(!paper.iter().any(|n| n.starts_with("stream.")));
    assert!(
        parity.iter().any(|n| n.starts_with("stream.cell"))
            && !parity.iter().any(|n| n.starts_with("class."))
    );
    assert!(paper.len() > parity.len());
}

/// The step `LearnedPolicy` reads from a step's logits: the best action, and the best class
/// but background.
fn read_step(model: &PolicyModel, out: &StepOutput) -> (usize, PolicyStep) {
    let action = out.action.argmax(D::Minus1).unwrap().squeeze(0).unwrap();
    let action = action.to_scalar::<u32>().unwrap() as usize;
    let class = out
        .class
        .squeeze(0)
        .unwrap()
        .narrow(0, 1, hacr_types::N_OBJECT_CLASSES - 1)
        .unwrap();
    let class = class.argmax(D::Minus1).unwrap().to_scalar::<u32>().unwrap() as usize + 1;
    let step = PolicyStep {
        action: model.config().kind.actions()[action],
        class: ObjectClass::from_index(class).unwrap(),
    };
    (action, step)
}

#[test]
fn a_learned_policy_acts_on_detached_weights_as_the_varmap_network_scores() {
    let encoder = Arc::new(encoder());
    let data = samples(&encoder);
    let instruction = "open the fridge take out the egg and close it";
    let frames = [frame(10), frame(50), frame(90), frame(130)];
    for preset in [Preset::Paper, Preset::McrParity] {
        let m = model(preset, &data, 5);
        let detached = PolicyNet::detached(m.config(), &m.varmap).unwrap();
        let ids = m.vocab.encode(instruction);
        let tokens = TokenBatch::new(&[ids.as_slice()], 0, &Device::Cpu).unwrap();
        let (mut tracked, mut plain) = (
            m.net.start(&tokens).unwrap(),
            detached.start(&tokens).unwrap(),
        );
        let mut previous = m.config().kind.start_index();
        let mut want = Vec::new();
        for f in &frames {
            let (channels, cells) = (m.config().channels, m.config().cells);
            let features = encoder
                .encode(&[f], ChannelShuffle::IDENTITY)
                .unwrap()
                .reshape((1, channels, cells))
                .unwrap();
            let prev = Tensor::new(&[previous as u32], &Device::Cpu).unwrap();
            let none = Tensor::new(&[0u32], &Device::Cpu).unwrap();
            let varmap_out = m
                .net
                .step(&mut tracked, &features, &prev, (&none, &none), None)
                .unwrap();
            let detached_out = detached
                .step(&mut plain, &features, &prev, (&none, &none), None)
                .unwrap();
            for (name, a, b) in [
                ("action", &varmap_out.action, &detached_out.action),
                ("class", &varmap_out.class, &detached_out.class),
            ] {
                let values = |t: &Tensor| t.to_vec2::<f32>().unwrap();
                assert_eq!(values(a), values(b), "{preset:?}: {name}");
                // Any op with a variable among its inputs records itself.
                assert!(a.track_op() && !b.track_op(), "{preset:?}: {name}");
            }
            let (action, step) = read_step(&m, &varmap_out);
            want.push(step);
            previous = action;
        }
        let mut policy = LearnedPolicy::new(Arc::new(m), Arc::clone(&encoder)).unwrap();
        policy.reset(Invocation::bare(instruction)).unwrap();
        let got: Vec<PolicyStep> = frames
            .iter()
            .map(|f| {
                let observation = Observation {
                    rgb: f.clone(),
                    failure: None,
                    instances: None,
                };
                policy.act(&observation).unwrap()
            })
            .collect();
        assert_eq!(got, want, "{preset:?}");
    }
}

#[test]
fn the_expert_replay_plays_its_steps_then_stops_and_starts_over_on_reset() {
    let steps = vec![
        PolicyStep {
            action: LowAction::Open,
            class: class("Microwave"),
        },
        PolicyStep {
            action: LowAction::Put,
            class: class("Microwave"),
        },
    ];
    let mut replay = ExpertReplay::new(steps.clone());
    let frames = vec![frame(0); 4];
    let played = act_out(&mut replay, "", &frames);
    assert_eq!(played[..2], steps[..]);
    assert_eq!(played[2].action, LowAction::Stop);
    assert_eq!(act_out(&mut replay, "", &frames)[..2], steps[..]);
}

#[test]
fn the_flat_policy_learns_navigation_with_interaction_and_other_kinds_refuse_navigation() {
    let data = samples(&encoder());
    // The egg run walks to the fridge first: two navigation actions, then its interactions.
    let mut walked = (*data[4].run).clone();
    let per_frame = walked.features[0].len() / (walked.actions.len() + 1);
    let first = walked.features[0][..per_frame].to_vec();
    for _ in 0..2 {
        walked.features[0].splice(0..0, first.iter().copied());
    }
    walked
        .actions
        .splice(0..0, [LowAction::MoveAhead, LowAction::RotateLeft]);
    walked.classes.splice(0..0, [ObjectClass::BACKGROUND; 2]);
    let sample = PolicySample {
        run: Arc::new(walked),
        instruction: data[4].instruction.clone(),
    };
    let dir = tempfile::tempdir().unwrap();
    // A subgoal policy has no navigation action to learn.
    let err = model(Preset::Paper, &data, 1)
        .train_into(
            dir.path(),
            std::slice::from_ref(&sample),
            TRAIN,
            false,
            &BTreeMap::new(),
            |_, _, _, _| {},
        )
        .unwrap_err()
        .to_string();
    assert!(err.contains("MoveAhead") && err.contains("Pickup"), "{err}");
    let vocab = Vocab::build([sample.instruction.as_str()], 1);
    let config = PolicyConfig::new(PolicyKind::Flat, Preset::Paper, Sizes::TINY, vocab.len(), 8);
    let mut flat = PolicyModel::untrained(&config, vocab, 1).unwrap();
    let samples = vec![sample.clone(); 4];
    flat.train_into(
        dir.path(),
        &samples,
        TRAIN,
        false,
        &BTreeMap::new(),
        |_, _, _, _| {},
    )
    .unwrap();
    let mut policy = LearnedPolicy::new(Arc::new(flat), Arc::new(encoder())).unwrap();
    let frames: Vec<RgbFrame> = [10u8, 10, 10, 50, 90, 130]
        .iter()
        .map(|&s| frame(s))
        .collect();
    let acted: Vec<LowAction> = act_out(&mut policy, &sample.instruction, &frames)
        .iter()
        .map(|s| s.action)
        .collect();
    assert_eq!(
        acted,
        [
            LowAction::MoveAhead,
            LowAction::RotateLeft,
            LowAction::Open,
            LowAction::Pickup,
            LowAction::Close,
            LowAction::Stop
        ]
    );
    // Its checkpoint is not a subgoal policy's.
    let err = PolicyModel::load(dir.path(), PolicyKind::One(SubgoalKind::Pickup))
        .unwrap_err()
        .to_string();
    assert!(err.contains("subgoal-flat"), "{err}");
}
