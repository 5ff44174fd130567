//! Tilt correction from gravity (paper sec. V, eq. 8–10), with the accelerometer averaged
//! in an almost-inertial frame.
//!
//! Model: the accelerometer reads the specific force `a = a_g + a_l` (m/s², sensor frame):
//! gravity's reaction, `g` along up, plus the head's linear acceleration `a_l`. Averaged in
//! an inertial frame, `a_l` averages out (eq. 9: its mean over n samples is the change of
//! velocity over n samples, `O(1/n)`), so the average points up.
//!
//! Frames: the estimate is `q = C ⊗ G`, where `G` (`inertial_from_sensor`) is the gyro's
//! dead reckoning alone (eq. 2, every step `G ← G ⊗ exp(φ)`) and `C` (`world_from_inertial`)
//! everything the corrections did (tilt, yaw, heading alignment). The frame of `G`, *I*,
//! turns only as the gyro errs, so it is almost inertial; and it is never turned by a
//! correction. The accelerometer is rotated into it, `a_I = G ⊗ a` (eq. 8), and low-passed
//! there by a second-order Butterworth filter with time constant τ
//! (`average_time_constant_s`; [`crate::low_pass`]: its delay at low frequencies is τ, it
//! is the same at any rate, and during the first τ seconds it holds the running mean of
//! `a_I`, so it settles at once from the first sample).
//!
//! The low-passed gravity in the world frame, `ĝ = C ⊗ LP(a_I) = q ⊗ G* ⊗ LP(a_I)`, gives
//! the tilt error `φ = ∠(ĝ, up)` about the horizontal tilt axis `t = ĝ × up` (the paper's
//! `(â_z, 0, −â_x)` in its y-up frame). The complementary filter of eq. 10 rotates the
//! estimate from the left, in the world frame, `q ← q(t, α φ) ⊗ q` with
//! `α = 1 − exp(−Δt/τ_c)` (`time_constant_s` = τ_c, rate-independent); τ_c = 0 applies the
//! whole correction, so that the estimate's inclination is the low-passed gravity's and τ
//! is the only time constant. Because the average lives in *I*, a yaw correction or a
//! heading alignment (which turn `C`) cannot disturb it (beyond the paper).
//!
//! As the paper says, samples that "differ significantly from the previous measurements"
//! are not trusted: at a sample whose norm is far from g, or that differs strongly from the
//! recent (low-passed) accelerometer, no correction is made (the sample still enters the
//! average, which eq. 9 needs whole). The change test compares in the frame *I*, where a
//! correction of `C` cannot look like a change of the reading.
//!
//! Rate (beyond the paper): the low-pass and the correction run every
//! `correction_interval_s` (default 20 ms), not at every sample. Each sample's `a_I` enters
//! a sum, and the low-pass takes the interval's mean over the interval's length (the
//! average of eq. 9 still holds every sample); the correction is then made at the first
//! sample the gates pass. Between corrections `C` does not turn (bar yaw, about up), so the
//! estimate's inclination error is what the low-pass moved in one interval: a cutoff of
//! `√2/τ` rad/s moves it by a few µrad per 20 ms. During the low-pass' first τ, while its
//! running mean still moves fast (from the first reading's error), both run at every
//! sample. The interval is in seconds, so the corrections are the same at any sample rate;
//! 0 corrects at every sample.

