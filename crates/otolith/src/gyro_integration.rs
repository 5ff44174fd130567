//! Gyro dead reckoning on SO(3) (paper sec. III, eq. 1–2).
//!
//! Model: the sensor-frame angular velocity ω (rad/s) is integrated on the unit
//! quaternions by right multiplication, `q[k+1] = q[k] ⊗ exp(φ)`, where `exp(φ)` is the
//! exact axis–angle quaternion `q(φ/|φ|, |φ|)` of eq. 1 for the rotation vector φ (rad)
//! swept during the step Δt (s). The methods differ only in how φ is formed from the
//! readings at the start (ω₀) and the end (ω₁) of the step:
//!
//! * [`IntegrationMethod::Euler`] — the paper's eq. 2: φ = ω₁ Δt.
//! * [`IntegrationMethod::Trapezoidal`] — φ = ½ (ω₀ + ω₁) Δt.
//! * [`IntegrationMethod::ConingCorrected`] — the trapezoidal rotation vector plus the
//!   second-order coning term for a rate that varies linearly over the step,
//!   φ = ½ (ω₀ + ω₁) Δt + (1/12) (ω₀ Δt) × (ω₁ Δt). Exact to third order in Δt.
//!
//! Which is right depends on what a reading is. A real MEMS gyro's output is decimated
//! from a faster internal rate: a reading is (close to) the *mean* rate over the interval
//! that ends at it, and the rotation over that interval is ω₁ Δt (Euler, exact for a fixed
//! axis). The trapezoidal rule takes readings as rates *at* the sample instants (as the
//! simulator makes them) and, on a real gyro, lags by half a sample: at 286 Hz and
//! 300 °/s, 0.5°. Measured on BROAD (real IMU, 286 Hz, `otolith bench broad --cv`): Euler
//! 0.68° against coning-corrected 0.86° 6D inclination RMSE, so Euler is the default; on
//! the simulator's instantaneous readings at 1000 Hz the difference is below 0.01°.

use crate::math;
use crate::serde_forms::{named_serde, Named};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// How the rotation vector of one step is formed from the rates at its two ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntegrationMethod {
    /// φ = ω₁ Δt (paper eq. 2): a reading is the mean rate over the step ending at it. The
    /// default.
    #[default]
    Euler,
    /// φ = ½ (ω₀ + ω₁) Δt.
    Trapezoidal,
    /// Trapezoidal plus the coning correction (1/12) (ω₀ Δt) × (ω₁ Δt): readings are rates
    /// at the sample instants.
    ConingCorrected,
}

impl IntegrationMethod {
    /// Every method.
    pub const ALL: [IntegrationMethod; 3] =
        [IntegrationMethod::Euler, IntegrationMethod::Trapezoidal, IntegrationMethod::ConingCorrected];

    /// The name: `"euler"`, `"trapezoidal"` or `"coning"` (the one name table, used by serde
    /// and every binding).
    pub fn name(self) -> &'static str {
        match self {
            IntegrationMethod::Euler => "euler",
            IntegrationMethod::Trapezoidal => "trapezoidal",
            IntegrationMethod::ConingCorrected => "coning",
        }
    }

    /// The method named `name` (see [`IntegrationMethod::name`]; `"coning_corrected"` is
    /// also accepted).
    pub fn from_name(name: &str) -> Option<Self> {
        <Self as Named>::from_name(name)
    }
}

impl Named for IntegrationMethod {
    const WHAT: &'static str = "integration method";
    const ALL: &'static [Self] = &Self::ALL;
    fn name(self) -> &'static str {
        self.name()
    }
    fn alias(name: &str) -> Option<Self> {
        (name == "coning_corrected").then_some(IntegrationMethod::ConingCorrected)
    }
}

named_serde!(IntegrationMethod);

/// The exact exponential of a rotation vector φ (rad): the unit quaternion
/// `(cos(|φ|/2), sin(|φ|/2) φ/|φ|)` (eq. 1). The crate's one quaternion exponential (the
/// tracker's steps, the predictor's realised rotations and predictions). Below 0.5 rad,
/// the size of a step, by the Taylor series of `cos(θ/2)` and `sin(θ/2)/θ` (through `θ⁸`
/// below 0.1 rad, `θ¹²` below 0.5 rad: the first omitted term is below 1e-19), which is
/// exact to rounding, never divides by zero and is cheaper than `sin` and `cos`; above by
/// `sin` and `cos`.
#[inline]
pub fn exp(rotation_vector: &Vector3<f64>) -> UnitQuaternion<f64> {
    let x = rotation_vector.norm_squared();
    // cos(θ/2) = Σ yⁿ/(2n)!, sin(θ/2)/θ = ½ Σ yⁿ/(2n+1)!, y = −θ²/4.
    let y = -0.25 * x;
    let (w, sin_half_over_angle) = if x < 0.01 {
        let cos = 1.0 + y * (1.0 / 2.0 + y * (1.0 / 24.0 + y * (1.0 / 720.0 + y * (1.0 / 40_320.0))));
        let sinc = 1.0 + y * (1.0 / 6.0 + y * (1.0 / 120.0 + y * (1.0 / 5_040.0 + y * (1.0 / 362_880.0))));
        (cos, 0.5 * sinc)
    } else if x < 0.25 {
        medium_angle(y)
    } else {
        large_angle(x)
    };
    let v = rotation_vector * sin_half_over_angle;
    // Unit to rounding (|q| = 1 ± 2e-16, the series' truncation below 1e-19): no division
    // to renormalise it (the products of many steps are renormalised by their users).
    UnitQuaternion::new_unchecked(Quaternion::new(w, v.x, v.y, v.z))
}

