//! The interaction policies' samples, the subgoal evaluation and the run's loading checks.

use hacr_alfred::Reading;
use hacr_episodes::perturb::{perturbed_case, Start};
use hacr_episodes::policies::{
    eval_subgoals, expert_policy, flat_samples, policy_samples, subgoal_cases, Masking, Miss,
    SubgoalEnd, SubgoalEvalOptions,
};
use hacr_episodes::policy_jobs::{train_subgoals, EncoderRecord, RunPolicies, SubgoalTraining};
use hacr_episodes::{Silent, Source};
use hacr_interaction_policies::{
    PolicyConfig, PolicyKind, PolicyTrainConfig, Preset, RunFrames, Sizes,
};
use hacr_mask_rcnn_adapter::OracleMasker;
use hacr_types::{LowAction, ObjectClass, SubgoalKind};
use hacr_vision::{Backbone, EncoderConfig, VisualEncoder};

use crate::replica_source;

fn encoder() -> Backbone {
    Backbone::Compact(VisualEncoder::untrained(EncoderConfig::default(), 1).unwrap())
}

#[test]
fn every_run_gives_a_frame_per_action_and_the_stop_frame_and_one_sample_per_annotation() {
    let source = Source::procedural(1);
    let episodes: Vec<usize> = (0..12).collect();
    let kinds = SubgoalKind::INTERACTIONS.to_vec();
    let built = policy_samples(
        &source,
        &episodes,
        &kinds,
        Reading::Subtasks,
        &encoder(),
        2,
        1,
        Start::Expert,
        &Silent,
    )
    .unwrap();
    assert!(built.runs > 12, "{} runs", built.runs);
    let frame = 64 * 49;
    let mut samples = 0;
    for (kind, list) in &built.samples {
        for s in list {
            assert_eq!(s.run.kind, *kind);
            assert_eq!(s.run.features.len(), 2);
            assert_eq!(s.run.features[0].len(), (s.run.actions.len() + 1) * frame);
            // Copy 1 is the same frames with the channels shuffled: other values.
            assert_ne!(s.run.features[0], s.run.features[1]);
            assert!(s.run.actions.iter().all(|a| !a.is_navigation()));
            assert!(!s.instruction.is_empty());
        }
        samples += list.len();
    }
    // Every kept run has one sample per annotation of template language.
    assert_eq!(samples, built.runs * hacr_episodes::PROCEDURAL_ANNOTATIONS);
    assert_eq!(
        built.frames,
        built
            .samples
            .values()
            .flatten()
            .map(|s| s.run.actions.len() + 1)
            .sum::<usize>()
            / hacr_episodes::PROCEDURAL_ANNOTATIONS
    );
    // Heat runs are the longest (open, put, close, on, off, open, pick up, close).
    if let Some(heat) = built.samples.get(&SubgoalKind::Heat) {
        assert!(
            heat.iter().all(|s| s.run.actions.len() >= 5),
            "{:?}",
            heat[0].run.actions
        );
    }
    // The object in hand: a Cool, Heat or Clean run starts holding what it puts in and picks
    // back; a Pickup run starts empty-handed.
    let mut changers = 0;
    for (kind, list) in &built.samples {
        for s in list {
            let run = &s.run;
            match kind {
                SubgoalKind::Cool | SubgoalKind::Heat | SubgoalKind::Clean => {
                    let pick = run.actions.iter().rposition(|a| *a == LowAction::Pickup);
                    let picked = pick.map(|p| run.classes[p]);
                    assert_eq!(picked, Some(run.held), "{} {:?}", run.key, run.actions);
                    changers += 1;
                }
                SubgoalKind::Pickup => assert_eq!(run.held, ObjectClass::BACKGROUND),
                _ => {}
            }
        }
    }
    assert!(changers > 0, "no Cool, Heat or Clean run in the episodes");
    // The plan's object: the target of the first interaction after the subtask's GotoLocation,
    // so a run that opens a subtask names it at its first action; the cases the evaluation
    // runs give each subgoal the same object as its training run.
    let runs: Vec<&RunFrames> = built.samples.values().flatten().map(|s| &*s.run).collect();
    assert!(runs.iter().all(|r| r.object != ObjectClass::BACKGROUND));
    let opening = runs.iter().filter(|r| r.object == r.classes[0]).count();
    assert!(
        opening * 10 >= runs.len() * 9,
        "{opening} of {}",
        runs.len()
    );
    let mut matched = 0;
    for k in 0..3 {
        for case in subgoal_cases(&source, k, &kinds).unwrap() {
            let run = runs
                .iter()
                .find(|r| r.key == case.key && r.subgoal == case.subgoal);
            if let Some(run) = run {
                assert_eq!(case.object, run.object, "{} {}", case.key, case.subgoal);
                matched += 1;
            }
        }
    }
    assert!(matched > 3, "{matched} cases matched a run");
    // Only the asked types are built.
    let pickups = policy_samples(
        &source,
        &episodes,
        &[SubgoalKind::Pickup],
        Reading::Subtasks,
        &encoder(),
        1,
        1,
        Start::Expert,
        &Silent,
    )
    .unwrap();
    assert_eq!(
        pickups.samples.keys().copied().collect::<Vec<_>>(),
        [SubgoalKind::Pickup]
    );
    assert_eq!(
        pickups.samples[&SubgoalKind::Pickup].len(),
        built.samples[&SubgoalKind::Pickup].len()
    );
}

