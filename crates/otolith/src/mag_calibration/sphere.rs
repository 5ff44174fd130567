//! The sphere through four well-separated readings (paper sec. VI): hard iron `h` (µT, the
//! centre) and field strength `F` (µT, the radius), soft iron `S = I` — which "often works
//! well … if the eccentricity due to soft iron bias is small". Model in [`super::model`].

use super::{at_least, EllipsoidFit, MagCalibration};
use crate::math;
use crate::Error;
use nalgebra::{Matrix3, Vector3};

/// Smallest normalised volume `|det[p₁−p₀, p₂−p₀, p₃−p₀]| / ℓ³` (ℓ the longest of the six
/// edges) for which [`sphere_through_four`] accepts four points. The value is scale
/// invariant: 1/√2 ≈ 0.71 for a regular tetrahedron, 0 for coplanar points; at the limit the
/// fourth point is about 1 % of ℓ off the plane of the other three.
pub const FOUR_POINT_MIN_NORMALIZED_VOLUME: f64 = 1e-2;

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

/// Four well-separated points of `points` for [`sphere_through_four`], chosen greedily:
/// the farthest pair, then the point farthest from their line, then the point farthest
/// from the plane of the three.
pub(super) fn best_separated_four(points: &[Vector3<f64>]) -> Result<[Vector3<f64>; 4], Error> {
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


/// The paper's four-point calibration over many readings: the sphere through the four
/// best-separated of `points` (the two farthest apart, the one farthest from their line,
/// the one farthest from the plane of the three), its quality measured on all of them.
/// Hard iron only (`S = I`); `offset_uncertainty_ut` is [`SphereFit::noise_gain`] × the
/// RMS residual. O(n²) in the number of points.
///
/// # Errors
/// [`Error::TooFewPoints`] with fewer than four points; [`Error::Degenerate`] as
/// [`sphere_through_four`].
pub fn fit_four_point_sphere(points: &[Vector3<f64>]) -> Result<EllipsoidFit, Error> {
    let chosen = best_separated_four(points)?;
    let sphere = sphere_through_four(&chosen)?;
    let radius = sphere.radius_ut;
    let mut fit =
        EllipsoidFit::evaluate(sphere.calibration(), radius, Vector3::new(radius, radius, radius), 0.0, points);
    fit.offset_uncertainty_ut = sphere.noise_gain * fit.rms_residual_ut;
    Ok(fit)
}
