//! `soak`: a simulated session of any length streamed through one tracker in Rust, sample
//! by sample, in memory that does not grow with its length (issue 10's 24-hour soak). No
//! Python per sample: Python is looked at every `SAMPLES_PER_CHECK` samples, for Ctrl-C
//! and the progress callback.

use crate::params::params_from_dict;
use crate::to_python_error;
use otolith::frames::error_angles;
use otolith::Tracker;
use otolith_sim::Session;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::time::Instant;

const SAMPLES_PER_CHECK: u64 = 1 << 20;

/// Running max, last and RMS of an angle, rad.
#[derive(Default)]
struct AngleStats {
    max: f64,
    last: f64,
    sum_squares: f64,
    count: u64,
}

impl AngleStats {
    fn add(&mut self, angle: f64) {
        self.max = self.max.max(angle);
        self.last = angle;
        self.sum_squares += angle * angle;
        self.count += 1;
    }

    fn dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        dict.set_item("max", self.max.to_degrees())?;
        dict.set_item("final", self.last.to_degrees())?;
        let rms = if self.count > 0 { (self.sum_squares / self.count as f64).sqrt() } else { f64::NAN };
        dict.set_item("rms", rms.to_degrees())?;
        Ok(dict)
    }
}

/// Streams `hours` of a simulated 1 kHz 9D session (`preset`, `seed`) through a tracker
/// with `params` (defaults: nothing of the simulator's truth is given to it). Returns
/// `samples`, `max_norm_error` (max | |q| − 1 |), `nan_count` (outputs with a non-finite
/// component), `heading_error_deg` and `inclination_error_deg` {max, final, rms} over the
/// samples after the first `settle_s` seconds, `wall_s`, and `simulated_s`.
/// `progress(done, total)` is called every 2^20 samples.
#[pyfunction]
#[pyo3(signature = (hours, *, seed=1, preset="default", params=None, settle_s=60.0, progress=None))]
pub(crate) fn soak<'py>(
    py: Python<'py>,
    hours: f64,
    seed: u64,
    preset: &str,
    params: Option<Bound<'py, PyDict>>,
    settle_s: f64,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(hours.is_finite() && hours > 0.0) {
        return Err(PyValueError::new_err(format!("--hours must be a finite number > 0, got {hours}")));
    }
    let config = crate::simulate::session_config(preset, seed, hours * 3600.0)?;
    let params = params_from_dict(params.as_ref())?;
    let mut tracker = Tracker::new(params).map_err(to_python_error)?;
    let total = config.sample_count() as u64;
    let started = Instant::now();
    let (samples, max_norm_error, nan_count, heading, inclination) = py.detach(|| -> PyResult<_> {
        let mut samples = 0u64;
        let mut max_norm_error = 0.0f64;
        let mut nan_count = 0u64;
        let mut heading = AngleStats::default();
        let mut inclination = AngleStats::default();
        for (sample, truth) in Session::new(&config) {
            let q = tracker.update(&sample).world_from_sensor;
            samples += 1;
            if q.coords.iter().all(|v| v.is_finite()) {
                max_norm_error = max_norm_error.max((q.norm() - 1.0).abs());
                if sample.t_s >= settle_s {
                    let error = error_angles(&q, &truth.world_from_sensor);
                    heading.add(error.heading_rad);
                    inclination.add(error.inclination_rad);
                }
            } else {
                nan_count += 1;
            }
            if samples % SAMPLES_PER_CHECK == 0 {
                Python::attach(|py| -> PyResult<()> {
                    py.check_signals()?;
                    if let Some(callback) = &progress {
                        callback.call1(py, (samples, total))?;
                    }
                    Ok(())
                })?;
            }
        }
        Ok((samples, max_norm_error, nan_count, heading, inclination))
    })?;
    let dict = PyDict::new(py);
    dict.set_item("samples", samples)?;
    dict.set_item("simulated_s", samples as f64 / config.rate_hz)?;
    dict.set_item("max_norm_error", max_norm_error)?;
    dict.set_item("nan_count", nan_count)?;
    dict.set_item("settle_s", settle_s)?;
    dict.set_item("heading_error_deg", heading.dict(py)?)?;
    dict.set_item("inclination_error_deg", inclination.dict(py)?)?;
    dict.set_item("wall_s", started.elapsed().as_secs_f64())?;
    dict.set_item("counts", crate::track::counts_dict(py, &tracker.state().counts)?)?;
    Ok(dict)
}