use crate::error::{require_non_negative, require_positive};
use crate::low_pass::{LowPass, LowPassCoefficients};
use crate::{math, Error, STANDARD_GRAVITY};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Parameters of tilt correction. Units in the names; defaults in the docs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TiltParams {
    /// Time constant τ_c of the correction towards the low-passed gravity, s; 0 applies the
    /// whole correction at every sample. Default 0.
    pub time_constant_s: f64,
    /// A sample whose norm differs from `gravity_mps2` by more than this is not used, m/s².
    /// Default 20.0: linear acceleration averages out instead of being rejected, and only
    /// gross readings (impacts) are dropped.
    pub norm_tolerance_mps2: f64,
    /// A sample that differs from the low-passed world-frame accelerometer by more than this
    /// is not used, m/s² (the paper's "differ significantly from the previous
    /// measurements"). Default 20.0 (see `norm_tolerance_mps2`).
    pub change_threshold_mps2: f64,
    /// Time constant of the low-pass the change test compares against, s. Default 0.1.
    pub change_time_constant_s: f64,
    /// Expected magnitude of gravity, m/s². Default 9.80665.
    pub gravity_mps2: f64,
    /// Time constant τ of the second-order low-pass of the accelerometer in the
    /// almost-inertial frame, s (its delay at low frequencies). Default 3.0.
    pub average_time_constant_s: f64,
    /// Interval at which the low-pass is advanced and the correction made, s; 0 does both
    /// at every sample. Default 0.02 (50 Hz: the low-pass moves by µrad per interval; 0.01
    /// scored the same on BROAD's cross-validation and costs 67 instructions a sample more
    /// at 286 Hz, docs/speed.md).
    pub correction_interval_s: f64,
}

impl Default for TiltParams {
    fn default() -> Self {
        Self {
            time_constant_s: 0.0,
            norm_tolerance_mps2: 20.0,
            change_threshold_mps2: 20.0,
            change_time_constant_s: 0.1,
            gravity_mps2: STANDARD_GRAVITY,
            average_time_constant_s: 3.0,
            correction_interval_s: 0.02,
        }
    }
}

impl TiltParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_non_negative("tilt.time_constant_s", self.time_constant_s)?;
        require_positive("tilt.norm_tolerance_mps2", self.norm_tolerance_mps2)?;
        require_positive("tilt.change_threshold_mps2", self.change_threshold_mps2)?;
        require_positive("tilt.change_time_constant_s", self.change_time_constant_s)?;
        require_positive("tilt.gravity_mps2", self.gravity_mps2)?;
        require_positive("tilt.average_time_constant_s", self.average_time_constant_s)?;
        require_non_negative("tilt.correction_interval_s", self.correction_interval_s)
    }
}

/// What tilt correction remembers between samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltState {
    /// `G`: the gyro's dead reckoning alone, `inertial_from_sensor`.
    pub inertial_from_sensor: UnitQuaternion<f64>,
    /// The low-passed accelerometer in the almost-inertial frame, m/s² (its output is
    /// `None` before the first good sample).
    pub gravity_inertial: LowPass<Vector3<f64>>,
    /// Coefficients for the last interval (recomputed when it changes by more than 1 %).
    pub coefficients: Option<LowPassCoefficients>,
    /// Low-passed accelerometer in the almost-inertial frame for the change test, m/s².
    pub filtered_accel_inertial: Option<Vector3<f64>>,
    /// `Σ a_I Δt` of the samples not yet given to the low-pass, m/s.
    pub pending_accel_inertial: Vector3<f64>,
    /// Seconds of samples not yet given to the low-pass.
    pub pending_s: f64,
    /// Seconds since the last correction (or the start).
    pub since_correction_s: f64,
    /// The low-pass moved since the last correction: the next sample the gates pass corrects.
    pub correction_due: bool,
    /// How far the low-pass moved at its last step, m/s², and the fraction of that step to
    /// lead by (see [`correct`]).
    pub gravity_inertial_step: Vector3<f64>,
    /// See `gravity_inertial_step`.
    pub lead: f64,
    /// Tilt error φ at the last correction (or the last due sample), rad.
    pub error_rad: f64,
    /// The rotation vector the last sample applied, rad, world frame (zero if none).
    pub last_correction_world: Vector3<f64>,
    /// The seconds the last sample's correction answers (since the correction before it);
    /// 0 when the last sample made none.
    pub last_correction_s: f64,
    /// The change test's low-pass gain for the last Δt.
    pub change_gain: math::CachedGain,
}

