//! The least-squares ellipsoid fit of paper sec. VI ("spin the Rift in many directions … a
//! least-squares fit of an ellipsoid to the raw data"), giving hard iron `h` (µT), soft
//! iron `S` (`det S = 1`) and field strength `F` (µT) of the model in [`super::model`].
//!
//! The general quadric `xᵀ A x + 2 gᵀ x = 1` (nine coefficients: the six of the symmetric
//! `A`, the three of `g`) is fitted to centred and scaled points through accumulated 9×9
//! normal equations ([`EllipsoidAccumulator`]). Then `h = −A⁻¹ g`, `(m̃ − h)ᵀ M (m̃ − h) = 1`
//! with `M = A / (1 + hᵀ A h)`, and `S = F M^½` (symmetric square root). Degenerate point
//! sets and quadrics that are not reasonably shaped ellipsoids give [`Error::Degenerate`].

use super::quality::measures;
use super::MagCalibration;
use crate::error::require_positive;
use crate::math;
use crate::Error;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Rows [`EllipsoidAccumulator::accumulate_rows`] makes before it sums them.
const BLOCK_ROWS: usize = 64;

/// Room for the rows of [`EllipsoidAccumulator::accumulate_rows`] (kept by a caller that fits
/// often, so that it is not cleared for every fit).
pub(super) type EllipsoidRows = [SVector<f64, 9>; BLOCK_ROWS];

/// Room for the rows, empty.
pub(super) fn ellipsoid_rows() -> EllipsoidRows {
    [SVector::zeros(); BLOCK_ROWS]
}

/// Points an ellipsoid fit needs at least: the quadric has nine parameters.
pub const ELLIPSOID_MIN_POINTS: usize = 9;

/// Largest ratio of longest to shortest semi-axis that [`fit_ellipsoid`] accepts as an
/// ellipsoid. A more elongated fit comes from nearly planar or nearly collinear data, not
/// from a real magnetometer, and is reported as [`Error::Degenerate`].
pub const MAX_ELLIPSOID_AXIS_RATIO: f64 = 10.0;

/// Smallest ratio of the smallest to the largest eigenvalue of the (centred, scaled) 9×9
/// normal matrix for which the quadric is considered determined. Below it the points lie on
/// a plane, a line or too few distinct positions.
pub const NORMAL_MATRIX_MIN_CONDITION: f64 = 1e-10;

/// The geometric result of solving the quadric: calibration and sphere radius, without
/// point-based quality measures (see [`EllipsoidFit`] for those).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidSolution {
    /// Offset `h` (centre), µT, and soft-iron `S` (symmetric, `det S = 1`).
    pub calibration: MagCalibration,
    /// Field strength `F`, µT: the geometric mean of the semi-axes, the radius of the
    /// corrected sphere.
    pub field_strength_ut: f64,
    /// Semi-axes of the raw-reading ellipsoid, µT, ascending.
    pub radii_ut: Vector3<f64>,
    /// Estimated standard deviation of the offset along its worst-determined direction,
    /// µT: the least-squares covariance of the quadric coefficients (algebraic residual per
    /// degree of freedom × inverse normal matrix) propagated to first order to `h = −A⁻¹ g`.
    /// Large when the points cover only part of the ellipsoid. ∞ with exactly 9 points.
    pub offset_uncertainty_ut: f64,
}

/// A least-squares ellipsoid fit with its quality measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidFit {
    /// The calibration; `soft_iron` is symmetric positive definite with unit determinant
    /// ([`MagCalibration::from_offset`] with `S = I` for a sphere fit).
    pub calibration: MagCalibration,
    /// Field strength `F`, µT: radius of the sphere the corrected points lie on (geometric
    /// mean of the ellipsoid semi-axes).
    pub field_strength_ut: f64,
    /// Root mean square over the fitted points of `|corrected| − F`, µT.
    pub rms_residual_ut: f64,
    /// [`direction_coverage`] of the fitted points, in `[0, 1]`.
    pub coverage: f64,
    /// [`mean_direction_length`](super::mean_direction_length) of the fitted points, in
    /// `[0, 1]`: near 1 when they are one-sided (a small cap of directions).
    pub mean_direction_length: f64,
    /// Semi-axes of the raw-reading ellipsoid, µT, ascending (all equal to `F` for a sphere
    /// fit).
    pub radii_ut: Vector3<f64>,
    /// Estimated standard deviation of the offset along its worst-determined direction, µT
    /// (see [`EllipsoidSolution::offset_uncertainty_ut`]; for a four-point sphere fit,
    /// [`SphereFit::noise_gain`](super::SphereFit::noise_gain) × `rms_residual_ut`). Large when the points cover only part
    /// of the sphere, which residual and coverage alone cannot always reveal.
    pub offset_uncertainty_ut: f64,
    /// Number of points the fit used.
    pub point_count: usize,
}

