//! Magnetometer calibration aided by the orientation (beyond the paper's sec. VI): hard iron,
//! soft iron and misalignment fitted from readings *and the gyro's orientation*, so that a
//! seated user's motion (yaw ±90°, pitch ±40°) is enough for all of them.
//!
//! ## Why
//! The magnitude-only fits ([`super::fit_ellipsoid`], [`super::fit_sphere`]) see one number
//! per reading, `|S (m̃ − h)| = F`; over a cap of directions the ellipsoid's nine
//! parameters are not determined, and the sphere leaves the soft iron. Residual soft iron
//! of a few percent turns the measured heading by a few degrees depending on the
//! orientation — the heading wanders by as much. Over seconds the gyro knows the rotation
//! between readings far better than that, and a reading in the world frame gives three
//! equations instead of one: with the orientation, the soft iron is determined as soon as the
//! sensor-frame field directions span space, which yaw alone provides (the field has a dip).
//!
//! ## Model
//! Readings `m̃ₖ` (µT, sensor frame) at times `tₖ`, with `Rₖ` the estimate *without* the
//! yaw corrections (gyro and tilt only: it drifts about up, slowly, but follows no
//! magnetometer error). In a window `w` of `window_s` seconds the world field is constant
//! up to that drift, linear in time:
//!
//! `Rₖ C m̃ₖ − Rₖ d = B_w + (tₖ − t_w) D_w`,  `C = I + E`, `tr E = 0`, `D_w = (D_x, D_y, 0)`
//!
//! * `C` — the calibration's matrix (soft iron and any misalignment of the magnetometer to
//!   the gyro; `tr E = 0` fixes the overall scale, which the data cannot), `d = C h` (µT).
//! * `B_w` (µT) the window's world field (a constant disturbance, a desk magnet, is then
//!   just another field), `D_w` (µT/s) the heading drift of `Rₖ` within the window.
//!
//! The residual is linear in `y = (E₁₁ E₁₂ E₁₃ E₂₁ E₂₂ E₂₃ E₃₁ E₃₂ | d | B_w | D_w)`, 16
//! unknowns (`E₃₃ = −E₁₁ − E₂₂`): `rₖ = Rₖ m̃ₖ + Jₖ y`. The window's normal equations are
//! `Σ JₖᵀJₖ`, `Σ Jₖᵀ bₖ` and `Σ |bₖ|²`; as `Rₖ` is a rotation (`RᵀR = I`) their entries are
//! sums of `m̃ m̃ᵀ`, `m̃`, `m̃_j R`, `R`, `t m̃_j R`, `t R`, `t`, `t²` ([`WindowSums`]: 75 products
//! a reading instead of the 3×16 Jacobian's 768), built into the 16×16 system when the
//! window is solved (no allocation: fixed sums). When the
//! window closes, its own field unknowns are eliminated (Schur complement), leaving 11×11
//! information on `(E, d)`, which is added to the information of earlier windows, decayed
//! with time constant `memory_s` (a changed device is learned anew). A window whose own
//! best fit leaves an RMS residual above `max_window_residual_fraction · |B_w|` (a field
//! that changed during it: a moving magnet, a walk past steel) is dropped. So is one that
//! disagrees with the fit so far (a magnet brought close for a while); a change lasting
//! `restart_windows` windows restarts the fit. Any fit so far judges, also an undetermined
//! one: the first window often holds the rest a session starts with, which leaves the
//! calibration free in most directions, and its fit (simulator stand-in `vibration` seed
//! 17: hard iron 70 µT, heading uncertainty 1.05 rad; BROAD trial 32: 190 µT, 6 rad) makes
//! the next windows of motion "disagree" and be left out until the third restarts the fit.
//! Letting only a determined fit judge is better on the one BROAD trial it changes (32),
//! but the cross-validation's figures lose by it (docs/method.md, "Tried and not adopted").
//!
//! ## Publication
//! The solution `ŷ = −H⁻¹ g` has covariance `σ̂² H⁻¹`, `σ̂²` the residual per equation.
//! Its heading uncertainty `u = √(tr Cov_E + tr Cov_d / F²)` (rad; `F = |B|`) must be at
//! most `max_uncertainty_rad` for a fit to be published; a later fit is published when its
//! uncertainty is below `uncertainty_improvement_ratio` times that of the published one.
//! The published calibration is `S = C / (det C)^⅓`, `h = C⁻¹ d` ([`MagCalibration`]).
//!
//! ## Refining a given calibration
//! A calibration given in advance (a user routine's file) is judged on the same information:
//! any calibration `y` leaves the residual `r(y) = s + 2 gᵀy + yᵀ H y` (µT², summed over the
//! readings, decayed), least at the fit `ŷ`. A candidate `c` beats the given `y_g`
//! ([`AidedMagCalibrator::beats`]) when the excess `r(y_g) − r(c)` is significant —
//! at least [`REFINEMENT_SIGNIFICANCE`] times the residual variance per equation `σ̂²` — and
//! large enough to matter: its RMS per reading, as a fraction of the field,
//! `√((r(y_g) − r(c)) / n) / F`, is at least `min_refinement_rad` (an error of the field's
//! direction of that many radians). [`AidedMagCalibrator::refinement_of`] publishes the
//! last fit as a refinement of a given calibration by that test.
//!
//! ## Holding a raw magnetometer the windows confirmed
//! A raw magnetometer that needs no calibration (BROAD's come calibrated) is confirmed by
//! the windows; a magnitude-only fit published later is judged on the same residual
//! ([`AidedMagCalibrator::holds_against`]): the raw magnetometer is held when the last fit
//! is determined and does not [`beat`](AidedMagCalibrator::beats) it (the windows see no
//! calibration the raw one lacks) and the raw one leaves no more residual than the
//! candidate, `r(y_raw) ≤ r(c)`.

use super::MagCalibration;
use crate::error::require_positive;
use crate::frames::rotation_about_up;
use crate::{math, Error};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// Unknowns of a window: 8 of `E`, 3 of `d`, 3 of `B_w`, 2 of `D_w`.
const UNKNOWNS: usize = 16;
/// Unknowns of the calibration: `E` and `d`.
const CALIBRATION: usize = 11;
/// Unknowns of a window's field: `B_w` and `D_w`.
const FIELD: usize = UNKNOWNS - CALIBRATION;

