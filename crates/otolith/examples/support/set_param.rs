//! `--set NAME=VALUE` for the examples (`heading_eval`), through the parameters' serde form: any field,
//! nested by dots (`tilt.time_constant_s=2`), no hand-kept list of names.

use serde::de::DeserializeOwned;
use serde::Serialize;

/// Sets the field at the dotted `NAME` of `params` to `VALUE` (JSON: a number, `true`,
/// `null`, `[1, 2, 3]`; anything that is not JSON is taken as a string, e.g. a method name).
pub fn set_param<T: Serialize + DeserializeOwned>(params: &mut T, assignment: &str) -> Result<(), String> {
    let (name, text) = assignment.split_once('=').ok_or_else(|| format!("NAME=VALUE expected, got {assignment}"))?;
    let value = serde_json::from_str(text).unwrap_or_else(|_| serde_json::Value::String(text.to_owned()));
    let mut tree = serde_json::to_value(&*params).map_err(|e| e.to_string())?;
    let mut slot = &mut tree;
    for key in name.split('.') {
        slot = slot
            .as_object_mut()
            .and_then(|object| object.get_mut(key))
            .ok_or_else(|| format!("unknown parameter `{name}`"))?;
    }
    *slot = value;
    *params = serde_json::from_value(tree).map_err(|e| format!("parameter `{name}`: {e}"))?;
    Ok(())
}
