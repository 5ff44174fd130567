//! `simulate`: a seeded session of the head-motion simulator as numpy arrays.

use numpy::ndarray::{Array2, ArrayView1, Axis};
use numpy::IntoPyArray;
use otolith_sim::{MagDisturbance, SimConfig};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The per-sample arrays `simulate` returns, each once: its name, its columns (1: a 1-D
/// array) and one sample's values (the first `columns` of four). The dict and the memory
/// check (`ARRAY_BYTES_PER_SAMPLE`) are both made from this table.
type SampleValues = fn(&otolith::Sample, &otolith_sim::Truth) -> [f64; 4];
const ARRAYS: [(&str, usize, SampleValues); 9] = [
    ("t_s", 1, |s, _| [s.t_s, 0.0, 0.0, 0.0]),
    ("gyro", 3, |s, _| vector(&s.gyro)),
    ("accel", 3, |s, _| vector(&s.accel)),
    ("mag", 3, |s, _| s.mag.as_ref().map_or([f64::NAN; 4], vector)),
    ("temperature_c", 1, |s, _| [s.temperature_c.unwrap_or(f64::NAN), 0.0, 0.0, 0.0]),
    ("truth_quaternions", 4, |_, t| wxyz(&t.world_from_sensor)),
    ("truth_angular_velocity_sensor", 3, |_, t| vector(&t.angular_velocity_sensor)),
    ("truth_position", 3, |_, t| vector(&t.head_position)),
    ("truth_torso_quaternions", 4, |_, t| wxyz(&t.world_from_torso)),
];

/// Bytes per sample of the numpy arrays of [`ARRAYS`].
const ARRAY_BYTES_PER_SAMPLE: usize = {
    let mut columns = 0;
    let mut i = 0;
    while i < ARRAYS.len() {
        columns += ARRAYS[i].1;
        i += 1;
    }
    columns * std::mem::size_of::<f64>()
};

fn vector(v: &otolith::Vector3<f64>) -> [f64; 4] {
    [v.x, v.y, v.z, 0.0]
}

fn wxyz(q: &otolith::UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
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
    for (name, columns, values) in ARRAYS {
        let mut array = Array2::zeros((samples.len(), columns));
        for (mut row, (sample, truth)) in array.rows_mut().into_iter().zip(samples.iter().zip(truth)) {
            row.assign(&ArrayView1::from(&values(sample, truth)[..columns]));
        }
        if columns == 1 {
            dict.set_item(name, array.remove_axis(Axis(1)).into_pyarray(py))?;
        } else {
            dict.set_item(name, array.into_pyarray(py))?;
        }
    }
    Ok(dict)
}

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
