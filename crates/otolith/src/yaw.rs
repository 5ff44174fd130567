//! Yaw correction from the magnetometer against a learned reference field (paper sec. VI,
//! eq. 11–12; the reference field and its disturbance test go beyond the paper).
//!
//! ## Model
//! A calibrated magnetometer reading `m` (µT, sensor frame) is brought into the estimated
//! world frame, `m' = q ⊗ m ⊗ q*` (eq. 11). Its heading counter-clockwise about up, its
//! magnitude and its dip (angle below the horizontal) are
//!
//! `θ = atan2(m'_y, m'_x)`, `B = |m'|`, `δ = atan2(−m'_z, |m'_xy|)`.
//!
//! The **reference field** is what an undisturbed reading looks like in the world frame:
//! its heading `θ_r` (π/2, i.e. +y, after the tracker's heading alignment), magnitude `B_r`
//! and dip `δ_r`. `θ_r` is averaged over the first `anchor_s` seconds after the reference
//! is made and then held; `B_r` and `δ_r` keep being learned from accepted readings with
//! time constant `field_time_constant_s`. The yaw error `ε = θ − θ_r` is corrected about
//! the vertical only (eq. 12), with a rate bound:
//!
//! `q ← q(up, c) ⊗ q`, `c = clamp(−α₂ ε, ±ω_max Δt_mag)`, `α₂ = 1 − exp(−Δt_mag/τ)`
//!
//! where Δt_mag is the time since the previous magnetometer reading, so τ holds at any
//! magnetometer rate, and `ω_max = max_correction_rate_rad_s` keeps even a large error (a
//! new calibration, a field that came back) from turning the view visibly.
//!
//! ## Once per interval
//! Once the reference is anchored, the readings are not judged one by one: each is brought
//! into the world frame (eq. 11) and summed, and every `correction_interval_s` (default
//! 20 ms, six readings at BROAD's 286 Hz) the interval's mean field `m̄'` is judged and
//! corrects as one reading would, with Δt_mag the interval's length: its heading, dip and
//! magnitude, the disturbance test, the learning of `B_r` and `δ_r` and the correction
//! about up are computed once per interval (the dip's `atan2` and the square roots were
//! most of a reading's cost). Over an interval the head turns, but the world-frame field
//! does not, so the mean of the world-frame readings is the field's; the correction the
//! interval makes is the sum of its readings' to first order in the gain (`α₂` is about
//! 5e-4 per interval). The anchoring (the first `anchor_s`) and the first reading after a
//! new calibration are judged reading by reading, as with `correction_interval_s = 0`.
//! A reading in an open interval returns [`YawVerdict::Pending`] and changes nothing; the
//! readings of an open interval are dropped when the calibration that brought them into the
//! world frame is replaced ([`YawState::drop_pending`]).
//!
//! Unlike the paper's reference points, whose references are made from the estimate of the
//! moment and so inherit whatever drift it has, the reference field is made once and held:
//! the heading can only return to it.
//!
//! ## Re-made with a better fit
//! A reference made from an orientation-aided fit ([`YawState::set_reference`]) takes its
//! heading from the fit's first window, `θ_r = θ(B̂₁)`: the world field at the window's
//! start, in the tracker's frame of that moment, under the fit's calibration
//! (`mag_calibration::orientation_aided`). Its error is the fit's heading error there, of
//! standard deviation about the fit's heading uncertainty `u` (for the hard iron alone
//! `σ_d / B_h`, `σ_d` the offset's uncertainty, µT, `B_h` the horizontal field). Held, that
//! error stays in the heading for the session: the loop returns the heading to `θ_r`.
//! When a later fit replaces the first (published when `u₂ < ρ u₁`, `ρ` =
//! `aided_mag_calibration.uncertainty_improvement_ratio`) with no restart of the calibrator
//! between them, its information contains the first fit's (decayed with
//! `aided_mag_calibration.memory_s`) and the same first window, so
//! the first-window field under it, `B̂₁⁽²⁾`, is the better estimate of the same constant
//! `θ₁`. As a Kalman update of a constant whose two estimates share their information, the
//! gain on the new one is 1, not `u₁² / (u₁² + u₂²)`: a blend would count the first
//! windows twice. With `remake_reference_on_refit` the reference heading is then made
//! again from `B̂₁⁽²⁾` (its shape is relearned as for any refined calibration), and the
//! heading moves to it through the loop, at most at `ω_max` (sec. VI's eq. 12 unchanged).
//!
//! ## Disturbances
//! A reading whose magnitude differs from `B_r` by more than `magnitude_tolerance · B_r`
//! or whose dip differs from `δ_r` by more than `dip_tolerance_rad` is *disturbed* (a magnet,
//! steel nearby, an attached part) and not used: the gyro carries the heading. Rejection
//! is bounded in time: the disturbed readings' own magnitude and dip are averaged as a
//! *candidate* field, restarted whenever a reading disagrees with it; a candidate that has
//! held for `max_rejection_s` is a new environment and becomes the reference's magnitude and
//! dip (its heading stays).

