//! `simulate`: a seeded session of the head-motion simulator as numpy arrays.
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Placeholder until the simulator lands.
#[pyfunction]
#[pyo3(signature = (seed=1))]
pub(crate) fn simulate(py: Python<'_>, seed: u64) -> PyResult<Bound<'_, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("seed", seed)?;
    Ok(dict)
}
