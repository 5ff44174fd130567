//! Scalar functions that work with and without `std`.
//!
//! `core` has no `sqrt`, `sin`, ...; with `std` the inherent methods are used (they compile
//! to hardware instructions where there are some), without it `libm`.

macro_rules! unary {
    ($($name:ident),*) => {$(
        #[doc = concat!("`", stringify!($name), "(x)` for f64, with or without `std`.")]
        #[inline(always)]
        pub fn $name(x: f64) -> f64 {
            #[cfg(feature = "std")]
            { x.$name() }
            #[cfg(not(feature = "std"))]
            { libm::$name(x) }
        }
    )*};
}

unary!(sqrt, cbrt, sin, cos, tan, acos, asin, atan, exp);

/// The natural logarithm for f64, with or without `std` (libm calls it `log`).
#[inline(always)]
pub fn ln(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.ln()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::log(x)
    }
}

/// `atan2(y, x)` for f64, with or without `std`.
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        y.atan2(x)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::atan2(y, x)
    }
}

/// `atan t` for `|t| ≤ 0.1` by its series `Σ (−1)ᵏ t²ᵏ⁺¹/(2k+1)` through `t¹⁵/15`: the
/// first omitted term, `t¹⁷/17`, is below 6e-18 of the result (≈ 20 instructions instead
/// of `atan2`'s ≈ 140).
#[inline]
pub fn atan_of_small(t: f64) -> f64 {
    const INVERSE_ODD: [f64; 8] =
        [1.0, 1.0 / 3.0, 1.0 / 5.0, 1.0 / 7.0, 1.0 / 9.0, 1.0 / 11.0, 1.0 / 13.0, 1.0 / 15.0];
    let t2 = t * t;
    let mut sum = 0.0;
    for c in INVERSE_ODD.iter().rev() {
        sum = c - t2 * sum;
    }
    t * sum
}

/// `atan2(y, x)` for `x > 0` (an angle in (−π/2, π/2)) to a few units in the last place,
/// without the library call (≈ 40 instructions instead of ≈ 140): `a = min(|y|, x) /
/// max(|y|, x)` in [0, 1], the nearest `c = k/8`, and `atan a = atan c + atan r` with
/// `r = (a − c)/(1 + a c)`, `|r| ≤ 1/16`, by [`atan_of_small`]; `π/2 − atan a` when `|y| > x`.
#[inline]
pub fn atan_of_ratio(y: f64, x: f64) -> f64 {
    // atan(k/8), k = 0..8.
    const ATAN_OF_EIGHTHS: [f64; 9] = [
        0.0,
        0.12435499454676144,
        0.24497866312686414,
        0.35877067027057225,
        0.4636476090008061,
        0.5585993153435624,
        0.6435011087932844,
        0.7188299996216245,
        0.7853981633974483,
    ];
    let magnitude = y.abs();
    let steep = magnitude > x;
    let a = if steep { x / magnitude } else { magnitude / x };
    if !(a >= 0.0 && a <= 1.0) {
        return atan2(y, x); // NaN, or x not positive
    }
    let k = (a * 8.0 + 0.5) as usize; // 0..=8
    let c = k as f64 * 0.125;
    let angle = ATAN_OF_EIGHTHS[k] + atan_of_small((a - c) / (1.0 + a * c));
    let angle = if steep { core::f64::consts::FRAC_PI_2 - angle } else { angle };
    if y < 0.0 {
        -angle
    } else {
        angle
    }
}

