//! The device calibration file: everything known about one IMU's errors, in one versioned
//! record (format in `docs/calibration-format.md`).
//!
//! ## Model
//! * magnetometer (sec. VI): `m = S (m̃ − h)` — hard iron `h` (µT), soft iron `S`
//!   (dimensionless), the corrected field strength `F` (µT) and the fit's quality;
//! * gyro (sec. III, eq. 4): `ω = K⁻¹ (ω̃ − b(T))` — the scale and cross-axis matrix `K`
//!   and the temperature-binned bias table `b(T)` (rad/s), as
//!   [`crate::gyro_calibration::GyroCalibration`] keeps it;
//! * accelerometer: the offset `o` (m/s²) subtracted from every reading.
//!
//! Every section is optional, so a file can hold what one source knows: a factory file the
//! gyro scale and accelerometer offset, `otolith calibrate` the magnetometer and the gyro
//! bias, a tracker what it learned in use. [`DeviceCalibration::merged`] lays a later file
//! over an earlier one, section by section (`mag`, `gyro.scale`, `gyro.bias_table`,
//! `accel`). [`DeviceCalibration::improved_by`] is the rule for saving what a session
//! learned over a saved file without making it worse: the better magnetometer fit, the bias
//! table merged per temperature bin.
//!
//! ## Validation
//! Serde reads the shape (types, known keys, the version); [`DeviceCalibration::validate`]
//! then checks every value and names the field of the first bad one: non-finite numbers, a
//! singular, mirroring or too anisotropic soft-iron matrix, values no device has. The
//! bounds are the core's, each defined once: offsets within the sensor ranges of
//! [`Params`]' defaults (a tracker loading the file checks them against its own ranges),
//! soft-iron gain within
//! [`MAX_SOFT_IRON_GAIN`](crate::mag_calibration::model::MAX_SOFT_IRON_GAIN), axis ratio within
//! [`MAX_ELLIPSOID_AXIS_RATIO`], field strength within the in-use calibrator's plausible
//! range ([`AutoMagCalibrationParams`]), gyro scale and bias as
//! [`GyroCalibration`] accepts them (`MAX_SCALE_GAIN`, `MAX_SCALE_CONDITION`,
//! `MAX_BIAS_MAGNITUDE_RAD_S`). A validated calibration cannot make the tracker output NaN.
//!
//! The module needs `alloc` (the bias table is a list).

use crate::gyro_calibration::{BiasBin, BiasEstimate, GyroCalibration, GyroCalibrationParams};
use crate::mag_calibration::{
    fit_ellipsoid, fit_four_point_sphere, AutoMagCalibrationParams, EllipsoidFit, MagCalibration,
    MAX_ELLIPSOID_AXIS_RATIO,
};
use crate::serde_forms::{named_serde, Named};
use crate::{Error, Matrix3, Params, Vector3};
use alloc::vec::Vec;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The value of the `format` key.
pub const FORMAT_NAME: &str = "otolith-device-calibration";

/// The version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Direction coverage, in `[0, 1]`, a magnetometer fit must gain over a saved one to
/// replace it on coverage alone; within this margin the lower RMS residual wins
/// ([`DeviceCalibration::improved_by`]).
pub const COVERAGE_MARGIN: f64 = 0.02;

// ---------------------------------------------------------------------------------------
// The record
// ---------------------------------------------------------------------------------------

/// The `format` key: always [`FORMAT_NAME`]; anything else is refused when reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FormatName;

impl Serialize for FormatName {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(FORMAT_NAME)
    }
}

impl<'de> Deserialize<'de> for FormatName {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = FormatName;
            fn expecting(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                write!(f, "the string \"{FORMAT_NAME}\"")
            }
            fn visit_str<E: serde::de::Error>(self, value: &str) -> Result<FormatName, E> {
                if value == FORMAT_NAME {
                    Ok(FormatName)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(value), &self))
                }
            }
        }
        deserializer.deserialize_str(Visitor)
    }
}

/// The `version` key: always [`FORMAT_VERSION`]; another version is refused when reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FormatVersion;

impl Serialize for FormatVersion {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_u32(FORMAT_VERSION)
    }
}