/// `(cos(θ/2), sin(θ/2)/θ)` for `y = −θ²/4`, `0.1 ≤ θ < 0.5` rad, by their series through
/// `θ¹²`: out of line (a dead-reckoning step of more than 0.1 rad is rare: 100 rad/s at
/// 1 kHz, 29 rad/s at BROAD's 286 Hz; a prediction's longer rotations pay one call), so that
/// the per-sample path carries only the short series.
#[inline(never)]
fn medium_angle(y: f64) -> (f64, f64) {
    let cos = 1.0
        + y * (1.0 / 2.0
            + y * (1.0 / 24.0
                + y * (1.0 / 720.0 + y * (1.0 / 40_320.0 + y * (1.0 / 3_628_800.0 + y * (1.0 / 479_001_600.0))))));
    let sinc = 1.0
        + y * (1.0 / 6.0
            + y * (1.0 / 120.0
                + y * (1.0 / 5_040.0 + y * (1.0 / 362_880.0 + y * (1.0 / 39_916_800.0 + y * (1.0 / 6_227_020_800.0))))));
    (cos, 0.5 * sinc)
}

/// `(cos(θ/2), sin(θ/2)/θ)` for `θ² = x ≥ 0.25` by `sin` and `cos`: out of the per-sample
/// path (a step of a quarter turn is rare), so that its library calls do not make the callers
/// keep their registers in memory around it.
#[cold]
#[inline(never)]
fn large_angle(x: f64) -> (f64, f64) {
    let angle = math::sqrt(x);
    let half = 0.5 * angle;
    (math::cos(half), math::sin(half) / angle)
}

/// The rotation angle (rad, in [0, π]) of a unit quaternion `q` (to rounding): `2 asin |v|`
/// by its series below `|v| = 0.05` (≈ 5.7°; the first omitted term is below 1e-20 of the
/// result), `2 atan2(|v|, |w|)` above. The norm of [`log`]`(q)`, without its division.
#[inline]
pub fn rotation_angle(q: &Quaternion<f64>) -> f64 {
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

/// The rotation vector (rad) of a unit quaternion: the inverse of [`exp`], taking the
/// shorter of q and −q so the angle is in [0, π].
#[inline]
pub fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let v = if q.w < 0.0 { -q.vector() } else { q.vector().into_owned() };
    let sin_half = v.norm();
    if sin_half < 1e-9 {
        // θ ≈ 2 sin(θ/2) for small angles.
        return v * 2.0;
    }
    v * (rotation_angle(q.quaternion()) / sin_half)
}

/// The rotation vector of one step from rates ω₀, ω₁ (rad/s) over `dt_s`.
#[inline]
pub fn rotation_vector(
    method: IntegrationMethod,
    previous_rate: &Vector3<f64>,
    rate: &Vector3<f64>,
    dt_s: f64,
) -> Vector3<f64> {
    match method {
        IntegrationMethod::Euler => rate * dt_s,
        IntegrationMethod::Trapezoidal => (previous_rate + rate) * (0.5 * dt_s),
        IntegrationMethod::ConingCorrected => {
            let start = previous_rate * dt_s;
            let end = rate * dt_s;
            (start + end) * 0.5 + start.cross(&end) / 12.0
        }
    }
}

/// One integration step: `world_from_sensor ⊗ exp(φ)` (right multiplication: ω is in the
/// sensor frame), renormalised.
#[inline]
pub fn step(
    world_from_sensor: &UnitQuaternion<f64>,
    method: IntegrationMethod,
    previous_rate: &Vector3<f64>,
    rate: &Vector3<f64>,
    dt_s: f64,
) -> UnitQuaternion<f64> {
    let delta = exp(&rotation_vector(method, previous_rate, rate, dt_s));
    unit_product(world_from_sensor, &delta)
}