impl EllipsoidFit {
    /// `rms_residual_ut / field_strength_ut`, dimensionless.
    pub fn relative_rms_residual(&self) -> f64 {
        self.rms_residual_ut / self.field_strength_ut
    }

    /// Ratio of the longest to the shortest semi-axis, ≥ 1 (1 for a sphere).
    pub fn axis_ratio(&self) -> f64 {
        self.radii_ut.z / self.radii_ut.x
    }

    /// `offset_uncertainty_ut / field_strength_ut`, dimensionless.
    pub fn relative_offset_uncertainty(&self) -> f64 {
        self.offset_uncertainty_ut / self.field_strength_ut
    }

    /// A fit with the quality measures of `calibration` over `points`.
    pub(super) fn evaluate(
        calibration: MagCalibration,
        field_strength_ut: f64,
        radii_ut: Vector3<f64>,
        offset_uncertainty_ut: f64,
        points: &[Vector3<f64>],
    ) -> Self {
        let measures = measures(&calibration, field_strength_ut, points);
        Self {
            calibration,
            field_strength_ut,
            rms_residual_ut: measures.rms_residual_ut,
            coverage: measures.coverage,
            mean_direction_length: measures.mean_direction_length,
            radii_ut,
            offset_uncertainty_ut,
            point_count: points.len(),
        }
    }
}

/// Accumulated normal equations of the quadric fit `D v = 1`, with no allocation.
///
/// Points are shifted by `reference` and divided by `scale_ut` before they enter (for
/// conditioning: choose `reference` inside the ellipsoid, e.g. near the centre of the data,
/// and `scale_ut` about the spread of the data). Each point adds the row
/// `d = [x², y², z², 2xy, 2xz, 2yz, 2x, 2y, 2z]` of the scaled coordinates to `Σ d dᵀ`
/// (its lower triangle) and `Σ d`; [`EllipsoidAccumulator::remove`] subtracts it again, so a sliding set can be
/// kept without refitting from scratch.
#[derive(Debug, Clone, PartialEq)]
pub struct EllipsoidAccumulator {
    reference: Vector3<f64>,
    scale_ut: f64,
    normal: SMatrix<f64, 9, 9>,
    rhs: SVector<f64, 9>,
    count: usize,
}

impl EllipsoidAccumulator {
    /// An empty accumulator for points near `reference` (µT) with spread about `scale_ut`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when `reference` is not finite or `scale_ut` is not
    /// finite and positive.
    pub fn new(reference: Vector3<f64>, scale_ut: f64) -> Result<Self, Error> {
        if !reference.iter().all(|v| v.is_finite()) {
            return Err(Error::InvalidParameter {
                field: "ellipsoid_accumulator.reference",
                reason: "must be finite",
            });
        }
        require_positive("ellipsoid_accumulator.scale_ut", scale_ut)?;
        Ok(Self { reference, scale_ut, normal: SMatrix::zeros(), rhs: SVector::zeros(), count: 0 })
    }

    /// An empty accumulator about the origin at unit scale (a placeholder to be replaced).
    pub(super) fn placeholder() -> Self {
        Self { reference: Vector3::zeros(), scale_ut: 1.0, normal: SMatrix::zeros(), rhs: SVector::zeros(), count: 0 }
    }

    /// The design row of `point` in scaled coordinates.
    fn row(&self, point: &Vector3<f64>) -> SVector<f64, 9> {
        Self::scaled_row(&((point - self.reference) / self.scale_ut))
    }

    /// The design row of the scaled coordinates `y = (point − reference) / scale_ut`.
    fn scaled_row(y: &Vector3<f64>) -> SVector<f64, 9> {
        SVector::<f64, 9>::from([
            y.x * y.x,
            y.y * y.y,
            y.z * y.z,
            2.0 * y.x * y.y,
            2.0 * y.x * y.z,
            2.0 * y.y * y.z,
            2.0 * y.x,
            2.0 * y.y,
            2.0 * y.z,
        ])
    }

