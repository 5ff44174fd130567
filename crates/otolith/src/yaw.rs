//! Yaw correction from the magnetometer with reference points (paper sec. VI, eq. 11–12).
//!
//! Model: a calibrated magnetometer reading `m` (µT, sensor frame) is brought into the
//! estimated world frame, `m' = q ⊗ m ⊗ q*` (eq. 11). A *reference point* is a reading
//! `m_ref` taken earlier with its own estimate `q_ref`; its world-frame field
//! `m'_ref = q_ref ⊗ m_ref ⊗ q_ref*` is stored once. With no yaw drift, `m' ≈ m'_ref`.
//! The headings of both in the horizontal plane, counter-clockwise about up,
//! `θ = atan2(m'_y, m'_x)` and `θ_r = atan2(m'_ref,y, m'_ref,x)`, give the yaw error
//! `ε = θ − θ_r`, corrected about the vertical only (eq. 12):
//!
//! `q ← q(up, −α₂ ε) ⊗ q`, with `α₂ = 1 − exp(−Δt_mag/τ)`
//!
//! where Δt_mag is the time since the previous magnetometer reading, so the time constant τ
//! holds at any magnetometer rate.
//!
//! Because a calibration is never exact, a reference is only used while the current
//! estimate is within `reference_radius_rad` of its `q_ref`; references are created as the
//! head visits orientations farther than `reference_spacing_rad` from every existing one,
//! up to `MAX_REFERENCES` (the farthest is replaced when full). A reading whose dip angle
//! or magnitude disagrees with the reference is not used (a magnetic disturbance); a
//! reference that keeps disagreeing for `reference_timeout_s` is dropped and later rebuilt
//! from current readings (the field itself has changed).

use crate::error::{require_non_negative, require_positive};
use crate::frames::rotation_about_up;
use crate::{math, Error};
use nalgebra::{UnitQuaternion, Vector3};

/// How many reference points a tracker keeps at most.
pub const MAX_REFERENCES: usize = 32;

/// Parameters of yaw correction. Units in the names; defaults in the docs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct YawParams {
    /// Time constant τ of the yaw correction, s. Default 20.0 (tuned on BROAD, all trials).
    pub time_constant_s: f64,
    /// A reference is used while the estimate is within this angle of its orientation, rad.
    /// Default 0.7 (40°).
    pub reference_radius_rad: f64,
    /// A new reference is made when every existing one is farther than this, rad.
    /// Default 0.35 (20°). Must not exceed `reference_radius_rad`.
    pub reference_spacing_rad: f64,
    /// How many references to keep, 1 to `MAX_REFERENCES`. Default 32.
    pub max_references: usize,
    /// A reading whose dip angle differs from the reference's by more than this is not
    /// used, rad. Default 0.14 (8°).
    pub dip_tolerance_rad: f64,
    /// A reading whose magnitude differs from the reference's by more than this fraction is
    /// not used. Default 0.15.
    pub magnitude_tolerance: f64,
    /// Readings whose horizontal part is weaker than this carry no heading, µT. Default 3.0.
    pub min_horizontal_field_ut: f64,
    /// A reference that disagrees with every reading for this long is dropped, s.
    /// Default 10.0.
    pub reference_timeout_s: f64,
    /// References are only made while the angular rate is below this, rad/s (a fast turn
    /// smears the estimate). Default 3.0.
    pub max_rate_for_reference_rad_s: f64,
    /// The longest interval between magnetometer readings credited to one correction, s.
    /// Default 0.1.
    pub max_mag_interval_s: f64,
}

impl Default for YawParams {
    fn default() -> Self {
        Self {
            time_constant_s: 20.0,
            reference_radius_rad: 0.7,
            reference_spacing_rad: 0.35,
            max_references: MAX_REFERENCES,
            dip_tolerance_rad: 0.14,
            magnitude_tolerance: 0.15,
            min_horizontal_field_ut: 3.0,
            reference_timeout_s: 10.0,
            max_rate_for_reference_rad_s: 3.0,
            max_mag_interval_s: 0.1,
        }
    }
}

impl YawParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("yaw.time_constant_s", self.time_constant_s)?;
        require_positive("yaw.reference_radius_rad", self.reference_radius_rad)?;
        require_positive("yaw.reference_spacing_rad", self.reference_spacing_rad)?;
        if self.reference_spacing_rad > self.reference_radius_rad {
            return Err(Error::InvalidParameter {
                field: "yaw.reference_spacing_rad",
                reason: "must not exceed yaw.reference_radius_rad",
            });
        }
        if self.max_references == 0 || self.max_references > MAX_REFERENCES {
            return Err(Error::InvalidParameter {
                field: "yaw.max_references",
                reason: "must be between 1 and MAX_REFERENCES (32)",
            });
        }
        require_positive("yaw.dip_tolerance_rad", self.dip_tolerance_rad)?;
        require_positive("yaw.magnitude_tolerance", self.magnitude_tolerance)?;
        require_non_negative("yaw.min_horizontal_field_ut", self.min_horizontal_field_ut)?;
        require_positive("yaw.reference_timeout_s", self.reference_timeout_s)?;
        require_positive("yaw.max_rate_for_reference_rad_s", self.max_rate_for_reference_rad_s)?;
        require_positive("yaw.max_mag_interval_s", self.max_mag_interval_s)
    }
}

