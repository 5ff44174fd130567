//! The adaptive prediction method (this crate's own, beyond paper sec. VII); model and
//! symbols in [`super`].
//!
//! # The adaptive method
//! Three ideas, each measured on recorded and simulated head motion
//! (`otolith bench predict`):
//!
//! 1. **Heads decelerate.** Extrapolating the current acceleration over 50–100 ms
//!    overshoots: the acceleration of a head (or a hand) reverses within a few tens of
//!    milliseconds. The adaptive profile lets the acceleration decay,
//!    `α(τ) = α̂ e^{−τ/T}`, i.e. `ω(τ) = ω̂ + α̂ T (1 − e^{−τ/T})`, whose integral is
//!    `ω̂ τ + α̂ G(τ)`, `G(τ) = T (τ − T(1 − e^{−τ/T}))` (→ `τ²/2` as `T → ∞`). The time
//!    constant `T` (s) is the correlation time of the measured acceleration, estimated
//!    online from its autocorrelation at the lag `L = damping_lag_s`: with exponentially
//!    averaged moments `S₀ = ⟨α·α⟩`, `S₁ = ⟨α(t)·α(t − L)⟩` (time constant
//!    `damping_time_constant_s`), `ρ = (S₁ + F² e^{−L/T₀}) / (S₀ + F²)` and
//!    `T = −L / ln ρ`, clamped to `[damping_min_s, damping_max_s]`. The prior `T₀ =
//!    damping_prior_s` with weight `F = damping_accel_floor_rad_s2` keeps `T` sensible
//!    while the head is still (tremor alone would make `T` very short just before a move).
//! 2. **The best smoothing window depends on noise and motion.** Several experts fit
//!    quadratics over windows spaced geometrically between `adaptive_window_min_s` and
//!    `adaptive_window_max_s` ([`ADAPTIVE_WINDOWS`] of them). Each expert's prediction
//!    for the horizon `h_s = score_horizon_s` is scored against what then happens (the
//!    rotation integrated from the gyro over the same interval): an exponential average
//!    (time constant `score_time_constant_s`) of its angular error. The prediction uses the
//!    experts' profiles averaged with weights `score^−p` (`p = selection_power`; `p = ∞`
//!    takes the best alone). Smooth, noisy 1000 Hz head motion favours long windows; fast,
//!    clean hand motion short ones.
//! 3. **A learned linear predictor.** One more expert predicts the rotation vector over
//!    the horizon as a linear combination `φ = Σ c_k x_k` of the features
//!    `x = (ω̂_s h, α̂_s G(h), ω̂_l h, α̂_l G(h))` of a short (`s`, the second shortest)
//!    and the longest (`l`) window. The dimensionless gains `c` are learned online, per
//!    anchor horizon in [`LEARNED_HORIZONS_S`], by exponentially weighted least squares
//!    (time constant `learn_time_constant_s`) on the realised rotations, with a ridge
//!    penalty `μ |c − c₀|²` toward the physical model `c₀ = (1, 1, 0, 0)` (damped constant
//!    acceleration from the short window), `μ = learn_ridge · tr(R)/4`. Gains for other
//!    horizons are interpolated linearly between anchors (held beyond the ends). The
//!    gains act on the first-order part; the prediction is integrated on SO(3) from the
//!    equivalent profile `ω_e + α_e T(1 − e^{−τ/T})`, `ω_e = c₁ω̂_s + c₃ω̂_l`,
//!    `α_e = c₂α̂_s + c₄α̂_l`, so that coning is accounted for.
//! 4. **No quadratic extrapolates a kink.** Where the rate changes abruptly (a knock, a
//!    hand stopping short), the newest samples drag the short windows' quadratics into a
//!    large, short-lived acceleration that the next samples do not continue: the worst
//!    predictions of every method come from such instants (BROAD trial 09 at 38.6 s: the rate
//!    jumps by 66 °/s in one sample, the window experts predict 2.5–7.2° of rotation over
//!    20 ms where 1.6° follows). Under a smooth motion the windows' quadratics agree (they
//!    are exact for a constant acceleration), so their disagreement measures how far the
//!    motion is from the model: with `d` the distance of the shortest and longest windows'
//!    first-order rotations over the score horizon, `|(ω̂₀ − ω̂_l) h + (α̂₀ − α̂_l) G(h)|`,
//!    the profile's acceleration is scaled by `1/(1 + (d/(k d̄))⁴)`, `k =
//!    adaptive_disagreement_ratio`, with `d̄ = (⟨d²⟩ + d_f²)^½` the RMS disagreement of the
//!    recent motion (an exponential average over the checkpoints, time constant
//!    `damping_time_constant_s`, bias-corrected while young; `d_f = 1e-6 rad` keeps the
//!    rounding of an exactly polynomial rate from counting). A kink is a disagreement far
//!    beyond what *this* motion usually shows; the fourth power leaves the common ones
//!    alone. The scale is relative because an absolute `d₀` (rad) cannot serve slow and
//!    fast motion both: trial 09's kink (a 100 °/s motion) wanted `d₀ ≤ 0.05 rad`, trial
//!    07's genuine reversals at ~1000 °/s (the rate turning at ~750 rad/s² for 35 ms, at
//!    115.33 s) are cut by it to 8.2° of error; relative to each motion's own `d̄` one
//!    ratio serves both.
//!
//! # Checkpoints and cost
//! A prediction made at `t` can only be scored, or learned from, once `t + h` has been
//! observed, and the averages it feeds change over seconds, so they need not start at every
//! sample. The experts' fits and the damping estimate are recorded at **checkpoints**, one
//! every `score_interval_s` of sample time (the first sample at or after each due time:
//! the same schedule at any sample rate); each checkpoint's predictions are scored at the
//! first sample `h_s` later and learned from at the first samples each anchor horizon
//! later, against the rotation integrated from the gyro meanwhile, and stand for the time
//! to the next checkpoint in the exponential averages (whose time constants are thus
//! unchanged). The autocorrelation moments of the damping estimate are updated at
//! checkpoints, with the newest checkpoint at least `damping_lag_s` old as the lagged
//! one. At most [`CHECKPOINT_CAPACITY`] checkpoints are kept. `score_interval_s = 0` makes
//! every sample a checkpoint.
//!
//! The window experts' fits use the running sums of [`super::fit`], and each window's fit
//! operator is kept while its sample times repeat (a steady rate), so that a fit is a few
//! multiply-adds; the experts are scored on the realised rotation vector by the BCH
//! formula to second order, and the learned gains are solved (nalgebra's Cholesky) every
//! `GAIN_SOLVE_INTERVAL` (4) learning steps. An anchor of horizon `h` learns from every
//! `2⌊h/score_interval_s⌋`-th checkpoint (20, 40, 70, 100 ms: every 2nd, 4th, 6th, 10th at
//! the default 20 ms), so that the realised rotations it learns from do not overlap (pairs
//! that overlap share most of their rotation: the skipped ones add little), and every
//! other of those (`LEARNING_STRIDE_FACTOR`: the gains change over
//! `learn_time_constant_s`, seconds, and half the pairs learn them as well — BROAD 20 ms
//! cross-validated 0.1814°/5.16° → 0.1812°/5.14°), each pair standing for the time to the
//! next; `⟨x xᵀ⟩` is accumulated as its upper triangle, and the 20 ms anchor reuses the
//! scoring's realised rotation of the same checkpoint.
//!
//! So `observe` costs O(1) per sample — the gyro integration and the running sums — plus,
//! per checkpoint, the five window fits, the damping update, the scoring of the six experts
//! and the learning at the four anchors, about 0.6 µs: about 30 ns per sample at 1000 Hz
//! with the default `score_interval_s` (`cargo bench -p otolith --bench prediction`).
//! Counted by callgrind on the simulator's `fast` preset (1000 Hz, 60 s), `observe` takes
//! about 695 instructions per sample: storing the sample with its prefix sums 106, their
//! rebase 72 when made every `W_max` (made every 4 `W_max` now, which cuts the whole
//! update from 2164 to 2120), the learning 142, the checkpoints 122 (of which the window
//! fits 87), the scoring 56, the gyro integration and the rest about 200. The learning's
//! strides, the symmetric accumulation and the shared realised rotation (above) cut
//! `observe` from 654 to 567 instructions per sample (`update_profile 60`; BROAD 20 ms
//! adaptive 0.1798°/5.16° unchanged to 5e-5° of mean, 40–100 ms means within 0.2 %).
//! The tracker's own gyro step handed over ([`Predictor::observe_step`]), no copy of the
//! dropped sample's prefix sums and the halved learning cut it to 447 (docs/speed.md).
//! The window sums made at checkpoints in one pass over the stored rates (no per-sample
//! prefix sums or rebase) were measured dearer at 1000 Hz (2209 per update: 70 samples
//! summed every 20). With the tracker's tilt frame `G` as the integrated attitude
//! ([`Predictor::observe_attitude`]: no quaternion product per sample), the time moments
//! out of the stored samples (the fit operators kept while a window lies in one run of
//! equal intervals with the same count), the per-sample path inlined into the tracker and
//! the checkpoints' work out of line, the predictor costs about 265 instructions per update
//! (docs/speed.md, "The predictor's per-sample path").
//! `predict` makes its fit (the adaptive experts' in O(1), the paper's methods' over the
//! samples in `window_s`) and sub-steps the integration.
//!
//! # Defaults and measurements
//! `selection_power`, `learn_ridge` and `score_time_constant_s` were chosen by
//! leave-one-trial-out cross-validation over the seven BROAD rotation trials (286 Hz, hand
//! motion up to ~1450 °/s; `otolith bench predict --data DIR`, the paper's protocol
//! against the tracker's own estimate), and so was `adaptive_disagreement_ratio`
//! (`otolith bench predict --data DIR --cv --horizon 0.02`, grid ∞, 2, 3, 4, 6, 8): for
//! each trial, the setting best on the other six scores it, the criterion being the mean
//! and the worst error each over constant acceleration's, plus the excess of the worst over
//! constant acceleration's. At 20 ms (constant acceleration 0.2425°/6.22°):
//!
//! | shrink | in sample (pick) | cross-validated (picks) |
//! | --- | --- | --- |
//! | none | 0.1785°/7.03° (trial 09's kink) | — |
//! | absolute `d₀` (grid ∞, 0.05 … 0.2 rad; before) | 0.1797°/4.82° (0.1 rad) | 0.1950°/8.24° (0.1; 0.05 without trial 07) |
//! | relative `k` (now) | 0.1798°/5.16° (4) | 0.1814°/5.16° (4; 3 without trial 07) |
//!
//! Cross-validated the mean is 25.2 % below constant acceleration's and the worst case is
//! lower on every trial. Per `k` (mean/worst over the trials; worst trial): 2 — 0.2026°/7.90°
//! (07, a reversal cut); 3 — 0.1839°/4.91°; 4 — 0.1798°/5.16° (09); 6 — 0.1785°/6.53° (09);
//! 8 — 0.1784°/6.86° (09). With the absolute `d₀` the picks' worst cases ranged
//! 4.82–8.24°, now 4.91–5.16°.

