//! The orchestrator's integration tests, on procedural episodes (no data needed): oracles solve
//! episodes, every episode is counted with one end reason, runs replay exactly, a killed
//! evaluation resumes to the records of an uninterrupted one, shards merge into one run's, and
//! bad runs and plans give clear errors or counted reasons.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use hacr_alfred::Reading;
use hacr_episodes::{Silent, Source};
use hacr_interaction_policies::{PolicyConfig, PolicyKind, PolicyModel, Sizes};
use hacr_language::Vocab;
use hacr_master_policy::{NavConfig, NavModel, NavPreset, NavSizes};
use hacr_orchestrator::{
    check_plan, constrained_plan, eval_items, load_levels, merge_episodes, run_episode, run_eval,
    AgentConfig, EndReason, EpisodeTruth, EvalJob, EvalOutcome, LevelRuns, Levels, Oracles,
    OrchestratorError, Preset,
};
use hacr_types::SubgoalKind;
use hacr_vision::{Backbone, EncoderConfig, VisualEncoder};

const SERIES: u64 = 31;

fn oracle_levels() -> Levels {
    Levels {
        pcc: None,
        oem: None,
        master: None,
        policies: BTreeMap::new(),
        encoder: None,
        masker: None,
        flat: None,
        master_reading: Reading::Subtasks,
        policy_reading: Reading::Subtasks,
    }
}

fn config(oracles: &str) -> AgentConfig {
    let mut c = AgentConfig::preset(Preset::Paper);
    c.oracles = Oracles::parse(oracles).unwrap();
    c.budget.max_steps = 300;
    c
}

fn job<'a>(
    source: &'a Source,
    levels: &'a Levels,
    config: &'a AgentConfig,
    file: &Path,
    episodes: usize,
    shard: Option<(usize, usize)>,
) -> EvalJob<'a> {
    let all: Vec<usize> = (0..episodes).collect();
    EvalJob {
        source,
        items: eval_items(source, &all, shard).unwrap(),
        expected: eval_items(source, &all, None).unwrap().len(),
        levels,
        config,
        episodes_file: file.to_path_buf(),
        resume: false,
        workers: 2,
    }
}

fn json(outcome: &EvalOutcome) -> String {
    serde_json::to_string(&outcome.report.to_json()).unwrap()
}

#[test]
fn every_oracle_solves_most_procedural_episodes_and_every_episode_counts() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let outcome = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("e.jsonl"),
            6,
            None,
        ),
        &Silent,
    )
    .unwrap();
    assert_eq!(
        outcome.records.len(),
        18,
        "three annotations of six episodes"
    );
    assert_eq!(outcome.report.overall.episodes, 18);
    let ends: usize = outcome.report.end_reasons.values().sum();
    assert_eq!(ends, 18, "one end reason per episode");
    assert!(
        outcome.report.overall.sr >= 0.8,
        "the oracles' SR is {}",
        outcome.report.overall.sr
    );
    for r in outcome.records.iter().filter(|r| r.success()) {
        assert_eq!(r.plan, r.plan_truth);
        assert!(r.invocations.iter().all(|i| i.condition_met == Some(true)));
        assert_eq!(r.satisfied, r.total);
        // The agent's own record of what it carries: a Pickup starts empty-handed, a Put, Cool,
        // Heat or Clean holding something.
        for i in &r.invocations {
            let carrying = matches!(
                i.kind.as_str(),
                "PutObject" | "CoolObject" | "HeatObject" | "CleanObject"
            );
            if carrying || i.kind == "PickupObject" {
                assert_eq!(i.held.is_some(), carrying, "{i:?} in {}", r.key);
            }
            // The OEM's oracle gives every subtask its object, and the policy is told it.
            assert!(i.object.is_some(), "{i:?} in {}", r.key);
        }
    }
}

