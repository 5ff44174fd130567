//! `otolith::Params` ⇄ a nested Python dict with the same field names, through the core's
//! serde form (`otolith::serde_forms`): no field or name is listed here.

use crate::{to_python_error, InvalidParameterError};
use otolith::serde_forms::Named;
use otolith::Params;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// `Params` from a nested dict (missing keys keep their defaults), validated. Unknown keys,
/// wrong types and bad names raise `InvalidParameterError` naming the field's dotted path.
pub(crate) fn params_from_dict(dict: Option<&Bound<'_, PyDict>>) -> PyResult<Params> {
    let Some(dict) = dict else { return Ok(Params::default()) };
    let mut depythonizer = pythonize::Depythonizer::from_object(dict.as_any());
    let params: Params = serde_path_to_error::deserialize(&mut depythonizer).map_err(|error| {
        let path = error.path().to_string();
        let reason = error.into_inner().to_string();
        parameter_error(&path, &reason)
    })?;
    params.validate().map_err(to_python_error)?;
    Ok(params)
}

/// The error of a field that could not be read: `path` is the dotted path serde reached
/// (including an unknown key), `reason` serde's message.
fn parameter_error(path: &str, reason: &str) -> PyErr {
    let field = path.trim_start_matches('.').to_owned();
    let message = if reason.starts_with("unknown field `") {
        format!("unknown parameter `{field}`")
    } else {
        format!("parameter `{field}`: {reason}")
    };
    let error = InvalidParameterError::new_err(message);
    Python::attach(|py| {
        let _ = error.value(py).setattr("field", field);
    });
    error
}

/// A nested dict of every parameter.
pub(crate) fn params_to_dict<'py>(py: Python<'py>, params: &Params) -> PyResult<Bound<'py, PyDict>> {
    let object = pythonize::pythonize(py, params).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(object.cast_into::<PyDict>()?)
}

/// A method by its name (an error naming the kind and the names otherwise).
pub(crate) fn method_by_name<T: Named>(name: &str) -> PyResult<T> {
    T::from_name(name).ok_or_else(|| {
        let one_of = otolith::serde_forms::OneOf::<T>(core::marker::PhantomData);
        pyo3::exceptions::PyValueError::new_err(format!("unknown {} `{name}`: use {one_of}", T::WHAT))
    })
}

/// The default parameters as a nested dict (units in the names).
#[pyfunction]
pub(crate) fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    params_to_dict(py, &Params::default())
}