use super::fit::{FitOperator, TimeMoments, ZERO_SUMS};
use super::profile::{damped_big_g, MotionEstimate};
use super::{Predictor, IDENTITY};
use crate::gyro_integration;
use crate::math::{self, gain_from_time_constant};
use nalgebra::{Matrix4, UnitQuaternion, Vector3, Vector4};

/// Checkpoints of the adaptive method kept for the online scoring and learning (a fixed
/// ring buffer): 0.64 s at the default `score_interval_s`, beyond the longest learned
/// horizon. A learned horizon longer than this many checkpoints is not learned (with
/// `score_interval_s` below 1.6 ms at high sample rates).
pub const CHECKPOINT_CAPACITY: usize = 64;

/// Number of Savitzky–Golay window experts of the adaptive method.
pub const ADAPTIVE_WINDOWS: usize = 5;

/// Number of experts of the adaptive method: the window experts and the learned one.
pub const ADAPTIVE_EXPERTS: usize = ADAPTIVE_WINDOWS + 1;

/// Anchor horizons, s, at which the learned expert's gains are fitted.
pub const LEARNED_HORIZONS_S: [f64; 4] = [0.02, 0.04, 0.07, 0.1];

pub(super) const ANCHORS: usize = LEARNED_HORIZONS_S.len();

