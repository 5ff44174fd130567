//! The least-squares sphere over many readings: hard iron `h` (µT, the centre) and field
//! strength `F` (µT, the radius), soft iron `S = I`. The paper's four-point sphere (sec. VI)
//! uses all kept readings instead of four, so that a partial cover of directions — a seated
//! user turning the head ±90° in yaw and ±40° in pitch — determines the centre well enough,
//! where the nine-parameter ellipsoid is not yet determined. Model in [`super::model`].
//!
//! `|pᵢ − h|² = F²` is linear in `(h, d)` with `d = F² − |h|²`:
//! `2 pᵢ·h + d = |pᵢ|²`. The points are shifted by their mean and scaled by their RMS
//! distance to it for conditioning, and the 4×4 normal equations solved. The offset's
//! uncertainty is the first-order least-squares covariance `σ² N⁻¹` of `h` (its largest
//! eigenvalue), `σ²` the algebraic residual per degree of freedom.

use super::ellipsoid::Centring;
use super::{EllipsoidFit, MagCalibration, MAX_CAPACITY};
use crate::math;
use crate::Error;
use nalgebra::{Matrix4, Vector3, Vector4};

/// Points a least-squares sphere needs at least (four unknowns, and one to estimate noise).
pub const LEAST_SQUARES_SPHERE_MIN_POINTS: usize = 5;

/// Smallest ratio of the smallest to the largest eigenvalue of the (centred, scaled) normal
/// matrix for which the sphere is considered determined (points not all on a plane).
const MIN_CONDITION: f64 = 1e-8;

/// The least-squares sphere through `points` (µT), as a hard-iron-only fit with its quality
/// measures ([`EllipsoidFit::radii_ut`] all `F`).
///
/// # Errors
/// [`Error::TooFewPoints`] below [`LEAST_SQUARES_SPHERE_MIN_POINTS`]; [`Error::Degenerate`]
/// for non-finite points or points (nearly) on a plane, a line or one position.
pub fn fit_sphere(points: &[Vector3<f64>]) -> Result<EllipsoidFit, Error> {
    let centring = Centring::of(points);
    let mut rows = sphere_rows();
    fit_sphere_centred(points, &centring, |i| centring.scaled(&points[i]), &mut rows)
}

/// Room for the rows of [`fit_sphere_centred`] (kept by a caller that fits often, so that it
/// is not cleared for every fit).
pub(super) type SphereRows = [(Vector4<f64>, f64); MAX_CAPACITY];

/// Room for the rows, empty.
pub(super) fn sphere_rows() -> SphereRows {
    [(Vector4::zeros(), 0.0); MAX_CAPACITY]
}

