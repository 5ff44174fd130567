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
///
/// Three cuts that keep every number to the bit (docs/speed.md, "The slowest attempt"):
/// * a soft iron that is exactly `I` (a sphere fit) corrects by `p − h` alone: `I v`
///   adds `0 · vⱼ = ±0` to `1 · vᵢ = vᵢ`, which leaves `vᵢ` unchanged unless `vᵢ = ±0`
///   (then the sign of the zero could differ, and the product is made as before);
/// * the scatter matrix is summed in its lower triangle only, the part the eigenvalues
///   read (`uᵢ uⱼ = uⱼ uᵢ`: the full sum was symmetric to the bit, and the largest absolute
///   entry the eigenvalue routine scales by is the same);
/// * the coverage is the smaller of the cell fraction `c` and `3 λ_min`: when
///   `scatter − (c/3 + δ) I` is positive definite ([`smallest_eigenvalue_above`]) the
///   eigenvalues would give `3 λ_min > c`, so the coverage is `c` and they are not computed.
pub(super) fn measures(calibration: &MagCalibration, field_strength_ut: f64, points: &[Vector3<f64>]) -> Measures {
    let mut residual_sum = 0.0;
    let mut occupied: u32 = 0;
    let mut scatter = Matrix3::zeros();
    let mut direction_sum = Vector3::zeros();
    let mut count = 0usize;
    let identity = calibration.soft_iron == Matrix3::identity();
    for p in points {
        let shifted = p - calibration.offset;
        let corrected = if identity && shifted.x != 0.0 && shifted.y != 0.0 && shifted.z != 0.0 {
            shifted
        } else {
            calibration.soft_iron * shifted
        };
        let norm = corrected.norm();
        let residual = norm - field_strength_ut;
        residual_sum += residual * residual;
        if !(norm.is_finite() && norm > 0.0) {
            continue;
        }
        let u = corrected / norm;
        for column in 0..3 {
            for row in column..3 {
                scatter[(row, column)] += u[row] * u[column];
            }
        }
        occupied |= 1 << coverage_cell(&u);
        direction_sum += u;
        count += 1;
    }
    let rms_residual_ut = if points.is_empty() { 0.0 } else { math::sqrt(residual_sum / points.len() as f64) };
    if count == 0 {
        return Measures { rms_residual_ut, coverage: 0.0, mean_direction_length: 1.0 };
    }
    let cell_fraction = f64::from(occupied.count_ones()) / COVERAGE_CELLS as f64;
    let scatter = scatter / count as f64;
    let coverage = if smallest_eigenvalue_above(&scatter, cell_fraction / 3.0) {
        cell_fraction
    } else {
        let eigenvalues = scatter.symmetric_eigenvalues();
        let smallest = eigenvalues.min();
        let spread = if smallest.is_finite() { (3.0 * smallest).clamp(0.0, 1.0) } else { 0.0 };
        cell_fraction.min(spread)
    };
    Measures {
        rms_residual_ut,
        coverage,
        mean_direction_length: (direction_sum.norm() / count as f64).min(1.0),
    }
}

/// Margin of [`smallest_eigenvalue_above`] over the rounding of the eigenvalues (about
/// `1e-15` for a matrix whose entries are at most 1, as the mean of unit directions' outer
/// products).
const EIGENVALUE_MARGIN: f64 = 1e-9;

/// Whether `matrix − (threshold + EIGENVALUE_MARGIN) I` (its lower triangle; symmetric,
/// entries at most about 1) is positive definite: its `L D Lᵀ` pivots all positive
/// (Sylvester's criterion). The computed pivots are those of the matrix changed by about
/// `1e-15` (the factorisation's backward error), so then `λ_min > threshold + 1e-9 − 1e-15`
/// and the eigenvalue routine's `λ_min` (as close) exceeds `threshold`. False for NaN.
fn smallest_eigenvalue_above(matrix: &Matrix3<f64>, threshold: f64) -> bool {
    let shift = threshold + EIGENVALUE_MARGIN;
    let first = matrix[(0, 0)] - shift;
    if !(first > 0.0) {
        return false;
    }
    let (b21, b31, b32) = (matrix[(1, 0)], matrix[(2, 0)], matrix[(2, 1)]);
    let (l21, l31) = (b21 / first, b31 / first);
    let second = matrix[(1, 1)] - shift - l21 * b21;
    if !(second > 0.0) {
        return false;
    }
    let l32 = (b32 - l31 * b21) / second;
    let third = matrix[(2, 2)] - shift - l31 * b31 - l32 * l32 * second;
    third > 0.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// The positive-definiteness test agrees with the eigenvalues wherever the margin
    /// allows, and never says "above" when the eigenvalues say otherwise: on scatter
    /// matrices of caps, bands and planes of directions, at thresholds around `λ_min`.
    #[test]
    fn the_shift_test_never_contradicts_the_eigenvalues() {
        let mut verdicts = [0, 0];
        for (k, (half_angle, flattening)) in
            [(3.2, 1.0), (1.5, 1.0), (0.8, 1.0), (0.3, 1.0), (3.2, 0.3), (3.2, 0.01), (3.2, 0.0), (1.0, 0.0)].iter().enumerate()
        {
            let rotation = Rotation3::from_euler_angles(0.3 * k as f64, 1.1, -0.7);
            let mut scatter = Matrix3::zeros();
            for i in 0..64 {
                let theta: f64 = half_angle * ((i as f64 + 0.5) / 64.0).sqrt();
                let phi = i as f64 * 2.399_963;
                let v = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), flattening * theta.cos());
                let u = rotation * v.normalize();
                scatter += u * u.transpose() / 64.0;
            }
            let smallest = scatter.symmetric_eigenvalues().min();
            for factor in [0.0, 0.5, 0.9, 0.99, 0.999_999, 1.0, 1.000_001, 1.01, 2.0] {
                let threshold = factor * smallest;
                let above = smallest_eigenvalue_above(&scatter, threshold);
                assert!(!above || smallest > threshold, "case {k}, factor {factor}");
                if smallest > threshold + 2.0 * EIGENVALUE_MARGIN {
                    assert!(above, "case {k}, factor {factor}: {smallest} {threshold}");
                }
                verdicts[usize::from(above)] += 1;
            }
        }
        assert!(verdicts[0] > 0 && verdicts[1] > 0, "both verdicts: {verdicts:?}");
    }
}