/// Relative margin below `min_check_spread_rad²` under which the closed-form spread ends an
/// open-window check early (it and the full computation differ by rounding, ~1e-13).
const SPREAD_MARGIN: f64 = 1e-6;

/// The open window is judged again ([`AidedMagCalibrator::open_window_agrees_with`]) once it
/// has grown by this fraction of its size at the last judgement (or the calibration judged
/// changed): its sums, hence the answer, move by about that fraction, and each judgement
/// builds and solves the 16×16 system (about 13 k instructions). A magnetometer that stays
/// unverified (a field that disagrees with the gyro's turns) is judged about 50 times in a
/// 20 s window instead of at each of its 400 feeds; one that agrees is verified at most
/// this fraction of the window's age late.
const OPEN_CHECK_GROWTH: f64 = 0.05;

/// A candidate beats a given calibration only when the residual it saves is at least this
/// many times the residual variance per equation (a χ² test with the calibration's 11
/// unknowns: noise alone exceeds 25 with probability below 1 %).
pub const REFINEMENT_SIGNIFICANCE: f64 = 25.0;

type WindowMatrix = SMatrix<f64, UNKNOWNS, UNKNOWNS>;
type WindowVector = SVector<f64, UNKNOWNS>;
type CalibrationMatrix = SMatrix<f64, CALIBRATION, CALIBRATION>;
type CalibrationVector = SVector<f64, CALIBRATION>;

/// Parameters of the orientation-aided calibration. Field paths in errors are
/// `aided_mag_calibration.<name>`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AidedMagCalibrationParams {
    /// Fit in use (with `auto_mag_calibration`). Default true.
    pub enabled: bool,
    /// Length of a window with its own world field, s. Default 20.0.
    pub window_s: f64,
    /// Readings a window needs to count. Default 100.
    pub min_window_readings: u32,
    /// Time constant with which the information of earlier windows is forgotten, s.
    /// Default 600.0.
    pub memory_s: f64,
    /// A window whose own best fit leaves an RMS residual (per component) above this
    /// fraction of its field is dropped (the field changed during it). Default 0.04.
    pub max_window_residual_fraction: f64,
    /// A fit is published only when its heading uncertainty is at most this, rad.
    /// Default 0.02.
    pub max_uncertainty_rad: f64,
    /// A later fit is published when its uncertainty is below this ratio times that of the
    /// published one, in (0, 1]. Default 0.5.
    pub uncertainty_improvement_ratio: f64,
    /// A window judges a calibration ([`AidedMagCalibrator::agrees_with`]) only when the
    /// RMS spread of its orientations is at least this, rad. Default 0.2.
    pub min_check_spread_rad: f64,
    /// The open window judges a calibration that is not yet verified
    /// ([`AidedMagCalibrator::open_window_agrees_with`]) once it holds this many readings
    /// (and has seen `min_check_spread_rad` of rotation). Default 100 (5 s at the tracker's
    /// 20 Hz feed).
    pub min_check_readings: u32,
    /// The open window verifies a calibration only when it leaves at most this fraction of
    /// the field as RMS residual beyond the window's own best fit. Default 0.02 (1 µT in a 50 µT field: about 1° of heading).
    pub max_open_check_excess_fraction: f64,
    /// Readings taken while the gyro turns faster than this are not used, rad/s: the
    /// magnetometer's sampling delay then turns the reading against the orientation by
    /// more than its noise. Default 2.0.
    pub max_rate_rad_s: f64,
    /// Consecutive windows that disagree with the fit so far before fitting starts again
    /// (fewer are a transient disturbance, left out). Default 3.
    pub restart_windows: u32,
    /// Largest accepted soft-iron deviation `‖E‖_F` (a larger one is not a magnetometer's
    /// soft iron but a bad fit). Default 0.5.
    pub max_soft_iron_deviation: f64,
    /// A calibration given in advance is replaced by an in-use one only when the gyro's
    /// orientation shows the given one off by at least this: the RMS, per reading, of the
    /// world-field residual it leaves beyond the new one's, as a fraction of the field,
    /// rad ([`AidedMagCalibrator::beats`]). Default 0.005 (0.3°).
    pub min_refinement_rad: f64,
    /// A raw magnetometer confirmed by a closed window is kept against a magnitude-only fit
    /// that the windows do not show better ([`AidedMagCalibrator::holds_against`]); false:
    /// any published magnitude-only fit replaces it. Default true (simulator stand-ins, 9D
    /// geometric-mean ratio to VQF, seeds 1–10 1.057 → 1.030; BROAD bit for bit;
    /// docs/method.md).
    pub holds_confirmed_raw: bool,
}

impl Default for AidedMagCalibrationParams {
    fn default() -> Self {
        Self {
            enabled: true,
            window_s: 20.0,
            min_window_readings: 100,
            memory_s: 600.0,
            max_window_residual_fraction: 0.04,
            max_uncertainty_rad: 0.02,
            uncertainty_improvement_ratio: 0.5,
            max_soft_iron_deviation: 0.5,
            min_check_spread_rad: 0.2,
            min_check_readings: 100,
            max_rate_rad_s: 2.0,
            max_open_check_excess_fraction: 0.02,
            restart_windows: 3,
            min_refinement_rad: 0.005,
            holds_confirmed_raw: true,
        }
    }
}

impl AidedMagCalibrationParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("aided_mag_calibration.window_s", self.window_s)?;
        require_positive("aided_mag_calibration.memory_s", self.memory_s)?;
        require_positive("aided_mag_calibration.max_window_residual_fraction", self.max_window_residual_fraction)?;
        require_positive("aided_mag_calibration.max_uncertainty_rad", self.max_uncertainty_rad)?;
        require_positive("aided_mag_calibration.max_soft_iron_deviation", self.max_soft_iron_deviation)?;
        require_positive("aided_mag_calibration.min_check_spread_rad", self.min_check_spread_rad)?;
        require_positive("aided_mag_calibration.max_rate_rad_s", self.max_rate_rad_s)?;
        require_positive("aided_mag_calibration.max_open_check_excess_fraction", self.max_open_check_excess_fraction)?;
        require_positive("aided_mag_calibration.min_refinement_rad", self.min_refinement_rad)?;
        if self.min_check_readings < 20 {
            return Err(Error::InvalidParameter {
                field: "aided_mag_calibration.min_check_readings",
                reason: "must be at least 20",
            });
        }
        if self.min_window_readings < 20 {
            return Err(Error::InvalidParameter {
                field: "aided_mag_calibration.min_window_readings",
                reason: "must be at least 20",
            });
        }
        if !(self.uncertainty_improvement_ratio > 0.0 && self.uncertainty_improvement_ratio <= 1.0) {
            return Err(Error::InvalidParameter {
                field: "aided_mag_calibration.uncertainty_improvement_ratio",
                reason: "must be in (0, 1]",
            });
        }
        Ok(())
    }
}

