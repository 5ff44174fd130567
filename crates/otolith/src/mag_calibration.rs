//! Magnetometer calibration: hard iron, soft iron, ellipsoid and four-point sphere fits, and
//! automatic in-use calibration (paper sec. VI).
//!
//! ## Model
//! A raw reading `m̃` (µT, sensor frame) of a field of constant magnitude lies on an
//! ellipsoid. The calibration maps it back onto a sphere:
//!
//! ```text
//! m = S (m̃ − h)        |m| = F for every orientation
//! ```
//!
//! * `h` — hard-iron offset, µT: the field of magnetised parts fixed to the sensor, the centre
//!   of the ellipsoid ([`MagCalibration::offset`]).
//! * `S` — soft-iron matrix, dimensionless, symmetric positive definite: undoes the
//!   distortion of fields passing through ferrous parts ([`MagCalibration::soft_iron`]).
//! * `F` — field strength, µT: the magnitude of the corrected field (Earth's field plus the
//!   indoor field, 25–65 µT outdoors, anything indoors).
//!
//! The overall scale of `S` cannot be observed from the shape of the data alone (a
//! uniformly stronger field and a uniformly weaker `S` give the same readings). The fits
//! here fix it by **`det S = 1`**: `F` is then the geometric mean of the ellipsoid's three
//! semi-axes, `F = (r₁ r₂ r₃)^⅓`, and `S` stretches the short axes and shrinks the long ones
//! by the same factors. Only the direction of the corrected field matters for yaw
//! correction (sec. VI, principle 5), and that is unaffected by the choice.
//!
//! ## Fits
//! * [`fit_ellipsoid`] — least squares over many readings ("spin the Rift in many
//!   directions … a least-squares fit of an ellipsoid to the raw data"): the general quadric
//!   `xᵀ A x + 2 gᵀ x = 1` (nine coefficients: the six of the symmetric `A`, the three of
//!   `g`) is fitted to centred and scaled points through accumulated 9×9 normal equations
//!   ([`EllipsoidAccumulator`]). Then `h = −A⁻¹ g`, `(m̃ − h)ᵀ M (m̃ − h) = 1` with
//!   `M = A / (1 + hᵀ A h)`, and `S = F M^½` (symmetric square root).
//! * [`sphere_through_four`] — the unique sphere through four well-separated readings; it
//!   gives only `h` (`S = I`), which "often works well … if the eccentricity due to soft iron
//!   bias is small".
//! * [`AutoMagCalibrator`] — collects well-separated readings during normal use and refits
//!   automatically, publishing a calibration only when a fit passes quality tests and is
//!   better than the one in use.
//!
//! Fits never return a wrong answer silently: coplanar, collinear, repeated or non-finite
//! points, and quadrics that are not (reasonably shaped) ellipsoids, give
//! [`Error::Degenerate`]. A fit to a small cap of directions can fit its points well and
//! still be far off; its quality measures say so — RMS residual, [`direction_coverage`] and
//! the estimated offset uncertainty in [`EllipsoidFit`] — and the caller or the
//! auto-calibrator judges them.
//!
//! Nothing here allocates: points are taken as slices and kept in fixed-size arrays.

use crate::error::{require_non_negative, require_positive};
use crate::math;
use crate::Error;
use core::cmp::Ordering;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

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

/// Smallest normalised volume `|det[p₁−p₀, p₂−p₀, p₃−p₀]| / ℓ³` (ℓ the longest of the six
/// edges) for which [`sphere_through_four`] accepts four points. The value is scale
/// invariant: 1/√2 ≈ 0.71 for a regular tetrahedron, 0 for coplanar points; at the limit the
/// fourth point is about 1 % of ℓ off the plane of the other three.
pub const FOUR_POINT_MIN_NORMALIZED_VOLUME: f64 = 1e-2;

/// Number of equal-area cells of the sphere partition used by [`direction_coverage`]: the
/// six faces of the circumscribed cube, each split into four quadrants.
pub const COVERAGE_CELLS: usize = 24;

/// Largest number of points the [`AutoMagCalibrator`] keeps
/// ([`AutoMagCalibrationParams::capacity`] may be smaller).
pub const MAX_CAPACITY: usize = 64;

// ---------------------------------------------------------------------------------------
// Calibration
// ---------------------------------------------------------------------------------------

/// A magnetometer calibration: corrected = `soft_iron · (raw − offset)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagCalibration {
    /// Hard-iron offset `h`, µT, in the sensor frame (centre of the raw-reading ellipsoid).
    pub offset: Vector3<f64>,
    /// Soft-iron matrix `S`, dimensionless. The fits return it symmetric positive definite
    /// with `det S = 1`.
    pub soft_iron: Matrix3<f64>,
}

impl Default for MagCalibration {
    fn default() -> Self {
        Self::identity()
    }
}

impl MagCalibration {
    /// No correction: zero offset, identity soft-iron matrix.
    pub fn identity() -> Self {
        Self { offset: Vector3::zeros(), soft_iron: Matrix3::identity() }
    }

    /// Hard-iron correction only (`S = I`), e.g. from [`sphere_through_four`]; `center` in µT.
    pub fn from_offset(center: Vector3<f64>) -> Self {
        Self { offset: center, soft_iron: Matrix3::identity() }
    }

    /// The corrected field `S (raw − h)`, µT.
    #[inline]
    pub fn correct(&self, raw_mag: &Vector3<f64>) -> Vector3<f64> {
        self.soft_iron * (raw_mag - self.offset)
    }

    /// The raw reading that corrects to `corrected`: `h + S⁻¹ corrected`, µT. `None` when
    /// `S` is singular. Useful for simulation and for checking a calibration.
    pub fn uncorrect(&self, corrected: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.soft_iron.try_inverse().map(|inverse| self.offset + inverse * corrected)
    }

    /// True when every entry is finite and `S` is invertible: `|det S| > 10⁻⁹ ‖S‖_F³`
    /// (a scale-invariant test).
    pub fn is_valid(&self) -> bool {
        let finite = self.offset.iter().all(|v| v.is_finite())
            && self.soft_iron.iter().all(|v| v.is_finite());
        if !finite {
            return false;
        }
        let norm = self.soft_iron.norm();
        let determinant = self.soft_iron.determinant();
        norm > 0.0 && determinant.is_finite() && determinant.abs() > 1e-9 * norm * norm * norm
    }

    /// The calibration as 12 numbers, for saving: `[hx, hy, hz, S₀₀, S₀₁, S₀₂, S₁₀, …, S₂₂]`
    /// (offset in µT, then `S` row by row).
    pub fn to_array(&self) -> [f64; 12] {
        let h = &self.offset;
        let s = &self.soft_iron;
        [
            h.x,
            h.y,
            h.z,
            s[(0, 0)],
            s[(0, 1)],
            s[(0, 2)],
            s[(1, 0)],
            s[(1, 1)],
            s[(1, 2)],
            s[(2, 0)],
            s[(2, 1)],
            s[(2, 2)],
        ]
    }

    /// Reads the layout of [`MagCalibration::to_array`].
    ///
    /// # Errors
    /// [`Error::Parse`] when a value is not finite or `S` is not invertible.
    pub fn from_array(values: &[f64; 12]) -> Result<Self, Error> {
        if values.iter().any(|v| !v.is_finite()) {
            return Err(Error::Parse { reason: "magnetometer calibration has a non-finite value" });
        }
        let calibration = Self {
            offset: Vector3::new(values[0], values[1], values[2]),
            soft_iron: Matrix3::new(
                values[3], values[4], values[5], values[6], values[7], values[8], values[9],
                values[10], values[11],
            ),
        };
        if calibration.is_valid() {
            Ok(calibration)
        } else {
            Err(Error::Parse { reason: "magnetometer soft-iron matrix is singular" })
        }
    }
}

