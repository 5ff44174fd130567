//! The magnetometer calibration model (paper sec. VI): hard and soft iron.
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

use crate::Error;
use nalgebra::{Matrix3, Vector3};

/// The largest accepted gain of a soft-iron matrix (RMS singular value), and the inverse of
/// the smallest. Real soft-iron corrections rescale by tens of percent; a factor above 10 is
/// a unit error, not a calibration.
pub const MAX_SOFT_IRON_GAIN: f64 = 10.0;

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

    /// Hard-iron correction only (`S = I`), e.g. from [`sphere_through_four`](super::sphere_through_four); `center` in µT.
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

    /// True when [`MagCalibration::is_valid`] and of a size a magnetometer can have: the
    /// offset within `range_ut` on each axis and the gain of `S`, `‖S‖_F / √3`, within
    /// `1 / MAX_SOFT_IRON_GAIN … MAX_SOFT_IRON_GAIN` (so `1e-100·I` is refused).
    pub fn is_plausible(&self, range_ut: f64) -> bool {
        let gain = crate::math::sqrt(self.soft_iron.norm_squared() / 3.0);
        self.is_valid()
            && self.offset.amax() <= range_ut
            && (1.0 / MAX_SOFT_IRON_GAIN..=MAX_SOFT_IRON_GAIN).contains(&gain)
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