use crate::error::{require_non_negative, require_positive};
use crate::frames::rotation_about_up;
use crate::{gyro_integration, math, Error};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// While the start alignment is averaged (`anchor_s`), the heading moves at most this fast
/// after the first reading, rad/s (20 °/s: a noisy first reading is corrected in a fraction
/// of a second without a visible step).
pub const ALIGNMENT_RATE_RAD_S: f64 = 0.35;

/// Parameters of yaw correction. Units in the names; defaults in the docs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct YawParams {
    /// Time constant τ of the yaw correction, s. Default 20.0.
    pub time_constant_s: f64,
    /// Largest rate at which yaw correction turns the heading, rad/s. Default 0.07
    /// (4 °/s, chosen by `otolith bench broad --cv`): a large error is removed over
    /// seconds, never in one step.
    pub max_correction_rate_rad_s: f64,
    /// The reference heading is averaged over this long after the reference is made, s.
    /// Default 1.0.
    pub anchor_s: f64,
    /// Time constant with which the reference magnitude and dip follow accepted readings,
    /// s. Default 30.0 (chosen by `otolith bench broad --cv`).
    pub field_time_constant_s: f64,
    /// A reading whose dip differs from the reference's by more than this is disturbed,
    /// rad. Default 0.28 (16°, chosen by `otolith bench broad --cv`).
    pub dip_tolerance_rad: f64,
    /// A reading whose magnitude differs from the reference's by more than this fraction is
    /// disturbed. Default 0.1.
    pub magnitude_tolerance: f64,
    /// Readings whose horizontal part is weaker than this carry no heading, µT. Default 3.0.
    pub min_horizontal_field_ut: f64,
    /// A disturbed field that has held steady this long becomes the reference's magnitude
    /// and dip, s. Default 60.0.
    pub max_rejection_s: f64,
    /// The longest interval between magnetometer readings credited to one correction, s.
    /// Default 0.1.
    pub max_mag_interval_s: f64,
    /// A new magnetometer calibration keeps the reference heading (a confirmed one; for a
    /// magnitude-only fit, one the raw magnetometer made at the start too) when its heading innovation against it is at
    /// most this, rad: the heading then returns to the reference at the rate bound, undoing
    /// the gyro's drift, instead of keeping it. Default 0.2 (11°).
    pub max_kept_innovation_rad: f64,
    /// Once the reference is anchored, yaw is corrected once per this interval of readings,
    /// from their mean world-frame field, s; 0 corrects at every reading. Default 0.02
    /// (0.01 scored the same on BROAD's cross-validation and costs 54 instructions a sample
    /// more at 286 Hz, docs/speed.md).
    pub correction_interval_s: f64,
    /// When an orientation-aided fit replaces the one whose first window made the reference
    /// heading, the reference heading is made again from the new fit's first-window field
    /// (the same readings, corrected by the better fit; see "Re-made with a better fit"
    /// above); false keeps the heading the first fit gave (the behaviour before it, bit for
    /// bit). Default true (`heading_eval`, docs/method.md; BROAD's scores are the same
    /// either way, so it is not in the cross-validation's grid).
    pub remake_reference_on_refit: bool,
}

impl Default for YawParams {
    fn default() -> Self {
        Self {
            time_constant_s: 20.0,
            max_correction_rate_rad_s: 0.07,
            anchor_s: 1.0,
            field_time_constant_s: 30.0,
            dip_tolerance_rad: 0.28,
            magnitude_tolerance: 0.1,
            min_horizontal_field_ut: 3.0,
            max_rejection_s: 60.0,
            max_mag_interval_s: 0.1,
            max_kept_innovation_rad: 0.2,
            correction_interval_s: 0.02,
            remake_reference_on_refit: true,
        }
    }
}

impl YawParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("yaw.time_constant_s", self.time_constant_s)?;
        require_positive("yaw.max_correction_rate_rad_s", self.max_correction_rate_rad_s)?;
        require_non_negative("yaw.anchor_s", self.anchor_s)?;
        require_positive("yaw.field_time_constant_s", self.field_time_constant_s)?;
        require_positive("yaw.dip_tolerance_rad", self.dip_tolerance_rad)?;
        require_positive("yaw.magnitude_tolerance", self.magnitude_tolerance)?;
        require_non_negative("yaw.min_horizontal_field_ut", self.min_horizontal_field_ut)?;
        require_positive("yaw.max_rejection_s", self.max_rejection_s)?;
        require_positive("yaw.max_mag_interval_s", self.max_mag_interval_s)?;
        require_non_negative("yaw.max_kept_innovation_rad", self.max_kept_innovation_rad)?;
        require_non_negative("yaw.correction_interval_s", self.correction_interval_s)
    }
}

