//! Predictive tracking (paper sec. VII): where the head will be `h` seconds from now.
//!
//! # Model
//! The orientation is `q(t) = world_from_sensor`; the gyro gives the sensor-frame angular
//! velocity ω (rad/s), which integrates by right multiplication, `q̇ = ½ q ⊗ ω`. A prediction
//! for the horizon `h` (s) assumes a rate profile `ω(τ)`, `0 ≤ τ ≤ h`, and returns
//! `q(t + h) = q(t) ⊗ Δ(h)` with `Δ` the exact solution of `Δ̇ = ½ Δ ⊗ ω(τ)` for that profile,
//! computed by sub-steps of the coning-corrected rule (see [`integrate_rate_profile`]).
//!
//! The methods ([`PredictionMethod`]) differ in the profile:
//! * `None` — no prediction (the paper's method 1): `Δ = 1`.
//! * `ConstantRate` — method 2: `ω(τ) = ω̂`, so `Δ = exp(ω̂ h)`.
//! * `ConstantAcceleration` — method 3: `ω(τ) = ω̂ + α̂ τ`; to third order this is the
//!   Magnus expansion `φ = ω̂h + ½α̂h² + (1/12)(ω̂h)×(α̂h²)`, the sub-steps make it exact
//!   to rounding for large angles too.
//! * `Adaptive` — this module's own method (not in the paper), described below.
//!
//! # Estimating ω̂ and α̂ (Savitzky–Golay)
//! The current rate ω̂ (rad/s) and angular acceleration α̂ (rad/s²) come from a causal
//! Savitzky–Golay filter: a least-squares polynomial of order `p ≤ 3` fitted, per axis, to
//! the rates `(t_j, ω_j)` of the samples whose age `t_now − t_j` is below the window `W`
//! (s), evaluated (value and first derivative) at the newest time. The normal equations are
//! formed for the actual sample times, so a variable sample rate is handled exactly. With
//! fewer than `p + 1` samples the order is lowered. At most [`HISTORY_CAPACITY`] samples are
//! kept (a fixed ring buffer: no allocation per sample). The fit of `ConstantRate` and
//! `ConstantAcceleration` is only needed for a prediction, so it is made there (in
//! [`Predictor::estimate`]), from the stored samples, not at every sample.
//!
//! # Shortening the horizon for slow rotations
//! Noise in ω̂ and α̂ makes the predicted view shake when the head is nearly still. As in the
//! paper, the horizon can be shortened for slow rotations: with `slow_rate_rad_s = r_s > 0`,
//! the horizon used is `h · s(|ω̂|/r_s)` with the smooth ramp `s(x) = 3x² − 2x³` for
//! `x < 1` and `1` above. Off (`r_s = 0`) by default, since it costs accuracy.
//!
//! # The adaptive method
//! Three ideas, each measured on recorded and simulated head motion
//! (`examples/prediction_eval.rs`):
//!
//! 1. **Heads decelerate.** Extrapolating the current acceleration over 50–100 ms
//!    overshoots: the acceleration of a head (or a hand) reverses within a few tens of
//!    milliseconds. The adaptive profile lets the acceleration decay,
//!    `α(τ) = α̂ e^{−τ/T}`, i.e. `ω(τ) = ω̂ + α̂ T (1 − e^{−τ/T})`, whose integral is
//!    `ω̂ τ + α̂ G(τ)`, `G(τ) = T (τ − T(1 − e^{−τ/T}))` (→ `τ²/2` as `T → ∞`). The time
//!    constant `T` (s) is the correlation time of the measured acceleration, estimated
//!    online from its autocorrelation at the lag `L = damping_lag_s`: with exponentially
//!    averaged moments `S₀ = ⟨α·α⟩`, `S₁ = ⟨α(t)·α(t − L)⟩` (time constant
//!    `damping_time_constant_s`), `ρ = (S₁ + F² e^{−L/T₀}) / (S₀ + F²)` and
//!    `T = −L / ln ρ`, clamped to `[damping_min_s, damping_max_s]`. The prior `T₀ =
//!    damping_prior_s` with weight `F = damping_accel_floor_rad_s2` keeps `T` sensible
//!    while the head is still (tremor alone would make `T` very short just before a move).
//! 2. **The best smoothing window depends on noise and motion.** Several experts fit
//!    quadratics over windows spaced geometrically between `adaptive_window_min_s` and
//!    `adaptive_window_max_s` ([`ADAPTIVE_WINDOWS`] of them). Each expert's prediction
//!    for the horizon `h_s = score_horizon_s` is scored against what then happens (the
//!    rotation integrated from the gyro over the same interval): an exponential average
//!    (time constant `score_time_constant_s`) of its angular error. The prediction uses the
//!    experts' profiles averaged with weights `score^−p` (`p = selection_power`; `p = ∞`
//!    takes the best alone). Smooth, noisy 1000 Hz head motion favours long windows; fast,
//!    clean hand motion short ones.
//! 3. **A learned linear predictor.** One more expert predicts the rotation vector over
//!    the horizon as a linear combination `φ = Σ c_k x_k` of the features
//!    `x = (ω̂_s h, α̂_s G(h), ω̂_l h, α̂_l G(h))` of a short (`s`, the second shortest)
//!    and the longest (`l`) window. The dimensionless gains `c` are learned online, per
//!    anchor horizon in [`LEARNED_HORIZONS_S`], by exponentially weighted least squares
//!    (time constant `learn_time_constant_s`) on the realised rotations, with a ridge
//!    penalty `μ |c − c₀|²` toward the physical model `c₀ = (1, 1, 0, 0)` (damped constant
//!    acceleration from the short window), `μ = learn_ridge · tr(R)/4`. Gains for other
//!    horizons are interpolated linearly between anchors (held beyond the ends). The
//!    gains act on the first-order part; the prediction is integrated on SO(3) from the
//!    equivalent profile `ω_e + α_e T(1 − e^{−τ/T})`, `ω_e = c₁ω̂_s + c₃ω̂_l`,
//!    `α_e = c₂α̂_s + c₄α̂_l`, so that coning is accounted for.
//!
//! # Checkpoints and cost
//! A prediction made at `t` can only be scored, or learned from, once `t + h` has been
//! observed, and the averages it feeds change over seconds, so they need not start at every
//! sample. The experts' fits and the damping estimate are recorded at **checkpoints**, one
//! every `score_interval_s` of sample time (the first sample at or after each due time:
//! the same schedule at any sample rate); each checkpoint's predictions are scored at the
//! first sample `h_s` later and learned from at the first samples each anchor horizon
//! later, against the rotation integrated from the gyro meanwhile, and stand for the time
//! to the next checkpoint in the exponential averages (whose time constants are thus
//! unchanged). The autocorrelation moments of the damping estimate are updated at
//! checkpoints, with the newest checkpoint at least `damping_lag_s` old as the lagged
//! one. At most [`CHECKPOINT_CAPACITY`] checkpoints are kept. `score_interval_s = 0` makes
//! every sample a checkpoint.
//!
//! The window experts' quadratic fits use running sums: each stored sample carries the
//! prefix sums of the normal-equation terms (`Σuᵏ`, `Σuᵏω`) in `u = (t − t₀)/W_max`, whose
//! origin `t₀` moves to the newest sample once it is `W_max` old (the sums are then rebuilt
//! over the longest window, so that `|u| ≤ 1` and cancellation stays at the rounding
//! level). A window's sums are the difference of two prefix sums, moved to the newest time
//! by the binomial expansion, and solved by an LDLᵀ factorisation of the 3×3 normal
//! equations: O(1) per window instead of O(samples in it).
//!
//! So `observe` costs O(1) per sample — the gyro integration and the running sums, about
//! 40 ns — plus, per checkpoint, the five window fits, the damping update, the scoring of
//! the six experts and the learning at the four anchors, about 0.45 µs: about 0.1 µs per
//! sample at 1000 Hz with the default `score_interval_s` (0.15 µs at 5 ms). `predict`
//! makes its fit (the adaptive experts' in O(1), the paper's methods' over the samples in
//! `window_s`) and sub-steps the integration: a few tenths of a µs.
//!
//! Measured (`examples/prediction_eval.rs`, the paper's protocol against the tracker's own
//! estimate, gyro-only tracker so that only the prediction error remains): on seven BROAD
//! rotation trials (285.7 Hz, hand motion up to ~1450 °/s) the average error at
//! 20/40/60/100 ms is 0.153/0.839/2.14/5.79° against 0.209/1.28/3.63/12.2° for constant
//! acceleration; on the simulator's fast preset (1000 Hz) 0.007/0.037/0.112/0.469° against
//! 0.011/0.046/0.125/0.494° (with checkpoints at every sample, `score_interval_s = 0`:
//! 0.152/0.834/2.13/5.79° and 0.007/0.037/0.112/0.469°).
//!
//! # Inputs and failure modes
//! [`Predictor::observe`] takes the calibrated sensor-frame rate of a good sample with its
//! time; a sample with a non-finite value or a time not after the previous one is ignored,
//! and a gap longer than `max_gap_s` clears the history. [`Predictor::predict`] rejects a
//! negative or non-finite horizon (`Error::InvalidParameter { field: "horizon_s", .. }`),
//! flags a horizon above [`LONG_HORIZON_S`] as `long_horizon`, and always returns a unit
//! quaternion: with no sample observed yet it returns the current orientation.

