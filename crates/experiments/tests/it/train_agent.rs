//! `train_levels`: every stage into one run folder, recorded in its manifest; a rerun keeps the
//! finished stages, other settings and other formats are refused by name, and a run killed
//! mid-stage resumes to the uninterrupted run's checkpoints byte for byte.

use std::path::Path;

use hacr_episodes::Silent;
use hacr_experiments::{train_levels, AgentData, AgentManifest, AgentRecipe, AGENT_MANIFEST};

fn data() -> AgentData {
    AgentData::Procedural {
        series: 1,
        language_episodes: 30,
    }
}

/// The tiny recipe with a master long enough to be killed in the middle.
fn recipe() -> AgentRecipe {
    let mut recipe = AgentRecipe::tiny();
    recipe.master.epochs = 5;
    recipe
}

fn manifest(run: &Path) -> AgentManifest {
    serde_json::from_str(&std::fs::read_to_string(run.join(AGENT_MANIFEST)).unwrap()).unwrap()
}

/// Every checkpoint file of the run's stages, by path relative to the run.
fn checkpoints(run: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for (_, stage) in manifest(run).stages {
        for dir in stage.checkpoints {
            for entry in std::fs::read_dir(run.join(&dir)).unwrap() {
                let path = entry.unwrap().path();
                let name = path.file_name().unwrap().to_string_lossy().to_string();
                // The figures of a run carry its wall time; the weights and states do not.
                if name.ends_with(".safetensors") {
                    out.push((format!("{dir}/{name}"), std::fs::read(&path).unwrap()));
                }
            }
        }
    }
    out.sort();
    out
}

#[test]
fn every_stage_lands_in_one_folder_and_a_rerun_keeps_them() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("agent");
    let report = train_levels(&run, &data(), &AgentRecipe::tiny(), &Silent).unwrap();
    let stages: Vec<&str> = report.stages.iter().map(|s| s.stage.as_str()).collect();
    assert_eq!(
        stages,
        ["pcc", "oem", "encoder", "masker", "master", "dagger", "policies", "gate"]
    );
    assert!(report.stages.iter().all(|s| s.status == "trained"));
    let written = manifest(&run);
    assert!(written.stages.values().all(|s| s.done));
    // The levels that read features name the encoder's weights.
    let encoder = written.stages["encoder"].encoder_hash.clone().unwrap();
    assert_eq!(
        written.stages["master"].encoder_hash.as_ref(),
        Some(&encoder)
    );
    assert_eq!(
        written.stages["policies"].encoder_hash.as_ref(),
        Some(&encoder)
    );
    assert_eq!(written.stages["policies"].checkpoints.len(), 7);
    // The DAgger stage leaves its master beside the teacher-forced one, with the same encoder,
    // and removes its expert features.
    assert_eq!(written.stages["dagger"].checkpoints, ["dagger/master"]);
    assert_eq!(
        written.stages["dagger"].encoder_hash.as_ref(),
        Some(&encoder)
    );
    assert!(!run.join(hacr_experiments::DAGGER_FEATURES).exists());
    // eval-nav of the run scores its DAgger master with the teacher-forced one beside it.
    let scoring = hacr_experiments::MasterScoring {
        run: &run,
        oem: None,
        limit: Some(2),
        first: None,
        scenes: Vec::new(),
        config: hacr_episodes::nav_eval::NavEvalConfig::default(),
    };
    let source = hacr_episodes::Source::procedural(1001);
    let scores = hacr_experiments::score_master(&source, &scoring, &Silent).unwrap();
    assert!(scores.settings.contains("dagger"), "{}", scores.settings);
    let tf = scores
        .teacher_forced
        .as_ref()
        .expect("the teacher-forced master beside");
    assert_eq!(tf.overall.evals, scores.report.overall.evals);
    assert!(scores.summary().contains("teacher-forced"));
    // The gate stage ran the agent with its own masker on the training series; an evaluation
    // with the run's masker takes the threshold of those events, except on the series' kind
    // itself, and one with the simulator's instances is left to the preset.
    let gate = run.join(hacr_orchestrator::RUN_GATE_EPISODES);
    let episodes = std::fs::read_to_string(&gate).unwrap();
    assert_eq!(
        episodes.lines().count(),
        9,
        "three annotations per trajectory"
    );
    assert!(written.stages["gate"]
        .data
        .contains("9 episodes of 3 procedural episodes"));
    let (min, line) =
        hacr_experiments::eval_gate(None, &run, "learned", "procedural series 1").unwrap();
    assert_eq!(min, None);
    assert!(line.unwrap().contains("the episodes scored"));
    let (min, line) =
        hacr_experiments::eval_gate(None, &run, "learned", "procedural series 1001").unwrap();
    let line = line.unwrap();
    match written.stages["gate"].figure.starts_with("no gate event") {
        true => assert!(min.is_none() && line.contains("no gate event"), "{line}"),
        false => assert!(
            min.is_some() && line.contains("the run's own gate threshold"),
            "{line}"
        ),
    }
    assert_eq!(
        hacr_experiments::eval_gate(None, &run, "oracle", "valid_seen").unwrap(),
        (None, None)
    );
    let table = report.table().to_string();
    assert!(table.contains("master") && table.contains("all"), "{table}");
    let before = checkpoints(&run);
    assert!(before.len() >= 12);
    let again = train_levels(&run, &data(), &AgentRecipe::tiny(), &Silent).unwrap();
    assert!(again.stages.iter().all(|s| s.status == "done before"));
    assert_eq!(checkpoints(&run), before);
    assert_eq!(manifest(&run), written);
}

