//! Savitzky–Golay estimates of the rate `ω̂` (rad/s) and angular acceleration `α̂` (rad/s²)
//! (paper sec. VII; see [`super`] for the model).
//!
//! The current rate ω̂ (rad/s) and angular acceleration α̂ (rad/s²) come from a causal
//! Savitzky–Golay filter: a least-squares polynomial of order `p ≤ 3` fitted, per axis, to
//! the rates `(t_j, ω_j)` of the samples whose age `t_now − t_j` is below the window `W`
//! (s), evaluated (value and first derivative) at the newest time. The normal equations are
//! formed for the actual sample times, so a variable sample rate is handled exactly. With
//! fewer than `p + 1` samples the order is lowered. At most [`HISTORY_CAPACITY`](super::HISTORY_CAPACITY) samples are
//! kept (a fixed ring buffer: no allocation per sample). The fit of `ConstantRate` and
//! `ConstantAcceleration` is only needed for a prediction, so it is made there (in
//! [`Predictor::estimate`](super::Predictor::estimate)), from the stored samples, not at every sample.
//!
//! The window experts' quadratic fits use running sums: each stored sample carries the
//! prefix sums of the right-hand sides `Σuᵏω` (k = 0…2) in `u = (t − t₀)/W_max`, whose
//! origin `t₀` moves to the newest sample once it is 4 `W_max` old (the sums are then rebuilt
//! over the longest window, so that `|u| ≤ 4` and cancellation stays near the rounding
//! level: ~1e-5 of the shortest window's acceleration). A window's sums are the difference
//! of two prefix sums, moved to the newest time by the binomial expansion, and mapped to the
//! fit by its operator ([`FitOperator`]): O(1) per window instead of O(samples in it). The
//! operator depends on the samples' times alone: it is made (the moments `Σvᵏ`, k = 0…4, of
//! the window's times `v = (t − t_now)/W_max` summed directly, then a Cholesky factorisation
//! of the 3×3 normal equations) when the window's times are not those it was made for, and
//! kept while they repeat (the window lies in one run of equal sample intervals with the
//! same count: a steady sample rate), so that the moments are neither stored with each
//! sample nor compared at each fit.

use nalgebra::{SMatrix, Vector3};

/// Largest polynomial order of the Savitzky–Golay fits.
pub const MAX_ORDER: usize = 3;

/// Sums of the normal equations of a polynomial fit in `u = (t_j − t_now)/scale`.
#[derive(Clone, Copy)]
pub(super) struct FitSums {
    pub(super) moments: [f64; 2 * MAX_ORDER + 1],
    pub(super) rhs: [Vector3<f64>; MAX_ORDER + 1],
    pub(super) count: usize,
}

impl FitSums {
    pub(super) const EMPTY: FitSums =
        FitSums { moments: [0.0; 2 * MAX_ORDER + 1], rhs: [Vector3::new(0.0, 0.0, 0.0); MAX_ORDER + 1], count: 0 };

    /// Adds a sample to the sums a fit of order `ORDER` (or lower) uses.
    #[inline(always)]
    pub(super) fn add<const ORDER: usize>(&mut self, u: f64, rate: &Vector3<f64>) {
        let mut power = 1.0;
        for m in self.moments[..=2 * ORDER].iter_mut() {
            *m += power;
            power *= u;
        }
        let mut power = 1.0;
        for row in self.rhs[..=ORDER].iter_mut() {
            *row += rate * power;
            power *= u;
        }
        self.count += 1;
    }

    /// Value and derivative (per second) at `u = 0`, lowering the order when the samples
    /// do not determine it (see [`FitOperator::new`]).
    pub(super) fn solve(&self, order: usize, scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        FitOperator::new(&self.moments[..=2 * order.min(MAX_ORDER)], order, self.count as f64).apply(&self.rhs, scale_s)
    }
}

/// Sums `Σ u^k ω` (k = 0…2) of a quadratic least-squares fit in a scaled time `u` (the
/// right-hand sides; the moments `Σ u^k` depend on the sample times alone and are made where
/// a fit operator is made, [`time_moments`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RateSums {
    pub(super) r: [Vector3<f64>; 3],
}

pub(super) const ZERO_SUMS: RateSums = RateSums { r: [Vector3::new(0.0, 0.0, 0.0); 3] };

impl RateSums {
    /// These sums with the sample `(u, ω)` added.
    #[inline(always)]
    pub(super) fn plus(&self, u: f64, rate: &Vector3<f64>) -> Self {
        let [r0, r1, r2] = self.r;
        RateSums { r: [r0 + rate, r1 + rate * u, r2 + rate * (u * u)] }
    }

    #[inline(always)]
    pub(super) fn minus(&self, other: &Self) -> Self {
        let mut out = *self;
        for (o, b) in out.r.iter_mut().zip(&other.r) {
            *o -= b;
        }
        out
    }

    /// The same sums in the shifted time `v = u + b` (binomial expansion).
    #[inline(always)]
    pub(super) fn shifted(&self, b: f64) -> Self {
        let [r0, r1, r2] = self.r;
        RateSums { r: [r0, r1 + r0 * b, r2 + r1 * (2.0 * b) + r0 * (b * b)] }
    }
}

