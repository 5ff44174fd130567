//! The tracker: the paper's pipeline (sec. III–VI) for one IMU stream.
//!
//! Per sample, in order:
//! 1. Δt from the timestamps; a sample with a non-finite time, a repeated time, or time
//!    going backwards is skipped (time going backwards re-synchronises the clock); a Δt
//!    above `max_dt_s` is a gap: nothing is integrated across it.
//! 2. Gyro: checked (finite, unsaturated), the bias table fed while at rest, and calibrated,
//!    `ω = K⁻¹(ω̃ − b(T))` (eq. 4, [`crate::gyro_calibration`]); a bad gyro reading is
//!    replaced by the previous rate and counted.
//! 3. Dead reckoning `q ← q ⊗ exp(φ)` (eq. 2, [`crate::gyro_integration`]).
//! 4. Tilt correction from the accelerometer (eq. 8–10, [`crate::tilt`]).
//! 5. Magnetometer: in-use calibration ([`crate::mag_calibration`]: magnitude-only fits and
//!    the orientation-aided fit, which uses the estimate without its yaw corrections,
//!    `rotation_about_up(−ψ) ⊗ q` with ψ the rotation yaw correction applied in total) and
//!    yaw correction against a learned reference field (eq. 11–12, [`crate::yaw`]).
//!
//! The estimate starts from the first usable accelerometer sample (level, heading 0 in the
//! start frame) and, when a magnetometer reading comes with it or shortly after, its
//! heading is aligned with magnetic north (+y). A magnetometer calibration is used for
//! heading only once it is *verified* (given; accepted; or, for the raw readings of a
//! magnetometer that needs none, one constant world field under the gyro's orientation —
//! the orientation-aided check, on the open window within seconds of turning and on each
//! closed window, which also withdraws an open window's verification it contradicts — or
//! of consistent magnitudes over kept readings that cover the sphere of directions well
//! (`mag_plausibility.min_verification_coverage`): over a small range a hard iron changes
//! the magnitudes only to second order, the heading to first) and *plausible*
//! ([`crate::mag_plausibility`]: the corrected magnitudes of recent readings agree); until
//! then the gyro alone carries the heading. The orientation-aided fit replaces only a
//! calibration that is not verified, and refines its own; a given calibration (a user
//! routine's file) is replaced, by it or by a magnitude-only fit, only once the gyro's
//! orientation shows the new one better by a margin ([`AidedMagCalibrator::beats`]), the
//! given one then kept as the previous below while refinements replace one another. An
//! accepted calibration never
//! turns the heading in one step: when the reference was made with a trusted calibration
//! (given, orientation-aided, or the raw readings shown consistent) it is kept and the
//! heading moves to what the new calibration says at the rate bound of yaw correction;
//! so is, when the new calibration's heading innovation against it is within
//! `yaw.max_kept_innovation_rad`, a confirmed reference or (for a magnitude-only fit) the
//! one the raw magnetometer made at the start; otherwise it is made anew — for an orientation-aided fit from the world field at the
//! start of the fit's first window (the gyro's drift since then is undone), else from the
//! estimate of the moment — so the heading the user has is held. A reference an
//! orientation-aided fit made is made again from the first-window field of the better fit
//! that replaces it (`yaw.remake_reference_on_refit`; [`crate::yaw`], "Re-made with a better
//! fit").
//!
//! The calibration an accepted one replaced is kept when it was known good (verified, or
//! it corrected the heading while verified, or the new one keeps the reference it made),
//! unless the new one is a refit of the collection whose fit it replaced: that refit knows
//! no other field, and the one kept stays the one from before that collection.
//! On each reading fed to the calibrator both are
//! tested against the reference field (its magnitude and dip): the time `Δt` of a reading
//! that only the previous one explains adds to the evidence `E`, one that only the current
//! one explains takes from it, `E ← max(0, E ± Δt)`; at `E ≥ mag_calibration_revert_s` (s)
//! the two swap. A magnet attached to the head is a hard iron that moves with it: the
//! in-use fit may learn it, and once it is taken off again the calibration before it is
//! right again and is put back within seconds, the reference kept; the in-use calibrator's
//! kept points (the magnet's) are then discarded, so that its next fit is of readings
//! taken after the swap.
//!
//! `update` never fails and never returns NaN: bad sensors are skipped and counted.

use crate::error::require_positive;
use crate::frames::{rotation_about_up, UP};
use crate::gyro_calibration::{GyroCalibration, GyroCalibrationParams};
use crate::gyro_integration::{self, IntegrationMethod};
use crate::kinematics::{PositionEstimator, PositionMethod, PositionParams};
use crate::mag_calibration::{AidedMagCalibrationParams, AidedMagCalibrator, AutoMagCalibrationParams, AutoMagCalibrator, MagCalibration};
use crate::prediction::{Prediction, PredictionMethod, PredictionParams, Predictor};
use crate::sample::{is_finite3, is_within3, Sample};
use crate::tilt::{self, TiltGates, TiltParams, TiltState, TiltVerdict};
use crate::mag_delay::{MagDelayParams, MagDelayState};
use crate::mag_plausibility::{self, MagPlausibility, MagPlausibilityParams};
use crate::motion_bias::{Evidence, MotionBiasParams, MotionBiasState};
use crate::yaw::{self, YawParams, YawState, YawVerdict};
use crate::{math, Error};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// Every parameter of the tracker, in SI units. `Params::default()` is the tuned default.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// How the gyro is integrated. Default [`IntegrationMethod::Euler`] (see
    /// [`crate::gyro_integration`] for why).
    pub integration: IntegrationMethod,
    /// Correct tilt from the accelerometer (sec. V). Default true.
    pub tilt_correction: bool,
    /// Correct yaw from the magnetometer (sec. VI); without magnetometer readings this does
    /// nothing (6D operation). Default true.
    pub yaw_correction: bool,
    /// Learn the gyro bias while at rest (sec. III). Default true.
    pub learn_gyro_bias: bool,
    /// The gyro bias estimated during motion from the tilt corrections
    /// ([`crate::motion_bias`]; beyond the paper). Yaw corrections do not feed it: that
    /// measured worse (9D total 3.32° against 2.52°).
    pub motion_bias: MotionBiasParams,
    /// Calibrate the magnetometer automatically during use (sec. VI). Default true.
    pub auto_mag_calibration: bool,
    /// Tilt correction parameters.
    pub tilt: TiltParams,
    /// Yaw correction parameters.
    pub yaw: YawParams,
    /// Gyro calibration: rest detection and bias learning.
    pub gyro_calibration: GyroCalibrationParams,
    /// The factory accelerometer offset, m/s², sensor frame, subtracted from every reading
    /// (an offset of 50 mg tilts the estimate by 2.9°). Default zero.
    #[serde(with = "crate::serde_forms::vector3")]
    pub accel_offset_mps2: Vector3<f64>,
    /// The factory scale and cross-axis matrix `K` of `ω̃ = K ω + b` (eq. 4); identity when
    /// `None`. Default `None`.
    #[serde(with = "crate::serde_forms::option_matrix3")]
    pub gyro_scale: Option<nalgebra::Matrix3<f64>>,
    /// In-use magnetometer calibration.
    pub mag_calibration: AutoMagCalibrationParams,
    /// In-use magnetometer calibration aided by the gyro's orientation (hard and soft iron
    /// from a seated user's motion; [`crate::mag_calibration::orientation_aided`]).
    pub aided_mag_calibration: AidedMagCalibrationParams,
    /// Predictive tracking (sec. VII).
    pub prediction: PredictionParams,
    /// How head position is estimated (sec. VIII), or `None` for no position. Default `None`.
    pub position: Option<PositionMethod>,
    /// Geometry and limits of the position models.
    pub position_model: PositionParams,
    /// A magnetometer calibration known in advance (e.g. loaded from a file); identity when
    /// `None`. Default `None`.
    #[serde(with = "crate::serde_forms::option_mag_calibration")]
    pub initial_mag_calibration: Option<MagCalibration>,
    /// A Δt above this is a gap in the stream: nothing is integrated across it, s.
    /// Default 0.1.
    pub max_dt_s: f64,
    /// A gyro component at or beyond this magnitude is saturated, rad/s. Default 34.9
    /// (2000 °/s).
    pub gyro_range_rad_s: f64,
    /// An accelerometer component at or beyond this magnitude is saturated, m/s².
    /// Default 156.9 (16 g).
    pub accel_range_mps2: f64,
    /// A magnetometer component at or beyond this magnitude is saturated, µT. Default 4900.
    pub mag_range_ut: f64,
    /// The in-use magnetometer calibration is fed at most one reading per this interval, s:
    /// neighbouring readings at 220 Hz add cost, not information. Default 0.05.
    pub mag_calibration_interval_s: f64,
    /// The calibration a new one replaced, when it was known good, is put back once the
    /// readings it explains and the current one does not outweigh the converse by this
    /// much reading time, s (a magnet attached to the head and taken off again: the fit
    /// of the attached magnet is then wrong, the one before it right). Default 2.0.
    pub mag_calibration_revert_s: f64,
    /// The first magnetometer reading may arrive this long after the first sample and still
    /// set the initial heading, s. Default 0.5.
    pub heading_alignment_window_s: f64,
    /// How long a magnetometer reading lags the gyro reading that comes with it, learned in
    /// use ([`crate::mag_delay`]): the reading is compared with the orientation of that long
    /// ago, `q(t − d) = q(t) ⊗ exp(−ω d)`.
    pub mag_delay: MagDelayParams,
    /// When the magnetometer calibration in use is plausible enough for heading.
    pub mag_plausibility: MagPlausibilityParams,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            integration: IntegrationMethod::default(),
            tilt_correction: true,
            yaw_correction: true,
            learn_gyro_bias: true,
            motion_bias: MotionBiasParams::default(),
            auto_mag_calibration: true,
            tilt: TiltParams::default(),
            yaw: YawParams::default(),
            gyro_calibration: GyroCalibrationParams::default(),
            gyro_scale: None,
            accel_offset_mps2: Vector3::zeros(),
            mag_calibration: AutoMagCalibrationParams::default(),
            aided_mag_calibration: AidedMagCalibrationParams::default(),
            prediction: PredictionParams::default(),
            position: None,
            position_model: PositionParams::default(),
            initial_mag_calibration: None,
            max_dt_s: 0.1,
            gyro_range_rad_s: 2000.0 * (core::f64::consts::PI / 180.0),
            accel_range_mps2: 16.0 * crate::STANDARD_GRAVITY,
            mag_range_ut: 4900.0,
            heading_alignment_window_s: 0.5,
            mag_delay: MagDelayParams::default(),
            mag_calibration_interval_s: 0.05,
            mag_calibration_revert_s: 2.0,
            mag_plausibility: MagPlausibilityParams::default(),
        }
    }
}

