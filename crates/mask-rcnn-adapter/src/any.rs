//! One masker named on a command line: the oracle, a trained one from its run folder, or a
//! detector process, behind one type that any episode loop can clone per worker.

use std::path::{Path, PathBuf};

use hacr_types::{ObjectClass, ObjectMasker, Observation, ScoredMask};

use crate::regions::{RegionHead, REGION_COMPONENT};
use crate::{ExternalMasker, LearnedMasker, MaskerError, OracleMasker, COMPONENT};

/// A masker chosen at run time: `oracle`, `learned:RUN` (RUN/masker, with RUN/masker-regions
/// when there is one) or `external:CMD` (a detector process, started by each clone on its first
/// request).
#[derive(Debug, Clone)]
pub enum AnyMasker {
    /// The simulator's instances.
    Oracle(OracleMasker),
    /// A trained masker.
    Learned(Box<LearnedMasker>),
    /// A detector process.
    External(ExternalCommand),
}

/// A detector command and, once started, its process; a clone starts its own.
#[derive(Debug)]
pub struct ExternalCommand {
    command: Vec<String>,
    running: Option<ExternalMasker>,
}

impl Clone for ExternalCommand {
    fn clone(&self) -> ExternalCommand {
        ExternalCommand {
            command: self.command.clone(),
            running: None,
        }
    }
}

impl AnyMasker {
    /// The masker of `mode` (`oracle`, `learned:RUN`, `external:CMD`) with a name for reports;
    /// `None` for another mode, left to the caller (a `target` mode, say). A learned masker is
    /// loaded now, its files checked.
    pub fn parse(mode: &str) -> Result<Option<(AnyMasker, String)>, MaskerError> {
        if mode == "oracle" {
            let name = "oracle (simulator instances, ALFRED's choice rule)".to_string();
            return Ok(Some((AnyMasker::Oracle(OracleMasker), name)));
        }
        if let Some(run) = mode.strip_prefix("learned:") {
            let masker = AnyMasker::learned(Path::new(run))?;
            return Ok(Some((masker, format!("learned ({run})"))));
        }
        match mode.strip_prefix("external:") {
            Some(command) if !command.trim().is_empty() => {
                let command: Vec<String> = command.split_whitespace().map(str::to_string).collect();
                let name = format!("external ({})", command.join(" "));
                Ok(Some((
                    AnyMasker::External(ExternalCommand {
                        command,
                        running: None,
                    }),
                    name,
                )))
            }
            _ => Ok(None),
        }
    }

    /// The trained masker of `run` (RUN/masker, and RUN/masker-regions when it holds a
    /// finished checkpoint).
    pub fn learned(run: &Path) -> Result<AnyMasker, MaskerError> {
        let mut masker = LearnedMasker::load(&run.join(COMPONENT))?;
        let regions: PathBuf = run.join(REGION_COMPONENT);
        if regions.join(hacr_nn::checkpoint::MANIFEST_FILE).is_file() {
            masker.set_regions(Some(RegionHead::load(&regions)?));
        }
        Ok(AnyMasker::Learned(Box::new(masker)))
    }
}

impl ObjectMasker for AnyMasker {
    type Error = MaskerError;

    fn instances(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Vec<ScoredMask>, MaskerError> {
        match self {
            AnyMasker::Oracle(m) => m.instances(observation, class),
            AnyMasker::Learned(m) => m.instances(observation, class),
            AnyMasker::External(e) => e.started()?.instances(observation, class),
        }
    }

    fn presence(
        &mut self,
        observation: &Observation,
        class: ObjectClass,
    ) -> Result<Option<f32>, MaskerError> {
        match self {
            AnyMasker::Oracle(m) => m.presence(observation, class),
            AnyMasker::Learned(m) => m.presence(observation, class),
            AnyMasker::External(e) => e.started()?.presence(observation, class),
        }
    }
}

impl ExternalCommand {
    /// The detector process, started on the first request.
    fn started(&mut self) -> Result<&mut ExternalMasker, MaskerError> {
        if self.running.is_none() {
            self.running = Some(ExternalMasker::spawn(&self.command[0], &self.command[1..])?);
        }
        Ok(self.running.as_mut().expect("started above"))
    }
}
