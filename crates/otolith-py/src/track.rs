//! The batch function `track`: a whole recording through one tracker, in Rust, without the
//! GIL and without copying the inputs.

use crate::params::{method_by_name, params_from_dict};
use crate::to_python_error;
use numpy::ndarray::{Array1, Array2, ArrayView, ArrayView2, Dimension};
use std::borrow::Cow;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use otolith::kinematics::PositionMethod;
use otolith::prediction::PredictionMethod;
use otolith::tracker::Counts;
use otolith::{Diagnostics, Output, Sample, Tracker, UnitQuaternion, Vector3};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// Per-sample outputs of a batch, one row each.
pub(crate) struct BatchOutput {
    /// Rows `w, x, y, z` (contiguous: one store per sample, no per-element index checks).
    pub quaternions: Vec<[f64; 4]>,
    pub angular_velocity_world: Vec<[f64; 3]>,
    /// Whether the per-sample diagnostics below are kept.
    pub with_diagnostics: bool,
    pub sample_skipped: Array1<bool>,
    pub gyro_rejected: Array1<bool>,
    pub accel_rejected: Array1<bool>,
    pub mag_rejected: Array1<bool>,
    pub at_rest: Array1<bool>,
    pub tilt_error_rad: Array1<f64>,
    pub yaw_error_rad: Array1<f64>,
    pub mag_reference_count: Array1<u32>,
}

impl BatchOutput {
    /// Room for `n` samples; the per-sample diagnostics arrays only `with_diagnostics`.
    fn new(n: usize, with_diagnostics: bool) -> Self {
        let m = if with_diagnostics { n } else { 0 };
        Self {
            // Filled by `push_motion` (not zeroed first).
            quaternions: Vec::with_capacity(n),
            angular_velocity_world: Vec::with_capacity(n),
            with_diagnostics,
            sample_skipped: Array1::from_elem(m, false),
            gyro_rejected: Array1::from_elem(m, false),
            accel_rejected: Array1::from_elem(m, false),
            mag_rejected: Array1::from_elem(m, false),
            at_rest: Array1::from_elem(m, false),
            tilt_error_rad: Array1::zeros(m),
            yaw_error_rad: Array1::zeros(m),
            mag_reference_count: Array1::zeros(m),
        }
    }

    /// The next row: the orientation and angular velocity (output frame).
    fn push_motion(&mut self, world_from_sensor: &UnitQuaternion<f64>, angular_velocity_world: &Vector3<f64>) {
        self.quaternions.push(quaternion_row(world_from_sensor));
        self.angular_velocity_world.push((*angular_velocity_world).into());
    }

    /// The next row, `i`, from a whole output, with its diagnostics when kept.
    fn push(&mut self, i: usize, output: &Output) {
        self.push_motion(&output.world_from_sensor, &output.angular_velocity_world());
        if !self.with_diagnostics {
            return;
        }
        let d = &output.diagnostics;
        self.sample_skipped[i] = d.sample_skipped;
        self.gyro_rejected[i] = d.gyro_rejected;
        self.accel_rejected[i] = d.accel_rejected;
        self.mag_rejected[i] = d.mag_rejected;
        self.at_rest[i] = d.at_rest;
        self.tilt_error_rad[i] = d.tilt_error_rad;
        self.yaw_error_rad[i] = d.yaw_error_rad;
        self.mag_reference_count[i] = d.mag_reference_count as u32;
    }

    /// The arrays as a dict, with the counts at the end of the batch.
    pub(crate) fn into_dict<'py>(self, py: Python<'py>, counts: &Counts) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        dict.set_item("quaternions", rows_array(self.quaternions).into_pyarray(py))?;
        dict.set_item("angular_velocity_world", rows_array(self.angular_velocity_world).into_pyarray(py))?;
        dict.set_item("counts", counts_dict(py, counts)?)?;
        if !self.with_diagnostics {
            return Ok(dict);
        }
        dict.set_item("sample_skipped", self.sample_skipped.into_pyarray(py))?;
        dict.set_item("gyro_rejected", self.gyro_rejected.into_pyarray(py))?;
        dict.set_item("accel_rejected", self.accel_rejected.into_pyarray(py))?;
        dict.set_item("mag_rejected", self.mag_rejected.into_pyarray(py))?;
        dict.set_item("at_rest", self.at_rest.into_pyarray(py))?;
        dict.set_item("tilt_error_rad", self.tilt_error_rad.into_pyarray(py))?;
        dict.set_item("yaw_error_rad", self.yaw_error_rad.into_pyarray(py))?;
        dict.set_item("mag_reference_count", self.mag_reference_count.into_pyarray(py))?;
        Ok(dict)
    }
}