// ---------------------------------------------------------------------------------------
// Quality measures
// ---------------------------------------------------------------------------------------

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
fn coverage_cell(u: &Vector3<f64>) -> usize {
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
    let mut occupied: u32 = 0;
    let mut scatter = Matrix3::zeros();
    let mut count = 0usize;
    for p in points {
        let corrected = calibration.correct(p);
        let norm = corrected.norm();
        if !(norm.is_finite() && norm > 0.0) {
            continue;
        }
        let u = corrected / norm;
        scatter += u * u.transpose();
        occupied |= 1 << coverage_cell(&u);
        count += 1;
    }
    if count == 0 {
        return 0.0;
    }
    let cell_fraction = f64::from(occupied.count_ones()) / COVERAGE_CELLS as f64;
    let eigenvalues = (scatter / count as f64).symmetric_eigenvalues();
    let smallest = eigenvalues.min();
    let spread = if smallest.is_finite() { (3.0 * smallest).clamp(0.0, 1.0) } else { 0.0 };
    cell_fraction.min(spread)
}

// ---------------------------------------------------------------------------------------
// Ellipsoid fit
// ---------------------------------------------------------------------------------------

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
    /// Semi-axes of the raw-reading ellipsoid, µT, ascending (all equal to `F` for a sphere
    /// fit).
    pub radii_ut: Vector3<f64>,
    /// Estimated standard deviation of the offset along its worst-determined direction, µT
    /// (see [`EllipsoidSolution::offset_uncertainty_ut`]; for a four-point sphere fit,
    /// [`SphereFit::noise_gain`] × `rms_residual_ut`). Large when the points cover only part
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
    fn evaluate(
        calibration: MagCalibration,
        field_strength_ut: f64,
        radii_ut: Vector3<f64>,
        offset_uncertainty_ut: f64,
        points: &[Vector3<f64>],
    ) -> Self {
        Self {
            calibration,
            field_strength_ut,
            rms_residual_ut: corrected_rms_residual_ut(&calibration, field_strength_ut, points),
            coverage: direction_coverage(&calibration, points),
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
/// and `Σ d`; [`EllipsoidAccumulator::remove`] subtracts it again, so a sliding set can be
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

    /// The design row of `point` in scaled coordinates.
    fn row(&self, point: &Vector3<f64>) -> SVector<f64, 9> {
        let y = (point - self.reference) / self.scale_ut;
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

    /// Adds one point, µT.
    ///
    /// # Errors
    /// [`Error::Degenerate`] for a non-finite point, which is not added.
    pub fn add(&mut self, point: &Vector3<f64>) -> Result<(), Error> {
        if !point.iter().all(|v| v.is_finite()) {
            return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
        }
        let d = self.row(point);
        self.normal += d * d.transpose();
        self.rhs += d;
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
        let d = self.row(point);
        self.normal -= d * d.transpose();
        self.rhs -= d;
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
        let eigen = self.normal.symmetric_eigen();
        let largest = eigen.eigenvalues.max();
        let smallest = eigen.eigenvalues.min();
        if !(largest.is_finite() && smallest.is_finite() && largest > 0.0) {
            return Err(Error::Degenerate { reason: "ellipsoid normal equations are not finite" });
        }
        if smallest <= NORMAL_MATRIX_MIN_CONDITION * largest {
            return Err(Error::Degenerate {
                reason: "points do not determine an ellipsoid (coplanar, collinear or repeated)",
            });
        }
        // v = U Λ⁻¹ Uᵀ b
        let mut coefficients = eigen.eigenvectors.transpose() * self.rhs;
        for k in 0..9 {
            coefficients[k] /= eigen.eigenvalues[k];
        }
        let v = eigen.eigenvectors * coefficients;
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
                &eigen,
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
    normal_eigen: &nalgebra::SymmetricEigen<f64, nalgebra::Const<9>>,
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
    // J N⁻¹ Jᵀ = (J U) Λ⁻¹ (J U)ᵀ.
    let projected = jacobian * normal_eigen.eigenvectors;
    let mut covariance = Matrix3::zeros();
    for k in 0..9 {
        let column = projected.column(k);
        covariance += column * column.transpose() / normal_eigen.eigenvalues[k];
    }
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
    if points.len() < ELLIPSOID_MIN_POINTS {
        return Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: points.len() });
    }
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
    }
    let count = points.len() as f64;
    let centroid = points.iter().fold(Vector3::zeros(), |sum, p| sum + p) / count;
    let spread_squared = points.iter().map(|p| (p - centroid).norm_squared()).sum::<f64>() / count;
    let scale = math::sqrt(spread_squared);
    let magnitude = centroid.norm().max(scale);
    if !(scale.is_finite() && scale > 1e-12 * magnitude && scale > 0.0) {
        return Err(Error::Degenerate { reason: "magnetometer points coincide" });
    }
    let mut accumulator = EllipsoidAccumulator::new(centroid, scale)?;
    for p in points {
        accumulator.add(p)?;
    }
    let solution = accumulator.solve()?;
    Ok(EllipsoidFit::evaluate(
        solution.calibration,
        solution.field_strength_ut,
        solution.radii_ut,
        solution.offset_uncertainty_ut,
        points,
    ))
}

// ---------------------------------------------------------------------------------------
// Sphere through four points
// ---------------------------------------------------------------------------------------

/// A sphere: centre (the hard-iron offset) and radius (the field strength).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphereFit {
    /// Centre, µT.
    pub center: Vector3<f64>,
    /// Radius, µT.
    pub radius_ut: f64,
    /// Sensitivity of the centre to noise, dimensionless: the largest standard deviation of
    /// the centre per unit standard deviation of independent radial noise on the four points,
    /// `r √λ_max(Q⁻¹ (I + 11ᵀ) Q⁻ᵀ)` with `Q` the rows `pᵢ − p₀` (first-order). About 1–2
    /// for a well-spread tetrahedron, large for nearly coplanar points.
    pub noise_gain: f64,
}

impl SphereFit {
    /// The hard-iron-only calibration of this sphere, [`MagCalibration::from_offset`].
    pub fn calibration(&self) -> MagCalibration {
        MagCalibration::from_offset(self.center)
    }
}

/// The unique sphere through four points, µT (paper sec. VI: "grab only four
/// well-separated points and calculate the unique sphere through them").
///
/// Subtracting `|pᵢ − c|² = r²` for `i = 1..3` from the one for `p₀` gives the linear system
/// `2 (pᵢ − p₀)·(c − p₀) = |pᵢ − p₀|²`, solved directly.
///
/// # Errors
/// [`Error::Degenerate`] for a non-finite or coincident point, or when the points are
/// coplanar or nearly so: normalised volume below [`FOUR_POINT_MIN_NORMALIZED_VOLUME`].
pub fn sphere_through_four(points: &[Vector3<f64>; 4]) -> Result<SphereFit, Error> {
    if points.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
    }
    let mut longest_edge: f64 = 0.0;
    for i in 0..4 {
        for j in (i + 1)..4 {
            longest_edge = longest_edge.max((points[i] - points[j]).norm());
        }
    }
    if !(longest_edge.is_finite() && longest_edge > 0.0) {
        return Err(Error::Degenerate { reason: "magnetometer points coincide" });
    }
    let origin = points[0];
    // Scale by the longest edge so the test and the solve are scale invariant.
    let q = [
        (points[1] - origin) / longest_edge,
        (points[2] - origin) / longest_edge,
        (points[3] - origin) / longest_edge,
    ];
    let system = Matrix3::from_rows(&[q[0].transpose(), q[1].transpose(), q[2].transpose()]);
    let normalized_volume = system.determinant().abs();
    if !at_least(normalized_volume, FOUR_POINT_MIN_NORMALIZED_VOLUME) {
        return Err(Error::Degenerate { reason: "four points are (nearly) coplanar" });
    }
    let rhs = 0.5 * Vector3::new(q[0].norm_squared(), q[1].norm_squared(), q[2].norm_squared());
    let solution = system
        .lu()
        .solve(&rhs)
        .ok_or(Error::Degenerate { reason: "four points are (nearly) coplanar" })?;
    let center = origin + longest_edge * solution;
    let radius_ut = points.iter().map(|p| (p - center).norm()).sum::<f64>() / 4.0;
    // (pᵢ − p₀)·δc = r (εᵢ − ε₀) for radial noise εᵢ; in units of the longest edge.
    let inverse = system.try_inverse();
    let noise_gain = inverse.map_or(f64::INFINITY, |inverse| {
        let ones = Vector3::new(1.0, 1.0, 1.0);
        let noise_covariance = Matrix3::identity() + ones * ones.transpose();
        let covariance = inverse * noise_covariance * inverse.transpose();
        radius_ut / longest_edge * math::sqrt(covariance.symmetric_eigenvalues().max().max(0.0))
    });
    if !(center.iter().all(|v| v.is_finite()) && radius_ut.is_finite()) {
        return Err(Error::Degenerate { reason: "four-point sphere is not finite" });
    }
    Ok(SphereFit { center, radius_ut, noise_gain })
}