#[test]
fn the_maskers_misses_are_counted_per_end_reason_against_the_simulators_instances() {
    use hacr_mask_rcnn_adapter::segmenter::SegmenterConfig;
    use hacr_mask_rcnn_adapter::{AnyMasker, LearnedMasker, OracleMasker};
    let source = Source::procedural(SERIES);
    // An untrained master asks for MANIPULATE where the object may not show.
    let mut config = config("pcc,oem,interactions");
    config.budget.max_steps = 60;
    let mut totals = Vec::new();
    for masker in [
        AnyMasker::Oracle(OracleMasker),
        AnyMasker::Learned(Box::new(
            LearnedMasker::untrained(SegmenterConfig::default(), 3).unwrap(),
        )),
    ] {
        let levels = Levels {
            masker: Some(masker),
            ..untrained_levels()
        };
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("m.jsonl");
        let outcome = run_eval(&job(&source, &levels, &config, &file, 4, None), &Silent).unwrap();
        let rows = &outcome.report.mask_misses;
        let all = &rows["all"];
        assert_eq!(all.episodes, outcome.records.len());
        let by_reason: usize = rows
            .iter()
            .filter(|(k, _)| *k != "all")
            .map(|(_, r)| r.episodes)
            .sum();
        assert_eq!(by_reason, all.episodes);
        let summed: usize = outcome
            .records
            .iter()
            .map(|r| r.mask_misses.gate_false_negative)
            .sum();
        assert_eq!(all.events.gate_false_negative, summed);
        // Instances of another class are some of the wrong ones.
        assert!(all.events.other_class <= all.events.wrong_instance);
        assert!(outcome.report.summary().contains("gate false negative"));
        totals.push(all.events);
        gate_threshold_from(&file, &outcome.records, config.gate_min_score);
    }
    // The simulator's own instances agree with themselves at every gate; an untrained masker
    // does not.
    let (oracle, untrained) = (totals[0], totals[1]);
    assert_eq!(
        (oracle.gate_false_positive, oracle.gate_false_negative),
        (0, 0)
    );
    assert!(
        untrained.gate_false_positive + untrained.gate_false_negative > 0,
        "{untrained:?}"
    );
}

/// The gate's threshold chosen on the episodes `file` holds: its gate events say at the run's
/// threshold `min` what the records' counts say, and the file is refused as the calibration of
/// its own split.
fn gate_threshold_from(file: &Path, records: &[hacr_orchestrator::EpisodeRecord], min: f32) {
    use hacr_orchestrator::{gate_passes, meta_file, GateThreshold};
    let events: Vec<_> = records.iter().flat_map(|r| r.gate_scores.clone()).collect();
    let learned = records.iter().any(|r| !r.gate_scores.is_empty());
    let counted: usize = records
        .iter()
        .map(|r| r.mask_misses.gate_false_positive)
        .sum();
    let passed_absent = events
        .iter()
        .filter(|e| gate_passes(e.presence, min) && !e.shows)
        .count();
    assert_eq!(passed_absent, counted);
    let threshold = GateThreshold::Calibrated(file.to_path_buf());
    // The calibration of the very series scored is refused.
    let refused = threshold
        .resolve(&Source::procedural(SERIES).name())
        .unwrap_err()
        .to_string();
    assert!(refused.contains("being scored"), "{refused}");
    if !learned {
        return;
    }
    let meta = meta_file(file);
    let text = std::fs::read_to_string(&meta).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["split"] = "train".into();
    std::fs::write(&meta, value.to_string()).unwrap();
    let refused = threshold.resolve("train").unwrap_err().to_string();
    assert!(refused.contains("train"), "{refused}");
    let (min, calibration) = threshold.resolve("valid_seen").unwrap();
    let calibration = calibration.unwrap();
    assert_eq!(
        (calibration.events, calibration.threshold),
        (events.len(), min)
    );
    // It turns back no more of the gates where the object shows than the recall allows, and
    // passes no more where it does not than any candidate passing would.
    let shown = events.iter().filter(|e| e.shows).count();
    let allowed = ((1.0 - hacr_orchestrator::GATE_RECALL) * shown as f64).floor() as usize;
    assert!(calibration.false_negative <= allowed.max(calibration.at_zero.1));
    assert!(calibration.false_positive <= calibration.at_zero.0);
    // A file written before gates recorded a presence score is refused, not read as none.
    let episodes = std::fs::read_to_string(file).unwrap();
    std::fs::write(file, episodes.replace("\"presence\"", "\"score\"")).unwrap();
    let refused = threshold.resolve("valid_seen").unwrap_err().to_string();
    assert!(refused.contains("presence score"), "{refused}");
}

