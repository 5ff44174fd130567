//! The magnetometer model.
//!
//! Model: `m̃ = digitise(S Rᵀ B(t) + h + σ n)` (µT, sensor frame), with `R = world_from_sensor`,
//! `B(t)` the world field at `t` ([`crate::magnetic_field`]), a symmetric soft-iron matrix
//! `S = I + E` (`Eᵢᵢ ~ U(±mag_soft_iron_max)`, `Eᵢⱼ = Eⱼᵢ ~ U(±mag_soft_iron_max / 2)`),
//! hard-iron offset `hᵢ ~ U(±mag_hard_iron_max_ut)`, white noise `σ = mag_noise_ut`,
//! quantisation to `mag_lsb_ut` and saturation at `±mag_range_ut`.
//! A calibration that inverts this model is `B_sensor = S⁻¹ (m̃ − h)`.

use crate::digitise::digitise3;
use crate::rng::Rng;
use crate::sensor_config::SensorConfig;
use nalgebra::{Matrix3, Vector3};

/// The drawn magnetometer errors, µT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagModel {
    /// `S`, symmetric positive definite.
    pub soft_iron: Matrix3<f64>,
    /// `h`, µT.
    pub hard_iron: Vector3<f64>,
    /// `σ`, µT per reading.
    pub noise_sigma: f64,
    /// Quantisation step, µT.
    pub lsb: f64,
    /// Full scale, µT.
    pub range: f64,
}

impl MagModel {
    /// Draws the errors of one magnetometer.
    pub fn draw(config: &SensorConfig, rng: &mut Rng) -> Self {
        let max = config.mag_soft_iron_max;
        let mut soft_iron = Matrix3::identity();
        for row in 0..3 {
            soft_iron[(row, row)] += rng.symmetric(max);
            for column in row + 1..3 {
                let value = rng.symmetric(0.5 * max);
                soft_iron[(row, column)] = value;
                soft_iron[(column, row)] = value;
            }
        }
        let hard_iron_max = config.mag_hard_iron_max_ut;
        Self {
            soft_iron,
            hard_iron: Vector3::from_fn(|_, _| rng.symmetric(hard_iron_max)),
            noise_sigma: config.mag_noise_ut,
            lsb: config.mag_lsb_ut,
            range: config.mag_range_ut,
        }
    }

    /// Noise-free, unquantised reading `S B_sensor + h` for the field `field_sensor` (µT).
    pub fn ideal_reading(&self, field_sensor: &Vector3<f64>) -> Vector3<f64> {
        self.soft_iron * field_sensor + self.hard_iron
    }

    /// The reading for the true field `field_sensor` (µT, sensor frame).
    pub fn measure(&self, field_sensor: &Vector3<f64>, noise: &mut Rng) -> Vector3<f64> {
        let white = Vector3::from_fn(|_, _| noise.gaussian()) * self.noise_sigma;
        digitise3(&(self.ideal_reading(field_sensor) + white), self.lsb, self.range)
    }
}