/// `x` clamped to `[-1, 1]`, for `acos`/`asin` of rounded dot products.
#[inline(always)]
pub fn clamp_unit(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// Wraps an angle in rad to `(-π, π]`.
#[inline]
pub fn wrap_angle(angle: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    if angle > -PI && angle <= PI {
        // Already wrapped, the common case (a sum of a wrapped angle and a small step):
        // `%` would return it unchanged, through a call to `fmod` (≈ 25 instructions).
        return angle;
    }
    let mut a = angle % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

/// The gain `1 − exp(−Δt/τ)` (computed without cancellation) of a first-order low-pass with time constant `τ` seconds,
/// sampled at interval `Δt`: the same behaviour in seconds at any sample rate.
#[inline]
pub fn gain_from_time_constant(dt_s: f64, time_constant_s: f64) -> f64 {
    if time_constant_s <= 0.0 {
        return 1.0;
    }
    let x = dt_s / time_constant_s;
    if x < 1e-3 {
        // 1 − e⁻ˣ by its series (every sample calls this): the first omitted term, x⁶/720,
        // is below 1e-17 of the result here.
        x * (1.0 - 0.5 * x * (1.0 - x / 3.0 * (1.0 - 0.25 * x * (1.0 - 0.2 * x))))
    } else if x < 0.05 {
        // The same series through x¹⁰/10! (intervals of tens of ms, e.g. the predictor's
        // checkpoints): the first omitted term is below 1e-20 of the result.
        const INVERSE: [f64; 9] = [1.0 / 2.0, 1.0 / 3.0, 1.0 / 4.0, 1.0 / 5.0, 1.0 / 6.0, 1.0 / 7.0, 1.0 / 8.0, 1.0 / 9.0, 1.0 / 10.0];
        let mut inner = 1.0;
        for c in INVERSE.iter().rev() {
            inner = 1.0 - x * c * inner;
        }
        x * inner
    } else {
        -exp_m1(-x)
    }
}

/// Relative change of Δt below which a [`CachedGain`] is reused: its gain is then that of a
/// time constant off by at most this fraction, far below anything measurable.
pub const GAIN_DT_TOLERANCE: f64 = 1e-9;

/// [`gain_from_time_constant`] for one fixed time constant, kept with the Δt it was computed
/// for: a stream sampled at a steady rate computes its `expm1` once instead of every sample
/// (timestamps `i/f` give Δt that differ in the last bits, hence the tolerance).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CachedGain {
    dt_s: f64,
    gain: f64,
}

impl CachedGain {
    /// The gain for `dt_s` (> 0) and `time_constant_s`, recomputed when `dt_s` moved by more
    /// than [`GAIN_DT_TOLERANCE`] (relative) since the last computation.
    #[inline]
    pub fn get(&mut self, dt_s: f64, time_constant_s: f64) -> f64 {
        if !((dt_s - self.dt_s).abs() <= GAIN_DT_TOLERANCE * self.dt_s) {
            self.recompute(dt_s, time_constant_s);
        }
        self.gain
    }

    /// The gain computed anew for `dt_s`: out of the callers' per-sample paths (a steady
    /// rate reaches it once), so that its `expm1` call does not make them keep their
    /// registers in memory around it.
    #[cold]
    #[inline(never)]
    fn recompute(&mut self, dt_s: f64, time_constant_s: f64) {
        self.dt_s = dt_s;
        self.gain = gain_from_time_constant(dt_s, time_constant_s);
    }
}

/// `eˣ − 1` for f64 without the cancellation of `exp(x) − 1` near 0, with or without `std`.
#[inline(always)]
pub fn exp_m1(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.exp_m1()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::expm1(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn atan_of_ratio_is_atan2_to_a_few_units_in_the_last_place() {
        for i in 0..20_001 {
            let angle = -1.5707 + 3.1414 * i as f64 / 20_000.0;
            for scale in [1e-6, 1.0, 48.0, 1e6] {
                let (y, x) = (scale * sin(angle), scale * cos(angle));
                let exact = atan2(y, x);
                assert!((atan_of_ratio(y, x) - exact).abs() <= 4.0 * f64::EPSILON * exact.abs().max(1e-3), "{y} {x}");
            }
        }
        assert!(atan_of_ratio(1.0, 0.0).is_finite() && atan_of_ratio(f64::NAN, 1.0).is_nan());
    }

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        const TOLERANCE: f64 = 1e-12;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < TOLERANCE);
        assert!((wrap_angle(-3.0 * PI) - PI).abs() < TOLERANCE);
        assert!((wrap_angle(0.5) - 0.5).abs() < TOLERANCE);
        assert!((wrap_angle(-PI) - PI).abs() < TOLERANCE);
    }

    #[test]
    fn gain_series_matches_the_exponential() {
        const RELATIVE_TOLERANCE: f64 = 1e-15;
        for &x in &[1e-9, 1e-6, 1e-4, 0.99e-3, 1e-3, 0.01, 0.0499, 0.05, 0.5] {
            // −expm1(−x): the exact value without the cancellation of 1 − exp(−x).
            let exact = -libm::expm1(-x);
            assert!((gain_from_time_constant(x, 1.0) - exact).abs() <= RELATIVE_TOLERANCE * exact, "x = {x}");
        }
    }

    #[test]
    fn cached_gain_follows_a_changing_dt() {
        let mut cached = CachedGain::default();
        for dt in [0.001, 0.001 * (1.0 + 1e-12), 0.002, 0.0005, 0.001] {
            let exact = gain_from_time_constant(dt, 0.1);
            assert!((cached.get(dt, 0.1) - exact).abs() <= 2.0 * GAIN_DT_TOLERANCE * exact, "dt = {dt}");
        }
    }

    #[test]
    fn gain_is_rate_independent() {
        // Two steps at 1 ms must equal one step at 2 ms: (1-g1)^2 == 1-g2.
        let g1 = gain_from_time_constant(0.001, 0.5);
        let g2 = gain_from_time_constant(0.002, 0.5);
        assert!(((1.0 - g1) * (1.0 - g1) - (1.0 - g2)).abs() < 1e-15);
    }
}