#[test]
fn an_episode_replays_exactly_and_a_missing_annotation_is_an_internal_end() {
    let source = Source::procedural(SERIES);
    let truth = EpisodeTruth::of(&source, 2).unwrap();
    let (levels, config) = (oracle_levels(), config("all"));
    let first = run_episode(&levels, &config, &truth, 1);
    let again = run_episode(&levels, &config, &truth, 1);
    assert_eq!(first, again);
    let missing = run_episode(&levels, &config, &truth, 99);
    assert_eq!(missing.end, EndReason::Internal);
    assert!(
        missing
            .message
            .as_deref()
            .unwrap()
            .contains("annotation 99"),
        "{:?}",
        missing.message
    );
}

#[test]
fn a_plan_that_breaks_the_grammar_ends_as_invalid_plan() {
    let source = Source::procedural(SERIES);
    let mut truth = EpisodeTruth::of(&source, 0).unwrap();
    // Every instruction labelled as the first subgoal (a GotoLocation): Goto, Goto, ...
    for of in &mut truth.subgoal_of {
        for s in of.iter_mut() {
            *s = 0;
        }
    }
    let record = run_episode(&oracle_levels(), &config("all"), &truth, 0);
    assert_eq!(record.end, EndReason::InvalidPlan);
    assert!(record.message.unwrap().contains("followed by another"));
    assert_eq!(record.actions, 0);
}

#[test]
fn the_grammar_and_its_constrained_decoding() {
    use SubgoalKind::{Goto, Pickup, Put};
    assert!(check_plan(&[Goto, Pickup, Goto, Put]).is_ok());
    assert!(check_plan(&[Goto, Pickup, Put]).is_ok(), "a chain");
    assert!(check_plan(&[Pickup, Goto, Put]).is_err());
    assert!(check_plan(&[Goto, Goto, Put]).is_err());
    assert!(check_plan(&[Goto, Pickup, Goto]).is_err());
    assert!(check_plan(&[]).is_err());
    // Per instruction: [Goto, Pickup, Put, Cool, Heat, Clean, Slice, Toggle].
    let p = |goto: f32, pickup: f32, put: f32| vec![goto, pickup, put, 0.0, 0.0, 0.0, 0.0, 0.0];
    // The best labels (Goto, Goto, Put) break the grammar; the best grammatical plan
    // relabels the second instruction.
    let probabilities = vec![p(0.9, 0.1, 0.0), p(0.6, 0.4, 0.0), p(0.1, 0.0, 0.9)];
    assert_eq!(
        constrained_plan(&probabilities),
        Some(vec![Goto, Pickup, Put])
    );
    // A plan ending with GotoLocation is relabelled at its end.
    let probabilities = vec![p(0.9, 0.1, 0.0), p(0.1, 0.9, 0.0), p(0.7, 0.0, 0.3)];
    assert_eq!(
        constrained_plan(&probabilities),
        Some(vec![Goto, Pickup, Put])
    );
    assert_eq!(constrained_plan(&[p(1.0, 0.0, 0.0)]), None);
}

