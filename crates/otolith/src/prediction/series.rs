//! Series forms of three functions evaluated at every sample or checkpoint of the
//! predictor: the quaternion exponential of a rotation vector (rad), the gain
//! `1 − e^{−Δt/τ}` of an exponential average (Δt, τ in s) and the rotation angle (rad) of
//! a unit quaternion; and a one-step renormalisation.

use crate::math;
use nalgebra::{Quaternion, Vector3};

/// `exp` of a rotation vector (rad) as a quaternion, unit to rounding (not renormalised).
/// Below 0.5 rad by the Taylor series of `cos(θ/2)` and `sin(θ/2)/θ` (through `θ⁸` below
/// 0.1 rad, `θ¹²` below 0.5 rad: the first omitted term is below 1e-19), above by `sin`
/// and `cos`.
#[inline]
pub(super) fn exp_quaternion(rotation_vector: &Vector3<f64>) -> Quaternion<f64> {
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
pub(super) fn average_gain(dt_s: f64, time_constant_s: f64) -> f64 {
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
pub(super) fn renormalised(q: Quaternion<f64>) -> Quaternion<f64> {
    q * (1.5 - 0.5 * q.norm_squared())
}

/// The rotation angle (rad) of a unit quaternion (to rounding): `2 asin |v|` by its series
/// below `|v| = 0.05` (≈ 5.7°; the first omitted term is below 1e-20 of the result),
/// `2 atan2(|v|, |w|)` above.
#[inline(always)]
pub(super) fn rotation_angle(q: &Quaternion<f64>) -> f64 {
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