/// A quaternion as a row `w, x, y, z`.
#[inline]
fn quaternion_row(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Rows of `N` values as an (rows, N) array, without copying.
fn rows_array<const N: usize>(rows: Vec<[f64; N]>) -> Array2<f64> {
    let n = rows.len();
    Array2::from_shape_vec((n, N), rows.into_flattened()).expect("n rows of N values")
}

/// One sample's diagnostics as a dict with the tracker's running counts after it (the
/// per-sample `Tracker.update` path).
pub(crate) fn diagnostics_dict<'py>(py: Python<'py>, d: &Diagnostics, counts: &Counts) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("sample_skipped", d.sample_skipped)?;
    dict.set_item("gyro_rejected", d.gyro_rejected)?;
    dict.set_item("accel_rejected", d.accel_rejected)?;
    dict.set_item("mag_rejected", d.mag_rejected)?;
    dict.set_item("at_rest", d.at_rest)?;
    dict.set_item("tilt_error_rad", d.tilt_error_rad)?;
    dict.set_item("yaw_error_rad", d.yaw_error_rad)?;
    dict.set_item("mag_reference_count", d.mag_reference_count)?;
    dict.set_item("counts", counts_dict(py, counts)?)?;
    Ok(dict)
}

pub(crate) fn counts_dict<'py>(py: Python<'py>, counts: &otolith::tracker::Counts) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("samples", counts.samples)?;
    dict.set_item("skipped_samples", counts.skipped_samples)?;
    dict.set_item("gaps", counts.gaps)?;
    dict.set_item("gyro_rejected", counts.gyro_rejected)?;
    dict.set_item("accel_rejected", counts.accel_rejected)?;
    dict.set_item("mag_rejected", counts.mag_rejected)?;
    dict.set_item("mag_calibrations", counts.mag_calibrations)?;
    Ok(dict)
}

/// A magnetometer row as a reading: three NaN mean "no reading this sample"; a row with
/// only some NaN is a bad reading, passed on for the tracker to count.
#[inline(always)]
pub(crate) fn mag_reading(mag: Vector3<f64>) -> Option<Vector3<f64>> {
    // `x == x` is `!x.is_nan()`; short-circuited, a reading costs one comparison (the
    // three `is_nan` were combined without branches, 14 instructions).
    #[allow(clippy::eq_op)]
    let some = mag.x == mag.x || mag.y == mag.y || mag.z == mag.z;
    some.then_some(mag)
}

/// The inputs of a batch, borrowed from numpy (copied only when not contiguous): rows of
/// three values one after the other.
pub(crate) struct BatchInput<'a> {
    pub gyro: Cow<'a, [f64]>,
    pub accel: Cow<'a, [f64]>,
    pub mag: Option<Cow<'a, [f64]>>,
    pub t_s: Option<Cow<'a, [f64]>>,
    pub rate_hz: f64,
    pub temperature_c: Option<Cow<'a, [f64]>>,
}

/// The values of an array in row-major order: borrowed when it is contiguous.
fn values<'a, D: Dimension>(array: ArrayView<'a, f64, D>) -> Cow<'a, [f64]> {
    match array.to_slice() {
        Some(values) => Cow::Borrowed(values),
        None => Cow::Owned(array.iter().copied().collect()),
    }
}