    /// Adds `sign` (±1) times the point's row to the sums: the lower triangle of `Σ d dᵀ`
    /// only, the part the eigenvalues and the Cholesky factor read.
    fn accumulate(&mut self, point: &Vector3<f64>, sign: f64) {
        self.accumulate_row(&self.row(point), sign);
    }

    /// Adds `sign` times the design row `d` to the sums.
    fn accumulate_row(&mut self, d: &SVector<f64, 9>, sign: f64) {
        for column in 0..9 {
            let scaled = sign * d[column];
            for row in column..9 {
                self.normal[(row, column)] += d[row] * scaled;
            }
        }
        self.rhs += d * sign;
    }

    /// Adds the `count` design rows `row(i)` (as `accumulate_row` one by one, with sign 1:
    /// the same products added in the same order to each entry, so the same sums to the
    /// bit), a block of [`BLOCK_ROWS`] rows at a time: the rows made once, then each
    /// column's sums kept in registers over the block (a column of constant length per
    /// macro arm), not loaded and stored once per point as one row at a time does.
    fn accumulate_rows(&mut self, count: usize, row: impl Fn(usize) -> SVector<f64, 9>, rows: &mut EllipsoidRows) {
        for start in (0..count).step_by(BLOCK_ROWS) {
            let block = &mut rows[..(count - start).min(BLOCK_ROWS)];
            for (k, d) in block.iter_mut().enumerate() {
                *d = row(start + k);
                self.rhs += *d * 1.0;
            }
            let block = &*block;
            macro_rules! columns {
                ($($column:literal)*) => {$({
                    let mut sums = [0.0; 9];
                    for row in $column..9 {
                        sums[row] = self.normal[(row, $column)];
                    }
                    for d in block {
                        let scaled = 1.0 * d[$column];
                        for row in $column..9 {
                            sums[row] += d[row] * scaled;
                        }
                    }
                    for row in $column..9 {
                        self.normal[(row, $column)] = sums[row];
                    }
                })*};
            }
            columns!(0 1 2 3 4 5 6 7 8);
        }
    }

    /// Adds one point, µT.
    ///
    /// # Errors
    /// [`Error::Degenerate`] for a non-finite point, which is not added.
    pub fn add(&mut self, point: &Vector3<f64>) -> Result<(), Error> {
        if !point.iter().all(|v| v.is_finite()) {
            return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
        }
        self.accumulate(point, 1.0);
        self.count += 1;
        Ok(())
    }

    /// Removes a point that was added before (the caller keeps track of which).
    ///
    /// # Errors
    /// [`Error::Degenerate`] for a non-finite point or an empty accumulator; nothing changes.
    pub fn remove(&mut self, point: &Vector3<f64>) -> Result<(), Error> {
        if !point.iter().all(|v| v.is_finite()) {
            return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
        }
        if self.count == 0 {
            return Err(Error::Degenerate { reason: "no point to remove" });
        }
        self.accumulate(point, -1.0);
        self.count -= 1;
        Ok(())
    }

    /// Number of points currently accumulated.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Forgets all points (keeps reference and scale).
    pub fn clear(&mut self) {
        self.normal = SMatrix::zeros();
        self.rhs = SVector::zeros();
        self.count = 0;
    }

