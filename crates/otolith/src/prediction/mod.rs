//! Predictive tracking (paper sec. VII): where the head will be `h` seconds from now.
//!
//! # Model
//! The orientation is `q(t) = world_from_sensor`; the gyro gives the sensor-frame angular
//! velocity ω (rad/s), which integrates by right multiplication, `q̇ = ½ q ⊗ ω`. A prediction
//! for the horizon `h` (s) assumes a rate profile `ω(τ)`, `0 ≤ τ ≤ h`, and returns
//! `q(t + h) = q(t) ⊗ Δ(h)` with `Δ` the exact solution of `Δ̇ = ½ Δ ⊗ ω(τ)` for that profile,
//! computed by sub-steps of the coning-corrected rule (see [`integrate_rate_profile`]).
//!
//! The methods ([`PredictionMethod`]) differ in the profile:
//! * `None` — no prediction (the paper's method 1): `Δ = 1`.
//! * `ConstantRate` — method 2: `ω(τ) = ω̂`, so `Δ = exp(ω̂ h)`.
//! * `ConstantAcceleration` — method 3: `ω(τ) = ω̂ + α̂ τ`; to third order this is the
//!   Magnus expansion `φ = ω̂h + ½α̂h² + (1/12)(ω̂h)×(α̂h²)`, the sub-steps make it exact
//!   to rounding for large angles too.
//! * `Adaptive` — this module's own method (not in the paper), described below.
//!
//! # Parts
//! | module | concept |
//! | --- | --- |
//! | [`params`] | [`PredictionMethod`] and [`PredictionParams`] |
//! | [`profile`] | the rate profile `ω(τ)` ([`MotionEstimate`]) and its integration on SO(3) |
//! | [`fit`] | the Savitzky–Golay fits of `ω̂` and `α̂` and their solvers |
//! | [`adaptive`] | the adaptive method: damping, window experts, learned expert, checkpoints |
//! | `ring` | the fixed ring buffer of samples and checkpoints |
//!
//! # Shortening the horizon for slow rotations
//! Noise in ω̂ and α̂ makes the predicted view shake when the head is nearly still. As in the
//! paper, the horizon is shortened for slow rotations: with `slow_rate_rad_s = r_s > 0`,
//! the horizon used is `h · s(|ω̂|/r_s)` with the smooth ramp `s(x) = 3x² − 2x³` for
//! `x < 1` and `1` above (`r_s = 0` turns it off). Measured with `otolith bench predict`
//! (`jitter_deg`: the RMS sample-to-sample change of the prediction minus that of the
//! estimate it predicts, below 30 °/s; simulator seed 1, 30 s), the adaptive method's
//! jitter over no prediction's at 20/40/60/100 ms:
//!
//! | `r_s`, rad/s | `still` preset | `slow` preset | BROAD rotation, 20 ms mean/worst |
//! | --- | --- | --- | --- |
//! | 0 | 1.06/1.51/2.64/6.40 | 1.07/1.56/2.60/5.37 | 0.1789°/7.03° |
//! | 0.05 | 1.00/1.00/1.00/1.00 | 1.00/1.04/1.19/1.77 | 0.1787°/7.03° |
//! | 0.1 (default) | 1.00/1.00/1.00/1.00 | 0.99/1.01/1.09/1.50 | 0.1786°/7.03° |
//!
//! The moving samples of BROAD turn faster than `r_s`, so its accuracy is unchanged (the
//! BROAD column was measured before the adaptive method's disagreement shrink and the
//! tracker's held readings; with both, 0.180°/5.16°, and the jitter ratios are unchanged).
//!
//! # What is predicted
//! The tracker's own estimate `h` later (the paper's evaluation): the predictor follows the
//! tracker's integration rule ([`Predictor::for_integration`]). With the default
//! [`IntegrationMethod::Euler`] a reading is the mean rate over the interval ending at it,
//! so the fits place it at the middle of that interval, half a sample before its time
//! stamp, and the realised rotations the adaptive method learns from are integrated by the
//! same rule as the estimate. Measured on the seven BROAD rotation trials (286 Hz,
//! `otolith bench predict`, 20 ms): the adaptive method's mean error 0.219° → 0.173° (the
//! fit placed at the time stamp, and realised rotations by the coning rule, made it
//! predict a rotation the estimate does not make).
//!
//! # Inputs and failure modes
//! [`Predictor::observe`] takes the calibrated sensor-frame rate of a good sample with its
//! time; a sample with a non-finite value or a time not after the previous one is ignored,
//! and a gap longer than `max_gap_s` clears the history. A reading equal on every axis to
//! the previous one is a held (re-sent) value: integrated, as the tracker does, but not
//! fitted (BROAD has a few during motion, e.g. four equal readings at 349 °/s). The tracker
//! compares its raw readings ([`Predictor::observe_reading`]): its calibrated rates differ at
//! every sample as the gyro bias is re-estimated, so comparing them found no held reading,
//! and trial 06's four were fitted as a rate that stops and jumps (the adaptive method's
//! worst there 7.46° → 4.82° at 20 ms, constant acceleration's 5.94° → 5.05°). [`Predictor::predict`] rejects a
//! negative or non-finite horizon (`Error::InvalidParameter { field: "horizon_s", .. }`),
//! flags a horizon above [`LONG_HORIZON_S`] as `long_horizon`, and always returns a unit
//! quaternion: with no sample observed yet it returns the current orientation.

