//! The experiments' integration tests, on procedural episodes (no data needed): the tiny
//! quickstart trains every level and scores another series (and a rerun resumes to the same
//! report), the ablations give every variant a row per seed, and the curves score every kept
//! epoch.

use hacr_alfred::Reading;
use hacr_episodes::policy_jobs::EncoderRecord;
use hacr_episodes::{Silent, Source};
use hacr_experiments::{
    agrees, choose_variants, epoch_curves, plateau, prepare_eval, quickstart, run_ablations,
    variant_dir, AblationJob, AgentEval, CurveJob, Expect, QuickstartConfig,
};
use hacr_orchestrator::{
    eval_items, load_levels, AgentConfig, EvalOutcome, LevelRuns, Oracles, Preset,
};
use hacr_types::{ObjectClass, SubgoalKind};

mod train_agent;

fn config(oracles: &str) -> AgentConfig {
    let mut c = AgentConfig::preset(Preset::Paper);
    c.oracles = Oracles::parse(oracles).unwrap();
    c.budget.max_steps = 300;
    c
}

fn json(outcome: &EvalOutcome) -> String {
    serde_json::to_string(&outcome.report.to_json()).unwrap()
}

#[test]
fn the_tiny_quickstart_trains_every_level_and_scores_every_episode_of_another_series() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = QuickstartConfig::tiny();
    config.eval_episodes = 2;
    let report = quickstart(dir.path(), &config, &Silent).unwrap();
    let levels: Vec<&str> = report.levels.iter().map(|l| l.level.as_str()).collect();
    assert_eq!(
        levels,
        [
            "pcc",
            "oem",
            "encoder",
            "masker",
            "master",
            "policies",
            "flat baseline"
        ]
    );
    for folder in [
        "pcc",
        "oem",
        "encoder",
        "masker",
        "masker-regions",
        "master",
        "flat/subgoal-flat",
    ] {
        assert!(
            dir.path().join(folder).join("manifest.json").is_file(),
            "{folder} has no checkpoint"
        );
    }
    for kind in SubgoalKind::INTERACTIONS {
        let folder = format!("subgoal-{}", kind.short_name().to_ascii_lowercase());
        assert!(
            dir.path().join(&folder).join("manifest.json").is_file(),
            "{folder}"
        );
    }
    // Every annotation of every episode of the evaluation series is one counted episode.
    let eval = Source::procedural(config.eval_series());
    let expected = eval_items(&eval, &[0, 1], None).unwrap().len();
    assert_eq!(report.outcome.records.len(), expected);
    assert_eq!(report.outcome.report.overall.episodes, expected);
    assert_eq!(report.learned_masker.records.len(), expected);
    let flat = report.flat.as_ref().expect("the flat baseline is scored");
    assert_eq!(flat.records.len(), expected);
    assert!(flat.records.iter().all(|r| r.plan.is_empty()));
    assert!(report.to_json()["eval_flat"]["episodes"].is_number());
    assert!(report.outcome.records.iter().all(|r| r
        .key
        .starts_with(&format!("procedural-{}-", config.eval_series()))));
    let gif = std::fs::read(report.gif.as_ref().expect("an episode is drawn")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    // Resumed in the same folder, nothing is retrained and the evaluation replays exactly.
    let again = quickstart(
        dir.path(),
        &QuickstartConfig {
            resume: true,
            ..config
        },
        &Silent,
    )
    .unwrap();
    assert_eq!(json(&again.outcome), json(&report.outcome));
    assert_eq!(json(&again.learned_masker), json(&report.learned_masker));
    assert_eq!(
        json(again.flat.as_ref().unwrap()),
        json(report.flat.as_ref().unwrap())
    );
}

#[test]
fn an_evaluation_into_a_run_continues_the_same_settings_and_writes_other_ones_beside() {
    let dir = tempfile::tempdir().unwrap();
    let source = Source::procedural(3);
    let config = config("all");
    let job = |episodes: Vec<usize>, resume: bool| AgentEval {
        run: dir.path().to_path_buf(),
        levels: LevelRuns::default(),
        masker: "oracle".into(),
        episodes,
        shard: None,
        episodes_file: None,
        resume,
        workers: 1,
    };
    let first = prepare_eval(&source, &job(vec![0], false), &config).unwrap();
    assert!(first.note.is_none());
    let done = first.run(&source, &config, &Silent).unwrap();
    let kept = std::fs::read(&first.episodes_file).unwrap();
    // The same settings again: the episodes on file are continued, nothing is run twice.
    let again = prepare_eval(&source, &job(vec![0], false), &config).unwrap();
    assert_eq!(again.episodes_file, first.episodes_file);
    assert!(again.note.as_deref().unwrap().contains("continuing"));
    let redone = again.run(&source, &config, &Silent).unwrap();
    assert_eq!(json(&redone.outcome), json(&done.outcome));
    assert_eq!(std::fs::read(&first.episodes_file).unwrap(), kept);
    // Other settings: the first evaluation is left alone and this one goes beside it.
    let other = prepare_eval(&source, &job(vec![0, 1], false), &config).unwrap();
    let beside = dir.path().join("eval-procedural-2").join("episodes.jsonl");
    assert_eq!(other.episodes_file, beside);
    assert!(other.note.as_deref().unwrap().contains("left alone"));
    let wider = other.run(&source, &config, &Silent).unwrap();
    assert!(wider.outcome.records.len() > done.outcome.records.len());
    assert_eq!(std::fs::read(&first.episodes_file).unwrap(), kept);
    // Run once more, the one beside is the one continued.
    let third = prepare_eval(&source, &job(vec![0, 1], false), &config).unwrap();
    assert_eq!(third.episodes_file, beside);
    assert!(third.note.as_deref().unwrap().contains("continuing"));
    // `resume` asks for the first file and refuses its other settings, naming its file.
    let refused = prepare_eval(&source, &job(vec![0, 1], true), &config)
        .unwrap()
        .run(&source, &config, &Silent)
        .unwrap_err()
        .to_string();
    assert!(refused.contains("other settings"), "{refused}");
    assert!(refused.contains("eval-procedural"), "{refused}");
}

