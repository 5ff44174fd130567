//! Parameters of the simulated DK1-class MEMS sensors and of their environment.
//!
//! Errors marked "max" are drawn per session, uniformly in `[−max, max]` per axis (or per
//! element), from the session seed. Units are in the names: °/s (`_dps`), °C (`_c`),
//! µg (`_ug`), mg (`_mg`), g (`_g`, 1 g = 9.80665 m/s²), µT (`_ut`), Hz; plain fractions
//! have no suffix. Noise densities give the per-sample standard deviation
//! `σ = density · √rate_hz`.

use otolith::Error;

/// Sensor errors, digitisation and the magnetic/gravity environment.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorConfig {
    /// Gyro white-noise density, °/s/√Hz.
    pub gyro_noise_dps_per_sqrt_hz: f64,
    /// Largest gyro scale-factor error per axis (diagonal of `K − I`), fraction.
    pub gyro_scale_error_max: f64,
    /// Largest gyro cross-axis coupling (off-diagonal of `K`), fraction.
    pub gyro_cross_axis_max: f64,
    /// Largest residual gyro bias per axis at `gyro_bias_reference_c`, °/s.
    pub gyro_bias_max_dps: f64,
    /// Largest gyro bias temperature coefficient per axis, °/s per °C.
    pub gyro_bias_temperature_coefficient_max_dps_per_c: f64,
    /// Temperature at which the gyro bias equals its residual value, °C.
    pub gyro_bias_reference_c: f64,
    /// Gyro full scale, °/s: readings saturate at ±this.
    pub gyro_range_dps: f64,
    /// Gyro quantisation step, °/s per LSB (0 = no quantisation).
    pub gyro_lsb_dps: f64,
    /// Accelerometer white-noise density, µg/√Hz.
    pub accel_noise_ug_per_sqrt_hz: f64,
    /// Largest accelerometer offset per axis, mg.
    pub accel_offset_max_mg: f64,
    /// Accelerometer full scale, g: readings saturate at ±this.
    pub accel_range_g: f64,
    /// Accelerometer quantisation step, mg per LSB (0 = no quantisation).
    pub accel_lsb_mg: f64,
    /// Local gravity, m/s², pointing down (−z in the world).
    pub gravity_m_s2: f64,
    /// Sensor temperature at `t = 0`, °C.
    pub temperature_start_c: f64,
    /// Warm-up rise of the temperature, °C: `T(t) = T₀ + ΔT (1 − e^(−t/τ))`.
    pub temperature_rise_c: f64,
    /// Warm-up time constant `τ`, s.
    pub temperature_time_constant_s: f64,
    /// Resolution of the reported temperature, °C (0 = exact).
    pub temperature_resolution_c: f64,
    /// Magnitude of the earth's field, µT (25–65 on earth).
    pub earth_field_ut: f64,
    /// Inclination (dip) of the earth's field below the horizontal, degrees (positive
    /// points down, northern hemisphere).
    pub inclination_deg: f64,
    /// Magnitude of the constant indoor field (building steel, wiring) added to the earth's
    /// field in a random direction, µT.
    pub indoor_field_ut: f64,
    /// Largest magnetometer hard-iron offset per axis, µT.
    pub mag_hard_iron_max_ut: f64,
    /// Largest deviation of each element of the symmetric soft-iron matrix from the
    /// identity, fraction (off-diagonals get half of it); at most 0.2.
    pub mag_soft_iron_max: f64,
    /// Magnetometer noise per reading (standard deviation per axis), µT.
    pub mag_noise_ut: f64,
    /// Magnetometer quantisation step, µT per LSB (0 = no quantisation).
    pub mag_lsb_ut: f64,
    /// Magnetometer full scale, µT: readings saturate at ±this.
    pub mag_range_ut: f64,
}

impl Default for SensorConfig {
    /// A DK1-class IMU (16-bit gyro ±2000 °/s, accel ±16 g, magnetometer 0.15 µT/LSB)
    /// warming from 25 °C by 5 °C, in a 48 µT field inclined 60° with 3 µT of indoor field.
    fn default() -> Self {
        Self {
            gyro_noise_dps_per_sqrt_hz: 0.005,
            gyro_scale_error_max: 0.03,
            gyro_cross_axis_max: 0.02,
            gyro_bias_max_dps: 0.1,
            gyro_bias_temperature_coefficient_max_dps_per_c: 0.02,
            gyro_bias_reference_c: 25.0,
            gyro_range_dps: 2000.0,
            gyro_lsb_dps: 2000.0 / 32768.0,
            accel_noise_ug_per_sqrt_hz: 400.0,
            accel_offset_max_mg: 50.0,
            accel_range_g: 16.0,
            accel_lsb_mg: 16000.0 / 32768.0,
            gravity_m_s2: otolith::STANDARD_GRAVITY,
            temperature_start_c: 25.0,
            temperature_rise_c: 5.0,
            temperature_time_constant_s: 20.0,
            temperature_resolution_c: 0.01,
            earth_field_ut: 48.0,
            inclination_deg: 60.0,
            indoor_field_ut: 3.0,
            mag_hard_iron_max_ut: 30.0,
            mag_soft_iron_max: 0.05,
            mag_noise_ut: 0.3,
            mag_lsb_ut: 0.15,
            mag_range_ut: 4912.0,
        }
    }
}