/// Magnitude and dip of a field, with the readings' time behind them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldShape {
    /// Magnitude, µT.
    pub magnitude_ut: f64,
    /// Dip below the horizontal, rad.
    pub dip_rad: f64,
    /// Time the readings behind it span, s.
    pub age_s: f64,
    /// Readings averaged into it (saturates; only the first few matter).
    pub readings: u32,
}

impl FieldShape {
    fn of(field_world: &Vector3<f64>) -> Self {
        Self { magnitude_ut: field_world.norm(), dip_rad: dip(field_world), age_s: 0.0, readings: 1 }
    }

    /// [`FieldShape::of`] with the field's horizontal magnitude `√(x² + y²)` already
    /// computed, µT (the same dip, without its square root again).
    #[inline]
    fn with_horizontal(field_world: &Vector3<f64>, horizontal: f64) -> Self {
        Self {
            magnitude_ut: field_world.norm(),
            dip_rad: math::atan_of_ratio(-field_world.z, horizontal),
            age_s: 0.0,
            readings: 1,
        }
    }

    /// Counts one more reading of `interval` and returns its weight in a running mean.
    fn count(&mut self, interval: f64) -> f64 {
        self.age_s += interval;
        self.readings = self.readings.saturating_add(1);
        1.0 / f64::from(self.readings)
    }

    /// Whether `other` matches this shape within the tolerances.
    fn matches(&self, other: &FieldShape, params: &YawParams) -> bool {
        (other.magnitude_ut - self.magnitude_ut).abs() <= params.magnitude_tolerance * self.magnitude_ut
            && (other.dip_rad - self.dip_rad).abs() <= params.dip_tolerance_rad
    }

    /// Moves towards `other` by `gain` in [0, 1].
    fn follow(&mut self, other: &FieldShape, gain: f64) {
        self.magnitude_ut += gain * (other.magnitude_ut - self.magnitude_ut);
        self.dip_rad += gain * (other.dip_rad - self.dip_rad);
    }
}

/// The horizontal magnitude `√(x² + y²)` (µT) and the shape of a world-frame field, or
/// `None` when its horizontal part is too weak to carry heading (`min_horizontal_field_ut`):
/// the one test of a field that [`correct`], [`YawState::fits_reference`] and
/// [`YawState::set_reference`] make.
#[inline]
fn horizontal_shape(params: &YawParams, field_world: &Vector3<f64>) -> Option<(f64, FieldShape)> {
    let horizontal = math::sqrt(field_world.x * field_world.x + field_world.y * field_world.y);
    (horizontal >= params.min_horizontal_field_ut.max(1e-9))
        .then(|| (horizontal, FieldShape::with_horizontal(field_world, horizontal)))
}

/// The learned reference field: what an undisturbed reading looks like in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceField {
    /// Heading θ_r of its horizontal part, counter-clockwise from +x about up, rad.
    pub heading_rad: f64,
    /// Running sums of the unit horizontal directions while anchoring (cos, sin).
    anchor_sum: [f64; 2],
    /// Magnitude and dip; `age_s` is the time since the reference was made.
    pub shape: FieldShape,
    /// `(cos θ_r, sin θ_r)` and the `θ_r` they are of ([`ReferenceField::direction`]).
    direction: [f64; 3],
}

impl ReferenceField {
    fn new(heading_rad: f64, anchor_sum: [f64; 2], shape: FieldShape) -> Self {
        Self { heading_rad, anchor_sum, shape, direction: [f64::INFINITY, 1.0, 0.0] }
    }

    /// `(cos θ_r, sin θ_r)`, computed again only when `heading_rad` changed (while
    /// anchoring, or set from outside): not for every reading.
    fn direction(&mut self) -> (f64, f64) {
        if self.direction[0] != self.heading_rad {
            self.direction = [self.heading_rad, math::cos(self.heading_rad), math::sin(self.heading_rad)];
        }
        (self.direction[1], self.direction[2])
    }

    /// The heading error `ε = θ − θ_r` in (−π, π] of the horizontal direction
    /// `(cos θ, sin θ)` (any positive multiple of it gives the same angle to rounding, e.g. a
    /// world-frame field's `(x, y)`): the angle of its cross and dot products with the
    /// reference's direction, by the arctangent's series when it is small (the usual case:
    /// ≈ 20 instructions instead of `atan2`'s ≈ 130).
    pub fn heading_error(&mut self, cos: f64, sin: f64) -> f64 {
        let (cos_r, sin_r) = self.direction();
        let cross = cos_r * sin - sin_r * cos;
        let dot = cos_r * cos + sin_r * sin;
        if dot > 0.0 && cross.abs() <= SMALL_TANGENT * dot {
            math::atan_of_small(cross / dot)
        } else {
            math::atan2(cross, dot)
        }
    }
}

/// Tangents up to this magnitude take [`atan_of_small`].
const SMALL_TANGENT: f64 = 0.1;