impl<'de> Deserialize<'de> for FormatVersion {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let version = u64::deserialize(deserializer)?;
        if version == u64::from(FORMAT_VERSION) {
            Ok(FormatVersion)
        } else {
            Err(serde::de::Error::invalid_value(
                serde::de::Unexpected::Unsigned(version),
                &"version 1 (the only version this otolith reads)",
            ))
        }
    }
}

/// A 3×3 matrix written as three rows.
pub type Rows3 = [[f64; 3]; 3];

/// The whole calibration of one device. See the module documentation.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceCalibration {
    /// [`FORMAT_NAME`].
    pub format: FormatName,
    /// [`FORMAT_VERSION`].
    pub version: FormatVersion,
    /// The magnetometer calibration, if one was earned.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mag: Option<MagSection>,
    /// The gyro calibration.
    #[serde(default, skip_serializing_if = "GyroSection::is_empty")]
    pub gyro: GyroSection,
    /// The accelerometer calibration.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel: Option<AccelSection>,
}

/// Magnetometer calibration `m = S (m̃ − h)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagSection {
    /// Hard-iron offset `h`, µT, sensor frame.
    pub hard_iron_ut: [f64; 3],
    /// Soft-iron matrix `S`, rows, dimensionless.
    pub soft_iron: Rows3,
    /// Magnitude of the corrected field `F`, µT, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field_strength_ut: Option<f64>,
    /// How good the fit was, when it came from one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fit: Option<MagFitQuality>,
}

/// Which fit produced a magnetometer calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MagFitMethod {
    /// Least-squares ellipsoid over many readings (hard and soft iron).
    Ellipsoid,
    /// Sphere through four well-separated readings (hard iron only).
    FourPointSphere,
    /// The tracker's automatic in-use calibration.
    InUse,
}

impl MagFitMethod {
    /// The fits of a set of readings (what `otolith calibrate` tries).
    pub const OF_READINGS: [MagFitMethod; 2] = [MagFitMethod::Ellipsoid, MagFitMethod::FourPointSphere];

    /// This fit of raw readings (µT, sensor frame) as a `mag` section. Errors: the fit's
    /// (too few or degenerate readings, a rejected fit), or `InvalidParameter` for
    /// [`MagFitMethod::InUse`], which is not a fit of a given set of readings.
    pub fn fit(self, points: &[Vector3<f64>]) -> Result<MagSection, Error> {
        let fit = match self {
            MagFitMethod::Ellipsoid => fit_ellipsoid(points)?,
            MagFitMethod::FourPointSphere => fit_four_point_sphere(points)?,
            MagFitMethod::InUse => {
                return Err(invalid("method", "in_use is the tracker's own calibration, not a fit of readings"))
            }
        };
        Ok(MagSection::from_fit(&fit, self))
    }
}

impl Named for MagFitMethod {
    const WHAT: &'static str = "magnetometer fit";
    const ALL: &'static [Self] = &[MagFitMethod::Ellipsoid, MagFitMethod::FourPointSphere, MagFitMethod::InUse];
    /// The name in files and bindings (the one name table).
    fn name(self) -> &'static str {
        match self {
            MagFitMethod::Ellipsoid => "ellipsoid",
            MagFitMethod::FourPointSphere => "four_point_sphere",
            MagFitMethod::InUse => "in_use",
        }
    }
}

named_serde!(MagFitMethod);

/// The quality measures of a magnetometer fit ([`EllipsoidFit`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagFitQuality {
    /// The fit.
    pub method: MagFitMethod,
    /// RMS of `|corrected| − F` over the fitted readings, µT.
    pub rms_residual_ut: f64,
    /// Direction coverage of the readings, `[0, 1]`.
    pub coverage: f64,
    /// Longest over shortest semi-axis of the raw ellipsoid, ≥ 1.
    pub axis_ratio: f64,
    /// Standard deviation of the hard iron along its worst direction, µT (may be ∞, written
    /// as `null`).
    pub offset_uncertainty_ut: Option<f64>,
    /// Readings fitted.
    pub point_count: u64,
}

/// Gyro calibration `ω = K⁻¹ (ω̃ − b(T))`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSection {
    /// Scale and cross-axis matrix `K`, rows, dimensionless.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Rows3>,
    /// The temperature-binned bias table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_table: Option<BiasTable>,
}

impl GyroSection {
    /// Neither scale nor bias table.
    pub fn is_empty(&self) -> bool {
        self.scale.is_none() && self.bias_table.is_none()
    }
}

