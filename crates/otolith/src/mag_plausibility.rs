//! Whether the magnetometer calibration in use is plausible enough to correct heading.
//!
//! Model: a calibrated magnetometer reads a field of constant magnitude `F` in every
//! orientation (sec. VI), so the corrected magnitudes `|S (m̃ᵢ − h)|` of readings taken in
//! different orientations agree. A hard-iron offset `h` that the calibration does not remove
//! makes them spread by up to `|h|`, and turns the measured heading by as much as
//! `atan(|h| / F_horizontal)` — tens of degrees for an uncalibrated headset. The spread is
//! measured on the last [`RECENT_POINTS`] raw readings that are each at least
//! `separation_ut` from the previous one (so that holding still adds nothing):
//!
//! `spread = √(mean(|cᵢ|²) − mean(|cᵢ|)²) / mean(|cᵢ|)`, `cᵢ = S (m̃ᵢ − h)`,
//!
//! and the calibration is plausible while fewer than [`MIN_POINTS`] readings are held or
//! their spread is at most `max_spread_fraction`. Being recent, the test recovers when a
//! temporary disturbance (a magnet attached for a while) ends. A calibration not yet known
//! (given, accepted, or verified by the gyro: see [`crate::tracker`]) is verified by
//! magnitudes ([`verifies`]) only over the in-use calibrator's kept readings, and only when
//! their directions cover the sphere well (`min_verification_coverage`): over a cap of
//! directions of half-angle θ a hard iron `h` along the field changes the magnitudes by
//! about `|h| θ²/2` but turns the heading by up to `|h| θ / F_horizontal`.

use crate::error::require_positive;
use crate::mag_calibration::MagCalibration;
use crate::{math, Error};
use nalgebra::Vector3;

/// Readings the spread is measured on.
pub const RECENT_POINTS: usize = 16;
/// Readings needed before the spread can make a calibration implausible.
pub const MIN_POINTS: usize = 8;

/// Parameters of the plausibility test. Field paths in errors are `mag_plausibility.<name>`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagPlausibilityParams {
    /// Largest RMS spread of the corrected magnitudes, as a fraction of their mean.
    /// Default 0.06 (twice the in-use calibrator's accepted residual).
    pub max_spread_fraction: f64,
    /// A reading is kept when it is at least this far from the previous kept one, µT.
    /// Default 5.0.
    pub separation_ut: f64,
    /// Until a calibration is verified, the in-use calibrator's kept readings verify it by
    /// their magnitudes (spread at most `max_spread_fraction`) only when their corrected
    /// directions cover at least this much of the sphere
    /// ([`crate::mag_calibration::direction_coverage`], in `[0, 1]`): over a cap of
    /// directions a hard iron along the field changes the magnitudes only to second order
    /// in the cap's size but the heading to first order. Above 1 turns the magnitude
    /// verification off. Default 0.5 (a seated user's range covers about 0.25).
    pub min_verification_coverage: f64,
}

impl Default for MagPlausibilityParams {
    fn default() -> Self {
        Self { max_spread_fraction: 0.06, separation_ut: 5.0, min_verification_coverage: 0.5 }
    }
}

impl MagPlausibilityParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("mag_plausibility.max_spread_fraction", self.max_spread_fraction)?;
        require_positive("mag_plausibility.separation_ut", self.separation_ut)?;
        crate::error::require_non_negative("mag_plausibility.min_verification_coverage", self.min_verification_coverage)
    }
}

/// The recent readings and the verdict on the calibration in use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagPlausibility {
    points: [Vector3<f64>; RECENT_POINTS],
    len: usize,
    /// Index of the most recently kept reading.
    last: usize,
    /// That reading (infinite before the first: every reading is then far from it), held
    /// apart so that the per-reading test reads it without an index.
    last_point: Vector3<f64>,
    /// The spread of the last evaluation, `None` before [`MIN_POINTS`] readings.
    pub spread_fraction: Option<f64>,
    /// Whether the calibration in use is plausible (not contradicted by recent readings).
    pub plausible: bool,
}

impl Default for MagPlausibility {
    fn default() -> Self {
        Self {
            points: [Vector3::zeros(); RECENT_POINTS],
            len: 0,
            last: 0,
            last_point: Vector3::repeat(f64::INFINITY),
            spread_fraction: None,
            plausible: true,
        }
    }
}