/// `a ⊗ b` of two unit quaternions, renormalised. The product is unit to a few ulp,
/// `|p|² = 1 + ε`, and one Newton step for `1/√(1 + ε)`, the factor `(3 − |p|²)/2`, takes
/// it back to unit to rounding (its error is `3ε²/8`) without the square root and the
/// division of an exact normalisation, which sit on the per-sample dependency chain of the
/// estimate (dead reckoning, tilt's inertial frame, corrections). A product further from
/// unit (`|ε| > 1e-9`: an input that was not unit) is normalised exactly.
#[inline]
pub fn unit_product(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    renormalise(&product(a, b))
}

/// `a ⊗ b` of two unit quaternions, not renormalised: unit to a few ulp, the error growing
/// by a few ulp a product. For a chain of products renormalised by [`renormalise`] every few
/// of them (the tracker's dead reckoning, once per tilt interval).
#[inline]
pub fn product(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(a.into_inner() * b.into_inner())
}

/// `q` back to unit: by the Newton step of [`unit_product`] when it is within 1e-9 of unit
/// in squared norm, else exactly.
#[inline]
pub fn renormalise(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let p = q.into_inner();
    let norm_squared = p.norm_squared();
    if (norm_squared - 1.0).abs() <= 1e-9 {
        UnitQuaternion::new_unchecked(p * (1.5 - 0.5 * norm_squared))
    } else {
        UnitQuaternion::new_normalize(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    const EXACT: f64 = 1e-12;

    #[test]
    fn exp_of_quarter_turn_about_z() {
        let q = exp(&Vector3::new(0.0, 0.0, FRAC_PI_2));
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
        assert!(q.angle_to(&expected) < EXACT);
        assert!((q * Vector3::x() - Vector3::y()).norm() < EXACT);
    }

    #[test]
    fn exp_is_safe_and_exact_near_zero() {
        assert_eq!(exp(&Vector3::zeros()), UnitQuaternion::identity());
        for &angle in &[0.9, 0.49, 0.51, 0.099, 0.101, 1e-3, 1e-4, 0.99e-4, 1e-6, 1e-12] {
            let v = Vector3::new(angle, -0.5 * angle, 0.25 * angle);
            let expected = UnitQuaternion::from_scaled_axis(v);
            assert!(exp(&v).angle_to(&expected) < EXACT, "angle {angle}");
        }
    }

    #[test]
    fn rotation_angle_is_the_norm_of_log() {
        for &angle in &[0.0, 1e-9, 0.05, 0.0999, 0.1001, 0.5, 3.0] {
            let v = Vector3::new(0.6, -0.8, 0.0) * angle;
            let q = exp(&v);
            assert!((rotation_angle(&q) - angle).abs() < EXACT, "angle {angle}");
            assert!((rotation_angle(&-q.into_inner()) - angle).abs() < EXACT, "angle {angle}, -q");
        }
    }

    #[test]
    fn log_inverts_exp() {
        let v = Vector3::new(0.3, -1.2, 2.0);
        assert!((log(&exp(&v)) - v).norm() < EXACT);
        let tiny = Vector3::new(1e-11, 0.0, -2e-11);
        assert!((log(&exp(&tiny)) - tiny).norm() < 1e-20);
    }

    #[test]
    fn unit_product_stays_unit_and_matches_the_exact_normalisation() {
        const ROUNDING: f64 = 4.0 * f64::EPSILON;
        let step = exp(&Vector3::new(0.003, -0.002, 0.001));
        let mut q = UnitQuaternion::from_euler_angles(0.3, -1.2, 2.0);
        for _ in 0..1_000_000 {
            q = unit_product(&q, &step);
        }
        assert!((q.into_inner().norm() - 1.0).abs() < ROUNDING);
        let exact = UnitQuaternion::new_normalize(q.into_inner() * step.into_inner());
        assert!((unit_product(&q, &step).into_inner() - exact.into_inner()).norm() < ROUNDING);
        // An input far from unit is normalised exactly.
        let far = UnitQuaternion::new_unchecked(q.into_inner() * 1.01);
        assert!((unit_product(&far, &step).into_inner().norm() - 1.0).abs() < ROUNDING);
    }

    #[test]
    fn constant_rate_is_exact_for_every_method() {
        // A constant rate has no coning: every method must be exact.
        let rate = Vector3::new(0.4, -0.2, 1.0);
        for method in [IntegrationMethod::Euler, IntegrationMethod::Trapezoidal, IntegrationMethod::ConingCorrected] {
            let mut q = UnitQuaternion::identity();
            for _ in 0..1000 {
                q = step(&q, method, &rate, &rate, 0.001);
            }
            let expected = UnitQuaternion::from_scaled_axis(rate * 1.0);
            assert!(q.angle_to(&expected) < 1e-10, "{method:?}");
        }
    }
}
