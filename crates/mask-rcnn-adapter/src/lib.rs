//! Object masks for hacr's interaction policies: implementations of
//! [`ObjectMasker`](hacr_types::ObjectMasker) and the rule that picks one instance.
//!
//! - [`OracleMasker`]: the ground-truth instances an environment adds to its observations when
//!   asked to (upper bounds, ablations, tests); it ignores the RGB.
//! - [`LearnedMasker`]: a small fully convolutional segmenter trained on rendered frames (see
//!   [`segmenter`]); its region proposals are the connected regions of cells one class wins, and
//!   a queried class scores every proposal by its mean probability there, or by the
//!   probability a second-stage [`regions::RegionHead`] gives it.
//! - [`ExternalMasker`]: a separate detector process (a real Mask R-CNN, say) spoken to over the
//!   JSON-lines protocol below, started once and kept for every frame.
//! - [`TrueProposals`]: the learned masker's scoring over the true instances, a diagnostic.
//! - [`evaluation`]: scoring a masker at expert interactions (hits and misses by class group and
//!   by the target's area, IoU), for any masker behind the trait.
//! - [`InstanceChoice`]: hacr-model.md §10's rule: no instance of the class is an explicit
//!   `None` (a failed attempt, never an empty mask); a class other than the previous one in this
//!   invocation (which starts at background) takes the highest score; the same class takes the
//!   instance whose centroid is nearest the previous mask's; an optional minimum score.
//!
//! # The detector protocol
//!
//! One JSON object per line each way, over the detector's stdin and stdout (its stderr is left
//! to the terminal). A request:
//!
//! ```json
//! {"id": 7, "class": "Apple", "size": 300, "rgb": "<base64 of size*size*3 bytes>"}
//! ```
//!
//! `rgb` is the frame row-major, three bytes (R, G, B) per pixel, in standard base64 with
//! padding. The reply carries the same id and either the instances or an error:
//!
//! ```json
//! {"id": 7, "instances": [{"class": "Apple", "score": 0.92, "runs": [[4512, 9], [4812, 11]]}]}
//! {"id": 7, "error": "model not loaded"}
//! ```
//!
//! `class` is a name of hacr's object vocabulary; `runs` are `[start, length]` runs over the
//! row-major flattened frame (ALFRED's own mask encoding; a run may wrap onto the next row).
//! A detector may return instances of other classes too; the adapter keeps the requested class.
//! The bundled `hacr-colour-key-detector` is a minimal peer of this protocol.

mod any;
mod error;
pub mod evaluation;
mod external;
mod learned;
mod oracle;
mod protocol;
pub mod regions;
pub mod segmenter;
mod select;

pub use any::{AnyMasker, ExternalCommand};
pub use error::MaskerError;
pub use external::ExternalMasker;
pub use learned::{
    epoch_metrics, LearnedMasker, MaskerEpoch, MaskerTrainConfig, SegSample, TrueProposals,
    COMPONENT, DEFAULT_THRESHOLD,
};
pub use oracle::{OracleMasker, TargetMasker};
pub use protocol::{Reply, ReplyInstance, Request};
pub use select::InstanceChoice;
