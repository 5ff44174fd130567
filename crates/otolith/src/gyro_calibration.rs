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
//! # Rest detection
//! Without allocation, per sample ([`GyroCalibration::observe`]):
//! * the gyro and the accelerometer are low-passed with time constant
//!   `rest_filter_time_constant_s` (their *short-term means*; until one time constant of
//!   data has arrived they average cumulatively, so they settle at once);
//! * the squared deviation of each raw reading from its short-term mean is low-passed too:
//!   its square root is the RMS *spread* (three axes together);
//! * the device is *quiet* while the gyro spread is at most `rest_gyro_threshold_rad_s`, the
//!   accelerometer spread at most `rest_accel_threshold_mps2`, the short-term mean gyro norm
//!   at most `max_bias_rad_s` (a larger mean is rotation, not bias) and the short-term mean
//!   accelerometer norm within 50 % of standard gravity. Anything else starts a new still
//!   period;
//! * over the still period a straight line is fitted to the raw gyro and to the raw
//!   accelerometer (least squares, weights `Δt`, forgetting with time constant
//!   `rest_window_s`). This catches slow motions that a spread cannot see: a slowly changing
//!   rate, or a slow tilt, which shows only in the accelerometer because a constant rate
//!   reads like a bias;
//! * once the device has been quiet for `rest_window_s`, it is *at rest* while the fitted
//!   change of the gyro over one window is at most `rest_gyro_threshold_rad_s` and the
//!   fitted turn of the accelerometer over one window (its change across its direction,
//!   relative to its length) is at most `rest_tilt_threshold_rad`. A failed fit also starts
//!   a new still period.
//!
//! Limits: a rotation at a constant rate about the gravity vector, slower than
//! `max_bias_rad_s`, is indistinguishable from a bias with a gyro and an accelerometer; a
//! constant tilting rotation is caught above `rest_tilt_threshold_rad / rest_window_s`, and a
//! rate that changes at more than `rest_gyro_threshold_rad_s / rest_window_s` per second.
//!
//! # Learning and the bias table
//! The bias is kept in a table of `bin_count` temperature bins of width `bin_width_c` from
//! `temperature_min_c` (bin `i` covers `[min + i·w, min + (i+1)·w)`), plus one estimate for
//! samples without a temperature. Each filled bin holds a node: a temperature inside the
//! bin, the bias there and a weight, the seconds of rest data it has learned from.
//!
//! While at rest, the node of the bin holding the current temperature `T` moves towards
//! `(T, ω̄)`, `ω̄` the short-term mean gyro, temperature and bias with the same gain (so the
//! node stays on a linearly varying `b(T)` while the temperature drifts):
//! `e ← e + g (ω̄ − e)` with `g = max(1 − exp(−Δt/τ), Δt / (w₀ + w + Δt))`, `τ` =
//! `bias_time_constant_s`, `w` the node's weight and `w₀` = `bias_prior_weight_s`. So a new
//! node first averages its data together with its starting value (worth `w₀` seconds of
//! data) and, once it has learned for about `τ`, forgets exponentially with time constant
//! `τ`. A temperature outside the table is not learned.
//!
//! Learning is smooth: an empty bin's node starts at `(T, b(T))`, on the current curve, so
//! filling it leaves `b` unchanged at every temperature; from there `b(T)` moves by at most
//! the fraction `g` of its error per sample. Learning in the middle of a session therefore
//! never makes the corrected rate jump.
//!
//! [`GyroCalibration::bias`]`(Some(T))` interpolates linearly between the nearest filled
//! nodes below and above `T`; outside the filled range it is the nearest node; with no
//! filled bin it is the no-temperature estimate, else zero. `bias(None)` is the
//! no-temperature estimate, else the table at the last temperature observed, else zero.
//!
//! # Text format
//! [`GyroCalibration::to_text`] / [`GyroCalibration::from_text`] save and load the
//! calibration (not the rest-detection parameters or state). Version 1, line oriented,
//! ASCII, values separated by white space, numbers as Rust writes `f64` with `{:?}` (the
//! shortest text that reads back to the same value, so a round trip is exact):
//!
//! ```text
//! otolith-gyro-calibration 1
//! scale K00 K01 K02 K10 K11 K12 K20 K21 K22      (K row by row)
//! temperature_min_c -10.0
//! bin_width_c 1.0
//! bin_count 64
//! no_temperature bx by bz weight_s               (optional, at most once)
//! bin T bx by bz weight_s                        (one per filled bin, any order)
//! end
//! ```
//!
//! The lines must come in this order. `T` is the node's temperature, °C, and selects its
//! bin; biases are rad/s, weights seconds (> 0). Empty lines and lines starting with `#`
//! are ignored. Anything else — a missing or repeated line, a wrong
//! count of values, a value that is not a finite number, a bin outside the table or given
//! twice, a singular `K`, text after `end` — is an [`Error::Parse`]; reading never panics.
//! Reading ([`GyroCalibration::from_text`]) and writing into any [`core::fmt::Write`]
//! ([`GyroCalibration::write_text`]) work without `alloc`; `to_text` needs it.

use crate::error::require_positive;
use crate::math::{gain_from_time_constant, sqrt};
use crate::sample::is_finite3;
use crate::Error;
use core::fmt;
use nalgebra::{Matrix3, Vector3};

/// The largest `bin_count` the table can hold (its storage is a fixed-size array).
pub const MAX_BIN_COUNT: usize = 128;

/// The largest accepted Frobenius condition number `‖K‖_F ‖K⁻¹‖_F` of the scale matrix
/// (3 for the identity; a realistic factory `K` is close to 3).
pub const MAX_SCALE_CONDITION: f64 = 100.0;

/// First word of the text format's header line.
pub const TEXT_HEADER: &str = "otolith-gyro-calibration";

/// Version of the text format written by [`GyroCalibration::to_text`].
pub const TEXT_VERSION: u32 = 1;

/// At rest the accelerometer must read standard gravity within this relative tolerance.
const REST_GRAVITY_TOLERANCE: f64 = 0.5;

const DEGREE: f64 = core::f64::consts::PI / 180.0;

/// Parameters of the gyro calibration: rest detection, bias learning and the bias table.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroCalibrationParams {
    /// How long the device must be continuously quiet before it can count as at rest and its
    /// bias is learned; also the memory of the trend fits, s. Default 1.0.
    pub rest_window_s: f64,
    /// Time constant of the short-term means and spreads used by rest detection, s; at
    /// most `rest_window_s`. Default 0.2.
    pub rest_filter_time_constant_s: f64,
    /// Largest RMS spread of the gyro around its short-term mean (three axes together), and
    /// largest fitted change of the gyro over one `rest_window_s` at rest, rad/s. Per-axis
    /// white noise σ gives a spread of about √3 σ; a head held still by a person shows
    /// 0.5–1 °/s of tremor. Default 1 °/s = 0.017 453 rad/s.
    pub rest_gyro_threshold_rad_s: f64,
    /// Largest RMS spread of the accelerometer around its short-term mean (three axes
    /// together), m/s². Default 0.2.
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
            rest_gyro_threshold_rad_s: 1.0 * DEGREE,
            rest_accel_threshold_mps2: 0.2,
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

/// One filled bin of the bias table: a node of the piecewise linear `b(T)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasBin {
    /// The node's temperature, °C (for a learned node, the mean temperature of its data);
    /// it lies inside its bin and selects it.
    pub temperature_c: f64,
    /// The bias `b(T)` in raw units, rad/s.
    pub bias: Vector3<f64>,
    /// Seconds of rest data the estimate was learned from (or the weight it was given); > 0.
    pub weight_s: f64,
}

const EMPTY_BIN: BiasBin = BiasBin {
    temperature_c: 0.0,
    bias: Vector3::new(0.0, 0.0, 0.0),
    weight_s: 0.0,
};

/// The bias estimate used for samples without a temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasEstimate {
    /// The bias in raw units, rad/s.
    pub bias: Vector3<f64>,
    /// Seconds of rest data the estimate was learned from (or the weight it was given); > 0.
    pub weight_s: f64,
}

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
    /// Samples at rest not learned because their temperature lay outside the table.
    pub out_of_range_count: u64,
    /// RMS spread of the gyro around its short-term mean, rad/s.
    pub gyro_spread_rad_s: f64,
    /// RMS spread of the accelerometer around its short-term mean, m/s².
    pub accel_spread_mps2: f64,
    /// Short-term mean of the raw gyro, rad/s (the bias while at rest).
    pub mean_gyro: Vector3<f64>,
    /// Number of filled bins in the table.
    pub filled_bin_count: usize,
}

