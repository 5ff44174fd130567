//! Parameters of predictive tracking (paper sec. VII): the method and its horizon, window
//! and adaptive settings. Times in s, rates in rad/s; model and symbols in [`super`].

use super::adaptive::ADAPTIVE_WINDOWS;
use super::fit::MAX_ORDER;
use crate::error::{require_non_negative, require_positive};
use crate::serde_forms::{named_serde, Named};
use crate::{math, Error};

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
    /// `"adaptive"`): the one name table, used by serde and every binding.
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
        <Self as Named>::from_name(name)
    }
}

impl Named for PredictionMethod {
    const WHAT: &'static str = "prediction method";
    const ALL: &'static [Self] = &Self::ALL;
    fn name(self) -> &'static str {
        self.name()
    }
}

named_serde!(PredictionMethod);

/// Parameters of the predictor. Times in s, rates in rad/s, accelerations in rad/s².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictionParams {
    /// Method used by [`Predictor::predict`](super::Predictor::predict). Default [`PredictionMethod::Adaptive`].
    pub method: PredictionMethod,
    /// Savitzky–Golay window of `ConstantRate` and `ConstantAcceleration`, s. Default 0.02.
    pub window_s: f64,
    /// Polynomial order of that fit, 0…3 (`ConstantAcceleration` needs ≥ 1 for a non-zero
    /// acceleration). Default 2.
    pub order: usize,
    /// Below this rate the horizon is shortened by a smooth ramp, rad/s; 0 turns it off.
    /// Default 0.1 (≈ 6 °/s): it keeps the prediction's jitter at that of no prediction
    /// while the head is still (see the module documentation of `prediction`).
    pub slow_rate_rad_s: f64,
    /// A gap between samples longer than this clears the history, s. Default 0.1.
    pub max_gap_s: f64,
    /// Shortest window of the adaptive method's experts, s. Default 0.008.
    pub adaptive_window_min_s: f64,
    /// Longest window of the adaptive method's experts, s (≥ the shortest). Default 0.07.
    pub adaptive_window_max_s: f64,
    /// Disagreement ratio `k` of the adaptive method (dimensionless): where the shortest and
    /// longest windows' rotations over the horizon differ by `d`, the profile's acceleration
    /// is shrunk by `1/(1 + (d/(k d̄))⁴)`, `d̄` the RMS of `d` over the recent motion (a kink
    /// in the rate, which no quadratic extrapolates, disagrees far more than this motion
    /// usually does; see the module documentation of `adaptive`); `f64::INFINITY` turns it
    /// off. Default 4 (chosen by leave-one-trial-out cross-validation on the BROAD rotation
    /// trials).
    pub adaptive_disagreement_ratio: f64,
    /// Horizon at which the experts are scored, s. Default 0.02.
    pub score_horizon_s: f64,
    /// Time constant of the experts' error averages, s. Default 0.15 (chosen with
    /// `selection_power` and `learn_ridge` by leave-one-trial-out cross-validation over the
    /// BROAD rotation trials, see the module documentation of `adaptive`).
    pub score_time_constant_s: f64,
    /// Interval between the adaptive method's checkpoints, s (finite, ≥ 0): the experts'
    /// fits and the damping estimate are updated, and the predictions that are scored and
    /// learned from are made, at samples this far apart instead of at every sample (see
    /// the module documentation), which keeps [`Predictor::observe`](super::Predictor::observe) cheap; 0 makes every
    /// sample a checkpoint (the costliest). Default 0.02: a checkpoint costs about 0.6 µs,
    /// so about 30 ns per sample at 1000 Hz; 0.01 is 0.5 % more accurate on BROAD.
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
    /// (dimensionless, ≥ 0). Default 0.01.
    pub learn_ridge: f64,
    /// How sharply the experts are selected: the profile is the average of the experts'
    /// profiles weighted by `score^−p`; `f64::INFINITY` takes the best expert alone.
    /// Default 4.
    pub selection_power: f64,
}

impl Default for PredictionParams {
    fn default() -> Self {
        Self {
            method: PredictionMethod::default(),
            window_s: 0.02,
            order: 2,
            slow_rate_rad_s: 0.1,
            max_gap_s: 0.1,
            adaptive_window_min_s: 0.008,
            adaptive_window_max_s: 0.07,
            adaptive_disagreement_ratio: 4.0,
            score_horizon_s: 0.02,
            score_time_constant_s: 0.15,
            score_interval_s: 0.02,
            damping_lag_s: 0.02,
            damping_time_constant_s: 2.0,
            damping_prior_s: 0.3,
            damping_accel_floor_rad_s2: 8.0,
            damping_min_s: 0.01,
            damping_max_s: 2.0,
            learn_time_constant_s: 5.0,
            learn_ridge: 0.01,
            selection_power: 4.0,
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
        if self.adaptive_disagreement_ratio.is_nan() || self.adaptive_disagreement_ratio <= 0.0 {
            return Err(Error::InvalidParameter {
                field: "prediction.adaptive_disagreement_ratio",
                reason: "must be > 0 (may be infinite)",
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