use crate::error::{require_non_negative, require_positive};
use crate::gyro_integration;
use crate::{math, Error};
use nalgebra::{Matrix3x4, Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

/// Samples kept for the fits (a fixed ring buffer). Windows longer than this many samples
/// are truncated to it.
pub const HISTORY_CAPACITY: usize = 128;
/// Checkpoints of the adaptive method kept for the online scoring and learning (a fixed
/// ring buffer): 0.64 s at the default `score_interval_s`, beyond the longest learned
/// horizon. A learned horizon longer than this many checkpoints is not learned (with
/// `score_interval_s` below 1.6 ms at high sample rates).
pub const CHECKPOINT_CAPACITY: usize = 64;
/// Number of Savitzky–Golay window experts of the adaptive method.
pub const ADAPTIVE_WINDOWS: usize = 5;
/// Number of experts of the adaptive method: the window experts and the learned one.
pub const ADAPTIVE_EXPERTS: usize = ADAPTIVE_WINDOWS + 1;
/// Anchor horizons, s, at which the learned expert's gains are fitted.
pub const LEARNED_HORIZONS_S: [f64; 4] = [0.02, 0.04, 0.07, 0.1];
/// A horizon above this (s) is allowed but flagged as `long_horizon`.
pub const LONG_HORIZON_S: f64 = 1.0;
/// Largest polynomial order of the Savitzky–Golay fits.
pub const MAX_ORDER: usize = 3;

const ANCHORS: usize = LEARNED_HORIZONS_S.len();
const FEATURES: usize = 4;
/// Index of the short window whose fit feeds the learned expert and the damping estimate.
const SHORT_WINDOW: usize = 1;
/// Index of the long window whose fit feeds the learned expert.
const LONG_WINDOW: usize = ADAPTIVE_WINDOWS - 1;
/// Expert used until the scores say otherwise (the middle window).
const DEFAULT_EXPERT: usize = ADAPTIVE_WINDOWS / 2;
/// Largest rotation of one sub-step of [`integrate_rate_profile`], rad.
const SUB_STEP_ANGLE_RAD: f64 = 0.02;
/// Most sub-steps of one prediction.
const MAX_SUB_STEPS: usize = 256;
/// A sample this fraction of `score_interval_s` before a checkpoint is due takes it (so
/// that rounding of the sample times does not postpone it by a whole sample).
const CHECKPOINT_TOLERANCE: f64 = 1e-3;
/// Below this `τ/T` the damped-profile functions use their series.
const DAMPING_SERIES_BELOW: f64 = 1e-4;

/// How the future orientation is predicted (sec. VII).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PredictionMethod {
    /// The paper's method 1: the current orientation.
    None,
    /// The paper's method 2: the current (smoothed) rate held over the horizon.
    ConstantRate,
    /// The paper's method 3: rate changing linearly with the estimated acceleration.
    ConstantAcceleration,
    /// This module's method: damped acceleration, online-scored smoothing windows and an
    /// online-learned linear expert (see the module documentation). The default.
    #[default]
    Adaptive,
}

impl PredictionMethod {
    /// Every method, in the paper's order, the adaptive one last.
    pub const ALL: [PredictionMethod; 4] = [
        PredictionMethod::None,
        PredictionMethod::ConstantRate,
        PredictionMethod::ConstantAcceleration,
        PredictionMethod::Adaptive,
    ];

    /// The snake-case name (`"none"`, `"constant_rate"`, `"constant_acceleration"`,
    /// `"adaptive"`), as used by the bindings.
    pub fn name(self) -> &'static str {
        match self {
            PredictionMethod::None => "none",
            PredictionMethod::ConstantRate => "constant_rate",
            PredictionMethod::ConstantAcceleration => "constant_acceleration",
            PredictionMethod::Adaptive => "adaptive",
        }
    }

    /// The method named `name` (see [`PredictionMethod::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// Parameters of the predictor. Times in s, rates in rad/s, accelerations in rad/s².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionParams {
    /// Method used by [`Predictor::predict`]. Default [`PredictionMethod::Adaptive`].
    pub method: PredictionMethod,
    /// Savitzky–Golay window of `ConstantRate` and `ConstantAcceleration`, s. Default 0.02.
    pub window_s: f64,
    /// Polynomial order of that fit, 0…3 (`ConstantAcceleration` needs ≥ 1 for a non-zero
    /// acceleration). Default 2.
    pub order: usize,
    /// Below this rate the horizon is shortened by a smooth ramp, rad/s; 0 turns it off.
    /// Default 0 (off).
    pub slow_rate_rad_s: f64,
    /// A gap between samples longer than this clears the history, s. Default 0.1.
    pub max_gap_s: f64,
    /// Shortest window of the adaptive method's experts, s. Default 0.008.
    pub adaptive_window_min_s: f64,
    /// Longest window of the adaptive method's experts, s (≥ the shortest). Default 0.07.
    pub adaptive_window_max_s: f64,
    /// Horizon at which the experts are scored, s. Default 0.02.
    pub score_horizon_s: f64,
    /// Time constant of the experts' error averages, s. Default 0.5.
    pub score_time_constant_s: f64,
    /// Interval between the adaptive method's checkpoints, s (finite, ≥ 0): the experts'
    /// fits and the damping estimate are updated, and the predictions that are scored and
    /// learned from are made, at samples this far apart instead of at every sample (see
    /// the module documentation), which keeps [`Predictor::observe`] cheap; 0 makes every
    /// sample a checkpoint (the costliest). Default 0.01: about 0.1 µs per sample at
    /// 1000 Hz, and within 1 % of the accuracy of checkpoints at every sample (0.005:
    /// 0.15 µs, within 0.4 %).
    pub score_interval_s: f64,
    /// Lag of the acceleration autocorrelation that sets the damping time, s. Default 0.02.
    pub damping_lag_s: f64,
    /// Time constant of the autocorrelation averages, s. Default 2.
    pub damping_time_constant_s: f64,
    /// Prior damping time, used while the head is still, s. Default 0.3.
    pub damping_prior_s: f64,
    /// Weight of the prior: the acceleration level at which data and prior count equally,
    /// rad/s². Default 8 (≈ 460 °/s²).
    pub damping_accel_floor_rad_s2: f64,
    /// Shortest damping time, s. Default 0.01.
    pub damping_min_s: f64,
    /// Longest damping time, s. Default 2.
    pub damping_max_s: f64,
    /// Time constant of the learned expert's least-squares averages, s. Default 5.
    pub learn_time_constant_s: f64,
    /// Relative ridge weight pulling the learned gains toward the physical model
    /// (dimensionless, ≥ 0). Default 0.03.
    pub learn_ridge: f64,
    /// How sharply the experts are selected: the profile is the average of the experts'
    /// profiles weighted by `score^−p`; `f64::INFINITY` takes the best expert alone.
    /// Default 8.
    pub selection_power: f64,
}

impl Default for PredictionParams {
    fn default() -> Self {
        Self {
            method: PredictionMethod::default(),
            window_s: 0.02,
            order: 2,
            slow_rate_rad_s: 0.0,
            max_gap_s: 0.1,
            adaptive_window_min_s: 0.008,
            adaptive_window_max_s: 0.07,
            score_horizon_s: 0.02,
            score_time_constant_s: 0.5,
            score_interval_s: 0.01,
            damping_lag_s: 0.02,
            damping_time_constant_s: 2.0,
            damping_prior_s: 0.3,
            damping_accel_floor_rad_s2: 8.0,
            damping_min_s: 0.01,
            damping_max_s: 2.0,
            learn_time_constant_s: 5.0,
            learn_ridge: 0.03,
            selection_power: 8.0,
        }
    }
}

impl PredictionParams {
    /// Checks every field; the error names the first bad one (`prediction.<field>`).
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("prediction.window_s", self.window_s)?;
        if self.order > MAX_ORDER {
            return Err(Error::InvalidParameter { field: "prediction.order", reason: "must be 0, 1, 2 or 3" });
        }
        require_non_negative("prediction.slow_rate_rad_s", self.slow_rate_rad_s)?;
        require_positive("prediction.max_gap_s", self.max_gap_s)?;
        require_positive("prediction.adaptive_window_min_s", self.adaptive_window_min_s)?;
        require_positive("prediction.adaptive_window_max_s", self.adaptive_window_max_s)?;
        if self.adaptive_window_max_s < self.adaptive_window_min_s {
            return Err(Error::InvalidParameter {
                field: "prediction.adaptive_window_max_s",
                reason: "must be >= adaptive_window_min_s",
            });
        }
        require_positive("prediction.score_horizon_s", self.score_horizon_s)?;
        require_positive("prediction.score_time_constant_s", self.score_time_constant_s)?;
        require_non_negative("prediction.score_interval_s", self.score_interval_s)?;
        require_positive("prediction.damping_lag_s", self.damping_lag_s)?;
        require_positive("prediction.damping_time_constant_s", self.damping_time_constant_s)?;
        require_positive("prediction.damping_prior_s", self.damping_prior_s)?;
        require_non_negative("prediction.damping_accel_floor_rad_s2", self.damping_accel_floor_rad_s2)?;
        require_positive("prediction.damping_min_s", self.damping_min_s)?;
        require_positive("prediction.damping_max_s", self.damping_max_s)?;
        if self.damping_max_s < self.damping_min_s {
            return Err(Error::InvalidParameter {
                field: "prediction.damping_max_s",
                reason: "must be >= damping_min_s",
            });
        }
        require_positive("prediction.learn_time_constant_s", self.learn_time_constant_s)?;
        require_non_negative("prediction.learn_ridge", self.learn_ridge)?;
        if self.selection_power.is_nan() || self.selection_power <= 0.0 {
            return Err(Error::InvalidParameter { field: "prediction.selection_power", reason: "must be > 0 (may be infinite)" });
        }