pub(super) const FEATURES: usize = 4;

/// Index of the short window whose fit feeds the learned expert and the damping estimate.
pub(super) const SHORT_WINDOW: usize = 1;

/// Index of the long window whose fit feeds the learned expert.
pub(super) const LONG_WINDOW: usize = ADAPTIVE_WINDOWS - 1;

/// Expert used until the scores say otherwise (the middle window).
pub(super) const DEFAULT_EXPERT: usize = ADAPTIVE_WINDOWS / 2;

/// A sample this fraction of `score_interval_s` before a checkpoint is due takes it (so
/// that rounding of the sample times does not postpone it by a whole sample).
pub(super) const CHECKPOINT_TOLERANCE: f64 = 1e-3;

/// The window fits (rate, acceleration) of the adaptive experts at one time.
pub(super) type ExpertFits = [(Vector3<f64>, Vector3<f64>); ADAPTIVE_WINDOWS];

/// Where each expert window started at the last fit, and its fit operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WindowCursor {
    /// First sample (sequence number) of each window.
    pub(super) start: [u64; ADAPTIVE_WINDOWS],
    /// The newest sample (sequence number) then.
    pub(super) newest: u64,
    /// Each window's fit operator, kept while its sample times repeat.
    pub(super) operators: [FitOperator; ADAPTIVE_WINDOWS],
    /// The times each operator was made for: the run of equal intervals its window lay in
    /// (`Predictor::run_start`; `u64::MAX` for none), its sample count, and the newest
    /// sample's time before `t_now` (s; half an interval with Euler integration).
    pub(super) runs: [u64; ADAPTIVE_WINDOWS],
    pub(super) counts: [u64; ADAPTIVE_WINDOWS],
    pub(super) offsets_s: [f64; ADAPTIVE_WINDOWS],
}

pub(super) const NEW_CURSOR: WindowCursor = WindowCursor {
    start: [0; ADAPTIVE_WINDOWS],
    newest: 0,
    operators: [FitOperator::ZERO; ADAPTIVE_WINDOWS],
    runs: [u64::MAX; ADAPTIVE_WINDOWS],
    counts: [0; ADAPTIVE_WINDOWS],
    offsets_s: [0.0; ADAPTIVE_WINDOWS],
};

/// What the adaptive method knew at one of its checkpoints (see `score_interval_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Checkpoint {
    /// Time of the sample the checkpoint was taken at, s.
    pub(super) t_s: f64,
    /// The gyro-integrated orientation at that sample (see `Predictor::attitude`).
    pub(super) attitude: UnitQuaternion<f64>,
    /// Rate and acceleration of each window expert at this time.
    pub(super) experts: ExpertFits,
    /// Damping time at this time, s.
    pub(super) damping_s: f64,
}

pub(super) const EMPTY_CHECKPOINT: Checkpoint = Checkpoint {
    t_s: 0.0,
    attitude: IDENTITY,
    experts: [(Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.0)); ADAPTIVE_WINDOWS],
    damping_s: 1.0,
};

/// Exponentially weighted least squares of the learned expert at one anchor horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LearnedAnchor {
    /// `⟨x xᵀ⟩` (rad²).
    pub(super) normal: Matrix4<f64>,
    /// `⟨x y⟩` (rad²).
    pub(super) moment: Vector4<f64>,
    /// The gains solved from `normal` and `moment`: at the first learning step and then
    /// every [`GAIN_SOLVE_INTERVAL`] steps (the sums change over `learn_time_constant_s`,
    /// seconds; the gains in between differ by far less than their noise).
    pub(super) gains: Vector4<f64>,
    /// Learning steps taken.
    pub(super) steps: u64,
    /// Next checkpoint (sequence number) to learn from.
    pub(super) next_sequence: u64,
}

