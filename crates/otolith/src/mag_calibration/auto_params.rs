//! Parameters of the in-use magnetometer calibration ([`AutoMagCalibrator`](super::AutoMagCalibrator), paper sec. VI).
//! Counts of points and readings, fractions of the field strength `F`, and dimensionless
//! ratios; see [`super::auto_calibrator`] for how each is used.

use super::{ELLIPSOID_MIN_POINTS, MAX_CAPACITY};
use crate::error::{require_non_negative, require_positive};
use crate::Error;

/// Parameters of [`AutoMagCalibrator`](super::AutoMagCalibrator). Field paths in errors are `mag_calibration.<name>`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// Smallest accepted [`direction_coverage`](super::direction_coverage), in `[0, 1]`. Default 0.3 (a cap of about
    /// 60° half-angle; the offset-uncertainty test is the finer one).
    pub min_coverage: f64,
    /// When the ellipsoid fails its tests, a least-squares sphere (hard iron only,
    /// [`fit_sphere`](super::fit_sphere)) is tried with this smaller coverage limit, in
    /// `[0, 1]`: a seated user's yaw ±90° and pitch ±40° cover about 0.25, enough for the
    /// sphere's centre but not for the ellipsoid's nine parameters. The offset-uncertainty and
    /// residual tests still apply. 0 tries no sphere. Default 0.2.
    pub min_sphere_coverage: f64,
    /// Largest accepted [`EllipsoidFit::mean_direction_length`](super::EllipsoidFit::mean_direction_length),
    /// in `(0, 1]`: a fit of one-sided directions extrapolates, and neither the residual nor
    /// the offset uncertainty shows it (the soft iron a sphere cannot see moves its centre
    /// by up to about twice the soft-iron deviation times `F` over such directions).
    /// Default 0.88: a device wobbling ±25° about one orientation (0.91) is refused, a
    /// seated user's yaw ±90° and pitch ±40° (0.81 at a field dip of 60°, 0.87 at 75°) is not.
    pub max_mean_direction_length: f64,
    /// Largest accepted [`EllipsoidFit::offset_uncertainty_ut`](super::EllipsoidFit::offset_uncertainty_ut) as a fraction of the field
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
            min_sphere_coverage: 0.2,
            max_mean_direction_length: 0.88,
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
        if !(0.0..=1.0).contains(&self.min_sphere_coverage) {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.min_sphere_coverage",
                reason: "must be in [0, 1]",
            });
        }
        if !(0.0..=1.0).contains(&self.min_coverage) {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.min_coverage",
                reason: "must be in [0, 1]",
            });
        }
        if !(self.max_mean_direction_length > 0.0 && self.max_mean_direction_length <= 1.0) {
            return Err(Error::InvalidParameter {
                field: "mag_calibration.max_mean_direction_length",
                reason: "must be in (0, 1]",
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

