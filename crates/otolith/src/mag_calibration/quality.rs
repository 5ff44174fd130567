//! Quality measures of a magnetometer calibration `m = S (m̃ − h)` (see [`super::model`]) on
//! a set of raw points `m̃` (µT): the RMS residual of the corrected magnitude against the
//! field strength `F` (µT), and how well the corrected directions cover the sphere
//! (dimensionless, `[0, 1]`). Sec. VI asks for readings "in many directions"; these say
//! whether a set of readings has them.

use super::MagCalibration;
use crate::math;
use nalgebra::{Matrix3, Vector3};

/// Number of equal-area cells of the sphere partition used by [`direction_coverage`]: the
/// six faces of the circumscribed cube, each split into four quadrants.
pub const COVERAGE_CELLS: usize = 24;

/// Root mean square of `|S (p − h)| − field_strength_ut` over `points`, µT. 0 for no points.
pub fn corrected_rms_residual_ut(
    calibration: &MagCalibration,
    field_strength_ut: f64,
    points: &[Vector3<f64>],
) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let sum: f64 = points
        .iter()
        .map(|p| {
            let residual = calibration.correct(p).norm() - field_strength_ut;
            residual * residual
        })
        .sum();
    math::sqrt(sum / points.len() as f64)
}

/// Index in `0..COVERAGE_CELLS` of the cell holding the unit direction `u`: the cube face
/// of the largest component (axis and sign) and the quadrant given by the signs of the other
/// two components.
pub(super) fn coverage_cell(u: &Vector3<f64>) -> usize {
    let magnitudes = [u.x.abs(), u.y.abs(), u.z.abs()];
    let mut axis = 0;
    for k in 1..3 {
        if magnitudes[k] > magnitudes[axis] {
            axis = k;
        }
    }
    let first = (axis + 1) % 3;
    let second = (axis + 2) % 3;
    axis * 8
        + usize::from(u[axis] < 0.0) * 4
        + usize::from(u[first] < 0.0) * 2
        + usize::from(u[second] < 0.0)
}

/// How well the directions of the corrected points cover the sphere, in `[0, 1]`.
///
/// Defined as the smaller of two measures of the unit directions `uᵢ = S(pᵢ − h)/|S(pᵢ − h)|`:
/// * the fraction of the [`COVERAGE_CELLS`] equal-area cells (cube faces split in
///   quadrants) holding at least one direction — low when only a cap or one side is seen;
/// * `3 λ_min` of the direction scatter matrix `(1/n) Σ uᵢ uᵢᵀ` — low when the directions
///   are nearly in one plane (rotation about a single axis), 1 for an isotropic spread.
///
/// Points well spread over the whole sphere give about 0.8–1 (the cell fraction of `n`
/// random directions is about `1 − (23/24)ⁿ`: 0.64 for 24, 0.93 for 64); a hemisphere
/// gives at most about 0.6; a 45° cap about 0.2. Points that correct to zero are skipped.
pub fn direction_coverage(calibration: &MagCalibration, points: &[Vector3<f64>]) -> f64 {
    measures(calibration, 0.0, points).coverage
}

/// The length of the mean of the corrected points' unit directions, in `[0, 1]`: 1 when
/// they all point one way, about `(1 + cos θ)/2` for a cap of half-angle θ, 0 for directions
/// spread evenly over the sphere. Unlike the cell count of [`direction_coverage`] it changes
/// continuously with the extent of the directions: a device wobbling ±25° about one
/// orientation gives 0.91, a seated user's yaw ±90° and pitch ±40° 0.81 (field dip 60°) to
/// 0.87 (dip 75°). 1 for no usable point.
pub fn mean_direction_length(calibration: &MagCalibration, points: &[Vector3<f64>]) -> f64 {
    measures(calibration, 0.0, points).mean_direction_length
}

/// The three quality measures of `calibration` over `points`, each as its function above
/// defines it (the same operations in the same order, so the same numbers to the bit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Measures {
    /// [`corrected_rms_residual_ut`] against `field_strength_ut`, µT.
    pub(super) rms_residual_ut: f64,
    /// [`direction_coverage`].
    pub(super) coverage: f64,
    /// [`mean_direction_length`].
    pub(super) mean_direction_length: f64,
}

/// [`Measures`] in one pass over the points: each point is corrected once, not three times
/// (a fit's quality was about a third of its cost, docs/speed.md).
pub(super) fn measures(calibration: &MagCalibration, field_strength_ut: f64, points: &[Vector3<f64>]) -> Measures {
    let mut residual_sum = 0.0;
    let mut occupied: u32 = 0;
    let mut scatter = Matrix3::zeros();
    let mut direction_sum = Vector3::zeros();
    let mut count = 0usize;
    for p in points {
        let corrected = calibration.correct(p);
        let norm = corrected.norm();
        let residual = norm - field_strength_ut;
        residual_sum += residual * residual;
        if !(norm.is_finite() && norm > 0.0) {
            continue;
        }
        let u = corrected / norm;
        scatter += u * u.transpose();
        occupied |= 1 << coverage_cell(&u);
        direction_sum += u;
        count += 1;
    }
    let rms_residual_ut = if points.is_empty() { 0.0 } else { math::sqrt(residual_sum / points.len() as f64) };
    if count == 0 {
        return Measures { rms_residual_ut, coverage: 0.0, mean_direction_length: 1.0 };
    }
    let cell_fraction = f64::from(occupied.count_ones()) / COVERAGE_CELLS as f64;
    let eigenvalues = (scatter / count as f64).symmetric_eigenvalues();
    let smallest = eigenvalues.min();
    let spread = if smallest.is_finite() { (3.0 * smallest).clamp(0.0, 1.0) } else { 0.0 };
    Measures {
        rms_residual_ut,
        coverage: cell_fraction.min(spread),
        mean_direction_length: (direction_sum.norm() / count as f64).min(1.0),
    }
}