/// Added (in quadrature) to the usual disagreement `d̄`, rad: far below any gyro's noise over
/// a horizon (≈ 1e-4 rad), it only keeps the rounding-level disagreements of an exactly
/// polynomial rate from counting as kinks.
pub(super) const DISAGREEMENT_FLOOR_RAD: f64 = 1e-6;

/// The factor of the learning strides over `⌊h/score_interval_s⌋` (see
/// [`Predictor::strides_for`]).
pub(super) const LEARNING_STRIDE_FACTOR: u64 = 2;

/// Learning steps (checkpoints) between two solves of an anchor's gains.
pub(super) const GAIN_SOLVE_INTERVAL: u64 = 4;

/// The physical prior of the learned gains: damped constant acceleration, short window.
pub(super) const PRIOR_GAINS: Vector4<f64> = Vector4::new(1.0, 1.0, 0.0, 0.0);

/// The anchors bracketing horizon `h` and the interpolation fraction toward the second.
pub(super) fn anchor_bracket(horizon_s: f64) -> (usize, usize, f64) {
    if horizon_s <= LEARNED_HORIZONS_S[0] {
        return (0, 0, 0.0);
    }
    for m in 1..ANCHORS {
        if horizon_s <= LEARNED_HORIZONS_S[m] {
            let a = LEARNED_HORIZONS_S[m - 1];
            let b = LEARNED_HORIZONS_S[m];
            return (m - 1, m, (horizon_s - a) / (b - a));
        }
    }
    (ANCHORS - 1, ANCHORS - 1, 0.0)
}

impl Predictor {
    /// The window experts' fits at the newest sample from the prefix sums, with the
    /// windows' first samples and fit operators taken from `cursor` (and updated).
    pub(super) fn expert_fits(&self, cursor: &mut WindowCursor) -> ExpertFits {
        self.fit_view().expert_fits(cursor)
    }

    /// What the window fits read (borrowed apart from the cursor they update).
    fn fit_view(&self) -> FitView<'_> {
        fit_view!(self)
    }
}

/// The [`FitView`] of a predictor, written once for [`Predictor::fit_view`] and for
/// [`Predictor::checkpoint`], which borrows the predictor's fields apart (its cursor
/// mutably) where a call of `fit_view` would borrow the whole predictor.
macro_rules! fit_view {
    ($predictor:expr) => {
        FitView {
            samples: &$predictor.samples,
            windows_s: &$predictor.windows_s,
            now_s: $predictor.now_s,
            origin_s: $predictor.origin_s,
            prefix_scale: $predictor.prefix_scale,
            prefix_start: $predictor.prefix_start,
            run_start: $predictor.run_start,
            same_times_s: $predictor.same_times_s,
        }
    };
}
use fit_view;

/// The predictor's fields the window fits read, borrowed apart from its [`WindowCursor`]
/// (so that a checkpoint updates the cursor in place instead of copying its 600 bytes out
/// and back: 13 instructions per update at 1 kHz).
struct FitView<'a> {
    samples: &'a super::ring::Ring<super::Stored, { super::HISTORY_CAPACITY }>,
    windows_s: &'a [f64; ADAPTIVE_WINDOWS],
    now_s: f64,
    origin_s: f64,
    prefix_scale: f64,
    prefix_start: u64,
    run_start: u64,
    same_times_s: f64,
}