// ---------------------------------------------------------------------------------------
// Automatic in-use calibration
// ---------------------------------------------------------------------------------------

/// Parameters of [`AutoMagCalibrator`]. Field paths in errors are `mag_calibration.<name>`.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoMagCalibrationParams {
    /// Points kept for fitting, at most [`MAX_CAPACITY`]. Default 64.
    pub capacity: usize,
    /// Kept points needed before a fit is attempted; at least 10 for the ellipsoid fit (with
    /// 9 its offset uncertainty is unknown and it could never be accepted), 4 for the
    /// sphere. Default 24.
    pub min_points: usize,
    /// µT. A reading is kept only if it is farther than this from every kept point; when
    /// the set is full it replaces the most crowded kept point if that improves the spread.
    /// Default 5.0 µT.
    pub min_separation_ut: f64,
    /// Largest accepted RMS of `|corrected| − F` as a fraction of `F`. Also the level above
    /// which an incoming reading disagrees with the calibration in use (see
    /// `mismatch_window_readings`). Default 0.03.
    pub max_rms_residual_fraction: f64,
    /// Smallest accepted [`direction_coverage`], in `[0, 1]`. Default 0.3 (a cap of about
    /// 60° half-angle; the offset-uncertainty test is the finer one).
    pub min_coverage: f64,
    /// Largest accepted [`EllipsoidFit::offset_uncertainty_ut`] as a fraction of the field
    /// strength. With 0.1 µT noise and 64 points this accepts caps of directions down to
    /// about 75° half-angle (offset errors up to about 1.5 %). Default 0.01.
    pub max_offset_uncertainty_fraction: f64,
    /// Smallest plausible field strength `F`, µT. Default 10.0 µT.
    pub min_field_ut: f64,
    /// Largest plausible field strength `F`, µT. Default 200.0 µT.
    pub max_field_ut: f64,
    /// Largest accepted ratio of longest to shortest ellipsoid semi-axis (soft-iron
    /// anisotropy), ≥ 1. Default 2.0.
    pub max_axis_ratio: f64,
    /// Readings between fit attempts; a fit is attempted only if the kept set changed
    /// since the previous attempt. Default 100 readings.
    pub refit_interval: usize,
    /// A fit that passes the quality tests replaces the calibration in use if that
    /// calibration's relative RMS residual on the current kept points exceeds the new
    /// fit's by more than this (fraction of field strength). Default 0.005.
    pub min_improvement_fraction: f64,
    /// A fit that passes the quality tests also replaces the calibration in use if its
    /// offset uncertainty is below this ratio times that of the fit in use (and its residual
    /// on the kept points is not worse), in `(0, 1]`. Default 0.5.
    pub uncertainty_improvement_ratio: f64,
    /// Readings (time constant) of the running fraction of incoming readings that disagree
    /// with the calibration in use (`||corrected| − F| > max_rms_residual_fraction · F`).
    /// When the fraction exceeds one half — at least `0.69 × mismatch_window_readings`
    /// readings of sustained disagreement — the data has changed (e.g. a new magnetised part
    /// or environment): the kept points are discarded and collection restarts, while the
    /// calibration in use stays until a better one is published. Default 500 readings.
    pub mismatch_window_readings: usize,
    /// `true`: least-squares ellipsoid over all kept points (hard and soft iron).
    /// `false`: sphere through the four best-separated kept points (hard iron only).
    /// Default `true`.
    pub use_ellipsoid: bool,
}

impl Default for AutoMagCalibrationParams {
    fn default() -> Self {
        Self {
            capacity: MAX_CAPACITY,
            min_points: 24,
            min_separation_ut: 5.0,
            max_rms_residual_fraction: 0.03,
            min_coverage: 0.3,
            max_offset_uncertainty_fraction: 0.01,
            min_field_ut: 10.0,
            max_field_ut: 200.0,
            max_axis_ratio: 2.0,
            refit_interval: 100,
            min_improvement_fraction: 0.005,
            uncertainty_improvement_ratio: 0.5,
            mismatch_window_readings: 500,
            use_ellipsoid: true,
        }
    }
}