/// The expert's own runs of `episodes` under `options`, with the subgoals' own instances.
fn expert_with_targets(
    source: &Source,
    episodes: &[usize],
    options: &SubgoalEvalOptions,
) -> hacr_episodes::policies::SubgoalReport {
    let targets = Masking::<OracleMasker>::Target;
    eval_subgoals(
        source,
        episodes,
        options,
        &expert_policy,
        &targets,
        "test",
        &Silent,
    )
    .unwrap()
}

#[test]
fn the_experts_own_runs_meet_every_condition_and_the_conditions_do_not_hold_at_the_start() {
    let source = replica_source("train");
    let kinds = SubgoalKind::INTERACTIONS.to_vec();
    let mut cases = 0;
    for k in 0..source.count().unwrap() {
        for case in subgoal_cases(&source, k, &kinds).unwrap() {
            let condition = case.condition.clone().unwrap();
            assert!(
                !condition.holds(&case.start),
                "{} subgoal {} holds before it starts",
                case.key,
                case.subgoal
            );
            cases += 1;
        }
    }
    assert!(cases > 10);
    let episodes: Vec<usize> = (0..source.count().unwrap()).collect();
    let options = SubgoalEvalOptions {
        kinds: kinds.clone(),
        max_failures: 10,
        annotations: None,
        reading: Reading::Subtasks,
        start: Start::Expert,
    };
    // With the subgoal's own instances the expert meets every condition at its own length.
    let report = expert_with_targets(&source, &episodes, &options);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    let misses: Vec<_> = report.outcomes.iter().filter(|o| !o.success()).collect();
    assert!(misses.is_empty(), "{misses:?}");
    assert!(report
        .outcomes
        .iter()
        .all(|o| o.path_weight() == 1.0 && o.end == SubgoalEnd::ConditionMet));
    assert_eq!(report.mean_sr, 1.0);
    let json = report.to_json();
    assert_eq!(json["per_type"]["Pickup"]["sr"], 1.0);
    assert!(json["per_type"]["Pickup"]["evals"].as_u64().unwrap() > 0);
    // With the oracle's largest instance, a second object of the class is sometimes taken
    // (the second SoapBar of a pick-two task): such misses are named as another object.
    let oracle = eval_subgoals(
        &source,
        &episodes,
        &options,
        &expert_policy,
        &Masking::Masker(OracleMasker),
        "oracle",
        &Silent,
    )
    .unwrap();
    assert_eq!(oracle.outcomes.len(), report.outcomes.len());
    for miss in oracle.outcomes.iter().filter(|o| !o.success()) {
        assert_eq!(miss.miss, Some(Miss::OtherObject), "{miss:?}");
    }
    assert!(oracle.mean_sr >= 0.8, "{}", oracle.mean_sr);
}