#[test]
fn a_killed_evaluation_resumes_to_the_records_of_an_uninterrupted_one() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.jsonl");
    let uninterrupted =
        run_eval(&job(&source, &levels, &config, &whole, 4, None), &Silent).unwrap();
    // What a kill leaves: some finished lines and a torn one.
    let killed = dir.path().join("killed.jsonl");
    let text = std::fs::read_to_string(&whole).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut partial: String = lines[..5].iter().map(|l| format!("{l}\n")).collect();
    partial.push_str(&lines[5][..lines[5].len() / 2]);
    std::fs::write(&killed, partial).unwrap();
    std::fs::copy(
        hacr_orchestrator::meta_file(&whole),
        hacr_orchestrator::meta_file(&killed),
    )
    .unwrap();
    let mut again = job(&source, &levels, &config, &killed, 4, None);
    let refused = run_eval(&again, &Silent).unwrap_err();
    assert!(refused.to_string().contains("--resume"), "{refused}");
    again.resume = true;
    let resumed = run_eval(&again, &Silent).unwrap();
    assert_eq!(resumed.records, uninterrupted.records);
    assert_eq!(json(&resumed), json(&uninterrupted));
    let lines = std::fs::read_to_string(&killed).unwrap().lines().count();
    assert_eq!(lines, 12, "every episode once in the file");
    // Resuming with other settings is refused, naming the metadata file.
    let mut other = config.clone();
    other.seed += 1;
    let mut differing = job(&source, &levels, &other, &killed, 4, None);
    differing.resume = true;
    let refused = run_eval(&differing, &Silent).unwrap_err();
    assert!(refused.to_string().contains("meta.json"), "{refused}");
}

#[test]
fn two_shards_merge_into_the_result_of_one_run() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let one = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("one.jsonl"),
            3,
            None,
        ),
        &Silent,
    )
    .unwrap();
    let files: Vec<_> = (0..2)
        .map(|k| {
            let f = dir.path().join(format!("shard-{k}.jsonl"));
            let shard = run_eval(
                &job(&source, &levels, &config, &f, 3, Some((k, 2))),
                &Silent,
            )
            .unwrap();
            assert!(shard.records.len() < one.records.len());
            f
        })
        .collect();
    let merged = merge_episodes(&files).unwrap();
    assert_eq!(merged.records, one.records);
    assert_eq!(json(&merged), json(&one));
    let missing = merge_episodes(&[dir.path().join("nothing.jsonl")]).unwrap_err();
    assert!(missing.to_string().contains("nothing.jsonl"), "{missing}");
}

fn vocab() -> Vocab {
    Vocab::build(
        [
            "go to the counter and pick up the apple",
            "turn around and walk to the fridge then put the apple in it",
        ],
        1,
    )
}

/// Untrained tiny levels: the learned path of every level but the language ones runs.
fn untrained_levels() -> Levels {
    let encoder = VisualEncoder::untrained(EncoderConfig::default(), 3).unwrap();
    let channels = EncoderConfig::default().channels;
    let nav = NavConfig::new(NavPreset::Paper, NavSizes::TINY, vocab().len(), channels);
    let master = NavModel::untrained(&nav, vocab(), 5).unwrap();
    let policies = SubgoalKind::INTERACTIONS
        .iter()
        .map(|&kind| {
            let c = PolicyConfig::new(
                PolicyKind::One(kind),
                hacr_interaction_policies::Preset::Paper,
                Sizes::TINY,
                vocab().len(),
                channels,
            );
            (
                kind,
                Arc::new(PolicyModel::untrained(&c, vocab(), 7).unwrap()),
            )
        })
        .collect();
    Levels {
        pcc: None,
        oem: None,
        master: Some(master),
        policies,
        encoder: Some(Arc::new(Backbone::Compact(encoder))),
        masker: None,
        flat: None,
        master_reading: Reading::Subtasks,
        policy_reading: Reading::Subtasks,
    }
}