impl SensorConfig {
    /// Perfect sensors: no noise, scale, cross-axis, bias, offset, iron or quantisation
    /// (`K = I`, `S = I`); the environment (field, gravity, temperature) is the default.
    pub fn ideal() -> Self {
        Self {
            gyro_noise_dps_per_sqrt_hz: 0.0,
            gyro_scale_error_max: 0.0,
            gyro_cross_axis_max: 0.0,
            gyro_bias_max_dps: 0.0,
            gyro_bias_temperature_coefficient_max_dps_per_c: 0.0,
            gyro_lsb_dps: 0.0,
            accel_noise_ug_per_sqrt_hz: 0.0,
            accel_offset_max_mg: 0.0,
            accel_lsb_mg: 0.0,
            temperature_resolution_c: 0.0,
            mag_hard_iron_max_ut: 0.0,
            mag_soft_iron_max: 0.0,
            mag_noise_ut: 0.0,
            mag_lsb_ut: 0.0,
            ..Self::default()
        }
    }

    /// Checks every field; `Err` names the first bad one (`sensors.<field>`).
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &'static str, reason: &'static str| Err(Error::InvalidParameter { field, reason });
        let non_negative: [(&'static str, f64); 17] = [
            ("sensors.gyro_noise_dps_per_sqrt_hz", self.gyro_noise_dps_per_sqrt_hz),
            ("sensors.gyro_scale_error_max", self.gyro_scale_error_max),
            ("sensors.gyro_cross_axis_max", self.gyro_cross_axis_max),
            ("sensors.gyro_bias_max_dps", self.gyro_bias_max_dps),
            (
                "sensors.gyro_bias_temperature_coefficient_max_dps_per_c",
                self.gyro_bias_temperature_coefficient_max_dps_per_c,
            ),
            ("sensors.gyro_lsb_dps", self.gyro_lsb_dps),
            ("sensors.accel_noise_ug_per_sqrt_hz", self.accel_noise_ug_per_sqrt_hz),
            ("sensors.accel_offset_max_mg", self.accel_offset_max_mg),
            ("sensors.accel_lsb_mg", self.accel_lsb_mg),
            ("sensors.temperature_resolution_c", self.temperature_resolution_c),
            ("sensors.earth_field_ut", self.earth_field_ut),
            ("sensors.indoor_field_ut", self.indoor_field_ut),
            ("sensors.mag_hard_iron_max_ut", self.mag_hard_iron_max_ut),
            ("sensors.mag_soft_iron_max", self.mag_soft_iron_max),
            ("sensors.mag_noise_ut", self.mag_noise_ut),
            ("sensors.mag_lsb_ut", self.mag_lsb_ut),
            ("sensors.gravity_m_s2", self.gravity_m_s2),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(field, "must be finite and >= 0");
            }
        }
        let positive: [(&'static str, f64); 4] = [
            ("sensors.gyro_range_dps", self.gyro_range_dps),
            ("sensors.accel_range_g", self.accel_range_g),
            ("sensors.mag_range_ut", self.mag_range_ut),
            ("sensors.temperature_time_constant_s", self.temperature_time_constant_s),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(field, "must be finite and > 0");
            }
        }
        let finite: [(&'static str, f64); 4] = [
            ("sensors.gyro_bias_reference_c", self.gyro_bias_reference_c),
            ("sensors.temperature_start_c", self.temperature_start_c),
            ("sensors.temperature_rise_c", self.temperature_rise_c),
            ("sensors.inclination_deg", self.inclination_deg),
        ];
        for (field, value) in finite {
            if !value.is_finite() {
                return bad(field, "must be finite");
            }
        }
        if self.inclination_deg.abs() > 90.0 {
            return bad("sensors.inclination_deg", "must be in [-90, 90]");
        }
        if self.mag_soft_iron_max > 0.2 {
            return bad("sensors.mag_soft_iron_max", "must be <= 0.2 (keeps S positive definite)");
        }
        if self.gyro_scale_error_max > 0.2 || self.gyro_cross_axis_max > 0.2 {
            return bad("sensors.gyro_scale_error_max", "scale and cross-axis errors must be <= 0.2");
        }
        Ok(())
    }
}
