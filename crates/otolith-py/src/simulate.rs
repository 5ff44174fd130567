//! `simulate`: a seeded session of the head-motion simulator as numpy arrays.

use numpy::ndarray::{Array1, Array2};
use numpy::IntoPyArray;
use otolith_sim::{MagDisturbance, SimConfig};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

fn rows<const N: usize>(n: usize, mut row: impl FnMut(usize) -> [f64; N]) -> Array2<f64> {
    let mut array = Array2::zeros((n, N));
    for i in 0..n {
        for (j, value) in row(i).into_iter().enumerate() {
            array[(i, j)] = value;
        }
    }
    array
}

/// A simulated seated session (see the crate `otolith-sim`).
///
/// `preset` is one of `SIMULATOR_PRESETS` ("default", "slow", "fast", "still", "spin", and the
/// stand-ins for BROAD's absent trial kinds "combined", "magnet", "room", "vibration"; the
/// same seed is the same simulated device in every preset). `mag_disturbances` is a list of
/// `(start_s, duration_s, [x, y, z] µT world-frame extra field)`.
/// Returns `factory_calibration` (the JSON of a device calibration file with what the
/// device's factory ships: gyro scale and accelerometer offset) and arrays: `t_s`, `gyro` (rad/s), `accel` (m/s²), `mag` (µT, NaN rows between
/// readings), `temperature_c`, and the truth: `truth_quaternions` (w-first
/// world_from_sensor), `truth_angular_velocity_sensor` (rad/s), `truth_position` (m,
/// eyes' midpoint relative to neutral), `truth_torso_quaternions`, plus `rate_hz`.
#[pyfunction]
#[pyo3(signature = (*, seed=1, duration_s=None, preset="default", rate_hz=None, mag_rate_hz=None, mag_disturbances=None))]
pub(crate) fn simulate<'py>(
    py: Python<'py>,
    seed: u64,
    duration_s: Option<f64>,
    preset: &str,
    rate_hz: Option<f64>,
    mag_rate_hz: Option<f64>,
    mag_disturbances: Option<Vec<(f64, f64, [f64; 3])>>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut config = preset_config(preset, seed)?;
    if let Some(duration_s) = duration_s {
        config.duration_s = duration_s;
    }
    if let Some(rate) = rate_hz {
        config.rate_hz = rate;
    }
    if let Some(rate) = mag_rate_hz {
        config.mag_rate_hz = rate;
    }
    for (start_s, duration_s, field) in mag_disturbances.unwrap_or_default() {
        config.mag_disturbances.push(MagDisturbance { start_s, duration_s, field_ut: field.into() });
    }
    config.validate().map_err(|e| PyValueError::new_err(format!("simulator configuration: {e}")))?;
    let recording = simulate_whole(py, &config, ARRAY_BYTES_PER_SAMPLE)?;
    let samples = &recording.samples;
    let truth = &recording.truth;
    let n = samples.len();
    let dict = PyDict::new(py);
    dict.set_item("rate_hz", config.rate_hz)?;
    let k = recording.gyro_scale;
    dict.set_item("gyro_scale", [0, 1, 2].map(|i| [k[(i, 0)], k[(i, 1)], k[(i, 2)]]))?;
    dict.set_item("accel_offset", <[f64; 3]>::from(recording.accel_offset))?;
    // What the device's factory ships: gyro scale and accelerometer offset, not the
    // magnetometer (that must be earned: `otolith calibrate`, or in use).
    let factory = otolith::device_calibration::DeviceCalibration::factory(&k, &recording.accel_offset);
    dict.set_item("factory_calibration", crate::calibration::to_json(&factory)?)?;
    // The calibration that undoes m̃ = S Rᵀ B + h: corrected = S⁻¹ (m̃ − h).
    let soft_iron_inverse = recording.mag_soft_iron.try_inverse().unwrap_or_else(otolith::Matrix3::identity);
    dict.set_item(
        "mag_calibration",
        (
            <[f64; 3]>::from(recording.mag_hard_iron),
            [0, 1, 2].map(|i| [soft_iron_inverse[(i, 0)], soft_iron_inverse[(i, 1)], soft_iron_inverse[(i, 2)]]),
        ),
    )?;
    dict.set_item("t_s", Array1::from_iter(samples.iter().map(|s| s.t_s)).into_pyarray(py))?;
    dict.set_item("gyro", rows(n, |i| samples[i].gyro.into()).into_pyarray(py))?;
    dict.set_item("accel", rows(n, |i| samples[i].accel.into()).into_pyarray(py))?;
    dict.set_item("mag", rows(n, |i| samples[i].mag.map_or([f64::NAN; 3], Into::into)).into_pyarray(py))?;
    dict.set_item(
        "temperature_c",
        Array1::from_iter(samples.iter().map(|s| s.temperature_c.unwrap_or(f64::NAN))).into_pyarray(py),
    )?;
    let wxyz = |q: &otolith::UnitQuaternion<f64>| [q.w, q.i, q.j, q.k];
    dict.set_item("truth_quaternions", rows(n, |i| wxyz(&truth[i].world_from_sensor)).into_pyarray(py))?;
    dict.set_item(
        "truth_angular_velocity_sensor",
        rows(n, |i| truth[i].angular_velocity_sensor.into()).into_pyarray(py),
    )?;
    dict.set_item("truth_position", rows(n, |i| truth[i].head_position.into()).into_pyarray(py))?;
    dict.set_item("truth_torso_quaternions", rows(n, |i| wxyz(&truth[i].world_from_torso)).into_pyarray(py))?;
    Ok(dict)
}