#[test]
fn untrained_learned_levels_run_every_episode_to_a_counted_end_and_replay_exactly() {
    let source = Source::procedural(SERIES);
    let levels = untrained_levels();
    let mut config = config("pcc,oem,masks");
    config.budget.max_steps = 60;
    let dir = tempfile::tempdir().unwrap();
    let outcome = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("u.jsonl"),
            2,
            None,
        ),
        &Silent,
    )
    .unwrap();
    assert_eq!(outcome.records.len(), 6);
    for r in &outcome.records {
        assert_ne!(r.end, EndReason::Internal, "{:?}", r.message);
        assert!(r.steps > 0 && r.steps <= 60 + 2, "{} steps", r.steps);
    }
    let truth = EpisodeTruth::of(&source, 1).unwrap();
    let again = run_episode(&levels, &config, &truth, 0);
    assert_eq!(&again, &outcome.records[3]);
}

#[test]
fn the_flat_baseline_acts_every_episode_to_a_counted_end_and_replays_exactly() {
    let source = Source::procedural(SERIES);
    let encoder = untrained_levels().encoder;
    let c = PolicyConfig::new(
        PolicyKind::Flat,
        hacr_interaction_policies::Preset::Paper,
        Sizes::TINY,
        vocab().len(),
        EncoderConfig::default().channels,
    );
    let flat = Arc::new(PolicyModel::untrained(&c, vocab(), 9).unwrap());
    let mut config = config("masks");
    config.flat = true;
    config.budget.max_steps = 40;
    // Without its policy the flat agent is refused, naming the command that trains one.
    let refused = untrained_levels().check(&config).unwrap_err();
    assert!(refused.contains("train-subgoal flat"), "{refused}");
    let levels = Levels {
        flat: Some(flat),
        encoder,
        ..oracle_levels()
    };
    levels.check(&config).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let outcome = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("f.jsonl"),
            2,
            None,
        ),
        &Silent,
    )
    .unwrap();
    assert_eq!(outcome.records.len(), 6);
    for r in &outcome.records {
        assert_ne!(r.end, EndReason::Internal, "{:?}", r.message);
        assert!(r.steps <= 40 + 2, "{} steps", r.steps);
        // The flat agent has no plan: no PCC invocation is ever recorded.
        assert!(r.invocations.is_empty(), "{:?}", r.invocations);
    }
    assert!(outcome.records.iter().any(|r| r.steps > 0));
    let truth = EpisodeTruth::of(&source, 1).unwrap();
    let again = run_episode(&levels, &config, &truth, 0);
    assert_eq!(&again, &outcome.records[3]);
}

#[test]
fn a_run_missing_a_level_is_refused_naming_the_folder() {
    let dir = tempfile::tempdir().unwrap();
    let runs = LevelRuns::all_in(dir.path());
    let error = load_levels(&runs, None, &config("oem,nav,interactions,masks")).unwrap_err();
    assert!(matches!(error, OrchestratorError::Level { .. }), "{error}");
    assert!(error.to_string().contains("pcc"), "{error}");
    let error = load_levels(&LevelRuns::default(), None, &config("")).unwrap_err();
    assert!(error.to_string().contains("--oracle pcc"), "{error}");
    // Levels a configuration needs but that are absent.
    let missing = oracle_levels()
        .check(&config("pcc,oem,nav,masks"))
        .unwrap_err();
    assert!(missing.contains("policy"), "{missing}");
}