    /// Solves the normal equations and converts the quadric into a calibration.
    ///
    /// # Errors
    /// * [`Error::TooFewPoints`] with fewer than [`ELLIPSOID_MIN_POINTS`] points;
    /// * [`Error::Degenerate`] when the normal matrix is singular to within
    ///   [`NORMAL_MATRIX_MIN_CONDITION`] (coplanar, collinear or repeated points), when the
    ///   quadric is not an ellipsoid (shape matrix not positive definite), or when it is more
    ///   elongated than [`MAX_ELLIPSOID_AXIS_RATIO`].
    pub fn solve(&self) -> Result<EllipsoidSolution, Error> {
        if self.count < ELLIPSOID_MIN_POINTS {
            return Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: self.count });
        }
        // The solve and the covariance from the Cholesky factor. The condition test first by a
        // bound from it: with `N = L Lᵀ` (positive semi-definite), `λ_max ≤ tr N` and
        // `λ_min = 1/λ_max(N⁻¹) ≥ 1/tr N⁻¹ = 1/‖L⁻¹‖²_F`; when `1/‖L⁻¹‖²_F` exceeds
        // `4 NORMAL_MATRIX_MIN_CONDITION tr N` (the 4 far beyond the rounding of either side)
        // the test passes, and the eigenvalues (a 9×9 tridiagonalisation, about 20 000
        // instructions) are computed only otherwise: the same verdicts.
        let factor = self.normal.cholesky();
        let trace = self.normal.trace();
        let passes = factor.as_ref().is_some_and(|factor| {
            // `L⁻¹` solved in place from `I` with the factor's lower triangle (what
            // `l().solve_lower_triangular` reads, without its two copies).
            let mut inverse = SMatrix::<f64, 9, 9>::identity();
            factor.l_dirty().solve_lower_triangular_mut(&mut inverse) && {
                let bound = 1.0 / inverse.norm_squared();
                trace.is_finite() && trace > 0.0 && bound > 4.0 * NORMAL_MATRIX_MIN_CONDITION * trace
            }
        });
        let undetermined =
            Error::Degenerate { reason: "points do not determine an ellipsoid (coplanar, collinear or repeated)" };
        if !passes {
            // The eigenvalues alone (the eigenvectors would cost three times as much).
            let eigenvalues = self.normal.symmetric_eigenvalues();
            let largest = eigenvalues.max();
            let smallest = eigenvalues.min();
            if !(largest.is_finite() && smallest.is_finite() && largest > 0.0) {
                return Err(Error::Degenerate { reason: "ellipsoid normal equations are not finite" });
            }
            if smallest <= NORMAL_MATRIX_MIN_CONDITION * largest {
                return Err(undetermined);
            }
        }
        let factor = factor.ok_or(undetermined)?;
        let v = factor.solve(&self.rhs);
        // Algebraic residual |D v − 1|² = n − vᵀb at the solution (vᵀ N v = vᵀ b).
        let residual_squared = (self.count as f64 - v.dot(&self.rhs)).max(0.0);
        let quadratic = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
        let linear = Vector3::new(v[6], v[7], v[8]);
        let not_ellipsoid = Error::Degenerate { reason: "fitted quadric is not an ellipsoid" };
        let inverse = quadratic.try_inverse().ok_or(not_ellipsoid.clone())?;
        let center_scaled = -(inverse * linear);
        let constant = 1.0 + center_scaled.dot(&(quadratic * center_scaled));
        if !(constant.is_finite() && constant != 0.0) {
            return Err(not_ellipsoid);
        }
        // (y − c)ᵀ M (y − c) = 1 in scaled coordinates.
        let shape = quadratic / constant;
        let shape = 0.5 * (shape + shape.transpose());
        let shape_eigen = shape.symmetric_eigen();
        let mu = shape_eigen.eigenvalues;
        if !mu.iter().all(|m| m.is_finite() && *m > 0.0) {
            return Err(not_ellipsoid);
        }
        let (mu_min, mu_max) = (mu.min(), mu.max());
        if mu_max > MAX_ELLIPSOID_AXIS_RATIO * MAX_ELLIPSOID_AXIS_RATIO * mu_min {
            return Err(Error::Degenerate {
                reason: "fitted ellipsoid is too elongated (axis ratio above the limit)",
            });
        }
        // Geometric-mean radius G = (μ₁μ₂μ₃)^(−1/6); S = G M^½ has det S = 1.
        let geometric_radius =
            math::exp(-(math::ln(mu[0]) + math::ln(mu[1]) + math::ln(mu[2])) / 6.0);
        let roots = Vector3::new(
            geometric_radius * math::sqrt(mu[0]),
            geometric_radius * math::sqrt(mu[1]),
            geometric_radius * math::sqrt(mu[2]),
        );
        let vectors = shape_eigen.eigenvectors;
        let soft_iron = vectors * Matrix3::from_diagonal(&roots) * vectors.transpose();
        let soft_iron = 0.5 * (soft_iron + soft_iron.transpose());
        let offset_uncertainty_ut = self.scale_ut
            * offset_standard_deviation(
                &factor,
                &inverse,
                &center_scaled,
                residual_squared,
                self.count,
            );
        let mut radii = [
            self.scale_ut / math::sqrt(mu[0]),
            self.scale_ut / math::sqrt(mu[1]),
            self.scale_ut / math::sqrt(mu[2]),
        ];
        radii.sort_unstable_by(|a, b| a.total_cmp(b));
        let calibration =
            MagCalibration { offset: self.reference + self.scale_ut * center_scaled, soft_iron };
        let field_strength_ut = self.scale_ut * geometric_radius;
        if !(calibration.is_valid() && field_strength_ut.is_finite()) {
            return Err(not_ellipsoid);
        }
        Ok(EllipsoidSolution {
            calibration,
            field_strength_ut,
            radii_ut: Vector3::new(radii[0], radii[1], radii[2]),
            offset_uncertainty_ut,
        })
    }
}

