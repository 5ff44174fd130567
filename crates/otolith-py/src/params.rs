//! `otolith::Params` ⇄ a nested Python dict with the same field names.

use crate::to_python_error;
use otolith::gyro_integration::IntegrationMethod;
use otolith::Params;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Reads or writes one field of a params struct under a dotted name.
macro_rules! fields {
    ($dict:expr, $target:expr, $prefix:literal, $mode:ident, [$($field:ident),* $(,)?]) => {
        $( fields!(@$mode $dict, $target, $prefix, $field); )*
    };
    (@read $dict:expr, $target:expr, $prefix:literal, $field:ident) => {
        if let Some(value) = $dict.get_item(stringify!($field))? {
            $target.$field = value.extract().map_err(|_| {
                PyValueError::new_err(format!(
                    "parameter `{}{}` has the wrong type", $prefix, stringify!($field)
                ))
            })?;
        }
    };
    (@write $dict:expr, $target:expr, $prefix:literal, $field:ident) => {
        $dict.set_item(stringify!($field), $target.$field)?;
    };
}

/// The fields of each nested struct, listed once for reading and writing.
macro_rules! all_fields {
    ($mode:ident, $dict:expr, $params:expr, $py:expr) => {{
        fields!($dict, $params, "", $mode, [
            tilt_correction, yaw_correction, learn_gyro_bias, motion_bias_time_constant_s,
            max_motion_bias_rad_s, max_rate_for_motion_bias_rad_s, motion_bias_from_yaw,
            auto_mag_calibration,
            max_dt_s, gyro_range_rad_s, accel_range_mps2, mag_range_ut,
            heading_alignment_window_s,
        ]);
        let tilt = nested!($mode, $dict, "tilt", $py);
        fields!(tilt, $params.tilt, "tilt.", $mode, [
            time_constant_s, startup_time_constant_s, startup_s, norm_tolerance_mps2,
            change_threshold_mps2, change_time_constant_s, gravity_mps2,
        ]);
        let yaw = nested!($mode, $dict, "yaw", $py);
        fields!(yaw, $params.yaw, "yaw.", $mode, [
            time_constant_s, reference_radius_rad, reference_spacing_rad, max_references,
            dip_tolerance_rad, magnitude_tolerance, min_horizontal_field_ut,
            reference_timeout_s, max_rate_for_reference_rad_s, max_mag_interval_s,
        ]);
    }};
}

macro_rules! nested {
    (read, $dict:expr, $name:literal, $py:expr) => {
        match $dict.get_item($name)? {
            Some(value) => value.cast_into::<PyDict>().map_err(|_| {
                PyValueError::new_err(concat!("parameter `", $name, "` must be a dict"))
            })?,
            None => PyDict::new($py),
        }
    };
    (write, $dict:expr, $name:literal, $py:expr) => {{
        let nested = PyDict::new($py);
        $dict.set_item($name, &nested)?;
        nested
    }};
}

const TOP_LEVEL: &[&str] = &[
    "integration", "tilt_correction", "yaw_correction", "learn_gyro_bias",
    "motion_bias_time_constant_s", "max_motion_bias_rad_s", "max_rate_for_motion_bias_rad_s",
    "motion_bias_from_yaw",
    "auto_mag_calibration", "max_dt_s", "gyro_range_rad_s", "accel_range_mps2",
    "mag_range_ut", "heading_alignment_window_s", "tilt", "yaw",
];

/// `Params` from a nested dict; unknown keys are an error naming them.
pub(crate) fn params_from_dict(py: Python<'_>, dict: Option<&Bound<'_, PyDict>>) -> PyResult<Params> {
    let mut params = Params::default();
    let Some(dict) = dict else { return Ok(params) };
    let defaults = params_to_dict(py, &params)?;
    check_known_keys(dict, &defaults, "")?;
    if let Some(method) = dict.get_item("integration")? {
        let name: String = method.extract()?;
        params.integration = match name.as_str() {
            "euler" => IntegrationMethod::Euler,
            "trapezoidal" => IntegrationMethod::Trapezoidal,
            "coning" | "coning_corrected" => IntegrationMethod::ConingCorrected,
            _ => {
                return Err(to_python_error(otolith::Error::InvalidParameter {
                    field: "integration",
                    reason: "must be \"euler\", \"trapezoidal\" or \"coning\"",
                }))
            }
        };
    }
    all_fields!(read, dict, params, py);
    params.validate().map_err(to_python_error)?;
    Ok(params)
}

fn check_known_keys(dict: &Bound<'_, PyDict>, known: &Bound<'_, PyDict>, prefix: &str) -> PyResult<()> {
    for (key, value) in dict.iter() {
        let name: String = key.extract()?;
        let Some(expected) = known.get_item(&name)? else {
            return Err(PyValueError::new_err(format!("unknown parameter `{prefix}{name}`")));
        };
        if let (Ok(sub), Ok(expected_sub)) = (value.cast::<PyDict>(), expected.cast::<PyDict>()) {
            check_known_keys(sub, expected_sub, &format!("{prefix}{name}."))?;
        }
    }
    debug_assert!(TOP_LEVEL.iter().all(|k| known.contains(k).unwrap_or(false)));
    Ok(())
}

/// A nested dict of every parameter.
pub(crate) fn params_to_dict<'py>(py: Python<'py>, params: &Params) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    let method = match params.integration {
        IntegrationMethod::Euler => "euler",
        IntegrationMethod::Trapezoidal => "trapezoidal",
        IntegrationMethod::ConingCorrected => "coning",
    };
    dict.set_item("integration", method)?;
    all_fields!(write, dict, params, py);
    Ok(dict)
}

/// The default parameters as a nested dict (units in the names).
#[pyfunction]
pub(crate) fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    params_to_dict(py, &Params::default())
}