pub mod adaptive;
pub mod fit;
pub mod params;
pub mod profile;
mod ring;
#[cfg(test)]
mod tests;

pub use adaptive::{ADAPTIVE_EXPERTS, ADAPTIVE_WINDOWS, CHECKPOINT_CAPACITY, LEARNED_HORIZONS_S};
pub use fit::MAX_ORDER;
pub use params::{PredictionMethod, PredictionParams};
pub use profile::{integrate_rate_profile, MotionEstimate};

use adaptive::{
    Checkpoint, LearnedAnchor, WindowCursor, ANCHORS, NEW_CURSOR, CHECKPOINT_TOLERANCE, DEFAULT_EXPERT, EMPTY_CHECKPOINT, LONG_WINDOW,
    PRIOR_GAINS,
};
use fit::{fit_nested, RateSums, ZERO_SUMS};
use ring::Ring;
use crate::gyro_integration::{self, IntegrationMethod};
use crate::math::CachedGain;
use crate::sample::is_finite3;
use crate::Error;
use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3, Vector4};

/// Samples kept for the fits (a fixed ring buffer). Windows longer than this many samples
/// are truncated to it (the adaptive experts' to one fewer: a window's sums are the
/// difference of its newest sample's prefix sums and its first sample's predecessor's,
/// which must still be kept; at 1 kHz the longest default window has 70 samples).
pub const HISTORY_CAPACITY: usize = 128;

/// The prefix sums' origin moves once it is `REBASE_WINDOWS · W_max` old: each rebase
/// re-sums the longest window, so rarer rebases cost less per sample, while `|u| ≤
/// REBASE_WINDOWS` keeps the cancellation of the window differences near rounding.
const REBASE_WINDOWS: f64 = 4.0;
/// Sample intervals closer than `SAME_TIMES · W_max` are the same (see
/// `Predictor::run_start`): far below any clock's jitter, it only absorbs the rounding of
/// sample times (at 1 kHz and t = 600 s an interval is known to 1e-13 s, 1.6e-12 `W_max`);
/// over a window of n samples the times then differ from the operator's by at most n·1e-11
/// `W_max`, as close as two computations of the same moments from prefix sums were.
const SAME_TIMES: f64 = 1e-11;
/// A horizon above this (s) is allowed but flagged as `long_horizon`.
pub const LONG_HORIZON_S: f64 = 1.0;

