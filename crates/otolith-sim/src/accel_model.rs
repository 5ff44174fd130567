//! The accelerometer model.
//!
//! Model: the specific force in the sensor frame is `f = Rᵀ (a + g ẑ)` (m/s²), with
//! `R = world_from_sensor`, `a` the linear acceleration of the sensor in the world frame
//! and `g` local gravity (so `f = +g` along sensor up at rest). The reading is
//! `ã = digitise(f + o + σ n)`: offset `oᵢ ~ U(±accel_offset_max_mg)`, white noise with
//! `σ = accel_noise_ug_per_sqrt_hz · √rate_hz`, quantisation to `accel_lsb_mg` and
//! saturation at `±accel_range_g` (1 g = 9.80665 m/s² for these unit conversions).

use crate::digitise::digitise3;
use crate::rng::Rng;
use crate::sensor_config::SensorConfig;
use nalgebra::{UnitQuaternion, Vector3};
use otolith::STANDARD_GRAVITY;

/// m/s² per mg.
const MS2_PER_MG: f64 = STANDARD_GRAVITY * 1e-3;

/// The drawn accelerometer errors, m/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelModel {
    /// `o`, m/s².
    pub offset: Vector3<f64>,
    /// `g`, m/s².
    pub gravity: f64,
    /// `σ`, m/s² per sample.
    pub noise_sigma: f64,
    /// Quantisation step, m/s².
    pub lsb: f64,
    /// Full scale, m/s².
    pub range: f64,
}

impl AccelModel {
    /// Draws the errors of one accelerometer sampled at `rate_hz`.
    pub fn draw(config: &SensorConfig, rate_hz: f64, rng: &mut Rng) -> Self {
        let offset_max = config.accel_offset_max_mg * MS2_PER_MG;
        Self {
            offset: Vector3::from_fn(|_, _| rng.symmetric(offset_max)),
            gravity: config.gravity_m_s2,
            noise_sigma: config.accel_noise_ug_per_sqrt_hz * 1e-3 * MS2_PER_MG * rate_hz.sqrt(),
            lsb: config.accel_lsb_mg * MS2_PER_MG,
            range: config.accel_range_g * STANDARD_GRAVITY,
        }
    }

    /// True specific force `Rᵀ (a + g ẑ)`, m/s², sensor frame.
    pub fn specific_force(
        &self,
        world_from_sensor: &UnitQuaternion<f64>,
        linear_acceleration_world: &Vector3<f64>,
    ) -> Vector3<f64> {
        world_from_sensor.inverse_transform_vector(&(linear_acceleration_world + Vector3::z() * self.gravity))
    }

    /// The reading for true specific force `specific_force` (m/s², sensor frame).
    pub fn measure(&self, specific_force: &Vector3<f64>, noise: &mut Rng) -> Vector3<f64> {
        let white = Vector3::from_fn(|_, _| noise.gaussian()) * self.noise_sigma;
        digitise3(&(specific_force + self.offset + white), self.lsb, self.range)
    }
}