impl Params {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        self.tilt.validate()?;
        self.yaw.validate()?;
        self.gyro_calibration.validate()?;
        if let Some(scale) = self.gyro_scale {
            GyroCalibration::new(self.gyro_calibration.clone())?.set_scale(scale).map_err(|error| match error {
                Error::InvalidParameter { reason, .. } => Error::InvalidParameter { field: "gyro_scale", reason },
                other => other,
            })?;
        }
        self.mag_calibration.validate()?;
        self.aided_mag_calibration.validate()?;
        self.prediction.validate()?;
        self.position_model.validate()?;
        if let Some(calibration) = &self.initial_mag_calibration {
            if !calibration.is_plausible(self.mag_range_ut) {
                return Err(Error::InvalidParameter {
                    field: "initial_mag_calibration",
                    reason: "must be finite, its offset within mag_range_ut, its soft-iron matrix invertible with \
                             gains within MAX_SOFT_IRON_GAIN",
                });
            }
        }
        self.motion_bias.validate()?;
        if !(is_finite3(&self.accel_offset_mps2) && self.accel_offset_mps2.amax() <= self.accel_range_mps2) {
            // An offset beyond the accelerometer's range is not an offset of that accelerometer.
            return Err(Error::InvalidParameter { field: "accel_offset_mps2", reason: "must be finite and within accel_range_mps2" });
        }
        require_positive("max_dt_s", self.max_dt_s)?;
        require_positive("gyro_range_rad_s", self.gyro_range_rad_s)?;
        require_positive("accel_range_mps2", self.accel_range_mps2)?;
        require_positive("mag_range_ut", self.mag_range_ut)?;
        crate::error::require_non_negative("mag_calibration_interval_s", self.mag_calibration_interval_s)?;
        require_positive("mag_calibration_revert_s", self.mag_calibration_revert_s)?;
        crate::error::require_non_negative("heading_alignment_window_s", self.heading_alignment_window_s)?;
        self.mag_delay.validate()?;
        self.mag_plausibility.validate()
    }
}

/// Running counts of what the tracker skipped or rejected, since the last reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counts {
    /// Samples seen.
    pub samples: u64,
    /// Whole samples skipped: non-finite, repeated or backwards time.
    pub skipped_samples: u64,
    /// Gaps: Δt above `max_dt_s`, nothing integrated across them.
    pub gaps: u64,
    /// Gyro readings not used (non-finite or saturated).
    pub gyro_rejected: u64,
    /// Accelerometer readings not used (bad values, or gated by tilt correction).
    pub accel_rejected: u64,
    /// Magnetometer readings not used (bad values, disturbed, weak).
    pub mag_rejected: u64,
    /// Magnetometer calibrations accepted.
    pub mag_calibrations: u64,
}

/// What happened to one sample; returned by value with each output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// The whole sample was skipped (bad timestamp) and the estimate is unchanged.
    pub sample_skipped: bool,
    /// The gyro reading was not used (bad or saturated).
    pub gyro_rejected: bool,
    /// The accelerometer reading was not used for tilt correction.
    pub accel_rejected: bool,
    /// This sample's magnetometer reading was not used for yaw correction.
    pub mag_rejected: bool,
    /// The device is at rest (gyro bias being learned).
    pub at_rest: bool,
    /// Current tilt error φ seen by tilt correction, rad.
    pub tilt_error_rad: f64,
    /// Current yaw error ε seen by yaw correction, rad.
    pub yaw_error_rad: f64,
    /// Magnetometer reference fields held (0 or 1).
    pub mag_reference_count: usize,
    // The running counts since the last reset are the state's (`Tracker::state().counts`):
    // copied into every output they cost 9 instructions an update (docs/speed.md).
}

/// One output of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The head's orientation, `world_from_sensor` (recentred world, see
    /// [`Tracker::recenter`]).
    pub world_from_sensor: UnitQuaternion<f64>,
    /// Calibrated angular velocity in the sensor frame, rad/s (the rate dead reckoning
    /// integrated; in the (recentred) world frame: [`Output::angular_velocity_world`]).
    pub angular_velocity_sensor: Vector3<f64>,
    /// Head position (eyes' midpoint relative to the neutral pose), m, in the (recentred)
    /// world frame; `None` when no position model is enabled.
    pub position: Option<Vector3<f64>>,
    /// What happened to this sample.
    pub diagnostics: Diagnostics,
}

impl Output {
    /// Calibrated angular velocity in the (recentred) world frame, rad/s: `q ω` with `q` =
    /// [`Output::world_from_sensor`]. Rotated when read, not at every update (35
    /// instructions an update that a caller reading only the orientation does not pay,
    /// docs/speed.md); the same bits as [`Tracker::angular_velocity_world`] after that update.
    #[inline]
    pub fn angular_velocity_world(&self) -> Vector3<f64> {
        self.world_from_sensor * self.angular_velocity_sensor
    }
}