#[test]
fn perturbed_starts_are_seeded_leave_the_experts_pose_and_the_expert_finishes_from_each() {
    let source = replica_source("train");
    let kinds = SubgoalKind::INTERACTIONS.to_vec();
    let (mut drawn, mut refused, mut moved_on) = (0, 0, 0);
    let mut differs = false;
    for k in 0..source.count().unwrap() {
        for case in subgoal_cases(&source, k, &kinds).unwrap() {
            let (a, b) = (perturbed_case(&case, 1), perturbed_case(&case, 1));
            match (&a, &b) {
                (Ok(a), Ok(b)) => {
                    assert_eq!(
                        a.start.agent.pose, b.start.agent.pose,
                        "one seed, one start"
                    );
                    assert_eq!(a.expert, b.expert);
                    assert_ne!(a.start.agent.pose, case.start.agent.pose);
                    // Moves first, then the expert's own interactions unchanged.
                    let moves = a.expert.len() - case.expert.len();
                    assert_eq!(a.expert[moves..], case.expert[..]);
                    assert!(a.expert[..moves].iter().all(|(s, t)| {
                        s.action.is_navigation()
                            && s.class == ObjectClass::BACKGROUND
                            && t.is_none()
                    }));
                    moved_on += usize::from(moves > 0);
                    drawn += 1;
                    if let Ok(c) = perturbed_case(&case, 2) {
                        differs |= c.start.agent.pose != a.start.agent.pose;
                    }
                }
                (Err(x), Err(y)) => {
                    assert_eq!(x, y);
                    refused += 1;
                }
                _ => panic!("one seed gave a start and a refusal"),
            }
        }
    }
    assert!(
        drawn > 10 && moved_on > 0 && differs,
        "{drawn} {moved_on} {differs}"
    );
    // The expert's steps from every perturbed start meet the condition; refused starts are
    // counted apart, never dropped.
    let episodes: Vec<usize> = (0..source.count().unwrap()).collect();
    let options = SubgoalEvalOptions {
        kinds,
        max_failures: 10,
        annotations: Some(1),
        reading: Reading::Subtasks,
        start: Start::Perturbed { seed: 1 },
    };
    let report = expert_with_targets(&source, &episodes, &options);
    assert_eq!(report.outcomes.len(), drawn);
    assert!(
        report.outcomes.iter().all(|o| o.success()),
        "{:?}",
        report.outcomes
    );
    let apart = report
        .not_evaluated
        .iter()
        .filter(|n| n.reason.starts_with("the perturbed start is refused"))
        .count();
    assert_eq!(apart, refused);
    assert_eq!(
        "perturbed:7".parse::<Start>().unwrap(),
        Start::Perturbed { seed: 7 }
    );
    assert!("sideways".parse::<Start>().is_err());
}

#[test]
fn runs_from_perturbed_starts_move_before_they_act_and_train_only_a_policy_that_moves() {
    let source = Source::procedural(1);
    let episodes: Vec<usize> = (0..6).collect();
    let kinds = [SubgoalKind::Pickup, SubgoalKind::Put];
    let built = policy_samples(
        &source,
        &episodes,
        &kinds,
        Reading::Subtasks,
        &encoder(),
        1,
        1,
        Start::Perturbed { seed: 1 },
        &Silent,
    )
    .unwrap();
    let runs: Vec<_> = built.samples.values().flatten().map(|s| &s.run).collect();
    assert!(!runs.is_empty());
    assert!(runs
        .iter()
        .any(|r| r.actions.iter().any(|a| a.is_navigation())));
    for r in &runs {
        assert_eq!(r.features[0].len(), (r.actions.len() + 1) * 64 * 49);
        for (a, c) in r.actions.iter().zip(&r.classes) {
            assert_eq!(
                a.is_navigation(),
                *c == ObjectClass::BACKGROUND,
                "{:?}",
                r.actions
            );
        }
    }
    let config = |moves| {
        PolicyConfig::new(
            PolicyKind::One(SubgoalKind::Pickup),
            Preset::Paper,
            Sizes::TINY,
            10,
            64,
        )
        .with_moves(moves)
    };
    let moving = runs
        .iter()
        .find(|r| r.actions.iter().any(|a| a.is_navigation()))
        .unwrap();
    let refused = moving.check(&config(false)).unwrap_err().to_string();
    assert!(refused.contains("without moves"), "{refused}");
    moving.check(&config(true)).unwrap();
}

