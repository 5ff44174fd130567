//! Smooth scalar time profiles: the velocity profile of a point-to-point move, and the
//! fade-in envelope.
//!
//! **Move profile** ([`MoveProfile`]): the distance `d(τ)` (rad) covered `τ` seconds into a
//! move of peak rate `v` (rad/s). The rate rises from 0 to `v` along a raised cosine of
//! duration `T_r`, `d'(τ) = v/2 · (1 − cos(π τ / T_r))`, cruises at `v` for `T_c`, and falls
//! back symmetrically. The acceleration `d''` is continuous (zero at both ends, peak
//! `π v / (2 T_r)` mid-ramp); the distance is `v (T_r + T_c)`.
//!
//! **Envelope** ([`Envelope`]): the quintic smoother-step `e(x) = 6x⁵ − 15x⁴ + 10x³` with
//! `x = (t − t₀)/T`, from 0 before `t₀` to 1 after `t₀ + T`, with continuous first and
//! second derivatives. Peaks: `|e'| ≤ 1.875/T`, `|e''| ≤ (10/√3)/T²`.

use core::f64::consts::PI;

/// A scalar with its first and second time derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Derivatives {
    /// The value.
    pub value: f64,
    /// First derivative, per second.
    pub rate: f64,
    /// Second derivative, per second².
    pub acceleration: f64,
}

impl Derivatives {
    /// The product `e·g` of two smooth scalars (Leibniz rule up to second order).
    pub fn times(&self, other: &Derivatives) -> Derivatives {
        Derivatives {
            value: self.value * other.value,
            rate: self.rate * other.value + self.value * other.rate,
            acceleration: self.acceleration * other.value
                + 2.0 * self.rate * other.rate
                + self.value * other.acceleration,
        }
    }

    /// The same scalar with its sign flipped.
    pub fn negated(&self) -> Derivatives {
        Derivatives { value: -self.value, rate: -self.rate, acceleration: -self.acceleration }
    }
}

/// Raised-cosine ramps with a cruise: the velocity profile of one head move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveProfile {
    /// Peak (cruise) rate `v`, rad/s.
    pub peak_rate: f64,
    /// Duration `T_r` of each ramp, s.
    pub ramp_s: f64,
    /// Duration `T_c` of the cruise at the peak rate, s.
    pub cruise_s: f64,
}

impl MoveProfile {
    /// The profile that covers `distance` rad at peak rate `peak_rate` rad/s with peak
    /// acceleration `acceleration` rad/s². The acceleration is raised when the ramps alone
    /// would overshoot the distance; callers keep `π v² / (2 a) ≤ distance` to avoid that.
    pub fn new(distance: f64, peak_rate: f64, acceleration: f64) -> Self {
        let needed = PI * peak_rate * peak_rate / (2.0 * distance);
        let acceleration = acceleration.max(needed);
        let ramp_s = PI * peak_rate / (2.0 * acceleration);
        let cruise_s = (distance / peak_rate - ramp_s).max(0.0);
        Self { peak_rate, ramp_s, cruise_s }
    }

    /// Total duration `2 T_r + T_c`, s.
    pub fn duration_s(&self) -> f64 {
        2.0 * self.ramp_s + self.cruise_s
    }

    /// Distance covered by the whole move, rad.
    pub fn distance(&self) -> f64 {
        self.peak_rate * (self.ramp_s + self.cruise_s)
    }

    /// Peak acceleration `π v / (2 T_r)`, rad/s².
    pub fn peak_acceleration(&self) -> f64 {
        PI * self.peak_rate / (2.0 * self.ramp_s)
    }

    /// Distance, rate and acceleration `elapsed_s` into the move (clamped to the move).
    pub fn at(&self, elapsed_s: f64) -> Derivatives {
        let v = self.peak_rate;
        let ramp = self.ramp_s;
        let tau = elapsed_s.clamp(0.0, self.duration_s());
        let ramp_phase = |time: f64| PI * time / ramp;
        if tau <= ramp {
            let phase = ramp_phase(tau);
            Derivatives {
                value: 0.5 * v * (tau - ramp / PI * phase.sin()),
                rate: 0.5 * v * (1.0 - phase.cos()),
                acceleration: 0.5 * v * PI / ramp * phase.sin(),
            }
        } else if tau <= ramp + self.cruise_s {
            Derivatives { value: 0.5 * v * ramp + v * (tau - ramp), rate: v, acceleration: 0.0 }
        } else {
            let remaining = self.duration_s() - tau;
            let phase = ramp_phase(remaining);
            Derivatives {
                value: self.distance() - 0.5 * v * (remaining - ramp / PI * phase.sin()),
                rate: 0.5 * v * (1.0 - phase.cos()),
                acceleration: -0.5 * v * PI / ramp * phase.sin(),
            }
        }
    }
}

