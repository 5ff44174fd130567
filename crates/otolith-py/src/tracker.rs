//! The per-sample `Tracker` class.

use crate::params::{method_by_name, params_from_dict, params_to_dict};
use crate::to_python_error;
use crate::track::{counts_dict, diagnostics_dict, mag_reading};
use otolith::{Sample, Tracker, Vector3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A head tracker fed one sample at a time.
#[pyclass(name = "Tracker", module = "otolith._otolith", subclass)]
pub(crate) struct PyTracker {
    inner: Tracker,
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (params=None))]
    fn new(params: Option<Bound<'_, PyDict>>) -> PyResult<Self> {
        let params = params_from_dict(params.as_ref())?;
        Ok(Self { inner: Tracker::new(params).map_err(to_python_error)? })
    }

    /// Processes one sample; returns (quaternion [w,x,y,z], angular velocity (world,
    /// rad/s), diagnostics dict).
    #[pyo3(signature = (t_s, gyro, accel, mag=None, temperature_c=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        t_s: f64,
        gyro: [f64; 3],
        accel: [f64; 3],
        mag: Option<[f64; 3]>,
        temperature_c: Option<f64>,
    ) -> PyResult<([f64; 4], [f64; 3], Bound<'py, PyDict>)> {
        let sample = Sample {
            t_s,
            gyro: Vector3::from(gyro),
            accel: Vector3::from(accel),
            mag: mag.map(Vector3::from).and_then(mag_reading),
            temperature_c,
        };
        let output = self.inner.update(&sample);
        let q = output.world_from_sensor;
        let diagnostics = diagnostics_dict(py, &output.diagnostics, &self.inner.state().counts)?;
        let w = output.angular_velocity_world();
        Ok(([q.w, q.i, q.j, q.k], [w.x, w.y, w.z], diagnostics))
    }

    /// Where the head will be `horizon_s` seconds after the last sample: (quaternion
    /// [w, x, y, z], long_horizon flag). `method` is none, constant_rate,
    /// constant_acceleration or adaptive (default: the configured method). A negative or
    /// non-finite horizon raises InvalidParameterError.
    #[pyo3(signature = (horizon_s, method=None))]
    fn predict(&self, horizon_s: f64, method: Option<&str>) -> PyResult<([f64; 4], bool)> {
        let method = match method {
            Some(name) => method_by_name::<otolith::prediction::PredictionMethod>(name)?,
            None => self.inner.params().prediction.method,
        };
        let prediction = self.inner.predict_with(method, horizon_s).map_err(to_python_error)?;
        let q = prediction.world_from_sensor;
        Ok(([q.w, q.i, q.j, q.k], prediction.long_horizon))
    }

    /// The current head position, m, world frame (None without a position model).
    #[getter]
    fn position(&self) -> Option<[f64; 3]> {
        let state = self.inner.state();
        state.position.as_ref().map(|p| p.position_in(&state.output_from_world).into())
    }

    /// The learned gyro calibration (scale K and bias-by-temperature table) as text, to save
    /// so that a device keeps what it learned.
    fn save_gyro_calibration(&self) -> String {
        self.inner.state().gyro_calibration.to_text()
    }

    /// Restores a gyro calibration saved by `save_gyro_calibration` (raises OtolithError on
    /// malformed text).
    fn load_gyro_calibration(&mut self, text: &str) -> PyResult<()> {
        let params = self.inner.params().gyro_calibration.clone();
        let calibration = otolith::gyro_calibration::GyroCalibration::from_text_with_params(text, params)
            .map_err(to_python_error)?;
        let mut state = self.inner.state().clone();
        state.gyro_calibration = calibration;
        self.inner.set_state(state);
        Ok(())
    }

    /// The device calibration in use (gyro scale, learned bias table, accelerometer offset,
    /// magnetometer calibration once loaded or accepted) as JSON text.
    fn calibration_json(&self) -> PyResult<String> {
        crate::calibration::to_json(&self.inner.calibration())
    }

    /// Loads a device calibration from JSON text (validated; on error nothing changes and
    /// ValueError names the field). `source` names the text in messages.
    #[pyo3(signature = (text, source="calibration"))]
    fn load_calibration_json(&mut self, text: &str, source: &str) -> PyResult<()> {
        let calibration = crate::calibration::parse(text, source)?;
        self.inner.set_calibration(&calibration).map_err(to_python_error)
    }

    /// The current orientation [w, x, y, z], or None before the first usable sample.
    #[getter]
    fn orientation(&self) -> Option<[f64; 4]> {
        self.inner.orientation().map(|q| [q.w, q.i, q.j, q.k])
    }

    /// The parameters as a nested dict.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        params_to_dict(py, self.inner.params())
    }

    /// Running counts of skipped and rejected readings.
    #[getter]
    fn counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        counts_dict(py, &self.inner.state().counts)
    }

    /// Forgets everything, as a new tracker.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Forgets the orientation, keeps learned calibrations.
    fn reset_orientation(&mut self) {
        self.inner.reset_orientation();
    }

    /// Makes the current forward direction the output's forward.
    fn recenter(&mut self) {
        self.inner.recenter();
    }
}
