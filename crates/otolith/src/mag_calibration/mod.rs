//! Magnetometer calibration: hard iron, soft iron, ellipsoid and four-point sphere fits, and
//! automatic in-use calibration (paper sec. VI).
//!
//! The model — `m = S (m̃ − h)`, raw reading `m̃` and corrected field `m` in µT, sensor
//! frame; hard iron `h` in µT; soft iron `S` dimensionless with `det S = 1`; field
//! strength `F = |m|` in µT — is stated in [`model`].
//!
//! # Parts
//! | module | concept |
//! | --- | --- |
//! | [`model`] | [`MagCalibration`]: the hard- and soft-iron correction |
//! | [`quality`] | how well a calibration fits points: residual and direction coverage |
//! | [`ellipsoid`] | the least-squares ellipsoid fit |
//! | [`sphere`] | the sphere through four points |
//! | [`auto_params`] | [`AutoMagCalibrationParams`] |
//! | [`auto_calibrator`] | [`AutoMagCalibrator`]: calibration in use |
//! | [`orientation_aided`] | [`AidedMagCalibrator`]: in use, from readings and the gyro's orientation |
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
//! [`Error::Degenerate`](crate::Error::Degenerate). A fit to a small cap of directions can fit its points well and
//! still be far off; its quality measures say so — RMS residual, [`direction_coverage`] and
//! the estimated offset uncertainty in [`EllipsoidFit`] — and the caller or the
//! auto-calibrator judges them.
//!
//! Nothing here allocates: points are taken as slices and kept in fixed-size arrays.

pub mod auto_calibrator;
pub mod auto_params;
pub mod ellipsoid;
pub mod least_squares_sphere;
pub mod model;
pub mod orientation_aided;
pub mod quality;
pub mod sphere;
#[cfg(test)]
mod tests;

pub use auto_calibrator::{AutoMagCalibrator, MAX_CAPACITY};
pub use auto_params::AutoMagCalibrationParams;
pub use ellipsoid::{
    fit_ellipsoid, EllipsoidAccumulator, EllipsoidFit, EllipsoidSolution, ELLIPSOID_MIN_POINTS,
    MAX_ELLIPSOID_AXIS_RATIO, NORMAL_MATRIX_MIN_CONDITION,
};
pub use least_squares_sphere::{fit_sphere, LEAST_SQUARES_SPHERE_MIN_POINTS};
pub use model::{MagCalibration, MAX_SOFT_IRON_GAIN};
pub use orientation_aided::{AidedFit, AidedMagCalibrationParams, AidedMagCalibrator};
pub use quality::{corrected_rms_residual_ut, direction_coverage, mean_direction_length, COVERAGE_CELLS};
pub use sphere::{fit_four_point_sphere, sphere_through_four, SphereFit, FOUR_POINT_MIN_NORMALIZED_VOLUME};

#[cfg(test)]
use quality::coverage_cell;
#[cfg(test)]
use sphere::best_separated_four;

use core::cmp::Ordering;

/// `value ≤ limit`, false when either is NaN.
fn at_most(value: f64, limit: f64) -> bool {
    matches!(value.partial_cmp(&limit), Some(Ordering::Less | Ordering::Equal))
}

/// `value ≥ limit`, false when either is NaN.
fn at_least(value: f64, limit: f64) -> bool {
    matches!(value.partial_cmp(&limit), Some(Ordering::Greater | Ordering::Equal))
}