#[test]
fn exported_actions_replay_to_the_same_successes() {
    let source = Source::procedural(SERIES);
    let dir = tempfile::tempdir().unwrap();
    // Oracle interactions act by objectId; `target` masks with the learned path's mask rule.
    for (name, levels, oracles) in [
        ("oracles", oracle_levels(), "all"),
        ("masks", oracle_levels(), "pcc,oem,nav,masks"),
    ] {
        let levels = if name == "masks" {
            Levels {
                policies: untrained_levels().policies,
                encoder: untrained_levels().encoder,
                ..levels
            }
        } else {
            levels
        };
        let config = config(oracles);
        let file = dir.path().join(format!("{name}.jsonl"));
        let outcome = run_eval(&job(&source, &levels, &config, &file, 4, None), &Silent).unwrap();
        let exported = hacr_orchestrator::actseqs(&outcome.records, None);
        assert_eq!(exported["tests_seen"].as_array().unwrap().len(), 12);
        let replayed = hacr_orchestrator::replay_actseqs(&source, &exported).unwrap();
        assert_eq!(replayed.len(), outcome.records.len());
        for (r, e) in outcome.records.iter().zip(&replayed) {
            assert_eq!(e.task_id, r.task_id);
            assert_eq!(e.success(), r.success(), "{name}: {}", r.id);
            assert_eq!(
                (e.satisfied, e.total),
                (r.satisfied, r.total),
                "{name}: {}",
                r.id
            );
        }
        if name == "oracles" {
            assert!(replayed.iter().filter(|e| e.success()).count() >= 9);
        }
    }
    let broken = serde_json::json!({"tests_seen": [{"trial_P000031_000000": [{"action": "Fly"}]}], "tests_unseen": []});
    let error = hacr_orchestrator::replay_actseqs(&source, &broken).unwrap_err();
    assert!(error.to_string().contains("Fly"), "{error}");
}

#[test]
fn the_charts_draw_a_bar_per_task_type_and_a_point_per_length_bin() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let outcome = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("e.jsonl"),
            5,
            None,
        ),
        &Silent,
    )
    .unwrap();
    let paths =
        hacr_orchestrator::write_plots(dir.path(), &outcome.report, &outcome.records).unwrap();
    let bars = std::fs::read_to_string(&paths[0]).unwrap();
    assert!(bars.starts_with("<svg"));
    let types = outcome.report.per_task_type.len();
    // A blue bar per task type (the paper's grey bars beside them).
    assert_eq!(
        bars.matches(r##"fill="#0000FF""##).count(),
        types,
        "{types} task types"
    );
    let line = std::fs::read_to_string(&paths[1]).unwrap();
    let bins: std::collections::BTreeSet<usize> = outcome
        .records
        .iter()
        .map(|r| r.expert_steps / 20)
        .collect();
    assert_eq!(line.matches("<circle").count(), bins.len());
    // The paper's column follows the split: seen figures beside a seen split, unseen ones
    // beside an unseen split.
    let mut report = outcome.report.clone();
    report.split = Some("valid_seen".into());
    let seen = report.table().to_string();
    assert!(
        seen.contains("paper SR (seen)") && seen.contains("45.96"),
        "{seen}"
    );
    report.split = Some("valid_unseen".into());
    let unseen = report.table().to_string();
    assert!(
        unseen.contains("paper SR (unseen)") && unseen.contains("19.96"),
        "{unseen}"
    );
}

/// The evaluation the SIGKILL test runs in a child process: the file the parent watches.
const KILL_FILE: &str = "HACR_ORCHESTRATOR_KILL_FILE";
const KILL_EPISODES: usize = 10;

#[test]
#[ignore = "run by sigkill_midway_then_resume_gives_the_uninterrupted_json in a child process"]
fn child_evaluation_to_be_killed() {
    let Ok(file) = std::env::var(KILL_FILE) else {
        return;
    };
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let mut j = job(
        &source,
        &levels,
        &config,
        Path::new(&file),
        KILL_EPISODES,
        None,
    );
    j.workers = 1;
    run_eval(&j, &Silent).unwrap();
}