fn tiny_training(kinds: Vec<PolicyKind>, seed: u64) -> SubgoalTraining {
    SubgoalTraining {
        kinds,
        preset: Preset::McrParity,
        sizes: Sizes::TINY,
        train: PolicyTrainConfig {
            epochs: 1,
            batch: 8,
            lr: 1e-3,
            seed: 1,
        },
        episodes: (0..6).collect(),
        copies: 1,
        encoder: EncoderRecord::Untrained { seed },
        reading: Reading::Subtasks,
        memory: false,
        plan_object: false,
        perturbed: false,
        resume: false,
        snapshots: None,
    }
}

#[test]
fn a_run_trains_its_policies_and_an_evaluation_refuses_missing_ones_and_other_encoders() {
    let source = Source::procedural(1);
    let run = tempfile::tempdir().unwrap();
    let report = train_subgoals(
        &source,
        run.path(),
        &tiny_training(vec![PolicyKind::One(SubgoalKind::Pickup)], 1),
        &Silent,
    )
    .unwrap();
    assert_eq!(report.trained.len(), 1);
    assert!(run.path().join("subgoal-pickup/manifest.json").is_file());
    let loaded = RunPolicies::load(run.path(), &[SubgoalKind::Pickup], false, None).unwrap();
    assert_eq!(loaded.record, EncoderRecord::Untrained { seed: 1 });
    // A learned policy runs through the evaluation (whatever its score after one epoch).
    let options = SubgoalEvalOptions {
        kinds: vec![SubgoalKind::Pickup],
        max_failures: 10,
        annotations: Some(1),
        reading: Reading::Subtasks,
        start: Start::Expert,
    };
    let factory = loaded.factory();
    let scored = eval_subgoals(
        &source,
        &[0, 1, 2],
        &options,
        &factory,
        &Masking::<OracleMasker>::Target,
        "target",
        &Silent,
    )
    .unwrap();
    assert!(scored.per_type["Pickup"].evals > 0);
    assert!(scored.outcomes.iter().all(|o| o.steps <= 20));
    // Episodes without the type asked for.
    let err = eval_subgoals(
        &source,
        &[],
        &options,
        &factory,
        &Masking::<OracleMasker>::Target,
        "target",
        &Silent,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("hold no Pickup subgoal"), "{err}");
    // A policy that was never trained.
    let err = RunPolicies::load(run.path(), &[SubgoalKind::Heat], false, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("subgoal-heat") && err.contains("train-subgoal heat"),
        "{err}"
    );
    // Policies of one run trained on different encoders.
    train_subgoals(
        &source,
        run.path(),
        &tiny_training(vec![PolicyKind::One(SubgoalKind::Put)], 2),
        &Silent,
    )
    .unwrap();
    let err = RunPolicies::load(
        run.path(),
        &[SubgoalKind::Pickup, SubgoalKind::Put],
        false,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("subgoal-put") && err.contains("seed 2") && err.contains("seed 1"),
        "{err}"
    );
    let err = RunPolicies::load(
        run.path(),
        &[SubgoalKind::Pickup],
        false,
        Some(&EncoderRecord::Untrained { seed: 5 }),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("seed 5"), "{err}");
    // No episodes, so no runs of the type: a clear error, not an empty policy.
    let options = SubgoalTraining {
        episodes: Vec::new(),
        ..tiny_training(vec![PolicyKind::One(SubgoalKind::Slice)], 1)
    };
    let err = train_subgoals(&source, run.path(), &options, &Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no Slice runs"), "{err}");
}

#[test]
fn the_flat_baseline_trains_on_whole_episodes_with_every_instruction_and_loads_checked() {
    let source = Source::procedural(1);
    let episodes: Vec<usize> = (0..4).collect();
    let built = flat_samples(&source, &episodes, &encoder(), 1, 1, &Silent).unwrap();
    // One run per episode the expert solves, every annotation a sample of it.
    assert_eq!(built.runs + built.left_out.len(), 4);
    let samples = &built.samples[&SubgoalKind::Goto];
    let per_run = source.descriptions(0).unwrap().len();
    assert_eq!(samples.len(), built.runs * per_run);
    let first = &samples[0];
    assert!(first.run.actions.iter().any(|a| a.is_navigation()));
    assert!(first.run.actions.iter().any(|a| !a.is_navigation()));
    assert_eq!(
        first.run.features[0].len(),
        (first.run.actions.len() + 1) * 64 * 49
    );
    // The text holds the goal and every step's instruction.
    let description = &source.descriptions(0).unwrap()[0];
    assert!(first.instruction.contains(description.goal.trim()));
    for step in &description.instructions {
        assert!(first.instruction.contains(step.trim()), "{step}");
    }
    let run = tempfile::tempdir().unwrap();
    let report = train_subgoals(
        &source,
        run.path(),
        &tiny_training(vec![PolicyKind::Flat], 1),
        &Silent,
    )
    .unwrap();
    assert_eq!(report.trained.len(), 1);
    assert!(run.path().join("subgoal-flat/manifest.json").is_file());
    let (model, _, record) = RunPolicies::load_flat(run.path(), None).unwrap();
    assert_eq!(record, EncoderRecord::Untrained { seed: 1 });
    assert_eq!(model.config().kind, PolicyKind::Flat);
    let err = RunPolicies::load_flat(run.path(), Some(&EncoderRecord::Untrained { seed: 3 }))
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(err.contains("seed 3"), "{err}");
    // A run without one names the command that trains it.
    let empty = tempfile::tempdir().unwrap();
    let err = RunPolicies::load_flat(empty.path(), None)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(err.contains("train-subgoal flat"), "{err}");
}

#[test]
fn policies_read_their_reading_and_a_run_of_mixed_readings_is_refused() {
    let source = Source::procedural(1);
    let episodes: Vec<usize> = (0..4).collect();
    let kinds = [SubgoalKind::Pickup];
    let blank = policy_samples(
        &source,
        &episodes,
        &kinds,
        Reading::Blank,
        &encoder(),
        1,
        1,
        Start::Expert,
        &Silent,
    )
    .unwrap();
    let samples = &blank.samples[&SubgoalKind::Pickup];
    assert!(!samples.is_empty());
    assert!(samples
        .iter()
        .all(|s| s.instruction == hacr_alfred::BLANK_TEXT));
    // The master-only readings leave the policies their own instruction.
    let own = |reading| {
        policy_samples(
            &source,
            &episodes,
            &kinds,
            reading,
            &encoder(),
            1,
            1,
            Start::Expert,
            &Silent,
        )
        .unwrap()
        .samples[&SubgoalKind::Pickup]
            .iter()
            .map(|s| s.instruction.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(own(Reading::NavigationOnly), own(Reading::Subtasks));
    assert_ne!(own(Reading::GoalOnly), own(Reading::Subtasks));
    // Each policy records its reading; one run of two readings is refused, naming the flag.
    let run = tempfile::tempdir().unwrap();
    let mut goal_only = tiny_training(vec![PolicyKind::One(SubgoalKind::Pickup)], 1);
    goal_only.reading = Reading::GoalOnly;
    train_subgoals(&source, run.path(), &goal_only, &Silent).unwrap();
    let put = tiny_training(vec![PolicyKind::One(SubgoalKind::Put)], 1);
    train_subgoals(&source, run.path(), &put, &Silent).unwrap();
    let pickup = RunPolicies::load(run.path(), &[SubgoalKind::Pickup], false, None).unwrap();
    assert_eq!(pickup.reading, Reading::GoalOnly);
    let err = RunPolicies::load(
        run.path(),
        &[SubgoalKind::Pickup, SubgoalKind::Put],
        false,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("goal-only") && err.contains("subtasks") && err.contains("--reading"),
        "{err}"
    );
}

#[test]
fn encoder_records_match_on_their_weights_not_their_path() {
    let at = |dir: &str, hash: &str| EncoderRecord::Compact {
        dir: dir.into(),
        hash: hash.into(),
    };
    // A copied run names its encoder by the old path: the same weights all the same.
    assert!(at("runs/a/encoder", "00ff").same_weights(&at("runs/b/encoder", "00ff")));
    assert!(!at("runs/a/encoder", "00ff").same_weights(&at("runs/a/encoder", "0100")));
    assert!(
        !EncoderRecord::Untrained { seed: 1 }.same_weights(&EncoderRecord::Untrained { seed: 2 })
    );
    assert!(!EncoderRecord::Blank { channels: 8 }.same_weights(&at("runs/a/encoder", "00ff")));
    assert!(
        EncoderRecord::Blank { channels: 8 }.same_weights(&EncoderRecord::Blank { channels: 8 })
    );
}