        Ok(())
    }

    /// The windows of the adaptive method's experts, s: geometric from
    /// `adaptive_window_min_s` to `adaptive_window_max_s`.
    pub fn adaptive_windows_s(&self) -> [f64; ADAPTIVE_WINDOWS] {
        let mut windows = [self.adaptive_window_min_s; ADAPTIVE_WINDOWS];
        let ratio = self.adaptive_window_max_s / self.adaptive_window_min_s;
        for (k, window) in windows.iter_mut().enumerate() {
            let fraction = k as f64 / (ADAPTIVE_WINDOWS - 1) as f64;
            *window = self.adaptive_window_min_s * math::exp(fraction * math::ln(ratio));
        }
        windows
    }
}

/// A predicted orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Predicted `world_from_sensor` at the end of the horizon (unit quaternion).
    pub world_from_sensor: UnitQuaternion<f64>,
    /// The horizon asked for, s (before any shortening for slow rotations).
    pub horizon_s: f64,
    /// True when the horizon is above [`LONG_HORIZON_S`]: allowed, but far beyond what
    /// motion prediction can do.
    pub long_horizon: bool,
}

/// The rate profile a method assumes over the horizon:
/// `ω(τ) = rate + acceleration · g(τ)` with `g(τ) = T(1 − e^{−τ/T})`, or `g(τ) = τ` when
/// `damping_s` is `None` (constant acceleration).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionEstimate {
    /// Current angular velocity, rad/s, sensor frame.
    pub rate: Vector3<f64>,
    /// Current angular acceleration, rad/s², sensor frame.
    pub acceleration: Vector3<f64>,
    /// Decay time of the acceleration, s; `None` for no decay.
    pub damping_s: Option<f64>,
}

impl MotionEstimate {
    /// The rate `ω(τ)` of the profile `τ` seconds ahead, rad/s.
    pub fn rate_at(&self, tau_s: f64) -> Vector3<f64> {
        self.rate + self.acceleration * damped_g(tau_s, self.damping_s)
    }

    /// The first-order rotation vector `∫₀^τ ω = rate τ + acceleration G(τ)`, rad.
    pub fn integral(&self, tau_s: f64) -> Vector3<f64> {
        self.rate * tau_s + self.acceleration * damped_big_g(tau_s, self.damping_s)
    }

    /// The rotation vector over `h` s with the leading coning term,
    /// `∫ω + (1/6)(ω̂h) × (α̂ G(h))` (exact to third order for constant acceleration), with
    /// `big_g = G(h)` given.
    #[inline]
    fn rotation_vector_approx_with(&self, h: f64, big_g: f64) -> Vector3<f64> {
        let first = self.rate * h;
        let second = self.acceleration * big_g;
        first + second + first.cross(&second) * (1.0 / 6.0)
    }
}

/// `g(τ) = T(1 − e^{−τ/T})` (s), `τ` for `T = None`.
fn damped_g(tau: f64, damping_s: Option<f64>) -> f64 {
    match damping_s {
        None => tau,
        Some(t) => {
            let x = tau / t;
            if x < DAMPING_SERIES_BELOW {
                tau * (1.0 - 0.5 * x + x * x / 6.0)
            } else {
                t * (1.0 - math::exp(-x))
            }
        }
    }
}

/// `G(τ) = ∫₀^τ g = T(τ − T(1 − e^{−τ/T}))` (s²), `τ²/2` for `T = None`.
fn damped_big_g(tau: f64, damping_s: Option<f64>) -> f64 {
    match damping_s {
        None => 0.5 * tau * tau,
        Some(t) => {
            let x = tau / t;
            if x < DAMPING_SERIES_BELOW {
                0.5 * tau * tau * (1.0 - x / 3.0 + x * x / 12.0)
            } else {
                t * (tau - t * (1.0 - math::exp(-x)))
            }
        }
    }
}

/// `ceil(x)` for `x ≥ 0` without `std`, saturated at `usize::MAX`.
fn ceil_usize(x: f64) -> usize {
    if x.is_nan() || x <= 0.0 {
        return 0;
    }
    if x >= usize::MAX as f64 {
        return usize::MAX;
    }
    let n = x as usize;
    if (n as f64) < x {
        n + 1
    } else {
        n
    }
}

/// The rotation `Δ(h)` over `h` seconds of the rate profile `estimate`: the solution of
/// `Δ̇ = ½ Δ ⊗ ω(τ)`, `Δ(0) = 1`, by sub-steps `[τ_a, τ_b]` each contributing
/// `exp(∫_{τ_a}^{τ_b} ω + (1/12)(ω(τ_a)δ) × (ω(τ_b)δ))` (`δ = τ_b − τ_a`, the coning-corrected
/// rule, exact to third order per step for a linearly changing rate). The step count grows
/// with the swept angle (at most 0.02 rad per step, 256 steps at most).
pub fn integrate_rate_profile(estimate: &MotionEstimate, horizon_s: f64) -> UnitQuaternion<f64> {
    if horizon_s.is_nan() || horizon_s <= 0.0 {
        return UnitQuaternion::identity();
    }
    let end_rate = estimate.rate_at(horizon_s);
    let swept = (estimate.rate.norm() + end_rate.norm() + estimate.acceleration.norm() * horizon_s) * horizon_s;
    let steps = ceil_usize(swept / SUB_STEP_ANGLE_RAD).clamp(1, MAX_SUB_STEPS);
    let step_s = horizon_s / steps as f64;
    let mut delta = UnitQuaternion::identity();
    let mut tau_a = 0.0;
    let mut rate_a = estimate.rate;
    let mut integral_a = Vector3::zeros();
    for k in 1..=steps {
        let tau_b = if k == steps { horizon_s } else { k as f64 * step_s };
        let rate_b = estimate.rate_at(tau_b);
        let integral_b = estimate.integral(tau_b);
        let dt = tau_b - tau_a;
        let phi = (integral_b - integral_a) + (rate_a * dt).cross(&(rate_b * dt)) / 12.0;
        delta = UnitQuaternion::new_normalize(delta.into_inner() * gyro_integration::exp(&phi).into_inner());
        tau_a = tau_b;
        rate_a = rate_b;
        integral_a = integral_b;
    }
    delta
}

/// Sums of the normal equations of a polynomial fit in `u = (t_j − t_now)/scale`.
#[derive(Clone, Copy)]
struct FitSums {
    moments: [f64; 2 * MAX_ORDER + 1],
    rhs: [[f64; 3]; MAX_ORDER + 1],
    count: usize,
}

impl FitSums {
    const EMPTY: FitSums = FitSums { moments: [0.0; 2 * MAX_ORDER + 1], rhs: [[0.0; 3]; MAX_ORDER + 1], count: 0 };

    /// Adds a sample to the sums a fit of order `ORDER` (or lower) uses.
    #[inline(always)]
    fn add<const ORDER: usize>(&mut self, u: f64, rate: &Vector3<f64>) {
        let mut power = 1.0;
        for m in self.moments[..=2 * ORDER].iter_mut() {
            *m += power;
            power *= u;
        }
        let mut power = 1.0;
        for row in self.rhs[..=ORDER].iter_mut() {
            for axis in 0..3 {
                row[axis] += power * rate[axis];
            }
            power *= u;
        }
        self.count += 1;
    }

    /// Value and derivative (per second) at `u = 0`, lowering the order when the samples
    /// do not determine it.
    fn solve(&self, order: usize, scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        if self.count == 0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let mut order = order.min(self.count - 1);
        loop {
            if let Some(c) = solve_normal_equations(&self.moments, &self.rhs, order) {
                let value = Vector3::new(c[0][0], c[0][1], c[0][2]);
                let slope = if order >= 1 { Vector3::new(c[1][0], c[1][1], c[1][2]) / scale_s } else { Vector3::zeros() };
                return (value, slope);
            }
            if order == 0 {
                return (Vector3::zeros(), Vector3::zeros());
            }
            order -= 1;
        }
    }
}

/// Sums `Σ u^k` (k = 0…4) and `Σ u^k ω` (k = 0…2) of a quadratic least-squares fit in a
/// scaled time `u`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct QuadraticSums {
    m: [f64; 5],
    r: [Vector3<f64>; 3],
}

const ZERO_SUMS: QuadraticSums = QuadraticSums { m: [0.0; 5], r: [Vector3::new(0.0, 0.0, 0.0); 3] };

impl QuadraticSums {
    /// These sums with the sample `(u, ω)` added.
    #[inline(always)]
    fn plus(&self, u: f64, rate: &Vector3<f64>) -> Self {
        let u2 = u * u;
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        QuadraticSums { m: [m0 + 1.0, m1 + u, m2 + u2, m3 + u2 * u, m4 + u2 * u2], r: [r0 + rate, r1 + rate * u, r2 + rate * u2] }
    }

    #[inline(always)]
    fn minus(&self, other: &Self) -> Self {
        let mut out = *self;
        for (o, b) in out.m.iter_mut().zip(&other.m) {
            *o -= b;
        }
        for (o, b) in out.r.iter_mut().zip(&other.r) {
            *o -= b;
        }
        out
    }

    /// The same sums in the shifted time `v = u + b` (binomial expansion).
    #[inline(always)]
    fn shifted(&self, b: f64) -> Self {
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        let b2 = b * b;
        let b3 = b2 * b;
        QuadraticSums {
            m: [
                m0,
                m1 + b * m0,
                m2 + 2.0 * b * m1 + b2 * m0,
                m3 + 3.0 * b * m2 + 3.0 * b2 * m1 + b3 * m0,
                m4 + 4.0 * b * m3 + 6.0 * b2 * m2 + 4.0 * b3 * m1 + b2 * b2 * m0,
            ],
            r: [r0, r1 + r0 * b, r2 + r1 * (2.0 * b) + r0 * b2],
        }
    }

