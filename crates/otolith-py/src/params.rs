//! `otolith::Params` ⇄ a nested Python dict with the same field names.

use crate::to_python_error;
use otolith::gyro_integration::IntegrationMethod;
use otolith::{Matrix3, Params};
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
            max_motion_bias_rad_s, max_rate_for_motion_bias_rad_s,
            auto_mag_calibration,
            max_dt_s, gyro_range_rad_s, accel_range_mps2, mag_range_ut,
            heading_alignment_window_s, mag_calibration_interval_s,
        ]);
        let tilt = nested!($mode, $dict, "tilt", $py);
        fields!(tilt, $params.tilt, "tilt.", $mode, [
            time_constant_s, norm_tolerance_mps2, change_threshold_mps2, change_time_constant_s,
            gravity_mps2, average_time_constant_s,
        ]);
        let yaw = nested!($mode, $dict, "yaw", $py);
        fields!(yaw, $params.yaw, "yaw.", $mode, [
            time_constant_s, max_correction_rate_rad_s, anchor_s, field_time_constant_s,
            dip_tolerance_rad, magnitude_tolerance, min_horizontal_field_ut, max_rejection_s,
            max_mag_interval_s,
        ]);
        let mag_plausibility = nested!($mode, $dict, "mag_plausibility", $py);
        fields!(mag_plausibility, $params.mag_plausibility, "mag_plausibility.", $mode, [
            max_spread_fraction, separation_ut, max_kept_spread_fraction,
        ]);
        let gyro_calibration = nested!($mode, $dict, "gyro_calibration", $py);
        fields!(gyro_calibration, $params.gyro_calibration, "gyro_calibration.", $mode, [
            rest_window_s, rest_filter_time_constant_s, rest_noise_time_constant_s,
            rest_gyro_threshold_rad_s,
            rest_accel_threshold_mps2, rest_tilt_threshold_rad, max_bias_rad_s,
            bias_time_constant_s, bias_prior_weight_s, temperature_min_c, bin_width_c, bin_count,
        ]);
        let mag_calibration = nested!($mode, $dict, "mag_calibration", $py);
        fields!(mag_calibration, $params.mag_calibration, "mag_calibration.", $mode, [
            capacity, min_points, min_separation_ut, max_rms_residual_fraction, min_coverage,
            min_sphere_coverage,
            max_offset_uncertainty_fraction, min_field_ut, max_field_ut, max_axis_ratio,
            refit_interval, min_improvement_fraction, uncertainty_improvement_ratio,
            mismatch_window_readings, use_ellipsoid,
        ]);
        let prediction = nested!($mode, $dict, "prediction", $py);
        fields!(prediction, $params.prediction, "prediction.", $mode, [
            window_s, order, slow_rate_rad_s, max_gap_s, adaptive_window_min_s,
            adaptive_window_max_s, score_horizon_s, score_time_constant_s, damping_lag_s,
            damping_time_constant_s, damping_prior_s, damping_accel_floor_rad_s2, damping_min_s,
            damping_max_s, learn_time_constant_s, learn_ridge, selection_power, score_interval_s,
        ]);
        prediction_method!($mode, prediction, $params);
        let position_model = nested!($mode, $dict, "position_model", $py);
        fields!(position_model, $params.position_model, "position_model.", $mode, [
            neck_vertical_m, neck_forward_m, torso_length_m, max_torso_lean_rad,
            velocity_decay_time_constant_s, torso_return_time_constant_s,
            accel_bias_time_constant_s, accel_offset_time_constant_s,
            radial_velocity_time_constant_s, gravity_mps2,
        ]);
    }};
}

/// `prediction.method` by name ("none", "constant_rate", "constant_acceleration", "adaptive").
macro_rules! prediction_method {
    (read, $dict:expr, $params:expr) => {
        if let Some(name) = $dict.get_item("method")? {
            let name: String = name.extract()?;
            $params.prediction.method = crate::track::prediction_method(&name)?;
        }
    };
    (write, $dict:expr, $params:expr) => {
        $dict.set_item("method", $params.prediction.method.name())?;
    };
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
    if let Some(position) = dict.get_item("position")? {
        params.position = if position.is_none() {
            None
        } else {
            let name: String = position
                .extract()
                .map_err(|_| PyValueError::new_err("parameter `position` must be \"neck\", \"torso\", \"integrate\" or None"))?;
            Some(crate::track::position_method(&name)?)
        };
    }
    if let Some(offset) = dict.get_item("accel_offset_mps2")? {
        let offset: [f64; 3] = offset
            .extract()
            .map_err(|_| PyValueError::new_err("parameter `accel_offset_mps2` must be 3 numbers"))?;
        params.accel_offset_mps2 = offset.into();
    }
    if let Some(scale) = dict.get_item("gyro_scale")? {
        if !scale.is_none() {
            let rows: [[f64; 3]; 3] = scale
                .extract()
                .map_err(|_| PyValueError::new_err("parameter `gyro_scale` must be a 3x3 matrix (rows) or None"))?;
            params.gyro_scale = Some(Matrix3::from_fn(|i, j| rows[i][j]));
        }
    }
    if let Some(calibration) = dict.get_item("initial_mag_calibration")? {
        if !calibration.is_none() {
            let (offset, rows): ([f64; 3], [[f64; 3]; 3]) = calibration.extract().map_err(|_| {
                PyValueError::new_err(
                    "parameter `initial_mag_calibration` must be (offset [3] µT, soft_iron 3x3 rows) or None",
                )
            })?;
            params.initial_mag_calibration = Some(otolith::mag_calibration::MagCalibration {
                offset: offset.into(),
                soft_iron: Matrix3::from_fn(|i, j| rows[i][j]),
            });
        }
    }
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
    let scale = params.gyro_scale.map(|k| [0, 1, 2].map(|i| [k[(i, 0)], k[(i, 1)], k[(i, 2)]]));
    dict.set_item("gyro_scale", scale)?;
    dict.set_item("accel_offset_mps2", <[f64; 3]>::from(params.accel_offset_mps2))?;
    dict.set_item("position", params.position.map(|m| m.name()))?;
    let mag = params.initial_mag_calibration.map(|c| {
        let s = c.soft_iron;
        (<[f64; 3]>::from(c.offset), [0, 1, 2].map(|i| [s[(i, 0)], s[(i, 1)], s[(i, 2)]]))
    });
    dict.set_item("initial_mag_calibration", mag)?;
    Ok(dict)
}

/// The default parameters as a nested dict (units in the names).
#[pyfunction]
pub(crate) fn default_params(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    params_to_dict(py, &Params::default())
}