impl BatchInput<'_> {
    pub(crate) fn len(&self) -> usize {
        self.gyro.len() / 3
    }

    /// The samples in order, by an iterator whose `next` is always inlined: as a `Map`
    /// over zipped `chunks_exact` its `next` was called out of line once the pipeline was
    /// compiled into the batch's loop (`Tracker::advance_each`), 60 instructions a sample
    /// (docs/speed.md). `batch_input` checked the shapes: every input has `len()` rows.
    pub(crate) fn samples(&self) -> Samples<'_> {
        Samples {
            rows: self.rows(),
            mag: self.mag.as_deref().map(|m| m.chunks_exact(3)),
            t_s: self.t_s.as_deref().map(|t| t.iter()),
            temperature_c: self.temperature_c.as_deref().map(|t| t.iter()),
            rate_hz: self.rate_hz,
        }
    }

    /// [`BatchInput::samples`] of a batch without `t_s` and `temperature_c` (the times
    /// `i / rate_hz`, no temperature), as constants of the iterator.
    /// `MAG` must be whether the batch has magnetometer rows.
    pub(crate) fn samples_at_rate<const MAG: bool>(&self) -> SamplesAtRate<'_, MAG> {
        debug_assert!(self.t_s.is_none() && self.temperature_c.is_none() && self.mag.is_some() == MAG);
        SamplesAtRate { rows: self.rows(), mag: self.mag.as_deref().unwrap_or(&[]).chunks_exact(3), rate_hz: self.rate_hz }
    }

    fn rows(&self) -> Rows<'_> {
        Rows { gyro: self.gyro.chunks_exact(3), accel: self.accel.chunks_exact(3), i: 0 }
    }
}

/// The gyro and accelerometer rows of a [`BatchInput`] with their index: what both sample
/// iterators step through.
pub(crate) struct Rows<'a> {
    gyro: core::slice::ChunksExact<'a, f64>,
    accel: core::slice::ChunksExact<'a, f64>,
    i: usize,
}

impl Rows<'_> {
    /// The next index, gyro row and accelerometer row.
    #[inline(always)]
    fn next(&mut self) -> Option<(usize, Vector3<f64>, Vector3<f64>)> {
        let gyro = row(self.gyro.next()?)?;
        let accel = row(self.accel.next()?)?;
        let i = self.i;
        self.i = i + 1;
        Some((i, gyro, accel))
    }
}

/// The samples of a [`BatchInput`] without timestamps and temperatures, in order (see
/// [`BatchInput::samples_at_rate`]).
pub(crate) struct SamplesAtRate<'a, const MAG: bool> {
    rows: Rows<'a>,
    /// Read only when `MAG` (a 6D batch's samples then carry no reading, as a constant).
    mag: core::slice::ChunksExact<'a, f64>,
    rate_hz: f64,
}

impl<const MAG: bool> Iterator for SamplesAtRate<'_, MAG> {
    type Item = Sample;

    #[inline(always)]
    fn next(&mut self) -> Option<Sample> {
        let (i, gyro, accel) = self.rows.next()?;
        Some(Sample {
            t_s: i as f64 / self.rate_hz,
            gyro,
            accel,
            mag: if MAG { self.mag.next().and_then(row).and_then(mag_reading) } else { None },
            temperature_c: None,
        })
    }
}

/// The samples of a [`BatchInput`] in order (see [`BatchInput::samples`]).
pub(crate) struct Samples<'a> {
    rows: Rows<'a>,
    mag: Option<core::slice::ChunksExact<'a, f64>>,
    t_s: Option<core::slice::Iter<'a, f64>>,
    temperature_c: Option<core::slice::Iter<'a, f64>>,
    rate_hz: f64,
}

/// A row of three values as a vector (one length test; the rows of `chunks_exact(3)`
/// always pass it).
#[inline(always)]
fn row(values: &[f64]) -> Option<Vector3<f64>> {
    match *values {
        [x, y, z] => Some(Vector3::new(x, y, z)),
        _ => None,
    }
}

impl Iterator for Samples<'_> {
    type Item = Sample;

    #[inline(always)]
    fn next(&mut self) -> Option<Sample> {
        let (i, gyro, accel) = self.rows.next()?;
        Some(Sample {
            t_s: match self.t_s.as_mut() {
                Some(t) => t.next().copied().unwrap_or(f64::NAN),
                None => i as f64 / self.rate_hz,
            },
            gyro,
            accel,
            mag: self.mag.as_mut().and_then(|m| m.next()).and_then(row).and_then(mag_reading),
            temperature_c: self.temperature_c.as_mut().and_then(|t| t.next().copied()),
        })
    }
}