/// Bytes per sample of the numpy arrays `simulate` returns: t_s and temperature (1 + 1), gyro,
/// accel, mag, truth angular velocity and position (5 × 3), truth and torso quaternions (2 × 4).
const ARRAY_BYTES_PER_SAMPLE: usize = (2 + 5 * 3 + 2 * 4) * std::mem::size_of::<f64>();

/// A `MemoryError` now, rather than an abort of the whole process (Rust's reaction to a
/// failed allocation) half-way through: the session collects every sample and its truth,
/// then copies them into numpy arrays. Probes for that much memory; under Linux's default
/// overcommit this refuses what exceeds the machine (e.g. `duration_s=1e6`, 1e9 samples,
/// 330 GB), not what merely crowds it.
/// `extra_bytes_per_sample`: what the caller keeps per sample beside the session.
fn check_fits_in_memory(count: usize, extra_bytes_per_sample: usize) -> PyResult<()> {
    use std::mem::size_of;
    let per_sample = size_of::<otolith::Sample>() + size_of::<otolith_sim::Truth>() + extra_bytes_per_sample;
    let bytes = count.checked_mul(per_sample);
    let mut probe: Vec<u8> = Vec::new();
    if bytes.is_none_or(|bytes| probe.try_reserve_exact(bytes).is_err()) {
        return Err(pyo3::exceptions::PyMemoryError::new_err(format!(
            "a simulated session of {count} samples needs about {:.1} GB: more than this machine has",
            count as f64 * per_sample as f64 / 1e9
        )));
    }
    Ok(())
}

/// The whole session of `config` (validated) in memory, simulated with the GIL released:
/// the one way the binding simulates a session whole (`simulate`, `speed`, `bench_live`), so
/// that every such caller gets [`check_fits_in_memory`] first. `extra_bytes_per_sample`:
/// what the caller keeps per sample beside it (numpy arrays, timings).
pub(crate) fn simulate_whole(
    py: Python<'_>,
    config: &SimConfig,
    extra_bytes_per_sample: usize,
) -> PyResult<otolith_sim::Recording> {
    check_fits_in_memory(config.sample_count(), extra_bytes_per_sample)?;
    Ok(py.detach(|| otolith_sim::simulate(config)))
}

/// The simulator's preset `preset` with seed `seed`; an unknown name is a `ValueError` that
/// lists the presets.
pub(crate) fn preset_config(preset: &str, seed: u64) -> PyResult<SimConfig> {
    SimConfig::preset(preset).map(|config| config.reseeded(seed)).ok_or_else(|| {
        PyValueError::new_err(format!("unknown preset `{preset}`: use one of {}", otolith_sim::PRESET_NAMES.join(", ")))
    })
}

/// [`preset_config`] for a session of `duration_s`, validated.
pub(crate) fn session_config(preset: &str, seed: u64, duration_s: f64) -> PyResult<SimConfig> {
    let config = preset_config(preset, seed)?.with_duration_s(duration_s);
    config.validate().map_err(|e| PyValueError::new_err(format!("simulator configuration: {e}")))?;
    Ok(config)
}
