//! Rest detection for the gyro calibration (sec. III: at rest `ω = 0`, so the gyro reads
//! its bias `b(T)`; see [`super`] for the model).
//!
//! # Rest detection
//! Without allocation. Per sample ([`GyroCalibration::observe`](super::GyroCalibration::observe))
//! the raw readings are only summed; every `rest_interval_s` (default 20 ms, the schedule of
//! [`crate::interval`]) the statistics below advance once over the interval's seconds, with
//! the interval's mean readings (0: at every sample, with the sample itself). The mean over
//! an interval Δ is a box-shaped band limit (white noise of density N shows N²/Δ per axis),
//! narrower than the band limit below as long as Δ ≤ τₙ, so the spreads are those of
//! per-sample statistics (measured in `docs/speed.md`); a decision holds until the next
//! interval ends, at most one interval late. Per interval:
//! * the readings are first band-limited by a first-order low-pass with time constant
//!   `rest_noise_time_constant_s` (τₙ). This makes the spreads below independent of the
//!   sample rate: white noise of density N (per √Hz) sampled at f has a per-axis standard
//!   deviation of N√f, which grows with the rate (at 1000 Hz a typical accelerometer's
//!   noise alone exceeds a threshold that suits 200 Hz), while after the low-pass it is
//!   N/√(2τₙ) at any rate well above 1/τₙ. Head motion lies below that band and passes;
//! * the band-limited gyro and accelerometer are low-passed with time constant
//!   `rest_filter_time_constant_s` (their *short-term means*; until one time constant of
//!   data has arrived they average cumulatively, so they settle at once);
//! * the squared deviation of each band-limited reading from its short-term mean is
//!   low-passed too: its square root is the RMS *spread* (three axes together);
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

use super::GyroCalibrationParams;
use crate::math::CachedGain;
use nalgebra::Vector3;