/// Exponentially weighted least-squares fit of a straight line to a vector signal, in
/// *age* coordinates (`a = now − t`, so the newest sample has age 0). Weights are
/// `Δt · exp(−a/τ)`; values are taken relative to `reference` for precision.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TrendFit {
    reference: Vector3<f64>,
    /// Σw, Σw·a, Σw·a².
    s0: f64,
    s1: f64,
    s2: f64,
    /// Σw·x, Σw·a·x.
    x: Vector3<f64>,
    ax: Vector3<f64>,
}

impl TrendFit {
    fn new(reference: Vector3<f64>) -> Self {
        Self {
            reference,
            s0: 0.0,
            s1: 0.0,
            s2: 0.0,
            x: Vector3::zeros(),
            ax: Vector3::zeros(),
        }
    }

    /// Ages every sample by `dt_s`, forgets with factor `keep`, adds `value` at age 0.
    fn add(&mut self, value: &Vector3<f64>, dt_s: f64, keep: f64) {
        self.s2 = keep * (self.s2 + 2.0 * dt_s * self.s1 + dt_s * dt_s * self.s0);
        self.s1 = keep * (self.s1 + dt_s * self.s0);
        self.s0 = keep * self.s0 + dt_s;
        self.ax = keep * (self.ax + dt_s * self.x);
        self.x = keep * self.x + dt_s * (value - self.reference);
    }

    /// The fitted rate of change per second (forward in time), zero while undetermined.
    fn slope(&self) -> Vector3<f64> {
        let determinant = self.s0 * self.s2 - self.s1 * self.s1;
        if determinant > 0.0 {
            -(self.s0 * self.ax - self.s1 * self.x) / determinant
        } else {
            Vector3::zeros()
        }
    }
}

/// Rest detector state: short-term means, spreads, and the trend fits of the still period.
#[derive(Debug, Clone, PartialEq)]
struct RestDetector {
    started: bool,
    age_s: f64,
    spread_age_s: f64,
    mean_gyro: Vector3<f64>,
    mean_accel: Vector3<f64>,
    gyro_spread_sq: f64,
    accel_spread_sq: f64,
    gyro_trend: TrendFit,
    accel_trend: TrendFit,
    still_s: f64,
    at_rest: bool,
}

impl RestDetector {
    fn new() -> Self {
        Self {
            started: false,
            age_s: 0.0,
            spread_age_s: 0.0,
            mean_gyro: Vector3::zeros(),
            mean_accel: Vector3::zeros(),
            gyro_spread_sq: 0.0,
            accel_spread_sq: 0.0,
            gyro_trend: TrendFit::new(Vector3::zeros()),
            accel_trend: TrendFit::new(Vector3::zeros()),
            still_s: 0.0,
            at_rest: false,
        }
    }

    fn start(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) {
        *self = Self::new();
        self.started = true;
        self.age_s = dt_s;
        self.mean_gyro = *gyro;
        self.mean_accel = *accel;
        self.restart_still_period();
    }

    fn restart_still_period(&mut self) {
        self.still_s = 0.0;
        self.gyro_trend = TrendFit::new(self.mean_gyro);
        self.accel_trend = TrendFit::new(self.mean_accel);
    }

    /// One sample; returns whether the device is at rest now.
    fn update(
        &mut self,
        p: &GyroCalibrationParams,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        dt_s: f64,
    ) -> bool {
        if !self.started || dt_s > p.rest_window_s {
            self.start(gyro, accel, dt_s);
            return false;
        }
        let exp_gain = gain_from_time_constant(dt_s, p.rest_filter_time_constant_s);

        // Short-term means (cumulative averages until one time constant of data).
        self.age_s += dt_s;
        let gain = exp_gain.max(dt_s / self.age_s);
        let gyro_deviation = gyro - self.mean_gyro;
        let accel_deviation = accel - self.mean_accel;
        self.mean_gyro += gain * gyro_deviation;
        self.mean_accel += gain * accel_deviation;

        // Spreads around them.
        self.spread_age_s += dt_s;
        let spread_gain = exp_gain.max(dt_s / self.spread_age_s);
        self.gyro_spread_sq += spread_gain * (gyro_deviation.norm_squared() - self.gyro_spread_sq);
        self.accel_spread_sq +=
            spread_gain * (accel_deviation.norm_squared() - self.accel_spread_sq);

        let gravity_sq = self.mean_accel.norm_squared();
        let g_low = (1.0 - REST_GRAVITY_TOLERANCE) * crate::STANDARD_GRAVITY;
        let g_high = (1.0 + REST_GRAVITY_TOLERANCE) * crate::STANDARD_GRAVITY;
        let quiet = self.gyro_spread_sq <= square(p.rest_gyro_threshold_rad_s)
            && self.accel_spread_sq <= square(p.rest_accel_threshold_mps2)
            && self.mean_gyro.norm_squared() <= square(p.max_bias_rad_s)
            && gravity_sq >= g_low * g_low
            && gravity_sq <= g_high * g_high;
        if !quiet {
            self.restart_still_period();
            self.at_rest = false;
            return false;
        }

        // Trends of the raw signals over the still period (memory one window).
        let keep = 1.0 - gain_from_time_constant(dt_s, p.rest_window_s);
        self.gyro_trend.add(gyro, dt_s, keep);
        self.accel_trend.add(accel, dt_s, keep);
        self.still_s += dt_s;
        if self.still_s < p.rest_window_s {
            self.at_rest = false;
            return false;
        }
        // Over one window: change of the gyro rate, and turn of the accelerometer (its
        // change across the mean direction, relative to its length).
        let gyro_change = self.gyro_trend.slope() * p.rest_window_s;
        let accel_change = self.accel_trend.slope() * p.rest_window_s;
        let across = accel_change.cross(&self.mean_accel).norm_squared() / gravity_sq;
        let steady = gyro_change.norm_squared() <= square(p.rest_gyro_threshold_rad_s)
            && across <= square(p.rest_tilt_threshold_rad) * gravity_sq;
        if !steady {
            self.restart_still_period();
        }
        self.at_rest = steady;
        steady
    }
}