impl Default for TiltState {
    fn default() -> Self {
        Self {
            inertial_from_sensor: UnitQuaternion::identity(),
            gravity_inertial: LowPass::new(Vector3::zeros()),
            coefficients: None,
            filtered_accel_inertial: None,
            pending_accel_inertial: Vector3::zeros(),
            pending_s: 0.0,
            since_correction_s: 0.0,
            correction_due: false,
            gravity_inertial_step: Vector3::zeros(),
            lead: 0.0,
            error_rad: 0.0,
            last_correction_world: Vector3::zeros(),
            last_correction_s: 0.0,
            change_gain: math::CachedGain::default(),
        }
    }
}

impl TiltState {
    /// Advances `G` by one dead-reckoning step (the rotation `exp(φ)` the estimate made),
    /// without renormalising it: `G` is renormalised at the end of each interval, or by
    /// [`TiltState::renormalise`] (a few ulp a step between).
    #[inline]
    pub fn advance(&mut self, gyro_step: &UnitQuaternion<f64>) {
        self.inertial_from_sensor = crate::gyro_integration::product(&self.inertial_from_sensor, gyro_step);
    }

    /// Takes `G` back to unit (see [`TiltState::advance`]).
    #[inline]
    pub fn renormalise(&mut self) {
        self.inertial_from_sensor = crate::gyro_integration::renormalise(&self.inertial_from_sensor);
    }

    /// Feeds the mean of `a_I` over `dt_s` into the low-pass.
    fn average(&mut self, params: &TiltParams, accel_inertial: &Vector3<f64>, dt_s: f64) -> Vector3<f64> {
        let tau = params.average_time_constant_s;
        let coefficients = *self.coefficients.insert(LowPassCoefficients::for_dt(self.coefficients, tau, dt_s));
        self.gravity_inertial.update(&coefficients, tau, *accel_inertial, dt_s)
    }

    /// Adds one sample's `a_I` over `dt_s`; when an interval is complete, gives its mean to
    /// the low-pass and makes a correction due.
    #[inline(always)]
    fn accumulate(&mut self, params: &TiltParams, accel_inertial: &Vector3<f64>, dt_s: f64) {
        self.pending_accel_inertial += accel_inertial * dt_s;
        self.pending_s += dt_s;
        self.since_correction_s += dt_s;
        // At every sample during the low-pass' start, while its running mean moves fast.
        if crate::interval::is_complete(self.pending_s, params.correction_interval_s, dt_s)
            || self.gravity_inertial.averaged_s < params.average_time_constant_s
        {
            self.end_interval(params, dt_s);
        }
    }

    /// Gives the interval's mean `a_I` to the low-pass and makes a correction due (`dt_s`
    /// is the last sample's).
    // At one sample in several: not inlined into the per-sample path.
    #[inline(never)]
    fn end_interval(&mut self, params: &TiltParams, dt_s: f64) {
        self.renormalise();
        let mean = self.pending_accel_inertial / self.pending_s;
        let previous = self.gravity_inertial.output;
        let output = self.average(params, &mean, self.pending_s);
        self.gravity_inertial_step = previous.map_or(Vector3::zeros(), |previous| output - previous);
        // The correction holds for the next interval's samples, over which the low-pass
        // would move on by (j/n) of a step at its j-th of n samples: lead by their mean.
        self.lead = 0.5 * (1.0 - dt_s / self.pending_s);
        self.pending_accel_inertial = Vector3::zeros();
        self.pending_s = 0.0;
        self.correction_due = true;
    }
}

/// Why a sample was or was not used for tilt correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TiltVerdict {
    /// Used: the estimate was corrected.
    Used,
    /// Not used: norm too far from g.
    NormRejected,
    /// Not used: too different from the recent accelerometer.
    ChangeRejected,
}

