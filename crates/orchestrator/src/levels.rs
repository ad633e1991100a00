//! Assembling an agent from trained runs: each level loaded and checked (component,
//! vocabulary, tensors), and the master and the policies checked to read one and the same
//! encoder.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use hacr_alfred::Reading;
use hacr_episodes::nav_jobs::RunMaster;
use hacr_episodes::policy_jobs::RunPolicies;
use hacr_mask_rcnn_adapter::AnyMasker;
use hacr_master_policy::{ObjectSource, Oem};
use hacr_pcc::Pcc;
use hacr_types::SubgoalKind;

use crate::{AgentConfig, Levels, OrchestratorError};

/// Where each level's checkpoint is: a run folder holding `pcc/`, `oem/`, `master/` and the
/// seven `subgoal-*` folders, or one run per level.
#[derive(Debug, Clone, Default)]
pub struct LevelRuns {
    /// The PCC's run.
    pub pcc: Option<PathBuf>,
    /// The OEM's run.
    pub oem: Option<PathBuf>,
    /// The master's run.
    pub master: Option<PathBuf>,
    /// The interaction policies' run.
    pub policies: Option<PathBuf>,
    /// Whether the policies' run holds one shared policy for all seven types
    /// (`subgoal-shared`, the paper's Table 2c) instead of seven.
    pub shared_policy: bool,
    /// The flat baseline's run (`subgoal-flat`), read when the agent is the flat baseline.
    pub flat: Option<PathBuf>,
}

impl LevelRuns {
    /// Every level from `run`, unless another run is named for it.
    pub fn all_in(run: &Path) -> LevelRuns {
        LevelRuns {
            pcc: Some(run.to_path_buf()),
            oem: Some(run.to_path_buf()),
            master: Some(run.to_path_buf()),
            policies: Some(run.to_path_buf()),
            shared_policy: false,
            flat: None,
        }
    }
}

fn level(path: &Path, what: &str) -> impl Fn(String) -> OrchestratorError {
    let path = path.to_path_buf();
    let what = what.to_string();
    move |message| OrchestratorError::Level {
        path: path.clone(),
        message: format!("{what}: {message}"),
    }
}

/// Loads the levels `config` does not replace by oracles from `runs`, with `masker` (unless
/// masks are an oracle). A level missing from its run, or a master and policies trained on
/// different encoders, is an error naming the folder or manifest.
pub fn load_levels(
    runs: &LevelRuns,
    masker: Option<AnyMasker>,
    config: &AgentConfig,
) -> Result<Levels, OrchestratorError> {
    if config.flat {
        return load_flat(runs, masker, config);
    }
    let o = &config.oracles;
    let pcc = if o.pcc {
        None
    } else {
        let run = need(&runs.pcc, "pcc")?;
        Some(Arc::new(Pcc::load(&run).map_err(|e| {
            level(&run.join("pcc"), "PCC")(e.to_string())
        })?))
    };
    let oem = if o.oem || config.no_oem {
        None
    } else {
        let run = need(&runs.oem, "oem")?;
        Some(Arc::new(Oem::load(&run).map_err(|e| {
            level(&run.join("oem"), "OEM")(e.to_string())
        })?))
    };
    let master = if o.nav {
        None
    } else {
        Some(load_master(runs, config)?)
    };
    let policies = if o.interactions {
        None
    } else {
        let run = need(&runs.policies, "policies")?;
        Some(
            RunPolicies::load(
                &run,
                &SubgoalKind::INTERACTIONS,
                runs.shared_policy,
                master.as_ref().map(|m| &m.record),
            )
            .map_err(|e| level(&run, "interaction policies")(e.to_string()))?,
        )
    };
    let encoder = master
        .as_ref()
        .map(|m| Arc::clone(&m.encoder))
        .or(policies.as_ref().map(|p| Arc::clone(&p.encoder)));
    let master_reading = master.as_ref().map_or(Reading::Subtasks, |m| m.reading);
    let policy_reading = policies.as_ref().map_or(Reading::Subtasks, |p| p.reading);
    let levels = Levels {
        pcc,
        oem,
        master: master.map(|m| m.model),
        policies: policies.map(|p| p.models).unwrap_or_default(),
        encoder,
        masker: if o.masks { None } else { masker },
        flat: None,
        master_reading,
        policy_reading,
    };
    levels.check(config).map_err(OrchestratorError::Config)?;
    Ok(levels)
}

/// The run given for the level `name`, or an error saying how to give one.
fn need(run: &Option<PathBuf>, name: &str) -> Result<PathBuf, OrchestratorError> {
    run.clone().ok_or_else(|| {
        OrchestratorError::Config(format!(
            "no run given for the {name}: give --run (or --{name}), or --oracle {name}"
        ))
    })
}

/// The master of `runs`, checked to have been trained with an object exactly when `config`
/// gives it one (`--no-oem` needs a master trained with none).
fn load_master(runs: &LevelRuns, config: &AgentConfig) -> Result<RunMaster, OrchestratorError> {
    // A run with DAgger rounds is evaluated with their master.
    let run = hacr_episodes::nav_jobs::master_run(&need(&runs.master, "master")?);
    let master =
        RunMaster::load(&run).map_err(|e| level(&run.join("master"), "master")(e.to_string()))?;
    let blank = master.object_source == ObjectSource::Blank;
    if blank != config.no_oem {
        let dir = run.join("master");
        return Err(level(&dir, "master")(if blank {
            "it was trained with no object (the no-OEM ablation): evaluate it with --no-oem".into()
        } else {
            "--no-oem needs a master trained with no object (train-master --object-source none)"
                .into()
        }));
    }
    Ok(master)
}

/// The flat baseline's levels: its one policy, the encoder it read in training, the masker.
fn load_flat(
    runs: &LevelRuns,
    masker: Option<AnyMasker>,
    config: &AgentConfig,
) -> Result<Levels, OrchestratorError> {
    let run = runs.flat.clone().ok_or_else(|| {
        OrchestratorError::Config(
            "the flat baseline needs its run: give --flat RUN (`cargo xtask train-subgoal flat`)"
                .into(),
        )
    })?;
    let (model, encoder, _) = RunPolicies::load_flat(&run, None)
        .map_err(|e| level(&run, "flat policy")(e.to_string()))?;
    let levels = Levels {
        pcc: None,
        oem: None,
        master: None,
        policies: Default::default(),
        encoder: Some(encoder),
        masker: if config.oracles.masks { None } else { masker },
        flat: Some(model),
        master_reading: Reading::Subtasks,
        policy_reading: Reading::Subtasks,
    };
    levels.check(config).map_err(OrchestratorError::Config)?;
    Ok(levels)
}