#[test]
fn ablations_give_every_variant_a_row_per_seed_and_a_rerun_reuses_them() {
    let dir = tempfile::tempdir().unwrap();
    let mut base = QuickstartConfig::tiny();
    base.eval_episodes = 1;
    let names = [
        "no-lem",
        "shared-policy",
        "no-oem",
        "flat",
        "no-vision",
        "no-language",
        "goal-only",
        "single-nav-instruction",
    ]
    .map(String::from);
    let job = AblationJob {
        run: dir.path().to_path_buf(),
        base,
        seeds: vec![1, 2],
        variants: choose_variants(&names).unwrap(),
    };
    let report = run_ablations(&job, &Silent).unwrap();
    let rows: Vec<&str> = report.rows.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        rows,
        [
            "full",
            "no-lem",
            "shared-policy",
            "no-oem",
            "flat",
            "no-vision",
            "no-language",
            "goal-only",
            "single-nav-instruction"
        ]
    );
    for row in &report.rows {
        assert_eq!(row.seeds.len(), 2, "{}", row.name);
        assert!(row.seeds.iter().all(|s| s.episodes == 3), "{}", row.name);
        assert_eq!(row.agrees.is_none(), row.name == "full");
    }
    // The shared variant retrained one policy in its own folder and the full agent is untouched.
    assert!(variant_dir(dir.path(), 1, "shared-policy")
        .join("subgoal-shared")
        .join("manifest.json")
        .is_file());
    assert!(!variant_dir(dir.path(), 1, "no-lem").join("master").exists());
    // The flat row trained its policy; the no-OEM row its master, which read no object, and
    // its gate turned nothing back.
    assert!(variant_dir(dir.path(), 2, "flat")
        .join("subgoal-flat")
        .join("manifest.json")
        .is_file());
    let episodes = |variant: &str| -> Vec<serde_json::Value> {
        let file = variant_dir(dir.path(), 1, variant).join("eval-procedural/episodes.jsonl");
        std::fs::read_to_string(file)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    let no_oem = episodes("no-oem");
    assert_eq!(no_oem.len(), 3);
    for r in &no_oem {
        assert_eq!(r["gate_misses"], 0, "{r}");
        let objects = r["objects"].as_array().unwrap();
        let background = ObjectClass::BACKGROUND.name();
        assert!(objects.iter().all(|o| o == background), "{objects:?}");
    }
    assert!(episodes("flat")
        .iter()
        .all(|r| r["plan"] == serde_json::json!([])));
    // The blind row's master and policies were trained on all-zero features.
    let blind = variant_dir(dir.path(), 1, "no-vision");
    let master = hacr_episodes::nav_jobs::RunMaster::load(&blind).unwrap();
    assert!(
        matches!(master.record, EncoderRecord::Blank { .. }),
        "{:?}",
        master.record
    );
    let policies = hacr_episodes::policy_jobs::RunPolicies::load(
        &blind,
        &SubgoalKind::INTERACTIONS,
        false,
        None,
    )
    .unwrap();
    assert_eq!(policies.record, master.record);
    // The language rows retrained what reads language: the master always, the policies when
    // their text changes; the no-language master also reads no object.
    let no_language = variant_dir(dir.path(), 1, "no-language");
    let master = hacr_episodes::nav_jobs::RunMaster::load(&no_language).unwrap();
    assert_eq!(master.reading, Reading::Blank);
    assert_eq!(
        master.object_source,
        hacr_master_policy::ObjectSource::Blank
    );
    let policies = hacr_episodes::policy_jobs::RunPolicies::load(
        &no_language,
        &SubgoalKind::INTERACTIONS,
        false,
        None,
    )
    .unwrap();
    assert_eq!(policies.reading, Reading::Blank);
    assert!(episodes("no-language")
        .iter()
        .all(|r| r["gate_misses"] == 0));
    let single = variant_dir(dir.path(), 1, "single-nav-instruction");
    assert_eq!(
        hacr_episodes::nav_jobs::RunMaster::load(&single)
            .unwrap()
            .reading,
        Reading::NavigationOnly
    );
    assert!(!single.join("subgoal-pickup").exists());
    // The PCC and the OEM read the instructions whatever the master reads: the goal-only
    // agent has the full agent's plans and objects, episode by episode.
    let fields = |variant: &str| -> Vec<(serde_json::Value, serde_json::Value)> {
        episodes(variant)
            .into_iter()
            .map(|r| (r["plan"].clone(), r["objects"].clone()))
            .collect()
    };
    assert_eq!(fields("goal-only"), fields("full"));
    // A master trained without objects is refused by an agent that feeds it the OEM's.
    let runs = LevelRuns {
        master: Some(variant_dir(dir.path(), 1, "no-oem")),
        ..LevelRuns::all_in(&variant_dir(dir.path(), 1, "full"))
    };
    let err = load_levels(&runs, None, &config("masks"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("--no-oem"), "{err}");
    let again = run_ablations(&job, &Silent).unwrap();
    assert_eq!(again.to_json(), report.to_json());
    // The run refuses other sizes: what it would reuse was made with these.
    let other = AblationJob {
        base: QuickstartConfig {
            master_epochs: 2,
            ..job.base.clone()
        },
        ..job.clone()
    };
    let err = run_ablations(&other, &Silent).unwrap_err().to_string();
    assert!(
        err.contains("ablations.meta.json") && err.contains("other sizes"),
        "{err}"
    );
    assert!(choose_variants(&["no-such".to_string()])
        .unwrap_err()
        .to_string()
        .contains("lem-w4"));
}

#[test]
fn a_variant_agrees_only_beyond_one_standard_deviation() {
    let full = (0.40, 0.02);
    assert_eq!(agrees(Expect::Lower, (0.30, 0.01), full), Some(true));
    assert_eq!(agrees(Expect::Lower, (0.39, 0.01), full), Some(false));
    assert_eq!(agrees(Expect::NotHigher, (0.41, 0.01), full), Some(true));
    assert_eq!(agrees(Expect::NotHigher, (0.45, 0.01), full), Some(false));
    assert_eq!(agrees(Expect::Level, (0.41, 0.03), full), Some(true));
    assert_eq!(agrees(Expect::Level, (0.30, 0.03), full), Some(false));
    assert_eq!(agrees(Expect::Reference, (0.1, 0.0), full), None);
}

#[test]
fn epoch_curves_score_every_kept_epoch_whose_last_is_the_full_agent_s_level() {
    let dir = tempfile::tempdir().unwrap();
    let mut base = QuickstartConfig::tiny();
    base.eval_episodes = 1;
    base.master_epochs = 2;
    base.policy_epochs = 2;
    let job = CurveJob {
        run: dir.path().to_path_buf(),
        base,
    };
    let report = epoch_curves(&job, &Silent).unwrap();
    let epochs = |e: Vec<usize>| e;
    assert_eq!(
        epochs(report.task.iter().map(|p| p.epoch).collect()),
        [1, 2]
    );
    assert_eq!(
        epochs(report.subgoal.iter().map(|p| p.epoch).collect()),
        [1, 2]
    );
    assert!(report.task.iter().all(|p| p.episodes == 3));
    let first = &report.subgoal[0];
    assert!(!first.per_type.is_empty());
    assert!(first.per_type.keys().eq(first.evals.keys()), "{first:?}");
    assert!(first.evals.values().all(|&n| n > 0), "{first:?}");
    // Each epoch was kept without its optimizer state; the last is the full agent's level
    // (training is deterministic), the first another.
    let bytes = |p: std::path::PathBuf| std::fs::read(p).unwrap();
    let kept = |what: &str, n: usize, component: &str| {
        dir.path()
            .join(what)
            .join(format!("epoch-{n}"))
            .join(component)
    };
    for component in ["master", "subgoal-pickup"] {
        let what = if component == "master" {
            "master-epochs"
        } else {
            "policy-epochs"
        };
        assert!(!kept(what, 1, component)
            .join("optimizer.safetensors")
            .exists());
        let last = bytes(kept(what, 2, component).join("model.safetensors"));
        let full = bytes(
            dir.path()
                .join("full")
                .join(component)
                .join("model.safetensors"),
        );
        assert!(
            last == full,
            "{component}: the last kept epoch is not the full agent's"
        );
        let first = bytes(kept(what, 1, component).join("model.safetensors"));
        assert!(first != last, "{component}: epoch 1 was not kept apart");
    }
    assert_eq!(report.charts.len(), 2);
    let svg = std::fs::read_to_string(&report.charts[0]).unwrap();
    assert!(svg.contains("task SR"), "{}", report.charts[0].display());
    // A rerun reuses every kept score.
    std::fs::remove_dir_all(dir.path().join("eval-master-epoch-1")).unwrap();
    let again = epoch_curves(&job, &Silent).unwrap();
    assert_eq!(again.task, report.task);
    assert_eq!(again.subgoal, report.subgoal);
    assert!(!dir.path().join("eval-master-epoch-1").exists());
    assert_eq!(plateau(&[0.1, 0.5, 0.505]), Some(2));
    assert_eq!(plateau(&[]), None);
}
