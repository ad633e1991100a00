//! The encoder a feature cache is written with (`cargo xtask features`): ResNet-18 weights or a
//! run's compact encoder, named in the cache's configuration by its file and the hash of its
//! bytes, so a cache of other weights is refused.

use std::path::Path;

use hacr_orchestrator::OrchestratorError;
use hacr_types::fnv1a_64;
use hacr_vision::{Backbone, VisualEncoder, COMPONENT};

/// The identity of an encoder's weights: the file and the hash of its bytes.
fn weights_identity(weights: &Path) -> Result<String, OrchestratorError> {
    let bytes = std::fs::read(weights).map_err(|e| OrchestratorError::Level {
        path: weights.to_path_buf(),
        message: format!("reading the encoder's weights: {e}"),
    })?;
    Ok(format!("{} {:016x}", weights.display(), fnv1a_64(&bytes)))
}

/// The encoder of ResNet-18 weights in `resnet18` when given, else the compact encoder of the
/// run folder `run` (`run/encoder`), with the identity of its weights.
pub fn cache_encoder(
    run: Option<&Path>,
    resnet18: Option<&Path>,
) -> Result<(Backbone, String), OrchestratorError> {
    let failed = |path: &Path, e: &dyn std::fmt::Display| OrchestratorError::Level {
        path: path.to_path_buf(),
        message: format!("loading the encoder: {e}"),
    };
    match (run, resnet18) {
        (_, Some(file)) => {
            let backbone = Backbone::resnet18(file).map_err(|e| failed(file, &e))?;
            Ok((backbone, weights_identity(file)?))
        }
        (Some(run), None) => {
            let dir = run.join(COMPONENT);
            let encoder = VisualEncoder::load(&dir).map_err(|e| failed(&dir, &e))?;
            let identity = weights_identity(&dir.join(hacr_nn::checkpoint::MODEL_FILE))?;
            Ok((Backbone::Compact(encoder), identity))
        }
        (None, None) => Err(OrchestratorError::Config(
            "give --encoder RUN or --resnet18 FILE".into(),
        )),
    }
}