/// The open window's sums over its readings, from which its normal equations are built
/// ([`AidedMagCalibrator::normal_equations`]); `t` is the time since the window opened, s.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WindowSums {
    /// `Σ m̃ m̃ᵀ`, µT².
    mm: Matrix3<f64>,
    /// `Σ m̃`, µT.
    m: Vector3<f64>,
    /// `Σ m̃_j R` for j = 0, 1, 2.
    mr: [Matrix3<f64>; 3],
    /// `Σ R`.
    r: Matrix3<f64>,
    /// `Σ t m̃_j R`, the rows of x and y (the drift is horizontal).
    tmr: [SMatrix<f64, 2, 3>; 3],
    /// `Σ t R`, the rows of x and y.
    tr: SMatrix<f64, 2, 3>,
    /// `Σ t`.
    t: f64,
    /// `Σ t²`.
    tt: f64,
}

impl WindowSums {
    const ZERO: Self = Self {
        mm: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        m: Vector3::new(0.0, 0.0, 0.0),
        mr: [Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0); 3],
        r: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        tmr: [SMatrix::<f64, 2, 3>::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0); 3],
        tr: SMatrix::<f64, 2, 3>::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        t: 0.0,
        tt: 0.0,
    };
}

/// What the first kept window leaves for recomputing its field under a later fit.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FirstWindow {
    h_ff_inverse: SMatrix<f64, FIELD, FIELD>,
    h_cf: SMatrix<f64, CALIBRATION, FIELD>,
    g_f: SVector<f64, FIELD>,
    /// The yaw applied to the estimate at the window's start, rad.
    yaw_applied_rad: f64,
}

/// The last closed window's information, to judge a given calibration against.
#[derive(Debug, Clone, Copy, PartialEq)]
struct WindowCheck {
    marginal: CalibrationMatrix,
    marginal_g: CalibrationVector,
    marginal_s: f64,
    readings: f64,
    field_ut: f64,
}

impl WindowCheck {
    /// Whether `calibration`'s corrected readings, in the world frame of the gyro's
    /// orientation, are one constant field within `max_residual_fraction` of it.
    fn agrees_with(&self, calibration: &MagCalibration, max_residual_fraction: f64) -> bool {
        self.rms_residual_ut(calibration).is_some_and(|rms| rms <= max_residual_fraction * self.field_ut)
    }

    /// RMS residual per component of the window's readings corrected by `calibration`
    /// about one constant world field, µT; `None` for a calibration without scale.
    fn rms_residual_ut(&self, calibration: &MagCalibration) -> Option<f64> {
        let residual = residual_of(&self.marginal, &self.marginal_g, self.marginal_s, &unknowns_of(calibration)?);
        Some(math::sqrt(residual / (3.0 * self.readings)))
    }
}

/// The calibration unknowns `y = (E, d)` of `calibration`, its matrix scaled to `tr C = 3`
/// (the model's `tr E = 0`); `None` for a calibration without scale.
fn unknowns_of(calibration: &MagCalibration) -> Option<CalibrationVector> {
    let s = &calibration.soft_iron;
    let trace = s.trace();
    if !(trace > 0.0) {
        return None;
    }
    let c = s * (3.0 / trace);
    let d = c * calibration.offset;
    Some(CalibrationVector::from_column_slice(&[
        c[(0, 0)] - 1.0, c[(0, 1)], c[(0, 2)], c[(1, 0)], c[(1, 1)] - 1.0, c[(1, 2)], c[(2, 0)], c[(2, 1)], d.x, d.y, d.z,
    ]))
}

/// The residual `s + 2 gᵀy + yᵀ H y` (µT², at least 0) that the unknowns `y` leave on the
/// information `(H, g, s)`.
fn residual_of(h: &CalibrationMatrix, g: &CalibrationVector, s: f64, y: &CalibrationVector) -> f64 {
    (s + 2.0 * g.dot(y) + (y.transpose() * h * y)[0]).max(0.0)
}

/// The diagonal of `H⁻¹` for `H = L Lᵀ`, `l` holding `L` in its lower triangle (the rest
/// is not read): column `i` of `L⁻¹` solves `L w = eᵢ` (zero above row `i`), and
/// `(H⁻¹)ᵢᵢ = |w|²`.
fn inverse_diagonal(l: &CalibrationMatrix) -> CalibrationVector {
    let mut diagonal = CalibrationVector::zeros();
    let mut w = [0.0; CALIBRATION];
    for i in 0..CALIBRATION {
        w[i] = 1.0 / l[(i, i)];
        let mut sum = w[i] * w[i];
        for k in i + 1..CALIBRATION {
            let mut dot = 0.0;
            for j in i..k {
                dot += l[(k, j)] * w[j];
            }
            w[k] = -dot / l[(k, k)];
            sum += w[k] * w[k];
        }
        diagonal[i] = sum;
    }
    diagonal
}

/// A window's information with its own field eliminated ([`AidedMagCalibrator::window_information`]).
struct WindowInformation {
    window: FirstWindow,
    marginal: CalibrationMatrix,
    marginal_g: CalibrationVector,
    marginal_s: f64,
    own_rms: f64,
    field_ut: f64,
    check: Option<WindowCheck>,
}

/// A published orientation-aided fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AidedFit {
    /// The calibration (`det S = 1`).
    pub calibration: MagCalibration,
    /// Field strength `F` under it, µT.
    pub field_strength_ut: f64,
    /// Heading uncertainty `u`, rad.
    pub uncertainty_rad: f64,
    /// RMS residual per component, µT.
    pub rms_residual_ut: f64,
    /// The corrected world field at the start of the first kept window, in the tracker's
    /// frame of that moment (its yaw corrections included), µT: a heading reference that
    /// is older than the fit, so it carries less gyro drift.
    pub first_field_world_ut: Vector3<f64>,
    /// The corrected world field of the last kept window, µT (same frame convention).
    pub last_field_world_ut: Vector3<f64>,
}