/// Everything the tracker remembers: can be read, stored, set back and reset.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    /// The estimate `world_from_sensor` in the tracker's own world frame (ENU; +y magnetic
    /// north once aligned). `None` until the first usable accelerometer sample.
    pub world_from_sensor: Option<UnitQuaternion<f64>>,
    /// Time of the last sample used, s.
    pub last_t_s: Option<f64>,
    /// Calibrated sensor-frame rate of the last sample, rad/s.
    pub rate: Vector3<f64>,
    /// Gyro bias estimated during motion from the corrections (its `bias`, rad/s, sensor
    /// frame, is subtracted after the calibration of `gyro_calibration`).
    pub motion_bias: MotionBiasState,
    /// Time since the estimate was initialised, s.
    pub elapsed_s: f64,
    /// Whether the heading has been aligned with the magnetic field.
    pub heading_aligned: bool,
    /// The magnetometer's delay behind the gyro, as learned so far.
    pub mag_delay: MagDelayState,
    /// Whether the magnetometer calibration in use is plausible for heading.
    pub mag_plausibility: MagPlausibility,
    /// Whether the calibration in use is known good: given, accepted, or (the identity of
    /// a magnetometer that needs none) shown consistent with the gyro's orientation by the
    /// orientation-aided calibrator ([`AidedMagCalibrator::agrees_with`]).
    pub mag_verified: bool,
    /// Whether a window of the orientation-aided calibrator confirmed the calibration in use.
    pub mag_confirmed: bool,
    /// Tilt correction's state.
    pub tilt: TiltState,
    /// Yaw correction's state (the reference field).
    pub yaw: YawState,
    /// Gyro calibration (factory model and learned bias table).
    pub gyro_calibration: GyroCalibration,
    /// Magnetometer calibration in use.
    pub mag_calibration: MagCalibration,
    /// Whether `mag_calibration` came from a fit or the parameters (not the identity).
    pub mag_calibrated: bool,
    /// The calibration in use before the last one was accepted, when it was known good
    /// (verified, or it corrected the heading while verified), and whether it came from a
    /// fit or the parameters.
    pub previous_mag_calibration: Option<(MagCalibration, bool)>,
    /// The in-use calibrator's [`AutoMagCalibrator::restarts`] when it published the
    /// calibration in use; `None` when that is not its fit. A later fit with the same count
    /// refines one collection: it does not displace `previous_mag_calibration`.
    pub mag_fit_collection: Option<u64>,
    /// Reading time (s, fed to the calibrator) in which the previous calibration fitted
    /// the reference field and the current one did not, less the converse, at least 0.
    pub previous_mag_evidence_s: f64,
    /// The in-use magnetometer calibrator.
    pub mag_calibrator: AutoMagCalibrator,
    /// Time since the calibrator was last fed a reading, s.
    pub since_mag_calibration_s: f64,
    /// The last reading fed to the calibrator, µT, and its delay rotation (`q(t − d) =
    /// q(t) ⊗ rotation`): a publication its steps conclude after the reading is judged
    /// with them.
    pub mag_calibration_feed: (Vector3<f64>, UnitQuaternion<f64>),
    /// The orientation-aided calibrator.
    pub aided_mag_calibrator: AidedMagCalibrator,
    /// Whether the calibration in use came from the orientation-aided calibrator (the
    /// magnitude-only fits then no longer replace it).
    pub aided_mag_in_use: bool,
    /// The heading of the reference an orientation-aided fit made (or made again) from its
    /// first window, rad; +∞ when none. While the reference still has it (the same
    /// reference: one anchored from readings since has another), a better fit makes it
    /// again (`yaw.remake_reference_on_refit`). (A heading here, not a flag in
    /// [`YawState`]: that one grew the state and cost 3 instructions a sample.)
    pub fit_reference_heading_rad: f64,
    /// The orientation-aided calibrator's [`AidedMagCalibrator::restarts`] when that
    /// reference was made: a restart drops the first window, so a fit after it does not
    /// see the window the reference came from, and does not make it again.
    pub fit_reference_restarts: u64,
    /// The rotation about up that yaw correction and heading alignment applied in total,
    /// rad, wrapped: `rotation_about_up(−ψ) ⊗ q` is the estimate of the gyro and tilt
    /// correction alone, which the orientation-aided calibrator uses.
    pub yaw_applied_rad: f64,
    /// Recent rates for prediction.
    pub predictor: Predictor,
    /// Head position model, when enabled.
    pub position: Option<PositionEstimator>,
    /// Output frame rotation set by [`Tracker::recenter`]: `output_from_world`.
    pub output_from_world: UnitQuaternion<f64>,
    /// Running counts.
    pub counts: Counts,
}

/// The head tracker. See the module documentation for the pipeline.
#[derive(Debug, Clone)]
pub struct Tracker {
    params: Params,
    state: State,
    /// Whether recent rates are kept for [`Tracker::predict`] (see
    /// [`Tracker::set_prediction_history`]).
    prediction_history: bool,
    /// Whether `state.output_from_world` is other than the identity (kept with it: the
    /// per-update test of its four components measured 19 instructions).
    recentred: bool,
    /// Tilt correction's gates, derived from `params.tilt` (kept with it).
    tilt_gates: TiltGates,
}

impl Tracker {
    /// A tracker with validated parameters.
    pub fn new(params: Params) -> Result<Self, Error> {
        params.validate()?;
        let state = Self::initial_state(&params)?;
        let tilt_gates = TiltGates::of(&params.tilt);
        Ok(Self { params, state, prediction_history: true, recentred: false, tilt_gates })
    }