/// The moments `Σ v^k` (k = 0…4) of the scaled times `v` of a quadratic fit's samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct TimeMoments {
    pub(super) m: [f64; 5],
}

impl TimeMoments {
    pub(super) const ZERO: TimeMoments = TimeMoments { m: [0.0; 5] };

    /// These moments with the time `v` added.
    #[inline(always)]
    pub(super) fn plus(&self, v: f64) -> Self {
        let v2 = v * v;
        let [m0, m1, m2, m3, m4] = self.m;
        TimeMoments { m: [m0 + 1.0, m1 + v, m2 + v2, m3 + v2 * v, m4 + v2 * v2] }
    }

    /// The operator of the fitted quadratic (see [`FitOperator::new`]).
    pub(super) fn operator(&self) -> FitOperator {
        FitOperator::new(&self.m, 2, self.m[0])
    }
}

/// Causal least-squares polynomial fits (Savitzky–Golay for the actual sample times) over
/// nested windows: for each `windows_s[k]` (ascending), value and first derivative at
/// `t_now` of the order-`order` polynomial fitted to the `(t_j, ω_j)` with
/// `t_now − t_j < windows_s[k]` (the newest sample always counts); `samples` newest first.
pub(super) fn fit_nested<'a, I, const N: usize>(samples: I, t_now: f64, windows_s: &[f64; N], order: usize) -> [(Vector3<f64>, Vector3<f64>); N]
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
pub(super) fn fit_nested_order<'a, I, const N: usize, const ORDER: usize>(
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

/// The linear map from the right-hand sides `rhs[i] = Σ uⁱ ω` (per axis) of a
/// least-squares polynomial fit to its value and slope (per unit `u`) at `u = 0`: the first
/// two rows of the inverse of the Hankel matrix `G_ij = Σ u^{i+j}` (zero beyond the order).
/// It depends on the sample times only, so a fit over a window whose times repeat (a steady
/// sample rate) reuses it (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct FitOperator {
    value: [f64; MAX_ORDER + 1],
    slope: [f64; MAX_ORDER + 1],
}

impl FitOperator {
    /// No samples: a zero fit.
    pub(super) const ZERO: FitOperator = FitOperator { value: [0.0; MAX_ORDER + 1], slope: [0.0; MAX_ORDER + 1] };

    /// The operator of a fit of order `order` to `count` samples with the moments
    /// `moments[k] = Σ uᵏ` (k = 0…2·order), by nalgebra's Cholesky factorisation, with the
    /// order lowered while the samples do not determine it (fewer than order + 1 samples,
    /// or a pivot `L_kk²` below `1e-12 count`: repeated times). Zero without samples.
    pub(super) fn new(moments: &[f64], order: usize, count: f64) -> Self {
        let mut out = Self::ZERO;
        if count < 0.5 {
            return out;
        }
        // At most count − 1 (count is a whole number of samples, held as a float by the sums).
        let mut order = order.min(MAX_ORDER).min((count - 0.5) as usize);
        let tiny = 1e-12 * count;
        loop {
            let solved = match order {
                0 => inverse_rows::<1>(moments, tiny),
                1 => inverse_rows::<2>(moments, tiny),
                2 => inverse_rows::<3>(moments, tiny),
                _ => inverse_rows::<4>(moments, tiny),
            };
            if let Some((value, slope)) = solved {
                out.value = value;
                out.slope = slope;
                return out;
            }
            if order == 0 {
                return out;
            }
            order -= 1;
        }
    }

    /// Value and derivative (per second; `u` is time over `scale_s`) at `u = 0`.
    #[inline]
    pub(super) fn apply(&self, rhs: &[Vector3<f64>], scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let mut value = Vector3::zeros();
        let mut slope = Vector3::zeros();
        for ((r, v), s) in rhs.iter().zip(&self.value).zip(&self.slope) {
            value += r * *v;
            slope += r * *s;
        }
        (value, slope * (1.0 / scale_s))
    }
}

/// Rows 0 and 1 of the inverse of the `N × N` Hankel matrix of `moments`; `None` when a
/// pivot is below `tiny` or the inverse is not finite.
fn inverse_rows<const N: usize>(moments: &[f64], tiny: f64) -> Option<([f64; MAX_ORDER + 1], [f64; MAX_ORDER + 1])> {
    let gram = SMatrix::<f64, N, N>::from_fn(|i, j| moments[i + j]);
    let factor = gram.cholesky()?;
    if (0..N).any(|k| {
        let l = factor.l_dirty()[(k, k)];
        !(l * l > tiny)
    }) {
        return None;
    }
    let inverse = factor.inverse();
    if !inverse.iter().all(|v| v.is_finite()) {
        return None;
    }
    let mut value = [0.0; MAX_ORDER + 1];
    let mut slope = [0.0; MAX_ORDER + 1];
    for i in 0..N {
        value[i] = inverse[(0, i)];
        if N > 1 {
            slope[i] = inverse[(1, i)];
        }
    }
    Some((value, slope))
}
