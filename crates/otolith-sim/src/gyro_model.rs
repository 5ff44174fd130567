//! The gyro error model.
//!
//! Model: `ω̃ = digitise(K ω + b(T) + σ n)` (rad/s, sensor frame), with
//! * `K = I + diag(s) + C`: scale errors `sᵢ ~ U(±gyro_scale_error_max)`, cross-axis
//!   off-diagonals `Cᵢⱼ ~ U(±gyro_cross_axis_max)` (not symmetric);
//! * `b(T) = b₀ + c (T − T_ref)`: residual bias `b₀ᵢ ~ U(±gyro_bias_max_dps)` and temperature
//!   coefficient `cᵢ ~ U(±gyro_bias_temperature_coefficient_max_dps_per_c)`, T in °C;
//! * white noise `n ~ N(0, I)`, `σ = gyro_noise_dps_per_sqrt_hz · √rate_hz`;
//! * quantisation to `gyro_lsb_dps`, saturation at `±gyro_range_dps`.

use crate::digitise::digitise3;
use crate::rng::Rng;
use crate::sensor_config::SensorConfig;
use nalgebra::{Matrix3, Vector3};

/// The drawn gyro errors, in rad/s (and rad/s per °C).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroModel {
    /// `K`, the scale and cross-axis matrix.
    pub scale: Matrix3<f64>,
    /// `b₀`, rad/s, the bias at `reference_c`.
    pub bias_at_reference: Vector3<f64>,
    /// `c`, rad/s per °C.
    pub bias_per_c: Vector3<f64>,
    /// `T_ref`, °C.
    pub reference_c: f64,
    /// `σ`, rad/s per sample.
    pub noise_sigma: f64,
    /// Quantisation step, rad/s.
    pub lsb: f64,
    /// Full scale, rad/s.
    pub range: f64,
}

impl GyroModel {
    /// Draws the errors of one gyro sampled at `rate_hz`.
    pub fn draw(config: &SensorConfig, rate_hz: f64, rng: &mut Rng) -> Self {
        let mut scale = Matrix3::identity();
        for row in 0..3 {
            for column in 0..3 {
                let max = if row == column { config.gyro_scale_error_max } else { config.gyro_cross_axis_max };
                scale[(row, column)] += rng.symmetric(max);
            }
        }
        let bias_max = config.gyro_bias_max_dps.to_radians();
        let bias_at_reference = Vector3::from_fn(|_, _| rng.symmetric(bias_max));
        let coefficient_max = config.gyro_bias_temperature_coefficient_max_dps_per_c.to_radians();
        let bias_per_c = Vector3::from_fn(|_, _| rng.symmetric(coefficient_max));
        Self {
            scale,
            bias_at_reference,
            bias_per_c,
            reference_c: config.gyro_bias_reference_c,
            noise_sigma: config.gyro_noise_dps_per_sqrt_hz.to_radians() * rate_hz.sqrt(),
            lsb: config.gyro_lsb_dps.to_radians(),
            range: config.gyro_range_dps.to_radians(),
        }
    }

    /// True bias `b(T)`, rad/s, at temperature `temperature_c`.
    pub fn bias(&self, temperature_c: f64) -> Vector3<f64> {
        self.bias_at_reference + self.bias_per_c * (temperature_c - self.reference_c)
    }

    /// The reading for true rate `angular_velocity` (rad/s, sensor frame) at `temperature_c`.
    pub fn measure(&self, angular_velocity: &Vector3<f64>, temperature_c: f64, noise: &mut Rng) -> Vector3<f64> {
        let white = Vector3::from_fn(|_, _| noise.gaussian()) * self.noise_sigma;
        digitise3(&(self.scale * angular_velocity + self.bias(temperature_c) + white), self.lsb, self.range)
    }
}