/// The orientation-aided calibrator: one open window and the information of closed ones.
#[derive(Debug, Clone, PartialEq)]
pub struct AidedMagCalibrator {
    params: AidedMagCalibrationParams,
    window: WindowSums,
    window_n: u32,
    window_start_s: Option<f64>,
    window_yaw_applied_rad: f64,
    first: Option<FirstWindow>,
    last_window: Option<FirstWindow>,
    information: CalibrationMatrix,
    information_g: CalibrationVector,
    information_s: f64,
    information_n: f64,
    /// Σ n_w |B_w| over kept windows (decayed like the information), for `F`.
    field_sum: f64,
    published: Option<AidedFit>,
    last: Option<AidedFit>,
    windows_kept: u64,
    windows_dropped: u64,
    restarts: u64,
    disagreeing_windows: u32,
    check: Option<WindowCheck>,
    /// The open window's size and the calibration at its last judgement by
    /// [`AidedMagCalibrator::open_window_agrees_with`] (size 0: none yet in this window).
    open_checked: (u32, Option<MagCalibration>),
}

impl AidedMagCalibrator {
    /// A calibrator with no information.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] from [`AidedMagCalibrationParams::validate`].
    pub fn new(params: AidedMagCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self::fresh(params))
    }

    fn fresh(params: AidedMagCalibrationParams) -> Self {
        Self {
            params,
            window: WindowSums::ZERO,
            window_n: 0,
            window_start_s: None,
            window_yaw_applied_rad: 0.0,
            first: None,
            last_window: None,
            information: CalibrationMatrix::zeros(),
            information_g: CalibrationVector::zeros(),
            information_s: 0.0,
            information_n: 0.0,
            field_sum: 0.0,
            published: None,
            last: None,
            windows_kept: 0,
            windows_dropped: 0,
            restarts: 0,
            disagreeing_windows: 0,
            check: None,
            open_checked: (0, None),
        }
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        *self = Self::fresh(self.params);
    }

    /// Drops the open window (the orientation it was taken with is no longer continuous).
    pub fn drop_window(&mut self) {
        self.window_start_s = None;
    }

    /// The published fit, if any.
    pub fn published(&self) -> Option<&AidedFit> {
        self.published.as_ref()
    }

    /// The most recent fit, published or not (for diagnostics).
    pub fn last_fit(&self) -> Option<&AidedFit> {
        self.last.as_ref()
    }

    /// Whether the last closed window, if it saw enough rotation (`min_check_spread_rad`),
    /// agrees with `calibration`: its readings corrected by it, in the world frame of the
    /// gyro's orientation, are one constant field (drifting with the gyro) within
    /// `max_window_residual_fraction`. `None` without such a window. A raw magnetometer
    /// with hard iron fails this as soon as the head turns (its world-frame field turns
    /// with the head), a calibrated one passes.
    pub fn agrees_with(&self, calibration: &MagCalibration) -> Option<bool> {
        let check = self.check.as_ref()?;
        Some(check.agrees_with(calibration, self.params.max_window_residual_fraction))
    }

    /// Windows kept and dropped so far.
    pub fn window_counts(&self) -> (u64, u64) {
        (self.windows_kept, self.windows_dropped)
    }

    /// Times the information was discarded because a window disagreed with the published
    /// calibration (the data changed).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }

    /// Whether `candidate` explains the kept windows better than `given` by the margins of
    /// the module documentation ("Refining a given calibration"): the residual it saves is
    /// significant ([`REFINEMENT_SIGNIFICANCE`] · σ̂²) and its RMS per reading is at least
    /// `min_refinement_rad` of the field. `None` without kept windows.
    pub fn beats(&self, candidate: &MagCalibration, given: &MagCalibration) -> Option<bool> {
        let equations = 3.0 * self.information_n - CALIBRATION as f64;
        if !(equations > 0.0 && self.field_sum > 0.0) {
            return None;
        }
        let residual = |calibration| {
            unknowns_of(calibration).map(|y| residual_of(&self.information, &self.information_g, self.information_s, &y))
        };
        let (candidate_residual, given_residual) = (residual(candidate)?, residual(given)?);
        let saved = given_residual - candidate_residual;
        let variance = candidate_residual / equations;
        let field_ut = self.field_sum / self.information_n;
        let margin_ut = self.params.min_refinement_rad * field_ut;
        Some(saved >= REFINEMENT_SIGNIFICANCE * variance && saved >= margin_ut * margin_ut * self.information_n)
    }

    /// Whether the kept windows hold the calibration in use, `current` (a raw magnetometer
    /// they confirmed), against a magnitude-only `candidate` (module documentation,
    /// "Holding a raw magnetometer the windows confirmed"): the last fit is determined
    /// (heading uncertainty at most `max_uncertainty_rad`) and does not beat `current`, and
    /// `current` leaves no more residual than `candidate`. False without kept windows or
    /// without such a fit: the candidate then replaces it as before.
    pub fn holds_against(&self, current: &MagCalibration, candidate: &MagCalibration) -> bool {
        let Some(fit) = self.last.as_ref() else { return false };
        if !(fit.uncertainty_rad <= self.params.max_uncertainty_rad && self.beats(&fit.calibration, current) == Some(false)) {
            return false;
        }
        let residual = |calibration| {
            unknowns_of(calibration).map(|y| residual_of(&self.information, &self.information_g, self.information_s, &y))
        };
        matches!((residual(current), residual(candidate)), (Some(current), Some(candidate)) if current <= candidate)
    }

    /// The last fit, published now, when it is within the publication limits
    /// (`max_uncertainty_rad`) and [`Self::beats`] the `given` calibration in use; later
    /// fits are then published by the usual rule against it. `None` otherwise.
    pub fn refinement_of(&mut self, given: &MagCalibration) -> Option<AidedFit> {
        let fit = self.last?;
        let publishable = fit.calibration.is_valid() && fit.uncertainty_rad <= self.params.max_uncertainty_rad;
        if !(publishable && self.beats(&fit.calibration, given) == Some(true)) {
            return None;
        }
        self.published = Some(fit);
        Some(fit)
    }

    /// Takes one raw reading (finite, µT) with the tracker's estimate `world_from_sensor`
    /// and the rotation about up its yaw corrections applied in total, `yaw_applied_rad`
    /// (the calibrator fits against `rotation_about_up(−yaw_applied_rad) ⊗ world_from_sensor`,
    /// the gyro and tilt correction alone), at time `t_s`. Returns `Some` exactly when a new
    /// calibration is published. Never allocates; a window's fit costs a few 16×16
    /// operations once per `window_s`.
    pub fn observe(
        &mut self,
        raw: &Vector3<f64>,
        world_from_sensor: &UnitQuaternion<f64>,
        yaw_applied_rad: f64,
        t_s: f64,
    ) -> Option<AidedFit> {
        let gyro_and_tilt = rotation_about_up(-yaw_applied_rad) * world_from_sensor;
        let start = match self.window_start_s {
            Some(start) if t_s - start < self.params.window_s && t_s >= start => start,
            Some(start) => {
                let published = if t_s >= start { self.close_window() } else { None };
                self.open_window(t_s, yaw_applied_rad);
                self.add(raw, &gyro_and_tilt, 0.0);
                return published;
            }
            None => {
                self.open_window(t_s, yaw_applied_rad);
                t_s
            }
        };
        self.add(raw, &gyro_and_tilt, t_s - start);
        None
    }

    fn open_window(&mut self, t_s: f64, yaw_applied_rad: f64) {
        self.window_start_s = Some(t_s);
        self.window_yaw_applied_rad = yaw_applied_rad;
        self.window = WindowSums::ZERO;
        self.window_n = 0;
        self.open_checked = (0, None);
    }

    /// Adds one reading's equations `bₖ + Jₖ y` (see the module documentation) to the
    /// window's sums.
    fn add(&mut self, raw: &Vector3<f64>, world_from_sensor: &UnitQuaternion<f64>, since_start_s: f64) {
        let r = world_from_sensor.to_rotation_matrix().into_inner();
        let sums = &mut self.window;
        sums.mm += raw * raw.transpose();
        sums.m += raw;
        sums.r += r;
        let horizontal = r.fixed_rows::<2>(0) * since_start_s;
        sums.tr += horizontal;
        for j in 0..3 {
            sums.mr[j] += r * raw[j];
            sums.tmr[j] += horizontal * raw[j];
        }
        sums.t += since_start_s;
        sums.tt += since_start_s * since_start_s;
        self.window_n += 1;
    }

    /// The open window's normal equations `(Σ JᵀJ, Σ Jᵀb, Σ |b|²)` from its sums. The
    /// Jacobian's columns are `R a_c` for the 11 calibration unknowns, with
    /// `a_c = m̃_j e_i − [c ∈ {0, 4}] m̃₂ e₂` for `E_ij` (`c = 3i + j`, `E₃₃ = −E₁₁ − E₂₂`) and
    /// `a = −e_k` for `d_k`; `−e_l` for `B_l`; `−t e_l` for `D_l`; and `b = R m̃`. With
    /// `RᵀR = I`, `(R a)·(R a') = a·a'` and `(R a)·b = a·m̃`.
    fn normal_equations(&self) -> (WindowMatrix, WindowVector, f64) {
        let s = &self.window;
        let n = f64::from(self.window_n);
        let mut h = WindowMatrix::zeros();
        let mut g = WindowVector::zeros();
        let unknown = |c: usize| (c / 3, c % 3, c == 0 || c == 4);
        for c in 0..8 {
            let (i, j, trace_c) = unknown(c);
            for c2 in c..8 {
                let (i2, j2, trace_c2) = unknown(c2);
                let mut v = if i == i2 { s.mm[(j, j2)] } else { 0.0 };
                if trace_c2 && i == 2 {
                    v -= s.mm[(j, 2)];
                }
                if trace_c && i2 == 2 {
                    v -= s.mm[(2, j2)];
                }
                if trace_c && trace_c2 {
                    v += s.mm[(2, 2)];
                }
                h[(c, c2)] = v;
            }
            for k in 0..3 {
                let mut v = if i == k { -s.m[j] } else { 0.0 };
                if trace_c && k == 2 {
                    v += s.m[2];
                }
                h[(c, 8 + k)] = v;
            }
            for l in 0..3 {
                h[(c, 11 + l)] = -s.mr[j][(l, i)] + if trace_c { s.mr[2][(l, 2)] } else { 0.0 };
            }
            for l in 0..2 {
                h[(c, 14 + l)] = -s.tmr[j][(l, i)] + if trace_c { s.tmr[2][(l, 2)] } else { 0.0 };
            }
            g[c] = s.mm[(i, j)] - if trace_c { s.mm[(2, 2)] } else { 0.0 };
        }
        for k in 0..3 {
            h[(8 + k, 8 + k)] = n;
            for l in 0..3 {
                h[(8 + k, 11 + l)] = s.r[(l, k)];
            }
            for l in 0..2 {
                h[(8 + k, 14 + l)] = s.tr[(l, k)];
            }
            g[8 + k] = -s.m[k];
            h[(11 + k, 11 + k)] = n;
            // Σ b = Σ R m̃ = Σ_j (Σ m̃_j R) e_j.
            g[11 + k] = -(s.mr[0][(k, 0)] + s.mr[1][(k, 1)] + s.mr[2][(k, 2)]);
        }
        for l in 0..2 {
            h[(11 + l, 14 + l)] = s.t;
            h[(14 + l, 14 + l)] = s.tt;
            g[14 + l] = -(s.tmr[0][(l, 0)] + s.tmr[1][(l, 1)] + s.tmr[2][(l, 2)]);
        }
        h.fill_lower_triangle_with_upper_triangle();
        (h, g, s.mm.trace())
    }

    /// The open window's information on `(E, d)` with its own field eliminated (Schur
    /// complement), its own best fit's RMS residual and field, and whether it saw enough
    /// rotation to judge a calibration; `None` when its field is not determined.
    fn window_information(&self) -> Option<WindowInformation> {
        let n = f64::from(self.window_n);
        let (window_h, window_g, window_s) = self.normal_equations();
        let h_cc = window_h.fixed_view::<CALIBRATION, CALIBRATION>(0, 0).into_owned();
        let h_cf = window_h.fixed_view::<CALIBRATION, FIELD>(0, CALIBRATION).into_owned();
        let h_ff = window_h.fixed_view::<FIELD, FIELD>(CALIBRATION, CALIBRATION).into_owned();
        let g_c = window_g.fixed_view::<CALIBRATION, 1>(0, 0).into_owned();
        let g_f = window_g.fixed_view::<FIELD, 1>(CALIBRATION, 0).into_owned();
        let h_ff_inverse = h_ff.cholesky().map(|c| c.inverse())?;
        let gain = h_cf * h_ff_inverse;
        let marginal = h_cc - gain * h_cf.transpose();
        let marginal_g = g_c - gain * g_f;
        let marginal_s = window_s - (g_f.transpose() * h_ff_inverse * g_f)[0];

        // The window's own best fit (with a small ridge for what it alone cannot see).
        let ridge = 1e-6 * marginal.trace() / CALIBRATION as f64 + 1e-12;
        let regularised = marginal + CalibrationMatrix::identity() * ridge;
        let own = regularised.cholesky().map(|c| c.solve(&(-marginal_g)))?;
        let own_residual = (marginal_s + 2.0 * marginal_g.dot(&own) + (own.transpose() * marginal * own)[0]).max(0.0);
        let own_rms = math::sqrt(own_residual / (3.0 * n));
        let field = -(h_ff_inverse * (g_f + h_cf.transpose() * own));
        let field_ut = field.fixed_view::<3, 1>(0, 0).norm();
        // Enough rotation that an uncorrected hard iron would show: the information on d
        // per reading, (1/n) tr(M_dd), is the orientations' spread, rad².
        let spread: f64 = (8..11).map(|i| marginal[(i, i)]).sum::<f64>() / n;
        let check = (spread >= self.params.min_check_spread_rad * self.params.min_check_spread_rad)
            .then_some(WindowCheck { marginal, marginal_g, marginal_s, readings: n, field_ut });
        Some(WindowInformation {
            window: FirstWindow { h_ff_inverse, h_cf, g_f, yaw_applied_rad: self.window_yaw_applied_rad },
            marginal,
            marginal_g,
            marginal_s,
            own_rms,
            field_ut,
            check,
        })
    }

    /// Whether the *open* window, once it holds `min_check_readings` readings and has seen
    /// enough rotation (`min_check_spread_rad`), agrees with `calibration` (as
    /// [`Self::agrees_with`] for a closed window); `None` before. A magnetometer that needs
    /// no calibration is shown so seconds after the head starts to turn, instead of when the
    /// first window closes. Costs a few 16×16 operations, so between judgements (`None`)
    /// the window grows by [`OPEN_CHECK_GROWTH`]: call it at most once per reading fed.
    pub fn open_window_agrees_with(&mut self, calibration: &MagCalibration) -> Option<bool> {
        if self.window_start_s.is_none() || self.window_n < self.params.min_check_readings {
            return None;
        }
        // Most calls come before the window has turned enough: its spread, in closed form,
        // ends them before the 16×16 system is built and solved (with a margin, so that the
        // full test decides every case near the limit: the same answers).
        let min_spread = self.params.min_check_spread_rad * self.params.min_check_spread_rad;
        if self.orientation_spread().is_some_and(|spread| spread < (1.0 - SPREAD_MARGIN) * min_spread) {
            return None;
        }
        let (checked_n, checked_calibration) = self.open_checked;
        if checked_n > 0
            && checked_calibration == Some(*calibration)
            && f64::from(self.window_n) < f64::from(checked_n) * (1.0 + OPEN_CHECK_GROWTH)
        {
            return None;
        }
        self.open_checked = (self.window_n, Some(*calibration));
        let information = self.window_information()?;
        let check = information.check?;
        // Stricter than a closed window's test: the calibration may leave only
        // `max_open_check_excess_fraction · F` of residual beyond the window's own best fit
        // (a small hard iron over the first seconds' rotation adds little residual).
        let rms = check.rms_residual_ut(calibration)?;
        let excess = (rms * rms - information.own_rms * information.own_rms).max(0.0);
        Some(math::sqrt(excess) <= self.params.max_open_check_excess_fraction * check.field_ut)
    }

    /// The open window's orientation spread `(1/n) tr(M_dd)` ([`Self::window_information`]'s
    /// `spread`, rad²) from its sums alone: the field unknowns' block of the normal
    /// equations is `n I` for `B`, `t` between `B_x, D_x` and `B_y, D_y`, `Σt²` for `D`, so the
    /// Schur complement's `d` diagonal is `n − vᵀ H_ff⁻¹ v` in closed form, `v` the `d`–field
    /// entries (`Σ R`, `Σ t R`). `None` when the field block is singular.
    fn orientation_spread(&self) -> Option<f64> {
        let s = &self.window;
        let n = f64::from(self.window_n);
        let determinant = n * s.tt - s.t * s.t;
        if !(determinant > 0.0 && n > 0.0) {
            return None;
        }
        let mut trace = 0.0;
        for k in 0..3 {
            let mut explained = s.r[(2, k)] * s.r[(2, k)] / n;
            for l in 0..2 {
                let (a, b) = (s.r[(l, k)], s.tr[(l, k)]);
                explained += (s.tt * a * a - 2.0 * s.t * a * b + n * b * b) / determinant;
            }
            trace += n - explained;
        }
        Some(trace / n)
    }

    /// Closes the open window: checks it, folds it into the information, and fits.
    fn close_window(&mut self) -> Option<AidedFit> {
        if self.window_n < self.params.min_window_readings {
            return None;
        }
        let n = f64::from(self.window_n);
        let information = self.window_information()?;
        let WindowInformation { window, marginal, marginal_g, marginal_s, own_rms, field_ut, check } = information;
        self.check = check;
        if !(own_rms.is_finite() && own_rms <= self.params.max_window_residual_fraction * field_ut) {
            self.windows_dropped += 1;
            return None;
        }
        if self.last.is_some_and(|last| self.agrees_with(&last.calibration) == Some(false)) {
            // Not the data of the fit so far: a transient disturbance (a magnet
            // brought close for a while) is left out; one that lasts `restart_windows`
            // windows is a change of the device, and fitting starts again from it.
            self.disagreeing_windows += 1;
            if self.disagreeing_windows < self.params.restart_windows {
                self.windows_dropped += 1;
                return None;
            }
        }
        self.windows_kept += 1;
        if core::mem::take(&mut self.disagreeing_windows) >= self.params.restart_windows {
            // Publish the next good fit whatever the old one's uncertainty.
            self.restarts += 1;
            self.information = CalibrationMatrix::zeros();
            self.information_g = CalibrationVector::zeros();
            self.information_s = 0.0;
            self.information_n = 0.0;
            self.field_sum = 0.0;
            self.first = None;
            self.published = None;
            self.last = None;
        }
        self.first.get_or_insert(window);
        self.last_window = Some(window);
        let decay = math::exp(-self.params.window_s / self.params.memory_s);
        self.information = self.information * decay + marginal;
        self.information_g = self.information_g * decay + marginal_g;
        self.information_s = self.information_s * decay + marginal_s;
        self.information_n = self.information_n * decay + n;
        self.field_sum = self.field_sum * decay + n * field_ut;
        self.fit()
    }

    /// Solves the accumulated information; publishes by the rules of the module docs.
    fn fit(&mut self) -> Option<AidedFit> {
        let ridge = 1e-9 * self.information.trace() / CALIBRATION as f64 + 1e-12;
        let cholesky = (self.information + CalibrationMatrix::identity() * ridge).cholesky()?;
        let y = cholesky.solve(&(-self.information_g));
        let residual = (self.information_s + 2.0 * self.information_g.dot(&y) + (y.transpose() * self.information * y)[0]).max(0.0);
        let equations = 3.0 * self.information_n - CALIBRATION as f64;
        if equations <= 0.0 {
            return None;
        }
        let variance = residual / equations;
        let field_ut = self.field_sum / self.information_n;
        // Only the covariance's diagonal is needed: (H⁻¹)ᵢᵢ = Σₖ (L⁻¹)ₖᵢ² with H = L Lᵀ, from
        // the triangular inverse (about a tenth of the full inverse's instructions).
        let covariance = inverse_diagonal(cholesky.l_dirty()) * variance;
        let trace_e: f64 = (0..8).map(|i| covariance[i]).sum();
        let trace_d: f64 = (8..11).map(|i| covariance[i]).sum();
        let uncertainty = math::sqrt(trace_e + trace_d / (field_ut * field_ut));
        let e = Matrix3::new(y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], -y[0] - y[4]);
        let c = Matrix3::identity() + e;
        let d = Vector3::new(y[8], y[9], y[10]);
        let determinant = c.determinant();
        let inverse = c.try_inverse()?;
        if !(determinant > 0.0 && e.norm() <= self.params.max_soft_iron_deviation && uncertainty.is_finite()) {
            return None;
        }
        let scale = math::cbrt(determinant);
        let field_of = |window: &FirstWindow| {
            let field = -(window.h_ff_inverse * (window.g_f + window.h_cf.transpose() * y));
            rotation_about_up(window.yaw_applied_rad) * field.fixed_view::<3, 1>(0, 0).into_owned() / scale
        };
        let fit = AidedFit {
            first_field_world_ut: self.first.as_ref().map(field_of)?,
            last_field_world_ut: self.last_window.as_ref().map(field_of)?,
            calibration: MagCalibration { offset: inverse * d, soft_iron: c / scale },
            field_strength_ut: field_ut / scale,
            uncertainty_rad: uncertainty,
            rms_residual_ut: math::sqrt(variance),
        };
        self.last = Some(fit);
        if !fit.calibration.is_valid() || uncertainty > self.params.max_uncertainty_rad {
            return None;
        }
        let better = self
            .published
            .is_none_or(|published| uncertainty < self.params.uncertainty_improvement_ratio * published.uncertainty_rad);
        if !better {
            return None;
        }
        self.published = Some(fit);
        Some(fit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FIELD: Vector3<f64> = Vector3::new(0.0, 22.0, -42.0); // µT, dip 62°
    const READING_INTERVAL_S: f64 = 0.05;
    /// The fitted soft iron and hard iron must match the truth this closely (noise-free).
    const SOFT_IRON_TOLERANCE: f64 = 2e-3;
    const HARD_IRON_TOLERANCE_UT: f64 = 0.1;

    /// A seated head: yaw ±90°, pitch ±35°, small roll; the estimate drifts `drift_rad_s`
    /// about up.
    fn head(t: f64) -> UnitQuaternion<f64> {
        let yaw = 1.5 * (0.21 * t).sin() + 0.1 * (1.3 * t).sin();
        let pitch = 0.6 * (0.13 * t + 0.4).sin();
        let roll = 0.1 * (0.31 * t).sin();
        UnitQuaternion::from_euler_angles(roll, pitch, yaw)
    }

    #[test]
    fn seated_motion_determines_soft_and_hard_iron() {
        let soft = Matrix3::new(1.04, 0.02, -0.015, 0.02, 0.97, 0.01, -0.015, 0.01, 1.0);
        let hard = Vector3::new(25.0, -12.0, 18.0);
        let drift_rad_s = 0.0005;
        let mut calibrator = AidedMagCalibrator::new(AidedMagCalibrationParams::default()).unwrap();
        let mut published = None;
        for k in 0..(240.0 / READING_INTERVAL_S) as usize {
            let t = k as f64 * READING_INTERVAL_S;
            let truth = head(t);
            let raw = soft * (truth.inverse() * FIELD) + hard;
            let estimate = crate::frames::rotation_about_up(drift_rad_s * t) * truth;
            if let Some(fit) = calibrator.observe(&raw, &estimate, 0.0, t) {
                published = Some(fit);
            }
        }
        let fit = published.expect("a fit is published");
        let truth = MagCalibration { offset: hard, soft_iron: soft.try_inverse().unwrap() };
        let scale = math::cbrt(truth.soft_iron.determinant());
        assert!((fit.calibration.offset - hard).norm() < HARD_IRON_TOLERANCE_UT, "{:?}", fit.calibration.offset);
        assert!((fit.calibration.soft_iron - truth.soft_iron / scale).norm() < SOFT_IRON_TOLERANCE, "{}", fit.calibration.soft_iron);
    }

    #[test]
    fn the_window_sums_give_the_jacobians_normal_equations() {
        let mut calibrator = AidedMagCalibrator::new(AidedMagCalibrationParams::default()).unwrap();
        let (mut h, mut g, mut s) = (WindowMatrix::zeros(), WindowVector::zeros(), 0.0);
        for k in 0..50 {
            let t = k as f64 * READING_INTERVAL_S;
            let r = head(t);
            let raw = Vector3::new(20.0 + t, -7.0 * t, 33.0 - 2.0 * t);
            calibrator.add(&raw, &r, t);
            // The Jacobian written out (module docs): ∂(R E m̃)/∂E_ij = R[:, i] m̃_j with
            // E₃₃ = −E₁₁ − E₂₂; −R for d; −I for B; −t e_x, −t e_y for D.
            let r = r.to_rotation_matrix().into_inner();
            let mut jacobian = SMatrix::<f64, 3, UNKNOWNS>::zeros();
            for column in 0..8 {
                let (i, j) = (column / 3, column % 3);
                let mut derivative = r.column(i) * raw[j];
                if column == 0 || column == 4 {
                    derivative -= r.column(2) * raw[2];
                }
                jacobian.fixed_view_mut::<3, 1>(0, column).copy_from(&derivative);
            }
            jacobian.fixed_view_mut::<3, 3>(0, 8).copy_from(&(-r));
            jacobian.fixed_view_mut::<3, 3>(0, 11).copy_from(&(-Matrix3::identity()));
            jacobian[(0, 14)] = -t;
            jacobian[(1, 15)] = -t;
            let b = r * raw;
            h += jacobian.transpose() * jacobian;
            g += jacobian.transpose() * b;
            s += b.norm_squared();
        }
        let (sums_h, sums_g, sums_s) = calibrator.normal_equations();
        // Equal up to the rotation matrices' rounding (RᵀR = I to 1e-16).
        assert!((sums_h - h).amax() <= 1e-12 * h.amax(), "{}", (sums_h - h).amax());
        assert!((sums_g - g).amax() <= 1e-12 * g.amax(), "{}", (sums_g - g).amax());
        assert!((sums_s - s).abs() <= 1e-12 * s);
    }

    #[test]
    fn the_closed_form_spread_is_the_window_informations() {
        let mut calibrator = AidedMagCalibrator::new(AidedMagCalibrationParams::default()).unwrap();
        for k in 0..200 {
            let t = k as f64 * READING_INTERVAL_S;
            calibrator.add(&(head(t).inverse() * FIELD), &head(t), t);
        }
        let information = calibrator.window_information().unwrap();
        let n = f64::from(calibrator.window_n);
        let spread: f64 = (8..11).map(|i| information.marginal[(i, i)]).sum::<f64>() / n;
        let closed_form = calibrator.orientation_spread().unwrap();
        assert!((closed_form - spread).abs() <= 1e-9 * spread, "{closed_form} vs {spread}");
    }

    #[test]
    fn a_field_changing_within_a_window_drops_it() {
        let mut calibrator = AidedMagCalibrator::new(AidedMagCalibrationParams::default()).unwrap();
        for k in 0..(90.0 / READING_INTERVAL_S) as usize {
            let t = k as f64 * READING_INTERVAL_S;
            let truth = head(t);
            // A magnet passing by: the world field swings by 20 µT every few seconds.
            let field = FIELD + Vector3::new(20.0 * (1.7 * t).sin(), 0.0, 0.0);
            assert!(calibrator.observe(&(truth.inverse() * field), &truth, 0.0, t).is_none());
        }
        assert_eq!(calibrator.window_counts().0, 0);
        assert!(calibrator.window_counts().1 >= 3);
    }

    /// Noise of up to `NOISE_UT` per component, uniform, from the simulator's generator.
    const NOISE_UT: f64 = 0.2;
    fn noise(rng: &mut otolith_sim::rng::Rng) -> Vector3<f64> {
        Vector3::new(rng.symmetric(NOISE_UT), rng.symmetric(NOISE_UT), rng.symmetric(NOISE_UT))
    }

    /// A session that starts with `rest_s` of rest, then the seated head; the magnetometer
    /// reads `hard_iron` plus noise over the field (no soft iron).
    fn rest_then_seated(rest_s: f64, duration_s: f64, hard_iron: Vector3<f64>) -> AidedMagCalibrator {
        let mut calibrator = AidedMagCalibrator::new(AidedMagCalibrationParams::default()).unwrap();
        let mut rng = otolith_sim::rng::Rng::new(7);
        for k in 0..(duration_s / READING_INTERVAL_S) as usize {
            let t = k as f64 * READING_INTERVAL_S;
            // At rest the head still sways by half a milliradian.
            let sway = UnitQuaternion::from_euler_angles(0.0005 * (2.1 * t).sin(), 0.0005 * (1.3 * t).cos(), 0.0005 * (0.7 * t).sin());
            let truth = if t < rest_s { sway * head(0.0) } else { head(t - rest_s) };
            let raw = truth.inverse() * FIELD + hard_iron + noise(&mut rng);
            let _ = calibrator.observe(&raw, &truth, 0.0, t);
        }
        calibrator
    }

    #[test]
    fn confirmed_raw_magnetometer_is_held_against_a_worse_magnitude_only_fit() {
        // A raw magnetometer that needs no calibration: a sphere fit 0.7 µT off is refused.
        let calibrator = rest_then_seated(25.0, 140.0, Vector3::zeros());
        let identity = MagCalibration::identity();
        let sphere = MagCalibration::from_offset(Vector3::new(0.2, 0.4, -0.5));
        assert!(calibrator.holds_against(&identity, &sphere));
        // One with a 3 µT hard iron: the fit that removes it is taken.
        let hard_iron = Vector3::new(1.0, -2.0, 2.0);
        let calibrator = rest_then_seated(25.0, 140.0, hard_iron);
        assert!(!calibrator.holds_against(&identity, &MagCalibration::from_offset(hard_iron)));
        // Without a determined fit nothing is held.
        let early = rest_then_seated(25.0, 30.0, Vector3::zeros());
        assert!(!early.holds_against(&identity, &sphere));
    }

    #[test]
    fn the_inverse_diagonal_is_the_full_inverses() {
        // A symmetric positive definite 11×11 matrix with a wide range of scales.
        let a = CalibrationMatrix::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0 + if i == j { 0.5 } else { 0.0 });
        let h = a * a.transpose() + CalibrationMatrix::from_diagonal(&CalibrationVector::from_fn(|i, _| 10f64.powi(i as i32 - 5)));
        let cholesky = h.cholesky().unwrap();
        let full = cholesky.inverse();
        let diagonal = inverse_diagonal(cholesky.l_dirty());
        for i in 0..CALIBRATION {
            let relative = (diagonal[i] - full[(i, i)]).abs() / full[(i, i)];
            assert!(relative < 1e-9, "entry {i}: {} against {}", diagonal[i], full[(i, i)]);
        }
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = AidedMagCalibrationParams { window_s: 0.0, ..Default::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "aided_mag_calibration.window_s", .. })));
    }
}