/// What yaw correction remembers between readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct YawState {
    /// The reference field, once made.
    pub reference: Option<ReferenceField>,
    /// Magnitude and dip of the current disturbance, while there is one.
    pub candidate: Option<FieldShape>,
    /// The next reading gives the reference its magnitude and dip (after a new calibration).
    pub relearn_shape: bool,
    /// The reference corrected the heading with a verified calibration (set by the tracker).
    pub reference_confirmed: bool,
    /// While the next reference is anchored, the estimate is turned so that the reference
    /// heading is north (+y): the heading alignment, averaged over `anchor_s`.
    pub align_north: bool,
    /// Time since the previous magnetometer reading, s.
    pub since_mag_s: f64,
    /// Yaw error ε of the last used reading, rad.
    pub error_rad: f64,
    /// The rotation about up the last reading applied, rad (zero if unused).
    pub last_correction_rad: f64,
    /// Sum of the world-frame fields of the readings in the correction interval being
    /// collected (`correction_interval_s`), µT.
    pub pending_field_world: Vector3<f64>,
    /// How many readings are in it.
    pub pending_readings: u32,
    /// The time they span (each reading's Δt_mag, at most `max_mag_interval_s`), s.
    pub pending_s: f64,
    /// The verdict on the last reading or interval judged (`None` before the first): what a
    /// reading that went into an open interval ([`YawVerdict::Pending`]) counts as.
    pub last_verdict: Option<YawVerdict>,
    /// The time since the previous magnetometer reading or interval that the last verdict
    /// covers, s (at most `max_mag_interval_s` a reading).
    pub last_interval_s: f64,
}

impl YawState {
    /// Whether the magnetometer is correcting the heading now: the last judged reading or
    /// interval was used, and a reading came within `max_mag_interval_s`.
    #[inline]
    pub fn corrects_heading(&self, params: &YawParams) -> bool {
        matches!(self.last_verdict, Some(YawVerdict::Used)) && self.since_mag_s <= params.max_mag_interval_s
    }

    /// Drops the reference field (after a calibration that changes what readings look
    /// like, or a move to a new place): it is made again from the next readings, with the
    /// heading of the moment.
    pub fn invalidate_reference(&mut self) {
        self.drop_pending();
        self.reference = None;
        self.candidate = None;
        self.relearn_shape = false;
        self.reference_confirmed = false;
        self.align_north = false;
    }

    /// Keeps the reference heading but learns magnitude and dip anew from the next reading
    /// (after a refined calibration: the heading is then pulled gradually to what the new
    /// calibration says, at most at `max_correction_rate_rad_s`).
    pub fn relearn_field_shape(&mut self) {
        self.drop_pending();
        self.relearn_shape = self.reference.is_some();
        self.candidate = None;
    }

    /// Forgets the readings of the open correction interval: they were brought into the
    /// world frame with a calibration that is no longer in use (the tracker calls this when
    /// it puts a previous calibration back).
    pub fn drop_pending(&mut self) {
        self.pending_field_world = Vector3::zeros();
        self.pending_readings = 0;
        self.pending_s = 0.0;
    }

    /// Makes the next reference from the coming readings and turns the estimate, while
    /// they are averaged, so that the reference points north (+y).
    pub fn align_north(&mut self) {
        self.invalidate_reference();
        self.align_north = true;
    }

    /// Makes the reference field from a known world-frame field (µT, already anchored):
    /// `heading_field`'s heading, with the magnitude and dip of `shape_field` (the more
    /// recent one). When the two disagree by more than the disturbance tolerances, the
    /// older one is not trusted and the reference is made from the next readings instead.
    pub fn set_reference(&mut self, params: &YawParams, heading_field: &Vector3<f64>, shape_field: &Vector3<f64>) {
        self.invalidate_reference();
        let new = FieldShape::of(shape_field);
        let Some((horizontal, _)) = horizontal_shape(params, heading_field).filter(|(_, old)| new.matches(old, params))
        else {
            return;
        };
        let (cos, sin) = (heading_field.x / horizontal, heading_field.y / horizontal);
        self.reference = Some(ReferenceField::new(
            math::atan2(sin, cos),
            [cos, sin],
            FieldShape { age_s: params.anchor_s, ..new },
        ));
    }

    /// Makes the reference heading again from `heading_field` (µT, world frame), the
    /// first-window field of a fit that replaces the one the reference was made with
    /// (`remake_reference_on_refit`): only the heading changes; magnitude, dip, the
    /// confirmation and the interval being collected are the caller's (the tracker relearns
    /// the shape; whether the reference is a fit's, the tracker). Does nothing without a
    /// reference, or when the field's horizontal part is too weak to carry heading.
    /// Returns whether it was made again.
    pub fn remake_reference_heading(&mut self, params: &YawParams, heading_field: &Vector3<f64>) -> bool {
        let Some(reference) = self.reference.as_mut() else { return false };
        let Some((horizontal, _)) = horizontal_shape(params, heading_field) else { return false };
        let (cos, sin) = (heading_field.x / horizontal, heading_field.y / horizontal);
        reference.heading_rad = math::atan2(sin, cos);
        reference.anchor_sum = [cos, sin];
        true
    }