impl AutoMagCalibrationParams {
    /// Checks every field.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first offending field, e.g.
    /// `mag_calibration.min_separation_ut`.
    pub fn validate(&self) -> Result<(), Error> {
        if self.capacity == 0 || self.capacity > MAX_CAPACITY {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.capacity",
                reason: "must be in 1..=MAX_CAPACITY (64)",
            });
        }
        let fewest = if self.use_ellipsoid { ELLIPSOID_MIN_POINTS + 1 } else { 4 };
        if self.min_points < fewest {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.min_points",
                reason: "must be at least 10 for the ellipsoid fit, 4 for the sphere",
            });
        }
        if self.min_points > self.capacity {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.min_points",
                reason: "must not exceed capacity",
            });
        }
        require_positive("mag_calibration.min_separation_ut", self.min_separation_ut)?;
        require_positive(
            "mag_calibration.max_rms_residual_fraction",
            self.max_rms_residual_fraction,
        )?;
        if !(0.0..=1.0).contains(&self.min_coverage) {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.min_coverage",
                reason: "must be in [0, 1]",
            });
        }
        require_positive(
            "mag_calibration.max_offset_uncertainty_fraction",
            self.max_offset_uncertainty_fraction,
        )?;
        require_positive("mag_calibration.min_field_ut", self.min_field_ut)?;
        require_positive("mag_calibration.max_field_ut", self.max_field_ut)?;
        if self.max_field_ut <= self.min_field_ut {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.max_field_ut",
                reason: "must be greater than min_field_ut",
            });
        }
        if !(self.max_axis_ratio.is_finite() && self.max_axis_ratio >= 1.0) {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.max_axis_ratio",
                reason: "must be finite and >= 1",
            });
        }
        if self.refit_interval == 0 {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.refit_interval",
                reason: "must be at least 1",
            });
        }
        require_non_negative(
            "mag_calibration.min_improvement_fraction",
            self.min_improvement_fraction,
        )?;
        if !(self.uncertainty_improvement_ratio > 0.0 && self.uncertainty_improvement_ratio <= 1.0)
        {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.uncertainty_improvement_ratio",
                reason: "must be in (0, 1]",
            });
        }
        if self.mismatch_window_readings == 0 {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.mismatch_window_readings",
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

/// Automatic in-use magnetometer calibration (paper sec. VI: "the four points can even be
/// obtained automatically during live use").
///
/// ## Rules
/// * **Collection.** Non-finite readings are ignored and counted. A reading farther than
///   `min_separation_ut` from every kept point is kept; when the set is full it replaces the
///   kept point with the closest neighbour if its own nearest distance is larger (greedy
///   max–min spread). Other readings are dropped. Storage is a fixed array of
///   [`MAX_CAPACITY`] points.
/// * **Fitting.** Every `refit_interval` readings, if the kept set changed since the last
///   attempt and holds at least `min_points`, a fit is attempted (ellipsoid or four-point
///   sphere). It is **accepted** when it is numerically sound, its field strength is within
///   `[min_field_ut, max_field_ut]`, its axis ratio at most `max_axis_ratio`, its relative
///   RMS residual at most `max_rms_residual_fraction`, its coverage at least
///   `min_coverage` and its relative offset uncertainty at most
///   `max_offset_uncertainty_fraction`; otherwise it is **rejected** and counted. When the
///   residual test fails, the kept point with the largest residual is discarded (so that
///   outliers, e.g. from a passing magnet, do not block later fits).
/// * **Publication.** An accepted fit becomes the calibration in use, and
///   [`AutoMagCalibrator::observe`] returns it, when there is none yet; when the current
///   calibration's relative RMS residual on the kept points exceeds the new fit's by more
///   than `min_improvement_fraction` (the data changed, or the old fit extrapolated badly);
///   or when the new fit's offset uncertainty is below `uncertainty_improvement_ratio` times
///   that of the fit in use with a residual on the kept points no worse (more and better
///   spread data). Refits that are merely as good publish nothing, so once calibrated the
///   output is quiet: each publication by the uncertainty rule needs a halving (at the
///   default) of the uncertainty, which the fixed number of kept points bounds.
/// * **Data change.** The running fraction (time constant `mismatch_window_readings`) of
///   readings whose corrected magnitude is off `F` by more than
///   `max_rms_residual_fraction · F` under the calibration in use is kept; when it exceeds
///   one half the kept points are discarded and collection restarts (the calibration in use
///   stays until a better one is published). The test is then disarmed until a calibration
///   is published or set, so that collection can proceed.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoMagCalibrator {
    params: AutoMagCalibrationParams,
    points: [Vector3<f64>; MAX_CAPACITY],
    /// Squared distance of each kept point to its nearest other kept point, µT² (∞ when
    /// alone).
    nearest_distance_squared: [f64; MAX_CAPACITY],
    /// Index of that nearest point.
    nearest_index: [usize; MAX_CAPACITY],
    len: usize,
    changed_since_attempt: bool,
    readings_since_attempt: usize,
    current: Option<MagCalibration>,
    current_field_strength_ut: f64,
    current_fit: Option<EllipsoidFit>,
    last_fit: Option<EllipsoidFit>,
    last_rejection: Option<Error>,
    mismatch_fraction: f64,
    mismatch_armed: bool,
    fits_attempted: u64,
    rejected_fits: u64,
    calibrations_published: u64,
    ignored_readings: u64,
    data_change_restarts: u64,
}