/// Largest standard deviation of the scaled centre `c = −A⁻¹ g`, propagated to first order
/// from the least-squares covariance `σ² N⁻¹` of the quadric coefficients, with `σ²` the
/// algebraic residual per degree of freedom. ∞ when there is no degree of freedom left.
fn offset_standard_deviation(
    normal_factor: &nalgebra::Cholesky<f64, nalgebra::Const<9>>,
    quadratic_inverse: &Matrix3<f64>,
    center: &Vector3<f64>,
    residual_squared: f64,
    count: usize,
) -> f64 {
    if count <= ELLIPSOID_MIN_POINTS {
        return f64::INFINITY;
    }
    let variance = residual_squared / (count - ELLIPSOID_MIN_POINTS) as f64;
    // Columns of ∂c/∂v: −A⁻¹ (∂A/∂vₖ c + ∂g/∂vₖ).
    let (x, y, z) = (center.x, center.y, center.z);
    let derivatives = [
        Vector3::new(x, 0.0, 0.0),
        Vector3::new(0.0, y, 0.0),
        Vector3::new(0.0, 0.0, z),
        Vector3::new(y, x, 0.0),
        Vector3::new(z, 0.0, x),
        Vector3::new(0.0, z, y),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
    ];
    let mut jacobian = SMatrix::<f64, 3, 9>::zeros();
    for (k, d) in derivatives.iter().enumerate() {
        jacobian.set_column(k, &(-(quadratic_inverse * d)));
    }
    // J N⁻¹ Jᵀ = XᵀX with L X = Jᵀ (N = L Lᵀ).
    let Some(projected) = normal_factor.l_dirty().solve_lower_triangular(&jacobian.transpose()) else {
        return f64::INFINITY;
    };
    let covariance = projected.transpose() * projected;
    let largest = (variance * covariance).symmetric_eigenvalues().max();
    if largest.is_finite() {
        math::sqrt(largest.max(0.0))
    } else {
        f64::INFINITY
    }
}

/// Least-squares ellipsoid fit of raw magnetometer readings (µT), paper sec. VI.
///
/// The points are centred on their mean and scaled by their RMS distance from it, the
/// quadric is fitted through [`EllipsoidAccumulator`], and the result is evaluated on the
/// same points (`rms_residual_ut`, `coverage`). No allocation.
///
/// # Errors
/// * [`Error::TooFewPoints`] with fewer than [`ELLIPSOID_MIN_POINTS`] points;
/// * [`Error::Degenerate`] for a non-finite point, coincident points, points on a plane or a
///   line, or a quadric that is not an ellipsoid with axis ratio at most
///   [`MAX_ELLIPSOID_AXIS_RATIO`].
pub fn fit_ellipsoid(points: &[Vector3<f64>]) -> Result<EllipsoidFit, Error> {
    let centring = Centring::of(points);
    fit_ellipsoid_centred(points, &centring, |i| centring.scaled(&points[i]))
}

/// The centring of [`fit_ellipsoid`] and [`super::fit_sphere`] (the same for both): the
/// points' centroid, µT, and their RMS distance to it, µT, computed once when both fits
/// are made on the same points (the in-use calibrator's attempt and its sphere fallback).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Centring {
    /// All points finite (the rest is meaningless otherwise).
    pub(super) finite: bool,
    pub(super) centroid: Vector3<f64>,
    pub(super) scale: f64,
}

impl Centring {
    /// The centring of `points`.
    pub(super) fn of(points: &[Vector3<f64>]) -> Self {
        let finite = points.iter().all(|p| p.iter().all(|v| v.is_finite()));
        let count = points.len() as f64;
        let centroid = points.iter().fold(Vector3::zeros(), |sum, p| sum + p) / count;
        let spread_squared = points.iter().map(|p| (p - centroid).norm_squared()).sum::<f64>() / count;
        Self { finite, centroid, scale: math::sqrt(spread_squared) }
    }

    /// `point` shifted by the centroid and divided by the scale.
    #[inline(always)]
    pub(super) fn scaled(&self, point: &Vector3<f64>) -> Vector3<f64> {
        (point - self.centroid) / self.scale
    }
}