#[inline]
fn square(x: f64) -> f64 {
    x * x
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
    /// Bin `i`'s estimate; empty while its weight is 0.
    bins: [BiasBin; MAX_BIN_COUNT],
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
            bins: [EMPTY_BIN; MAX_BIN_COUNT],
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
    pub fn correct(&self, raw_gyro: &Vector3<f64>, temperature_c: Option<f64>) -> Vector3<f64> {
        self.scale_inverse * (raw_gyro - self.bias(temperature_c))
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
        let temperature_c = temperature_c.filter(|t| t.is_finite());
        if temperature_c.is_some() {
            self.last_temperature_c = temperature_c;
        }
        let was_at_rest = self.detector.at_rest;
        let at_rest = self.detector.update(&self.params, raw_gyro, accel, dt_s);
        if at_rest {
            if !was_at_rest {
                self.rest_count += 1;
            }
            self.learn(temperature_c, dt_s);
        }
        at_rest
    }

    /// Moves the estimate for `temperature_c` towards the short-term mean gyro.
    fn learn(&mut self, temperature_c: Option<f64>, dt_s: f64) {
        let forgetting = gain_from_time_constant(dt_s, self.params.bias_time_constant_s);
        let prior_s = self.params.bias_prior_weight_s;
        // Running mean of prior and data, then exponential forgetting.
        let gain = |weight_s: f64| forgetting.max(dt_s / (prior_s + weight_s + dt_s));
        let target = self.detector.mean_gyro;
        match temperature_c {
            Some(t) => {
                let Some(i) = self.bin_index(t) else {
                    self.out_of_range_count += 1;
                    return;
                };
                if self.bins[i].weight_s <= 0.0 {
                    // A new node on the current b(T): b(T) stays unchanged everywhere.
                    self.bins[i] = BiasBin {
                        temperature_c: t,
                        bias: self.table_bias(t),
                        weight_s: 0.0,
                    };
                }
                let bin = &mut self.bins[i];
                // Node temperature and bias follow the rest data together.
                let gain = gain(bin.weight_s);
                let temperature_c = bin.temperature_c + gain * (t - bin.temperature_c);
                if temperature_c >= bin.temperature_c.min(t)
                    && temperature_c <= bin.temperature_c.max(t)
                {
                    bin.temperature_c = temperature_c;
                }
                bin.bias += gain * (target - bin.bias);
                bin.weight_s += dt_s;
            }
            None => {
                if self.no_temperature_weight_s <= 0.0 {
                    self.no_temperature_bias = self.bias(None);
                }
                self.no_temperature_bias +=
                    gain(self.no_temperature_weight_s) * (target - self.no_temperature_bias);
                self.no_temperature_weight_s += dt_s;
            }
        }
        self.learned_s += dt_s;
    }

    /// The bias `b(T)` in raw units, rad/s: linear interpolation between the nearest filled
    /// bins (see the module docs for the fallbacks). A non-finite temperature counts as `None`.
    pub fn bias(&self, temperature_c: Option<f64>) -> Vector3<f64> {
        match temperature_c.filter(|t| t.is_finite()) {
            Some(t) => self.table_bias(t),
            None => {
                if self.no_temperature_weight_s > 0.0 {
                    self.no_temperature_bias
                } else if let Some(t) = self.last_temperature_c {
                    self.table_bias(t)
                } else {
                    Vector3::zeros()
                }
            }
        }
    }

    /// The table interpolated at `t` (finite), else the no-temperature estimate, else zero.
    fn table_bias(&self, t: f64) -> Vector3<f64> {
        let n = self.params.bin_count;
        let filled = |i: usize| self.bins[i].weight_s > 0.0;
        // The bin holding t, clamped to the table; nodes lie inside their bins, so the
        // nearest filled nodes below and above t are found from there.
        let p = (t - self.params.temperature_min_c) / self.params.bin_width_c;
        let home = if p <= 0.0 {
            0
        } else if p >= (n - 1) as f64 {
            n - 1
        } else {
            p as usize
        };
        let below = |end: usize| (0..end).rev().find(|&i| filled(i));
        let above = |start: usize| (start..n).find(|&i| filled(i));
        let (lower, upper) = if filled(home) {
            if t >= self.bins[home].temperature_c {
                (Some(home), above(home + 1))
            } else {
                (below(home), Some(home))
            }
        } else {
            (below(home), above(home + 1))
        };
        match (lower, upper) {
            (Some(l), Some(u)) => {
                let (low, high) = (&self.bins[l], &self.bins[u]);
                let alpha = (t - low.temperature_c) / (high.temperature_c - low.temperature_c);
                low.bias + alpha * (high.bias - low.bias)
            }
            (Some(i), None) | (None, Some(i)) => self.bins[i].bias,
            (None, None) => {
                if self.no_temperature_weight_s > 0.0 {
                    self.no_temperature_bias
                } else {
                    Vector3::zeros()
                }
            }
        }
    }

    /// Forgets the whole bias table and the no-temperature estimate (also values set with
    /// [`GyroCalibration::set_bias_table`]); keeps `K`, the parameters and rest detection.
    pub fn reset_learned(&mut self) {
        self.bins = [EMPTY_BIN; MAX_BIN_COUNT];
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

    /// Index of the bin holding `temperature_c`, or `None` outside the table (or not finite).
    pub fn bin_index(&self, temperature_c: f64) -> Option<usize> {
        let p = (temperature_c - self.params.temperature_min_c) / self.params.bin_width_c;
        if p >= 0.0 && p < self.params.bin_count as f64 {
            Some((p as usize).min(self.params.bin_count - 1))
        } else {
            None
        }
    }

    /// Centre temperature of bin `index`, °C.
    pub fn bin_centre_c(&self, index: usize) -> f64 {
        self.params.temperature_min_c + (index as f64 + 0.5) * self.params.bin_width_c
    }

    /// The filled bins, ascending in temperature.
    pub fn bias_bins(&self) -> impl Iterator<Item = BiasBin> + '_ {
        self.bins[..self.params.bin_count]
            .iter()
            .copied()
            .filter(|bin| bin.weight_s > 0.0)
    }

    /// Number of filled bins.
    pub fn filled_bin_count(&self) -> usize {
        self.bias_bins().count()
    }

    fn check_bin(&self, bin: &BiasBin) -> Result<usize, &'static str> {
        let i = self
            .bin_index(bin.temperature_c)
            .ok_or("temperature outside the table")?;
        if !is_finite3(&bin.bias) {
            return Err("bias must be finite");
        }
        if !(bin.weight_s.is_finite() && bin.weight_s > 0.0) {
            return Err("weight must be finite and > 0");
        }
        Ok(i)
    }

    /// Replaces the whole table by `bins` (e.g. a factory calibration at several
    /// temperatures). Each bin must lie inside the table, be finite, have a weight > 0, and
    /// no two may fall in the same bin; otherwise [`Error::InvalidParameter`] naming
    /// `gyro_calibration.bias_table` and nothing changes. The no-temperature estimate is kept.
    pub fn set_bias_table(&mut self, bins: &[BiasBin]) -> Result<(), Error> {
        let invalid = |reason| Error::InvalidParameter {
            field: "gyro_calibration.bias_table",
            reason,
        };
        let mut taken = [false; MAX_BIN_COUNT];
        for bin in bins {
            let i = self.check_bin(bin).map_err(invalid)?;
            if taken[i] {
                return Err(invalid("two entries fall in the same bin"));
            }
            taken[i] = true;
        }
        self.bins = [EMPTY_BIN; MAX_BIN_COUNT];
        for bin in bins {
            if let Some(i) = self.bin_index(bin.temperature_c) {
                self.bins[i] = *bin;
            }
        }
        Ok(())
    }

    /// Sets (or overwrites) the one bin holding `bin.temperature_c`; errors as
    /// [`GyroCalibration::set_bias_table`].
    pub fn set_bias_bin(&mut self, bin: BiasBin) -> Result<(), Error> {
        let i = self
            .check_bin(&bin)
            .map_err(|reason| Error::InvalidParameter {
                field: "gyro_calibration.bias_table",
                reason,
            })?;
        self.bins[i] = bin;
        Ok(())
    }

    /// The estimate used without a temperature, if one was learned or set.
    pub fn no_temperature_bias(&self) -> Option<BiasEstimate> {
        (self.no_temperature_weight_s > 0.0).then_some(BiasEstimate {
            bias: self.no_temperature_bias,
            weight_s: self.no_temperature_weight_s,
        })
    }

    /// Sets or (`None`) clears the estimate used without a temperature. A non-finite bias or
    /// a weight not > 0 is rejected with [`Error::InvalidParameter`] naming
    /// `gyro_calibration.no_temperature_bias`.
    pub fn set_no_temperature_bias(&mut self, estimate: Option<BiasEstimate>) -> Result<(), Error> {
        match estimate {
            None => {
                self.no_temperature_bias = Vector3::zeros();
                self.no_temperature_weight_s = 0.0;
            }
            Some(e) => {
                if !(is_finite3(&e.bias) && e.weight_s.is_finite() && e.weight_s > 0.0) {
                    return Err(Error::InvalidParameter {
                        field: "gyro_calibration.no_temperature_bias",
                        reason: "bias must be finite and weight finite and > 0",
                    });
                }
                self.no_temperature_bias = e.bias;
                self.no_temperature_weight_s = e.weight_s;
            }
        }
        Ok(())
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

    /// Writes the calibration in the text format of the module docs (version 1).
    pub fn write_text<W: fmt::Write>(&self, out: &mut W) -> fmt::Result {
        writeln!(out, "{TEXT_HEADER} {TEXT_VERSION}")?;
        out.write_str("scale")?;
        for r in 0..3 {
            for c in 0..3 {
                write!(out, " {:?}", self.scale[(r, c)])?;
            }
        }
        out.write_str("\n")?;
        writeln!(out, "temperature_min_c {:?}", self.params.temperature_min_c)?;
        writeln!(out, "bin_width_c {:?}", self.params.bin_width_c)?;
        writeln!(out, "bin_count {}", self.params.bin_count)?;
        if let Some(e) = self.no_temperature_bias() {
            writeln!(
                out,
                "no_temperature {:?} {:?} {:?} {:?}",
                e.bias.x, e.bias.y, e.bias.z, e.weight_s
            )?;
        }
        for bin in self.bias_bins() {
            writeln!(
                out,
                "bin {:?} {:?} {:?} {:?} {:?}",
                bin.temperature_c, bin.bias.x, bin.bias.y, bin.bias.z, bin.weight_s
            )?;
        }
        out.write_str("end\n")
    }

    /// The calibration in the text format of the module docs (version 1).
    #[cfg(feature = "alloc")]
    pub fn to_text(&self) -> alloc::string::String {
        let mut text = alloc::string::String::new();
        // Writing into a String cannot fail.
        let _ = self.write_text(&mut text);
        text
    }

    /// Reads a calibration written by [`GyroCalibration::to_text`]: `K`, the table layout
    /// and the bias estimates; the rest-detection parameters are the defaults. Malformed
    /// text is an [`Error::Parse`].
    pub fn from_text(text: &str) -> Result<Self, Error> {
        Self::from_text_with_params(text, GyroCalibrationParams::default())
    }

    /// As [`GyroCalibration::from_text`], with the rest-detection and learning parameters
    /// of `params`; its table layout (`temperature_min_c`, `bin_width_c`, `bin_count`) is
    /// replaced by the text's. Invalid `params` are an [`Error::InvalidParameter`].
    pub fn from_text_with_params(text: &str, params: GyroCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        let parse = |reason| Error::Parse { reason };
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|line| !line.is_empty() && !line.starts_with('#'));

        let header = lines.next().ok_or(parse("empty text"))?;
        let mut words = header.split_ascii_whitespace();
        if words.next() != Some(TEXT_HEADER) {
            return Err(parse("not an otolith gyro calibration (wrong header)"));
        }
        match (words.next(), words.next()) {
            (Some("1"), None) => {}
            (Some(_), None) => return Err(parse("unsupported format version")),
            _ => return Err(parse("header must be `otolith-gyro-calibration <version>`")),
        }

        let k: [f64; 9] = keyed_numbers(lines.next(), "scale")?;
        let [temperature_min_c] = keyed_numbers(lines.next(), "temperature_min_c")?;
        let [bin_width_c] = keyed_numbers(lines.next(), "bin_width_c")?;
        let bin_count = keyed_count(lines.next(), "bin_count")?;
        let params = GyroCalibrationParams {
            temperature_min_c,
            bin_width_c,
            bin_count,
            ..params
        };
        params
            .validate()
            .map_err(|_| parse("invalid table layout"))?;
        let mut calibration = Self::new(params)?;
        calibration
            .set_scale(Matrix3::from_row_slice(&k))
            .map_err(|_| parse("scale matrix is not finite, singular or ill-conditioned"))?;

        let mut taken = [false; MAX_BIN_COUNT];
        let mut seen_no_temperature = false;
        let mut seen_bin = false;
        loop {
            let line = lines
                .next()
                .ok_or(parse("missing `end` line (truncated?)"))?;
            let key = line.split_ascii_whitespace().next().unwrap_or("");
            match key {
                "end" => {
                    if line != "end" {
                        return Err(parse("`end` takes no values"));
                    }
                    break;
                }
                "no_temperature" => {
                    if seen_no_temperature || seen_bin {
                        return Err(parse("`no_temperature` repeated or after a `bin` line"));
                    }
                    seen_no_temperature = true;
                    let [x, y, z, weight_s] = keyed_numbers(Some(line), "no_temperature")?;
                    calibration
                        .set_no_temperature_bias(Some(BiasEstimate {
                            bias: Vector3::new(x, y, z),
                            weight_s,
                        }))
                        .map_err(|_| parse("no_temperature weight must be > 0"))?;
                }
                "bin" => {
                    seen_bin = true;
                    let [temperature_c, x, y, z, weight_s] = keyed_numbers(Some(line), "bin")?;
                    let bin = BiasBin {
                        temperature_c,
                        bias: Vector3::new(x, y, z),
                        weight_s,
                    };
                    let i = calibration.check_bin(&bin).map_err(parse)?;
                    if taken[i] {
                        return Err(parse("two `bin` lines fall in the same bin"));
                    }
                    taken[i] = true;
                    calibration.bins[i] = bin;
                }
                _ => return Err(parse("unexpected line")),
            }
        }
        if lines.next().is_some() {
            return Err(parse("text after the `end` line"));
        }
        Ok(calibration)
    }
}

