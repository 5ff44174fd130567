//! Translation of the whole body: the head carried through space (BROAD's translation and
//! combined trials; a user leaning in, shifting the chair, walking a step).
//!
//! Model: a world-frame displacement `d(t) = g(t) (x(t), y(t), z(t))` (m) added to the
//! eye point of the two-link body ([`crate::body`]), where each axis is a sum of
//! [`TRANSLATION_COMPONENTS`] sinusoids ([`Oscillation`]) of total amplitude `A` in the
//! band `[f_min, f_max]`, and `g` is the [`Activity`] gate (0 in the initial rest and in
//! breaks). Velocity and acceleration are the exact derivatives (Leibniz rule with `g`);
//! the peak acceleration per axis is at most `A (2π f_max)²` plus the gate's terms. The
//! orientation does not change.

use crate::activity::Activity;
use crate::body::PointMotion;
use crate::oscillation::Oscillation;
use crate::rng::Rng;
use nalgebra::Vector3;

/// Sinusoids per translation axis.
pub const TRANSLATION_COMPONENTS: usize = 2;

/// The planned translation of one session.
#[derive(Debug, Clone, PartialEq)]
pub struct Translation {
    axes: [Oscillation; 3],
}

impl Translation {
    /// Draws the translation: per-axis amplitude `amplitude_m`, band `[min_hz, max_hz]`.
    pub fn random(rng: &mut Rng, amplitude_m: f64, min_hz: f64, max_hz: f64) -> Self {
        let mut axis = || Oscillation::random(rng, amplitude_m, TRANSLATION_COMPONENTS, min_hz, max_hz);
        Self { axes: [axis(), axis(), axis()] }
    }

    /// The displacement (m), velocity and acceleration at `t_s`, gated by `activity`.
    pub fn at(&self, activity: &Activity, t_s: f64) -> PointMotion {
        let gate = activity.at(t_s);
        let axis = |k: usize| gate.times(&self.axes[k].at(t_s));
        let (x, y, z) = (axis(0), axis(1), axis(2));
        PointMotion {
            position: Vector3::new(x.value, y.value, z.value),
            velocity: Vector3::new(x.rate, y.rate, z.rate),
            acceleration: Vector3::new(x.acceleration, y.acceleration, z.acceleration),
        }
    }
}