    /// Value and derivative (per second; `u` is time over `scale_s`) at `u = 0` of the
    /// fitted quadratic (an LDLᵀ solve of the 3×3 normal equations), with the order lowered
    /// when the samples do not determine it (the rule of [`solve_normal_equations`]: fewer
    /// than order + 1 samples, or a pivot below `1e-12 Σ1`).
    fn solve(&self, scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        if m0 < 0.5 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let tiny = 1e-12 * m0;
        let inverse_m0 = 1.0 / m0;
        let mean = r0 * inverse_m0;
        let l10 = m1 * inverse_m0;
        let d1 = m2 - l10 * m1;
        if m0 < 1.5 || d1 <= tiny || d1.is_nan() {
            return (mean, Vector3::zeros());
        }
        let inverse_d1 = 1.0 / d1;
        let l20 = m2 * inverse_m0;
        let l21 = (m3 - l20 * m1) * inverse_d1;
        let d2 = m4 - l20 * m2 - l21 * l21 * d1;
        let y1 = r1 - r0 * l10;
        let (c0, c1) = if m0 < 2.5 || d2 <= tiny || d2.is_nan() {
            let c1 = y1 * inverse_d1;
            (mean - c1 * l10, c1)
        } else {
            let c2 = (r2 - r0 * l20 - y1 * l21) * (1.0 / d2);
            let c1 = y1 * inverse_d1 - c2 * l21;
            (mean - c1 * l10 - c2 * l20, c1)
        };
        if c0.iter().chain(c1.iter()).all(|v| v.is_finite()) {
            (c0, c1 * (1.0 / scale_s))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        }
    }
}

/// Causal least-squares polynomial fits (Savitzky–Golay for the actual sample times) over
/// nested windows: for each `windows_s[k]` (ascending), value and first derivative at
/// `t_now` of the order-`order` polynomial fitted to the `(t_j, ω_j)` with
/// `t_now − t_j < windows_s[k]` (the newest sample always counts); `samples` newest first.
fn fit_nested<'a, I, const N: usize>(samples: I, t_now: f64, windows_s: &[f64; N], order: usize) -> [(Vector3<f64>, Vector3<f64>); N]
where
    I: Iterator<Item = (f64, &'a Vector3<f64>)>,
{
    match order {
        0 => fit_nested_order::<I, N, 0>(samples, t_now, windows_s),
        1 => fit_nested_order::<I, N, 1>(samples, t_now, windows_s),
        2 => fit_nested_order::<I, N, 2>(samples, t_now, windows_s),
        _ => fit_nested_order::<I, N, MAX_ORDER>(samples, t_now, windows_s),
    }
}

/// [`fit_nested`] for a given order (so that the sums' loops are unrolled).
fn fit_nested_order<'a, I, const N: usize, const ORDER: usize>(
    samples: I,
    t_now: f64,
    windows_s: &[f64; N],
) -> [(Vector3<f64>, Vector3<f64>); N]
where
    I: Iterator<Item = (f64, &'a Vector3<f64>)>,
{
    let order = ORDER;
    // One pass with u = (t_j − t_now)/W_max ∈ (−1, 0], which also conditions the sums.
    let scale = windows_s[N - 1];
    let mut out = [(Vector3::zeros(), Vector3::zeros()); N];
    let mut sums = FitSums::EMPTY;
    let mut k = 0;
    for (t, rate) in samples {
        let age = t_now - t;
        while k < N && age >= windows_s[k] && sums.count > 0 {
            out[k] = sums.solve(order, scale);
            k += 1;
        }
        if k == N {
            return out;
        }
        sums.add::<ORDER>(-age / scale, rate);
    }
    while k < N {
        out[k] = sums.solve(order, scale);
        k += 1;
    }
    out
}

/// Solves the `(order+1)²` normal equations `Σ u^{i+j} c_j = Σ u^i ω` for the three axes
/// by Gaussian elimination with partial pivoting; `None` when (nearly) singular.
fn solve_normal_equations(
    moments: &[f64; 2 * MAX_ORDER + 1],
    rhs: &[[f64; 3]; MAX_ORDER + 1],
    order: usize,
) -> Option<[[f64; 3]; MAX_ORDER + 1]> {
    let n = order + 1;
    let mut a = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    let mut b = [[0.0; 3]; MAX_ORDER + 1];
    for i in 0..n {
        a[i][..n].copy_from_slice(&moments[i..i + n]);
        b[i] = rhs[i];
    }
    let scale = moments[0];
    for col in 0..n {
        let mut pivot = col;
        for row in col + 1..n {
            if a[row][col].abs() > a[pivot][col].abs() {
                pivot = row;
            }
        }
        // Relative to the sample count: a singular design (repeated times) fails here.
        if a[pivot][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..n {
            let factor = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= factor * a[col][k];
            }
            for axis in 0..3 {
                b[row][axis] -= factor * b[col][axis];
            }
        }
    }
    let mut x = [[0.0; 3]; MAX_ORDER + 1];
    for row in (0..n).rev() {
        for axis in 0..3 {
            let mut sum = b[row][axis];
            for k in row + 1..n {
                sum -= a[row][k] * x[k][axis];
            }
            x[row][axis] = sum / a[row][row];
        }
    }
    if x[..n].iter().flatten().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

/// `exp` of a rotation vector (rad) as a quaternion, unit to rounding (not renormalised).
/// Below 0.5 rad by the Taylor series of `cos(θ/2)` and `sin(θ/2)/θ` (through `θ⁸` below
/// 0.1 rad, `θ¹²` below 0.5 rad: the first omitted term is below 1e-19), above by `sin`
/// and `cos`.
#[inline]
fn exp_quaternion(rotation_vector: &Vector3<f64>) -> Quaternion<f64> {
    let x = rotation_vector.norm_squared();
    // cos(θ/2) = Σ yⁿ/(2n)!, sin(θ/2)/θ = ½ Σ yⁿ/(2n+1)!, y = −θ²/4.
    let y = -0.25 * x;
    let (w, sin_half_over_angle) = if x < 0.01 {
        let cos = 1.0 + y * (1.0 / 2.0 + y * (1.0 / 24.0 + y * (1.0 / 720.0 + y * (1.0 / 40_320.0))));
        let sinc = 1.0 + y * (1.0 / 6.0 + y * (1.0 / 120.0 + y * (1.0 / 5_040.0 + y * (1.0 / 362_880.0))));
        (cos, 0.5 * sinc)
    } else if x < 0.25 {
        let cos = 1.0
            + y * (1.0 / 2.0
                + y * (1.0 / 24.0
                    + y * (1.0 / 720.0 + y * (1.0 / 40_320.0 + y * (1.0 / 3_628_800.0 + y * (1.0 / 479_001_600.0))))));
        let sinc = 1.0
            + y * (1.0 / 6.0
                + y * (1.0 / 120.0
                    + y * (1.0 / 5_040.0
                        + y * (1.0 / 362_880.0 + y * (1.0 / 39_916_800.0 + y * (1.0 / 6_227_020_800.0))))));
        (cos, 0.5 * sinc)
    } else {
        let angle = math::sqrt(x);
        let half = 0.5 * angle;
        (math::cos(half), math::sin(half) / angle)
    };
    let v = rotation_vector * sin_half_over_angle;
    Quaternion::new(w, v.x, v.y, v.z)
}

/// The gain `1 − e^{−Δt/τ}` of an exponential average with time constant `τ` updated
/// after `Δt` (as `math::gain_from_time_constant`), by its series below `Δt/τ = 0.05`
/// (the checkpoints' spacings; the first omitted term is below 1e-20 of the result).
#[inline]
fn average_gain(dt_s: f64, time_constant_s: f64) -> f64 {
    let x = dt_s / time_constant_s;
    if (0.0..0.05).contains(&x) {
        // 1 − e⁻ˣ = x (1 − x/2 (1 − x/3 (1 − x/4 (…)))), through x¹⁰/10!.
        const INVERSE: [f64; 9] = [1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0, 1.0 / 5.0, 1.0 / 6.0, 1.0 / 7.0, 1.0 / 8.0, 1.0 / 9.0, 1.0 / 10.0];
        let mut inner = 1.0;
        for c in INVERSE.iter().rev() {
            inner = 1.0 - x * c * inner;
        }
        x * inner
    } else {
        math::gain_from_time_constant(dt_s, time_constant_s)
    }
}

/// `q` brought back to unit norm from `|q| = 1 ± ε` (one Newton step, error `O(ε²)`).
#[inline(always)]
fn renormalised(q: Quaternion<f64>) -> Quaternion<f64> {
    q * (1.5 - 0.5 * q.norm_squared())
}

/// The rotation angle (rad) of a unit quaternion (to rounding): `2 asin |v|` by its series
/// below `|v| = 0.05` (≈ 5.7°; the first omitted term is below 1e-20 of the result),
/// `2 atan2(|v|, |w|)` above.
#[inline(always)]
fn rotation_angle(q: &Quaternion<f64>) -> f64 {
    let s2 = q.imag().norm_squared();
    let s = math::sqrt(s2);
    if s2 < 0.0025 {
        // asin s = s Σ (2n)!/(4ⁿ (n!)² (2n+1)) s²ⁿ.
        2.0 * s
            * (1.0
                + s2 * (1.0 / 6.0
                    + s2 * (3.0 / 40.0
                        + s2 * (5.0 / 112.0 + s2 * (35.0 / 1152.0 + s2 * (63.0 / 2816.0 + s2 * (231.0 / 13312.0)))))))
    } else {
        2.0 * math::atan2(s, q.scalar().abs())
    }
}

/// One observed sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stored {
    /// Sample time, s.
    t_s: f64,
    /// Calibrated rate, rad/s.
    rate: Vector3<f64>,
    /// Gyro-integrated orientation since the history started (local frame; unit to
    /// rounding, renormalised at each checkpoint and every 64 samples): the realised
    /// rotation between two samples is `attitude_a⁻¹ attitude_b`.
    attitude: Quaternion<f64>,
    /// The quadratic-fit sums of the samples from `Predictor::prefix_start` to this one, in
    /// `u = (t − origin_s)/W_max`; a window's sums are the difference of two of these.
    prefix: QuadraticSums,
}

const IDENTITY: Quaternion<f64> = Quaternion::new(1.0, 0.0, 0.0, 0.0);

const EMPTY_SAMPLE: Stored = Stored { t_s: 0.0, rate: Vector3::new(0.0, 0.0, 0.0), attitude: IDENTITY, prefix: ZERO_SUMS };

/// The window fits (rate, acceleration) of the adaptive experts at one time.
type ExpertFits = [(Vector3<f64>, Vector3<f64>); ADAPTIVE_WINDOWS];

/// What the adaptive method knew at one of its checkpoints (see `score_interval_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Checkpoint {
    /// Time of the sample the checkpoint was taken at, s.
    t_s: f64,
    /// The gyro-integrated orientation at that sample (see [`Stored::attitude`]).
    attitude: Quaternion<f64>,
    /// Rate and acceleration of each window expert at this time.
    experts: ExpertFits,
    /// Damping time at this time, s.
    damping_s: f64,
}

