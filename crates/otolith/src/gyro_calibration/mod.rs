//! Gyro calibration: the linear error model of sec. III (eq. 3–4) with a bias that depends
//! on temperature (Fig. 3) and is learned automatically while the device is at rest.
//!
//! # Model
//! The paper's gyro error model (eq. 3) `ω̃ = ω + Sω + Mω + b + n` combines scale-factor
//! error `S` and cross-axis coupling `M` into one matrix (eq. 4):
//!
//! ```text
//! ω̃ = K ω + b(T) + n        so the corrected rate is        ω = K⁻¹ (ω̃ − b(T))
//! ```
//!
//! | symbol | meaning | unit |
//! | --- | --- | --- |
//! | `ω̃` | raw gyro reading, sensor frame | rad/s |
//! | `ω` | true angular rate, sensor frame | rad/s |
//! | `K` | scale and cross-axis matrix, 3×3, from a factory calibration (default identity) | 1 |
//! | `b(T)` | zero-rate offset (bias) at sensor temperature `T`, in raw units | rad/s |
//! | `T` | sensor temperature, `temperature_c` | °C |
//! | `n` | zero-mean noise | rad/s |
//!
//! Fig. 3 of the paper shows that even after a factory calibration the remaining offset is
//! mostly systematic and varies with temperature. It is therefore learned in use: whenever
//! the device is at rest (`ω = 0`) the reading is `ω̃ = b(T) + n`, so the low-passed reading
//! *is* the bias at the current temperature.
//!
//! # Parts
//! | module | concept |
//! | --- | --- |
//! | [`params`] | [`GyroCalibrationParams`]: rest detection, bias learning, table layout |
//! | [`rest_detector`] | deciding from gyro and accelerometer that the device is at rest |
//! | [`bias_table`] | the temperature table of `b(T)`: learning at rest and interpolation |
//! | [`text`] | the line-oriented text format that saves and loads a calibration |
//!
//! This module holds [`GyroCalibration`] itself: the scale matrix `K`, the correction
//! `ω = K⁻¹ (ω̃ − b(T))` and the per-sample [`GyroCalibration::observe`].

pub mod bias_table;
pub mod params;
pub mod rest_detector;
pub mod text;
#[cfg(test)]
mod tests;

pub use bias_table::{BiasBin, BiasEstimate, MAX_BIN_COUNT};
pub use params::GyroCalibrationParams;
pub use text::{TEXT_HEADER, TEXT_VERSION};

use bias_table::EMPTY_BIN;
use rest_detector::RestDetector;
use crate::math::sqrt;
use crate::sample::is_finite3;
use crate::Error;
use nalgebra::{Matrix3, Vector3};

/// The largest accepted gain of the scale matrix `K` and of `K⁻¹`, as the RMS singular value
/// `‖K‖_F / √3`. A MEMS gyro's sensitivity is within a few percent of its datasheet; a
/// range misconfigured between 250 and 2000 °/s is a factor 8. A gain beyond 10 is not a
/// scale but a wrong unit (and `1e-100·I` would turn every rate into infinity).
pub const MAX_SCALE_GAIN: f64 = 10.0;

/// The largest accepted gyro bias magnitude, rad/s (1 rad/s ≈ 57 °/s). MEMS zero-rate
/// offsets are specified within about ±40 °/s even for the cheapest parts; a larger
/// "bias" in a saved calibration is a corrupt file, and 1e200 would overflow to NaN.
pub const MAX_BIAS_MAGNITUDE_RAD_S: f64 = 1.0;

/// The largest accepted Frobenius condition number `‖K‖_F ‖K⁻¹‖_F` of the scale matrix
/// (3 for the identity; a realistic factory `K` is close to 3).
pub const MAX_SCALE_CONDITION: f64 = 100.0;

/// A snapshot of the calibration's rest detection and learning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroCalibrationDiagnostics {
    /// Whether the device is at rest now.
    pub at_rest: bool,
    /// How long the device has been quiet without interruption, s.
    pub still_s: f64,
    /// Rest periods entered since construction.
    pub rest_count: u64,
    /// Seconds of rest data learned since construction or [`GyroCalibration::reset_learned`].
    pub learned_s: f64,
    /// Samples at rest not learned because their temperature lay outside the table (counted
    /// at the end of each rest interval, `rest_interval_s`).
    pub out_of_range_count: u64,
    /// RMS spread of the band-limited gyro around its short-term mean, rad/s.
    pub gyro_spread_rad_s: f64,
    /// RMS spread of the band-limited accelerometer around its short-term mean, m/s².
    pub accel_spread_mps2: f64,
    /// Short-term mean of the raw gyro, rad/s (the bias while at rest).
    pub mean_gyro: Vector3<f64>,
    /// Number of filled bins in the table.
    pub filled_bin_count: usize,
}