impl MagPlausibility {
    /// Takes one raw reading (finite, µT); re-evaluates `calibration` when it was kept.
    /// Returns whether the calibration is plausible.
    pub fn observe(&mut self, params: &MagPlausibilityParams, calibration: &MagCalibration, raw: &Vector3<f64>) -> bool {
        let far = (raw - self.last_point).norm_squared() >= params.separation_ut * params.separation_ut;
        if far {
            self.last = if self.len == 0 { 0 } else { (self.last + 1) % RECENT_POINTS };
            self.points[self.last] = *raw;
            self.last_point = *raw;
            self.len = (self.len + 1).min(RECENT_POINTS);
            self.evaluate(params, calibration);
        }
        self.plausible
    }

    /// Re-evaluates the held readings under `calibration` (e.g. a new one).
    pub fn evaluate(&mut self, params: &MagPlausibilityParams, calibration: &MagCalibration) -> bool {
        self.spread_fraction = spread_fraction(calibration, &self.points[..self.len]);
        self.plausible = self.spread_fraction.is_none_or(|spread| spread <= params.max_spread_fraction);
        self.plausible
    }

    /// Forgets the held readings (plausible until new ones contradict it).
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

/// RMS spread of the corrected magnitudes of `points` about their mean, as a fraction of
/// the mean; `None` for fewer than [`MIN_POINTS`] points or a zero mean.
pub fn spread_fraction(calibration: &MagCalibration, points: &[Vector3<f64>]) -> Option<f64> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let n = points.len() as f64;
    let (mut sum, mut sum_squares) = (0.0, 0.0);
    for point in points {
        let magnitude = calibration.correct(point).norm();
        sum += magnitude;
        sum_squares += magnitude * magnitude;
    }
    let mean = sum / n;
    if !(mean > 0.0) {
        return None;
    }
    Some(math::sqrt((sum_squares / n - mean * mean).max(0.0)) / mean)
}

/// Whether the raw readings `points` (the in-use calibrator's kept ones) verify
/// `calibration` by their magnitudes: at least `2 MIN_POINTS` of them, their corrected
/// magnitudes spread by at most `max_spread_fraction`, and their corrected directions
/// covering at least `min_verification_coverage` of the sphere.
pub fn verifies(params: &MagPlausibilityParams, calibration: &MagCalibration, points: &[Vector3<f64>]) -> bool {
    points.len() >= 2 * MIN_POINTS
        && params.min_verification_coverage <= 1.0
        && spread_fraction(calibration, points).is_some_and(|spread| spread <= params.max_spread_fraction)
        && crate::mag_calibration::direction_coverage(calibration, points) >= params.min_verification_coverage
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    const FIELD: Vector3<f64> = Vector3::new(0.0, 24.0, -41.6); // 48 µT, dip 60°

    fn readings(hard_iron: Vector3<f64>) -> impl Iterator<Item = Vector3<f64>> {
        (0..200).map(move |i| {
            let t = i as f64 * 0.05;
            let head = UnitQuaternion::from_euler_angles(0.6 * (0.7 * t).sin(), 0.0, 1.5 * t.sin());
            head.inverse() * FIELD + hard_iron
        })
    }

    #[test]
    fn a_calibrated_magnetometer_is_plausible_and_hard_iron_is_not() {
        let params = MagPlausibilityParams::default();
        let identity = MagCalibration::identity();
        let mut clean = MagPlausibility::default();
        let verdicts: Vec<bool> = readings(Vector3::zeros()).map(|m| clean.observe(&params, &identity, &m)).collect();
        assert!(verdicts.iter().all(|v| *v), "spread {:?}", clean.spread_fraction);
        let hard_iron = Vector3::new(20.0, -15.0, 10.0);
        let mut raw = MagPlausibility::default();
        let verdicts: Vec<bool> = readings(hard_iron).map(|m| raw.observe(&params, &identity, &m)).collect();
        assert!(!verdicts.last().unwrap(), "spread {:?}", raw.spread_fraction);
        assert!(raw.evaluate(&params, &MagCalibration::from_offset(hard_iron)), "the right calibration is plausible");
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = MagPlausibilityParams { separation_ut: 0.0, ..Default::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "mag_plausibility.separation_ut", .. })));
    }
}