impl AutoMagCalibrator {
    /// A calibrator with no points and no calibration.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] from [`AutoMagCalibrationParams::validate`].
    pub fn new(params: AutoMagCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self::fresh(params))
    }

    /// The empty state for already validated parameters.
    fn fresh(params: AutoMagCalibrationParams) -> Self {
        Self {
            params,
            points: [Vector3::zeros(); MAX_CAPACITY],
            nearest_distance_squared: [f64::INFINITY; MAX_CAPACITY],
            nearest_index: [0; MAX_CAPACITY],
            len: 0,
            changed_since_attempt: false,
            readings_since_attempt: 0,
            current: None,
            current_field_strength_ut: 0.0,
            current_fit: None,
            last_fit: None,
            last_rejection: None,
            mismatch_fraction: 0.0,
            mismatch_armed: false,
            fits_attempted: 0,
            rejected_fits: 0,
            calibrations_published: 0,
            ignored_readings: 0,
            data_change_restarts: 0,
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &AutoMagCalibrationParams {
        &self.params
    }

    /// Forgets everything: kept points, calibration in use, fits and counters.
    pub fn reset(&mut self) {
        *self = Self::fresh(self.params.clone());
    }

    /// Starts from a known calibration (e.g. a saved one) whose corrected field strength is
    /// `field_strength_ut`; later fits must beat it to be published.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when the calibration is not valid or the field strength
    /// is not finite and positive.
    pub fn set_current(
        &mut self,
        calibration: MagCalibration,
        field_strength_ut: f64,
    ) -> Result<(), Error> {
        if !calibration.is_valid() {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.calibration",
                reason: "must be finite with an invertible soft-iron matrix",
            });
        }
        require_positive("mag_calibration.field_strength_ut", field_strength_ut)?;
        self.current = Some(calibration);
        self.current_field_strength_ut = field_strength_ut;
        self.current_fit = None;
        self.mismatch_fraction = 0.0;
        self.mismatch_armed = true;
        Ok(())
    }

    /// Takes one raw reading, µT. Returns `Some` exactly when a new calibration was just
    /// accepted and published (see the rules in the type documentation). Never allocates.
    pub fn observe(&mut self, raw_mag: &Vector3<f64>) -> Option<MagCalibration> {
        if !raw_mag.iter().all(|v| v.is_finite()) {
            self.ignored_readings += 1;
            return None;
        }
        self.track_mismatch(raw_mag);
        if self.keep(raw_mag) {
            self.changed_since_attempt = true;
        }
        self.readings_since_attempt += 1;
        if self.readings_since_attempt < self.params.refit_interval
            || !self.changed_since_attempt
            || self.len < self.params.min_points
        {
            return None;
        }
        self.readings_since_attempt = 0;
        self.changed_since_attempt = false;
        self.attempt_fit()
    }

    /// Number of kept points.
    pub fn point_count(&self) -> usize {
        self.len
    }

    /// The kept points, µT.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points[..self.len]
    }

    /// Fits attempted so far.
    pub fn fits_attempted(&self) -> u64 {
        self.fits_attempted
    }

    /// Fits rejected so far (numerically degenerate or failing a quality test).
    pub fn rejected_fits(&self) -> u64 {
        self.rejected_fits
    }

    /// Calibrations published (returned by [`AutoMagCalibrator::observe`]) so far.
    pub fn calibrations_published(&self) -> u64 {
        self.calibrations_published
    }

    /// Non-finite readings ignored so far.
    pub fn ignored_readings(&self) -> u64 {
        self.ignored_readings
    }

    /// Times the kept points were discarded because readings stopped matching the
    /// calibration in use.
    pub fn data_change_restarts(&self) -> u64 {
        self.data_change_restarts
    }

    /// The most recent numerically successful fit, accepted or not (for progress displays).
    pub fn last_fit(&self) -> Option<&EllipsoidFit> {
        self.last_fit.as_ref()
    }

    /// Why the most recent rejected fit was rejected.
    pub fn last_rejection(&self) -> Option<&Error> {
        self.last_rejection.as_ref()
    }

    /// The fit behind the calibration in use (`None` before the first or after
    /// [`AutoMagCalibrator::set_current`]).
    pub fn current_fit(&self) -> Option<&EllipsoidFit> {
        self.current_fit.as_ref()
    }

    /// The calibration in use, if any.
    pub fn current(&self) -> Option<MagCalibration> {
        self.current
    }

    /// Field strength `F` of the calibration in use, µT.
    pub fn current_field_strength_ut(&self) -> Option<f64> {
        self.current.map(|_| self.current_field_strength_ut)
    }

    /// Updates the mismatch fraction and restarts collection when it exceeds one half.
    fn track_mismatch(&mut self, raw_mag: &Vector3<f64>) {
        let Some(calibration) = self.current else {
            return;
        };
        if !self.mismatch_armed {
            return;
        }
        let field = self.current_field_strength_ut;
        let deviation = (calibration.correct(raw_mag).norm() - field) / field;
        let disagrees = !at_most(deviation.abs(), self.params.max_rms_residual_fraction);
        let gain = 1.0 / self.params.mismatch_window_readings as f64;
        let indicator = if disagrees { 1.0 } else { 0.0 };
        self.mismatch_fraction += gain * (indicator - self.mismatch_fraction);
        if self.mismatch_fraction > 0.5 {
            self.len = 0;
            self.changed_since_attempt = false;
            self.mismatch_fraction = 0.0;
            self.mismatch_armed = false;
            self.data_change_restarts += 1;
        }
    }

    /// Applies the collection rule; true when the kept set changed.
    fn keep(&mut self, reading: &Vector3<f64>) -> bool {
        // Squared distances throughout: no square root per kept point and reading.
        let mut distances = [0.0; MAX_CAPACITY];
        let mut nearest = f64::INFINITY;
        for m in 0..self.len {
            distances[m] = (reading - self.points[m]).norm_squared();
            nearest = nearest.min(distances[m]);
        }
        let separation = self.params.min_separation_ut;
        if nearest <= separation * separation {
            return false;
        }
        if self.len < self.params.capacity {
            self.len += 1;
            self.place(self.len - 1, *reading, &distances);
            return true;
        }
        let mut crowded = 0;
        for m in 1..self.len {
            if self.nearest_distance_squared[m] < self.nearest_distance_squared[crowded] {
                crowded = m;
            }
        }
        if self.nearest_distance_squared[crowded] < nearest {
            self.place(crowded, *reading, &distances);
            return true;
        }
        false
    }

    /// Puts `point` at `index` (a new slot or a replacement) and updates nearest distances;
    /// `distances[m]` is the squared distance from `point` to kept point `m` for `m ≠ index`.
    fn place(&mut self, index: usize, point: Vector3<f64>, distances: &[f64; MAX_CAPACITY]) {
        self.points[index] = point;
        self.nearest_distance_squared[index] = f64::INFINITY;
        self.nearest_index[index] = index;
        for m in 0..self.len {
            if m == index {
                continue;
            }
            let d = distances[m];
            if d < self.nearest_distance_squared[index] {
                self.nearest_distance_squared[index] = d;
                self.nearest_index[index] = m;
            }
            if self.nearest_index[m] == index {
                self.refresh_nearest(m);
            } else if d < self.nearest_distance_squared[m] {
                self.nearest_distance_squared[m] = d;
                self.nearest_index[m] = index;
            }
        }
    }

    /// Recomputes the nearest neighbour of kept point `m`.
    fn refresh_nearest(&mut self, m: usize) {
        let mut best = f64::INFINITY;
        let mut best_index = m;
        for k in 0..self.len {
            if k != m {
                let d = (self.points[m] - self.points[k]).norm_squared();
                if d < best {
                    best = d;
                    best_index = k;
                }
            }
        }
        self.nearest_distance_squared[m] = best;
        self.nearest_index[m] = best_index;
    }

    /// Removes kept point `index` (order is not preserved).
    fn remove_point(&mut self, index: usize) {
        if index >= self.len {
            return;
        }
        self.len -= 1;
        self.points[index] = self.points[self.len];
        for m in 0..self.len {
            self.refresh_nearest(m);
        }
    }

    /// Fits the kept points with the configured method.
    fn fit(&self) -> Result<EllipsoidFit, Error> {
        let points = self.points();
        if self.params.use_ellipsoid {
            return fit_ellipsoid(points);
        }
        let chosen = best_separated_four(points)?;
        let sphere = sphere_through_four(&chosen)?;
        let radius = sphere.radius_ut;
        let mut fit = EllipsoidFit::evaluate(
            sphere.calibration(),
            radius,
            Vector3::new(radius, radius, radius),
            0.0,
            points,
        );
        fit.offset_uncertainty_ut = sphere.noise_gain * fit.rms_residual_ut;
        Ok(fit)
    }

    /// Why `fit` fails the quality tests, if it does.
    fn quality_failure(&self, fit: &EllipsoidFit) -> Option<Error> {
        let p = &self.params;
        let field = fit.field_strength_ut;
        if !fit.calibration.is_valid() || !field.is_finite() {
            return Some(Error::Degenerate { reason: "fit is not finite" });
        }
        if field < p.min_field_ut {
            return Some(Error::PoorFit {
                reason: "field strength below plausible range (µT)",
                value: field,
                limit: p.min_field_ut,
            });
        }
        if field > p.max_field_ut {
            return Some(Error::PoorFit {
                reason: "field strength above plausible range (µT)",
                value: field,
                limit: p.max_field_ut,
            });
        }
        if !at_most(fit.axis_ratio(), p.max_axis_ratio) {
            return Some(Error::PoorFit {
                reason: "ellipsoid axis ratio",
                value: fit.axis_ratio(),
                limit: p.max_axis_ratio,
            });
        }
        if !at_most(fit.relative_rms_residual(), p.max_rms_residual_fraction) {
            return Some(Error::PoorFit {
                reason: "relative RMS residual",
                value: fit.relative_rms_residual(),
                limit: p.max_rms_residual_fraction,
            });
        }
        if !at_least(fit.coverage, p.min_coverage) {
            return Some(Error::PoorFit {
                reason: "direction coverage",
                value: fit.coverage,
                limit: p.min_coverage,
            });
        }
        if !at_most(fit.relative_offset_uncertainty(), p.max_offset_uncertainty_fraction) {
            return Some(Error::PoorFit {
                reason: "relative offset uncertainty",
                value: fit.relative_offset_uncertainty(),
                limit: p.max_offset_uncertainty_fraction,
            });
        }
        None
    }

    /// One fit attempt with the acceptance and publication rules.
    fn attempt_fit(&mut self) -> Option<MagCalibration> {
        self.fits_attempted += 1;
        let fit = match self.fit() {
            Ok(fit) => fit,
            Err(error) => {
                self.rejected_fits += 1;
                self.last_rejection = Some(error);
                return None;
            }
        };
        self.last_fit = Some(fit);
        if let Some(failure) = self.quality_failure(&fit) {
            let residual_failed = fit.calibration.is_valid()
                && !at_most(fit.relative_rms_residual(), self.params.max_rms_residual_fraction);
            if residual_failed {
                self.discard_worst(&fit);
            }
            self.rejected_fits += 1;
            self.last_rejection = Some(failure);
            return None;
        }
        if let Some(current) = self.current {
            let field = self.current_field_strength_ut;
            let current_relative =
                corrected_rms_residual_ut(&current, field, self.points()) / field;
            let improvement = current_relative - fit.relative_rms_residual();
            let fits_better = improvement > self.params.min_improvement_fraction;
            let better_determined = self.current_fit.is_some_and(|in_use| {
                fit.offset_uncertainty_ut
                    < self.params.uncertainty_improvement_ratio * in_use.offset_uncertainty_ut
            }) && improvement >= 0.0;
            if !(fits_better || better_determined) {
                return None;
            }
        }
        self.current = Some(fit.calibration);
        self.current_field_strength_ut = fit.field_strength_ut;
        self.current_fit = Some(fit);
        self.mismatch_fraction = 0.0;
        self.mismatch_armed = true;
        self.calibrations_published += 1;
        Some(fit.calibration)
    }

    /// Discards the kept point with the largest residual under `fit`.
    fn discard_worst(&mut self, fit: &EllipsoidFit) {
        let mut worst = 0;
        let mut worst_residual = -1.0;
        for (m, p) in self.points().iter().enumerate() {
            let residual = (fit.calibration.correct(p).norm() - fit.field_strength_ut).abs();
            if residual > worst_residual {
                worst_residual = residual;
                worst = m;
            }
        }
        self.remove_point(worst);
        self.changed_since_attempt = true;
    }
}