/// The `N` finite numbers of a line `key v1 … vN`.
fn keyed_numbers<const N: usize>(line: Option<&str>, key: &'static str) -> Result<[f64; N], Error> {
    let parse = |reason| Error::Parse { reason };
    let line = line.ok_or(parse("text ends early (truncated?)"))?;
    let mut words = line.split_ascii_whitespace();
    if words.next() != Some(key) {
        return Err(parse("missing line or lines out of order"));
    }
    let mut values = [0.0; N];
    for value in values.iter_mut() {
        let word = words.next().ok_or(parse("too few values on a line"))?;
        *value = word
            .parse::<f64>()
            .map_err(|_| parse("value is not a number"))?;
        if !value.is_finite() {
            return Err(parse("value is not finite"));
        }
    }
    if words.next().is_some() {
        return Err(parse("too many values on a line"));
    }
    Ok(values)
}

/// The count of a line `key n`.
fn keyed_count(line: Option<&str>, key: &'static str) -> Result<usize, Error> {
    let parse = |reason| Error::Parse { reason };
    let line = line.ok_or(parse("text ends early (truncated?)"))?;
    let mut words = line.split_ascii_whitespace();
    if words.next() != Some(key) {
        return Err(parse("missing line or lines out of order"));
    }
    let count = words
        .next()
        .ok_or(parse("too few values on a line"))?
        .parse::<usize>()
        .map_err(|_| parse("count is not a whole number"))?;
    if words.next().is_some() {
        return Err(parse("too many values on a line"));
    }
    Ok(count)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use std::vec::Vec;

    const G: f64 = crate::STANDARD_GRAVITY;
    /// Per-axis gyro white noise per sample: 0.005 °/s/√Hz at 1 kHz.
    const GYRO_NOISE_RAD_S: f64 = 0.16 * DEGREE;
    /// Per-axis accelerometer white noise per sample.
    const ACCEL_NOISE_MPS2: f64 = 0.05;
    /// Rest must be declared within this time after the window has elapsed, s.
    const REST_LATENCY_TOLERANCE_S: f64 = 0.05;
    /// Learned bias versus truth at a temperature that was learned for a long time, rad/s.
    const LEARNED_BIAS_TOLERANCE_RAD_S: f64 = 0.01 * DEGREE;
    /// Exact arithmetic checks.
    const EXACT_TOLERANCE: f64 = 1e-12;

    /// SplitMix64 with Box–Muller normals: deterministic noise without dependencies.
    struct Rng(u64);
    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let u1 = 1.0 - self.uniform();
            let u2 = self.uniform();
            sqrt(-2.0 * crate::math::ln(u1)) * crate::math::cos(core::f64::consts::TAU * u2)
        }
        fn noise3(&mut self, sigma: f64) -> Vector3<f64> {
            Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
        }
    }

    /// A simulated IMU: orientation, bias as a function of temperature, white noise.
    struct Sim {
        rng: Rng,
        world_from_sensor: UnitQuaternion<f64>,
        t_s: f64,
        temperature_c: f64,
        report_temperature: bool,
        bias: fn(f64) -> Vector3<f64>,
        gyro_noise: f64,
        accel_noise: f64,
        dt_range_s: (f64, f64),
    }

    /// What one run of the simulator saw.
    #[derive(Debug)]
    struct Run {
        /// Time of the first at-rest answer since the start of the run, s.
        first_rest_s: Option<f64>,
        /// Samples answered at rest.
        rest_samples: usize,
        /// Samples not at rest after the first at-rest answer.
        dropouts: usize,
        samples: usize,
    }

    fn constant_bias(_t: f64) -> Vector3<f64> {
        Vector3::new(0.5, -0.3, 0.2) * DEGREE
    }

    impl Sim {
        fn new(seed: u64) -> Self {
            Self {
                rng: Rng(seed),
                world_from_sensor: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
                t_s: 0.0,
                temperature_c: 25.0,
                report_temperature: true,
                bias: constant_bias,
                gyro_noise: GYRO_NOISE_RAD_S,
                accel_noise: ACCEL_NOISE_MPS2,
                dt_range_s: (0.001, 0.001),
            }
        }

        fn dt(&mut self) -> f64 {
            let (low, high) = self.dt_range_s;
            low + (high - low) * self.rng.uniform()
        }

        /// One sample with true sensor-frame rate `omega`; returns (raw gyro, accel, dt).
        fn sample(&mut self, omega: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64) {
            let dt = self.dt();
            self.world_from_sensor *= UnitQuaternion::from_scaled_axis(omega * dt);
            self.t_s += dt;
            let accel = self
                .world_from_sensor
                .inverse_transform_vector(&Vector3::new(0.0, 0.0, G))
                + self.rng.noise3(self.accel_noise);
            let gyro = omega + (self.bias)(self.temperature_c) + self.rng.noise3(self.gyro_noise);
            (gyro, accel, dt)
        }

        /// Runs for `duration_s` with sensor-frame rate `omega(t since start)`.
        fn run(
            &mut self,
            calibration: &mut GyroCalibration,
            duration_s: f64,
            omega: impl Fn(f64) -> Vector3<f64>,
        ) -> Run {
            let start = self.t_s;
            let mut run = Run {
                first_rest_s: None,
                rest_samples: 0,
                dropouts: 0,
                samples: 0,
            };
            while self.t_s - start < duration_s {
                let (gyro, accel, dt) = self.sample(&omega(self.t_s - start));
                let temperature = self.report_temperature.then_some(self.temperature_c);
                let at_rest = calibration.observe(&gyro, &accel, temperature, dt);
                assert_eq!(at_rest, calibration.is_at_rest());
                run.samples += 1;
                if at_rest {
                    run.rest_samples += 1;
                    run.first_rest_s.get_or_insert(self.t_s - start);
                } else if run.first_rest_s.is_some() {
                    run.dropouts += 1;
                }
            }
            run
        }
    }

    fn still(_t: f64) -> Vector3<f64> {
        Vector3::zeros()
    }

    fn calibration() -> GyroCalibration {
        GyroCalibration::new(GyroCalibrationParams::default()).unwrap()
    }

    fn assert_close(a: &Vector3<f64>, b: &Vector3<f64>, tolerance: f64) {
        assert!(
            (a - b).amax() <= tolerance,
            "{a:?} vs {b:?}: {} > {tolerance}",
            (a - b).amax()
        );
    }

    #[test]
    fn defaults_are_valid() {
        GyroCalibrationParams::default().validate().unwrap();
    }

    #[test]
    fn correct_matches_hand_computation() {
        // K = [[2,1,0],[0,4,0],[0,0,0.5]]  =>  K⁻¹ = [[0.5,-0.125,0],[0,0.25,0],[0,0,2]].
        let mut c = calibration();
        let k = Matrix3::new(2.0, 1.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.5);
        c.set_scale(k).unwrap();
        let b = Vector3::new(0.1, 0.2, 0.3);
        c.set_bias_table(&[BiasBin {
            temperature_c: 20.5,
            bias: b,
            weight_s: 1.0,
        }])
        .unwrap();
        // raw − b = (3, 4, 1)  =>  ω = (0.5·3 − 0.125·4, 0.25·4, 2·1) = (1, 1, 2).
        let raw = b + Vector3::new(3.0, 4.0, 1.0);
        assert_close(
            &c.correct(&raw, Some(20.5)),
            &Vector3::new(1.0, 1.0, 2.0),
            EXACT_TOLERANCE,
        );
        // K ω reproduces raw − b (eq. 4).
        assert_close(
            &(k * c.correct(&raw, Some(20.5)) + b),
            &raw,
            EXACT_TOLERANCE,
        );
        // Without a temperature and nothing else known: no bias.
        assert_close(
            &c.correct(&raw, None),
            &(c.scale_inverse() * raw),
            EXACT_TOLERANCE,
        );
    }

    #[test]
    fn stationary_noisy_stream_is_at_rest_after_the_window() {
        let mut c = calibration();
        let mut sim = Sim::new(1);
        sim.report_temperature = false;
        let run = sim.run(&mut c, 6.0, still);
        let first = run.first_rest_s.expect("never at rest");
        let window = c.params().rest_window_s;
        std::println!("stationary 1 kHz: at rest after {first:.4} s");
        assert!(
            first >= window,
            "at rest after {first} s, before the window"
        );
        assert!(
            first <= window + REST_LATENCY_TOLERANCE_S,
            "at rest only after {first} s"
        );
        assert_eq!(run.dropouts, 0, "rest flickered off");
        assert_eq!(c.rest_count(), 1);
        let d = c.diagnostics();
        std::println!(
            "gyro spread {:.4} °/s, accel spread {:.4} m/s²",
            d.gyro_spread_rad_s / DEGREE,
            d.accel_spread_mps2
        );
        // About √3 σ.
        assert!((d.gyro_spread_rad_s / (sqrt(3.0) * GYRO_NOISE_RAD_S) - 1.0).abs() < 0.2);
    }

    #[test]
    fn moving_head_is_never_at_rest() {
        let amplitude = 30.0 * DEGREE;
        for frequency_hz in [0.05, 0.2, 1.0, 5.0] {
            for axis in [
                Vector3::x(),
                Vector3::y(),
                Vector3::z(),
                Vector3::new(1.0, 1.0, 1.0).normalize(),
            ] {
                let mut c = calibration();
                let mut sim = Sim::new(2);
                // Level sensor: a z rotation turns about gravity and leaves the accelerometer still.
                sim.world_from_sensor = UnitQuaternion::identity();
                let run = sim.run(&mut c, 40.0, |t| {
                    axis * amplitude * crate::math::sin(core::f64::consts::TAU * frequency_hz * t)
                });
                assert_eq!(
                    run.rest_samples, 0,
                    "{frequency_hz} Hz about {axis:?}: at rest"
                );
                assert_eq!(c.filled_bin_count(), 0);
            }
        }
    }

    #[test]
    fn gyro_spread_just_above_threshold_is_not_rest() {
        let threshold = GyroCalibrationParams::default().rest_gyro_threshold_rad_s;
        for (factor, expect_rest) in [(1.2, false), (0.8, true)] {
            let mut c = calibration();
            let mut sim = Sim::new(3);
            sim.gyro_noise = factor * threshold / sqrt(3.0);
            let run = sim.run(&mut c, 20.0, still);
            assert_eq!(
                run.rest_samples > 0,
                expect_rest,
                "noise {factor} × threshold"
            );
        }
    }

    #[test]
    fn slowly_changing_rate_just_above_threshold_is_not_rest() {
        // The rate about gravity ramps from −4 °/s to +4 °/s (inside max_bias_rad_s) at
        // 1.25 × threshold per window: the spread stays small, the trend gives it away.
        let p = GyroCalibrationParams::default();
        let slope = 1.25 * p.rest_gyro_threshold_rad_s / p.rest_window_s;
        let start = -4.0 * DEGREE;
        let mut c = calibration();
        let mut sim = Sim::new(4);
        sim.world_from_sensor = UnitQuaternion::identity();
        let run = sim.run(&mut c, -2.0 * start / slope, |t| {
            Vector3::z() * (start + slope * t)
        });
        assert_eq!(run.rest_samples, 0, "{run:?}");
    }

    #[test]
    fn slow_tilt_just_above_threshold_is_not_rest() {
        // A constant rotation about a horizontal axis, 1.25 × tilt threshold per window
        // (0.36 °/s: a constant rate looks like bias to the gyro, the accelerometer turns).
        let p = GyroCalibrationParams::default();
        let rate = 1.25 * p.rest_tilt_threshold_rad / p.rest_window_s;
        let mut c = calibration();
        let mut sim = Sim::new(5);
        sim.world_from_sensor = UnitQuaternion::identity();
        let run = sim.run(&mut c, 30.0, |_| Vector3::x() * rate);
        assert_eq!(run.rest_samples, 0);
    }

    #[test]
    fn bias_learned_at_two_temperatures_is_interpolated_linearly() {
        fn two_level(t: f64) -> Vector3<f64> {
            if t < 25.0 {
                Vector3::new(0.3, -0.2, 0.1) * DEGREE
            } else {
                Vector3::new(0.6, 0.1, -0.3) * DEGREE
            }
        }
        let (b1, b2) = (two_level(20.5), two_level(30.5));
        let mut c = calibration();
        let mut sim = Sim::new(6);
        sim.bias = two_level;
        sim.temperature_c = 20.5;
        sim.run(&mut c, 30.0, still);
        sim.run(&mut c, 2.0, |t| {
            Vector3::new(1.0, 0.5, 0.0) * crate::math::sin(3.0 * t)
        });
        sim.temperature_c = 30.5;
        sim.run(&mut c, 30.0, still);
        assert_eq!(c.filled_bin_count(), 2);
        assert_eq!(c.rest_count(), 2);
        assert_close(&c.bias(Some(20.5)), &b1, LEARNED_BIAS_TOLERANCE_RAD_S);
        assert_close(&c.bias(Some(30.5)), &b2, LEARNED_BIAS_TOLERANCE_RAD_S);
        // Linear between the bin centres, from the learned values themselves.
        let (e1, e2) = (c.bias(Some(20.5)), c.bias(Some(30.5)));
        assert_close(&c.bias(Some(25.5)), &((e1 + e2) / 2.0), EXACT_TOLERANCE);
        assert_close(
            &c.bias(Some(23.0)),
            &(e1 + 0.25 * (e2 - e1)),
            EXACT_TOLERANCE,
        );
        // Constant outside the filled range.
        assert_eq!(c.bias(Some(-40.0)), e1);
        assert_eq!(c.bias(Some(10.0)), e1);
        assert_eq!(c.bias(Some(50.0)), e2);
        assert_eq!(c.bias(Some(1e9)), e2);
        std::println!(
            "two temperatures: errors {:.5} and {:.5} °/s",
            (e1 - b1).amax() / DEGREE,
            (e2 - b2).amax() / DEGREE
        );
    }

    fn drifting_bias(t: f64) -> Vector3<f64> {
        let d = t - 25.0;
        (Vector3::new(0.4, -0.3, 0.2)
            + Vector3::new(0.02, -0.015, 0.01) * d
            + Vector3::new(5e-4, 3e-4, -4e-4) * d * d)
            * DEGREE
    }

    /// A device warming from 20 °C towards 40 °C over 10 minutes, at rest for 20 s of every
    /// minute and moving in between. Returns the calibration and the rest temperature range.
    fn warm_up_session(dt_range_s: (f64, f64), seed: u64) -> (GyroCalibration, f64, f64) {
        let mut c = calibration();
        let mut sim = Sim::new(seed);
        sim.bias = drifting_bias;
        sim.dt_range_s = dt_range_s;
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        for minute in 0..10 {
            // Rest: temperature follows a first-order warm-up, updated every sample.
            let start = sim.t_s;
            while sim.t_s - start < 20.0 {
                sim.temperature_c = 40.0 - 20.0 * crate::math::exp(-sim.t_s / 200.0);
                let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
                if c.observe(&gyro, &accel, Some(sim.temperature_c), dt) {
                    low = low.min(sim.temperature_c);
                    high = high.max(sim.temperature_c);
                }
            }
            let start = sim.t_s;
            let phase = minute as f64;
            while sim.t_s - start < 40.0 {
                sim.temperature_c = 40.0 - 20.0 * crate::math::exp(-sim.t_s / 200.0);
                let t = sim.t_s;
                let omega = Vector3::new(
                    crate::math::sin(3.1 * t + phase),
                    crate::math::sin(1.7 * t),
                    crate::math::cos(2.3 * t),
                ) * (30.0 * DEGREE);
                let (gyro, accel, dt) = sim.sample(&omega);
                assert!(
                    !c.observe(&gyro, &accel, Some(sim.temperature_c), dt),
                    "moving, yet at rest"
                );
            }
        }
        (c, low, high)
    }

    /// Largest error of the learned `b(T)` over `[low, high]`, rad/s.
    fn worst_error(c: &GyroCalibration, low: f64, high: f64) -> f64 {
        let mut worst = 0.0_f64;
        let steps = 200;
        for i in 0..=steps {
            let t = low + (high - low) * i as f64 / steps as f64;
            worst = worst.max((c.bias(Some(t)) - drifting_bias(t)).amax());
        }
        worst
    }

    /// The warm-up session's bias accuracy over the temperatures learned at rest, rad/s.
    const DRIFT_BIAS_TOLERANCE_RAD_S: f64 = 0.03 * DEGREE;

    #[test]
    fn temperature_drift_is_tracked_by_the_table() {
        let (c, low, high) = warm_up_session((0.001, 0.001), 7);
        assert_eq!(c.rest_count(), 10);
        let worst = worst_error(&c, low, high);
        let uncorrected = (drifting_bias(low) - drifting_bias(high)).amax();
        std::println!(
            "warm-up {low:.2}–{high:.2} °C, {} bins: worst error {:.4} °/s (bias varies {:.3} °/s)",
            c.filled_bin_count(),
            worst / DEGREE,
            uncorrected / DEGREE
        );
        for bin in c.bias_bins() {
            std::println!(
                "  node {:.2} °C, {:.2} s: error {:.4} °/s",
                bin.temperature_c,
                bin.weight_s,
                (bin.bias - drifting_bias(bin.temperature_c)).amax() / DEGREE
            );
        }
        assert!(
            worst < DRIFT_BIAS_TOLERANCE_RAD_S,
            "worst error {} °/s",
            worst / DEGREE
        );
    }

    #[test]
    fn variable_dt_gives_the_same_behaviour() {
        // Rest detection latency.
        let mut fixed = calibration();
        let mut variable = calibration();
        let mut sim_fixed = Sim::new(8);
        let mut sim_variable = Sim::new(8);
        sim_variable.dt_range_s = (0.0005, 0.002);
        let run_fixed = sim_fixed.run(&mut fixed, 20.0, still);
        let run_variable = sim_variable.run(&mut variable, 20.0, still);
        let (a, b) = (
            run_fixed.first_rest_s.unwrap(),
            run_variable.first_rest_s.unwrap(),
        );
        std::println!("at rest after {a:.4} s (1 ms) and {b:.4} s (0.5–2 ms)");
        assert!(b >= 1.0 && (a - b).abs() <= REST_LATENCY_TOLERANCE_S);
        assert_eq!(run_variable.dropouts, 0);
        // Same bias learned.
        assert_close(
            &fixed.bias(Some(25.0)),
            &variable.bias(Some(25.0)),
            LEARNED_BIAS_TOLERANCE_RAD_S,
        );
        assert_close(
            &variable.bias(Some(25.0)),
            &constant_bias(25.0),
            LEARNED_BIAS_TOLERANCE_RAD_S,
        );
        // Moving is still never rest.
        let mut c = calibration();
        let run = sim_variable.run(&mut c, 20.0, |t| {
            Vector3::y() * 30.0 * DEGREE * crate::math::sin(2.0 * t)
        });
        assert_eq!(run.rest_samples, 0);
        // The warm-up session.
        let (c, low, high) = warm_up_session((0.0005, 0.002), 9);
        let worst = worst_error(&c, low, high);
        std::println!(
            "warm-up with 0.5–2 ms: worst error {:.4} °/s",
            worst / DEGREE
        );
        assert!(worst < DRIFT_BIAS_TOLERANCE_RAD_S);
    }

    #[test]
    fn learning_mid_session_converges_smoothly() {
        // The table knows the bias at 20.5 °C; the device's bias has moved by 0.5 °/s.
        let mut c = calibration();
        let old = Vector3::new(0.2, 0.2, 0.2) * DEGREE;
        c.set_bias_table(&[BiasBin {
            temperature_c: 20.5,
            bias: old,
            weight_s: 10.0,
        }])
        .unwrap();
        fn moved(_t: f64) -> Vector3<f64> {
            Vector3::new(0.7, -0.3, 0.2) * DEGREE
        }
        let mut sim = Sim::new(10);
        sim.bias = moved;
        sim.temperature_c = 20.5;
        let initial_error = (moved(20.5) - old).amax();
        let gain = gain_from_time_constant(0.001, c.params().bias_time_constant_s);
        let mut previous = c.bias(Some(20.5));
        let mut largest_step = 0.0_f64;
        while sim.t_s < 20.0 {
            let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
            c.observe(&gyro, &accel, Some(20.5), dt);
            let now = c.bias(Some(20.5));
            largest_step = largest_step.max((now - previous).amax());
            previous = now;
        }
        std::println!(
            "largest per-sample step {:.2e} °/s for an error of {:.2} °/s",
            largest_step / DEGREE,
            initial_error / DEGREE
        );
        // At most the gain times the error (plus the noise of the short-term mean).
        assert!(largest_step <= 1.1 * gain * initial_error);
        assert_close(&c.bias(Some(20.5)), &moved(20.5), 0.01 * initial_error);

        // From nothing learned the estimate also starts smoothly: the prior (zero) counts
        // for bias_prior_weight_s of data.
        let mut fresh = calibration();
        let mut sim = Sim::new(15);
        sim.bias = moved;
        let prior_gain = 0.001 / (fresh.params().bias_prior_weight_s + 0.001);
        let mut previous = fresh.bias(Some(25.0));
        let mut largest_first_step = 0.0_f64;
        while sim.t_s < 5.0 {
            let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
            fresh.observe(&gyro, &accel, Some(25.0), dt);
            let now = fresh.bias(Some(25.0));
            largest_first_step = largest_first_step.max((now - previous).amax());
            previous = now;
        }
        std::println!(
            "from nothing: largest per-sample step {:.2e} °/s",
            largest_first_step / DEGREE
        );
        assert!(largest_first_step <= 1.1 * prior_gain * moved(25.0).amax());

        // Filling a new bin does not move b(T) anywhere at that instant.
        let grid: Vec<f64> = (0..=80).map(|i| -20.0 + i as f64).collect();
        let before: Vec<Vector3<f64>> = grid.iter().map(|&t| c.bias(Some(t))).collect();
        let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
        assert!(c.observe(&gyro, &accel, Some(35.2), dt));
        assert_eq!(c.filled_bin_count(), 2);
        for (t, b) in grid.iter().zip(&before) {
            assert!(
                (c.bias(Some(*t)) - b).amax() <= 2.0 * gain * GYRO_NOISE_RAD_S,
                "jump at {t} °C"
            );
        }
    }

    #[test]
    fn no_temperature_estimate_and_fallbacks() {
        let mut c = calibration();
        assert_eq!(c.bias(None), Vector3::zeros());
        assert_eq!(c.bias(Some(20.0)), Vector3::zeros());
        let mut sim = Sim::new(11);
        sim.report_temperature = false;
        sim.run(&mut c, 30.0, still);
        let learned = c
            .no_temperature_bias()
            .expect("no-temperature estimate learned");
        assert_close(
            &learned.bias,
            &constant_bias(0.0),
            LEARNED_BIAS_TOLERANCE_RAD_S,
        );
        assert!((learned.weight_s - 29.0).abs() < 0.01, "{learned:?}");
        assert_eq!(c.filled_bin_count(), 0);
        // An empty table falls back on it; a non-finite temperature is no temperature.
        assert_eq!(c.bias(Some(20.0)), learned.bias);
        assert_eq!(c.bias(Some(f64::NAN)), learned.bias);
        // Without it, bias(None) is the table at the last temperature observed.
        c.set_no_temperature_bias(None).unwrap();
        c.set_bias_table(&[
            BiasBin {
                temperature_c: 10.5,
                bias: Vector3::repeat(0.01),
                weight_s: 1.0,
            },
            BiasBin {
                temperature_c: 20.5,
                bias: Vector3::repeat(0.03),
                weight_s: 1.0,
            },
        ])
        .unwrap();
        assert_eq!(
            c.bias(None),
            Vector3::zeros(),
            "no temperature observed yet"
        );
        c.reset_rest_detection();
        let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
        assert!(!c.observe(&gyro, &accel, Some(15.5), dt));
        assert_close(&c.bias(None), &Vector3::repeat(0.02), EXACT_TOLERANCE);
    }

    #[test]
    fn temperature_outside_the_table_is_not_learned() {
        let mut c = calibration();
        let mut sim = Sim::new(12);
        sim.temperature_c = 80.0;
        let run = sim.run(&mut c, 5.0, still);
        assert!(run.rest_samples > 0);
        assert_eq!(c.filled_bin_count(), 0);
        assert_eq!(c.diagnostics().out_of_range_count, run.rest_samples as u64);
        assert_eq!(c.bias(Some(80.0)), Vector3::zeros());
    }

    #[test]
    fn bad_samples_are_ignored_and_gaps_restart_detection() {
        let mut c = calibration();
        let mut sim = Sim::new(13);
        let run = sim.run(&mut c, 3.0, still);
        assert!(c.is_at_rest(), "{run:?} {:?}", c.diagnostics());
        let snapshot = c.clone();
        let good = Vector3::new(0.0, 0.0, G);
        assert!(c.observe(&Vector3::new(f64::NAN, 0.0, 0.0), &good, Some(25.0), 0.001));
        assert!(c.observe(
            &Vector3::zeros(),
            &Vector3::new(0.0, f64::INFINITY, 0.0),
            Some(25.0),
            0.001
        ));
        assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), 0.0));
        assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), -1.0));
        assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), f64::NAN));
        assert_eq!(c, snapshot, "an ignored sample changed the state");
        // A gap longer than the window: not at rest until a new window has passed.
        let (gyro, accel, _) = sim.sample(&Vector3::zeros());
        assert!(!c.observe(&gyro, &accel, Some(25.0), 5.0));
        let run = sim.run(&mut c, 2.0, still);
        // The gap sample itself started the new window, one sample before this run.
        assert!(run.first_rest_s.unwrap() + 0.001 >= c.params().rest_window_s - EXACT_TOLERANCE);
    }

    #[test]
    fn reset_learned_forgets_the_table_only() {
        let mut c = calibration();
        c.set_scale(Matrix3::identity() * 1.01).unwrap();
        let mut sim = Sim::new(14);
        sim.run(&mut c, 3.0, still);
        assert_eq!(c.filled_bin_count(), 1);
        c.reset_learned();
        assert_eq!(c.filled_bin_count(), 0);
        assert_eq!(c.bias(Some(25.0)), Vector3::zeros());
        assert_eq!(c.scale(), Matrix3::identity() * 1.01);
        assert!(c.is_at_rest(), "rest detection is kept");
        c.reset_rest_detection();
        assert!(!c.is_at_rest());
    }

    #[test]
    fn scale_must_be_finite_and_well_conditioned() {
        let mut c = calibration();
        let field = |e: Error| match e {
            Error::InvalidParameter { field, .. } => field,
            other => panic!("unexpected {other:?}"),
        };
        let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0);
        assert_eq!(
            field(c.set_scale(singular).unwrap_err()),
            "gyro_calibration.scale"
        );
        assert_eq!(
            field(c.set_scale(Matrix3::zeros()).unwrap_err()),
            "gyro_calibration.scale"
        );
        let ill = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1e-3));
        assert_eq!(
            field(c.set_scale(ill).unwrap_err()),
            "gyro_calibration.scale"
        );
        let mut nan = Matrix3::identity();
        nan[(1, 2)] = f64::NAN;
        assert_eq!(
            field(c.set_scale(nan).unwrap_err()),
            "gyro_calibration.scale"
        );
        assert_eq!(
            c.scale(),
            Matrix3::identity(),
            "a rejected K changed the calibration"
        );
        let realistic = Matrix3::new(1.02, 0.01, -0.005, 0.003, 0.98, 0.02, -0.01, 0.004, 1.01);
        c.set_scale(realistic).unwrap();
        assert!((c.scale() * c.scale_inverse() - Matrix3::identity()).amax() < EXACT_TOLERANCE);
    }

    #[test]
    fn invalid_params_name_the_field() {
        let d = GyroCalibrationParams::default;
        let cases: [(GyroCalibrationParams, &str); 14] = [
            (
                GyroCalibrationParams {
                    rest_window_s: 0.0,
                    ..d()
                },
                "gyro_calibration.rest_window_s",
            ),
            (
                GyroCalibrationParams {
                    rest_window_s: f64::NAN,
                    ..d()
                },
                "gyro_calibration.rest_window_s",
            ),
            (
                GyroCalibrationParams {
                    rest_filter_time_constant_s: -1.0,
                    ..d()
                },
                "gyro_calibration.rest_filter_time_constant_s",
            ),
            (
                GyroCalibrationParams {
                    rest_filter_time_constant_s: 2.0,
                    ..d()
                },
                "gyro_calibration.rest_filter_time_constant_s",
            ),
            (
                GyroCalibrationParams {
                    rest_gyro_threshold_rad_s: 0.0,
                    ..d()
                },
                "gyro_calibration.rest_gyro_threshold_rad_s",
            ),
            (
                GyroCalibrationParams {
                    rest_accel_threshold_mps2: f64::INFINITY,
                    ..d()
                },
                "gyro_calibration.rest_accel_threshold_mps2",
            ),
            (
                GyroCalibrationParams {
                    rest_tilt_threshold_rad: 2.0,
                    ..d()
                },
                "gyro_calibration.rest_tilt_threshold_rad",
            ),
            (
                GyroCalibrationParams {
                    max_bias_rad_s: -0.1,
                    ..d()
                },
                "gyro_calibration.max_bias_rad_s",
            ),
            (
                GyroCalibrationParams {
                    bias_time_constant_s: 0.0,
                    ..d()
                },
                "gyro_calibration.bias_time_constant_s",
            ),
            (
                GyroCalibrationParams {
                    temperature_min_c: f64::NEG_INFINITY,
                    ..d()
                },
                "gyro_calibration.temperature_min_c",
            ),
            (
                GyroCalibrationParams {
                    bin_width_c: 0.0,
                    ..d()
                },
                "gyro_calibration.bin_width_c",
            ),
            (
                GyroCalibrationParams {
                    bin_width_c: 1e307,
                    ..d()
                },
                "gyro_calibration.bin_width_c",
            ),
            (
                GyroCalibrationParams {
                    bin_count: 0,
                    ..d()
                },
                "gyro_calibration.bin_count",
            ),
            (
                GyroCalibrationParams {
                    bin_count: MAX_BIN_COUNT + 1,
                    ..d()
                },
                "gyro_calibration.bin_count",
            ),
        ];
        for (params, expected) in cases {
            match GyroCalibration::new(params.clone()) {
                Err(Error::InvalidParameter { field, .. }) => {
                    assert_eq!(field, expected, "{params:?}")
                }
                other => panic!("{params:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn bias_table_setters_validate() {
        let mut c = calibration();
        let ok = BiasBin {
            temperature_c: 20.0,
            bias: Vector3::repeat(0.001),
            weight_s: 1.0,
        };
        let bad = [
            BiasBin {
                temperature_c: 60.0,
                ..ok
            },
            BiasBin {
                temperature_c: f64::NAN,
                ..ok
            },
            BiasBin {
                bias: Vector3::new(f64::NAN, 0.0, 0.0),
                ..ok
            },
            BiasBin {
                weight_s: 0.0,
                ..ok
            },
        ];
        for bin in bad {
            assert!(matches!(
                c.set_bias_table(&[ok, bin]),
                Err(Error::InvalidParameter {
                    field: "gyro_calibration.bias_table",
                    ..
                })
            ));
            assert!(c.set_bias_bin(bin).is_err());
        }
        // Two entries in one bin.
        assert!(c
            .set_bias_table(&[
                ok,
                BiasBin {
                    temperature_c: 20.9,
                    ..ok
                }
            ])
            .is_err());
        assert_eq!(
            c.filled_bin_count(),
            0,
            "a rejected table changed the calibration"
        );
        c.set_bias_table(&[ok]).unwrap();
        let bins: Vec<BiasBin> = c.bias_bins().collect();
        assert_eq!(bins, [ok]);
        assert!(c
            .set_no_temperature_bias(Some(BiasEstimate {
                bias: Vector3::zeros(),
                weight_s: -1.0
            }))
            .is_err());
    }

    #[cfg(feature = "alloc")]
    mod text {
        use super::*;
        use std::string::String;

        fn awkward() -> GyroCalibration {
            let params = GyroCalibrationParams {
                temperature_min_c: -12.3,
                bin_width_c: 0.7,
                bin_count: 100,
                ..Default::default()
            };
            let mut c = GyroCalibration::new(params).unwrap();
            c.set_scale(Matrix3::new(
                1.0 + 1e-9,
                0.1 + 0.2,
                -1.0 / 3.0,
                1e-300,
                0.98,
                -0.0,
                2.5e-17,
                0.0,
                1.0 / 0.9,
            ))
            .unwrap();
            c.set_bias_table(&[
                BiasBin {
                    temperature_c: -12.0,
                    bias: Vector3::new(0.1 + 0.2, -1e-7, 1.0 / 7.0),
                    weight_s: 1e-3,
                },
                BiasBin {
                    temperature_c: 25.0,
                    bias: Vector3::new(core::f64::consts::PI / 180.0, 0.0, -5e-324),
                    weight_s: 12345.678,
                },
                BiasBin {
                    temperature_c: 57.6,
                    bias: Vector3::new(1e-20, 2.0, -3.0),
                    weight_s: 0.1,
                },
            ])
            .unwrap();
            c.set_no_temperature_bias(Some(BiasEstimate {
                bias: Vector3::new(0.001, 0.002, 1.0 / 3.0),
                weight_s: 7.0,
            }))
            .unwrap();
            c
        }

        #[test]
        fn text_round_trip_is_exact() {
            let c = awkward();
            let text = c.to_text();
            assert!(text.starts_with("otolith-gyro-calibration 1\n"));
            let back = GyroCalibration::from_text(&text).unwrap();
            assert_eq!(back, c);
            assert_eq!(back.to_text(), text);
            // A learned calibration: the calibration parts survive exactly.
            let mut learned = calibration();
            let mut sim = Sim::new(20);
            sim.run(&mut learned, 5.0, still);
            sim.report_temperature = false;
            sim.run(&mut learned, 0.2, |_| Vector3::x());
            sim.run(&mut learned, 5.0, still);
            let back = GyroCalibration::from_text(&learned.to_text()).unwrap();
            assert_eq!(back.scale(), learned.scale());
            assert_eq!(back.no_temperature_bias(), learned.no_temperature_bias());
            assert!(back.bias_bins().eq(learned.bias_bins()));
            assert_eq!(back.params(), learned.params());
            // With other rest parameters the layout comes from the text.
            let params = GyroCalibrationParams {
                rest_window_s: 2.0,
                bin_count: 3,
                ..Default::default()
            };
            let other = GyroCalibration::from_text_with_params(&text, params).unwrap();
            assert_eq!(other.params().rest_window_s, 2.0);
            assert_eq!(other.params().bin_count, 100);
            assert!(other.bias_bins().eq(c.bias_bins()));
        }

        #[test]
        fn comments_and_blank_lines_are_ignored() {
            let text = "# saved\n\notolith-gyro-calibration 1\nscale 1 0 0 0 1 0 0 0 1\n  temperature_min_c -10\nbin_width_c 1\nbin_count 64\n# a bin\nbin 20.2 0.001 0.002 0.003 5\nend\n\n";
            let c = GyroCalibration::from_text(text).unwrap();
            assert_eq!(c.bias(Some(0.0)), Vector3::new(0.001, 0.002, 0.003));
        }

        fn expect_parse_error(text: &str, what: &str) {
            match GyroCalibration::from_text(text) {
                Err(Error::Parse { .. }) => {}
                other => panic!("{what}: expected a Parse error, got {other:?} for\n{text}"),
            }
        }

        #[test]
        fn malformed_text_is_a_parse_error() {
            let text = awkward().to_text();
            let lines: Vec<&str> = text.lines().collect();
            // Truncated at every line and in the middle of every line.
            for n in 0..lines.len() {
                expect_parse_error(&lines[..n].join("\n"), "truncated at a line");
            }
            for cut in 1..text.len() - 4 {
                if text.is_char_boundary(cut)
                    && !text[..cut].ends_with('\n')
                    && !text[..cut].ends_with("end")
                {
                    let truncated = &text[..cut];
                    // Cutting a number short can leave a valid but different number; the
                    // missing `end` still makes it an error.
                    expect_parse_error(truncated, "truncated in a line");
                }
            }
            let replace = |from: &str, to: &str| text.replacen(from, to, 1);
            expect_parse_error("", "empty");
            expect_parse_error(
                &replace("otolith-gyro-calibration 1", "otolith-mag-calibration 1"),
                "wrong header",
            );
            expect_parse_error(
                &replace("otolith-gyro-calibration 1", "otolith-gyro-calibration 2"),
                "wrong version",
            );
            expect_parse_error(
                &replace("otolith-gyro-calibration 1", "otolith-gyro-calibration"),
                "no version",
            );
            expect_parse_error(
                &replace("bin_count 100", "bin_count many"),
                "non-numeric count",
            );
            expect_parse_error(&replace("bin_count 100", "bin_count -1"), "negative count");
            expect_parse_error(
                &replace("bin_count 100", "bin_count 1000"),
                "count too large",
            );
            expect_parse_error(&replace("bin_width_c 0.7", "bin_width_c 0"), "zero width");
            expect_parse_error(
                &replace("bin_width_c 0.7", "bin_width_c abc"),
                "non-numeric",
            );
            expect_parse_error(
                &replace("bin_width_c 0.7", "bin_width_c 0.7 0.8"),
                "too many values",
            );
            expect_parse_error(
                &replace("scale 1.000000001", "scale"),
                "too few scale values",
            );
            expect_parse_error(&replace("scale 1.000000001", "scale NaN"), "NaN");
            expect_parse_error(&replace("scale 1.000000001", "scale inf"), "infinite");
            expect_parse_error(
                &replace("scale 1.000000001", "scale 0"),
                "still invertible?",
            );
            expect_parse_error(
                &text.replace(
                    "temperature_min_c -12.3\nbin_width_c 0.7",
                    "bin_width_c 0.7\ntemperature_min_c -12.3",
                ),
                "out of order",
            );
            expect_parse_error(
                &replace("\nend", "\nbin 200 0 0 0 1\nend"),
                "bin outside the table",
            );
            expect_parse_error(
                &replace("\nend", "\nbin 25.1 0 0 0 1\nend"),
                "duplicate bin",
            );
            expect_parse_error(&replace("\nend", "\nbin 0 0 0 0 0\nend"), "zero weight");
            expect_parse_error(&replace("\nend", "\nbin 0 0 0 0\nend"), "wrong count");
            expect_parse_error(&replace("\nend", "\nbin 0 0 0 NaN 1\nend"), "NaN bias");
            expect_parse_error(
                &replace("\nend", "\nno_temperature 0 0 0 1\nend"),
                "no_temperature after bins",
            );
            expect_parse_error(&replace("\nend", "\nbogus 1 2 3\nend"), "unknown line");
            expect_parse_error(&replace("\nend", "\nend\nbin 0 0 0 0 1"), "text after end");
            expect_parse_error(&replace("\nend", "\nend now"), "end with values");
        }

        #[test]
        fn mutated_text_never_panics() {
            let text: String = awkward().to_text();
            let bytes = text.as_bytes();
            let mut rng = Rng(99);
            let alphabet = b"0123456789.-+eE \nNaNinf#binendscale_";
            for _ in 0..5000 {
                let mut mutated = bytes.to_vec();
                for _ in 0..1 + rng.next_u64() % 4 {
                    let i = (rng.next_u64() as usize) % mutated.len();
                    match rng.next_u64() % 3 {
                        0 => mutated[i] = alphabet[(rng.next_u64() as usize) % alphabet.len()],
                        1 => {
                            mutated.remove(i);
                        }
                        _ => {
                            mutated.insert(i, alphabet[(rng.next_u64() as usize) % alphabet.len()])
                        }
                    }
                }
                let Ok(s) = core::str::from_utf8(&mutated) else {
                    continue;
                };
                match GyroCalibration::from_text(s) {
                    Ok(c) => {
                        // Whatever was accepted is valid and reads back exactly.
                        assert_eq!(GyroCalibration::from_text(&c.to_text()).unwrap(), c);
                    }
                    Err(Error::Parse { .. }) => {}
                    Err(other) => panic!("{other:?}"),
                }
            }
        }
    }
}
