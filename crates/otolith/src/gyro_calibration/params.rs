//! Parameters of the gyro calibration (sec. III, eq. 3–4): rest detection, bias learning
//! and the layout of the temperature table. Times in s, rates in rad/s, accelerations in
//! m/s², angles in rad, temperatures in °C; see [`super`] for the model and the symbols
//! and [`super::rest_detector`] / [`super::bias_table`] for how each field is used.

use super::MAX_BIN_COUNT;
use crate::error::require_positive;
use crate::Error;

const DEGREE: f64 = core::f64::consts::PI / 180.0;

/// Parameters of the gyro calibration: rest detection, bias learning and the bias table.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GyroCalibrationParams {
    /// How long the device must be continuously quiet before it can count as at rest and its
    /// bias is learned; also the memory of the trend fits, s. Default 1.0.
    pub rest_window_s: f64,
    /// Time constant of the short-term means and spreads used by rest detection, s; at
    /// most `rest_window_s`. Default 0.2.
    pub rest_filter_time_constant_s: f64,
    /// Time constant τₙ of the low-pass that band-limits the readings before their spreads
    /// are measured, s: white noise of density N (per √Hz and axis) then shows a spread of
    /// √3 N/√(2τₙ) (three axes) at any rate well above 1/τₙ. Default 0.02 (8 Hz).
    pub rest_noise_time_constant_s: f64,
    /// Interval at which the rest statistics (band limit, short-term means, spreads, trend
    /// fits) advance, taking the interval's mean readings, s; 0 advances them at every
    /// sample. At most `rest_noise_time_constant_s`: the interval's mean is itself a band
    /// limit (a box of this length), above the one of τₙ. Default 0.02 (0.01 scored the
    /// same on BROAD's cross-validation and costs 53 instructions a sample more at 286 Hz,
    /// docs/speed.md).
    pub rest_interval_s: f64,
    /// Largest RMS spread of the band-limited gyro around its short-term mean (three axes
    /// together), and largest fitted change of the gyro over one `rest_window_s` at rest,
    /// rad/s. A gyro of 0.005–0.01 °/s/√Hz shows 0.04–0.09 °/s; a head held still by a
    /// person shows 0.5–1 °/s of tremor. Default 1 °/s = 0.017 453 rad/s.
    pub rest_gyro_threshold_rad_s: f64,
    /// Largest RMS spread of the band-limited accelerometer around its short-term mean
    /// (three axes together), m/s². An accelerometer of 400 µg/√Hz shows 0.034 m/s².
    /// Default 0.1.
    pub rest_accel_threshold_mps2: f64,
    /// Largest fitted turn of the accelerometer over one `rest_window_s` at rest, rad; below
    /// π/2. Default 0.005 rad (0.29°).
    pub rest_tilt_threshold_rad: f64,
    /// Largest plausible bias magnitude, rad/s: a short-term mean gyro norm above this is
    /// rotation, the device is not at rest and nothing is learned. Default 5 °/s =
    /// 0.087 266 rad/s.
    pub max_bias_rad_s: f64,
    /// Time constant with which a bias estimate follows the rest readings, s. Default 3.0.
    pub bias_time_constant_s: f64,
    /// How many seconds of rest data the starting value of an empty bin counts for: a new
    /// estimate is the running mean of this prior and its data until the data outweigh
    /// `bias_time_constant_s`, then it forgets exponentially, s. Default 0.5.
    pub bias_prior_weight_s: f64,
    /// Lower edge of the first temperature bin, °C. Default −10.
    pub temperature_min_c: f64,
    /// Width of a temperature bin, °C. Default 1.0.
    pub bin_width_c: f64,
    /// Number of temperature bins, 1 to [`MAX_BIN_COUNT`]. Default 64 (−10 °C to 54 °C).
    pub bin_count: usize,
}

impl Default for GyroCalibrationParams {
    fn default() -> Self {
        Self {
            rest_window_s: 1.0,
            rest_filter_time_constant_s: 0.2,
            rest_noise_time_constant_s: 0.02,
            rest_interval_s: 0.02,
            rest_gyro_threshold_rad_s: 1.0 * DEGREE,
            rest_accel_threshold_mps2: 0.1,
            rest_tilt_threshold_rad: 0.005,
            max_bias_rad_s: 5.0 * DEGREE,
            bias_time_constant_s: 3.0,
            bias_prior_weight_s: 0.5,
            temperature_min_c: -10.0,
            bin_width_c: 1.0,
            bin_count: 64,
        }
    }
}

impl GyroCalibrationParams {
    /// Index of the bias-table bin holding `temperature_c` (bin `i` covers
    /// `[min + i·w, min + (i+1)·w)`), or `None` outside the table (or not finite).
    pub fn bin_index(&self, temperature_c: f64) -> Option<usize> {
        let p = (temperature_c - self.temperature_min_c) / self.bin_width_c;
        if p >= 0.0 && p < self.bin_count as f64 {
            Some((p as usize).min(self.bin_count - 1))
        } else {
            None
        }
    }

    /// Checks every field; the error names it as `gyro_calibration.<field>`.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("gyro_calibration.rest_window_s", self.rest_window_s)?;
        require_positive(
            "gyro_calibration.rest_filter_time_constant_s",
            self.rest_filter_time_constant_s,
        )?;
        if self.rest_filter_time_constant_s > self.rest_window_s {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.rest_filter_time_constant_s",
                reason: "must be <= rest_window_s",
            });
        }
        require_positive(
            "gyro_calibration.rest_noise_time_constant_s",
            self.rest_noise_time_constant_s,
        )?;
        if self.rest_noise_time_constant_s > self.rest_filter_time_constant_s {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.rest_noise_time_constant_s",
                reason: "must be <= rest_filter_time_constant_s",
            });
        }
        crate::error::require_non_negative("gyro_calibration.rest_interval_s", self.rest_interval_s)?;
        if self.rest_interval_s > self.rest_noise_time_constant_s {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.rest_interval_s",
                reason: "must be <= rest_noise_time_constant_s",
            });
        }
        require_positive(
            "gyro_calibration.rest_gyro_threshold_rad_s",
            self.rest_gyro_threshold_rad_s,
        )?;
        require_positive(
            "gyro_calibration.rest_accel_threshold_mps2",
            self.rest_accel_threshold_mps2,
        )?;
        require_positive(
            "gyro_calibration.rest_tilt_threshold_rad",
            self.rest_tilt_threshold_rad,
        )?;
        if self.rest_tilt_threshold_rad >= core::f64::consts::FRAC_PI_2 {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.rest_tilt_threshold_rad",
                reason: "must be < pi/2",
            });
        }
        require_positive("gyro_calibration.max_bias_rad_s", self.max_bias_rad_s)?;
        require_positive(
            "gyro_calibration.bias_time_constant_s",
            self.bias_time_constant_s,
        )?;
        require_positive(
            "gyro_calibration.bias_prior_weight_s",
            self.bias_prior_weight_s,
        )?;
        if !self.temperature_min_c.is_finite() {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.temperature_min_c",
                reason: "must be finite",
            });
        }
        require_positive("gyro_calibration.bin_width_c", self.bin_width_c)?;
        if self.bin_count == 0 || self.bin_count > MAX_BIN_COUNT {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.bin_count",
                reason: "must be between 1 and MAX_BIN_COUNT (128)",
            });
        }
        let top = self.temperature_min_c + self.bin_width_c * self.bin_count as f64;
        if !top.is_finite() {
            return Err(Error::InvalidParameter {
                field: "gyro_calibration.bin_width_c",
                reason: "the table's upper edge must be finite",
            });
        }
        Ok(())
    }
}