/// Four well-separated points of `points` for [`sphere_through_four`], chosen greedily:
/// the farthest pair, then the point farthest from their line, then the point farthest
/// from the plane of the three.
fn best_separated_four(points: &[Vector3<f64>]) -> Result<[Vector3<f64>; 4], Error> {
    if points.len() < 4 {
        return Err(Error::TooFewPoints { needed: 4, got: points.len() });
    }
    let (mut first, mut second, mut best) = (0, 1, -1.0);
    for i in 0..points.len() {
        for j in (i + 1)..points.len() {
            let d = (points[i] - points[j]).norm_squared();
            if d > best {
                best = d;
                first = i;
                second = j;
            }
        }
    }
    let axis = points[second] - points[first];
    let third = argmax(points, |p| (p - points[first]).cross(&axis).norm_squared());
    let normal = axis.cross(&(points[third] - points[first]));
    let fourth = argmax(points, |p| (p - points[first]).dot(&normal).abs());
    Ok([points[first], points[second], points[third], points[fourth]])
}

/// `value ≤ limit`, false when either is NaN.
fn at_most(value: f64, limit: f64) -> bool {
    matches!(value.partial_cmp(&limit), Some(Ordering::Less | Ordering::Equal))
}

/// `value ≥ limit`, false when either is NaN.
fn at_least(value: f64, limit: f64) -> bool {
    matches!(value.partial_cmp(&limit), Some(Ordering::Greater | Ordering::Equal))
}

