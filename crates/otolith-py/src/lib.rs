//! Python bindings of otolith: the module `otolith._otolith`.
//!
//! The only place PyO3 appears. Arrays are float64 numpy arrays; quaternions are w-first
//! `[w, x, y, z]` `world_from_sensor`. Errors of the core map to Python exceptions:
//! `InvalidParameterError` (a `ValueError` naming the field), `FitError`.

mod calibration;
mod live;
mod params;
mod recording;
mod simulate;
mod soak;
mod speed;
mod track;
mod tracker;

use pyo3::prelude::*;

pyo3::create_exception!(
    _otolith,
    OtolithError,
    pyo3::exceptions::PyValueError,
    "Base of otolith's errors."
);
pyo3::create_exception!(
    _otolith,
    InvalidParameterError,
    OtolithError,
    "A parameter is out of range; `.field` names it."
);
pyo3::create_exception!(_otolith, FitError, OtolithError, "A calibration fit failed or was rejected.");

/// Maps a core error onto the Python exception that explains it.
pub(crate) fn to_python_error(error: otolith::Error) -> PyErr {
    match error {
        otolith::Error::InvalidParameter { field, .. } => Python::attach(|py| {
            let exception = InvalidParameterError::new_err(error.to_string());
            let _ = exception.value(py).setattr("field", field);
            exception
        }),
        otolith::Error::Parse { .. } => OtolithError::new_err(error.to_string()),
        _ => FitError::new_err(error.to_string()),
    }
}

/// Every name of a named enum, in order (for the CLI's choices).
fn names<T: otolith::serde_forms::Named>() -> Vec<&'static str> {
    T::ALL.iter().map(|v| v.name()).collect()
}

#[pymodule]
fn _otolith(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("OtolithError", py.get_type::<OtolithError>())?;
    m.add("InvalidParameterError", py.get_type::<InvalidParameterError>())?;
    m.add("FitError", py.get_type::<FitError>())?;
    m.add_function(wrap_pyfunction!(params::default_params, m)?)?;
    m.add_function(wrap_pyfunction!(track::track, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(soak::soak, m)?)?;
    m.add_function(wrap_pyfunction!(speed::speed, m)?)?;
    m.add_function(wrap_pyfunction!(calibration::merge_calibrations, m)?)?;
    m.add_function(wrap_pyfunction!(calibration::improve_calibration, m)?)?;
    m.add_function(wrap_pyfunction!(calibration::fit_mag, m)?)?;
    m.add_function(wrap_pyfunction!(calibration::mag_coverage, m)?)?;
    m.add_function(wrap_pyfunction!(live::live, m)?)?;
    m.add_function(wrap_pyfunction!(live::bench_live, m)?)?;
    m.add_function(wrap_pyfunction!(live::devices, m)?)?;
    m.add_class::<tracker::PyTracker>()?;
    m.add("RecordingFormatError", py.get_type::<recording::RecordingFormatError>())?;
    m.add_function(wrap_pyfunction!(recording::read_recording, m)?)?;
    m.add_function(wrap_pyfunction!(recording::track_recording, m)?)?;
    m.add_function(wrap_pyfunction!(recording::recording_columns, m)?)?;
    m.add_class::<recording::PyLayout>()?;
    m.add("ORIENTATION_DIAGNOSTICS", recording::OutputLayout::DIAGNOSTICS.to_vec())?;
    m.add("LONG_HORIZON_S", otolith::prediction::LONG_HORIZON_S)?;
    m.add("CALIBRATION_FORMAT", otolith::device_calibration::FORMAT_NAME)?;
    m.add("CALIBRATION_VERSION", otolith::device_calibration::FORMAT_VERSION)?;
    m.add("SIMULATOR_PRESETS", otolith_sim::PRESET_NAMES.to_vec())?;
    m.add("POSITION_METHODS", names::<otolith::kinematics::PositionMethod>())?;
    m.add("PREDICTION_METHODS", names::<otolith::prediction::PredictionMethod>())?;
    m.add("INTEGRATION_METHODS", names::<otolith::gyro_integration::IntegrationMethod>())?;
    m.add("OUTPUT_FRAMES", names::<otolith_io::output_frame::OutputFrame>())?;
    m.add("RECENTRE_MODES", names::<otolith_io::Recentre>())?;
    m.add(
        "MAG_FIT_METHODS",
        otolith::device_calibration::MagFitMethod::OF_READINGS.map(otolith::serde_forms::Named::name).to_vec(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