/// The tilt error angle `φ = ∠(â, up)` (rad) and the unit tilt axis `â × up` for a
/// world-frame accelerometer `â`; the axis is `None` when there is no tilt to correct.
#[inline]
pub fn tilt_error(accel_world: &Vector3<f64>) -> (f64, Option<Vector3<f64>>) {
    let norm = accel_world.norm();
    let axis = Vector3::new(accel_world.y, -accel_world.x, 0.0); // â × (0, 0, 1)
    let axis_norm = axis.norm();
    let angle = if accel_world.z > 0.0 && axis_norm < 0.01 * accel_world.z {
        // The usual case, a small angle: atan r = r − r³/3 + r⁵/5 − r⁷/7 + r⁹/9 for
        // r = tan φ < 0.01 (the first omitted term, r¹¹/11, is below 1e-22 of φ).
        let r = axis_norm / accel_world.z;
        let r2 = r * r;
        r * (1.0 - r2 * (1.0 / 3.0 - r2 * (1.0 / 5.0 - r2 * (1.0 / 7.0 - r2 * (1.0 / 9.0)))))
    } else {
        math::atan2(axis_norm, accel_world.z)
    };
    if axis_norm <= 1e-12 * norm.max(1e-300) {
        (angle, None)
    } else {
        (angle, Some(axis / axis_norm))
    }
}

/// Applies one accelerometer sample (finite, non-zero, unsaturated; m/s², sensor frame) to
/// `world_from_sensor` over `dt_s`, correcting it in place when a correction was due and the
/// sample passes the gates, and returns the sample's verdict and whether this sample
/// measured a correction (`last_correction_s > 0`: the estimate then is unit). The dead-reckoning step of
/// this sample must have been given to [`TiltState::advance`].
// The per-sample part inlined into its one per-sample call site (the call's register saves
// and arguments in memory measured about 20 instructions a sample, docs/speed.md); the
// correction, at one sample in several, is not.
#[inline(always)]
pub fn correct(
    params: &TiltParams,
    state: &mut TiltState,
    world_from_sensor: &mut UnitQuaternion<f64>,
    accel: &Vector3<f64>,
    dt_s: f64,
) -> (TiltVerdict, bool) {
    correct_gated(params, &TiltGates::of(params), state, world_from_sensor, accel, dt_s)
}

/// The squared bounds of the two gates of [`correct`], derived from [`TiltParams`] once (by
/// the tracker, whenever its parameters are set) instead of at every sample (10
/// instructions an update, docs/speed.md).
/// Derived constants, not state: they follow from the parameters alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct TiltGates {
    /// The norm gate: `|a|²` within `[low², high²]`, `low = max(g − tolerance, 0)`,
    /// `high = g + tolerance`, m²/s⁴.
    norm_squared_low: f64,
    norm_squared_high: f64,
    /// The change gate: `|a_I − ā_I|²` at most `change_threshold_mps2²`, m²/s⁴.
    change_squared_max: f64,
}

impl TiltGates {
    /// The gates of `params`.
    pub(crate) fn of(params: &TiltParams) -> Self {
        let low = (params.gravity_mps2 - params.norm_tolerance_mps2).max(0.0);
        let high = params.gravity_mps2 + params.norm_tolerance_mps2;
        Self {
            norm_squared_low: low * low,
            norm_squared_high: high * high,
            change_squared_max: params.change_threshold_mps2 * params.change_threshold_mps2,
        }
    }
}

/// [`correct`] with the gates of `params` derived beforehand (`gates` = `TiltGates::of(params)`).
#[inline(always)]
pub(crate) fn correct_gated(
    params: &TiltParams,
    gates: &TiltGates,
    state: &mut TiltState,
    world_from_sensor: &mut UnitQuaternion<f64>,
    accel: &Vector3<f64>,
    dt_s: f64,
) -> (TiltVerdict, bool) {
    state.last_correction_world = Vector3::zeros();
    state.last_correction_s = 0.0;
    let accel_inertial = state.inertial_from_sensor * accel; // eq. 8, in I
    let filtered = state.filtered_accel_inertial.get_or_insert(accel_inertial);
    let change_squared = (accel_inertial - *filtered).norm_squared();
    *filtered += (accel_inertial - *filtered) * state.change_gain.get(dt_s, params.change_time_constant_s);

    // Every sample enters the average: eq. 9 cancels linear acceleration only over all of
    // them (leaving out the large readings of an acceleration would leave its deceleration in).
    state.accumulate(params, &accel_inertial, dt_s);
    let verdict = if !(gates.norm_squared_low..=gates.norm_squared_high).contains(&accel.norm_squared()) {
        TiltVerdict::NormRejected
    } else if change_squared > gates.change_squared_max {
        TiltVerdict::ChangeRejected
    } else {
        TiltVerdict::Used
    };
    // In place: the caller's estimate stays in registers when no correction is due, instead
    // of a copy returned through memory (8 instructions a sample).
    // The flag from here, not read back from the state by the caller: without a correction
    // due it is a constant of the code.
    let mut corrected = false;
    if state.correction_due {
        apply_correction(params, state, world_from_sensor, verdict);
        corrected = state.last_correction_s > 0.0;
    }
    (verdict, corrected)
}