impl FitView<'_> {
    /// See [`Predictor::expert_fits`].
    fn expert_fits(&self, cursor: &mut WindowCursor) -> ExpertFits {
        let mut out = EMPTY_CHECKPOINT.experts;
        let Some(newest) = self.samples.newest() else { return out };
        let t_now = self.now_s;
        let newest_sequence = self.samples.pushed - 1;
        // A window starts at `prefix_start` (no sums before it) or after a kept sample.
        let oldest = self.samples.oldest_sequence();
        let lowest = if oldest <= self.prefix_start { self.prefix_start } else { (oldest + 1).min(newest_sequence) };
        let scale = self.windows_s[LONG_WINDOW];
        let shift = -(t_now - self.origin_s) * self.prefix_scale;
        let moved = newest_sequence.saturating_sub(cursor.newest);
        cursor.newest = newest_sequence;
        let young = |sequence: u64, window: f64| self.samples.get(sequence).is_some_and(|s| t_now - s.t_s < window);
        let offset_s = t_now - newest.t_s;
        // A window's sums: the newest prefix sums less those before its first sample, in
        // the time of the newest sample.
        let window_sums = |first: u64| {
            let before = if first <= self.prefix_start {
                ZERO_SUMS
            } else {
                self.samples.get(first - 1).map_or(ZERO_SUMS, |s| s.prefix)
            };
            newest.prefix.minus(&before).shifted(shift)
        };
        // Windows whose times are not those of their operator: their first samples. The
        // others are fitted at once (no array of the five windows' sums kept for a second
        // pass: its clearing was a `memset` call per checkpoint); the stale ones once their
        // operators are made, from their sums made again (the same operations).
        let mut stale = [None; ADAPTIVE_WINDOWS];
        for k in 0..ADAPTIVE_WINDOWS {
            let window = self.windows_s[k];
            // At a steady rate the window moved with the samples; else a few steps more.
            let mut first = (cursor.start[k] + moved).clamp(lowest, newest_sequence);
            while first < newest_sequence && !young(first, window) {
                first += 1;
            }
            while first > lowest && young(first - 1, window) {
                first -= 1;
            }
            cursor.start[k] = first;
            // The same times: one run of equal intervals, the same count, the same offset.
            let count = newest_sequence + 1 - first;
            let same = first >= self.run_start
                && cursor.runs[k] == self.run_start
                && cursor.counts[k] == count
                && (offset_s - cursor.offsets_s[k]).abs() <= self.same_times_s;
            if same {
                out[k] = cursor.operators[k].apply(&window_sums(first).r, scale);
            } else {
                stale[k] = Some(first);
                cursor.runs[k] = if first >= self.run_start { self.run_start } else { u64::MAX };
                cursor.counts[k] = count;
                cursor.offsets_s[k] = offset_s;
            }
        }
        if stale.iter().any(Option::is_some) {
            self.make_operators(&stale, cursor);
            for ((fit, first), operator) in out.iter_mut().zip(&stale).zip(&cursor.operators) {
                if let Some(first) = *first {
                    *fit = operator.apply(&window_sums(first).r, scale);
                }
            }
        }
        out
    }

    /// New fit operators for the windows starting at `stale[k]` (`None`: kept), from the
    /// moments of their times summed directly, newest first (the windows are nested: one
    /// pass over the longest of them).
    #[inline(never)]
    fn make_operators(&self, stale: &[Option<u64>; ADAPTIVE_WINDOWS], cursor: &mut WindowCursor) {
        let newest_sequence = self.samples.pushed - 1;
        let mut moments = TimeMoments::ZERO;
        let mut back = 0;
        // Shortest window first: each window's first sample is at or before the previous one's.
        for (operator, first) in cursor.operators.iter_mut().zip(stale) {
            let Some(first) = *first else { continue };
            let count = ((newest_sequence + 1 - first) as usize).min(self.samples.len);
            while back < count {
                moments = moments.plus((self.samples.back(back).t_s - self.now_s) * self.prefix_scale);
                back += 1;
            }
            *operator = moments.operator();
        }
    }
}

impl Predictor {
    /// Records the experts' fits and the damping at the newest sample, the starting point of
    /// predictions scored and learned from later.
    pub(super) fn checkpoint(&mut self, t_s: f64) {
        let attitude = self.attitude;
        let experts = fit_view!(self).expert_fits(&mut self.windows);
        // Both averages below have the damping estimate's time constant: one gain.
        let gain = self
            .checkpoints
            .newest()
            .map(|c| gain_from_time_constant(t_s - c.t_s, self.params.damping_time_constant_s));
        if let Some(gain) = gain {
            self.update_damping(gain, t_s, &experts[SHORT_WINDOW].1);
        }
        let damping_s = self.damping_s();
        if let Some(gain) = gain {
            // The motion's usual disagreement, over the damping estimate's time constant.
            let d = disagreement(&self.params, &experts, Some(damping_s));
            self.disagreement_power += gain * (d * d - self.disagreement_power);
            self.disagreement_weight += gain * (1.0 - self.disagreement_weight);
        }
        // (`Predictor::scheduled` then updates the events' schedule.)
        self.checkpoints.push(Checkpoint { t_s, attitude, experts, damping_s });
        // Keep to the schedule (its rate does not depend on the sample rate), but never
        // let it fall behind the samples.
        let interval = self.params.score_interval_s;
        let due = self.next_checkpoint_s + interval;
        self.next_checkpoint_s = if due > t_s { due } else { t_s + interval };
    }

    /// Updates the autocorrelation moments of the short-window acceleration at a checkpoint
    /// (`gain`: that of `damping_time_constant_s` over the time since the previous one).
    pub(super) fn update_damping(&mut self, gain: f64, t_s: f64, acceleration: &Vector3<f64>) {
        // The newest checkpoint at least `damping_lag_s` old.
        let lag_s = self.params.damping_lag_s;
        let Some(lagged) = self.checkpoints.iter().find(|c| t_s - c.t_s >= lag_s) else {
            return;
        };
        let lag = t_s - lagged.t_s;
        let lagged_product = acceleration.dot(&lagged.experts[SHORT_WINDOW].1);
        self.accel_power += gain * (acceleration.norm_squared() - self.accel_power);
        self.accel_lagged += gain * (lagged_product - self.accel_lagged);
        self.lag_s += gain * (lag - self.lag_s);
    }

    /// The current damping time of the adaptive method, s.
    pub fn damping_s(&self) -> f64 {
        let p = &self.params;
        let floor = p.damping_accel_floor_rad_s2 * p.damping_accel_floor_rad_s2;
        let prior = math::exp(-self.lag_s / p.damping_prior_s);
        let denominator = self.accel_power + floor;
        let rho = if denominator > 0.0 { (self.accel_lagged + floor * prior) / denominator } else { prior };
        // T = −L/ln ρ within [min, max]: ρ ≤ 0 (or NaN) gives the shortest, ρ ≥ 1 the longest.
        if rho.is_nan() || rho <= 0.0 {
            return p.damping_min_s;
        }
        let log_rho = math::ln(rho);
        if log_rho >= 0.0 {
            return p.damping_max_s;
        }
        (-self.lag_s / log_rho).clamp(p.damping_min_s, p.damping_max_s)
    }