/// A predicted orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Predicted `world_from_sensor` at the end of the horizon (unit quaternion).
    pub world_from_sensor: UnitQuaternion<f64>,
    /// The horizon asked for, s (before any shortening for slow rotations).
    pub horizon_s: f64,
    /// True when the horizon is above [`LONG_HORIZON_S`]: allowed, but far beyond what
    /// motion prediction can do.
    pub long_horizon: bool,
}

/// One observed sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stored {
    /// Time the reading stands for, s: the sample time, or with Euler integration the middle
    /// of the interval the reading averages (see [`Predictor::for_integration`]).
    t_s: f64,
    /// Calibrated rate, rad/s.
    rate: Vector3<f64>,
    /// The quadratic fit's right-hand sides summed over the samples from
    /// `Predictor::prefix_start` to this one, in `u = (t − origin_s)/W_max`; a window's sums
    /// are the difference of two of these.
    prefix: RateSums,
}

const IDENTITY: UnitQuaternion<f64> = UnitQuaternion::new_unchecked(Quaternion::new(1.0, 0.0, 0.0, 0.0));

const EMPTY_SAMPLE: Stored = Stored { t_s: 0.0, rate: Vector3::new(0.0, 0.0, 0.0), prefix: ZERO_SUMS };

/// Recent rates and what the adaptive method has learned about the motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    params: PredictionParams,
    /// The tracker's integration rule, which the realised rotations and the readings' times
    /// follow.
    integration: IntegrationMethod,
    /// Time of the newest sample, s (NaN before the first).
    now_s: f64,
    /// Rate of the newest sample, rad/s.
    rate: Vector3<f64>,
    /// Raw gyro reading of the newest sample (see [`Predictor::observe_reading`]).
    reading: Vector3<f64>,
    /// Gyro-integrated orientation since the history started (local frame; unit to
    /// rounding, renormalised at each checkpoint and every 64 samples): the realised
    /// rotation between two checkpoints or samples is `attitude_a⁻¹ attitude_b`.
    attitude: UnitQuaternion<f64>,
    /// Samples integrated since the history started.
    integrated: u64,
    windows_s: [f64; ADAPTIVE_WINDOWS],
    samples: Ring<Stored, HISTORY_CAPACITY>,
    /// Origin of the prefix sums' time `u = (t − origin_s)/W_max`, s; moved to the newest
    /// sample once it is `REBASE_WINDOWS · W_max` old (so that `|u| ≤ 4` where it is used).
    origin_s: f64,
    /// `1/W_max`, 1/s.
    prefix_scale: f64,
    /// First sample (sequence number) counted in the prefix sums.
    prefix_start: u64,
    /// First stored sample (sequence number) of the newest run of equal sample intervals:
    /// each interval after it within `same_times_s` of `run_interval_s`. A window of the
    /// same count within one run has the same times relative to its newest sample (to
    /// `same_times_s` an interval), so it keeps its fit operator.
    run_start: u64,
    /// The interval between stored samples of that run, s (NaN before its second sample).
    run_interval_s: f64,
    /// `SAME_TIMES · W_max`, s: intervals this close are equal (see `run_start`).
    same_times_s: f64,
    /// The expert windows at the newest checkpoint.
    windows: WindowCursor,
    checkpoints: Ring<Checkpoint, CHECKPOINT_CAPACITY>,
    /// Time from which the next checkpoint is due, s.
    next_checkpoint_s: f64,
    /// Time from which a checkpoint may have reached its score or a learned horizon, s.
    next_event_s: f64,
    /// The same for each anchor's learning alone (`Predictor::learn` skips an anchor before
    /// it; ∞: none waiting).
    anchor_due_s: [f64; ANCHORS],
    /// The earlier of the two (the checkpoint's less its tolerance): the one test a sample
    /// makes (−∞ for a new history, whose first sample is a checkpoint).
    next_scheduled_s: f64,
    /// Exponentially averaged `α·α` and `α(t)·α(t−L)` (rad²/s⁴) and their lag (s).
    accel_power: f64,
    accel_lagged: f64,
    lag_s: f64,
    /// Exponentially averaged squared disagreement `d²` of the windows (rad², see
    /// `adaptive_disagreement_ratio`), and the weight that average has gathered (< 1, for
    /// the bias correction of a young average).
    disagreement_power: f64,
    disagreement_weight: f64,
    /// Averaged angular error of each expert at the score horizon, rad.
    scores: [f64; ADAPTIVE_EXPERTS],
    /// The scores' and each anchor's learning gain, kept while the checkpoints' spacing
    /// repeats (to `GAIN_DT_TOLERANCE`: an `expm1` or a series of ten terms saved per
    /// scoring and learning step, about 4 instructions per update at 1 kHz).
    score_gain: CachedGain,
    learn_gains: [CachedGain; ANCHORS],
    /// Next checkpoint (sequence number) to score.
    next_score_sequence: u64,
    anchors: [LearnedAnchor; ANCHORS],
    /// Checkpoints between two learning pairs of each anchor (see `Predictor::learn`).
    learning_strides: [u64; ANCHORS],
}

