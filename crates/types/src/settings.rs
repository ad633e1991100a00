//! Settings changed on the command line as `FIELD=VALUE` (`--set`), over any serde structure.

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

use crate::TypesError;

/// `value` with each of `sets` (`FIELD=VALUE`, nested fields joined by dots, e.g.
/// `master.epochs`) set to the value read as JSON, else as a string. A setting without `=`, a
/// field `value` does not have and a value of the wrong type are refused, naming the setting
/// and `flag`, the option that gave it.
pub fn with_settings<T: Serialize + DeserializeOwned>(
    value: T,
    sets: &[String],
    flag: &str,
) -> Result<T, TypesError> {
    let refuse = |message: String| TypesError::Setting(message);
    let mut tree = serde_json::to_value(&value).map_err(|e| refuse(e.to_string()))?;
    for set in sets {
        let (path, raw) = set
            .split_once('=')
            .ok_or_else(|| refuse(format!("{flag} {set:?}: give FIELD=VALUE")))?;
        let mut at = &mut tree;
        for key in path.split('.') {
            at = at
                .get_mut(key)
                .ok_or_else(|| refuse(format!("{flag} {set:?}: there is no field {path:?}")))?;
        }
        *at = serde_json::from_str(raw).unwrap_or_else(|_| Value::String(raw.into()));
    }
    serde_json::from_value(tree)
        .map_err(|e| refuse(format!("{flag}: a value of the wrong type: {e}")))
}