    /// How many reference fields are held (0 or 1).
    pub fn reference_count(&self) -> usize {
        usize::from(self.reference.is_some())
    }

    /// Whether a world-frame reading (µT) would pass the disturbance test against the
    /// anchored reference field (magnitude and dip within the tolerances, horizontal part
    /// strong enough to carry heading); `None` without an anchored reference. Changes nothing.
    pub fn fits_reference(&self, params: &YawParams, field_world: &Vector3<f64>) -> Option<bool> {
        let reference = self.reference.as_ref().filter(|r| r.shape.age_s >= params.anchor_s)?;
        Some(horizontal_shape(params, field_world).is_some_and(|(_, shape)| reference.shape.matches(&shape, params)))
    }

    /// Whether the reference is anchored (its heading averaged over `anchor_s`).
    fn anchored(&self, params: &YawParams) -> bool {
        self.reference.as_ref().is_some_and(|reference| reference.shape.age_s >= params.anchor_s)
    }
}

/// Why a reading was or was not used for yaw correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YawVerdict {
    /// Used: the estimate was corrected towards the reference heading.
    Used,
    /// Went into the reference heading being averaged (no correction).
    Anchoring,
    /// Not used: its horizontal part is too weak to carry heading.
    WeakField,
    /// Not used: its magnitude or dip disagrees with the reference (a disturbance).
    Disturbed,
    /// A lasting disturbance became the reference's magnitude and dip (no correction).
    NewField,
    /// Not used: the calibration is not (yet) shown to be plausible.
    Unverified,
    /// Went into the mean of the correction interval being collected; the interval is
    /// judged (and corrects) with its last reading. Until then the reading counts as the
    /// last judged one did ([`YawState::last_verdict`]).
    Pending,
}

/// The dip of a world-frame field, rad: its angle below the horizontal plane (positive
/// when it points down, as in the northern hemisphere).
#[inline]
pub fn dip(field_world: &Vector3<f64>) -> f64 {
    let horizontal = math::sqrt(field_world.x * field_world.x + field_world.y * field_world.y);
    math::atan2(-field_world.z, horizontal)
}

/// Counts the time since the previous magnetometer reading; call once per sample.
#[inline]
pub fn advance(state: &mut YawState, dt_s: f64) {
    state.since_mag_s += dt_s;
}

/// Applies one calibrated magnetometer reading (finite; µT, sensor frame) to
/// `world_from_sensor`, returning the corrected estimate and the verdict. The rotation
/// applied about up is in `state.last_correction_rad`. With `verified` false (the
/// calibration is not yet shown to be plausible) a reading can only go into a reference
/// being anchored — the heading alignment at the start — and corrects nothing.
///
/// Once the reference is anchored, a reading is brought into the world frame and summed
/// (eq. 11), and every `correction_interval_s` the interval's mean field is judged and
/// corrects the estimate once, over the interval's time, as one reading would ([`judge`]):
/// the heading, dip, magnitude and correction are computed once per interval, not per
/// reading. While anchoring, after a new calibration (`relearn_shape`), and with
/// `correction_interval_s` zero, each reading is judged alone.
#[inline]
pub fn correct(
    params: &YawParams,
    state: &mut YawState,
    world_from_sensor: &UnitQuaternion<f64>,
    mag: &Vector3<f64>,
    verified: bool,
) -> (UnitQuaternion<f64>, YawVerdict) {
    // `min` without its NaN handling (a NaN time since the last reading gives the bound, as
    // `f64::min` does; the bound is validated positive).
    let (since, bound) = (state.since_mag_s, params.max_mag_interval_s);
    let interval = if since < bound { since } else { bound };
    state.since_mag_s = 0.0;
    state.last_correction_rad = 0.0;
    let anchored = state.anchored(params);
    if anchored && !verified {
        state.drop_pending();
        state.last_interval_s = interval;
        state.last_verdict = Some(YawVerdict::Unverified);
        return (*world_from_sensor, YawVerdict::Unverified);
    }
    let field_world = world_from_sensor * mag; // eq. 11
    let (field_world, interval) = if anchored && !state.relearn_shape && params.correction_interval_s > 0.0 {
        state.pending_field_world += field_world;
        state.pending_readings += 1;
        state.pending_s += interval;
        // The schedule of `crate::interval`, over readings (Δt_mag) instead of samples.
        if !crate::interval::is_complete(state.pending_s, params.correction_interval_s, interval) {
            return (*world_from_sensor, YawVerdict::Pending);
        }
        let mean = state.pending_field_world / f64::from(state.pending_readings);
        let span = state.pending_s;
        state.drop_pending();
        (mean, span)
    } else {
        (field_world, interval)
    };
    state.last_interval_s = interval;
    let (corrected, verdict) = judge(params, state, world_from_sensor, &field_world, interval);
    state.last_verdict = Some(verdict);
    (corrected, verdict)
}

