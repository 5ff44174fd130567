//! Sensor temperature during the session: a first-order warm-up.
//!
//! Model: `T(t) = T₀ + ΔT (1 − e^(−t/τ))` (°C, t in s), reported rounded to the resolution.

use crate::digitise::digitise;
use crate::sensor_config::SensorConfig;

/// The warm-up curve and its reporting resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemperatureModel {
    /// `T₀`, °C at `t = 0`.
    pub start_c: f64,
    /// `ΔT`, °C of rise as `t → ∞`.
    pub rise_c: f64,
    /// `τ`, s.
    pub time_constant_s: f64,
    /// Resolution of the reported value, °C (0 = exact).
    pub resolution_c: f64,
}

impl TemperatureModel {
    /// The model of `config`.
    pub fn new(config: &SensorConfig) -> Self {
        Self {
            start_c: config.temperature_start_c,
            rise_c: config.temperature_rise_c,
            time_constant_s: config.temperature_time_constant_s,
            resolution_c: config.temperature_resolution_c,
        }
    }

    /// True temperature at `t_s`, °C.
    pub fn at(&self, t_s: f64) -> f64 {
        self.start_c + self.rise_c * (1.0 - (-t_s / self.time_constant_s).exp())
    }

    /// The value the sensor reports for the true temperature `temperature_c`, °C.
    pub fn reported(&self, temperature_c: f64) -> f64 {
        digitise(temperature_c, self.resolution_c, f64::INFINITY)
    }
}