/// The gyro bias table of [`GyroCalibration`]: bins of `bin_width_c` from
/// `temperature_min_c`, each filled bin a node `(T, b, weight)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasTable {
    /// Lower edge of the first bin, °C.
    pub temperature_min_c: f64,
    /// Bin width, °C.
    pub bin_width_c: f64,
    /// Number of bins.
    pub bin_count: usize,
    /// The estimate used for samples without a temperature.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_temperature: Option<BiasNode>,
    /// The filled bins.
    #[serde(default)]
    pub bins: Vec<BiasNode>,
}

/// One bias estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasNode {
    /// The node's temperature, °C (absent for the no-temperature estimate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temperature_c: Option<f64>,
    /// The bias, raw units, rad/s.
    pub bias_rad_s: [f64; 3],
    /// Seconds of rest data behind the estimate (> 0).
    pub weight_s: f64,
}

/// Accelerometer calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelSection {
    /// Offset subtracted from every reading, m/s², sensor frame.
    pub offset_mps2: [f64; 3],
}

fn invalid(field: &'static str, reason: &'static str) -> Error {
    Error::InvalidParameter { field, reason }
}

fn require_finite<const N: usize>(field: &'static str, values: &[f64; N]) -> Result<(), Error> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(invalid(field, "must be finite"))
    }
}

fn matrix(rows: &Rows3) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| rows[i][j])
}

/// The rows of `matrix`, as the file writes matrices.
pub fn matrix_rows(matrix: &Matrix3<f64>) -> Rows3 {
    [0, 1, 2].map(|i| [matrix[(i, 0)], matrix[(i, 1)], matrix[(i, 2)]])
}

impl MagSection {
    /// The calibration of this section (unchecked; see [`DeviceCalibration::validate`]).
    pub fn calibration(&self) -> MagCalibration {
        MagCalibration { offset: Vector3::from(self.hard_iron_ut), soft_iron: matrix(&self.soft_iron) }
    }

    /// The section of a fit.
    pub fn from_fit(fit: &EllipsoidFit, method: MagFitMethod) -> Self {
        Self {
            hard_iron_ut: fit.calibration.offset.into(),
            soft_iron: matrix_rows(&fit.calibration.soft_iron),
            field_strength_ut: Some(fit.field_strength_ut),
            fit: Some(MagFitQuality {
                method,
                rms_residual_ut: fit.rms_residual_ut,
                coverage: fit.coverage,
                axis_ratio: fit.axis_ratio(),
                offset_uncertainty_ut: Some(fit.offset_uncertainty_ut).filter(|u| u.is_finite()),
                point_count: fit.point_count as u64,
            }),
        }
    }

    /// The section of a calibration without a fit behind it.
    pub fn from_calibration(calibration: &MagCalibration, field_strength_ut: Option<f64>) -> Self {
        Self {
            hard_iron_ut: calibration.offset.into(),
            soft_iron: matrix_rows(&calibration.soft_iron),
            field_strength_ut,
            fit: None,
        }
    }

    /// Whether this section (a session's fit) should replace `saved`: only a fit replaces
    /// a fit, by more direction coverage (beyond [`COVERAGE_MARGIN`]) or, within the
    /// margin, by a lower RMS residual. A saved section without a fit is the user's own and
    /// is kept; a learned one without a fit is what was loaded, not a new fit.
    pub fn is_better_than(&self, saved: &MagSection) -> bool {
        let (Some(learned), Some(saved)) = (&self.fit, &saved.fit) else {
            return false;
        };
        if learned.coverage > saved.coverage + COVERAGE_MARGIN {
            true
        } else if learned.coverage < saved.coverage - COVERAGE_MARGIN {
            false
        } else {
            learned.rms_residual_ut < saved.rms_residual_ut
        }
    }