/// `‖K‖_F ‖K⁻¹‖_F` and `K⁻¹`, or the reason `K` is unusable.
fn checked_inverse(k: &Matrix3<f64>) -> Result<Matrix3<f64>, &'static str> {
    if !k.iter().all(|x| x.is_finite()) {
        return Err("must be finite");
    }
    let inverse = k.try_inverse().ok_or("must not be singular")?;
    if !inverse.iter().all(|x| x.is_finite()) {
        return Err("must not be singular");
    }
    let gain = sqrt(k.norm_squared() / 3.0);
    let inverse_gain = sqrt(inverse.norm_squared() / 3.0);
    if !(gain <= MAX_SCALE_GAIN && inverse_gain <= MAX_SCALE_GAIN) {
        return Err("gain out of range (RMS singular value of K or K⁻¹ above MAX_SCALE_GAIN = 10)");
    }
    let condition = sqrt(k.norm_squared()) * sqrt(inverse.norm_squared());
    if condition.is_nan() || condition > MAX_SCALE_CONDITION {
        return Err(
            "is ill-conditioned (Frobenius condition number above MAX_SCALE_CONDITION = 100)",
        );
    }
    Ok(inverse)
}

/// The gyro calibration of eq. 4: factory scale matrix `K` and the temperature-dependent
/// bias table, with rest detection that keeps learning the bias. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroCalibration {
    params: GyroCalibrationParams,
    scale: Matrix3<f64>,
    scale_inverse: Matrix3<f64>,
    /// Whether `K⁻¹` is the identity (no factory scale): the correction skips the product.
    scale_is_identity: bool,
    /// Bin `i`'s estimate; empty while its weight is 0.
    bins: [BiasBin; MAX_BIN_COUNT],
    /// Bit `i` set while bin `i` is filled (weight > 0): the interpolation finds the filled
    /// neighbours of a temperature in O(1) instead of scanning the table every sample.
    filled: u128,
    table_bias_memo: bias_table::TableBiasMemo,
    /// The gain of the bias table's forgetting for the last Δt.
    forgetting_gain: crate::math::CachedGain,
    no_temperature_bias: Vector3<f64>,
    no_temperature_weight_s: f64,
    last_temperature_c: Option<f64>,
    detector: RestDetector,
    rest_count: u64,
    learned_s: f64,
    out_of_range_count: u64,
}