/// [`fit_sphere`] with the points' `centring` (its mean and RMS distance to it, the
/// ellipsoid's) and `scaled(i)`, point `i` scaled by it; the rows are made once for the
/// normal equations and the residual (up to [`MAX_CAPACITY`] points; beyond, again).
pub(super) fn fit_sphere_centred(
    points: &[Vector3<f64>],
    centring: &Centring,
    scaled: impl Fn(usize) -> Vector3<f64>,
    rows: &mut SphereRows,
) -> Result<EllipsoidFit, Error> {
    let n = points.len();
    if n < LEAST_SQUARES_SPHERE_MIN_POINTS {
        return Err(Error::TooFewPoints { needed: LEAST_SQUARES_SPHERE_MIN_POINTS, got: n });
    }
    if !centring.finite {
        return Err(Error::Degenerate { reason: "non-finite magnetometer point" });
    }
    let (mean, scale) = (centring.centroid, centring.scale);
    if !(scale > 0.0) {
        return Err(Error::Degenerate { reason: "magnetometer points coincide" });
    }
    let row = |i: usize| {
        let q = scaled(i);
        (Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0), q.norm_squared())
    };
    let mut normal = Matrix4::zeros();
    let mut rhs = Vector4::zeros();
    for i in 0..n {
        let (a, y) = row(i);
        if i < MAX_CAPACITY {
            rows[i] = (a, y);
        }
        normal += a * a.transpose();
        rhs += a * y;
    }
    // The condition test first by a bound from the Cholesky factor (as the ellipsoid's,
    // `EllipsoidAccumulator::solve`): with `N = L Lᵀ`, `λ_max ≤ tr N` and
    // `λ_min ≥ 1/‖L⁻¹‖²_F`; when the bound exceeds `4 MIN_CONDITION tr N` the test passes,
    // and the eigenvalues are computed only otherwise: the same verdicts.
    let trace = normal.trace();
    let passes = normal.cholesky().is_some_and(|factor| {
        factor.l().solve_lower_triangular(&Matrix4::identity()).is_some_and(|inverse| {
            let bound = 1.0 / inverse.norm_squared();
            trace.is_finite() && trace > 0.0 && bound > 4.0 * MIN_CONDITION * trace
        })
    });
    if !passes {
        let eigenvalues = normal.symmetric_eigenvalues();
        let (smallest, largest) = (eigenvalues.min(), eigenvalues.max());
        if !(smallest > MIN_CONDITION * largest) {
            return Err(Error::Degenerate { reason: "magnetometer points lie (nearly) on a plane" });
        }
    }
    let inverse = normal.try_inverse().ok_or(Error::Degenerate { reason: "sphere normal matrix is singular" })?;
    let solution = inverse * rhs;
    let center_scaled = Vector3::new(solution.x, solution.y, solution.z);
    let radius_squared = solution.w + center_scaled.norm_squared();
    if !(radius_squared > 0.0) {
        return Err(Error::Degenerate { reason: "least-squares sphere has no real radius" });
    }
    let residual_squared: f64 = (0..n)
        .map(|i| {
            let (a, y) = if i < MAX_CAPACITY { rows[i] } else { row(i) };
            let r = a.dot(&solution) - y;
            r * r
        })
        .sum();
    let variance = residual_squared / (n - 4) as f64;
    let center_covariance = inverse.fixed_view::<3, 3>(0, 0).into_owned() * variance;
    let offset_uncertainty_ut = scale * math::sqrt(center_covariance.symmetric_eigenvalues().max().max(0.0));
    let center = mean + scale * center_scaled;
    let radius_ut = scale * math::sqrt(radius_squared);
    if !(center.iter().all(|v| v.is_finite()) && radius_ut.is_finite()) {
        return Err(Error::Degenerate { reason: "least-squares sphere is not finite" });
    }
    Ok(EllipsoidFit::evaluate(
        MagCalibration::from_offset(center),
        radius_ut,
        Vector3::new(radius_ut, radius_ut, radius_ut),
        offset_uncertainty_ut,
        points,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn a_seated_users_cap_of_directions_gives_the_hard_iron() {
        let hard_iron = Vector3::new(22.0, -17.0, 9.0);
        let field = Vector3::new(0.0, 24.0, -41.6);
        let mut points = Vec::new();
        for i in 0..64 {
            let t = i as f64;
            // Yaw within ±90°, pitch within ±40°, and a little deterministic noise.
            let head = UnitQuaternion::from_euler_angles(0.7 * (0.37 * t).sin(), 0.0, 1.57 * (0.21 * t).sin());
            let noise = Vector3::new((1.3 * t).sin(), (1.7 * t).cos(), (2.9 * t).sin()) * 0.3;
            points.push(head.inverse() * field + hard_iron + noise);
        }
        let fit = fit_sphere(&points).unwrap();
        let error = (fit.calibration.offset - hard_iron).norm();
        assert!(error < 1.0, "offset error {error} µT");
        assert!(error < 4.0 * fit.offset_uncertainty_ut + 0.2, "uncertainty {} understates {error}", fit.offset_uncertainty_ut);
        assert!((fit.field_strength_ut - field.norm()).abs() < 1.0);
    }

    /// The condition bound gives the eigenvalues' verdict, on caps of directions from a
    /// hemisphere down to nearly one point and on flattened spheres down to a plane.
    #[test]
    fn the_condition_bound_gives_the_eigenvalues_verdict() {
        let mut verdicts = [0, 0];
        for flattening in [1.0, 1e-2, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6, 0.0] {
            let points: Vec<_> = (0..64)
                .map(|i| {
                    let theta = 1.5 * ((i as f64 + 0.5) / 64.0).sqrt();
                    let phi = i as f64 * 2.399_963;
                    Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), flattening * theta.cos()) * 40.0
                        + Vector3::new(3.0, -2.0, 1.0)
                })
                .collect();
            let mean = points.iter().sum::<Vector3<f64>>() / 64.0;
            let scale = (points.iter().map(|p| (p - mean).norm_squared()).sum::<f64>() / 64.0).sqrt();
            let mut normal = Matrix4::zeros();
            for p in &points {
                let q = (p - mean) / scale;
                let a = Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0);
                normal += a * a.transpose();
            }
            let eigenvalues = normal.symmetric_eigenvalues();
            let conditioned = eigenvalues.min() > MIN_CONDITION * eigenvalues.max();
            let planar = matches!(fit_sphere(&points), Err(Error::Degenerate { reason }) if reason.contains("plane"));
            assert_eq!(planar, !conditioned, "flattening {flattening}");
            verdicts[usize::from(conditioned)] += 1;
        }
        assert!(verdicts[0] > 0 && verdicts[1] > 0, "both verdicts: {verdicts:?}");
    }

    #[test]
    fn planar_points_are_degenerate() {
        let points: Vec<_> = (0..20).map(|i| Vector3::new((i as f64).cos(), (i as f64).sin(), 0.0) * 40.0).collect();
        assert!(matches!(fit_sphere(&points), Err(Error::Degenerate { .. })));
    }
}
