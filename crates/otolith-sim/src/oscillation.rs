//! Sums of sinusoids: the model of tremor and of the slow torso lean.
//!
//! Model: `g(t) = Σₖ aₖ sin(ωₖ t + φₖ)` with amplitudes `aₖ` (rad), angular frequencies
//! `ωₖ = 2π fₖ` (rad/s) and phases `φₖ` (rad), so `g' = Σ aₖ ωₖ cos(…)` and
//! `g'' = −Σ aₖ ωₖ² sin(…)`. Bounds: `|g| ≤ Σ aₖ`, `|g'| ≤ Σ aₖ ωₖ`, `|g''| ≤ Σ aₖ ωₖ²`.
//!
//! The amplitude of a random oscillation is split over its components by random weights,
//! so its peak never exceeds the configured amplitude, and its frequencies are drawn
//! uniformly in the configured band.

use crate::profile::{Derivatives, Envelope};
use crate::rng::Rng;
use core::f64::consts::TAU;

/// One sinusoid `a sin(ω t + φ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Component {
    amplitude: f64,
    angular_frequency: f64,
    phase: f64,
}

/// A sum of sinusoids, optionally faded in by an [`Envelope`].
#[derive(Debug, Clone, PartialEq)]
pub struct Oscillation {
    components: Vec<Component>,
}

impl Oscillation {
    /// `count` sinusoids whose amplitudes sum to `amplitude` rad, with frequencies uniform
    /// in `[min_hz, max_hz]` and uniform phases.
    pub fn random(rng: &mut Rng, amplitude: f64, count: usize, min_hz: f64, max_hz: f64) -> Self {
        let weights: Vec<f64> = (0..count).map(|_| rng.uniform_in(0.5, 1.5)).collect();
        let total: f64 = weights.iter().sum();
        let components = weights
            .iter()
            .map(|weight| Component {
                amplitude: amplitude * weight / total,
                angular_frequency: TAU * rng.uniform_in(min_hz, max_hz),
                phase: rng.uniform_in(0.0, TAU),
            })
            .collect();
        Self { components }
    }

    /// The value and its derivatives at `t_s`.
    pub fn at(&self, t_s: f64) -> Derivatives {
        let mut sum = Derivatives::default();
        for component in &self.components {
            let (sin, cos) = (component.angular_frequency * t_s + component.phase).sin_cos();
            let scaled = component.amplitude * component.angular_frequency;
            sum.value += component.amplitude * sin;
            sum.rate += scaled * cos;
            sum.acceleration -= scaled * component.angular_frequency * sin;
        }
        sum
    }

    /// The value faded in by `envelope`, with its derivatives.
    pub fn faded_at(&self, envelope: &Envelope, t_s: f64) -> Derivatives {
        self.gated_at(&envelope.at(t_s), t_s)
    }

    /// The value times the gate `gate` (its value at `t_s` with derivatives).
    pub fn gated_at(&self, gate: &Derivatives, t_s: f64) -> Derivatives {
        if gate.value == 0.0 && gate.rate == 0.0 && gate.acceleration == 0.0 {
            return Derivatives::default();
        }
        gate.times(&self.at(t_s))
    }

    /// Upper bounds of `|g|`, `|g'|` and `|g''|` (rad, rad/s, rad/s²).
    pub fn bounds(&self) -> Derivatives {
        let mut bounds = Derivatives::default();
        for component in &self.components {
            bounds.value += component.amplitude;
            bounds.rate += component.amplitude * component.angular_frequency;
            bounds.acceleration +=
                component.amplitude * component.angular_frequency * component.angular_frequency;
        }
        bounds
    }

    /// Upper bounds of `|(e g)'|` and `|(e g)''|` (in `rate`, `acceleration`) for the
    /// oscillation faded in by `envelope`, and of `|e g|` (in `value`).
    pub fn faded_bounds(&self, envelope: &Envelope) -> Derivatives {
        let bounds = self.bounds();
        let fade_rate = envelope.max_rate();
        let fade_acceleration = envelope.max_acceleration();
        Derivatives {
            value: bounds.value,
            rate: bounds.rate + fade_rate * bounds.value,
            acceleration: bounds.acceleration
                + 2.0 * fade_rate * bounds.rate
                + fade_acceleration * bounds.value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stays_within_its_bounds() {
        let mut rng = Rng::new(5);
        let oscillation = Oscillation::random(&mut rng, 0.01, 3, 3.0, 6.0);
        let envelope = Envelope { start_s: 0.5, fade_s: 0.4 };
        let bounds = oscillation.faded_bounds(&envelope);
        assert!((oscillation.bounds().value - 0.01).abs() < 1e-15);
        for i in 0..20_000 {
            let t = i as f64 * 1e-4;
            let now = oscillation.faded_at(&envelope, t);
            assert!(now.value.abs() <= bounds.value + 1e-15);
            assert!(now.rate.abs() <= bounds.rate + 1e-12);
            assert!(now.acceleration.abs() <= bounds.acceleration + 1e-9);
        }
    }
}