fn check_rows(name: &str, array: &ArrayView2<'_, f64>, n: usize, columns: usize) -> PyResult<()> {
    if array.nrows() != n || array.ncols() != columns {
        return Err(PyValueError::new_err(format!(
            "`{name}` must have shape ({n}, {columns}), got {:?}",
            array.shape()
        )));
    }
    Ok(())
}

/// Validates shapes and the time base of a batch.
pub(crate) fn batch_input<'a>(
    gyro: &'a PyReadonlyArray2<'_, f64>,
    accel: &'a PyReadonlyArray2<'_, f64>,
    mag: Option<&'a PyReadonlyArray2<'_, f64>>,
    t_s: Option<&'a PyReadonlyArray1<'_, f64>>,
    rate_hz: Option<f64>,
    temperature_c: Option<&'a PyReadonlyArray1<'_, f64>>,
) -> PyResult<BatchInput<'a>> {
    let gyro = gyro.as_array();
    let n = gyro.nrows();
    check_rows("gyro", &gyro, n, 3)?;
    let accel = accel.as_array();
    check_rows("accel", &accel, n, 3)?;
    let mag = mag.map(|m| m.as_array());
    if let Some(m) = &mag {
        check_rows("mag", m, n, 3)?;
    }
    let t_s = t_s.map(|t| t.as_array());
    if let Some(t) = &t_s {
        if t.len() != n {
            return Err(PyValueError::new_err(format!("`t_s` must have {n} entries, got {}", t.len())));
        }
    }
    let temperature_c = temperature_c.map(|t| t.as_array());
    if let Some(t) = &temperature_c {
        if t.len() != n {
            return Err(PyValueError::new_err(format!("`temperature_c` must have {n} entries, got {}", t.len())));
        }
    }
    let rate_hz = match (t_s.is_some(), rate_hz) {
        (true, None) => f64::NAN,
        (false, Some(rate)) if rate.is_finite() && rate > 0.0 => rate,
        (false, Some(_)) => return Err(PyValueError::new_err("`rate_hz` must be finite and > 0")),
        (false, None) => return Err(PyValueError::new_err("give either `rate_hz` or `t_s`")),
        (true, Some(_)) => return Err(PyValueError::new_err("give `rate_hz` or `t_s`, not both")),
    };
    Ok(BatchInput {
        gyro: values(gyro),
        accel: values(accel),
        mag: mag.map(values),
        t_s: t_s.map(values),
        rate_hz,
        temperature_c: temperature_c.map(values),
    })
}

/// The batch that reads only the orientation and angular velocity: the pipeline compiled
/// into this loop ([`Tracker::advance_each`]), in a function of its own (inlined into
/// `track`, whose other paths keep values in registers, it spilled more).
/// A recording at a fixed rate without temperatures (every BROAD batch) gets a copy of the
/// pipeline of its own, in which the absent timestamps and temperature are constants (the
/// temperature's tests and the bias table's temperature path gone, 25 instructions a
/// sample).
#[inline(never)]
fn track_motion(tracker: &mut Tracker, input: &BatchInput<'_>, output: &mut BatchOutput) {
    let push = |q: &UnitQuaternion<f64>, angular_velocity_world: &Vector3<f64>| output.push_motion(q, angular_velocity_world);
    if input.t_s.is_none() && input.temperature_c.is_none() {
        if input.mag.is_some() {
            tracker.advance_each(input.samples_at_rate::<true>(), push);
        } else {
            tracker.advance_each(input.samples_at_rate::<false>(), push);
        }
    } else {
        tracker.advance_each(input.samples(), push);
    }
}