    /// The time a learning or scoring pair from checkpoint `sequence` stands for: the time
    /// to the next checkpoint (the schedule's interval while there is none yet).
    pub(super) fn checkpoint_spacing(&self, sequence: u64, t_s: f64) -> f64 {
        self.checkpoints.get(sequence + 1).map_or(self.params.score_interval_s, |next| next.t_s - t_s)
    }

    /// Scores every expert on the checkpoints' predictions that have now reached the score
    /// horizon (`t_s`, `attitude`: the newest sample).
    ///
    /// Returns the last scored checkpoint's sequence number and realised rotation vector,
    /// which the learning at the same horizon reuses.
    pub(super) fn score_experts(&mut self, t_s: f64) -> Option<(u64, Vector3<f64>)> {
        let attitude = self.attitude;
        let mut last = None;
        self.next_score_sequence = self.next_score_sequence.max(self.checkpoints.oldest_sequence());
        loop {
            let sequence = self.next_score_sequence;
            let Some(entry) = self.checkpoints.get(sequence) else { break };
            let horizon = t_s - entry.t_s;
            if horizon < self.params.score_horizon_s {
                break;
            }
            let gains = self.learned_gains(horizon);
            let realised = gyro_integration::log(&(entry.attitude.inverse() * attitude));
            let spacing = self.checkpoint_spacing(sequence, entry.t_s);
            let gain = self.score_gain.get(spacing, self.params.score_time_constant_s);
            let big_g = damped_big_g(horizon, Some(entry.damping_s));
            // The experts' profiles component by component, so that their six errors are
            // computed side by side (two to an instruction: about 15 instructions per update
            // fewer than expert by expert, the same operations).
            let mut rate = [[0.0; ADAPTIVE_EXPERTS]; 3];
            let mut acceleration = [[0.0; ADAPTIVE_EXPERTS]; 3];
            for k in 0..ADAPTIVE_EXPERTS {
                let estimate = expert_profile(&entry.experts, entry.damping_s, k, &gains);
                for i in 0..3 {
                    rate[i][k] = estimate.rate[i];
                    acceleration[i][k] = estimate.acceleration[i];
                }
            }
            let [rx, ry, rz] = [realised.x, realised.y, realised.z];
            for (k, score) in self.scores.iter_mut().enumerate() {
                // The predicted rotation vector over the horizon with the leading coning
                // term, `φ = ω̂h + α̂G + (1/6)(ω̂h) × (α̂G)` (exact to third order for a
                // constant acceleration).
                let [fx, fy, fz] = [rate[0][k] * horizon, rate[1][k] * horizon, rate[2][k] * horizon];
                let [sx, sy, sz] = [acceleration[0][k] * big_g, acceleration[1][k] * big_g, acceleration[2][k] * big_g];
                let px = fx + sx + (fy * sz - fz * sy) * (1.0 / 6.0);
                let py = fy + sy + (fz * sx - fx * sz) * (1.0 / 6.0);
                let pz = fz + sz + (fx * sy - fy * sx) * (1.0 / 6.0);
                // The angle of exp(φ)⁻¹ exp(ρ) = exp(ρ − φ − ½ φ × ρ + …) (BCH to second
                // order; the third-order terms are below |φ|²/12 of it: 0.3 % at 0.2 rad).
                let ex = rx - px - (py * rz - pz * ry) * 0.5;
                let ey = ry - py - (pz * rx - px * rz) * 0.5;
                let ez = rz - pz - (px * ry - py * rx) * 0.5;
                let error = math::sqrt(ex * ex + ey * ey + ez * ez);
                *score += gain * (error - *score);
            }
            last = Some((sequence, realised));
            self.next_score_sequence = sequence + 1;
        }
        last
    }