/// [`fit_ellipsoid`] with the points' `centring` and `scaled(i)`, point `i` scaled by it.
pub(super) fn fit_ellipsoid_centred(
    points: &[Vector3<f64>],
    centring: &Centring,
    scaled: impl Fn(usize) -> Vector3<f64>,
) -> Result<EllipsoidFit, Error> {
    let mut accumulator = EllipsoidAccumulator::placeholder();
    let mut rows = ellipsoid_rows();
    ellipsoid_normal_equations(&mut accumulator, &mut rows, points, centring, scaled)?;
    ellipsoid_from_normal_equations(&accumulator, points)
}

/// The first part of [`fit_ellipsoid_centred`]: the normal equations of `points` (with
/// their `centring` and `scaled(i)`) into `accumulator` (`rows` the room for their rows),
/// or why there are none.
pub(super) fn ellipsoid_normal_equations(
    accumulator: &mut EllipsoidAccumulator,
    rows: &mut EllipsoidRows,
    points: &[Vector3<f64>],
    centring: &Centring,
    scaled: impl Fn(usize) -> Vector3<f64>,
) -> Result<(), Error> {
    if points.len() < ELLIPSOID_MIN_POINTS {
        return Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: points.len() });
    }
    if !centring.finite {
        return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
    }
    let (centroid, scale) = (centring.centroid, centring.scale);
    let magnitude = centroid.norm().max(scale);
    if !(scale.is_finite() && scale > 1e-12 * magnitude && scale > 0.0) {
        return Err(Error::Degenerate { reason: "magnetometer points coincide" });
    }
    *accumulator = EllipsoidAccumulator::new(centroid, scale)?;
    // The points are finite (tested above): `add`'s test and its scaling are not repeated.
    accumulator.accumulate_rows(points.len(), |i| EllipsoidAccumulator::scaled_row(&scaled(i)), rows);
    accumulator.count = points.len();
    Ok(())
}

/// The second part of [`fit_ellipsoid_centred`]: the ellipsoid of `accumulator` (the normal
/// equations of `points`) with its quality measures over `points`.
pub(super) fn ellipsoid_from_normal_equations(
    accumulator: &EllipsoidAccumulator,
    points: &[Vector3<f64>],
) -> Result<EllipsoidFit, Error> {
    let solution = accumulator.solve()?;
    Ok(EllipsoidFit::evaluate(
        solution.calibration,
        solution.field_strength_ut,
        solution.radii_ut,
        solution.offset_uncertainty_ut,
        points,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The condition test's bound from the Cholesky factor gives the eigenvalues' verdict,
    /// on caps of directions from nearly a hemisphere down to nearly one point (half-angles
    /// 0.24–0.27 rad put the smallest eigenvalue between 1 and 5 `NORMAL_MATRIX_MIN_CONDITION`
    /// times the largest, where the bound leaves the test to the eigenvalues).
    #[test]
    fn the_condition_bound_gives_the_eigenvalues_verdict() {
        let mut verdicts = [0, 0];
        for half_angle in [1.5, 0.5, 0.3, 0.27, 0.26, 0.25, 0.24, 0.23, 0.2, 0.1, 0.03, 0.01, 0.001, 1e-4] {
            let mut accumulator = EllipsoidAccumulator::new(Vector3::new(3.0, -2.0, 1.0), 40.0).unwrap();
            for i in 0..64 {
                let theta: f64 = half_angle * math::sqrt((i as f64 + 0.5) / 64.0);
                let phi = i as f64 * 2.399_963;
                let direction = Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
                accumulator.add(&(Vector3::new(3.0, -2.0, 1.0) + 40.0 * direction)).unwrap();
            }
            let eigenvalues = accumulator.normal.symmetric_eigenvalues();
            let conditioned = eigenvalues.min() > NORMAL_MATRIX_MIN_CONDITION * eigenvalues.max()
                && accumulator.normal.cholesky().is_some();
            let undetermined = matches!(accumulator.solve(),
                Err(Error::Degenerate { reason }) if reason.starts_with("points do not determine"));
            assert_eq!(undetermined, !conditioned, "half-angle {half_angle}");
            verdicts[usize::from(conditioned)] += 1;
        }
        assert!(verdicts[0] > 0 && verdicts[1] > 0, "both verdicts: {verdicts:?}");
    }
}