/// Judges one world-frame field (a reading's, or an interval's mean) that came `interval`
/// seconds after the previous one, and corrects `world_from_sensor` with it (eq. 12).
#[inline(never)]
fn judge(
    params: &YawParams,
    state: &mut YawState,
    world_from_sensor: &UnitQuaternion<f64>,
    field_world: &Vector3<f64>,
    interval: f64,
) -> (UnitQuaternion<f64>, YawVerdict) {
    let Some((horizontal, shape)) = horizontal_shape(params, field_world) else {
        return (*world_from_sensor, YawVerdict::WeakField);
    };
    let (cos, sin) = (field_world.x / horizontal, field_world.y / horizontal);

    let Some(reference) = state.reference.as_mut() else {
        state.reference = Some(ReferenceField::new(math::atan2(sin, cos), [cos, sin], shape));
        state.candidate = None;
        return (anchor(state, world_from_sensor, f64::INFINITY), YawVerdict::Anchoring);
    };
    if state.relearn_shape {
        // A new calibration: magnitude and dip start from this reading, the heading stays.
        state.relearn_shape = false;
        reference.shape = FieldShape { age_s: reference.shape.age_s, ..shape };
    }
    let anchoring = reference.shape.age_s < params.anchor_s;
    let mean_gain = reference.shape.count(interval);

    if !reference.shape.matches(&shape, params) && !anchoring {
        // Disturbed: the gyro carries the heading. A steady new field is adopted in time.
        let candidate = match state.candidate.as_mut() {
            Some(candidate) if candidate.matches(&shape, params) => {
                let gain = candidate.count(interval);
                candidate.follow(&shape, gain);
                candidate
            }
            _ => state.candidate.insert(shape),
        };
        if candidate.age_s >= params.max_rejection_s {
            reference.shape = FieldShape { age_s: reference.shape.age_s, readings: reference.shape.readings, ..*candidate };
            state.candidate = None;
            return (*world_from_sensor, YawVerdict::NewField);
        }
        return (*world_from_sensor, YawVerdict::Disturbed);
    }
    state.candidate = None;

    // Undisturbed: learn the reference's shape (and while anchoring, its heading).
    let gain = if anchoring {
        mean_gain
    } else {
        math::gain_from_time_constant(interval, params.field_time_constant_s)
    };
    reference.shape.follow(&shape, gain);
    if anchoring {
        reference.anchor_sum[0] += cos;
        reference.anchor_sum[1] += sin;
        reference.heading_rad = math::atan2(reference.anchor_sum[1], reference.anchor_sum[0]);
        return (anchor(state, world_from_sensor, ALIGNMENT_RATE_RAD_S * interval), YawVerdict::Anchoring);
    }
    if state.align_north {
        // Anchored: the rest of the way to north is corrected like any error, rate-bounded.
        state.align_north = false;
        reference.heading_rad = core::f64::consts::FRAC_PI_2;
    }

    let error = reference.heading_error(cos, sin);
    state.error_rad = error;
    let limit = params.max_correction_rate_rad_s * interval;
    let correction = (-math::gain_from_time_constant(interval, params.time_constant_s) * error).clamp(-limit, limit);
    state.last_correction_rad = correction;
    // eq. 12; the rotation about up by the exponential's series (|c| ≤ ω_max Δt_mag is small):
    // `rotation_about_up` to rounding, without `sin` and `cos`. Its vector part is along up
    // only, so the Hamilton product `(w, 0, 0, z) ⊗ q` is written without the terms of the
    // two zero components (they add zeros: the same values as nalgebra's product).
    let up = gyro_integration::exp(&Vector3::new(0.0, 0.0, correction));
    let (w, z) = (up.w, up.k);
    let q = world_from_sensor.as_ref();
    let corrected =
        Quaternion::new(w * q.w - z * q.k, w * q.i - z * q.j, w * q.j + z * q.i, w * q.k + z * q.w);
    (UnitQuaternion::new_normalize(corrected), YawVerdict::Used)
}