const EMPTY_CHECKPOINT: Checkpoint = Checkpoint {
    t_s: 0.0,
    attitude: IDENTITY,
    experts: [(Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.0)); ADAPTIVE_WINDOWS],
    damping_s: 1.0,
};

/// A fixed ring buffer of the newest `N` items, numbered by a sequence that counts every
/// push (so that an item can be found again while it is kept).
#[derive(Debug, Clone, PartialEq)]
struct Ring<T, const N: usize> {
    items: [T; N],
    /// Index of the newest item.
    head: usize,
    /// Items kept (≤ N).
    len: usize,
    /// Sequence number of the next push.
    pushed: u64,
}

impl<T: Copy, const N: usize> Ring<T, N> {
    const fn new(fill: T) -> Self {
        Self { items: [fill; N], head: N - 1, len: 0, pushed: 0 }
    }

    fn push(&mut self, item: T) {
        self.head = (self.head + 1) % N;
        self.items[self.head] = item;
        self.len = (self.len + 1).min(N);
        self.pushed += 1;
    }

    /// Forgets the items; the sequence goes on.
    fn clear(&mut self) {
        self.len = 0;
    }

    fn newest(&self) -> Option<&T> {
        (self.len > 0).then(|| &self.items[self.head])
    }

    /// The item `back` pushes before the newest (`back < len`).
    fn back(&self, back: usize) -> &T {
        &self.items[(self.head + N - back) % N]
    }

    /// The items newest first.
    fn iter(&self) -> impl Iterator<Item = &T> + '_ {
        (0..self.len).map(move |k| self.back(k))
    }

    /// Sequence number of the oldest item kept (`pushed` when empty).
    fn oldest_sequence(&self) -> u64 {
        self.pushed - self.len as u64
    }

    /// Index in `items` of the item with sequence number `sequence`, if still kept.
    #[inline]
    fn index(&self, sequence: u64) -> Option<usize> {
        if sequence >= self.pushed {
            return None;
        }
        let back = self.pushed - 1 - sequence;
        (back < self.len as u64).then(|| (self.head + N - back as usize) % N)
    }

    fn get(&self, sequence: u64) -> Option<&T> {
        self.index(sequence).map(|i| &self.items[i])
    }

    fn get_mut(&mut self, sequence: u64) -> Option<&mut T> {
        self.index(sequence).map(|i| &mut self.items[i])
    }
}

/// Exponentially weighted least squares of the learned expert at one anchor horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LearnedAnchor {
    /// `⟨x xᵀ⟩` (rad²).
    normal: Matrix4<f64>,
    /// `⟨x y⟩` (rad²).
    moment: Vector4<f64>,
    /// The gains solved from `normal` and `moment`, valid when `solved`.
    gains: Vector4<f64>,
    /// Whether `gains` is up to date (the solve is done when the gains are needed).
    solved: bool,
    /// Next checkpoint (sequence number) to learn from.
    next_sequence: u64,
}


impl LearnedAnchor {
    /// The current gains (solved now if the sums changed since the last solve).
    fn gains(&self, ridge: f64) -> Vector4<f64> {
        if self.solved {
            self.gains
        } else {
            solve_gains(&self.normal, &self.moment, ridge)
        }
    }
}

/// The physical prior of the learned gains: damped constant acceleration, short window.
const PRIOR_GAINS: Vector4<f64> = Vector4::new(1.0, 1.0, 0.0, 0.0);

/// The anchors bracketing horizon `h` and the interpolation fraction toward the second.
fn anchor_bracket(horizon_s: f64) -> (usize, usize, f64) {
    if horizon_s <= LEARNED_HORIZONS_S[0] {
        return (0, 0, 0.0);
    }
    for m in 1..ANCHORS {
        if horizon_s <= LEARNED_HORIZONS_S[m] {
            let a = LEARNED_HORIZONS_S[m - 1];
            let b = LEARNED_HORIZONS_S[m];
            return (m - 1, m, (horizon_s - a) / (b - a));
        }
    }
    (ANCHORS - 1, ANCHORS - 1, 0.0)
}

/// Recent rates and what the adaptive method has learned about the motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    params: PredictionParams,
    windows_s: [f64; ADAPTIVE_WINDOWS],
    samples: Ring<Stored, HISTORY_CAPACITY>,
    /// Origin of the prefix sums' time `u = (t − origin_s)/W_max`, s; moved to the newest
    /// sample once it is `W_max` old (so that `|u| ≤ 1` where it is used).
    origin_s: f64,
    /// `1/W_max`, 1/s.
    prefix_scale: f64,
    /// First sample (sequence number) counted in the prefix sums.
    prefix_start: u64,
    /// Prefix sums of the newest sample dropped from the full history (zero if none was
    /// dropped since `prefix_start`).
    dropped_prefix: QuadraticSums,
    /// First sample (sequence number) of each expert window at the newest checkpoint.
    window_start: [u64; ADAPTIVE_WINDOWS],
    checkpoints: Ring<Checkpoint, CHECKPOINT_CAPACITY>,
    /// Time from which the next checkpoint is due, s.
    next_checkpoint_s: f64,
    /// Time from which a checkpoint may have reached its score or a learned horizon, s.
    next_event_s: f64,
    /// Exponentially averaged `α·α` and `α(t)·α(t−L)` (rad²/s⁴) and their lag (s).
    accel_power: f64,
    accel_lagged: f64,
    lag_s: f64,
    /// Averaged angular error of each expert at the score horizon, rad.
    scores: [f64; ADAPTIVE_EXPERTS],
    /// Next checkpoint (sequence number) to score.
    next_score_sequence: u64,
    anchors: [LearnedAnchor; ANCHORS],
}