impl Predictor {
    /// A predictor with validated parameters and no history, for a tracker integrating the
    /// gyro by the default [`IntegrationMethod`].
    pub fn new(params: PredictionParams) -> Result<Self, Error> {
        Self::for_integration(params, IntegrationMethod::default())
    }

    /// A predictor for a tracker integrating the gyro by `integration`: it predicts that
    /// tracker's estimate. Its realised rotations are integrated by the same rule, and a
    /// reading stands for the time that rule gives it: with [`IntegrationMethod::Euler`] a
    /// reading is the mean rate over the interval ending at it, so it is fitted at the
    /// middle of that interval (half a sample before its time stamp: at 286 Hz and 100 rad/s²
    /// the constant-acceleration prediction over 20 ms would otherwise lag by 0.1°); with
    /// the other rules at its time stamp.
    pub fn for_integration(params: PredictionParams, integration: IntegrationMethod) -> Result<Self, Error> {
        params.validate()?;
        let mut scores = [1.0; ADAPTIVE_EXPERTS];
        scores[DEFAULT_EXPERT] = 0.999;
        let anchor = LearnedAnchor {
            normal: Matrix4::zeros(),
            moment: Vector4::zeros(),
            gains: PRIOR_GAINS,
            steps: 0,
            next_sequence: 0,
        };
        Ok(Self {
            params,
            integration,
            now_s: f64::NAN,
            rate: Vector3::zeros(),
            reading: Vector3::zeros(),
            attitude: IDENTITY,
            integrated: 0,
            windows_s: params.adaptive_windows_s(),
            samples: Ring::new(EMPTY_SAMPLE),
            origin_s: 0.0,
            prefix_scale: 1.0 / params.adaptive_window_max_s,
            prefix_start: 0,
            run_start: 0,
            run_interval_s: f64::NAN,
            same_times_s: SAME_TIMES * params.adaptive_window_max_s,
            windows: NEW_CURSOR,
            checkpoints: Ring::new(EMPTY_CHECKPOINT),
            next_checkpoint_s: f64::NEG_INFINITY,
            next_event_s: f64::INFINITY,
            anchor_due_s: [f64::INFINITY; ANCHORS],
            next_scheduled_s: f64::NEG_INFINITY,
            accel_power: 0.0,
            accel_lagged: 0.0,
            lag_s: params.damping_lag_s,
            disagreement_power: 0.0,
            disagreement_weight: 0.0,
            scores,
            score_gain: CachedGain::default(),
            learn_gains: [CachedGain::default(); ANCHORS],
            next_score_sequence: 0,
            anchors: [anchor; ANCHORS],
            learning_strides: Self::strides_for(&params),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &PredictionParams {
        &self.params
    }

    /// Forgets the sample history (e.g. after a gap or a re-initialisation) but keeps what
    /// the adaptive method learned about the motion (scores, damping, learned gains).
    pub fn reset(&mut self) {
        self.samples.clear();
        self.checkpoints.clear();
        self.now_s = f64::NAN;
        self.attitude = IDENTITY;
        self.integrated = 0;
        let next = self.checkpoints.pushed;
        for anchor in self.anchors.iter_mut() {
            anchor.next_sequence = next;
        }
        self.next_score_sequence = next;
        self.next_checkpoint_s = f64::NEG_INFINITY;
        self.next_event_s = f64::INFINITY;
        self.anchor_due_s = [f64::INFINITY; ANCHORS];
        self.next_scheduled_s = f64::NEG_INFINITY;
    }

    /// Forgets everything: as new.
    pub fn reset_learning(&mut self) {
        if let Ok(fresh) = Self::for_integration(self.params, self.integration) {
            *self = fresh;
        }
    }

    /// Number of samples in the history.
    pub fn history_len(&self) -> usize {
        self.samples.len
    }

    /// Time of the newest observed sample, s.
    pub fn last_time_s(&self) -> Option<f64> {
        (!self.now_s.is_nan()).then_some(self.now_s)
    }

    /// Feeds one calibrated sensor-frame rate (rad/s) at time `t_s` (s). Samples with a
    /// non-finite value or a time not after the previous sample are ignored; a gap above
    /// `max_gap_s` clears the history first. A rate equal to the previous one is a held
    /// reading (see [`Self::observe_reading`]).
    pub fn observe(&mut self, t_s: f64, rate: &Vector3<f64>) {
        self.observe_reading(t_s, rate, rate);
    }

    /// [`Self::observe`] with the raw gyro reading the rate was calibrated from: a reading
    /// equal on every axis to the previous one is a held (re-sent) value. The tracker passes
    /// it because its calibrated rates differ from sample to sample (the gyro bias is
    /// re-estimated at every sample), so a held reading is only seen in the raw values.
    pub fn observe_reading(&mut self, t_s: f64, rate: &Vector3<f64>, reading: &Vector3<f64>) {
        self.observe_step(t_s, rate, reading, None);
    }

    /// [`Self::observe_reading`] with the caller's own integration step: `step = (from_s,
    /// exp(φ))`, the rotation the caller integrated from its sample at `from_s` to this one by
    /// the predictor's rule ([`Self::for_integration`]) and rates. It is used when `from_s` is
    /// the predictor's newest sample (the rates and the interval are then the predictor's
    /// own), so that the tracker's step is not computed twice; otherwise the predictor
    /// integrates as in [`Self::observe_reading`]. The result is the same either way.
    pub fn observe_step(
        &mut self,
        t_s: f64,
        rate: &Vector3<f64>,
        reading: &Vector3<f64>,
        step: Option<(f64, &UnitQuaternion<f64>)>,
    ) {
        let Some(dt) = self.admit(t_s, rate) else { return };
        if let Some(dt) = dt {
            // The tracker's step; renormalised at checkpoints and every 64 samples.
            self.attitude *= match step {
                Some((from_s, delta)) if from_s == self.now_s => *delta,
                _ => gyro_integration::exp(&gyro_integration::rotation_vector(self.integration, &self.rate, rate, dt)),
            };
            self.integrated += 1;
            if self.integrated % 64 == 0 {
                self.attitude.renormalize_fast();
            }
        }
        self.record(t_s, rate, reading, dt);
        if self.is_scheduled(t_s) {
            self.scheduled(t_s);
        }
    }

    /// [`Self::observe_reading`] for a caller that integrates this predictor's steps itself
    /// and keeps the product: `attitude` is the caller's gyro-integrated orientation after
    /// this sample's step (any frame fixed over the history; the tracker passes tilt's
    /// inertial-frame `G`, which integrates the estimate's own dead-reckoning steps and is
    /// never turned by a correction). The realised rotations the adaptive method scores and
    /// learns from are then `attitude_a⁻¹ attitude_b` of the caller's, read at checkpoints
    /// and scoring events only: no quaternion product per sample (about 50 instructions per
    /// update at 1 kHz, docs/speed.md). The same gyro steps give the same realised rotations
    /// to rounding; a caller that integrates a step the predictor is not given (the
    /// tracker's held rate at a rejected gyro sample) or skips one (the first sample after
    /// a tracker gap) has it in its realised rotations, as its estimate has. Use either this
    /// or the other `observe` methods over one history, not both.
    #[inline(always)]
    pub fn observe_attitude(&mut self, t_s: f64, rate: &Vector3<f64>, reading: &Vector3<f64>, attitude: &UnitQuaternion<f64>) {
        let Some(dt) = self.admit(t_s, rate) else { return };
        self.record(t_s, rate, reading, dt);
        if self.is_scheduled(t_s) {
            self.attitude = *attitude;
            self.scheduled(t_s);
        }
    }

    /// The checks of a sample and a gap's reset: `None` when the sample is ignored (a
    /// non-finite value, a time not after the previous sample's), else the interval since
    /// the previous sample (`None` for the first sample of a history).
    #[inline(always)]
    fn admit(&mut self, t_s: f64, rate: &Vector3<f64>) -> Option<Option<f64>> {
        // The usual sample first: after the newest by at most `max_gap_s` (finite, validated),
        // which makes `t_s` finite without its own test (a NaN `now_s`, before the first
        // sample, fails it); the others go to the full checks below.
        let dt = t_s - self.now_s;
        if dt > 0.0 && dt <= self.params.max_gap_s {
            return is_finite3(rate).then_some(Some(dt));
        }
        self.admit_unusual(t_s, rate)
    }

    /// [`Self::admit`] for a sample that is not the usual one: the first of a history, one
    /// after a gap, or one to ignore. Out of the per-sample path.
    #[cold]
    #[inline(never)]
    fn admit_unusual(&mut self, t_s: f64, rate: &Vector3<f64>) -> Option<Option<f64>> {
        if !t_s.is_finite() || !is_finite3(rate) {
            return None;
        }
        if self.now_s.is_nan() {
            return Some(None);
        }
        let dt = t_s - self.now_s;
        if dt <= 0.0 {
            return None;
        }
        if dt > self.params.max_gap_s {
            self.reset();
            return Some(None);
        }
        Some(Some(dt))
    }

    /// Takes an admitted sample into the history (`dt`: see [`Self::admit`]).
    #[inline(always)]
    fn record(&mut self, t_s: f64, rate: &Vector3<f64>, reading: &Vector3<f64>, dt: Option<f64>) {
        let mut reading_s = t_s;
        let mut held = false;
        if let Some(dt) = dt {
            if self.integration == IntegrationMethod::Euler {
                reading_s -= 0.5 * dt;
            }
            // A reading equal on every axis to the previous one is a held (re-sent)
            // value, not a measurement: integrated as the tracker does, not fitted.
            held = *reading == self.reading;
        }
        self.now_s = t_s;
        self.rate = *rate;
        self.reading = *reading;
        if !held {
            self.store(reading_s, rate);
        }
    }

    /// Whether a checkpoint or a scoring or learning event is due at `t_s`.
    #[inline(always)]
    fn is_scheduled(&self, t_s: f64) -> bool {
        t_s >= self.next_scheduled_s
    }

    /// The checkpoint and the scoring and learning due at `t_s` (see [`Self::is_scheduled`]):
    /// at one sample in several, so not inlined into the per-sample path.
    #[inline(never)]
    fn scheduled(&mut self, t_s: f64) {
        // The first sample of a history is a checkpoint, then one every `score_interval_s`.
        let tolerance = CHECKPOINT_TOLERANCE * self.params.score_interval_s;
        let checkpointed = self.checkpoints.len == 0 || t_s >= self.next_checkpoint_s - tolerance;
        if checkpointed {
            self.attitude.renormalize_fast();
            self.checkpoint(t_s);
        }
        // Tested against the events known before this sample's checkpoint: the checkpoint
        // only adds events after `t_s` and, pushing out the oldest, moves others later, so
        // every event due now is due by that schedule too (one that is not due any more
        // makes the scoring and learning find nothing, their own tests being exact). The
        // schedule is then made once, after both (not at the checkpoint and again here:
        // 5 instructions per update at 1 kHz).
        let due = t_s >= self.next_event_s;
        if due {
            let scored = self.score_experts(t_s);
            self.learn(t_s, scored);
        }
        if checkpointed || due {
            self.update_next_event();
        }
        self.next_scheduled_s = (self.next_checkpoint_s - tolerance).min(self.next_event_s);
    }

    /// Sets `next_event_s` from the oldest checkpoints waiting to be scored and learned from
    /// (a little early: the exact test is made then).
    fn update_next_event(&mut self) {
        let oldest = self.checkpoints.oldest_sequence();
        let mut next = f64::INFINITY;
        if let Some(c) = self.checkpoints.get(self.next_score_sequence.max(oldest)) {
            next = c.t_s + self.params.score_horizon_s;
        }
        for ((anchor, &anchor_s), due_s) in self.anchors.iter().zip(&LEARNED_HORIZONS_S).zip(&mut self.anchor_due_s) {
            let due = self.checkpoints.get(anchor.next_sequence.max(oldest)).map_or(f64::INFINITY, |c| c.t_s + anchor_s);
            *due_s = early(due);
            next = next.min(due);
        }
        self.next_event_s = early(next);
    }

    /// Stores a sample with its prefix sums (moving their origin when due).
    #[inline(always)]
    fn store(&mut self, t_s: f64, rate: &Vector3<f64>) {
        let longest = self.windows_s[LONG_WINDOW];
        let newest = self.samples.newest();
        // A new run of equal intervals unless this one is the run's (NaN: a new run).
        let interval = newest.map_or(f64::NAN, |n| t_s - n.t_s);
        if !((interval - self.run_interval_s).abs() <= self.same_times_s) {
            self.run_start = self.samples.pushed;
            // The run's interval is its first: the run's times stay within `same_times_s`
            // an interval of a regular grid, without drifting.
            self.run_interval_s = interval;
        }
        let (rebase, prefix) = match newest {
            Some(newest) if t_s - self.origin_s <= REBASE_WINDOWS * longest => {
                (false, newest.prefix.plus((t_s - self.origin_s) * self.prefix_scale, rate))
            }
            _ => (true, ZERO_SUMS),
        };
        self.samples.push(Stored { t_s, rate: *rate, prefix });
        if rebase {
            self.rebase_prefix(t_s);
        }
    }

    /// Recomputes the prefix sums with the origin at `t_s` (the newest sample), from the
    /// first sample of the longest window on: no window reaches further back until the
    /// next rebase.
    // Once every 4 `W_max`: not inlined into the per-sample path.
    #[inline(never)]
    fn rebase_prefix(&mut self, t_s: f64) {
        let longest = self.windows_s[LONG_WINDOW];
        let newest = self.samples.pushed - 1;
        // The first kept sample younger than the longest window (the newest if none is
        // older): the stored times increase (`admit` takes only a time after the newest),
        // so the test is true of the older samples and false of the younger ones, and the
        // bisection finds what a scan from the oldest found, in 7 steps instead of ~60.
        let (mut start, mut end) = (self.samples.oldest_sequence(), newest);
        while start < end {
            let middle = start + (end - start) / 2;
            if self.samples.get(middle).is_some_and(|s| t_s - s.t_s >= longest) {
                start = middle + 1;
            } else {
                end = middle;
            }
        }
        self.origin_s = t_s;
        self.prefix_start = start;
        let prefix_scale = self.prefix_scale;
        let mut sums = ZERO_SUMS;
        for sample in self.samples.from_mut(start) {
            sums = sums.plus((sample.t_s - t_s) * prefix_scale, &sample.rate);
            sample.prefix = sums;
        }
    }

    fn rate_samples(&self) -> impl Iterator<Item = (f64, &Vector3<f64>)> + '_ {
        self.samples.iter().map(|s| (s.t_s, &s.rate))
    }

    /// The `ConstantRate`/`ConstantAcceleration` fit (rate, acceleration) at the newest
    /// sample (zero before any sample).
    fn main_fit(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self.last_time_s() {
            Some(t_s) => {
                let [fit] = fit_nested(self.rate_samples(), t_s, &[self.params.window_s], self.params.order);
                fit
            }
            None => (Vector3::zeros(), Vector3::zeros()),
        }
    }

    /// The rate profile `method` assumes now for a horizon of `horizon_s` (the learned
    /// expert's gains depend on the horizon); `None` before the first sample. The fits are
    /// made here, from the stored samples.
    pub fn estimate(&self, method: PredictionMethod, horizon_s: f64) -> Option<MotionEstimate> {
        if self.samples.len == 0 {
            return None;
        }
        Some(match method {
            PredictionMethod::None => MotionEstimate::default(),
            PredictionMethod::ConstantRate => {
                let (rate, _) = self.main_fit();
                MotionEstimate { rate, acceleration: Vector3::zeros(), damping_s: None }
            }
            PredictionMethod::ConstantAcceleration => {
                let (rate, acceleration) = self.main_fit();
                MotionEstimate { rate, acceleration, damping_s: None }
            }
            PredictionMethod::Adaptive => self.adaptive_estimate(horizon_s),
        })
    }

    /// Predicts with the configured method (see [`Self::predict_with`]).
    pub fn predict(&self, world_from_sensor: &UnitQuaternion<f64>, horizon_s: f64) -> Result<Prediction, Error> {
        self.predict_with(self.params.method, world_from_sensor, horizon_s)
    }

    /// The orientation `horizon_s` seconds after the newest sample, from the orientation
    /// `world_from_sensor` at that sample, by `method`. A negative or non-finite horizon
    /// is an error; above [`LONG_HORIZON_S`] the result is flagged. Always a unit
    /// quaternion; before any sample it is `world_from_sensor`.
    pub fn predict_with(
        &self,
        method: PredictionMethod,
        world_from_sensor: &UnitQuaternion<f64>,
        horizon_s: f64,
    ) -> Result<Prediction, Error> {
        if !(horizon_s.is_finite() && horizon_s >= 0.0) {
            return Err(Error::InvalidParameter { field: "horizon_s", reason: "must be finite and >= 0" });
        }
        let long_horizon = horizon_s > LONG_HORIZON_S;
        let mut predicted = *world_from_sensor;
        if method != PredictionMethod::None {
            if let Some(estimate) = self.estimate(method, horizon_s) {
                let horizon = horizon_s * self.slow_rate_factor(&estimate.rate);
                if horizon > 0.0 {
                    let delta = integrate_rate_profile(&estimate, horizon);
                    let q = UnitQuaternion::new_normalize(world_from_sensor.into_inner() * delta.into_inner());
                    if q.coords.iter().all(|v| v.is_finite()) {
                        predicted = q;
                    }
                }
            }
        }
        Ok(Prediction { world_from_sensor: predicted, horizon_s, long_horizon })
    }

    /// The horizon factor `s(|ω|/slow_rate_rad_s)` (1 when the ramp is off).
    fn slow_rate_factor(&self, rate: &Vector3<f64>) -> f64 {
        let slow = self.params.slow_rate_rad_s;
        if slow <= 0.0 {
            return 1.0;
        }
        let x = rate.norm() / slow;
        if x >= 1.0 {
            1.0
        } else {
            x * x * (3.0 - 2.0 * x)
        }
    }
}

/// A due time `t` made a little early (`t − 10⁻¹²(1 + |t|)`): the exact test is made when it
/// is reached, so rounding of the sample times cannot postpone an event by a sample. ∞ (no
/// event waiting) stays ∞, which no time reaches (not NaN: the state compares equal to itself).
#[inline]
fn early(t_s: f64) -> f64 {
    if t_s < f64::INFINITY {
        t_s - 1e-12 * (1.0 + t_s.abs())
    } else {
        t_s
    }
}