    fn validate(&self) -> Result<(), Error> {
        require_finite("mag.hard_iron_ut", &self.hard_iron_ut)?;
        if Vector3::from(self.hard_iron_ut).amax() > Params::default().mag_range_ut {
            return Err(invalid("mag.hard_iron_ut", "is outside the magnetometer's range (mag_range_ut)"));
        }
        let soft_iron = matrix(&self.soft_iron);
        if !soft_iron.iter().all(|v| v.is_finite()) {
            return Err(invalid("mag.soft_iron", "must be finite"));
        }
        if !(MagCalibration { offset: Vector3::zeros(), soft_iron }).is_plausible(f64::INFINITY) {
            return Err(invalid("mag.soft_iron", "must be invertible with a gain within MAX_SOFT_IRON_GAIN"));
        }
        let singular_values = soft_iron.singular_values();
        if !(singular_values.max() <= MAX_ELLIPSOID_AXIS_RATIO * singular_values.min()) {
            return Err(invalid("mag.soft_iron", "is too anisotropic (axis ratio above MAX_ELLIPSOID_AXIS_RATIO)"));
        }
        if soft_iron.determinant() <= 0.0 {
            return Err(invalid("mag.soft_iron", "must not mirror the field (determinant <= 0)"));
        }
        if let Some(field) = self.field_strength_ut {
            let plausible = AutoMagCalibrationParams::default();
            if !(field >= plausible.min_field_ut && field <= plausible.max_field_ut) {
                return Err(invalid("mag.field_strength_ut", "is outside the plausible field range (10–200 µT)"));
            }
        }
        if let Some(fit) = &self.fit {
            if !(fit.rms_residual_ut.is_finite() && fit.rms_residual_ut >= 0.0) {
                return Err(invalid("mag.fit.rms_residual_ut", "must be finite and >= 0"));
            }
            if !(0.0..=1.0).contains(&fit.coverage) {
                return Err(invalid("mag.fit.coverage", "must be in [0, 1]"));
            }
            if !(fit.axis_ratio.is_finite() && fit.axis_ratio >= 1.0) {
                return Err(invalid("mag.fit.axis_ratio", "must be finite and >= 1"));
            }
            if fit.offset_uncertainty_ut.is_some_and(|u| !(u.is_finite() && u >= 0.0)) {
                return Err(invalid("mag.fit.offset_uncertainty_ut", "must be finite and >= 0, or null"));
            }
        }
        Ok(())
    }
}

impl BiasNode {
    fn bias(&self) -> Vector3<f64> {
        Vector3::from(self.bias_rad_s)
    }

    /// The node with more rest data behind it, `self` on a tie.
    fn heavier(self, other: Self) -> Self {
        if other.weight_s > self.weight_s {
            other
        } else {
            self
        }
    }
}

/// The heavier of two optional nodes.
fn heavier(a: Option<BiasNode>, b: Option<BiasNode>) -> Option<BiasNode> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.heavier(b)),
        (a, b) => a.or(b),
    }
}

impl BiasTable {
    /// The table of `calibration`, or `None` when it has learned nothing.
    pub fn of(calibration: &GyroCalibration) -> Option<Self> {
        let bins: Vec<BiasNode> = calibration
            .bias_bins()
            .map(|bin| BiasNode {
                temperature_c: Some(bin.temperature_c),
                bias_rad_s: bin.bias.into(),
                weight_s: bin.weight_s,
            })
            .collect();
        let no_temperature = calibration.no_temperature_bias().map(|estimate| BiasNode {
            temperature_c: None,
            bias_rad_s: estimate.bias.into(),
            weight_s: estimate.weight_s,
        });
        if bins.is_empty() && no_temperature.is_none() {
            return None;
        }
        let params = calibration.params();
        Some(Self {
            temperature_min_c: params.temperature_min_c,
            bin_width_c: params.bin_width_c,
            bin_count: params.bin_count,
            no_temperature,
            bins,
        })
    }

    /// The bins' layout, as [`GyroCalibrationParams`] (rest detection at its defaults).
    fn layout(&self) -> GyroCalibrationParams {
        GyroCalibrationParams {
            temperature_min_c: self.temperature_min_c,
            bin_width_c: self.bin_width_c,
            bin_count: self.bin_count,
            ..GyroCalibrationParams::default()
        }
    }

