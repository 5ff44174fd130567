//! The rate profile a prediction assumes and its exact integration on SO(3) (paper sec. VII,
//! methods 2 and 3, and the damped profile of the adaptive method).
//!
//! `ω(τ) = ω̂ + α̂ g(τ)`, `0 ≤ τ ≤ h`, with `ω̂` the current rate (rad/s, sensor frame),
//! `α̂` the angular acceleration (rad/s²), `g(τ) = τ` (constant acceleration) or
//! `g(τ) = T(1 − e^{−τ/T})` (acceleration decaying with time constant `T`, s); its integral
//! is `ω̂ τ + α̂ G(τ)`, `G(τ) = ∫₀^τ g`. The rotation over the horizon `h` (s) solves
//! `Δ̇ = ½ Δ ⊗ ω(τ)` by coning-corrected sub-steps ([`integrate_rate_profile`]).

use crate::gyro_integration;
use crate::math;
use nalgebra::{UnitQuaternion, Vector3};

/// Largest rotation of one sub-step of [`integrate_rate_profile`], rad.
pub(super) const SUB_STEP_ANGLE_RAD: f64 = 0.02;

/// Most sub-steps of one prediction.
pub(super) const MAX_SUB_STEPS: usize = 256;

/// Below this `τ/T` the damped-profile functions use their series.
pub(super) const DAMPING_SERIES_BELOW: f64 = 1e-4;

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
}

/// `g(τ) = T(1 − e^{−τ/T})` (s), `τ` for `T = None`.
pub(super) fn damped_g(tau: f64, damping_s: Option<f64>) -> f64 {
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
pub(super) fn damped_big_g(tau: f64, damping_s: Option<f64>) -> f64 {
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
pub(super) fn ceil_usize(x: f64) -> usize {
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

