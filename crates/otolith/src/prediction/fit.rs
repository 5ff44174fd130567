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
//! prefix sums of the normal-equation terms (`Σuᵏ`, `Σuᵏω`) in `u = (t − t₀)/W_max`, whose
//! origin `t₀` moves to the newest sample once it is `W_max` old (the sums are then rebuilt
//! over the longest window, so that `|u| ≤ 1` and cancellation stays at the rounding
//! level). A window's sums are the difference of two prefix sums, moved to the newest time
//! by the binomial expansion, and solved by an LDLᵀ factorisation of the 3×3 normal
//! equations: O(1) per window instead of O(samples in it).

use nalgebra::Vector3;

/// Largest polynomial order of the Savitzky–Golay fits.
pub const MAX_ORDER: usize = 3;

/// Sums of the normal equations of a polynomial fit in `u = (t_j − t_now)/scale`.
#[derive(Clone, Copy)]
pub(super) struct FitSums {
    pub(super) moments: [f64; 2 * MAX_ORDER + 1],
    pub(super) rhs: [[f64; 3]; MAX_ORDER + 1],
    pub(super) count: usize,
}

impl FitSums {
    pub(super) const EMPTY: FitSums = FitSums { moments: [0.0; 2 * MAX_ORDER + 1], rhs: [[0.0; 3]; MAX_ORDER + 1], count: 0 };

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
            for axis in 0..3 {
                row[axis] += power * rate[axis];
            }
            power *= u;
        }
        self.count += 1;
    }

    /// Value and derivative (per second) at `u = 0`, lowering the order when the samples
    /// do not determine it.
    pub(super) fn solve(&self, order: usize, scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        if self.count == 0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let mut order = order.min(self.count - 1);
        loop {
            if let Some(c) = solve_normal_equations(&self.moments, &self.rhs, order) {
                let value = Vector3::new(c[0][0], c[0][1], c[0][2]);
                let slope = if order >= 1 { Vector3::new(c[1][0], c[1][1], c[1][2]) / scale_s } else { Vector3::zeros() };
                return (value, slope);
            }
            if order == 0 {
                return (Vector3::zeros(), Vector3::zeros());
            }
            order -= 1;
        }
    }
}

/// Sums `Σ u^k` (k = 0…4) and `Σ u^k ω` (k = 0…2) of a quadratic least-squares fit in a
/// scaled time `u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct QuadraticSums {
    pub(super) m: [f64; 5],
    pub(super) r: [Vector3<f64>; 3],
}

pub(super) const ZERO_SUMS: QuadraticSums = QuadraticSums { m: [0.0; 5], r: [Vector3::new(0.0, 0.0, 0.0); 3] };

impl QuadraticSums {
    /// These sums with the sample `(u, ω)` added.
    #[inline(always)]
    pub(super) fn plus(&self, u: f64, rate: &Vector3<f64>) -> Self {
        let u2 = u * u;
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        QuadraticSums { m: [m0 + 1.0, m1 + u, m2 + u2, m3 + u2 * u, m4 + u2 * u2], r: [r0 + rate, r1 + rate * u, r2 + rate * u2] }
    }

    #[inline(always)]
    pub(super) fn minus(&self, other: &Self) -> Self {
        let mut out = *self;
        for (o, b) in out.m.iter_mut().zip(&other.m) {
            *o -= b;
        }
        for (o, b) in out.r.iter_mut().zip(&other.r) {
            *o -= b;
        }
        out
    }

    /// The same sums in the shifted time `v = u + b` (binomial expansion).
    #[inline(always)]
    pub(super) fn shifted(&self, b: f64) -> Self {
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        let b2 = b * b;
        let b3 = b2 * b;
        QuadraticSums {
            m: [
                m0,
                m1 + b * m0,
                m2 + 2.0 * b * m1 + b2 * m0,
                m3 + 3.0 * b * m2 + 3.0 * b2 * m1 + b3 * m0,
                m4 + 4.0 * b * m3 + 6.0 * b2 * m2 + 4.0 * b3 * m1 + b2 * b2 * m0,
            ],
            r: [r0, r1 + r0 * b, r2 + r1 * (2.0 * b) + r0 * b2],
        }
    }

    /// Value and derivative (per second; `u` is time over `scale_s`) at `u = 0` of the
    /// fitted quadratic (an LDLᵀ solve of the 3×3 normal equations), with the order lowered
    /// when the samples do not determine it (the rule of [`solve_normal_equations`]: fewer
    /// than order + 1 samples, or a pivot below `1e-12 Σ1`).
    pub(super) fn solve(&self, scale_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let [m0, m1, m2, m3, m4] = self.m;
        let [r0, r1, r2] = self.r;
        if m0 < 0.5 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let tiny = 1e-12 * m0;
        let inverse_m0 = 1.0 / m0;
        let mean = r0 * inverse_m0;
        let l10 = m1 * inverse_m0;
        let d1 = m2 - l10 * m1;
        if m0 < 1.5 || d1 <= tiny || d1.is_nan() {
            return (mean, Vector3::zeros());
        }
        let inverse_d1 = 1.0 / d1;
        let l20 = m2 * inverse_m0;
        let l21 = (m3 - l20 * m1) * inverse_d1;
        let d2 = m4 - l20 * m2 - l21 * l21 * d1;
        let y1 = r1 - r0 * l10;
        let (c0, c1) = if m0 < 2.5 || d2 <= tiny || d2.is_nan() {
            let c1 = y1 * inverse_d1;
            (mean - c1 * l10, c1)
        } else {
            let c2 = (r2 - r0 * l20 - y1 * l21) * (1.0 / d2);
            let c1 = y1 * inverse_d1 - c2 * l21;
            (mean - c1 * l10 - c2 * l20, c1)
        };
        if c0.iter().chain(c1.iter()).all(|v| v.is_finite()) {
            (c0, c1 * (1.0 / scale_s))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        }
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

/// Solves the `(order+1)²` normal equations `Σ u^{i+j} c_j = Σ u^i ω` for the three axes
/// by Gaussian elimination with partial pivoting; `None` when (nearly) singular.
pub(super) fn solve_normal_equations(
    moments: &[f64; 2 * MAX_ORDER + 1],
    rhs: &[[f64; 3]; MAX_ORDER + 1],
    order: usize,
) -> Option<[[f64; 3]; MAX_ORDER + 1]> {
    let n = order + 1;
    let mut a = [[0.0; MAX_ORDER + 1]; MAX_ORDER + 1];
    let mut b = [[0.0; 3]; MAX_ORDER + 1];
    for i in 0..n {
        a[i][..n].copy_from_slice(&moments[i..i + n]);
        b[i] = rhs[i];
    }
    let scale = moments[0];
    for col in 0..n {
        let mut pivot = col;
        for row in col + 1..n {
            if a[row][col].abs() > a[pivot][col].abs() {
                pivot = row;
            }
        }
        // Relative to the sample count: a singular design (repeated times) fails here.
        if a[pivot][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..n {
            let factor = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= factor * a[col][k];
            }
            for axis in 0..3 {
                b[row][axis] -= factor * b[col][axis];
            }
        }
    }
    let mut x = [[0.0; 3]; MAX_ORDER + 1];
    for row in (0..n).rev() {
        for axis in 0..3 {
            let mut sum = b[row][axis];
            for k in row + 1..n {
                sum -= a[row][k] * x[k][axis];
            }
            x[row][axis] = sum / a[row][row];
        }
    }
    if x[..n].iter().flatten().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