/// One reference point: a reading and the estimate it was taken with (eq. 11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// `q_ref`, the estimate when the reading was taken.
    pub world_from_sensor: UnitQuaternion<f64>,
    /// `m'_ref`, the reading in the world frame, µT.
    pub field_world: Vector3<f64>,
    /// How long the reference has disagreed with every reading, s.
    pub disagreement_s: f64,
}

impl Reference {
    fn heading(&self) -> f64 {
        math::atan2(self.field_world.y, self.field_world.x)
    }
}

/// The reference points and what yaw correction remembers between readings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawState {
    references: [Option<Reference>; MAX_REFERENCES],
    /// Time since the previous magnetometer reading, s.
    pub since_mag_s: f64,
    /// Yaw error ε of the last used reading, rad.
    pub error_rad: f64,
    /// The rotation about up the last reading applied, rad (zero if unused).
    pub last_correction_rad: f64,
}

impl Default for YawState {
    fn default() -> Self {
        Self { references: [None; MAX_REFERENCES], since_mag_s: 0.0, error_rad: 0.0, last_correction_rad: 0.0 }
    }
}

impl YawState {
    /// The reference points currently held.
    pub fn references(&self) -> impl Iterator<Item = &Reference> {
        self.references.iter().flatten()
    }

    /// How many reference points are held.
    pub fn reference_count(&self) -> usize {
        self.references().count()
    }

    /// Drops every reference (after a new magnetometer calibration, or a move to a new
    /// place): they are rebuilt from the next readings.
    pub fn invalidate_references(&mut self) {
        self.references = [None; MAX_REFERENCES];
    }

    /// Sets the reference points (e.g. restored from a saved state); at most
    /// `MAX_REFERENCES` are kept.
    pub fn set_references(&mut self, references: &[Reference]) {
        self.invalidate_references();
        for (slot, reference) in self.references.iter_mut().zip(references) {
            *slot = Some(*reference);
        }
    }
}