    /// This (saved) table merged with one a session `learned`: per temperature bin, and for
    /// the no-temperature estimate, the node with more rest data behind it. A learned table
    /// of another layout (range, bin width, count) replaces this one. Nodes outside the
    /// table (which [`DeviceCalibration::validate`] refuses) are dropped.
    pub fn merged_with(&self, learned: &BiasTable) -> BiasTable {
        let same_layout = self.temperature_min_c == learned.temperature_min_c
            && self.bin_width_c == learned.bin_width_c
            && self.bin_count == learned.bin_count;
        if !same_layout {
            return learned.clone();
        }
        let layout = self.layout();
        let index = |node: &BiasNode| node.temperature_c.and_then(|t| layout.bin_index(t));
        let mut bins: Vec<(usize, BiasNode)> = self.bins.iter().filter_map(|n| Some((index(n)?, *n))).collect();
        for node in &learned.bins {
            let Some(i) = index(node) else { continue };
            match bins.iter_mut().find(|(j, _)| *j == i) {
                Some((_, saved)) => *saved = saved.heavier(*node),
                None => bins.push((i, *node)),
            }
        }
        bins.sort_by_key(|&(i, _)| i);
        BiasTable {
            no_temperature: heavier(self.no_temperature, learned.no_temperature),
            bins: bins.into_iter().map(|(_, node)| node).collect(),
            ..self.clone()
        }
    }

    /// Puts this table (its layout and nodes) into `calibration`, keeping its scale and
    /// its rest-detection parameters. Errors name the field; nothing changes on error.
    pub fn apply_to(&self, calibration: &mut GyroCalibration) -> Result<(), Error> {
        let layout = GyroCalibrationParams {
            temperature_min_c: self.temperature_min_c,
            bin_width_c: self.bin_width_c,
            bin_count: self.bin_count,
            ..calibration.params().clone()
        };
        let mut table = GyroCalibration::new(layout).map_err(|error| match error {
            Error::InvalidParameter { reason, .. } => invalid("gyro.bias_table", reason),
            other => other,
        })?;
        table.set_scale(calibration.scale())?;
        let mut nodes = Vec::with_capacity(self.bins.len());
        for node in &self.bins {
            let Some(temperature_c) = node.temperature_c else {
                return Err(invalid("gyro.bias_table.bins.temperature_c", "is missing"));
            };
            require_finite("gyro.bias_table.bins.bias_rad_s", &node.bias_rad_s)?;
            nodes.push(BiasBin { temperature_c, bias: node.bias(), weight_s: node.weight_s });
        }
        table.set_bias_table(&nodes).map_err(|error| match error {
            Error::InvalidParameter { reason, .. } => invalid("gyro.bias_table.bins", reason),
            other => other,
        })?;
        if let Some(node) = &self.no_temperature {
            if node.temperature_c.is_some() {
                return Err(invalid("gyro.bias_table.no_temperature.temperature_c", "must be absent"));
            }
            table
                .set_no_temperature_bias(Some(BiasEstimate { bias: node.bias(), weight_s: node.weight_s }))
                .map_err(|error| match error {
                    Error::InvalidParameter { reason, .. } => invalid("gyro.bias_table.no_temperature", reason),
                    other => other,
                })?;
        }
        *calibration = table;
        Ok(())
    }
}

impl DeviceCalibration {
    /// An empty calibration (nothing known).
    pub fn new() -> Self {
        Self::default()
    }

    /// What a device's factory ships: the gyro scale `K` and the accelerometer offset
    /// (m/s²); not the magnetometer, which must be calibrated where it is used.
    pub fn factory(gyro_scale: &Matrix3<f64>, accel_offset_mps2: &Vector3<f64>) -> Self {
        Self {
            gyro: GyroSection { scale: Some(matrix_rows(gyro_scale)), bias_table: None },
            accel: Some(AccelSection { offset_mps2: (*accel_offset_mps2).into() }),
            ..Self::default()
        }
    }

    /// The gyro scale `K`, when given.
    pub fn gyro_scale(&self) -> Option<Matrix3<f64>> {
        self.gyro.scale.as_ref().map(matrix)
    }

    /// The accelerometer offset, m/s², when given.
    pub fn accel_offset_mps2(&self) -> Option<Vector3<f64>> {
        self.accel.as_ref().map(|accel| Vector3::from(accel.offset_mps2))
    }

    /// The magnetometer calibration, when given.
    pub fn mag_calibration(&self) -> Option<MagCalibration> {
        self.mag.as_ref().map(MagSection::calibration)
    }

    /// This calibration with `later` laid over it: each of `mag`, `gyro.scale`,
    /// `gyro.bias_table` and `accel` that `later` holds replaces this one's.
    pub fn merged(&self, later: &Self) -> Self {
        Self {
            format: FormatName,
            version: FormatVersion,
            mag: later.mag.clone().or_else(|| self.mag.clone()),
            gyro: GyroSection {
                scale: later.gyro.scale.or(self.gyro.scale),
                bias_table: later.gyro.bias_table.clone().or_else(|| self.gyro.bias_table.clone()),
            },
            accel: later.accel.clone().or_else(|| self.accel.clone()),
        }
    }