    fn initial_state(params: &Params) -> Result<State, Error> {
        let mag_calibration = params.initial_mag_calibration.unwrap_or_else(MagCalibration::identity);
        let mut gyro_calibration = GyroCalibration::new(params.gyro_calibration.clone())?;
        if let Some(scale) = params.gyro_scale {
            gyro_calibration.set_scale(scale)?;
        }
        Ok(State {
            world_from_sensor: None,
            last_t_s: None,
            rate: Vector3::zeros(),
            motion_bias: MotionBiasState::new(&params.motion_bias),
            elapsed_s: 0.0,
            heading_aligned: false,
            mag_delay: MagDelayState::new(&params.mag_delay),
            mag_plausibility: MagPlausibility::default(),
            mag_verified: params.initial_mag_calibration.is_some(),
            mag_confirmed: false,
            tilt: TiltState::default(),
            yaw: YawState::default(),
            gyro_calibration,
            mag_calibration,
            mag_calibrated: params.initial_mag_calibration.is_some(),
            previous_mag_calibration: None,
            mag_fit_collection: None,
            previous_mag_evidence_s: 0.0,
            mag_calibrator: AutoMagCalibrator::new(params.mag_calibration.clone())?,
            since_mag_calibration_s: f64::INFINITY,
            mag_calibration_feed: (Vector3::zeros(), UnitQuaternion::identity()),
            aided_mag_calibrator: AidedMagCalibrator::new(params.aided_mag_calibration)?,
            aided_mag_in_use: false,
            fit_reference_heading_rad: f64::INFINITY,
            fit_reference_restarts: 0,
            yaw_applied_rad: 0.0,
            predictor: Predictor::for_integration(params.prediction, params.integration)?,
            position: match params.position {
                Some(method) => Some(PositionEstimator::new(method, params.position_model)?),
                None => None,
            },
            output_from_world: UnitQuaternion::identity(),
            counts: Counts::default(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// Replaces the state (e.g. one saved earlier).
    pub fn set_state(&mut self, state: State) {
        self.state = state;
        self.output_frame_changed();
    }

    /// Keeps `recentred` with `state.output_from_world`, after every change of it.
    fn output_frame_changed(&mut self) {
        self.recentred = !is_identity(&self.state.output_from_world);
    }

    /// The device calibration in use, to save: the gyro scale and the bias table learned so
    /// far, the accelerometer offset, and the magnetometer calibration when one was loaded
    /// or accepted in use (with its fit's quality when the in-use calibrator made it).
    #[cfg(feature = "alloc")]
    pub fn calibration(&self) -> crate::device_calibration::DeviceCalibration {
        use crate::device_calibration::{BiasTable, DeviceCalibration, MagFitMethod, MagSection};
        let state = &self.state;
        let mag = state.mag_calibrated.then(|| match state.mag_calibrator.current_fit() {
            Some(fit) if fit.calibration == state.mag_calibration => MagSection::from_fit(fit, MagFitMethod::InUse),
            _ => MagSection::from_calibration(&state.mag_calibration, state.mag_calibrator.current_field_strength_ut()),
        });
        let mut calibration = DeviceCalibration::factory(&state.gyro_calibration.scale(), &self.params.accel_offset_mps2);
        calibration.gyro.bias_table = BiasTable::of(&state.gyro_calibration);
        calibration.mag = mag;
        calibration
    }

    /// Loads a device calibration (validated first; on error nothing changes and the error
    /// names the field). Each section it holds replaces the tracker's: the gyro scale and
    /// accelerometer offset become parameters (kept by [`Tracker::reset`]); the bias table
    /// replaces the learned one (learning continues from it); the magnetometer calibration
    /// is used from the next reading, with a new reference field, and seeds the in-use
    /// calibrator, which then publishes only a better fit; as a given calibration it is
    /// replaced only by a fit the gyro's orientation shows better by a margin.
    #[cfg(feature = "alloc")]
    pub fn set_calibration(&mut self, calibration: &crate::device_calibration::DeviceCalibration) -> Result<(), Error> {
        calibration.validate()?;
        let mut params = self.params.clone();
        let mut state = self.state.clone();
        if let Some(scale) = calibration.gyro_scale() {
            params.gyro_scale = Some(scale);
            state.gyro_calibration.set_scale(scale)?;
        }
        if let Some(offset) = calibration.accel_offset_mps2() {
            params.accel_offset_mps2 = offset;
        }
        if let Some(table) = &calibration.gyro.bias_table {
            table.apply_to(&mut state.gyro_calibration)?;
        }
        if let Some(mag) = calibration.mag_calibration() {
            params.initial_mag_calibration = Some(mag);
            state.mag_calibration = mag;
            state.mag_calibrated = true;
            state.previous_mag_calibration = None;
            state.mag_fit_collection = None;
            // A given calibration: in-use fits replace it only by the refinement margin.
            state.aided_mag_in_use = false;
            // Never a step: the reference field is made anew with the heading of the moment
            // (before the first sample, the heading alignment then points it north).
            state.yaw.invalidate_reference();
            state.mag_plausibility.evaluate(&params.mag_plausibility, &mag);
            if let Some(field_strength_ut) = calibration.mag.as_ref().and_then(|m| m.field_strength_ut) {
                state.mag_calibrator.set_current(mag, field_strength_ut)?;
            }
        }
        // The tracker's own sensor ranges bound the offsets; errors name the file's fields.
        params.validate().map_err(|error| match error {
            Error::InvalidParameter { field, reason } => Error::InvalidParameter {
                field: match field {
                    "initial_mag_calibration" => "mag",
                    "accel_offset_mps2" => "accel.offset_mps2",
                    "gyro_scale" => "gyro.scale",
                    other => other,
                },
                reason,
            },
            other => other,
        })?;
        self.params = params;
        self.tilt_gates = TiltGates::of(&self.params.tilt);
        self.state = state;
        self.output_frame_changed();
        Ok(())
    }

    /// Back to the state of a new tracker, forgetting everything learned.
    pub fn reset(&mut self) {
        // Parameters were validated at construction, so this cannot fail.
        if let Ok(state) = Self::initial_state(&self.params) {
            self.state = state;
            self.output_frame_changed();
        }
    }

    /// Forgets the orientation but keeps what was learned (gyro bias table, magnetometer
    /// calibration): the next sample initialises the estimate again.
    pub fn reset_orientation(&mut self) {
        let s = &mut self.state;
        s.world_from_sensor = None;
        s.last_t_s = None;
        s.rate = Vector3::zeros();
        s.motion_bias = MotionBiasState::new(&self.params.motion_bias);
        s.elapsed_s = 0.0;
        s.heading_aligned = false;
        s.tilt = TiltState::default();
        s.yaw.invalidate_reference();
        s.yaw_applied_rad = 0.0;
        s.aided_mag_calibrator.drop_window();
        s.predictor.reset();
        if let Some(position) = s.position.as_mut() {
            position.reset();
        }
        s.output_from_world = UnitQuaternion::identity();
        self.recentred = false;
    }

    /// Makes the sensor's current forward direction (+y of the sensor, projected on the
    /// horizontal) the output's forward (+y) from now on; up stays up. Affects only the
    /// output, not the estimation (magnetic references stay valid).
    pub fn recenter(&mut self) {
        if let Some(q) = self.state.world_from_sensor {
            let forward = q * Vector3::y();
            let heading = if forward.x.abs() + forward.y.abs() > 1e-6 {
                math::atan2(-forward.x, forward.y)
            } else {
                // Looking straight up or down: use the sensor's up axis instead.
                let up = q * Vector3::z();
                math::atan2(-up.x, up.y)
            };
            self.state.output_from_world = rotation_about_up(-heading);
            self.output_frame_changed();
        }
    }

    /// Where the head will be `horizon_s` seconds after the last sample (sec. VII), in the
    /// output frame. A negative or non-finite horizon is an error; one above a second is
    /// allowed and flagged. Before the first sample the identity is predicted.
    pub fn predict(&self, horizon_s: f64) -> Result<Prediction, Error> {
        self.predict_with(self.params.prediction.method, horizon_s)
    }

    /// [`Tracker::predict`] with a given method instead of the configured one.
    pub fn predict_with(&self, method: PredictionMethod, horizon_s: f64) -> Result<Prediction, Error> {
        let q = self.state.world_from_sensor.unwrap_or_else(UnitQuaternion::identity);
        let mut prediction = self.state.predictor.predict_with(method, &q, horizon_s)?;
        prediction.world_from_sensor = self.state.output_from_world * prediction.world_from_sensor;
        Ok(prediction)
    }

    /// Whether the tracker keeps the recent rates prediction needs (default true). A batch
    /// that predicts nothing turns this off to save the predictor's per-sample cost; the
    /// orientation is the same either way, and without history [`Tracker::predict`]
    /// returns the current orientation.
    pub fn set_prediction_history(&mut self, keep: bool) {
        self.prediction_history = keep;
        if !keep {
            self.state.predictor.reset();
        }
    }

    /// The current orientation in the output frame, if initialised.
    pub fn orientation(&self) -> Option<UnitQuaternion<f64>> {
        self.state.world_from_sensor.map(|q| in_output_frame(&self.state, self.recentred, &q))
    }

    /// The calibrated angular velocity of the last sample in the output frame, rad/s (as in
    /// [`Output::angular_velocity_world`]; with the identity orientation before the first
    /// sample).
    pub fn angular_velocity_world(&self) -> Vector3<f64> {
        self.motion().1
    }

    /// The orientation and the angular velocity as [`Output`] has them (output frame; the
    /// identity orientation before the first sample), for a caller of
    /// [`Tracker::advance`] that reads both: one output-frame change instead of two.
    #[inline]
    pub fn motion(&self) -> (UnitQuaternion<f64>, Vector3<f64>) {
        output_motion(&self.state, self.recentred)
    }

    /// Processes one sample. Never fails; never returns NaN or a non-unit quaternion.
    pub fn update(&mut self, sample: &Sample) -> Output {
        let diagnostics = self.process(sample);
        Self::output(&self.state, self.recentred, diagnostics)
    }

    /// Processes one sample as [`Tracker::update`] does (the state afterwards is the same)
    /// without building its [`Output`]: for a caller that reads only [`Tracker::motion`]
    /// (or [`Tracker::orientation`], [`Tracker::angular_velocity_world`]) afterwards (a
    /// batch over many samples: [`Tracker::advance_each`]). `update` costs about 100
    /// instructions more (3155 against 3055 per 9D sample of BROAD, callgrind, when the
    /// Python batch called `advance`), of which the output-frame orientation and angular
    /// velocity that such a caller reads are about 60 (docs/speed.md).
    pub fn advance(&mut self, sample: &Sample) {
        let _ = self.process(sample);
    }

    /// Processes `samples` in order as [`Tracker::advance`] does, giving `each` the
    /// orientation and angular velocity of [`Tracker::motion`] after every sample: a batch
    /// that reads only those (the Python batch without diagnostics). The same states and
    /// outputs as the calls one by one, bit for bit; cheaper because the pipeline is
    /// compiled into the loop (no call, no sample copied into memory per sample) and the
    /// output frame, which only [`Tracker::recenter`] and the resets change, is tested once.
    #[inline]
    pub fn advance_each<I, F>(&mut self, samples: I, mut each: F)
    where
        I: IntoIterator<Item = Sample>,
        F: FnMut(&UnitQuaternion<f64>, &Vector3<f64>),
    {
        let recentred = self.recentred;
        for sample in samples {
            let _ = self.process(&sample);
            let q = self.state.world_from_sensor.unwrap_or_else(UnitQuaternion::identity);
            let q = if recentred { self.state.output_from_world * q } else { q };
            each(&q, &(q * self.state.rate));
        }
    }

    /// One sample through the pipeline; returns its diagnostics but for the fields
    /// [`Tracker::output`] fills from the state (`tilt_error_rad`, `yaw_error_rad`,
    /// `mag_reference_count`). Inlined into [`Tracker::update`], [`Tracker::advance`] and
    /// [`Tracker::advance_each`], so that the latter two drop the diagnostics' stores (none
    /// of them is passed to a call by reference, which would keep them in memory).
    #[inline(always)]
    fn process(&mut self, sample: &Sample) -> Diagnostics {
        let params = &self.params;
        let tilt_gates = &self.tilt_gates;
        // The sample's other fields are read in place (copying the whole sample measured
        // 20 instructions).
        let accel = sample.accel - params.accel_offset_mps2;
        let state = &mut self.state;
        state.counts.samples += 1;
        let mut diagnostics = Diagnostics {
            sample_skipped: false,
            gyro_rejected: false,
            accel_rejected: false,
            mag_rejected: false,
            at_rest: false,
            tilt_error_rad: 0.0,
            yaw_error_rad: 0.0,
            mag_reference_count: 0,
        };

        // 1. Time. The usual sample first: after the last one by at most `max_dt_s` (finite,
        // validated), which makes `t_s` finite without its own test.
        let usual_dt = match state.last_t_s {
            Some(last) => sample.t_s - last,
            None => f64::NAN,
        };
        let dt = if usual_dt > 0.0 && usual_dt <= params.max_dt_s {
            Some(usual_dt)
        } else {
            Self::unusual_dt(params, state, sample.t_s)
        };
        let Some(dt) = dt else {
            state.counts.skipped_samples += 1;
            diagnostics.sample_skipped = true;
            return diagnostics;
        };
        state.last_t_s = Some(sample.t_s);

        // 2. Gyro.
        let gyro_good = is_within3(&sample.gyro, params.gyro_range_rad_s);
        // Before the range test, not after it: tilt's norm gate then reuses it.
        let accel_norm_squared = accel.norm_squared();
        let accel_good = is_within3(&accel, params.accel_range_mps2) && accel_norm_squared > 1e-6;
        let temperature_c = sample.temperature_c.filter(|t| t.is_finite());
        let rate = if gyro_good {
            if params.learn_gyro_bias && accel_good && dt > 0.0 {
                diagnostics.at_rest =
                    state.gyro_calibration.observe_valid(&sample.gyro, &accel, temperature_c, dt);
            }
            state.gyro_calibration.correct_memoized(&sample.gyro, temperature_c) - state.motion_bias.applied_bias
        } else {
            state.counts.gyro_rejected += 1;
            diagnostics.gyro_rejected = true;
            state.rate
        };

        // Initialise from the first usable accelerometer sample.
        // The estimate is updated where it is kept (a copy of it went through memory, as the
        // tilt correction takes it by reference).
        let Some(q) = state.world_from_sensor.as_mut() else {
            state.rate = rate;
            if accel_good {
                state.world_from_sensor = Some(level_from_accel(&accel));
                state.tilt = TiltState::default();
            } else {
                state.counts.accel_rejected += 1;
                diagnostics.accel_rejected = true;
            }
            let mag_used = Self::magnetometer(params, state, sample.mag);
            diagnostics.mag_rejected = sample.mag.is_some() && !mag_used;
            // Counted as on the main path below.
            state.counts.mag_rejected += u64::from(diagnostics.mag_rejected);
            return diagnostics;
        };
        state.elapsed_s += dt;

        // 3. Dead reckoning (eq. 2); tilt correction's inertial frame turns with it (and is
        // the predictor's integrated rotation: the same steps, not integrated twice).
        let predict = gyro_good && self.prediction_history;
        // The previous rate is read from the state only here (not held in registers through
        // the gyro calibration), and the new one stored after it.
        if dt > 0.0 {
            let delta = gyro_integration::exp(&gyro_integration::rotation_vector(
                params.integration,
                &state.rate,
                &rate,
                dt,
            ));
            state.rate = rate;
            // Both renormalised once per tilt interval (below), not at every step.
            *q = gyro_integration::product(q, &delta);
            state.tilt.advance(&delta);
        } else {
            state.rate = rate;
        }

        // 4. Tilt correction (eq. 8–10).
        let mut tilt_correction = None;
        let mut tilt_ran = false;
        let mut renormalised = false;
        if accel_good {
            if params.tilt_correction && dt > 0.0 {
                let (verdict, corrected) = tilt::correct_gated(&params.tilt, tilt_gates, &mut state.tilt, q, &accel, dt);
                tilt_ran = true;
                // A correction renormalised the estimate; an interval that closed without
                // one (`G` renormalised by `TiltState::end_interval`) leaves it to below.
                renormalised = corrected || state.tilt.pending_s > 0.0;
                tilt_correction = corrected.then_some(Evidence::Correction {
                    world: state.tilt.last_correction_world,
                    over_s: state.tilt.last_correction_s,
                });
                if verdict != TiltVerdict::Used {
                    state.counts.accel_rejected += 1;
                    diagnostics.accel_rejected = true;
                }
            }
        } else {
            state.counts.accel_rejected += 1;
            diagnostics.accel_rejected = true;
        }
        // The dead reckoning's products are unit to a few ulp a step: renormalised once per
        // tilt interval (at its correction, else at its end), at every sample without tilt
        // correction.
        if !renormalised {
            *q = gyro_integration::renormalise(q);
        }
        if !tilt_ran {
            state.tilt.renormalise();
        }
        let q = *q;
        if dt > 0.0 {
            // While tilt averages from the start (its first τ), corrections remove the
            // initial error, not a drift.
            let evidence = if diagnostics.at_rest {
                Evidence::Rest { time_constant_s: params.gyro_calibration.bias_time_constant_s }
            } else if state.elapsed_s >= params.tilt.average_time_constant_s {
                tilt_correction.unwrap_or(Evidence::Nothing)
            } else {
                Evidence::Nothing
            };
            let stepped = state.motion_bias.update(
                &params.motion_bias,
                params.tilt.average_time_constant_s,
                &q,
                &rate,
                evidence,
                dt,
            );
            if stepped {
                // The estimate's vertical part unless the magnetometer holds the heading
                // and rest taught the bias here (motion_bias.rs, "The vertical part").
                let with_vertical = params.motion_bias.vertical_while_yaw_corrects
                    || !(state.yaw.corrects_heading(&params.yaw) && state.gyro_calibration.knows_bias(temperature_c));
                state.motion_bias.set_applied_bias(&q, with_vertical);
            }
        }
        if predict {
            // `G` integrates the estimate's dead-reckoning steps and no correction: the
            // predictor's realised rotations are its changes (`Predictor::observe_attitude`).
            state.predictor.observe_attitude(sample.t_s, &rate, &sample.gyro, &state.tilt.inertial_from_sensor);
        }

        // 5. Magnetometer (eq. 11–12).
        yaw::advance(&mut state.yaw, dt);
        state.since_mag_calibration_s += dt;
        if let Some(mag) = sample.mag {
            // Tested here, not in `magnetometer`: a 6D sample then makes no call (20
            // instructions).
            let mag_used = Self::magnetometer(params, state, Some(mag));
            diagnostics.mag_rejected = !mag_used;
            if diagnostics.mag_rejected {
                state.counts.mag_rejected += 1;
            }
        }
        // The in-use calibrator's attempts, one part an update (no update makes a whole
        // attempt: issue 11's bound, docs/speed.md); one concluded after its reading is
        // judged with that reading and its delay rotation, but this update's orientation
        // (one or two samples later: at most a few tenths of a degree against the 11° of
        // `yaw.max_kept_innovation_rad`). One that the next reading finishes (readings less
        // than three updates apart) is judged with that reading.
        if let Some(calibration) = state.mag_calibrator.step() {
            let (raw, mag_delay) = state.mag_calibration_feed;
            Self::in_use_calibration_published(params, state, calibration, &raw, &mag_delay);
        }

        // 6. Position (sec. VIII).
        if let (Some(position), Some(q)) = (state.position.as_mut(), state.world_from_sensor) {
            let accel = accel_good.then_some(&accel);
            position.update(&q, &(q * rate), accel, dt);
        }
        diagnostics
    }

    /// Δt of a sample that is not the usual one (see [`Tracker::process`]): `None` to skip it
    /// (a non-finite time, or not after the last one: time going backwards re-synchronises
    /// on it), `Some(0.0)` for the first sample and after a gap. Out of the per-sample path.
    #[cold]
    #[inline(never)]
    fn unusual_dt(params: &Params, state: &mut State, t_s: f64) -> Option<f64> {
        match (t_s.is_finite(), state.last_t_s) {
            (false, _) => None,
            (true, None) => Some(0.0),
            (true, Some(last)) => {
                let dt = t_s - last;
                if dt <= 0.0 {
                    if dt < 0.0 {
                        // Time went backwards (a clock reset): re-synchronise on this sample.
                        state.last_t_s = Some(t_s);
                    }
                    None
                } else if dt > params.max_dt_s {
                    state.counts.gaps += 1;
                    // Stillness cannot be judged across a gap.
                    state.gyro_calibration.reset_rest_detection();
                    Some(0.0)
                } else {
                    Some(dt)
                }
            }
        }
    }

    /// Calibration, heading alignment and yaw correction for this sample's magnetometer
    /// reading; returns whether the reading was used.
    fn magnetometer(params: &Params, state: &mut State, mag: Option<Vector3<f64>>) -> bool {
        let Some(raw) = mag else { return false };
        if !is_within3(&raw, params.mag_range_ut) || !params.yaw_correction {
            return false;
        }
        // The reading's sensor frame is that of the magnetometer's delay d ago (`crate::mag_delay`):
        // `q(t − d) = q(t) ⊗ mag_delay`.
        let mag_delay = gyro_integration::exp(&(-state.mag_delay.delay_s * state.rate));
        if params.auto_mag_calibration && state.since_mag_calibration_s >= params.mag_calibration_interval_s {
            let fed_interval_s = state.since_mag_calibration_s.min(params.yaw.max_mag_interval_s);
            state.since_mag_calibration_s = 0.0;
            Self::weigh_previous_mag_calibration(params, state, &raw, &mag_delay, fed_interval_s);
            state.mag_calibration_feed = (raw, mag_delay);
            if let Some(calibration) = state.mag_calibrator.observe(&raw) {
                Self::in_use_calibration_published(params, state, calibration, &raw, &mag_delay);
            }
            if !state.mag_verified {
                // A raw magnetometer that needs no calibration, shown so by its magnitudes
                // once the kept readings cover the sphere of directions well enough that an
                // uncorrected hard iron would spread them (over a cap it changes them only
                // to second order in the cap's size).
                state.mag_verified = mag_plausibility::verifies(
                    &params.mag_plausibility,
                    &state.mag_calibration,
                    state.mag_calibrator.points(),
                );
            }
            // During fast rotation the reading's time is not the orientation's to within the
            // magnetometer's sampling (1 ms at 8 rad/s turns a 50 µT field by 0.4 µT).
            let usable = state.elapsed_s >= params.tilt.average_time_constant_s
                && state.rate.norm() <= params.aided_mag_calibration.max_rate_rad_s;
            if let (true, true, Some(q)) = (params.aided_mag_calibration.enabled, usable, state.world_from_sensor) {
                let q = q * mag_delay;
                let windows = state.aided_mag_calibrator.window_counts();
                let published = state.aided_mag_calibrator.observe(&raw, &q, state.yaw_applied_rad, state.elapsed_s);
                // A window just closed: does the calibration in use agree with the gyro?
                let agrees = (state.aided_mag_calibrator.window_counts() != windows)
                    .then(|| state.aided_mag_calibrator.agrees_with(&state.mag_calibration))
                    .flatten();
                if agrees == Some(true) {
                    state.mag_verified = true;
                    state.mag_confirmed = true;
                } else if agrees == Some(false) && !state.mag_calibrated && !state.mag_confirmed {
                    // The raw magnetometer was verified by a part of a window only. (Once
                    // confirmed, a later disagreement is a disturbance — a magnet attached
                    // for a while — which the yaw correction's field test rejects.)
                    state.mag_verified = false;
                } else if !state.mag_verified
                    && state.aided_mag_calibrator.open_window_agrees_with(&state.mag_calibration) == Some(true)
                {
                    // A magnetometer that needs no calibration, shown so by the window
                    // still open: its readings are one world field under the gyro's
                    // orientation as soon as the head has turned enough to tell.
                    state.mag_verified = true;
                }
                // The orientation-aided fit replaces a calibration in use that is not known
                // good, and refines its own; a given one (a user routine's file: residual
                // soft iron, a hard iron changed since) once it beats it by a margin
                // (`AidedMagCalibrator::refinement_of`), the given one kept as the previous.
                let replaces = !state.mag_verified || state.aided_mag_in_use;
                let fit = match published {
                    Some(fit) if replaces => Some(fit),
                    _ if state.aided_mag_calibrator.window_counts() != windows
                        && Self::given_mag_calibration_in_use(params, state) =>
                    {
                        state.aided_mag_calibrator.refinement_of(&state.mag_calibration)
                    }
                    _ => None,
                };
                if let Some(fit) = fit {
                    let fresh_reference = !Self::adopt_mag_calibration(params, state, fit.calibration, true, &raw, &mag_delay);
                    let fit_reference = |state: &State| state.yaw.reference.map(|r| r.heading_rad);
                    if fresh_reference {
                        // The heading of the first kept window's start: the gyro's drift
                        // since then is undone (rate-bounded), not inherited.
                        state.yaw.set_reference(&params.yaw, &fit.first_field_world_ut, &fit.last_field_world_ut);
                        state.fit_reference_heading_rad = fit_reference(state).unwrap_or(f64::INFINITY);
                        state.fit_reference_restarts = state.aided_mag_calibrator.restarts();
                    } else if params.yaw.remake_reference_on_refit
                        && fit_reference(state) == Some(state.fit_reference_heading_rad)
                        && state.aided_mag_calibrator.restarts() == state.fit_reference_restarts
                        && state.yaw.remake_reference_heading(&params.yaw, &fit.first_field_world_ut)
                    {
                        // The reference an earlier fit's first window made carries that
                        // fit's error; the better fit sees the same window better (the
                        // same first window: no restart since).
                        state.fit_reference_heading_rad = fit_reference(state).unwrap_or(f64::INFINITY);
                    }
                    // Later magnitude-only fits must beat it (they are not applied anyway,
                    // but the calibrator's data-change test then judges against it).
                    let _ = state.mag_calibrator.set_current(fit.calibration, fit.field_strength_ut);
                }
            }
        }
        // Recent readings must agree, and the calibration must be known (`mag_verified`).
        // Until then only the start alignment uses the magnetometer: a raw magnetometer's
        // magnitudes can agree over the orientations of the first seconds (a hard iron
        // along the field changes them only to second order in the rotation) and its
        // heading still be tens of degrees off elsewhere (first order).
        let plausible =
            state.mag_plausibility.observe(&params.mag_plausibility, &state.mag_calibration, &raw) && state.mag_verified;
        let Some(q) = state.world_from_sensor else { return false };
        let mag = mag_delay * state.mag_calibration.correct(&raw);
        if !is_finite3(&mag) {
            return false;
        }
        // Align the heading with magnetic north at the start (averaged over yaw.anchor_s).
        if !state.heading_aligned && state.elapsed_s <= params.heading_alignment_window_s {
            state.heading_aligned = true;
            state.yaw.align_north();
        }
        let (corrected, verdict) = yaw::correct(&params.yaw, &mut state.yaw, &q, &mag, plausible);
        if verdict == YawVerdict::Pending {
            // Summed into the open correction interval: nothing changed yet; the reading
            // counts as the last judged one did.
            return matches!(state.yaw.last_verdict, Some(YawVerdict::Used | YawVerdict::Anchoring | YawVerdict::NewField));
        }
        if verdict == YawVerdict::Used && state.mag_verified {
            // A reference that corrected the heading with a verified calibration is confirmed.
            let interval = state.yaw.last_interval_s;
            state.yaw.reference_confirmed = true;
            state.mag_delay.observe(&params.mag_delay, &q, &mag, &state.rate, state.yaw.error_rad, interval);
        }
        state.world_from_sensor = Some(corrected);
        state.yaw_applied_rad = math::wrap_angle(state.yaw_applied_rad + state.yaw.last_correction_rad);
        matches!(verdict, YawVerdict::Used | YawVerdict::Anchoring | YawVerdict::NewField)
    }

    /// A calibration the in-use calibrator published (at the reading `raw`, fed with the
    /// delay rotation `mag_delay`): put in use unless a better one holds.
    fn in_use_calibration_published(
        params: &Params,
        state: &mut State,
        calibration: MagCalibration,
        raw: &Vector3<f64>,
        mag_delay: &UnitQuaternion<f64>,
    ) {
        // Once the orientation-aided fit is in use, magnitude-only fits (which
        // cannot see the soft iron over a seated user's range) do not replace it;
        // nor a given calibration, unless the gyro's orientation shows it better;
        // nor a raw magnetometer the windows confirmed, when they hold it against
        // the fit (`AidedMagCalibrator::holds_against`).
        let refines_given = || {
            !Self::given_mag_calibration_in_use(params, state)
                || state.aided_mag_calibrator.beats(&calibration, &state.mag_calibration) == Some(true)
        };
        let holds_raw = || {
            params.aided_mag_calibration.holds_confirmed_raw
                && state.mag_confirmed
                && !state.mag_calibrated
                && state.aided_mag_calibrator.holds_against(&state.mag_calibration, &calibration)
        };
        if !state.aided_mag_in_use && refines_given() && !holds_raw() {
            Self::adopt_mag_calibration(params, state, calibration, false, raw, mag_delay);
        }
    }

    /// Whether the calibration in use is the one given (`initial_mag_calibration`, or loaded
    /// by [`Tracker::set_calibration`]), not yet refined in use.
    fn given_mag_calibration_in_use(params: &Params, state: &State) -> bool {
        !state.aided_mag_in_use && params.initial_mag_calibration == Some(state.mag_calibration)
    }

    /// Weighs the previous calibration against the one in use on this reading `raw`: the
    /// evidence grows by `interval_s` when only the previous one's corrected reading fits
    /// the reference field (`yaw::YawState::fits_reference`), shrinks by it when only the
    /// current one's does (both or neither: no evidence), and once it reaches
    /// `mag_calibration_revert_s` the two swap places. A hard iron that changes and changes
    /// back (a magnet attached to the head, then taken off) thus gets its calibration back
    /// within seconds instead of waiting for a new fit; the reference field, heading and
    /// shape, stays (both calibrations are known good against it).
    fn weigh_previous_mag_calibration(
        params: &Params,
        state: &mut State,
        raw: &Vector3<f64>,
        mag_delay: &UnitQuaternion<f64>,
        interval_s: f64,
    ) {
        let (Some((previous, previous_calibrated)), Some(q)) = (state.previous_mag_calibration, state.world_from_sensor)
        else {
            return;
        };
        let q = q * mag_delay;
        let fits = |calibration: &MagCalibration| state.yaw.fits_reference(&params.yaw, &(q * calibration.correct(raw)));
        // The current calibration's test first: while it fits and there is no evidence for the
        // previous one, the evidence stays zero whatever the previous one's test says (the
        // usual case: one test instead of two). Both tests are `None` without an anchored
        // reference.
        let Some(current_fits) = fits(&state.mag_calibration) else { return };
        if current_fits && state.previous_mag_evidence_s <= 0.0 {
            return;
        }
        let evidence = match (fits(&previous), current_fits) {
            (Some(true), false) => interval_s,
            (Some(false), true) => -interval_s,
            _ => return,
        };
        state.previous_mag_evidence_s = (state.previous_mag_evidence_s + evidence).max(0.0);
        if state.previous_mag_evidence_s < params.mag_calibration_revert_s {
            return;
        }
        state.previous_mag_calibration = Some((state.mag_calibration, state.mag_calibrated));
        state.previous_mag_evidence_s = 0.0;
        state.mag_fit_collection = None;
        state.mag_calibration = previous;
        state.mag_calibrated = previous_calibrated;
        // The open correction interval's readings were corrected with the other one.
        state.yaw.drop_pending();
        state.mag_plausibility.evaluate(&params.mag_plausibility, &previous);
        // The orientation-aided calibrator's open window spans the change: it is no
        // judgement of either calibration (it would unverify a raw magnetometer).
        state.aided_mag_calibrator.drop_window();
        // Later magnitude-only fits are judged against the calibration put back, and made of
        // readings taken after the swap: the kept points are of the hard iron that went (a
        // fit of them published the magnet again 0.7 s after it was put back, BROAD 35 with
        // one sample dropped from the start; docs/method.md).
        if let Some(reference) = state.yaw.reference {
            let _ = state.mag_calibrator.restart_with(previous, reference.shape.magnitude_ut);
        }
    }

    /// Puts a newly accepted calibration in use. Never a step: a reference heading made with
    /// a calibration that was given, orientation-aided or shown consistent with the gyro's
    /// orientation, and is still plausible, is kept
    /// (the heading moves to what the new calibration says at the rate bound); one made
    /// with a raw magnetometer or a magnitude-only fit is made anew from the estimate of the
    /// moment, so the heading the user has is held (moving it to the new calibration's north
    /// would turn the view by up to the raw magnetometer's tens of degrees). Any reference
    /// is also kept when the new calibration's heading innovation against it, with this
    /// reading `raw`, is within `yaw.max_kept_innovation_rad`: re-made, it would keep the
    /// gyro's drift. That holds for a reference that corrected the heading with a verified
    /// calibration (confirmed) and, for a magnitude-only fit, for one the raw magnetometer
    /// made at the start and never verified (an orientation-aided fit makes a better one
    /// from its first window): requiring confirmation made the heading depend on whether the raw
    /// magnetometer's verification happened to come before the first fit (BROAD trial 36,
    /// 2.3° or 5.1° with one sample dropped from the start; docs/method.md).
    /// Returns whether the reference heading was kept.
    fn adopt_mag_calibration(
        params: &Params,
        state: &mut State,
        calibration: MagCalibration,
        aided: bool,
        raw: &Vector3<f64>,
        mag_delay: &UnitQuaternion<f64>,
    ) -> bool {
        // The new calibration's heading innovation against the reference, with this reading.
        let innovation = match (state.yaw.reference.as_mut(), state.world_from_sensor) {
            (Some(reference), Some(q)) => {
                let field_world = q * (mag_delay * calibration.correct(raw));
                is_finite3(&field_world).then(|| reference.heading_error(field_world.x, field_world.y).abs())
            }
            _ => None,
        };
        // An unconfirmed reference (the raw magnetometer's, at the start) too, unless the
        // fit is orientation-aided: that one makes a better reference from its first window.
        let consistent = (state.yaw.reference_confirmed || !aided)
            && innovation.is_some_and(|innovation| innovation <= params.yaw.max_kept_innovation_rad);
        // Trusted: given, orientation-aided, or the identity shown consistent with the gyro.
        let trusted = state.aided_mag_in_use
            || params.initial_mag_calibration.is_some()
            || (state.mag_verified && !state.mag_calibrated);
        // The calibration replaced stays at hand when it was known good (see
        // `weigh_previous_mag_calibration`): verified, or it corrected the heading while
        // verified (a raw magnetometer that a window with a magnet attached unverified), or
        // the new fit keeps the reference it made (the field the evidence is weighed
        // against is then its own). Without the last, whether the raw magnetometer came
        // back once a magnet fitted while attached was taken off hung on whether its
        // verification happened to come before the fit (BROAD 35: 1.15° or 2.00° by the
        // start's timing; docs/method.md).
        let known_good = state.mag_verified || state.yaw.reference_confirmed || consistent;
        // A given calibration (the user's) stays the one at hand once refined in use: the
        // refinements replace one another, and a refinement that learned a magnet attached
        // to the head for a while is then put back to what the user gave.
        let given_is_previous = state.aided_mag_in_use
            && state.previous_mag_calibration.is_some_and(|(previous, _)| Some(previous) == params.initial_mag_calibration);
        // A refit of the collection whose fit is in use knows what that fit knew, and no other
        // field: the calibration at hand stays the one from before that collection (with the
        // fit of a magnet attached replaced by a better fit of it, the raw magnetometer it
        // replaced was no longer at hand once the magnet came off: BROAD 35, docs/method.md).
        let refit = !aided && state.mag_fit_collection == Some(state.mag_calibrator.restarts());
        if !given_is_previous && !refit {
            state.previous_mag_calibration = known_good.then_some((state.mag_calibration, state.mag_calibrated));
        }
        state.mag_fit_collection = (!aided).then_some(state.mag_calibrator.restarts());
        state.previous_mag_evidence_s = 0.0;
        state.mag_calibration = calibration;
        state.mag_calibrated = true;
        state.mag_verified = true;
        state.aided_mag_in_use |= aided;
        state.counts.mag_calibrations += 1;
        let keep = (state.mag_plausibility.plausible && trusted) || consistent;
        if keep {
            state.yaw.relearn_field_shape();
        } else {
            state.yaw.invalidate_reference();
        }
        state.mag_plausibility.evaluate(&params.mag_plausibility, &state.mag_calibration);
        keep
    }

    fn output(state: &State, recentred: bool, mut diagnostics: Diagnostics) -> Output {
        diagnostics.tilt_error_rad = state.tilt.error_rad;
        // Set by yaw correction alone (`yaw::judge`), when it corrects.
        diagnostics.yaw_error_rad = state.yaw.error_rad;
        diagnostics.mag_reference_count = state.yaw.reference_count();
        // The world-frame angular velocity is rotated when read (`Output::angular_velocity_world`).
        let world_from_sensor =
            in_output_frame(state, recentred, &state.world_from_sensor.unwrap_or_else(UnitQuaternion::identity));
        Output {
            world_from_sensor,
            angular_velocity_sensor: state.rate,
            position: state.position.as_ref().map(|p| p.position_in(&state.output_from_world)),
            diagnostics,
        }
    }
}

/// The orientation (the identity before the first sample) and the calibrated angular
/// velocity of the last sample, in the output frame.
#[inline]
fn output_motion(state: &State, recentred: bool) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let q = in_output_frame(state, recentred, &state.world_from_sensor.unwrap_or_else(UnitQuaternion::identity));
    (q, q * state.rate)
}

/// `output_from_world ⊗ world_from_sensor`; without a recentring (the identity, as in every
/// batch) the orientation itself, which the product would give to rounding (the sign of a
/// zero), without its 28 flops. `recentred`: the tracker's `!is_identity(output_from_world)`,
/// kept with the state.
#[inline]
fn in_output_frame(state: &State, recentred: bool, world_from_sensor: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    if recentred {
        state.output_from_world * world_from_sensor
    } else {
        *world_from_sensor
    }
}

/// Whether `r` is the identity rotation (compared component by component: nalgebra's `==`
/// iterates, 22 instructions, not 8).
#[inline]
fn is_identity(r: &UnitQuaternion<f64>) -> bool {
    r.w == 1.0 && r.i == 0.0 && r.j == 0.0 && r.k == 0.0
}

/// The level orientation whose sensor-frame "up" is the accelerometer's direction, with
/// no rotation about the vertical (the shortest rotation from the reading to up).
pub fn level_from_accel(accel: &Vector3<f64>) -> UnitQuaternion<f64> {
    let up_in_sensor = accel.normalize();
    UnitQuaternion::rotation_between(&up_in_sensor, &UP).unwrap_or_else(|| {
        // Upside down: any half turn about a horizontal axis.
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), core::f64::consts::PI)
    })
}

/// The angle to turn the estimate about the vertical so that the world-frame field's
/// horizontal part points north (+y), rad; `None` when the field is too close to vertical.
pub fn heading_to_north(
    world_from_sensor: &UnitQuaternion<f64>,
    mag: &Vector3<f64>,
    min_horizontal_field_ut: f64,
) -> Option<f64> {
    let field_world = world_from_sensor * mag;
    let horizontal = math::sqrt(field_world.x * field_world.x + field_world.y * field_world.y);
    if horizontal < min_horizontal_field_ut.max(1e-9) {
        return None;
    }
    Some(core::f64::consts::FRAC_PI_2 - math::atan2(field_world.y, field_world.x))
}

/// The estimate turned about the vertical so that the world-frame field's horizontal part
/// points north (+y); `None` when the field is too close to vertical.
pub fn align_heading(
    world_from_sensor: &UnitQuaternion<f64>,
    mag: &Vector3<f64>,
    min_horizontal_field_ut: f64,
) -> Option<UnitQuaternion<f64>> {
    let turn = heading_to_north(world_from_sensor, mag, min_horizontal_field_ut)?;
    Some(UnitQuaternion::new_normalize((rotation_about_up(turn) * world_from_sensor).into_inner()))
}

/// The orientation from one accelerometer and one magnetometer reading (both sensor frame):
/// up from the accelerometer, north from the field's horizontal part. `None` when either
/// is unusable or they are parallel.
pub fn orientation_from_accel_mag(accel: &Vector3<f64>, mag: &Vector3<f64>) -> Option<UnitQuaternion<f64>> {
    let up = accel.try_normalize(1e-9)?;
    let east = mag.cross(&up).try_normalize(1e-9)?;
    let north = up.cross(&east);
    // Rows of world_from_sensor are the world axes written in the sensor frame.
    let matrix = nalgebra::Matrix3::from_rows(&[east.transpose(), north.transpose(), up.transpose()]);
    Some(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(matrix)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::STANDARD_GRAVITY;

    const ANGLE_TOLERANCE: f64 = 1e-9;

    #[test]
    fn level_from_accel_puts_the_reading_up() {
        let accel = Vector3::new(1.0, -2.0, 9.0);
        let q = level_from_accel(&accel);
        assert!((q * accel.normalize() - UP).norm() < ANGLE_TOLERANCE);
        let upside_down = level_from_accel(&Vector3::new(0.0, 0.0, -9.8));
        assert!((upside_down * Vector3::new(0.0, 0.0, -1.0) - UP).norm() < ANGLE_TOLERANCE);
    }

    #[test]
    fn accel_mag_orientation_recovers_a_known_pose() {
        let truth = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let field = Vector3::new(0.0, 20.0, -40.0);
        let accel = truth.inverse() * (UP * STANDARD_GRAVITY);
        let mag = truth.inverse() * field;
        let q = orientation_from_accel_mag(&accel, &mag).unwrap();
        assert!(q.angle_to(&truth) < ANGLE_TOLERANCE);
        let aligned = align_heading(&level_from_accel(&accel), &mag, 1.0).unwrap();
        assert!(aligned.angle_to(&truth) < ANGLE_TOLERANCE);
    }

    /// `advance_each` is `advance` then `motion` at every sample, bit for bit, in a
    /// recentred output frame too.
    #[test]
    fn advance_each_matches_advance_and_motion() {
        let samples: Vec<Sample> = (0..2000)
            .map(|i| {
                let t = i as f64 / 286.0;
                let gyro = Vector3::new(0.3 * (2.0 * t).sin(), -0.2, 0.5 * (0.7 * t).cos());
                let accel = Vector3::new(0.4 * t.sin(), 0.1, STANDARD_GRAVITY);
                let sample = Sample::new(t, gyro, accel);
                if i % 2 == 0 { sample.with_mag(Vector3::new(20.0, 5.0 * t.cos(), -40.0)) } else { sample }
            })
            .collect();
        for recentre in [false, true] {
            let mut one_by_one = Tracker::new(Params::default()).unwrap();
            for sample in &samples[..500] {
                one_by_one.advance(sample);
            }
            if recentre {
                one_by_one.recenter();
                assert!(!is_identity(&one_by_one.state().output_from_world));
            }
            let mut batch = one_by_one.clone();
            let expected: Vec<_> = samples[500..]
                .iter()
                .map(|sample| {
                    one_by_one.advance(sample);
                    one_by_one.motion()
                })
                .collect();
            let mut got = Vec::new();
            batch.advance_each(samples[500..].iter().copied(), |q, w| got.push((*q, *w)));
            assert_eq!(got, expected);
            assert_eq!(batch.state(), one_by_one.state());
        }
    }

    /// A reference made with the raw magnetometer, never verified (so never confirmed), is
    /// kept by the first calibration when the new calibration's heading innovation against
    /// it is within `yaw.max_kept_innovation_rad` (the heading then returns to it at the rate
    /// bound, undoing the gyro's drift since the start), and made anew beyond (a raw
    /// magnetometer tens of degrees off: the view is held). BROAD trial 36: whether the raw
    /// magnetometer's verification came 2 s before the first fit or not decided it, and the
    /// error went from 2.3° to 5.1° when one sample was dropped from the start.
    #[test]
    fn a_raw_reference_is_kept_by_a_calibration_that_agrees_with_it() {
        const RATE_HZ: f64 = 100.0;
        const DRIFT_RAD: f64 = 0.05;
        let raw = Vector3::new(0.0, 20.0, -40.0);
        let mut tracker = Tracker::new(Params::default()).unwrap();
        for i in 0..(3.0 * RATE_HZ) as usize {
            let sample = Sample::new(i as f64 / RATE_HZ, Vector3::zeros(), UP * STANDARD_GRAVITY);
            tracker.update(&sample.with_mag(raw));
        }
        let start = tracker.state().clone();
        assert!(start.yaw.reference.is_some() && !start.mag_verified && !start.yaw.reference_confirmed);
        let reference_heading = start.yaw.reference.unwrap().heading_rad;
        let adopt = |offset: Vector3<f64>| {
            let mut state = start.clone();
            // The gyro drifted about up while the raw magnetometer was not used.
            state.world_from_sensor = Some(rotation_about_up(DRIFT_RAD) * state.world_from_sensor.unwrap());
            let calibration = MagCalibration::from_offset(offset);
            let kept = Tracker::adopt_mag_calibration(
                tracker.params(), &mut state, calibration, false, &raw, &UnitQuaternion::identity(),
            );
            (kept, state.yaw.reference.map(|r| r.heading_rad))
        };
        // A 0.5 µT hard iron: the innovation is the drift, 3°.
        assert_eq!(adopt(Vector3::new(0.5, 0.0, 0.0)), (true, Some(reference_heading)));
        // An 8 µT one across a 20 µT horizontal field: 22° off the reference.
        let (kept, heading) = adopt(Vector3::new(-8.0, 0.0, 0.0));
        assert!(!kept && heading.is_none());
    }

    #[test]
    fn invalid_parameters_are_rejected_with_the_field_name() {
        let params = Params { max_dt_s: 0.0, ..Params::default() };
        let error = Tracker::new(params).unwrap_err();
        assert!(matches!(error, Error::InvalidParameter { field: "max_dt_s", .. }));
        assert!(format!("{error}").contains("max_dt_s"));
    }
}