#[test]
fn sigkill_midway_then_resume_gives_the_uninterrupted_json() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let killed = dir.path().join("killed.jsonl");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "child_evaluation_to_be_killed",
            "--nocapture",
        ])
        .env(KILL_FILE, &killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill it (SIGKILL) once a few episodes are written.
    let started = std::time::Instant::now();
    loop {
        let lines = std::fs::read_to_string(&killed).map_or(0, |t| t.lines().count());
        if lines >= 3 {
            break;
        }
        assert!(
            started.elapsed().as_secs() < 300,
            "the child wrote no episodes"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    child.kill().unwrap();
    let status = child.wait().unwrap();
    assert!(!status.success(), "the child was killed before it finished");
    let written = std::fs::read_to_string(&killed).unwrap().lines().count();
    assert!(
        written < 3 * KILL_EPISODES,
        "killed midway: {written} episodes written"
    );
    let mut again = job(&source, &levels, &config, &killed, KILL_EPISODES, None);
    again.resume = true;
    let resumed = run_eval(&again, &Silent).unwrap();
    let whole = dir.path().join("whole.jsonl");
    let uninterrupted = run_eval(
        &job(&source, &levels, &config, &whole, KILL_EPISODES, None),
        &Silent,
    )
    .unwrap();
    assert_eq!(resumed.records, uninterrupted.records);
    assert_eq!(json(&resumed), json(&uninterrupted));
}

#[test]
fn an_episode_becomes_a_gif_with_a_caption_per_frame() {
    let source = Source::procedural(SERIES);
    let truth = EpisodeTruth::of(&source, 0).unwrap();
    let record = run_episode(&oracle_levels(), &config("all"), &truth, 0);
    let frames = hacr_orchestrator::episode_frames(&source, &record).unwrap();
    assert_eq!(
        frames.len(),
        record.api_actions.len() + 1,
        "the start and one per action"
    );
    let (w, h) = frames[0].dimensions();
    assert_eq!((w, h), (300, 336));
    // Every caption band holds text (white pixels under the 300 rows of the frame).
    for f in &frames {
        let white = (300..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| f.get_pixel(x, y).0 == [255, 255, 255, 255])
            .count();
        assert!(white > 50, "a caption of {white} pixels");
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("e.gif");
    let n = hacr_orchestrator::write_episode_gif(&source, &record, &path, 200).unwrap();
    assert_eq!(n, frames.len());
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a");
}

#[test]
fn the_expert_verdict_of_a_slice_holds_after_the_oracle_slices() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let sliced = (0..40)
        .map(|k| EpisodeTruth::of(&source, k).unwrap())
        .find(|t| t.subgoals.contains(&SubgoalKind::Slice))
        .expect("a procedural episode with a SliceObject subgoal");
    let record = run_episode(&levels, &config, &sliced, 0);
    let slice = record
        .invocations
        .iter()
        .find(|i| i.kind == "SliceObject")
        .expect("the oracle slices");
    // The sliced object is gone from the world; its verdict still finds it.
    assert_eq!(slice.condition_met, Some(true), "{record:?}");
}

#[test]
fn episodes_are_chosen_by_id_end_or_index_and_an_unknown_one_is_refused() {
    let source = Source::procedural(SERIES);
    let (levels, config) = (oracle_levels(), config("all"));
    let dir = tempfile::tempdir().unwrap();
    let outcome = run_eval(
        &job(
            &source,
            &levels,
            &config,
            &dir.path().join("c.jsonl"),
            2,
            None,
        ),
        &Silent,
    )
    .unwrap();
    let by_id = outcome.chosen(&[outcome.records[4].id.clone()]).unwrap();
    assert_eq!(by_id[0].id, outcome.records[4].id);
    let by_index = outcome.chosen(&["1#2".to_string()]).unwrap();
    assert_eq!((by_index[0].index, by_index[0].annotation), (1, 2));
    let default = outcome.chosen(&[]).unwrap();
    assert!(default[0].success());
    let error = outcome.chosen(&["9#9".to_string()]).unwrap_err();
    assert!(error.to_string().contains("9#9"), "{error}");
}