    /// Learns the gains of the learned expert at each anchor horizon from the checkpoints
    /// that have now reached it (`t_s`, `attitude`: the newest sample); `scored`: the
    /// checkpoint just scored and its realised rotation (see [`Self::score_experts`]).
    ///
    /// An anchor of horizon `h` learns from every `n`-th checkpoint, `n = ⌊h/interval⌋`
    /// ([`Self::strides_for`]): pairs whose horizons overlap share most of their
    /// realised rotation, so the skipped ones add little, and each pair stands for the `n`
    /// intervals to the next one it learns from (the time constant is unchanged).
    pub(super) fn learn(&mut self, t_s: f64, scored: Option<(u64, Vector3<f64>)>) {
        let attitude = self.attitude;
        let oldest = self.checkpoints.oldest_sequence();
        let strides = self.learning_strides;
        for ((((anchor, &anchor_s), &stride), cached_gain), &due_s) in self
            .anchors
            .iter_mut()
            .zip(&LEARNED_HORIZONS_S)
            .zip(&strides)
            .zip(&mut self.learn_gains)
            .zip(&self.anchor_due_s)
        {
            // Not due by the schedule (`Predictor::update_next_event`): the test below would
            // find nothing (the schedule is never later than it, and the re-alignment to the
            // oldest checkpoint is made when the anchor is due).
            if !(t_s >= due_s) {
                continue;
            }
            if anchor.next_sequence < oldest {
                // Keep to the anchor's own grid of checkpoints.
                anchor.next_sequence += (oldest - anchor.next_sequence).div_ceil(stride) * stride;
            }
            while let Some(entry) = self.checkpoints.get(anchor.next_sequence) {
                let horizon = t_s - entry.t_s;
                if horizon < anchor_s {
                    break;
                }
                // Each learning pair stands for the time to the next pair's checkpoint.
                let spacing = self
                    .checkpoints
                    .get(anchor.next_sequence + stride)
                    .map_or(self.params.score_interval_s * stride as f64, |next| next.t_s - entry.t_s);
                let gain = cached_gain.get(spacing, self.params.learn_time_constant_s);
                let realised = match scored {
                    Some((sequence, realised)) if sequence == anchor.next_sequence => realised,
                    _ => gyro_integration::log(&(entry.attitude.inverse() * attitude)),
                };
                let (rate_s, accel_s) = entry.experts[SHORT_WINDOW];
                let (rate_l, accel_l) = entry.experts[LONG_WINDOW];
                let big_g = damped_big_g(horizon, Some(entry.damping_s));
                let short_rotation = rate_s * horizon;
                let short_acceleration = accel_s * big_g;
                // Remove the leading coning term: the gains model the first-order part.
                let target = realised - short_rotation.cross(&short_acceleration) / 6.0;
                // Rows: axes; columns: the features (ω_s h, α_s G, ω_l h, α_l G).
                let x = [short_rotation, short_acceleration, rate_l * horizon, accel_l * big_g];
                // ⟨x xᵀ⟩ is symmetric: the upper triangle, mirrored.
                for i in 0..FEATURES {
                    for j in i..FEATURES {
                        let entry = &mut anchor.normal[(i, j)];
                        *entry += (x[i].dot(&x[j]) - *entry) * gain;
                        anchor.normal[(j, i)] = anchor.normal[(i, j)];
                    }
                    anchor.moment[i] += (x[i].dot(&target) - anchor.moment[i]) * gain;
                }
                if anchor.steps % GAIN_SOLVE_INTERVAL == 0 {
                    anchor.gains = solve_gains(&anchor.normal, &anchor.moment, self.params.learn_ridge);
                }
                anchor.steps += 1;
                anchor.next_sequence += stride;
            }
        }
    }

    /// Each anchor's learning stride in checkpoints, `max(1, ⌊h/interval⌋)` (1 with
    /// `score_interval_s = 0`; see [`Self::learn`]).
    pub(super) fn strides_for(params: &super::PredictionParams) -> [u64; ANCHORS] {
        let interval = params.score_interval_s;
        LEARNED_HORIZONS_S.map(|h| {
            if interval > 0.0 {
                // The cast truncates: the floor of a positive value.
                let stride = ((h / interval) * (1.0 + CHECKPOINT_TOLERANCE)).clamp(1.0, CHECKPOINT_CAPACITY as f64) as u64;
                (stride * LEARNING_STRIDE_FACTOR).min(CHECKPOINT_CAPACITY as u64)
            } else {
                LEARNING_STRIDE_FACTOR
            }
        })
    }

    /// The learned gains for horizon `h`: interpolated between anchors, held beyond.
    pub(super) fn learned_gains(&self, horizon_s: f64) -> Vector4<f64> {
        match anchor_bracket(horizon_s) {
            (a, b, f) if a != b => self.anchors[a].gains * (1.0 - f) + self.anchors[b].gains * f,
            (a, _, _) => self.anchors[a].gains,
        }
    }

    /// The window experts' fits at the newest sample (zero before any sample).
    pub(super) fn current_experts(&self) -> ExpertFits {
        let mut cursor = self.windows;
        self.expert_fits(&mut cursor)
    }

    /// The adaptive method's profile now: the best expert's, or the score-weighted blend.
    pub(super) fn adaptive_estimate(&self, horizon_s: f64) -> MotionEstimate {
        let experts = self.current_experts();
        // The damping moments change at checkpoints only: the newest one has it.
        let damping_s = self.checkpoints.newest().map_or_else(|| self.damping_s(), |c| c.damping_s);
        let gains = self.learned_gains(horizon_s);
        let best = self.selected_expert();
        let power = self.params.selection_power;
        if power == f64::INFINITY {
            let mut out = expert_profile(&experts, damping_s, best, &gains);
            self.shrink_on_disagreement(&mut out, &experts);
            return out;
        }
        // Weights relative to the best score, so that the powers cannot overflow.
        let mut blend = MotionEstimate { damping_s: Some(damping_s), ..MotionEstimate::default() };
        let mut total = 0.0;
        for k in 0..ADAPTIVE_EXPERTS {
            let ratio = self.scores[best] / self.scores[k].max(f64::MIN_POSITIVE);
            let weight = if ratio > 0.0 { positive_power(ratio, power) } else { 0.0 };
            if weight.is_nan() || weight <= 0.0 {
                continue;
            }
            let estimate = expert_profile(&experts, damping_s, k, &gains);
            blend.rate += estimate.rate * weight;
            blend.acceleration += estimate.acceleration * weight;
            total += weight;
        }
        let mut out = if total > 0.0 {
            blend.rate /= total;
            blend.acceleration /= total;
            blend
        } else {
            expert_profile(&experts, damping_s, best, &gains)
        };
        self.shrink_on_disagreement(&mut out, &experts);
        out
    }