/// Why a reading was or was not used for yaw correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YawVerdict {
    /// Used: the estimate was corrected against a reference.
    Used,
    /// Became a new reference (no correction this time).
    NewReference,
    /// Not used: its horizontal part is too weak to carry heading.
    WeakField,
    /// Not used: its dip or magnitude disagrees with the reference (a disturbance).
    Disturbed,
    /// Not used: no reference near this orientation and none could be made now.
    NoReference,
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
/// `world_from_sensor`, returning the corrected estimate and the verdict.
/// `rate_rad_s` is the current angular speed (references are not made during fast turns).
pub fn correct(
    params: &YawParams,
    state: &mut YawState,
    world_from_sensor: &UnitQuaternion<f64>,
    mag: &Vector3<f64>,
    rate_rad_s: f64,
) -> (UnitQuaternion<f64>, YawVerdict) {
    let interval = state.since_mag_s.min(params.max_mag_interval_s);
    state.since_mag_s = 0.0;
    state.last_correction_rad = 0.0;
    let field_world = world_from_sensor * mag; // eq. 11
    let horizontal = math::sqrt(field_world.x * field_world.x + field_world.y * field_world.y);
    if horizontal < params.min_horizontal_field_ut {
        return (*world_from_sensor, YawVerdict::WeakField);
    }

    // The nearest reference, and the farthest (the one to replace when full). Closeness is
    // ranked by |q · q_ref| = cos(angle/2), which needs no trigonometry per reference.
    let capacity = params.max_references.min(MAX_REFERENCES);
    let mut nearest: Option<(usize, f64)> = None;
    let mut farthest: Option<(usize, f64)> = None;
    let mut free_slot = None;
    for (index, slot) in state.references[..capacity].iter().enumerate() {
        match slot {
            Some(reference) => {
                let closeness = world_from_sensor.coords.dot(&reference.world_from_sensor.coords).abs();
                if nearest.is_none_or(|(_, c)| closeness > c) {
                    nearest = Some((index, closeness));
                }
                if farthest.is_none_or(|(_, c)| closeness < c) {
                    farthest = Some((index, closeness));
                }
            }
            None => {
                if free_slot.is_none() {
                    free_slot = Some(index);
                }
            }
        }
    }

    let make_reference = |state: &mut YawState| {
        let slot = free_slot.or(farthest.map(|(index, _)| index));
        match slot {
            Some(index) if rate_rad_s < params.max_rate_for_reference_rad_s => {
                state.references[index] = Some(Reference {
                    world_from_sensor: *world_from_sensor,
                    field_world,
                    disagreement_s: 0.0,
                });
                YawVerdict::NewReference
            }
            _ => YawVerdict::NoReference,
        }
    };

    let Some((index, closeness)) = nearest else {
        return (*world_from_sensor, make_reference(state));
    };
    let distance = 2.0 * math::acos(math::clamp_unit(closeness));
    if distance > params.reference_spacing_rad {
        let verdict = make_reference(state);
        if verdict == YawVerdict::NewReference || distance > params.reference_radius_rad {
            return (*world_from_sensor, verdict);
        }
    }
    let Some(reference) = state.references[index].as_mut() else {
        return (*world_from_sensor, YawVerdict::NoReference);
    };

    let magnitude = field_world.norm();
    let reference_magnitude = reference.field_world.norm();
    let dip_difference = (dip(&field_world) - dip(&reference.field_world)).abs();
    let magnitude_difference = (magnitude - reference_magnitude).abs() / reference_magnitude;
    if dip_difference > params.dip_tolerance_rad || magnitude_difference > params.magnitude_tolerance {
        reference.disagreement_s += interval;
        if reference.disagreement_s > params.reference_timeout_s {
            state.references[index] = None;
        }
        return (*world_from_sensor, YawVerdict::Disturbed);
    }
    reference.disagreement_s = 0.0;

    let error = math::wrap_angle(math::atan2(field_world.y, field_world.x) - reference.heading());
    state.error_rad = error;
    let gain = math::gain_from_time_constant(interval, params.time_constant_s);
    state.last_correction_rad = -gain * error;
    let corrected = rotation_about_up(-gain * error) * world_from_sensor; // eq. 12
    (UnitQuaternion::new_normalize(corrected.into_inner()), YawVerdict::Used)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE_TOLERANCE: f64 = 1e-9;
    const FIELD: Vector3<f64> = Vector3::new(0.0, 20.0, -40.0); // north and down, µT

    fn reading(true_world_from_sensor: &UnitQuaternion<f64>) -> Vector3<f64> {
        true_world_from_sensor.inverse() * FIELD
    }

    #[test]
    fn dip_of_a_northern_field() {
        assert!((dip(&FIELD) - math::atan2(40.0, 20.0)).abs() < ANGLE_TOLERANCE);
    }

    #[test]
    fn first_reading_becomes_a_reference_then_drift_is_corrected() {
        let params = YawParams::default();
        let mut state = YawState::default();
        let truth = UnitQuaternion::identity();
        let (q, verdict) = correct(&params, &mut state, &truth, &reading(&truth), 0.0);
        assert_eq!(verdict, YawVerdict::NewReference);
        assert_eq!(state.reference_count(), 1);
        // A yaw drift of 0.1 rad: corrected towards the reference with time constant τ.
        let mut estimate = rotation_about_up(0.1) * q;
        let interval = 1.0 / 220.0;
        let steps = (params.time_constant_s / interval) as usize;
        for _ in 0..steps {
            advance(&mut state, interval);
            let (next, verdict) = correct(&params, &mut state, &estimate, &reading(&truth), 0.0);
            assert_eq!(verdict, YawVerdict::Used);
            estimate = next;
        }
        let remaining = estimate.angle_to(&truth);
        assert!((remaining - 0.1 * math::exp(-1.0)).abs() < 2e-3 * 0.1, "{remaining}");
    }

    #[test]
    fn a_disturbed_reading_is_not_used_and_a_lasting_change_drops_the_reference() {
        let params = YawParams::default();
        let mut state = YawState::default();
        let q = UnitQuaternion::identity();
        correct(&params, &mut state, &q, &reading(&q), 0.0);
        let disturbed = reading(&q) + Vector3::new(30.0, 0.0, 0.0);
        let interval = 0.01;
        let mut dropped = false;
        for _ in 0..((params.reference_timeout_s / interval) as usize + 2) {
            advance(&mut state, interval);
            let (after, verdict) = correct(&params, &mut state, &q, &disturbed, 0.0);
            assert_eq!(after, q);
            if state.reference_count() == 0 {
                dropped = true;
                break;
            }
            assert_eq!(verdict, YawVerdict::Disturbed);
        }
        assert!(dropped, "a reference that disagrees past the timeout must be dropped");
    }

    #[test]
    fn references_spread_over_orientations_and_are_capped() {
        let params = YawParams { max_references: 4, ..YawParams::default() };
        let mut state = YawState::default();
        for step in 0..10 {
            let q = rotation_about_up(0.5 * step as f64);
            correct(&params, &mut state, &q, &reading(&q), 0.0);
        }
        assert_eq!(state.reference_count(), 4);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = YawParams { max_references: 0, ..YawParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "yaw.max_references", .. })));
        let params = YawParams { reference_spacing_rad: 1.0, ..YawParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "yaw.reference_spacing_rad", .. })));
    }
}
