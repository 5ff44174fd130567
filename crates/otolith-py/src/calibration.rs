//! The device calibration file (`otolith::device_calibration`) as JSON text, and the
//! magnetometer fits behind `otolith calibrate`.
//!
//! JSON is read with `serde_json` through `serde_path_to_error`, so a malformed file is
//! refused with the path of the offending key (`gyro.bias_table.bins[2].weight_s`); the
//! values are then checked by `DeviceCalibration::validate`, which names the field.

use crate::to_python_error;
use numpy::PyReadonlyArray2;
use otolith::device_calibration::{DeviceCalibration, MagFitMethod};
use crate::params::method_by_name;
use otolith::mag_calibration::{direction_coverage, MagCalibration};
use otolith::Vector3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// A calibration read from `text` and validated; errors start with `source` (a file name).
pub(crate) fn parse(text: &str, source: &str) -> PyResult<DeviceCalibration> {
    if !text.trim_start().starts_with('{') {
        return Err(PyValueError::new_err(format!("{source}: not a device calibration (expected a JSON object)")));
    }
    let mut deserializer = serde_json::Deserializer::from_str(text);
    let calibration: DeviceCalibration = serde_path_to_error::deserialize(&mut deserializer).map_err(|error| {
        let path = error.path().to_string();
        let inner = error.into_inner();
        let corrupt = inner.is_syntax() || inner.is_eof();
        if !matches!(path.as_str(), "." | "?" | "") {
            PyValueError::new_err(format!("{source}: field `{path}`: {inner}"))
        } else if corrupt {
            PyValueError::new_err(format!("{source}: not valid JSON (corrupt or cut short): {inner}"))
        } else {
            PyValueError::new_err(format!("{source}: not a device calibration: {inner}"))
        }
    })?;
    deserializer
        .end()
        .map_err(|error| PyValueError::new_err(format!("{source}: text after the calibration: {error}")))?;
    calibration.validate().map_err(|error| PyValueError::new_err(format!("{source}: {error}")))?;
    Ok(calibration)
}

/// The calibration as indented JSON.
pub(crate) fn to_json(calibration: &DeviceCalibration) -> PyResult<String> {
    serde_json::to_string_pretty(calibration).map_err(|error| PyValueError::new_err(error.to_string()))
}

/// Reads, validates and merges calibration files: `texts[i]` is the JSON of the file named
/// `sources[i]`; later files override earlier ones section by section. Returns the merged
/// calibration as JSON. Raises ValueError naming the file and the field.
#[pyfunction]
pub(crate) fn merge_calibrations(texts: Vec<String>, sources: Vec<String>) -> PyResult<String> {
    if texts.len() != sources.len() {
        return Err(PyValueError::new_err("`texts` and `sources` must have the same length"));
    }
    let mut merged = DeviceCalibration::new();
    for (text, source) in texts.iter().zip(&sources) {
        merged = merged.merged(&parse(text, source)?);
    }
    merged.validate().map_err(to_python_error)?;
    to_json(&merged)
}

/// The calibration to save over `saved` (JSON, or None when there is no file yet) after a
/// session that learned `learned` (JSON): `DeviceCalibration::improved_by`, the one rule
/// (better magnetometer fit, bias table merged per bin, the rest kept). Both are validated;
/// returns the result as JSON. Raises ValueError naming the input and the field.
#[pyfunction]
#[pyo3(signature = (saved, learned))]
pub(crate) fn improve_calibration(saved: Option<&str>, learned: &str) -> PyResult<String> {
    let saved = saved.map(|text| parse(text, "saved calibration")).transpose()?.unwrap_or_default();
    let improved = saved.improved_by(&parse(learned, "learned calibration")?);
    improved.validate().map_err(to_python_error)?;
    to_json(&improved)
}

fn points_of(points: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Vector3<f64>>> {
    let array = points.as_array();
    if array.ncols() != 3 {
        return Err(PyValueError::new_err(format!("`points` must be (N, 3), got {:?}", array.shape())));
    }
    Ok(array.rows().into_iter().map(|row| Vector3::new(row[0], row[1], row[2])).collect())
}

/// Fits raw magnetometer readings (N, 3), µT, with the method "ellipsoid" (least squares,
/// hard and soft iron) or "four_point_sphere" (the paper's sphere through four
/// well-separated readings, hard iron only; its quality is measured on all readings).
/// Returns the `mag` section of a calibration file as JSON. Raises FitError when the
/// readings do not determine the fit.
#[pyfunction]
pub(crate) fn fit_mag(py: Python<'_>, points: PyReadonlyArray2<'_, f64>, method: &str) -> PyResult<String> {
    let points = points_of(&points)?;
    let method = method_by_name::<MagFitMethod>(method)?;
    let section = py.detach(|| method.fit(&points)).map_err(to_python_error)?;
    serde_json::to_string(&section).map_err(|error| PyValueError::new_err(error.to_string()))
}

/// Direction coverage in [0, 1] of raw readings (N, 3) after removing `hard_iron_ut`
/// (`otolith::mag_calibration::direction_coverage`): how much of the sphere of field
/// directions the readings have seen.
#[pyfunction]
pub(crate) fn mag_coverage(points: PyReadonlyArray2<'_, f64>, hard_iron_ut: [f64; 3]) -> PyResult<f64> {
    let points = points_of(&points)?;
    Ok(direction_coverage(&MagCalibration::from_offset(hard_iron_ut.into()), &points))
}