/// Tracks a whole recording. See `otolith.track` for the documentation.
#[pyfunction]
#[pyo3(signature = (gyro, accel, mag=None, *, rate_hz=None, t_s=None, temperature_c=None, params=None, predict_s=None, predict_methods=None, position=None, calibration=None, diagnostics=true))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn track<'py>(
    py: Python<'py>,
    gyro: PyReadonlyArray2<'py, f64>,
    accel: PyReadonlyArray2<'py, f64>,
    mag: Option<PyReadonlyArray2<'py, f64>>,
    rate_hz: Option<f64>,
    t_s: Option<PyReadonlyArray1<'py, f64>>,
    temperature_c: Option<PyReadonlyArray1<'py, f64>>,
    params: Option<Bound<'py, PyDict>>,
    predict_s: Option<f64>,
    predict_methods: Option<Vec<String>>,
    position: Option<&str>,
    calibration: Option<&str>,
    diagnostics: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let mut params = params_from_dict(params.as_ref())?;
    if let Some(name) = position {
        params.position = Some(method_by_name::<PositionMethod>(name)?);
    }
    let mut methods: Vec<(String, PredictionMethod)> = Vec::new();
    if let Some(horizon) = predict_s {
        // Checked once here, so that the per-sample predictions below cannot fail.
        if !(horizon.is_finite() && horizon >= 0.0) {
            return Err(to_python_error(otolith::Error::InvalidParameter {
                field: "horizon_s",
                reason: "must be finite and >= 0",
            }));
        }
        let names = predict_methods.unwrap_or_else(|| vec!["default".to_owned()]);
        for name in names {
            let method = if name == "default" { params.prediction.method } else { method_by_name::<PredictionMethod>(&name)? };
            methods.push((name, method));
        }
    } else if predict_methods.is_some() {
        return Err(PyValueError::new_err("`predict_methods` needs `predict_s`"));
    }
    let with_position = params.position.is_some();
    let mut tracker = Tracker::new(params).map_err(to_python_error)?;
    if let Some(text) = calibration {
        tracker.set_calibration(&crate::calibration::parse(text, "calibration")?).map_err(to_python_error)?;
    }
    // A batch without predictions does not pay for the predictor's history.
    tracker.set_prediction_history(predict_s.is_some());
    let input = batch_input(&gyro, &accel, mag.as_ref(), t_s.as_ref(), rate_hz, temperature_c.as_ref())?;
    let n = input.len();
    let (output, predicted, positions) = py.detach(|| {
        let mut output = BatchOutput::new(n, diagnostics);
        let mut predicted: Vec<Vec<[f64; 4]>> = methods.iter().map(|_| Vec::with_capacity(n)).collect();
        let mut positions = Array2::<f64>::zeros((if with_position { n } else { 0 }, 3));
        let horizon = predict_s.unwrap_or(0.0);
        if !(diagnostics || with_position) && methods.is_empty() {
            // Only the orientation is asked for: the pipeline compiled into the loop.
            track_motion(&mut tracker, &input, &mut output);
            return (output, predicted, positions);
        }
        for (i, sample) in input.samples().enumerate() {
            if !(diagnostics || with_position) {
                // Only the orientation is asked for: no per-sample Output.
                tracker.advance(&sample);
                let (q, angular_velocity_world) = tracker.motion();
                output.push_motion(&q, &angular_velocity_world);
                for ((_, method), array) in methods.iter().zip(predicted.iter_mut()) {
                    let q = tracker.predict_with(*method, horizon).map_or(q, |p| p.world_from_sensor);
                    array.push(quaternion_row(&q));
                }
                continue;
            }
            let o = tracker.update(&sample);
            output.push(i, &o);
            for ((_, method), array) in methods.iter().zip(predicted.iter_mut()) {
                let q = tracker.predict_with(*method, horizon).map_or(o.world_from_sensor, |p| p.world_from_sensor);
                array.push(quaternion_row(&q));
            }
            if let Some(p) = o.position {
                for j in 0..3 {
                    positions[(i, j)] = p[j];
                }
            }
        }
        (output, predicted, positions)
    });
    let t = match &input.t_s {
        Some(t) => Array1::from(t.to_vec()),
        None => Array1::from_iter((0..n).map(|i| i as f64 / input.rate_hz)),
    };
    let dict = output.into_dict(py, &tracker.state().counts)?;
    dict.set_item("t_s", t.into_pyarray(py))?;
    dict.set_item("calibration_json", crate::calibration::to_json(&tracker.calibration())?)?;
    if predict_s.is_some() {
        let by_method = PyDict::new(py);
        for ((name, _), array) in methods.iter().zip(predicted) {
            by_method.set_item(name, rows_array(array).into_pyarray(py))?;
        }
        dict.set_item("predicted", by_method)?;
        dict.set_item("predict_s", predict_s)?;
    }
    if with_position {
        dict.set_item("position", positions.into_pyarray(py))?;
    }
    Ok(dict)
}