/// While aligning with north, turns the estimate (and the anchor being averaged, which is
/// in its frame) towards the reference heading being north, +y: by at most `limit_rad`
/// (the first reading aligns at once, later ones refine at the rate bound).
fn anchor(state: &mut YawState, world_from_sensor: &UnitQuaternion<f64>, limit_rad: f64) -> UnitQuaternion<f64> {
    let Some(reference) = state.reference.as_mut().filter(|_| state.align_north) else {
        return *world_from_sensor;
    };
    let turn = math::wrap_angle(core::f64::consts::FRAC_PI_2 - reference.heading_rad).clamp(-limit_rad, limit_rad);
    let (c, s) = (math::cos(turn), math::sin(turn));
    let [x, y] = reference.anchor_sum;
    reference.anchor_sum = [c * x - s * y, s * x + c * y];
    reference.heading_rad = math::atan2(reference.anchor_sum[1], reference.anchor_sum[0]);
    state.last_correction_rad = turn;
    UnitQuaternion::new_normalize((rotation_about_up(turn) * world_from_sensor).into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE_TOLERANCE: f64 = 1e-9;
    const FIELD: Vector3<f64> = Vector3::new(0.0, 20.0, -40.0); // north and down, µT
    const MAG_INTERVAL_S: f64 = 1.0 / 220.0;

    fn reading(true_world_from_sensor: &UnitQuaternion<f64>) -> Vector3<f64> {
        true_world_from_sensor.inverse() * FIELD
    }

    /// Feeds `seconds` of readings of `field` (world frame) seen from `truth`, starting from
    /// `estimate`; returns the final estimate and the last verdict on a reading or interval.
    fn feed(
        params: &YawParams,
        state: &mut YawState,
        mut estimate: UnitQuaternion<f64>,
        truth: &UnitQuaternion<f64>,
        field: &Vector3<f64>,
        seconds: f64,
    ) -> (UnitQuaternion<f64>, YawVerdict) {
        let mut verdict = YawVerdict::WeakField;
        for _ in 0..(seconds / MAG_INTERVAL_S).round() as usize {
            advance(state, MAG_INTERVAL_S);
            let (next, v) = correct(params, state, &estimate, &(truth.inverse() * field), true);
            assert!(v != YawVerdict::Pending || next == estimate, "a pending reading corrects nothing");
            estimate = next;
            verdict = state.last_verdict.unwrap_or(v);
        }
        (estimate, verdict)
    }

    #[test]
    fn the_heading_error_is_the_wrapped_difference_of_headings() {
        let shape = FieldShape::of(&FIELD);
        for (theta, theta_r) in [(0.3, 0.29), (1.0, -2.0), (3.1, -3.1), (-1.5, 1.5), (0.0, 0.05), (2.0, 2.0)] {
            let mut reference = ReferenceField::new(theta_r, [1.0, 0.0], shape);
            let error = reference.heading_error(math::cos(theta), math::sin(theta));
            let expected = math::wrap_angle(theta - theta_r);
            assert!((error - expected).abs() < ANGLE_TOLERANCE, "{theta} - {theta_r}: {error} vs {expected}");
        }
        for t in [1e-9, -0.03, 0.0999, -0.1] {
            assert!((math::atan_of_small(t) - math::atan(t)).abs() <= 2.0 * f64::EPSILON * t.abs(), "{t}");
        }
    }

    #[test]
    fn dip_of_a_northern_field() {
        assert!((dip(&FIELD) - math::atan2(40.0, 20.0)).abs() < ANGLE_TOLERANCE);
    }

    #[test]
    fn the_reference_is_anchored_then_drift_is_corrected_with_time_constant_tau() {
        let params = YawParams::default();
        let mut state = YawState::default();
        let truth = UnitQuaternion::identity();
        let (q, verdict) = correct(&params, &mut state, &truth, &reading(&truth), true);
        assert_eq!(verdict, YawVerdict::Anchoring);
        let (q, verdict) = feed(&params, &mut state, q, &truth, &FIELD, params.anchor_s + 0.1);
        assert_eq!(verdict, YawVerdict::Used);
        // A yaw drift of 0.02 rad (small enough that the rate bound does not act).
        let (estimate, _) = feed(&params, &mut state, rotation_about_up(0.02) * q, &truth, &FIELD, params.time_constant_s);
        let remaining = estimate.angle_to(&truth);
        assert!((remaining - 0.02 * math::exp(-1.0)).abs() < 2e-3 * 0.02, "{remaining}");
    }

    #[test]
    fn one_correction_per_interval_removes_what_one_per_reading_does() {
        // Correcting once per `correction_interval_s` from the interval's mean field is the
        // per-reading correction over the same time, to first order in the gain.
        const RELATIVE_TOLERANCE: f64 = 1e-6;
        let per_reading = YawParams { correction_interval_s: 0.0, ..YawParams::default() };
        // 10 ms: two readings at 220 Hz.
        let per_interval = YawParams { correction_interval_s: 0.01, ..YawParams::default() };
        let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
        let mut remaining = [0.0; 2];
        let mut corrections = [0; 2];
        for (k, params) in [per_reading, per_interval].iter().enumerate() {
            let mut state = YawState::default();
            let (q, _) = feed(params, &mut state, truth, &truth, &FIELD, params.anchor_s + 0.1);
            let mut estimate = rotation_about_up(0.02) * q;
            for _ in 0..(5.0 / MAG_INTERVAL_S) as usize {
                advance(&mut state, MAG_INTERVAL_S);
                let (next, verdict) = correct(params, &mut state, &estimate, &(truth.inverse() * FIELD), true);
                corrections[k] += usize::from(verdict == YawVerdict::Used);
                estimate = next;
            }
            remaining[k] = estimate.angle_to(&truth);
        }
        assert!((remaining[1] - remaining[0]).abs() <= RELATIVE_TOLERANCE * 0.02, "{remaining:?}");
        assert!(remaining[0] < 0.02 * 0.9, "the drift is being corrected: {remaining:?}");
        // At 220 Hz a 10 ms interval closes every second reading.
        assert_eq!(corrections[0], (5.0 / MAG_INTERVAL_S) as usize);
        assert!(corrections[1].abs_diff(corrections[0] / 2) <= 1, "{corrections:?}");
    }

    #[test]
    fn a_large_error_is_removed_no_faster_than_the_rate_bound() {
        let params = YawParams::default();
        let mut state = YawState::default();
        let truth = UnitQuaternion::identity();
        let (q, _) = feed(&params, &mut state, truth, &truth, &FIELD, params.anchor_s + 0.1);
        // Beyond ω_max τ the rate bound, not the gain, limits the correction.
        let error = 3.0;
        let seconds = 5.0;
        let (estimate, _) = feed(&params, &mut state, rotation_about_up(error) * q, &truth, &FIELD, seconds);
        let removed = error - estimate.angle_to(&truth);
        let bound = params.max_correction_rate_rad_s * seconds;
        assert!(removed <= bound * (1.0 + 1e-6), "removed {removed} rad in {seconds} s, bound {bound}");
        assert!(removed > 0.9 * bound, "the bound should be the limit here: removed {removed}");
    }

    #[test]
    fn a_disturbance_is_not_used_and_a_lasting_steady_one_becomes_the_reference() {
        let params = YawParams::default();
        let mut state = YawState::default();
        let truth = UnitQuaternion::identity();
        let (q, _) = feed(&params, &mut state, truth, &truth, &FIELD, params.anchor_s + 0.1);
        let disturbed = FIELD + Vector3::new(30.0, 0.0, 0.0); // a magnet east of the head: +20 %
        let (after, verdict) = feed(&params, &mut state, q, &truth, &disturbed, 0.5 * params.max_rejection_s);
        assert_eq!(verdict, YawVerdict::Disturbed);
        assert_eq!(after, q, "a disturbed reading must not turn the estimate");
        let (_, verdict) = feed(&params, &mut state, q, &truth, &disturbed, 0.5 * params.max_rejection_s + 0.1);
        assert_eq!(verdict, YawVerdict::Used, "a lasting field is adopted after max_rejection_s");
        let shape = state.reference.unwrap().shape;
        assert!((shape.magnitude_ut - disturbed.norm()).abs() < 1e-6);
    }

    #[test]
    fn the_heading_reference_is_held_against_the_estimate_it_was_made_with() {
        // The paper's references are made from the estimate of the moment; the reference
        // field is made once: an estimate that drifted returns to the anchored heading.
        let params = YawParams::default();
        let mut state = YawState::default();
        let truth = UnitQuaternion::identity();
        let (q, _) = feed(&params, &mut state, truth, &truth, &FIELD, params.anchor_s + 0.1);
        let turned = UnitQuaternion::from_euler_angles(0.0, 0.4, 1.2);
        let (estimate, _) = feed(&params, &mut state, rotation_about_up(0.02) * turned, &turned, &FIELD, 60.0);
        assert!(estimate.angle_to(&turned) < 1e-3, "{}", estimate.angle_to(&turned));
        let (estimate, _) = feed(&params, &mut state, q, &truth, &FIELD, 1.0);
        assert!(estimate.angle_to(&truth) < 1e-3);
    }

    #[test]
    fn a_reference_made_again_changes_its_heading_only() {
        let params = YawParams::default();
        let mut state = YawState::default();
        // No reference: nothing to make again.
        assert!(!state.remake_reference_heading(&params, &FIELD));
        state.set_reference(&params, &FIELD, &FIELD);
        state.reference_confirmed = true;
        let shape = state.reference.unwrap().shape;
        let turned = rotation_about_up(0.01) * FIELD;
        assert!(state.remake_reference_heading(&params, &turned));
        let reference = state.reference.unwrap();
        assert!((reference.heading_rad - (core::f64::consts::FRAC_PI_2 + 0.01)).abs() < ANGLE_TOLERANCE);
        assert_eq!(reference.shape, shape);
        assert!(state.reference_confirmed);
        // A field too weak to carry heading changes nothing.
        assert!(!state.remake_reference_heading(&params, &Vector3::new(0.0, 0.1, -40.0)));
        assert_eq!(state.reference.unwrap().heading_rad, reference.heading_rad);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = YawParams { max_rejection_s: 0.0, ..YawParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "yaw.max_rejection_s", .. })));
        let params = YawParams { max_correction_rate_rad_s: f64::NAN, ..YawParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "yaw.max_correction_rate_rad_s", .. })));
    }
}
