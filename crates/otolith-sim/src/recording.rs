//! The simulator's output: sensor samples, the ground truth at each sample, and the true
//! sensor errors of the session.
//!
//! `samples[i]` and `truth[i]` describe the same instant `t_s = i / rate_hz`. Frames: world
//! ENU with +y along the horizontal constant field; sensor x right, y forward, z up of the
//! head. Units: rad, rad/s, rad/s², m, m/s, m/s², µT, °C, s.

use crate::config::SimConfig;
use crate::head_moves::HeadMove;
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use otolith::mag_calibration::MagCalibration;
use otolith::Sample;

/// The true state at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Time, s (equal to the sample's `t_s`).
    pub t_s: f64,
    /// Head (sensor) orientation.
    pub world_from_sensor: UnitQuaternion<f64>,
    /// Head angular velocity, rad/s, sensor frame (what an ideal gyro reads).
    pub angular_velocity_sensor: Vector3<f64>,
    /// Head angular velocity, rad/s, world frame.
    pub angular_velocity_world: Vector3<f64>,
    /// Head angular acceleration `dω/dt`, rad/s², sensor frame.
    pub angular_acceleration_sensor: Vector3<f64>,
    /// Position of the eyes' midpoint (and the IMU), m, world frame, relative to its
    /// position in the neutral pose (torso and head upright, looking along the heading).
    pub head_position: Vector3<f64>,
    /// Velocity of that point, m/s, world frame.
    pub head_velocity: Vector3<f64>,
    /// Linear acceleration of that point, m/s², world frame, without gravity.
    pub head_acceleration: Vector3<f64>,
    /// True specific force at the IMU, m/s², sensor frame (ideal accelerometer reading,
    /// before offset, noise and quantisation): `Rᵀ (head_acceleration + g ẑ)`.
    pub specific_force_sensor: Vector3<f64>,
    /// Torso orientation (the lower link, pivoting at the hips).
    pub world_from_torso: UnitQuaternion<f64>,
    /// Torso angular velocity, rad/s, world frame.
    pub torso_angular_velocity_world: Vector3<f64>,
    /// True sensor temperature, °C.
    pub temperature_c: f64,
    /// True gyro bias `b(T)` of `ω̃ = K ω + b`, rad/s, at this sample.
    pub gyro_bias: Vector3<f64>,
    /// World magnetic field at this instant including active disturbances, µT.
    pub magnetic_field_world: Vector3<f64>,
}

/// A simulated session.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Sensor samples; `mag` is `None` between magnetometer readings.
    pub samples: Vec<Sample>,
    /// Ground truth, one per sample.
    pub truth: Vec<Truth>,
    /// The configuration that produced this recording.
    pub config: SimConfig,
    /// Total constant world field (earth + indoor), µT; `x = 0`, `y > 0` (north).
    pub magnetic_field_world: Vector3<f64>,
    /// The true `K` of `ω̃ = K ω + b`.
    pub gyro_scale: Matrix3<f64>,
    /// Gyro bias at `config.sensors.gyro_bias_reference_c`, rad/s.
    pub gyro_bias_at_reference: Vector3<f64>,
    /// Gyro bias temperature coefficient, rad/s per °C: `b(T) = b₀ + c (T − T_ref)`.
    pub gyro_bias_per_c: Vector3<f64>,
    /// Accelerometer offset `o`, m/s², sensor frame.
    pub accel_offset: Vector3<f64>,
    /// Per-sample accelerometer noise standard deviation, m/s².
    pub accel_noise_sigma: f64,
    /// Per-sample gyro noise standard deviation, rad/s.
    pub gyro_noise_sigma: f64,
    /// Magnetometer hard-iron offset `h`, µT: `m̃ = S Rᵀ B + h + noise`.
    pub mag_hard_iron: Vector3<f64>,
    /// Magnetometer soft-iron matrix `S` (symmetric).
    pub mag_soft_iron: Matrix3<f64>,
    /// The planned head moves (neck relative to torso, without tremor and lean).
    pub moves: Vec<HeadMove>,
}

impl Recording {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when the recording has no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Sample interval `1 / rate_hz`, s.
    pub fn dt(&self) -> f64 {
        1.0 / self.config.rate_hz
    }

    /// Each sample with its truth.
    pub fn iter(&self) -> impl Iterator<Item = (&Sample, &Truth)> {
        self.samples.iter().zip(&self.truth)
    }

    /// The samples without their magnetometer readings: the same session in 6D, the gyro
    /// alone carrying the heading (issue 8 compares 9D against it).
    pub fn samples_without_mag(&self) -> Vec<Sample> {
        self.samples.iter().map(|sample| Sample { mag: None, ..*sample }).collect()
    }

    /// The noise-free, unquantised magnetometer reading `S Rᵀ B(t) + h` for `truth`, µT.
    pub fn ideal_mag(&self, truth: &Truth) -> Vector3<f64> {
        self.mag_soft_iron * truth.world_from_sensor.inverse_transform_vector(&truth.magnetic_field_world)
            + self.mag_hard_iron
    }

    /// The device's true magnetometer calibration, `m = S⁻¹ (m̃ − h)` (what no user has).
    pub fn true_mag_calibration(&self) -> MagCalibration {
        MagCalibration {
            offset: self.mag_hard_iron,
            soft_iron: self.mag_soft_iron.try_inverse().unwrap_or_else(Matrix3::identity),
        }
    }

    /// A calibration as a user routine leaves it: the true one ([`Self::true_mag_calibration`])
    /// with a residual soft iron `residual_soft_iron` (applied after it: corrected
    /// `= residual · S⁻¹ (m̃ − h − residual_hard_iron_ut)`) and a hard-iron offset off by
    /// `residual_hard_iron_ut`, µT (a strap or the electronics changed since).
    pub fn mag_calibration_with_residual(
        &self,
        residual_soft_iron: &Matrix3<f64>,
        residual_hard_iron_ut: &Vector3<f64>,
    ) -> MagCalibration {
        let truth = self.true_mag_calibration();
        MagCalibration { offset: truth.offset + residual_hard_iron_ut, soft_iron: residual_soft_iron * truth.soft_iron }
    }

    /// The noise-free, unquantised gyro reading `K ω + b(T)` for `truth`, rad/s.
    pub fn ideal_gyro(&self, truth: &Truth) -> Vector3<f64> {
        self.gyro_scale * truth.angular_velocity_sensor + truth.gyro_bias
    }

    /// The noise-free, unquantised accelerometer reading `f + o` for `truth`, m/s².
    pub fn ideal_accel(&self, truth: &Truth) -> Vector3<f64> {
        truth.specific_force_sensor + self.accel_offset
    }
}