    /// Shrinks the profile's acceleration where the shortest and longest windows disagree
    /// far more than the motion usually makes them (idea 4 of the module documentation): by
    /// `1/(1 + (d/(k d̄))⁴)`, `d` their disagreement now (a property of the motion, the same
    /// for every horizon predicted), `d̄` its RMS over the recent checkpoints, `k =
    /// adaptive_disagreement_ratio`. Left alone before the first average.
    fn shrink_on_disagreement(&self, estimate: &mut MotionEstimate, experts: &ExpertFits) {
        let ratio = self.params.adaptive_disagreement_ratio;
        if !ratio.is_finite() || self.disagreement_weight <= 0.0 {
            return;
        }
        let distance = disagreement(&self.params, experts, estimate.damping_s);
        if distance <= 0.0 {
            return;
        }
        let usual = math::sqrt(self.disagreement_power / self.disagreement_weight + DISAGREEMENT_FLOOR_RAD * DISAGREEMENT_FLOOR_RAD);
        let x = distance / (ratio * usual);
        let x2 = x * x;
        estimate.acceleration *= 1.0 / (1.0 + x2 * x2);
    }

    /// Index of the adaptive expert that predicts now: `0 … ADAPTIVE_WINDOWS − 1` are the
    /// window experts (shortest first), `ADAPTIVE_WINDOWS` the learned one.
    pub fn selected_expert(&self) -> usize {
        let mut best = DEFAULT_EXPERT;
        for k in 0..ADAPTIVE_EXPERTS {
            if self.scores[k] < self.scores[best] {
                best = k;
            }
        }
        best
    }

    /// The experts' averaged errors at the score horizon, rad (see [`Self::selected_expert`]).
    pub fn expert_scores_rad(&self) -> [f64; ADAPTIVE_EXPERTS] {
        self.scores
    }

    /// The learned expert's gains at each of [`LEARNED_HORIZONS_S`].
    pub fn learned_gains_at_anchors(&self) -> [[f64; FEATURES]; ANCHORS] {
        let mut out = [[0.0; FEATURES]; ANCHORS];
        for (o, a) in out.iter_mut().zip(&self.anchors) {
            *o = [a.gains[0], a.gains[1], a.gains[2], a.gains[3]];
        }
        out
    }
}

/// The disagreement `d` of the shortest and longest windows (rad): the distance of their
/// first-order rotations over the score horizon `h_s`, `|(ω̂₀ − ω̂_l) h_s + (α̂₀ − α̂_l) G(h_s)|`.
pub(super) fn disagreement(params: &super::PredictionParams, experts: &ExpertFits, damping_s: Option<f64>) -> f64 {
    let horizon_s = params.score_horizon_s;
    let big_g = damped_big_g(horizon_s, damping_s);
    let (rate_short, accel_short) = experts[0];
    let (rate_long, accel_long) = experts[LONG_WINDOW];
    ((rate_short - rate_long) * horizon_s + (accel_short - accel_long) * big_g).norm()
}

/// `x^p` for `x > 0`: by repeated squaring when `p` is a whole number up to 64 (as the
/// default `selection_power`), else `exp(p ln x)`.
pub(super) fn positive_power(x: f64, p: f64) -> f64 {
    if (1.0..=64.0).contains(&p) && p == (p as u32) as f64 {
        let mut n = p as u32;
        let mut base = x;
        let mut out = 1.0;
        while n > 0 {
            if n & 1 == 1 {
                out *= base;
            }
            base *= base;
            n >>= 1;
        }
        out
    } else {
        math::exp(p * math::ln(x))
    }
}

/// The profile of adaptive expert `k` from the window fits `experts` and the damping time:
/// a window's fit, or for `k = ADAPTIVE_WINDOWS` the learned combination with `gains`.
pub(super) fn expert_profile(experts: &ExpertFits, damping_s: f64, k: usize, gains: &Vector4<f64>) -> MotionEstimate {
    let damping_s = Some(damping_s);
    if k < ADAPTIVE_WINDOWS {
        let (rate, acceleration) = experts[k];
        return MotionEstimate { rate, acceleration, damping_s };
    }
    let c = gains;
    let (rate_s, accel_s) = experts[SHORT_WINDOW];
    let (rate_l, accel_l) = experts[LONG_WINDOW];
    MotionEstimate { rate: rate_s * c[0] + rate_l * c[2], acceleration: accel_s * c[1] + accel_l * c[3], damping_s }
}

/// Ridge-regularised least squares `(R + μI) c = r + μ c₀`, `μ = ridge · tr(R)/4`, by
/// nalgebra's Cholesky factorisation (the matrix is symmetric positive definite); the prior
/// `c₀` when it fails.
pub(super) fn solve_gains(normal: &Matrix4<f64>, moment: &Vector4<f64>, ridge: f64) -> Vector4<f64> {
    let mu = ridge * normal.trace() / FEATURES as f64 + 1e-30;
    let regularised = normal + Matrix4::from_diagonal_element(mu);
    match regularised.cholesky() {
        Some(factor) => {
            let c = factor.solve(&(moment + PRIOR_GAINS * mu));
            if c.iter().all(|v| v.is_finite()) {
                c
            } else {
                PRIOR_GAINS
            }
        }
        None => PRIOR_GAINS,
    }
}
