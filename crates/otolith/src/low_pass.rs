//! The second-order Butterworth low-pass used to average in the almost-inertial frame
//! ([`crate::tilt`]) and, with the same delay, by the motion bias estimate
//! ([`crate::motion_bias`]).
//!
//! Model: cutoff `ω_c = √2/τ` rad/s for a time constant τ (s), so that the delay at low
//! frequencies is τ; bilinear transform pre-warped at the cutoff, so the filter is the same
//! at any rate. During the first τ seconds the output is the running mean of the input
//! instead (held as the filter's steady state), so it settles from the first sample.
//! Direct form I, `y = b₀(x + x₂) + b₁x₁ − a₁y₁ − a₂y₂` (`b₂ = b₀`) over the last two inputs
//! and outputs: its state does not depend on the coefficients, so when Δt changes (a
//! caller that steps at a new rate) the filter goes on without a transient.

use crate::math;
use core::ops::{Add, Mul, Sub};

/// Coefficients of the second-order Butterworth low-pass for one Δt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPassCoefficients {
    /// The Δt they were computed for, s.
    pub dt_s: f64,
    /// `b₀ (= b₂)`, `b₁`, `a₁`, `a₂`.
    pub b0: f64,
    /// See `b0`.
    pub b1: f64,
    /// See `b0`.
    pub a1: f64,
    /// See `b0`.
    pub a2: f64,
}

impl LowPassCoefficients {
    /// Butterworth, cutoff `ω_c = √2/τ`, bilinear transform pre-warped at the cutoff:
    /// `K = tan(ω_c Δt/2)`, `b₀ = K²/D`, `b₁ = 2b₀`, `a₁ = 2(K² − 1)/D`,
    /// `a₂ = (1 − √2K + K²)/D`, `D = 1 + √2K + K²`.
    pub fn new(time_constant_s: f64, dt_s: f64) -> Self {
        let sqrt2 = core::f64::consts::SQRT_2;
        // Below Nyquist whatever τ and Δt (ω_c Δt/2 < π/2).
        let half_angle = (sqrt2 / time_constant_s * dt_s * 0.5).min(1.5);
        let k = math::tan(half_angle);
        let k2 = k * k;
        let d = 1.0 + sqrt2 * k + k2;
        let b0 = k2 / d;
        Self { dt_s, b0, b1: 2.0 * b0, a1: 2.0 * (k2 - 1.0) / d, a2: (1.0 - sqrt2 * k + k2) / d }
    }

    /// These coefficients if they were made for `dt_s` (within 1 %), else new ones.
    #[inline]
    pub fn for_dt(current: Option<Self>, time_constant_s: f64, dt_s: f64) -> Self {
        match current {
            Some(c) if (dt_s - c.dt_s).abs() <= 0.01 * c.dt_s => c,
            _ => Self::new(time_constant_s, dt_s),
        }
    }
}

/// One low-passed signal (a vector or a matrix): its output and filter state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass<T> {
    /// The output `y₁` (`None` before the first sample).
    pub output: Option<T>,
    /// The inputs `x₁`, `x₂` and the output `y₂` before it.
    pub history: [T; 3],
    /// Seconds of input averaged (drives the running mean at the start).
    pub averaged_s: f64,
}

impl<T> LowPass<T>
where
    T: Copy + Add<Output = T> + Sub<Output = T> + Mul<f64, Output = T>,
{
    /// An empty filter; `zero` is the signal's zero.
    pub fn new(zero: T) -> Self {
        Self { output: None, history: [zero; 3], averaged_s: 0.0 }
    }

    /// Feeds one sample `x` over `dt_s` with time constant `time_constant_s` (whose
    /// coefficients for this Δt are `c`); returns the output.
    #[inline]
    pub fn update(&mut self, c: &LowPassCoefficients, time_constant_s: f64, x: T, dt_s: f64) -> T {
        let Some(previous) = self.output else {
            self.averaged_s = dt_s;
            self.hold(x);
            return *self.output.insert(x);
        };
        self.averaged_s += dt_s;
        if self.averaged_s <= time_constant_s {
            // The start: the running mean, held as the filter's steady state.
            let mean = previous + (x - previous) * (dt_s / self.averaged_s);
            self.hold(mean);
            return *self.output.insert(mean);
        }
        let [x1, x2, y2] = self.history;
        let y = (x + x2) * c.b0 + x1 * c.b1 - previous * c.a1 - y2 * c.a2;
        self.history = [x, x1, previous];
        *self.output.insert(y)
    }

    /// Sets the filter to the steady state of a constant input `value` (whatever the
    /// coefficients: the DC gain is 1).
    fn hold(&mut self, value: T) {
        self.history = [value; 3];
    }
}