/// Quintic smoother-step fade-in from 0 (before `start_s`) to 1 (after `start_s + fade_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Time the fade starts, s.
    pub start_s: f64,
    /// Fade duration `T`, s (> 0).
    pub fade_s: f64,
}

impl Envelope {
    /// Peak of `|e'|` over the fade, per second.
    pub fn max_rate(&self) -> f64 {
        1.875 / self.fade_s
    }

    /// Peak of `|e''|` over the fade, per second².
    pub fn max_acceleration(&self) -> f64 {
        10.0 / 3.0f64.sqrt() / (self.fade_s * self.fade_s)
    }

    /// The envelope and its derivatives at `t_s`.
    pub fn at(&self, t_s: f64) -> Derivatives {
        if t_s <= self.start_s {
            return Derivatives::default();
        }
        let x = (t_s - self.start_s) / self.fade_s;
        if x >= 1.0 {
            return Derivatives { value: 1.0, rate: 0.0, acceleration: 0.0 };
        }
        let x2 = x * x;
        let x3 = x2 * x;
        Derivatives {
            value: x3 * (10.0 + x * (-15.0 + 6.0 * x)),
            rate: 30.0 * x2 * (1.0 - x) * (1.0 - x) / self.fade_s,
            acceleration: 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / (self.fade_s * self.fade_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STEP_S: f64 = 1e-6;
    const DERIVATIVE_TOLERANCE: f64 = 1e-5;

    fn check_derivatives(f: impl Fn(f64) -> Derivatives, t: f64) {
        let before = f(t - STEP_S);
        let now = f(t);
        let after = f(t + STEP_S);
        let rate = (after.value - before.value) / (2.0 * STEP_S);
        let acceleration = (after.rate - before.rate) / (2.0 * STEP_S);
        assert!((rate - now.rate).abs() < DERIVATIVE_TOLERANCE, "rate at {t}");
        assert!((acceleration - now.acceleration).abs() < DERIVATIVE_TOLERANCE, "acceleration at {t}");
    }

    #[test]
    fn move_profile_is_consistent_and_bounded() {
        let profile = MoveProfile::new(2.0, 3.0, 9.0);
        assert!((profile.distance() - 2.0).abs() < 1e-12);
        assert!((profile.peak_acceleration() - 9.0).abs() < 1e-12);
        let end = profile.at(profile.duration_s());
        assert!((end.value - 2.0).abs() < 1e-12 && end.rate.abs() < 1e-12);
        let count = 2000;
        for i in 1..count {
            let t = profile.duration_s() * i as f64 / count as f64;
            check_derivatives(|s| profile.at(s), t);
            let now = profile.at(t);
            assert!(now.rate <= 3.0 + 1e-12 && now.acceleration.abs() <= 9.0 + 1e-9);
        }
    }

    #[test]
    fn short_move_raises_acceleration_instead_of_overshooting() {
        let profile = MoveProfile::new(0.1, 3.0, 1.0);
        assert!((profile.distance() - 0.1).abs() < 1e-12);
        assert_eq!(profile.cruise_s, 0.0);
    }

    #[test]
    fn envelope_is_smooth_and_bounded() {
        let envelope = Envelope { start_s: 1.0, fade_s: 0.5 };
        for i in 0..=200 {
            let t = 0.9 + 0.7 * i as f64 / 200.0;
            check_derivatives(|s| envelope.at(s), t);
            let now = envelope.at(t);
            assert!(now.rate.abs() <= envelope.max_rate() + 1e-9);
            assert!(now.acceleration.abs() <= envelope.max_acceleration() + 1e-9);
        }
    }
}