/// The correction due (see [`correct`]) for a sample with this verdict: the estimate
/// corrected when the sample is used, else as it is.
#[inline(never)]
fn apply_correction(
    params: &TiltParams,
    state: &mut TiltState,
    world_from_sensor: &mut UnitQuaternion<f64>,
    verdict: TiltVerdict,
) {
    let Some(gravity_inertial) = state.gravity_inertial.output else {
        return;
    };
    let gravity_inertial = gravity_inertial + state.gravity_inertial_step * state.lead;
    // ĝ = C ⊗ LP(a_I), C = q ⊗ G*.
    let gravity_world = *world_from_sensor * (state.inertial_from_sensor.inverse() * gravity_inertial);
    let (angle, axis) = tilt_error(&gravity_world);
    state.error_rad = angle;
    if verdict != TiltVerdict::Used {
        return;
    }
    state.correction_due = false;
    state.last_correction_s = core::mem::take(&mut state.since_correction_s);
    let Some(axis) = axis else {
        return;
    };
    let step = if params.time_constant_s > 0.0 {
        // eq. 10: α φ, with α for the time since the last correction.
        math::gain_from_time_constant(state.last_correction_s, params.time_constant_s) * angle
    } else {
        angle
    };
    state.last_correction_world = axis * step;
    let correction = if params.time_constant_s > 0.0 || gravity_world.z <= 0.0 {
        let half = 0.5 * step;
        let s = math::sin(half);
        Quaternion::new(math::cos(half), axis.x * s, axis.y * s, 0.0)
    } else {
        // The whole correction, the shortest rotation taking ĝ to up, without trigonometry:
        // `(|ĝ| + ĝ·up, ĝ × up)` normalised is `(cos(φ/2), sin(φ/2) t)` (half-angle formulas;
        // exact for φ < 90°, where |ĝ| + ĝ_z does not cancel).
        Quaternion::new(gravity_world.norm() + gravity_world.z, gravity_world.y, -gravity_world.x, 0.0)
    };
    // Normalised once, after the product: `|c ⊗ q| = |c|` for a unit `q`, so this is the
    // product of the normalised correction, without the product's own renormalisation.
    *world_from_sensor = UnitQuaternion::new_normalize(correction * world_from_sensor.quaternion());
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE_TOLERANCE: f64 = 1e-9;

    #[test]
    fn small_tilt_errors_match_atan2() {
        for angle in [1e-12, 1e-6, 1e-4, 3e-3, 0.0099, 0.02, 0.5] {
            let a = Vector3::new(math::sin(angle) * 0.6, math::sin(angle) * 0.8, math::cos(angle)) * 9.81;
            let exact = math::atan2(Vector3::new(a.y, -a.x, 0.0).norm(), a.z);
            assert!((tilt_error(&a).0 - exact).abs() <= 4.0 * f64::EPSILON * exact, "angle {angle}");
        }
    }

    #[test]
    fn tilt_error_of_a_tipped_reading() {
        // Gravity seen 0.1 rad away from up, tipped towards +x: the axis â × up is −y.
        let a = Vector3::new(math::sin(0.1), 0.0, math::cos(0.1)) * 9.81;
        let (angle, axis) = tilt_error(&a);
        assert!((angle - 0.1).abs() < ANGLE_TOLERANCE);
        let axis = axis.unwrap();
        assert!((axis - Vector3::new(0.0, -1.0, 0.0)).norm() < ANGLE_TOLERANCE);
        // Rotating â about the axis by the angle brings it up.
        let up = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), angle) * a;
        assert!((up.normalize() - Vector3::z()).norm() < ANGLE_TOLERANCE);
    }

    /// An estimate knocked off (as a correction would turn it; the inertial frame does not
    /// turn) is put back by the next whole correction, within one interval: a correction
    /// never fights the average.
    #[test]
    fn a_knocked_estimate_is_put_back_at_once() {
        let params = TiltParams::default();
        let dt = 0.001;
        let accel = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        let mut state = TiltState::default();
        let mut q = UnitQuaternion::identity();
        for _ in 0..(5.0 / dt) as usize {
            correct(&params, &mut state, &mut q, &accel, dt);
        }
        assert!(q.angle() < ANGLE_TOLERANCE);
        let knock = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2);
        q = knock * q;
        let angle_at = |state: &mut TiltState, mut q: UnitQuaternion<f64>, seconds: f64| {
            for _ in 0..(seconds / dt) as usize {
                correct(&params, state, &mut q, &accel, dt);
            }
            q
        };
        let after = angle_at(&mut state, q, params.correction_interval_s);
        assert!(after.angle() < 1e-6, "{}", after.angle());
    }

    /// The low-pass is the same at any rate: a step of the inertial accelerometer direction
    /// is followed with the same error after the same time at 100 Hz and 1000 Hz.
    #[test]
    fn the_low_pass_does_not_depend_on_the_rate() {
        let params = TiltParams::default();
        let up = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        let tipped = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 0.05) * up;
        let mut remaining = Vec::new();
        for rate_hz in [100.0, 1000.0] {
            let dt = 1.0 / rate_hz;
            let mut state = TiltState::default();
            for _ in 0..(10.0 * rate_hz) as usize {
                state.average(&params, &up, dt);
            }
            let mut g = up;
            for _ in 0..(3.0 * rate_hz) as usize {
                g = state.average(&params, &tipped, dt);
            }
            remaining.push(g.normalize().angle(&tipped));
        }
        // After one τ (its delay) the Butterworth step response has passed about half the
        // step (0.49 in continuous time).
        assert!((0.45 * 0.05..0.55 * 0.05).contains(&remaining[0]), "{remaining:?}");
        assert!((remaining[0] - remaining[1]).abs() < 0.02 * remaining[0], "{remaining:?}");
    }

    #[test]
    fn gating_rejects_a_spike() {
        let params = TiltParams { norm_tolerance_mps2: 2.0, change_threshold_mps2: 2.0, ..TiltParams::default() };
        let mut state = TiltState::default();
        let q = UnitQuaternion::identity();
        let rest = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        for _ in 0..100 {
            assert_eq!(correct(&params, &mut state, &mut { q }, &rest, 0.001).0, TiltVerdict::Used);
        }
        let spike = Vector3::new(3.0, 0.0, STANDARD_GRAVITY);
        let mut after = q;
        let (verdict, _) = correct(&params, &mut state, &mut after, &spike, 0.001);
        assert_eq!(verdict, TiltVerdict::ChangeRejected);
        assert!(after.angle_to(&q) < ANGLE_TOLERANCE);
        let heavy = Vector3::new(0.0, 0.0, 2.0 * STANDARD_GRAVITY);
        assert_eq!(correct(&params, &mut state, &mut { q }, &heavy, 0.001).0, TiltVerdict::NormRejected);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = TiltParams { average_time_constant_s: 0.0, ..TiltParams::default() };
        assert_eq!(
            params.validate(),
            Err(Error::InvalidParameter { field: "tilt.average_time_constant_s", reason: "must be finite and > 0" })
        );
    }
}