/// At rest the accelerometer must read standard gravity within this relative tolerance.
const REST_GRAVITY_TOLERANCE: f64 = 0.5;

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
    pub(super) fn new(reference: Vector3<f64>) -> Self {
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
pub(super) struct RestDetector {
    started: bool,
    band_gyro: Vector3<f64>,
    band_accel: Vector3<f64>,
    age_s: f64,
    spread_age_s: f64,
    pub(super) mean_gyro: Vector3<f64>,
    mean_accel: Vector3<f64>,
    pub(super) gyro_spread_sq: f64,
    pub(super) accel_spread_sq: f64,
    gyro_trend: TrendFit,
    accel_trend: TrendFit,
    pub(super) still_s: f64,
    pub(super) at_rest: bool,
    /// `Σ ω̃ Δt`, `Σ a Δt` and `Σ Δt` of the samples since the statistics last advanced.
    pending_gyro: Vector3<f64>,
    pending_accel: Vector3<f64>,
    pending_s: f64,
    pending_samples: u64,
    /// Gains of the short-term means, of the band limit and of the trends' forgetting.
    mean_gain: CachedGain,
    band_gain: CachedGain,
    window_gain: CachedGain,
}

impl RestDetector {
    pub(super) fn new() -> Self {
        Self {
            started: false,
            band_gyro: Vector3::zeros(),
            band_accel: Vector3::zeros(),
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
            pending_gyro: Vector3::zeros(),
            pending_accel: Vector3::zeros(),
            pending_s: 0.0,
            pending_samples: 0,
            mean_gain: CachedGain::default(),
            band_gain: CachedGain::default(),
            window_gain: CachedGain::default(),
        }
    }

    fn start(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) {
        *self = Self { mean_gain: self.mean_gain, band_gain: self.band_gain, window_gain: self.window_gain, ..Self::new() };
        self.started = true;
        self.age_s = dt_s;
        self.band_gyro = *gyro;
        self.band_accel = *accel;
        self.mean_gyro = *gyro;
        self.mean_accel = *accel;
        self.restart_still_period();
    }

    /// A new still period: the trends restart from the current means. Only their
    /// references are set here; their sums are cleared by the first sample that enters them
    /// (`still_s == 0` until then), since a moving device restarts at every sample.
    fn restart_still_period(&mut self) {
        self.still_s = 0.0;
        self.gyro_trend.reference = self.mean_gyro;
        self.accel_trend.reference = self.mean_accel;
    }

    /// Adds one sample to the interval's sums; returns whether the statistics advance at this
    /// sample ([`RestDetector::advance`] with the same sample): at the end of an interval, at
    /// every sample with `rest_interval_s = 0`, at the first sample and after a gap. Until
    /// then the device is at rest as decided at the end of the last interval (`at_rest`).
    // The per-sample part, inlined; `advance` runs at one sample in several.
    #[inline(always)]
    pub(super) fn add(&mut self, p: &GyroCalibrationParams, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) -> bool {
        if !self.started || dt_s > p.rest_window_s || p.rest_interval_s == 0.0 {
            return true;
        }
        self.pending_gyro += gyro * dt_s;
        self.pending_accel += accel * dt_s;
        self.pending_s += dt_s;
        self.pending_samples += 1;
        crate::interval::is_complete(self.pending_s, p.rest_interval_s, dt_s)
    }

    /// Advances the statistics at a sample for which [`RestDetector::add`] returned true;
    /// returns the seconds and the samples they advanced over (none when detection
    /// started), over which the bias table then learns. `at_rest` is the new decision.
    #[inline(always)]
    pub(super) fn advance(&mut self, p: &GyroCalibrationParams, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) -> (f64, u64) {
        if !self.started || dt_s > p.rest_window_s {
            self.start(gyro, accel, dt_s);
            return (0.0, 0);
        }
        if p.rest_interval_s == 0.0 {
            self.step(p, gyro, accel, dt_s);
            return (dt_s, 1);
        }
        let span_s = core::mem::take(&mut self.pending_s);
        let gyro = core::mem::take(&mut self.pending_gyro) / span_s;
        let accel = core::mem::take(&mut self.pending_accel) / span_s;
        self.step(p, &gyro, &accel, span_s);
        (span_s, core::mem::take(&mut self.pending_samples))
    }

    /// Advances the statistics over `dt_s` with the readings `gyro`, `accel` (a sample's, or
    /// an interval's means); returns whether the device is at rest now.
    #[inline(always)]
    fn step(&mut self, p: &GyroCalibrationParams, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) -> bool {
        let exp_gain = self.mean_gain.get(dt_s, p.rest_filter_time_constant_s);

        // Band-limited readings: their noise does not depend on the rate.
        let band_gain = self.band_gain.get(dt_s, p.rest_noise_time_constant_s);
        self.band_gyro += band_gain * (gyro - self.band_gyro);
        self.band_accel += band_gain * (accel - self.band_accel);

        // Short-term means (cumulative averages until one time constant of data).
        let settled_s = 2.0 * (p.rest_filter_time_constant_s + p.rest_window_s);
        self.age_s += dt_s;
        let gain = averaging_gain(exp_gain, dt_s, self.age_s, settled_s);
        let gyro_deviation = self.band_gyro - self.mean_gyro;
        let accel_deviation = self.band_accel - self.mean_accel;
        self.mean_gyro += gain * gyro_deviation;
        self.mean_accel += gain * accel_deviation;

        // Spreads around them.
        self.spread_age_s += dt_s;
        let spread_gain = averaging_gain(exp_gain, dt_s, self.spread_age_s, settled_s);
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
        let keep = 1.0 - self.window_gain.get(dt_s, p.rest_window_s);
        if self.still_s == 0.0 {
            self.gyro_trend = TrendFit::new(self.gyro_trend.reference);
            self.accel_trend = TrendFit::new(self.accel_trend.reference);
        }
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

/// `max(exp_gain, Δt/age)`: a cumulative average that becomes a low-pass with gain
/// `exp_gain = 1 − exp(−Δt/τ)` once it holds more than τ of data. From `age ≥ settled_s =
/// 2(τ + rest_window_s)` on (and Δt ≤ `rest_window_s`, else detection restarts) the maximum
/// is `exp_gain` by a factor of two, `Δt/age < Δt/(2(τ + Δt)) < 1 − exp(−Δt/τ)`, so the
/// division is skipped and the result is the same.
#[inline]
fn averaging_gain(exp_gain: f64, dt_s: f64, age_s: f64, settled_s: f64) -> f64 {
    if age_s >= settled_s {
        exp_gain
    } else {
        exp_gain.max(dt_s / age_s)
    }
}

#[inline]
fn square(x: f64) -> f64 {
    x * x
}