/// Index of the point maximising `score`.
fn argmax(points: &[Vector3<f64>], score: impl Fn(&Vector3<f64>) -> f64) -> usize {
    let mut best = 0;
    let mut best_score = f64::NEG_INFINITY;
    for (k, p) in points.iter().enumerate() {
        let s = score(p);
        if s > best_score {
            best_score = s;
            best = k;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact arithmetic up to rounding.
    const EXACT_TOLERANCE: f64 = 1e-9;

    fn close(a: &Vector3<f64>, b: &Vector3<f64>, tolerance: f64) -> bool {
        (a - b).norm() <= tolerance
    }

    /// Points on the axis-aligned ellipsoid with centre `center` and semi-axes `radii`,
    /// at the 26 directions of a 3×3×3 grid around the centre, normalised.
    fn ellipsoid_grid(center: Vector3<f64>, radii: Vector3<f64>) -> ([Vector3<f64>; 26], usize) {
        let mut points = [Vector3::zeros(); 26];
        let mut n = 0;
        for i in -1i32..=1 {
            for j in -1i32..=1 {
                for k in -1i32..=1 {
                    if i == 0 && j == 0 && k == 0 {
                        continue;
                    }
                    let u = Vector3::new(f64::from(i), f64::from(j), f64::from(k)).normalize();
                    points[n] = center + u.component_mul(&radii);
                    n += 1;
                }
            }
        }
        (points, n)
    }

    #[test]
    fn identity_and_offset_correction() {
        let raw = Vector3::new(10.0, -20.0, 30.0);
        assert_eq!(MagCalibration::identity().correct(&raw), raw);
        let shifted = MagCalibration::from_offset(Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(shifted.correct(&raw), Vector3::new(9.0, -22.0, 27.0));
        assert!(shifted.is_valid());
        let scaled = MagCalibration {
            offset: Vector3::new(1.0, 0.0, 0.0),
            soft_iron: Matrix3::from_diagonal(&Vector3::new(2.0, 1.0, 0.5)),
        };
        assert_eq!(scaled.correct(&raw), Vector3::new(18.0, -20.0, 15.0));
        let back = scaled.uncorrect(&scaled.correct(&raw)).unwrap();
        assert!(close(&back, &raw, EXACT_TOLERANCE));
    }

    #[test]
    fn validity_rejects_non_finite_and_singular() {
        let mut calibration = MagCalibration::identity();
        calibration.offset.y = f64::NAN;
        assert!(!calibration.is_valid());
        let singular = MagCalibration {
            offset: Vector3::zeros(),
            soft_iron: Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0),
        };
        assert!(!singular.is_valid());
        // Invertibility is scale invariant: a tiny but well-conditioned S is valid.
        let tiny =
            MagCalibration { offset: Vector3::zeros(), soft_iron: Matrix3::identity() * 1e-6 };
        assert!(tiny.is_valid());
    }

    #[test]
    fn array_round_trip_and_parse_errors() {
        let calibration = MagCalibration {
            offset: Vector3::new(1.5, -2.5, 3.5),
            soft_iron: Matrix3::new(1.1, 0.1, 0.0, 0.1, 0.9, 0.05, 0.0, 0.05, 1.0),
        };
        let values = calibration.to_array();
        assert_eq!(values[0], 1.5);
        assert_eq!(values[4], 0.1); // S₀₁, row-major
        assert_eq!(MagCalibration::from_array(&values), Ok(calibration));
        let mut bad = values;
        bad[7] = f64::INFINITY;
        assert!(matches!(MagCalibration::from_array(&bad), Err(Error::Parse { .. })));
        let mut singular = [0.0; 12];
        singular[3] = 1.0;
        assert!(matches!(MagCalibration::from_array(&singular), Err(Error::Parse { .. })));
    }

    #[test]
    fn sphere_through_four_known_points() {
        // Centre (1, 2, 3), radius 5: three axis points and one opposite.
        let center = Vector3::new(1.0, 2.0, 3.0);
        let points = [
            center + Vector3::new(5.0, 0.0, 0.0),
            center + Vector3::new(0.0, 5.0, 0.0),
            center + Vector3::new(0.0, 0.0, 5.0),
            center + Vector3::new(-5.0, 0.0, 0.0),
        ];
        let sphere = sphere_through_four(&points).unwrap();
        assert!(close(&sphere.center, &center, EXACT_TOLERANCE));
        assert!((sphere.radius_ut - 5.0).abs() < EXACT_TOLERANCE);
        assert_eq!(sphere.calibration().soft_iron, Matrix3::identity());
        // Noise gain of this tetrahedron, by hand: edges q = 5(−1, 1, 0), 5(−1, 0, 1),
        // 5(−2, 0, 0) from p₀; longest edge 10; the gain is r/ℓ √λ_max(Q⁻¹(I+11ᵀ)Q⁻ᵀ) with
        // Q in units of ℓ. It is of order one for well-spread points.
        assert!(sphere.noise_gain > 0.5 && sphere.noise_gain < 5.0, "{}", sphere.noise_gain);
        let q = Matrix3::new(-0.5, 0.5, 0.0, -0.5, 0.0, 0.5, -1.0, 0.0, 0.0);
        let inverse = q.try_inverse().unwrap();
        let ones = Vector3::new(1.0, 1.0, 1.0);
        let expected = 0.5
            * math::sqrt(
                (inverse * (Matrix3::identity() + ones * ones.transpose()) * inverse.transpose())
                    .symmetric_eigenvalues()
                    .max(),
            );
        assert!((sphere.noise_gain - expected).abs() < EXACT_TOLERANCE);
        // Far-off, large-scale version: same answer relative to the scale.
        let far: [Vector3<f64>; 4] = core::array::from_fn(|k| points[k] * 1e4);
        let far_sphere = sphere_through_four(&far).unwrap();
        assert!(close(&far_sphere.center, &(center * 1e4), 1e4 * EXACT_TOLERANCE));
        assert!((far_sphere.radius_ut - 5e4).abs() < 1e4 * EXACT_TOLERANCE);
    }

    #[test]
    fn sphere_through_four_rejects_coplanar_and_bad_points() {
        let coplanar = [
            Vector3::new(0.0, 0.0, 7.0),
            Vector3::new(40.0, 0.0, 7.0),
            Vector3::new(0.0, 40.0, 7.0),
            Vector3::new(40.0, 40.0, 7.0),
        ];
        assert!(matches!(sphere_through_four(&coplanar), Err(Error::Degenerate { .. })));
        // Fourth point 0.1 % of the edge off the plane: near-coplanar, rejected.
        let mut nearly = coplanar;
        nearly[3].z += 0.04;
        assert!(matches!(sphere_through_four(&nearly), Err(Error::Degenerate { .. })));
        // The same shape scaled down a million times is rejected just the same.
        let small: [Vector3<f64>; 4] = core::array::from_fn(|k| nearly[k] * 1e-6);
        assert!(matches!(sphere_through_four(&small), Err(Error::Degenerate { .. })));
        let repeated = [Vector3::new(1.0, 1.0, 1.0); 4];
        assert!(matches!(sphere_through_four(&repeated), Err(Error::Degenerate { .. })));
        let mut non_finite = coplanar;
        non_finite[1].x = f64::NAN;
        assert!(matches!(sphere_through_four(&non_finite), Err(Error::Degenerate { .. })));
    }

    #[test]
    fn ellipsoid_fit_of_exact_sphere() {
        let center = Vector3::new(-12.0, 30.0, 5.0);
        let (points, n) = ellipsoid_grid(center, Vector3::new(45.0, 45.0, 45.0));
        let fit = fit_ellipsoid(&points[..n]).unwrap();
        assert!(close(&fit.calibration.offset, &center, EXACT_TOLERANCE));
        assert!((fit.calibration.soft_iron - Matrix3::identity()).norm() < EXACT_TOLERANCE);
        assert!((fit.field_strength_ut - 45.0).abs() < EXACT_TOLERANCE);
        assert!(fit.rms_residual_ut < EXACT_TOLERANCE);
        // Exact data: no residual, so no offset uncertainty.
        assert!(fit.offset_uncertainty_ut < 1e-6);
        assert_eq!(fit.point_count, 26);
        // Exactly nine points leave no degree of freedom: the uncertainty is unknown (∞).
        let nine = fit_ellipsoid(&points[..9]);
        if let Ok(nine) = nine {
            assert_eq!(nine.offset_uncertainty_ut, f64::INFINITY);
        }
        // The 26 grid directions have isotropic scatter (3 λ_min = 1); many lie on cell
        // borders (ties between components), so only a lower bound on the cells is exact:
        // the 8 corners have 8 different sign patterns, hence 8 different cells.
        const GRID_MIN_COVERAGE: f64 = 8.0 / 24.0;
        assert!(fit.coverage >= GRID_MIN_COVERAGE - EXACT_TOLERANCE, "{}", fit.coverage);
    }

    #[test]
    fn ellipsoid_fit_of_axis_aligned_ellipsoid() {
        // Semi-axes 40, 50, 62.5: geometric mean (125 000)^⅓ = 50 µT, so
        // S = diag(50/40, 50/50, 50/62.5) = diag(1.25, 1, 0.8), det S = 1.
        let center = Vector3::new(20.0, -10.0, 40.0);
        let (points, n) = ellipsoid_grid(center, Vector3::new(40.0, 50.0, 62.5));
        let fit = fit_ellipsoid(&points[..n]).unwrap();
        let expected = Matrix3::from_diagonal(&Vector3::new(1.25, 1.0, 0.8));
        assert!(close(&fit.calibration.offset, &center, EXACT_TOLERANCE));
        assert!((fit.calibration.soft_iron - expected).norm() < EXACT_TOLERANCE);
        assert!((fit.field_strength_ut - 50.0).abs() < EXACT_TOLERANCE);
        assert!(close(&fit.radii_ut, &Vector3::new(40.0, 50.0, 62.5), EXACT_TOLERANCE));
        assert!((fit.axis_ratio() - 62.5 / 40.0).abs() < EXACT_TOLERANCE);
        assert!(fit.rms_residual_ut < EXACT_TOLERANCE);
        for p in &points[..n] {
            assert!((fit.calibration.correct(p).norm() - 50.0).abs() < EXACT_TOLERANCE);
        }
    }

    #[test]
    fn ellipsoid_fit_needs_nine_points() {
        let (points, _) = ellipsoid_grid(Vector3::zeros(), Vector3::new(50.0, 50.0, 50.0));
        assert_eq!(
            fit_ellipsoid(&points[..8]),
            Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: 8 })
        );
        assert_eq!(fit_ellipsoid(&[]), Err(Error::TooFewPoints { needed: 9, got: 0 }));
    }

    #[test]
    fn ellipsoid_fit_rejects_degenerate_geometry() {
        // Points on a circle in the plane z = 3 (rotation about one axis).
        let circle: [Vector3<f64>; 36] = core::array::from_fn(|k| {
            let angle = k as f64 * core::f64::consts::TAU / 36.0;
            Vector3::new(10.0 + 40.0 * math::cos(angle), 40.0 * math::sin(angle), 3.0)
        });
        assert!(matches!(fit_ellipsoid(&circle), Err(Error::Degenerate { .. })));
        // A plane filled with points.
        let plane: [Vector3<f64>; 25] = core::array::from_fn(|k| {
            Vector3::new((k % 5) as f64 * 10.0, (k / 5) as f64 * 7.0, 1.0)
        });
        assert!(matches!(fit_ellipsoid(&plane), Err(Error::Degenerate { .. })));
        // Collinear.
        let line: [Vector3<f64>; 12] =
            core::array::from_fn(|k| Vector3::new(1.0, 2.0, 3.0) * k as f64);
        assert!(matches!(fit_ellipsoid(&line), Err(Error::Degenerate { .. })));
        // Repeated.
        let same = [Vector3::new(3.0, 4.0, 5.0); 12];
        assert!(matches!(fit_ellipsoid(&same), Err(Error::Degenerate { .. })));
        // Non-finite.
        let (mut points, n) = ellipsoid_grid(Vector3::zeros(), Vector3::new(50.0, 50.0, 50.0));
        points[3].z = f64::INFINITY;
        assert!(matches!(fit_ellipsoid(&points[..n]), Err(Error::Degenerate { .. })));
    }

    #[test]
    fn ellipsoid_fit_rejects_hyperboloid() {
        // x² + y² − z² = 1600 (one sheet): a quadric, but not an ellipsoid.
        let mut points = [Vector3::zeros(); 40];
        for (k, p) in points.iter_mut().enumerate() {
            let z = -30.0 + 60.0 * (k % 8) as f64 / 7.0;
            let angle = k as f64 * 2.399_963; // golden angle
            let rho = math::sqrt(1600.0 + z * z);
            *p = Vector3::new(rho * math::cos(angle), rho * math::sin(angle), z);
        }
        assert!(matches!(fit_ellipsoid(&points), Err(Error::Degenerate { .. })));
    }

    #[test]
    fn ellipsoid_fit_rejects_needle_ellipsoid() {
        // Semi-axes ratio 20 > MAX_ELLIPSOID_AXIS_RATIO.
        let (points, n) = ellipsoid_grid(Vector3::zeros(), Vector3::new(5.0, 50.0, 100.0));
        assert!(matches!(fit_ellipsoid(&points[..n]), Err(Error::Degenerate { .. })));
    }

    #[test]
    fn accumulator_remove_undoes_add() {
        const ROUNDING_TOLERANCE: f64 = 1e-9;
        let center = Vector3::new(5.0, 5.0, -5.0);
        let (points, n) = ellipsoid_grid(center, Vector3::new(40.0, 50.0, 62.5));
        let mut accumulator = EllipsoidAccumulator::new(center, 50.0).unwrap();
        for p in &points[..n] {
            accumulator.add(p).unwrap();
        }
        let reference = accumulator.solve().unwrap();
        let outliers = [Vector3::new(300.0, 1.0, 2.0), Vector3::new(-7.0, 90.0, 3.0)];
        for p in &outliers {
            accumulator.add(p).unwrap();
        }
        assert_eq!(accumulator.count(), n + 2);
        for p in &outliers {
            accumulator.remove(p).unwrap();
        }
        let again = accumulator.solve().unwrap();
        assert!(close(
            &again.calibration.offset,
            &reference.calibration.offset,
            ROUNDING_TOLERANCE
        ));
        assert!((again.field_strength_ut - 50.0).abs() < ROUNDING_TOLERANCE);
        assert!(accumulator.add(&Vector3::new(f64::NAN, 0.0, 0.0)).is_err());
        assert_eq!(accumulator.count(), n);
        accumulator.clear();
        assert!(accumulator.remove(&center).is_err());
        assert_eq!(accumulator.solve(), Err(Error::TooFewPoints { needed: 9, got: 0 }));
        assert!(EllipsoidAccumulator::new(center, 0.0).is_err());
    }

    #[test]
    fn accumulator_with_reference_outside_the_ellipsoid() {
        // Reference at the raw origin, 80 µT from the centre of a 30 µT sphere: the quadric
        // comes out with the opposite sign and is still recognised as an ellipsoid.
        let center = Vector3::new(80.0, 0.0, 0.0);
        let (points, n) = ellipsoid_grid(center, Vector3::new(30.0, 30.0, 30.0));
        let mut accumulator = EllipsoidAccumulator::new(Vector3::zeros(), 30.0).unwrap();
        for p in &points[..n] {
            accumulator.add(p).unwrap();
        }
        let solution = accumulator.solve().unwrap();
        assert!(close(&solution.calibration.offset, &center, 1e-7));
        assert!((solution.field_strength_ut - 30.0).abs() < 1e-7);
    }

    #[test]
    fn coverage_cells_and_spread() {
        let identity = MagCalibration::identity();
        // The six axis directions: six cells of 24, isotropic scatter.
        let axes =
            [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y(), Vector3::z(), -Vector3::z()];
        assert!((direction_coverage(&identity, &axes) - 6.0 / 24.0).abs() < EXACT_TOLERANCE);
        // Directions in one plane: no spread out of it.
        let planar = [Vector3::x(), Vector3::y(), -Vector3::x(), -Vector3::y()];
        assert!(direction_coverage(&identity, &planar) < EXACT_TOLERANCE);
        // Every cell index is distinct for the 24 (±a, ±b, ±c) permutations of a face cell.
        let mut seen = 0u32;
        for axis in 0..3 {
            for signs in 0..8 {
                let mut u = Vector3::new(0.3, 0.3, 0.3);
                u[axis] = 0.9;
                for k in 0..3 {
                    if signs & (1 << k) != 0 {
                        u[k] = -u[k];
                    }
                }
                seen |= 1 << coverage_cell(&u);
            }
        }
        assert_eq!(seen.count_ones(), 24);
        assert_eq!(direction_coverage(&identity, &[]), 0.0);
        assert_eq!(direction_coverage(&identity, &[Vector3::zeros()]), 0.0);
    }

    #[test]
    fn default_params_are_valid_and_each_field_is_checked() {
        let defaults = AutoMagCalibrationParams::default();
        assert_eq!(defaults.validate(), Ok(()));
        let field_of = |params: AutoMagCalibrationParams| match params.validate() {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("expected InvalidParameter, got {other:?}"),
        };
        let d = defaults;
        assert_eq!(
            field_of(AutoMagCalibrationParams { capacity: 65, ..d }),
            "mag_calibration.capacity"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { capacity: 0, ..d }),
            "mag_calibration.capacity"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { min_points: 9, ..d }),
            "mag_calibration.min_points"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { capacity: 20, ..d }),
            "mag_calibration.min_points"
        );
        assert_eq!(
            AutoMagCalibrationParams { min_points: 4, use_ellipsoid: false, ..d }.validate(),
            Ok(())
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { min_separation_ut: 0.0, ..d }),
            "mag_calibration.min_separation_ut"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { max_rms_residual_fraction: f64::NAN, ..d }),
            "mag_calibration.max_rms_residual_fraction"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { min_coverage: 1.5, ..d }),
            "mag_calibration.min_coverage"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { max_offset_uncertainty_fraction: 0.0, ..d }),
            "mag_calibration.max_offset_uncertainty_fraction"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { uncertainty_improvement_ratio: 1.5, ..d }),
            "mag_calibration.uncertainty_improvement_ratio"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { min_field_ut: -1.0, ..d }),
            "mag_calibration.min_field_ut"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { max_field_ut: 5.0, ..d }),
            "mag_calibration.max_field_ut"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { max_axis_ratio: 0.5, ..d }),
            "mag_calibration.max_axis_ratio"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { refit_interval: 0, ..d }),
            "mag_calibration.refit_interval"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { min_improvement_fraction: -0.1, ..d }),
            "mag_calibration.min_improvement_fraction"
        );
        assert_eq!(
            field_of(AutoMagCalibrationParams { mismatch_window_readings: 0, ..d }),
            "mag_calibration.mismatch_window_readings"
        );
        assert!(AutoMagCalibrator::new(AutoMagCalibrationParams { capacity: 0, ..d }).is_err());
    }

    #[test]
    fn kept_points_stay_separated_and_nearest_distances_consistent() {
        let params =
            AutoMagCalibrationParams { capacity: 16, min_points: 10, ..Default::default() };
        let mut calibrator = AutoMagCalibrator::new(params.clone()).unwrap();
        // A deterministic spiral over a sphere of radius 40, many more readings than room.
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            let z = math::cos(t * 0.37);
            let r = math::sqrt(1.0 - z * z);
            let reading = Vector3::new(r * math::cos(t * 5.0), r * math::sin(t * 5.0), z) * 40.0;
            let _ = calibrator.observe(&reading);
        }
        let n = calibrator.point_count();
        assert_eq!(n, 16);
        for i in 0..n {
            let mut best = f64::INFINITY;
            for j in 0..n {
                if i != j {
                    let d = (calibrator.points[i] - calibrator.points[j]).norm();
                    assert!(d > params.min_separation_ut);
                    best = best.min(d);
                }
            }
            assert!((calibrator.nearest_distance_squared[i] - best * best).abs() < 1e-6);
        }
        calibrator.remove_point(3);
        assert_eq!(calibrator.point_count(), 15);
        calibrator.reset();
        assert_eq!(calibrator.point_count(), 0);
        assert_eq!(calibrator.current(), None);
    }

    #[test]
    fn non_finite_readings_are_ignored_and_counted() {
        let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
        assert_eq!(calibrator.observe(&Vector3::new(f64::NAN, 1.0, 2.0)), None);
        assert_eq!(calibrator.observe(&Vector3::new(1.0, f64::INFINITY, 2.0)), None);
        assert_eq!(calibrator.ignored_readings(), 2);
        assert_eq!(calibrator.point_count(), 0);
    }

    #[test]
    fn four_point_selection_picks_a_spread_tetrahedron() {
        let (points, n) =
            ellipsoid_grid(Vector3::new(1.0, 2.0, 3.0), Vector3::new(30.0, 30.0, 30.0));
        let chosen = best_separated_four(&points[..n]).unwrap();
        let sphere = sphere_through_four(&chosen).unwrap();
        assert!(close(&sphere.center, &Vector3::new(1.0, 2.0, 3.0), EXACT_TOLERANCE));
        assert!((sphere.radius_ut - 30.0).abs() < EXACT_TOLERANCE);
    }
}