impl Predictor {
    /// A predictor with validated parameters and no history.
    pub fn new(params: PredictionParams) -> Result<Self, Error> {
        params.validate()?;
        let mut scores = [1.0; ADAPTIVE_EXPERTS];
        scores[DEFAULT_EXPERT] = 0.999;
        let anchor = LearnedAnchor {
            normal: Matrix4::zeros(),
            moment: Vector4::zeros(),
            gains: PRIOR_GAINS,
            solved: true,
            next_sequence: 0,
        };
        Ok(Self {
            params,
            windows_s: params.adaptive_windows_s(),
            samples: Ring::new(EMPTY_SAMPLE),
            origin_s: 0.0,
            prefix_scale: 1.0 / params.adaptive_window_max_s,
            prefix_start: 0,
            dropped_prefix: ZERO_SUMS,
            window_start: [0; ADAPTIVE_WINDOWS],
            checkpoints: Ring::new(EMPTY_CHECKPOINT),
            next_checkpoint_s: f64::NEG_INFINITY,
            next_event_s: f64::INFINITY,
            accel_power: 0.0,
            accel_lagged: 0.0,
            lag_s: params.damping_lag_s,
            scores,
            next_score_sequence: 0,
            anchors: [anchor; ANCHORS],
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PredictionParams {
        &self.params
    }

    /// Forgets the sample history (e.g. after a gap or a re-initialisation) but keeps what
    /// the adaptive method learned about the motion (scores, damping, learned gains).
    pub fn reset(&mut self) {
        self.samples.clear();
        self.checkpoints.clear();
        let next = self.checkpoints.pushed;
        for anchor in self.anchors.iter_mut() {
            anchor.next_sequence = next;
        }
        self.next_score_sequence = next;
        self.next_checkpoint_s = f64::NEG_INFINITY;
        self.next_event_s = f64::INFINITY;
    }

    /// Forgets everything: as new.
    pub fn reset_learning(&mut self) {
        if let Ok(fresh) = Self::new(self.params) {
            *self = fresh;
        }
    }

    /// Number of samples in the history.
    pub fn history_len(&self) -> usize {
        self.samples.len
    }

    /// Time of the newest observed sample, s.
    pub fn last_time_s(&self) -> Option<f64> {
        self.samples.newest().map(|s| s.t_s)
    }

    /// Feeds one calibrated sensor-frame rate (rad/s) at time `t_s` (s). Samples with a
    /// non-finite value or a time not after the previous sample are ignored; a gap above
    /// `max_gap_s` clears the history first.
    pub fn observe(&mut self, t_s: f64, rate: &Vector3<f64>) {
        if !t_s.is_finite() || !rate.iter().all(|v| v.is_finite()) {
            return;
        }
        let mut attitude = IDENTITY;
        if let Some(last) = self.samples.newest().map(|s| (s.t_s, s.rate, s.attitude)) {
            let dt = t_s - last.0;
            if dt <= 0.0 {
                return;
            }
            if dt > self.params.max_gap_s {
                self.reset();
            } else {
                // The coning-corrected step of `gyro_integration::rotation_vector`,
                // `(ω₀ + ω₁)Δt/2 + (ω₀Δt × ω₁Δt)/12`; renormalised at checkpoints and every
                // 64 samples.
                let phi = (last.1 + rate) * (0.5 * dt) + last.1.cross(rate) * (dt * dt * (1.0 / 12.0));
                attitude = last.2 * exp_quaternion(&phi);
                if self.samples.pushed % 64 == 0 {
                    attitude = renormalised(attitude);
                }
            }
        }
        self.store(t_s, rate, attitude);

        // The first sample of a history is a checkpoint, then one every `score_interval_s`.
        let tolerance = CHECKPOINT_TOLERANCE * self.params.score_interval_s;
        if self.checkpoints.len == 0 || t_s >= self.next_checkpoint_s - tolerance {
            attitude = renormalised(attitude);
            if let Some(newest) = self.samples.get_mut(self.samples.pushed - 1) {
                newest.attitude = attitude;
            }
            self.checkpoint(t_s, attitude);
        }
        if t_s >= self.next_event_s {
            self.score_experts(t_s, &attitude);
            self.learn(t_s, &attitude);
            self.update_next_event();
        }
    }

    /// Sets `next_event_s` from the oldest checkpoints waiting to be scored and learned from
    /// (a little early: the exact test is made then).
    fn update_next_event(&mut self) {
        let oldest = self.checkpoints.oldest_sequence();
        let mut next = f64::INFINITY;
        if let Some(c) = self.checkpoints.get(self.next_score_sequence.max(oldest)) {
            next = c.t_s + self.params.score_horizon_s;
        }
        for (anchor, &anchor_s) in self.anchors.iter().zip(&LEARNED_HORIZONS_S) {
            if let Some(c) = self.checkpoints.get(anchor.next_sequence.max(oldest)) {
                next = next.min(c.t_s + anchor_s);
            }
        }
        self.next_event_s = next - 1e-12 * (1.0 + next.abs());
    }

    /// Stores a sample with its prefix sums (moving their origin when due).
    fn store(&mut self, t_s: f64, rate: &Vector3<f64>, attitude: Quaternion<f64>) {
        let longest = self.windows_s[LONG_WINDOW];
        if self.samples.len == HISTORY_CAPACITY {
            let dropped = self.samples.oldest_sequence();
            self.dropped_prefix = match self.samples.get(dropped) {
                Some(s) if dropped >= self.prefix_start => s.prefix,
                _ => ZERO_SUMS,
            };
        }
        let (rebase, prefix) = match self.samples.newest() {
            Some(newest) if t_s - self.origin_s <= longest => {
                (false, newest.prefix.plus((t_s - self.origin_s) * self.prefix_scale, rate))
            }
            _ => (true, ZERO_SUMS),
        };
        self.samples.push(Stored { t_s, rate: *rate, attitude, prefix });
        if rebase {
            self.rebase_prefix(t_s);
        }
    }

    /// Recomputes the prefix sums with the origin at `t_s` (the newest sample), from the
    /// first sample of the longest window on: no window reaches further back until the
    /// next rebase.
    fn rebase_prefix(&mut self, t_s: f64) {
        let longest = self.windows_s[LONG_WINDOW];
        let newest = self.samples.pushed - 1;
        let mut start = self.samples.oldest_sequence();
        while start < newest && self.samples.get(start).is_some_and(|s| t_s - s.t_s >= longest) {
            start += 1;
        }
        self.origin_s = t_s;
        self.prefix_start = start;
        self.dropped_prefix = ZERO_SUMS;
        let mut sums = ZERO_SUMS;
        for sequence in start..=newest {
            if let Some(sample) = self.samples.get_mut(sequence) {
                sums = sums.plus((sample.t_s - t_s) * self.prefix_scale, &sample.rate);
                sample.prefix = sums;
            }
        }
    }

    /// The window experts' fits at the newest sample from the prefix sums, with each
    /// window's first sample searched from `starts` on (and updated).
    fn expert_fits(&self, starts: &mut [u64; ADAPTIVE_WINDOWS]) -> ExpertFits {
        let mut out = EMPTY_CHECKPOINT.experts;
        let Some(newest) = self.samples.newest() else { return out };
        let t_now = newest.t_s;
        let newest_sequence = self.samples.pushed - 1;
        let lowest = self.prefix_start.max(self.samples.oldest_sequence());
        let scale = self.windows_s[LONG_WINDOW];
        let shift = -(t_now - self.origin_s) * self.prefix_scale;
        for (k, (fit, start)) in out.iter_mut().zip(starts.iter_mut()).enumerate() {
            let window = self.windows_s[k];
            let mut first = (*start).max(lowest);
            while first < newest_sequence && self.samples.get(first).is_some_and(|s| t_now - s.t_s >= window) {
                first += 1;
            }
            *start = first;
            let before = if first <= self.prefix_start {
                ZERO_SUMS
            } else {
                self.samples.get(first - 1).map_or(self.dropped_prefix, |s| s.prefix)
            };
            *fit = newest.prefix.minus(&before).shifted(shift).solve(scale);
        }
        out
    }

    fn rate_samples(&self) -> impl Iterator<Item = (f64, &Vector3<f64>)> + '_ {
        self.samples.iter().map(|s| (s.t_s, &s.rate))
    }

    /// Records the experts' fits and the damping at the newest sample, the starting point of
    /// predictions scored and learned from later.
    fn checkpoint(&mut self, t_s: f64, attitude: Quaternion<f64>) {
        let mut starts = self.window_start;
        let experts = self.expert_fits(&mut starts);
        self.window_start = starts;
        if let Some(previous_s) = self.checkpoints.newest().map(|c| c.t_s) {
            self.update_damping(t_s - previous_s, t_s, &experts[SHORT_WINDOW].1);
        }
        let damping_s = self.damping_s();
        self.checkpoints.push(Checkpoint { t_s, attitude, experts, damping_s });
        self.update_next_event();
        // Keep to the schedule (its rate does not depend on the sample rate), but never
        // let it fall behind the samples.
        let interval = self.params.score_interval_s;
        let due = self.next_checkpoint_s + interval;
        self.next_checkpoint_s = if due > t_s { due } else { t_s + interval };
    }

    /// Updates the autocorrelation moments of the short-window acceleration, `dt` after the
    /// previous checkpoint.
    fn update_damping(&mut self, dt: f64, t_s: f64, acceleration: &Vector3<f64>) {
        // The newest checkpoint at least `damping_lag_s` old.
        let lag_s = self.params.damping_lag_s;
        let Some(lagged) = self.checkpoints.iter().find(|c| t_s - c.t_s >= lag_s) else {
            return;
        };
        let lag = t_s - lagged.t_s;
        let lagged_product = acceleration.dot(&lagged.experts[SHORT_WINDOW].1);
        let gain = average_gain(dt, self.params.damping_time_constant_s);
        self.accel_power += gain * (acceleration.norm_squared() - self.accel_power);
        self.accel_lagged += gain * (lagged_product - self.accel_lagged);
        self.lag_s += gain * (lag - self.lag_s);
    }

    /// The current damping time of the adaptive method, s.
    pub fn damping_s(&self) -> f64 {
        let p = &self.params;
        let floor = p.damping_accel_floor_rad_s2 * p.damping_accel_floor_rad_s2;
        let prior = math::exp(-self.lag_s / p.damping_prior_s);
        let denominator = self.accel_power + floor;
        let rho = if denominator > 0.0 { (self.accel_lagged + floor * prior) / denominator } else { prior };
        // T = −L/ln ρ within [min, max]: ρ ≤ 0 (or NaN) gives the shortest, ρ ≥ 1 the longest.
        if rho.is_nan() || rho <= 0.0 {
            return p.damping_min_s;
        }
        let log_rho = math::ln(rho);
        if log_rho >= 0.0 {
            return p.damping_max_s;
        }
        (-self.lag_s / log_rho).clamp(p.damping_min_s, p.damping_max_s)
    }

    /// The time a learning or scoring pair from checkpoint `sequence` stands for: the time
    /// to the next checkpoint (the schedule's interval while there is none yet).
    fn checkpoint_spacing(&self, sequence: u64, t_s: f64) -> f64 {
        self.checkpoints.get(sequence + 1).map_or(self.params.score_interval_s, |next| next.t_s - t_s)
    }

    /// Scores every expert on the checkpoints' predictions that have now reached the score
    /// horizon (`t_s`, `attitude`: the newest sample).
    fn score_experts(&mut self, t_s: f64, attitude: &Quaternion<f64>) {
        self.next_score_sequence = self.next_score_sequence.max(self.checkpoints.oldest_sequence());
        loop {
            let sequence = self.next_score_sequence;
            let Some(entry) = self.checkpoints.get(sequence) else { break };
            let horizon = t_s - entry.t_s;
            if horizon < self.params.score_horizon_s {
                break;
            }
            let gains = self.solved_learned_gains(horizon);
            let Some(entry) = self.checkpoints.get(sequence) else { break };
            let realised = entry.attitude.conjugate() * attitude;
            let spacing = self.checkpoint_spacing(sequence, entry.t_s);
            let gain = average_gain(spacing, self.params.score_time_constant_s);
            let big_g = damped_big_g(horizon, Some(entry.damping_s));
            for (k, score) in self.scores.iter_mut().enumerate() {
                let estimate = expert_profile(&entry.experts, entry.damping_s, k, &gains);
                let predicted = exp_quaternion(&estimate.rotation_vector_approx_with(horizon, big_g));
                let error = rotation_angle(&(predicted.conjugate() * realised));
                *score += gain * (error - *score);
            }
            self.next_score_sequence = sequence + 1;
        }
    }

    /// Learns the gains of the learned expert at each anchor horizon from the checkpoints
    /// that have now reached it (`t_s`, `attitude`: the newest sample).
    fn learn(&mut self, t_s: f64, attitude: &Quaternion<f64>) {
        let oldest = self.checkpoints.oldest_sequence();
        for (anchor, &anchor_s) in self.anchors.iter_mut().zip(&LEARNED_HORIZONS_S) {
            anchor.next_sequence = anchor.next_sequence.max(oldest);
            while let Some(entry) = self.checkpoints.get(anchor.next_sequence) {
                let horizon = t_s - entry.t_s;
                if horizon < anchor_s {
                    break;
                }
                // Each learning pair stands for the time to the next checkpoint.
                let spacing = self
                    .checkpoints
                    .get(anchor.next_sequence + 1)
                    .map_or(self.params.score_interval_s, |next| next.t_s - entry.t_s);
                let gain = average_gain(spacing, self.params.learn_time_constant_s);
                let realised = UnitQuaternion::new_unchecked(entry.attitude.conjugate() * attitude);
                let realised = gyro_integration::log(&realised);
                let (rate_s, accel_s) = entry.experts[SHORT_WINDOW];
                let (rate_l, accel_l) = entry.experts[LONG_WINDOW];
                let big_g = damped_big_g(horizon, Some(entry.damping_s));
                let short_rotation = rate_s * horizon;
                let short_acceleration = accel_s * big_g;
                // Remove the leading coning term: the gains model the first-order part.
                let target = realised - short_rotation.cross(&short_acceleration) / 6.0;
                // Rows: axes; columns: the features (ω_s h, α_s G, ω_l h, α_l G).
                let x = Matrix3x4::from_columns(&[short_rotation, short_acceleration, rate_l * horizon, accel_l * big_g]);
                let normal = x.tr_mul(&x);
                let moment = x.tr_mul(&target);
                anchor.normal += (normal - anchor.normal) * gain;
                anchor.moment += (moment - anchor.moment) * gain;
                anchor.solved = false;
                anchor.next_sequence += 1;
            }
        }
    }

    /// Solves (and keeps) the gains of the anchors that horizon `h` needs, then returns the
    /// interpolated gains.
    fn solved_learned_gains(&mut self, horizon_s: f64) -> Vector4<f64> {
        let (a, b, _) = anchor_bracket(horizon_s);
        for m in [a, b] {
            let anchor = &mut self.anchors[m];
            if !anchor.solved {
                anchor.gains = solve_gains(&anchor.normal, &anchor.moment, self.params.learn_ridge);
                anchor.solved = true;
            }
        }
        self.learned_gains(horizon_s)
    }

    /// The learned gains for horizon `h`: interpolated between anchors, held beyond.
    fn learned_gains(&self, horizon_s: f64) -> Vector4<f64> {
        let ridge = self.params.learn_ridge;
        match anchor_bracket(horizon_s) {
            (a, b, f) if a != b => self.anchors[a].gains(ridge) * (1.0 - f) + self.anchors[b].gains(ridge) * f,
            (a, _, _) => self.anchors[a].gains(ridge),
        }
    }

    /// The window experts' fits at the newest sample (zero before any sample).
    fn current_experts(&self) -> ExpertFits {
        let mut starts = self.window_start;
        self.expert_fits(&mut starts)
    }

    /// The `ConstantRate`/`ConstantAcceleration` fit (rate, acceleration) at the newest
    /// sample (zero before any sample).
    fn main_fit(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self.last_time_s() {
            Some(t_s) => {
                let [fit] = fit_nested(self.rate_samples(), t_s, &[self.params.window_s], self.params.order);
                fit
            }
            None => (Vector3::zeros(), Vector3::zeros()),
        }
    }

    /// The adaptive method's profile now: the best expert's, or the score-weighted blend.
    fn adaptive_estimate(&self, horizon_s: f64) -> MotionEstimate {
        let experts = self.current_experts();
        // The damping moments change at checkpoints only: the newest one has it.
        let damping_s = self.checkpoints.newest().map_or_else(|| self.damping_s(), |c| c.damping_s);
        let gains = self.learned_gains(horizon_s);
        let best = self.selected_expert();
        let power = self.params.selection_power;
        if power == f64::INFINITY {
            return expert_profile(&experts, damping_s, best, &gains);
        }
        // Weights relative to the best score, so that the powers cannot overflow.
        let mut blend = MotionEstimate { damping_s: Some(damping_s), ..MotionEstimate::default() };
        let mut total = 0.0;
        for k in 0..ADAPTIVE_EXPERTS {
            let ratio = self.scores[best] / self.scores[k].max(f64::MIN_POSITIVE);
            let weight = if ratio > 0.0 { positive_power(ratio, power) } else { 0.0 };
            if weight.is_nan() || weight <= 0.0 {
                continue;
            }
            let estimate = expert_profile(&experts, damping_s, k, &gains);
            blend.rate += estimate.rate * weight;
            blend.acceleration += estimate.acceleration * weight;
            total += weight;
        }
        if total > 0.0 {
            blend.rate /= total;
            blend.acceleration /= total;
            blend
        } else {
            expert_profile(&experts, damping_s, best, &gains)
        }
    }

    /// Index of the adaptive expert that predicts now: `0 … ADAPTIVE_WINDOWS − 1` are the
    /// window experts (shortest first), `ADAPTIVE_WINDOWS` the learned one.
    pub fn selected_expert(&self) -> usize {
        let mut best = DEFAULT_EXPERT;
        for k in 0..ADAPTIVE_EXPERTS {
            if self.scores[k] < self.scores[best] {
                best = k;
            }
        }
        best
    }

    /// The experts' averaged errors at the score horizon, rad (see [`Self::selected_expert`]).
    pub fn expert_scores_rad(&self) -> [f64; ADAPTIVE_EXPERTS] {
        self.scores
    }

    /// The learned expert's gains at each of [`LEARNED_HORIZONS_S`].
    pub fn learned_gains_at_anchors(&self) -> [[f64; FEATURES]; ANCHORS] {
        let mut out = [[0.0; FEATURES]; ANCHORS];
        for (o, a) in out.iter_mut().zip(&self.anchors) {
            let g = a.gains(self.params.learn_ridge);
            *o = [g[0], g[1], g[2], g[3]];
        }
        out
    }

    /// The rate profile `method` assumes now for a horizon of `horizon_s` (the learned
    /// expert's gains depend on the horizon); `None` before the first sample. The fits are
    /// made here, from the stored samples.
    pub fn estimate(&self, method: PredictionMethod, horizon_s: f64) -> Option<MotionEstimate> {
        if self.samples.len == 0 {
            return None;
        }
        Some(match method {
            PredictionMethod::None => MotionEstimate::default(),
            PredictionMethod::ConstantRate => {
                let (rate, _) = self.main_fit();
                MotionEstimate { rate, acceleration: Vector3::zeros(), damping_s: None }
            }
            PredictionMethod::ConstantAcceleration => {
                let (rate, acceleration) = self.main_fit();
                MotionEstimate { rate, acceleration, damping_s: None }
            }
            PredictionMethod::Adaptive => self.adaptive_estimate(horizon_s),
        })
    }

    /// Predicts with the configured method (see [`Self::predict_with`]).
    pub fn predict(&self, world_from_sensor: &UnitQuaternion<f64>, horizon_s: f64) -> Result<Prediction, Error> {
        self.predict_with(self.params.method, world_from_sensor, horizon_s)
    }

    /// The orientation `horizon_s` seconds after the newest sample, from the orientation
    /// `world_from_sensor` at that sample, by `method`. A negative or non-finite horizon
    /// is an error; above [`LONG_HORIZON_S`] the result is flagged. Always a unit
    /// quaternion; before any sample it is `world_from_sensor`.
    pub fn predict_with(
        &self,
        method: PredictionMethod,
        world_from_sensor: &UnitQuaternion<f64>,
        horizon_s: f64,
    ) -> Result<Prediction, Error> {
        if !(horizon_s.is_finite() && horizon_s >= 0.0) {
            return Err(Error::InvalidParameter { field: "horizon_s", reason: "must be finite and >= 0" });
        }
        let long_horizon = horizon_s > LONG_HORIZON_S;
        let mut predicted = *world_from_sensor;
        if method != PredictionMethod::None {
            if let Some(estimate) = self.estimate(method, horizon_s) {
                let horizon = horizon_s * self.slow_rate_factor(&estimate.rate);
                if horizon > 0.0 {
                    let delta = integrate_rate_profile(&estimate, horizon);
                    let q = UnitQuaternion::new_normalize(world_from_sensor.into_inner() * delta.into_inner());
                    if q.coords.iter().all(|v| v.is_finite()) {
                        predicted = q;
                    }
                }
            }
        }
        Ok(Prediction { world_from_sensor: predicted, horizon_s, long_horizon })
    }

    /// The horizon factor `s(|ω|/slow_rate_rad_s)` (1 when the ramp is off).
    fn slow_rate_factor(&self, rate: &Vector3<f64>) -> f64 {
        let slow = self.params.slow_rate_rad_s;
        if slow <= 0.0 {
            return 1.0;
        }
        let x = rate.norm() / slow;
        if x >= 1.0 {
            1.0
        } else {
            x * x * (3.0 - 2.0 * x)
        }
    }
}

/// `x^p` for `x > 0`: by repeated squaring when `p` is a whole number up to 64 (as the
/// default `selection_power`), else `exp(p ln x)`.
fn positive_power(x: f64, p: f64) -> f64 {
    if (1.0..=64.0).contains(&p) && p == (p as u32) as f64 {
        let mut n = p as u32;
        let mut base = x;
        let mut out = 1.0;
        while n > 0 {
            if n & 1 == 1 {
                out *= base;
            }
            base *= base;
            n >>= 1;
        }
        out
    } else {
        math::exp(p * math::ln(x))
    }
}

/// The profile of adaptive expert `k` from the window fits `experts` and the damping time:
/// a window's fit, or for `k = ADAPTIVE_WINDOWS` the learned combination with `gains`.
fn expert_profile(experts: &ExpertFits, damping_s: f64, k: usize, gains: &Vector4<f64>) -> MotionEstimate {
    let damping_s = Some(damping_s);
    if k < ADAPTIVE_WINDOWS {
        let (rate, acceleration) = experts[k];
        return MotionEstimate { rate, acceleration, damping_s };
    }
    let c = gains;
    let (rate_s, accel_s) = experts[SHORT_WINDOW];
    let (rate_l, accel_l) = experts[LONG_WINDOW];
    MotionEstimate { rate: rate_s * c[0] + rate_l * c[2], acceleration: accel_s * c[1] + accel_l * c[3], damping_s }
}

/// Ridge-regularised least squares `(R + μI) c = r + μ c₀`, `μ = ridge · tr(R)/4`, by an
/// LDLᵀ factorisation (the matrix is symmetric positive definite); the prior `c₀` when it
/// fails.
fn solve_gains(normal: &Matrix4<f64>, moment: &Vector4<f64>, ridge: f64) -> Vector4<f64> {
    const N: usize = FEATURES;
    let mu = ridge * normal.trace() / N as f64 + 1e-30;
    let mut a = [[0.0; N]; N];
    let mut b = [0.0; N];
    for i in 0..N {
        for j in 0..N {
            a[i][j] = normal[(i, j)];
        }
        a[i][i] += mu;
        b[i] = moment[i] + PRIOR_GAINS[i] * mu;
    }
    // a = L D Lᵀ in place: a[i][j] (j < i) holds L, a[j][j] holds D.
    for j in 0..N {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k] * a[k][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return PRIOR_GAINS;
        }
        a[j][j] = d;
        for i in j + 1..N {
            let mut l = a[i][j];
            for k in 0..j {
                l -= a[i][k] * a[j][k] * a[k][k];
            }
            a[i][j] = l / d;
        }
    }
    for i in 0..N {
        for k in 0..i {
            b[i] -= a[i][k] * b[k];
        }
    }
    for i in (0..N).rev() {
        b[i] /= a[i][i];
        for k in i + 1..N {
            b[i] -= a[k][i] * b[k];
        }
    }
    let c = Vector4::new(b[0], b[1], b[2], b[3]);
    if c.iter().all(|v| v.is_finite()) {
        c
    } else {
        PRIOR_GAINS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXACT: f64 = 1e-9;

    fn feed(predictor: &mut Predictor, rate_hz: f64, seconds: f64, rate: impl Fn(f64) -> Vector3<f64>) {
        let n = (seconds * rate_hz) as usize;
        for i in 0..n {
            let t = i as f64 / rate_hz;
            predictor.observe(t, &rate(t));
        }
    }

    #[test]
    fn the_fit_is_exact_for_a_polynomial_at_variable_rate() {
        // ω = a + b t + c t² is reproduced exactly by the order-2 fit at any sample times.
        let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
        let mut t = 0.0;
        let omega = |t: f64| Vector3::new(0.3 + 2.0 * t - 4.0 * t * t, -1.0 + 0.5 * t, 0.2 * t * t);
        for i in 0..200 {
            t += 0.0005 + 0.0015 * ((i * 7919) % 13) as f64 / 13.0;
            predictor.observe(t, &omega(t));
        }
        let (value, slope) = predictor.main_fit();
        let expected_slope = Vector3::new(2.0 - 8.0 * t, 0.5, 0.4 * t);
        assert!((value - omega(t)).norm() < EXACT);
        assert!((slope - expected_slope).norm() < 1e-7);
    }

    #[test]
    fn damped_functions_meet_their_series() {
        for &t in &[1e-6, 1e-3, 0.05, 10.0] {
            for &tau in &[1e-5, 0.01, 0.1] {
                let g = damped_g(tau, Some(t));
                let big_g = damped_big_g(tau, Some(t));
                let x = tau / t;
                let g_exact = t * -libm::expm1(-x);
                let big_g_exact = t * (tau + t * libm::expm1(-x));
                assert!((g - g_exact).abs() <= 1e-12 * tau, "g {t} {tau}");
                assert!((big_g - big_g_exact).abs() <= 1e-9 * tau * tau, "G {t} {tau}");
            }
        }
    }

    #[test]
    fn without_samples_the_prediction_is_the_current_orientation() {
        let predictor = Predictor::new(PredictionParams::default()).unwrap();
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
        for method in PredictionMethod::ALL {
            let p = predictor.predict_with(method, &q, 0.05).unwrap();
            assert_eq!(p.world_from_sensor, q);
        }
    }

    #[test]
    fn a_constant_rate_is_predicted_exactly_by_every_moving_method() {
        let rate = Vector3::new(1.0, -2.0, 0.5);
        let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
        feed(&mut predictor, 1000.0, 3.0, |_| rate);
        let q = UnitQuaternion::identity();
        let expected = UnitQuaternion::from_scaled_axis(rate * 0.04);
        for method in [PredictionMethod::ConstantRate, PredictionMethod::ConstantAcceleration, PredictionMethod::Adaptive] {
            let p = predictor.predict_with(method, &q, 0.04).unwrap();
            assert!(p.world_from_sensor.angle_to(&expected) < 1e-7, "{method:?}");
        }
    }

    #[test]
    fn names_round_trip() {
        for method in PredictionMethod::ALL {
            assert_eq!(PredictionMethod::from_name(method.name()), Some(method));
        }
        assert_eq!(PredictionMethod::from_name("kalman"), None);
    }

    /// A deterministic pseudo-random number in [−1, 1).
    fn noise(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    #[test]
    fn the_running_sum_fits_match_the_direct_fits() {
        // Jittered sampling at 285 Hz, 1000 Hz and 4000 Hz (where the longest window is
        // truncated to the history), with noise, a gap, and times far from zero: the
        // experts' fits from the prefix sums agree with the direct least-squares fits to
        // rounding.
        for (rate_hz, start_s) in [(285.7, 0.0), (1000.0, 1e4), (4000.0, 3.0)] {
            let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
            let mut state = 7u64;
            let mut t = start_s;
            let mut worst = (0.0f64, 0.0f64);
            for i in 0..6000 {
                t += (1.0 + 0.3 * noise(&mut state)) / rate_hz + if i == 3000 { 0.5 } else { 0.0 };
                let s = (7.0 * t).sin();
                let rate = Vector3::new(8.0 * s, -3.0 * (5.0 * t).cos(), 2.0 * s * s) + Vector3::new(0.05, -0.02, 0.03) * noise(&mut state);
                predictor.observe(t, &rate);
                if i % 7 != 0 {
                    continue;
                }
                let fast = predictor.current_experts();
                let direct = fit_nested(predictor.rate_samples(), t, &predictor.windows_s, 2);
                for ((value, slope), (value_d, slope_d)) in fast.iter().zip(&direct) {
                    worst.0 = worst.0.max((value - value_d).norm() / (1.0 + value_d.norm()));
                    worst.1 = worst.1.max((slope - slope_d).norm() / (1.0 + slope_d.norm()));
                }
            }
            // Rounding of the prefix-sum differences, largest for the shortest window (a
            // few samples): ~1e-10 of the rate and ~1e-8 of the acceleration.
            assert!(worst.0 < 1e-9 && worst.1 < 2e-7, "{rate_hz} Hz: {worst:?}");
        }
    }

    #[test]
    fn checkpoints_keep_their_interval_at_any_sample_rate() {
        for rate_hz in [285.7, 1000.0, 2000.0] {
            let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
            feed(&mut predictor, rate_hz, 2.0, |t| Vector3::new(t.sin(), 0.0, 1.0));
            let expected = 2.0 / predictor.params.score_interval_s;
            let taken = predictor.checkpoints.pushed as f64;
            assert!((taken - expected).abs() <= 1.0, "{rate_hz} Hz: {taken} checkpoints");
        }
        // 0: every sample.
        let params = PredictionParams { score_interval_s: 0.0, ..PredictionParams::default() };
        let mut predictor = Predictor::new(params).unwrap();
        feed(&mut predictor, 1000.0, 0.5, |_| Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(predictor.checkpoints.pushed, 500);
    }

    #[test]
    fn the_score_interval_is_validated() {
        for bad in [-0.001, f64::NAN, f64::INFINITY] {
            match Predictor::new(PredictionParams { score_interval_s: bad, ..PredictionParams::default() }) {
                Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, "prediction.score_interval_s"),
                other => panic!("{bad}: {other:?}"),
            }
        }
        assert!(PredictionParams { score_interval_s: 0.0, ..PredictionParams::default() }.validate().is_ok());
    }

    #[test]
    fn the_series_helpers_meet_the_functions() {
        for &x in &[0.0, 1e-9, 1e-4, 0.003, 0.0099, 0.01, 0.1, 0.2499, 0.25, 1.0] {
            let phi = Vector3::new(0.6, -0.48, 0.64) * x;
            let q = exp_quaternion(&phi);
            let reference = UnitQuaternion::from_scaled_axis(phi);
            assert!((q - reference.into_inner()).norm() < 4e-16, "exp {x}");
            let angle = rotation_angle(&q);
            assert!((angle - x).abs() <= 1e-15 * (1.0 + x), "angle {x}: {angle}");
        }
        for &dt in &[0.0, 1e-5, 0.001, 0.005, 0.0249, 0.025, 0.1] {
            let tau = 0.5;
            let exact = -libm::expm1(-dt / tau);
            assert!((average_gain(dt, tau) - exact).abs() <= 2e-16 * exact, "gain {dt}");
        }
    }
}