#[test]
fn other_settings_another_format_and_a_missing_stage_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("agent");
    let mut small = AgentRecipe::tiny();
    small.masker.epochs = 0;
    train_levels(&run, &data(), &small, &Silent).unwrap();
    let mut other = small.clone();
    other.master.epochs = 3;
    let err = train_levels(&run, &data(), &other, &Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("stage master") && err.contains("stage.epochs: 2 -> 3"),
        "{err}"
    );
    assert!(err.contains(AGENT_MANIFEST), "{err}");
    // A stage whose checkpoint went missing is named with the file.
    std::fs::remove_dir_all(run.join("oem")).unwrap();
    let err = train_levels(&run, &data(), &small, &Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("stage oem") && err.contains("missing"),
        "{err}"
    );
    // A manifest of another format is refused, naming it.
    let path = run.join(AGENT_MANIFEST);
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replacen("\"format\": 1", "\"format\": 99", 1)).unwrap();
    let err = train_levels(&run, &data(), &small, &Silent)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("format 99") && err.contains(AGENT_MANIFEST),
        "{err}"
    );
}

#[test]
fn a_stage_that_cannot_write_is_named_with_its_file_and_left_unfinished() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("agent");
    std::fs::create_dir_all(&run).unwrap();
    // A file where the encoder's folder must go: every write into it fails, as on a full disk.
    std::fs::write(run.join("encoder"), b"in the way").unwrap();
    let mut small = AgentRecipe::tiny();
    small.masker.epochs = 0;
    let err = train_levels(&run, &data(), &small, &Silent)
        .unwrap_err()
        .to_string();
    assert!(err.contains("stage encoder stopped"), "{err}");
    assert!(err.contains("encoder"), "{err}");
    let written = manifest(&run);
    assert!(written.stages["pcc"].done && written.stages["oem"].done);
    assert!(!written.stages["encoder"].done);
    assert!(!written.stages.contains_key("master"));
    // Once the cause is gone, the same command resumes at the encoder.
    std::fs::remove_file(run.join("encoder")).unwrap();
    let resumed = train_levels(&run, &data(), &small, &Silent).unwrap();
    let statuses: Vec<&str> = resumed.stages.iter().map(|s| s.status.as_str()).collect();
    assert_eq!(
        statuses,
        [
            "done before",
            "done before",
            "trained",
            "trained",
            "trained",
            "trained",
            "trained"
        ]
    );
}

const KILL_DIR: &str = "HACR_TRAIN_AGENT_KILL_DIR";

#[test]
#[ignore = "run by a_killed_stage_resumes_to_the_uninterrupted_checkpoints in a child process"]
fn child_train_agent_to_be_killed() {
    let Ok(dir) = std::env::var(KILL_DIR) else {
        return;
    };
    train_levels(Path::new(&dir), &data(), &recipe(), &Silent).unwrap();
}

#[test]
fn a_killed_stage_resumes_to_the_uninterrupted_checkpoints() {
    let dir = tempfile::tempdir().unwrap();
    let killed = dir.path().join("killed");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "train_agent::child_train_agent_to_be_killed",
        ])
        .env(KILL_DIR, &killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // SIGKILL once the master has finished an epoch, in the middle of its stage.
    let state = killed.join("master").join("train_state.json");
    let started = std::time::Instant::now();
    while !state.is_file() {
        assert!(
            started.elapsed().as_secs() < 600,
            "the master never started"
        );
        assert!(child.try_wait().unwrap().is_none(), "the child ended early");
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    assert!(!child.wait().unwrap().success());
    let interrupted = manifest(&killed);
    assert!(!interrupted.stages["master"].done, "killed mid-stage");
    assert!(!interrupted.stages.contains_key("policies"));
    let resumed = train_levels(&killed, &data(), &recipe(), &Silent).unwrap();
    let statuses: Vec<&str> = resumed.stages.iter().map(|s| s.status.as_str()).collect();
    assert_eq!(
        statuses,
        [
            "done before",
            "done before",
            "done before",
            "done before",
            "trained",
            "trained",
            "trained",
            "trained"
        ]
    );
    let whole = dir.path().join("whole");
    train_levels(&whole, &data(), &recipe(), &Silent).unwrap();
    let (a, b) = (checkpoints(&killed), checkpoints(&whole));
    assert_eq!(
        a.iter().map(|(p, _)| p).collect::<Vec<_>>(),
        b.iter().map(|(p, _)| p).collect::<Vec<_>>()
    );
    for ((path, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{path} differs from the uninterrupted run's");
    }
}