    /// What to save over this calibration (a saved file's; [`DeviceCalibration::new`] for
    /// none) after a session that `learned` the other one, never worse than either: the
    /// learned magnetometer section where it is the better fit
    /// ([`MagSection::is_better_than`]; any fit where none was saved), the bias tables
    /// merged per bin ([`BiasTable::merged_with`]), and this calibration's other sections
    /// (gyro scale, accelerometer offset) as they are — a session does not learn those.
    pub fn improved_by(&self, learned: &Self) -> Self {
        let mag = match (&self.mag, &learned.mag) {
            (None, learned) => learned.clone(),
            (Some(saved), Some(learned)) if learned.is_better_than(saved) => Some(learned.clone()),
            (saved, _) => saved.clone(),
        };
        let bias_table = match (&self.gyro.bias_table, &learned.gyro.bias_table) {
            (Some(saved), Some(learned)) => Some(saved.merged_with(learned)),
            (saved, learned) => saved.clone().or_else(|| learned.clone()),
        };
        Self { mag, gyro: GyroSection { bias_table, ..self.gyro.clone() }, ..self.clone() }
    }

    /// Checks every value; the error names the first bad field (`mag.soft_iron`,
    /// `gyro.scale`, `gyro.bias_table.bins`, `accel.offset_mps2`, …).
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(mag) = &self.mag {
            mag.validate()?;
        }
        let mut gyro = GyroCalibration::new(GyroCalibrationParams::default())?;
        if let Some(scale) = self.gyro_scale() {
            gyro.set_scale(scale).map_err(|error| match error {
                Error::InvalidParameter { reason, .. } => invalid("gyro.scale", reason),
                other => other,
            })?;
        }
        if let Some(table) = &self.gyro.bias_table {
            table.apply_to(&mut gyro)?;
        }
        if let Some(accel) = &self.accel {
            require_finite("accel.offset_mps2", &accel.offset_mps2)?;
            if Vector3::from(accel.offset_mps2).amax() > Params::default().accel_range_mps2 {
                return Err(invalid("accel.offset_mps2", "is outside the accelerometer's range (accel_range_mps2)"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> DeviceCalibration {
        DeviceCalibration {
            mag: Some(MagSection {
                hard_iron_ut: [10.0, -5.0, 20.0],
                soft_iron: [[1.02, 0.01, 0.0], [0.01, 0.98, 0.0], [0.0, 0.0, 1.0]],
                field_strength_ut: Some(48.0),
                fit: None,
            }),
            gyro: GyroSection {
                scale: Some([[1.01, 0.0, 0.0], [0.0, 0.99, 0.0], [0.0, 0.0, 1.0]]),
                bias_table: Some(BiasTable {
                    temperature_min_c: -10.0,
                    bin_width_c: 1.0,
                    bin_count: 64,
                    no_temperature: None,
                    bins: alloc::vec![BiasNode { temperature_c: Some(25.3), bias_rad_s: [0.001, 0.0, -0.002], weight_s: 4.0 }],
                }),
            },
            accel: Some(AccelSection { offset_mps2: [0.1, -0.2, 0.05] }),
            ..DeviceCalibration::default()
        }
    }

    fn field_of(calibration: &DeviceCalibration) -> &'static str {
        match calibration.validate() {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
    }

    #[test]
    fn a_plausible_calibration_is_valid_and_bad_values_name_their_field() {
        let good = example();
        assert_eq!(good.validate(), Ok(()));
        let mut bad = good.clone();
        bad.mag.as_mut().unwrap().soft_iron = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
        assert_eq!(field_of(&bad), "mag.soft_iron");
        bad.mag.as_mut().unwrap().soft_iron[2][2] = f64::NAN;
        assert_eq!(field_of(&bad), "mag.soft_iron");
        bad.mag.as_mut().unwrap().soft_iron = [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(field_of(&bad), "mag.soft_iron");
        bad.mag.as_mut().unwrap().soft_iron = [[1e-100, 0.0, 0.0], [0.0, 1e-100, 0.0], [0.0, 0.0, 1e-100]];
        assert_eq!(field_of(&bad), "mag.soft_iron");
        let mut bad = good.clone();
        bad.mag.as_mut().unwrap().hard_iron_ut[0] = 1e200;
        assert_eq!(field_of(&bad), "mag.hard_iron_ut");
        let mut bad = good.clone();
        bad.mag.as_mut().unwrap().field_strength_ut = Some(0.0);
        assert_eq!(field_of(&bad), "mag.field_strength_ut");
        let mut bad = good.clone();
        bad.gyro.scale = Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]);
        assert_eq!(field_of(&bad), "gyro.scale");
        let mut bad = good.clone();
        bad.gyro.bias_table.as_mut().unwrap().bins[0].bias_rad_s[1] = f64::INFINITY;
        assert_eq!(field_of(&bad), "gyro.bias_table.bins.bias_rad_s");
        let mut bad = good.clone();
        bad.gyro.bias_table.as_mut().unwrap().bins[0].bias_rad_s[1] = 10.0;
        assert_eq!(field_of(&bad), "gyro.bias_table.bins");
        let mut bad = good.clone();
        bad.gyro.scale = Some([[1e-100, 0.0, 0.0], [0.0, 1e-100, 0.0], [0.0, 0.0, 1e-100]]);
        assert_eq!(field_of(&bad), "gyro.scale");
        let mut bad = good.clone();
        bad.gyro.bias_table.as_mut().unwrap().bins[0].temperature_c = Some(500.0);
        assert_eq!(field_of(&bad), "gyro.bias_table.bins");
        let mut bad = good.clone();
        bad.gyro.bias_table.as_mut().unwrap().bin_count = 0;
        assert_eq!(field_of(&bad), "gyro.bias_table");
        let mut bad = good.clone();
        bad.accel = Some(AccelSection { offset_mps2: [1e3, 0.0, 0.0] });
        assert_eq!(field_of(&bad), "accel.offset_mps2");
    }

    #[test]
    fn later_sections_replace_earlier_ones() {
        let factory = DeviceCalibration {
            gyro: GyroSection { scale: Some([[1.1, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), bias_table: None },
            accel: Some(AccelSection { offset_mps2: [0.3, 0.0, 0.0] }),
            ..DeviceCalibration::default()
        };
        let user = DeviceCalibration { accel: None, gyro: GyroSection { scale: None, ..example().gyro }, ..example() };
        let merged = factory.merged(&user);
        assert_eq!(merged.gyro.scale, factory.gyro.scale);
        assert_eq!(merged.gyro.bias_table, user.gyro.bias_table);
        assert_eq!(merged.accel, factory.accel);
        assert_eq!(merged.mag, user.mag);
        assert_eq!(DeviceCalibration::new().merged(&factory), factory);
    }

    fn fitted(coverage: f64, rms_residual_ut: f64) -> MagSection {
        MagSection {
            fit: Some(MagFitQuality {
                method: MagFitMethod::InUse,
                rms_residual_ut,
                coverage,
                axis_ratio: 1.1,
                offset_uncertainty_ut: Some(0.5),
                point_count: 500,
            }),
            ..example().mag.unwrap()
        }
    }

    fn node(temperature_c: Option<f64>, weight_s: f64) -> BiasNode {
        BiasNode { temperature_c, bias_rad_s: [weight_s * 1e-4, 0.0, 0.0], weight_s }
    }

    fn table(no_temperature: Option<BiasNode>, bins: Vec<BiasNode>) -> BiasTable {
        BiasTable { no_temperature, bins, ..example().gyro.bias_table.unwrap() }
    }

    #[test]
    fn a_learned_mag_fit_replaces_the_saved_one_only_when_better() {
        const HALF_MARGIN: f64 = 0.5 * COVERAGE_MARGIN;
        let saved = fitted(0.6, 1.0);
        assert!(fitted(0.6 + 2.0 * COVERAGE_MARGIN, 5.0).is_better_than(&saved), "more coverage wins");
        assert!(!fitted(0.6 - 2.0 * COVERAGE_MARGIN, 0.1).is_better_than(&saved), "less coverage loses");
        assert!(fitted(0.6 + HALF_MARGIN, 0.9).is_better_than(&saved), "within the margin, lower residual wins");
        assert!(!fitted(0.6 - HALF_MARGIN, 1.1).is_better_than(&saved), "within the margin, higher residual loses");
        let unfitted = example().mag.unwrap();
        assert!(!fitted(1.0, 0.0).is_better_than(&unfitted), "a user's calibration without a fit is kept");
        assert!(!unfitted.is_better_than(&saved), "the section loaded at start is not a new fit");
    }

    #[test]
    fn bias_tables_merge_per_bin_keeping_the_heavier_node() {
        let saved = table(Some(node(None, 5.0)), alloc::vec![node(Some(20.2), 10.0), node(Some(30.5), 2.0)]);
        let learned = table(
            Some(node(None, 3.0)),
            alloc::vec![node(Some(20.7), 4.0), node(Some(25.1), 1.0), node(Some(30.4), 6.0)],
        );
        let merged = saved.merged_with(&learned);
        assert_eq!(merged.no_temperature, saved.no_temperature);
        assert_eq!(merged.bins, alloc::vec![saved.bins[0], learned.bins[1], learned.bins[2]]);
        assert_eq!(saved.merged_with(&saved), saved);
        let other_layout = BiasTable { bin_width_c: 2.0, ..learned.clone() };
        assert_eq!(saved.merged_with(&other_layout), other_layout, "another layout replaces the table");
        let merged_calibration = DeviceCalibration { gyro: GyroSection { bias_table: Some(merged), ..example().gyro }, ..example() };
        assert_eq!(merged_calibration.validate(), Ok(()));
    }

    #[test]
    fn a_session_improves_a_saved_calibration_and_never_worsens_it() {
        let saved = DeviceCalibration { mag: Some(fitted(0.8, 1.0)), ..example() };
        let learned = DeviceCalibration {
            mag: Some(fitted(0.5, 0.5)),
            gyro: GyroSection {
                scale: Some([[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
                bias_table: Some(table(None, alloc::vec![node(Some(25.6), 9.0)])),
            },
            accel: Some(AccelSection { offset_mps2: [0.0; 3] }),
            ..DeviceCalibration::default()
        };
        let improved = saved.improved_by(&learned);
        assert_eq!(improved.mag, saved.mag, "a worse fit is not saved");
        assert_eq!(improved.gyro.scale, saved.gyro.scale, "a session does not learn the scale");
        assert_eq!(improved.accel, saved.accel, "nor the accelerometer offset");
        assert_eq!(improved.gyro.bias_table.as_ref().unwrap().bins, learned.gyro.bias_table.as_ref().unwrap().bins);
        let better = DeviceCalibration { mag: Some(fitted(0.9, 2.0)), ..learned.clone() };
        assert_eq!(saved.improved_by(&better).mag, better.mag);
        assert_eq!(saved.improved_by(&saved), saved);
        // No file yet: what was learned of the magnetometer and the bias, nothing else.
        let first = DeviceCalibration::new().improved_by(&learned);
        assert_eq!(first, DeviceCalibration { mag: learned.mag.clone(), gyro: GyroSection { scale: None, ..learned.gyro.clone() }, ..DeviceCalibration::new() });
        assert_eq!(saved.improved_by(&DeviceCalibration::new()), saved);
    }

    #[test]
    fn fit_methods_are_written_by_their_one_name() {
        for &method in <MagFitMethod as Named>::ALL {
            let json = serde_json::to_string(&method).unwrap();
            assert_eq!(json, alloc::format!("\"{}\"", method.name()));
            assert_eq!(serde_json::from_str::<MagFitMethod>(&json).unwrap(), method);
        }
        assert!(serde_json::from_str::<MagFitMethod>("\"sphere\"").is_err());
        let points = [Vector3::new(1.0, 0.0, 0.0); 10];
        assert!(matches!(MagFitMethod::InUse.fit(&points), Err(Error::InvalidParameter { field: "method", .. })));
        assert!(MagFitMethod::Ellipsoid.fit(&points).is_err(), "degenerate readings are an error, not a fit");
    }

    #[test]
    fn bias_table_round_trips_through_the_gyro_calibration() {
        let table = example().gyro.bias_table.unwrap();
        let mut gyro = GyroCalibration::new(GyroCalibrationParams::default()).unwrap();
        table.apply_to(&mut gyro).unwrap();
        assert_eq!(BiasTable::of(&gyro), Some(table));
        assert_eq!(BiasTable::of(&GyroCalibration::new(GyroCalibrationParams::default()).unwrap()), None);
    }
}