impl GyroCalibration {
    /// A calibration with `K = I`, an empty bias table and validated parameters.
    pub fn new(params: GyroCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self {
            params,
            scale: Matrix3::identity(),
            scale_inverse: Matrix3::identity(),
            scale_is_identity: true,
            bins: [EMPTY_BIN; MAX_BIN_COUNT],
            filled: 0,
            table_bias_memo: bias_table::TableBiasMemo::EMPTY,
            forgetting_gain: crate::math::CachedGain::default(),
            no_temperature_bias: Vector3::zeros(),
            no_temperature_weight_s: 0.0,
            last_temperature_c: None,
            detector: RestDetector::new(),
            rest_count: 0,
            learned_s: 0.0,
            out_of_range_count: 0,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &GyroCalibrationParams {
        &self.params
    }

    /// The corrected rate `ω = K⁻¹ (ω̃ − b(T))`, rad/s, from a raw reading `ω̃` in rad/s.
    /// `temperature_c` selects the bias as in [`GyroCalibration::bias`].
    #[inline]
    pub fn correct(&self, raw_gyro: &Vector3<f64>, temperature_c: Option<f64>) -> Vector3<f64> {
        self.unscaled(raw_gyro - self.bias(temperature_c))
    }

    /// [`GyroCalibration::correct`], bit for bit, with the bias table's interpolation
    /// remembered for the last temperature (the tracker's per-sample call; `temperature_c`
    /// finite when given, as [`GyroCalibration::observe_valid`]'s).
    #[inline(always)]
    pub(crate) fn correct_memoized(&mut self, raw_gyro: &Vector3<f64>, temperature_c: Option<f64>) -> Vector3<f64> {
        let bias = self.bias_memoized(temperature_c);
        self.unscaled(raw_gyro - bias)
    }

    /// `K⁻¹ v`.
    #[inline(always)]
    fn unscaled(&self, unbiased: Vector3<f64>) -> Vector3<f64> {
        if self.scale_is_identity {
            // `I · v` is `v` (to the sign of a zero), without its 15 flops.
            unbiased
        } else {
            self.scale_inverse * unbiased
        }
    }

    /// Feeds rest detection and the bias table with one finite, unsaturated sample; returns
    /// whether the device is at rest now.
    ///
    /// `raw_gyro` in rad/s, `accel` in m/s², `temperature_c` in °C (a non-finite value counts
    /// as `None`), `dt_s` the time since the previous sample, s. While at rest the bias for
    /// `temperature_c` is learned. A sample with a non-finite vector or a `dt_s` that is not
    /// finite and > 0 is ignored (the previous answer is returned); a `dt_s` longer than
    /// `rest_window_s` is a gap and restarts rest detection.
    pub fn observe(
        &mut self,
        raw_gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        temperature_c: Option<f64>,
        dt_s: f64,
    ) -> bool {
        if !(is_finite3(raw_gyro) && is_finite3(accel) && dt_s.is_finite() && dt_s > 0.0) {
            return self.detector.at_rest;
        }
        self.observe_valid(raw_gyro, accel, temperature_c.filter(|t| t.is_finite()), dt_s)
    }

    /// [`GyroCalibration::observe`] for a sample already known valid (the tracker checked
    /// it): finite vectors and temperature, `dt_s` finite and > 0.
    // The per-sample part (sums) inlined; the statistics and the learning, at one sample in
    // several, are not (docs/speed.md).
    #[inline(always)]
    pub(crate) fn observe_valid(
        &mut self,
        raw_gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        temperature_c: Option<f64>,
        dt_s: f64,
    ) -> bool {
        if temperature_c.is_some() {
            self.last_temperature_c = temperature_c;
        }
        if self.detector.add(&self.params, raw_gyro, accel, dt_s) {
            self.advance_rest_detection(raw_gyro, accel, temperature_c, dt_s);
        }
        self.detector.at_rest
    }

    /// Rest detection's statistics advance; at rest the table learns the short-term mean
    /// over the seconds they advanced (the mean moves only then).
    #[inline(never)]
    fn advance_rest_detection(&mut self, raw_gyro: &Vector3<f64>, accel: &Vector3<f64>, temperature_c: Option<f64>, dt_s: f64) {
        let was_at_rest = self.detector.at_rest;
        let (stepped_s, samples) = self.detector.advance(&self.params, raw_gyro, accel, dt_s);
        if self.detector.at_rest && stepped_s > 0.0 {
            if !was_at_rest {
                self.rest_count += 1;
            }
            self.learn(temperature_c, stepped_s, samples);
        }
    }

    /// Forgets the whole bias table and the no-temperature estimate (also values set with
    /// [`GyroCalibration::set_bias_table`]); keeps `K`, the parameters and rest detection.
    pub fn reset_learned(&mut self) {
        self.bins = [EMPTY_BIN; MAX_BIN_COUNT];
        self.filled = 0;
        self.table_bias_memo = bias_table::TableBiasMemo::EMPTY;
        self.no_temperature_bias = Vector3::zeros();
        self.no_temperature_weight_s = 0.0;
        self.learned_s = 0.0;
    }

    /// Restarts rest detection (e.g. after a gap in the stream); the table is kept.
    pub fn reset_rest_detection(&mut self) {
        self.detector = RestDetector::new();
    }

    /// Sets the scale and cross-axis matrix `K` (eq. 4). Rejects a non-finite, singular or
    /// ill-conditioned `K` (Frobenius condition number above [`MAX_SCALE_CONDITION`]) with
    /// [`Error::InvalidParameter`] naming `gyro_calibration.scale`; nothing changes then.
    pub fn set_scale(&mut self, k: Matrix3<f64>) -> Result<(), Error> {
        let inverse = checked_inverse(&k).map_err(|reason| Error::InvalidParameter {
            field: "gyro_calibration.scale",
            reason,
        })?;
        self.scale = k;
        self.scale_inverse = inverse;
        self.scale_is_identity = inverse == Matrix3::identity();
        Ok(())
    }

    /// The scale and cross-axis matrix `K`.
    pub fn scale(&self) -> Matrix3<f64> {
        self.scale
    }

    /// `K⁻¹`, applied by [`GyroCalibration::correct`].
    pub fn scale_inverse(&self) -> Matrix3<f64> {
        self.scale_inverse
    }

    /// Whether the device was at rest at the last observed sample.
    pub fn is_at_rest(&self) -> bool {
        self.detector.at_rest
    }

    /// Rest periods entered since construction.
    pub fn rest_count(&self) -> u64 {
        self.rest_count
    }

    /// Seconds of rest data learned since construction or [`GyroCalibration::reset_learned`].
    pub fn learned_s(&self) -> f64 {
        self.learned_s
    }

    /// The last finite temperature observed, °C.
    pub fn last_temperature_c(&self) -> Option<f64> {
        self.last_temperature_c
    }

    /// A snapshot of rest detection and learning.
    pub fn diagnostics(&self) -> GyroCalibrationDiagnostics {
        GyroCalibrationDiagnostics {
            at_rest: self.detector.at_rest,
            still_s: self.detector.still_s,
            rest_count: self.rest_count,
            learned_s: self.learned_s,
            out_of_range_count: self.out_of_range_count,
            gyro_spread_rad_s: sqrt(self.detector.gyro_spread_sq),
            accel_spread_mps2: sqrt(self.detector.accel_spread_sq),
            mean_gyro: self.detector.mean_gyro,
            filled_bin_count: self.filled_bin_count(),
        }
    }

}

