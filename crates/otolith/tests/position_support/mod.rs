//! Position evaluation on simulated sessions (the paper's Fig. 11 comparison) for the
//! `position` integration test, with the tracker's or the true orientation (the user-facing
//! harness is `otolith bench position`, through the Python binding).
//!
//! For each seed a seated session is simulated (`otolith_sim::SimConfig::default()`:
//! DK1-class IMU, accelerometer noise 400 µg/√Hz and offsets up to ±50 mg, torso lean) and
//! the full [`Tracker`] is run once per [`PositionMethod`] with its own estimated
//! orientation. The error is `|p_est − p_true|`, m, with `p_true = Truth::head_position`
//! (the eyes' midpoint relative to its neutral position, world frame).
#![allow(dead_code)]

use otolith::frames::error_angles;
use otolith::kinematics::{PositionEstimator, PositionMethod, PositionParams};
use otolith::{Params, Tracker, Vector3};
use otolith_sim::{Recording, SimConfig};

/// Where the orientation fed to the position model comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrientationSource {
    /// The full tracker (realistic): its own estimate and calibrated rate.
    Tracker,
    /// The full tracker told the session's true accelerometer offset (a factory
    /// calibration, `Params::accel_offset_mps2`).
    TrackerWithFactoryOffset,
    /// The simulator's true orientation and rate (isolates the position model).
    Truth,
}

/// Position error over one session for one method.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorTrace {
    /// The method.
    pub method: PositionMethod,
    /// Sample times, s.
    pub t_s: Vec<f64>,
    /// `|p_est − p_true|` at each sample, m.
    pub error_m: Vec<f64>,
    /// Heading and inclination error of the orientation used, rad, at each sample (zero
    /// with the true orientation).
    pub orientation_error_rad: Vec<(f64, f64)>,
}

impl ErrorTrace {
    /// The error at the last sample with `t_s ≤ time_s` (the last sample if the session is
    /// shorter), m.
    pub fn error_at(&self, time_s: f64) -> f64 {
        let index = self.t_s.partition_point(|&t| t <= time_s + 1e-9);
        self.error_m[index.saturating_sub(1).min(self.error_m.len() - 1)]
    }

    /// Heading and inclination error (rad) of the orientation at the last sample with
    /// `t_s ≤ time_s`.
    pub fn orientation_error_at(&self, time_s: f64) -> (f64, f64) {
        let index = self.t_s.partition_point(|&t| t <= time_s + 1e-9);
        self.orientation_error_rad[index.saturating_sub(1).min(self.orientation_error_rad.len() - 1)]
    }

    /// Root mean square of the error over the whole session, m.
    pub fn rms(&self) -> f64 {
        (self.error_m.iter().map(|e| e * e).sum::<f64>() / self.error_m.len() as f64).sqrt()
    }

    /// Largest error over the session, m.
    pub fn max(&self) -> f64 {
        self.error_m.iter().cloned().fold(0.0, f64::max)
    }
}

/// The simulated session of `seed` lasting `duration_s` (default sensors and motion).
pub fn session(seed: u64, duration_s: f64) -> Recording {
    otolith_sim::simulate(&SimConfig::with_seed(seed).with_duration_s(duration_s))
}

/// A session of `seed` whose torso leans forward by up to `lean_deg` degrees (and sideways
/// by half of that) with a typical period of `lean_period_s` seconds: motion the torso
/// model can see, unlike the default slow 3° lean. Lean and tremor fade in over 3 s (after
/// the 2 s rest).
pub fn leaning_session(seed: u64, duration_s: f64, lean_deg: f64, lean_period_s: f64) -> Recording {
    session_with(seed, duration_s, Some((lean_deg, lean_period_s)), false)
}

/// A session of `seed`: default motion, or the lean `(degrees, period_s)` of
/// [`leaning_session`]; default DK1-class sensors, or ideal ones (no noise, offset, bias,
/// quantisation) when `ideal_sensors`.
pub fn session_with(seed: u64, duration_s: f64, lean: Option<(f64, f64)>, ideal_sensors: bool) -> Recording {
    let mut config = SimConfig::with_seed(seed).with_duration_s(duration_s);
    if let Some((lean_deg, lean_period_s)) = lean {
        config.motion.lean_forward_amplitude_deg = lean_deg;
        config.motion.lean_side_amplitude_deg = 0.5 * lean_deg;
        config.motion.lean_period_s = lean_period_s;
        // A slower fade-in keeps the lean's start within the simulator's rate bounds.
        config.motion.fade_in_s = 3.0;
    }
    if ideal_sensors {
        config.sensors = otolith_sim::SensorConfig::ideal();
    }
    otolith_sim::simulate(&config)
}

/// Runs `method` with `model` over `recording`, orientation from `source`.
pub fn run(
    recording: &Recording,
    method: PositionMethod,
    model: PositionParams,
    source: OrientationSource,
) -> ErrorTrace {
    let mut t_s = Vec::with_capacity(recording.len());
    let mut error_m = Vec::with_capacity(recording.len());
    let mut orientation_error_rad = Vec::with_capacity(recording.len());
    match source {
        OrientationSource::Tracker | OrientationSource::TrackerWithFactoryOffset => {
            let mut params = Params { position: Some(method), position_model: model, ..Params::default() };
            if source == OrientationSource::TrackerWithFactoryOffset {
                params.accel_offset_mps2 = recording.accel_offset;
            }
            let mut tracker = Tracker::new(params).expect("valid parameters");
            for (sample, truth) in recording.iter() {
                let output = tracker.update(sample);
                let estimate = output.position.unwrap_or_else(Vector3::zeros);
                t_s.push(truth.t_s);
                error_m.push((estimate - truth.head_position).norm());
                let angles = error_angles(&output.world_from_sensor, &truth.world_from_sensor);
                orientation_error_rad.push((angles.heading_rad, angles.inclination_rad));
            }
        }
        OrientationSource::Truth => {
            let mut estimator = PositionEstimator::new(method, model).expect("valid parameters");
            let mut last_t: Option<f64> = None;
            for (sample, truth) in recording.iter() {
                let dt = last_t.map_or(0.0, |last| truth.t_s - last);
                last_t = Some(truth.t_s);
                let estimate =
                    estimator.update(&truth.world_from_sensor, &truth.angular_velocity_world, Some(&sample.accel), dt);
                t_s.push(truth.t_s);
                error_m.push((estimate - truth.head_position).norm());
                orientation_error_rad.push((0.0, 0.0));
            }
        }
    }
    ErrorTrace { method, t_s, error_m, orientation_error_rad }
}

/// All three methods over `recording`.
pub fn run_all(recording: &Recording, model: PositionParams, source: OrientationSource) -> Vec<ErrorTrace> {
    PositionMethod::ALL.iter().map(|&method| run(recording, method, model, source)).collect()
}
