//! Tilt correction from gravity (paper sec. V, eq. 8–10).
//!
//! Model: the accelerometer reads the specific force `a = a_g + a_l` (m/s², sensor frame):
//! gravity's reaction, `g` along up, plus the head's linear acceleration. Rotated into the
//! world with the current estimate, `â = q ⊗ a ⊗ q*` (eq. 8; the paper's q is our q*), it
//! points up when the estimate has no tilt error. The tilt error is the angle
//! `φ = ∠(â, up)` about the horizontal tilt axis `t = â × up` (the paper's `(â_z, 0, −â_x)`
//! in its y-up frame, with the opposite sign convention for the angle). The complementary
//! filter of eq. 10 rotates the estimate from the left, in the world frame:
//!
//! `q ← q(t, α φ) ⊗ q`, with `α = 1 − exp(−Δt/τ)`
//!
//! so that the correction has the time constant τ (s) at any sample rate.
//!
//! Because linear acceleration only averages out over time (eq. 9), samples are gated as the
//! paper says: a sample whose norm is far from g, or that differs strongly from the recent
//! (low-passed, world-frame) accelerometer, is not used. The first `startup_s` seconds use
//! a short time constant so that an initial tilt error converges quickly.

use crate::error::{require_non_negative, require_positive};
use crate::{math, Error, STANDARD_GRAVITY};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Parameters of tilt correction. Units in the names; defaults in the docs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TiltParams {
    /// Time constant τ of the correction, s. Default 1.0 (tuned on BROAD, all trials).
    pub time_constant_s: f64,
    /// Time constant used during the first `startup_s` seconds, s. Default 0.2.
    pub startup_time_constant_s: f64,
    /// Duration of the fast start-up phase, s. Default 1.0.
    pub startup_s: f64,
    /// A sample whose norm differs from `gravity_mps2` by more than this is not used, m/s².
    /// Default 20.0: with the world-frame average, linear acceleration averages out instead
    /// of being rejected, and only gross readings (impacts) are dropped.
    pub norm_tolerance_mps2: f64,
    /// A sample that differs from the low-passed world-frame accelerometer by more than this
    /// is not used, m/s² (the paper's "differ significantly from the previous
    /// measurements"). Default 20.0 (see `norm_tolerance_mps2`).
    pub change_threshold_mps2: f64,
    /// Time constant of the low-pass the change test compares against, s. Default 0.1.
    pub change_time_constant_s: f64,
    /// Expected magnitude of gravity, m/s². Default 9.80665.
    pub gravity_mps2: f64,
    /// Time constant of the world-frame average of the accelerometer that the tilt error is
    /// measured on, s; 0 measures it on each sample as the paper's eq. 10 does. Linear
    /// acceleration averages out in the world frame (eq. 9), so the average stays close to
    /// gravity through fast motion (beyond the paper). Default 3.0 (tuned on BROAD).
    pub average_time_constant_s: f64,
}

impl Default for TiltParams {
    fn default() -> Self {
        Self {
            time_constant_s: 1.0,
            startup_time_constant_s: 0.2,
            startup_s: 1.0,
            norm_tolerance_mps2: 20.0,
            change_threshold_mps2: 20.0,
            change_time_constant_s: 0.1,
            gravity_mps2: STANDARD_GRAVITY,
            average_time_constant_s: 3.0,
        }
    }
}

impl TiltParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("tilt.time_constant_s", self.time_constant_s)?;
        require_positive("tilt.startup_time_constant_s", self.startup_time_constant_s)?;
        require_non_negative("tilt.startup_s", self.startup_s)?;
        require_positive("tilt.norm_tolerance_mps2", self.norm_tolerance_mps2)?;
        require_positive("tilt.change_threshold_mps2", self.change_threshold_mps2)?;
        require_positive("tilt.change_time_constant_s", self.change_time_constant_s)?;
        require_positive("tilt.gravity_mps2", self.gravity_mps2)?;
        require_non_negative("tilt.average_time_constant_s", self.average_time_constant_s)
    }
}

/// What tilt correction remembers between samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TiltState {
    /// Low-passed world-frame accelerometer, m/s² (`None` before the first good sample).
    pub filtered_accel_world: Option<Vector3<f64>>,
    /// Time since the start, s (drives the start-up phase).
    pub elapsed_s: f64,
    /// Tilt error φ of the last sample, rad.
    pub error_rad: f64,
    /// The rotation vector the last sample applied, rad, world frame (zero if unused).
    pub last_correction_world: Vector3<f64>,
    /// World-frame average of the accelerometer, m/s² (see `average_time_constant_s`).
    pub averaged_accel_world: Option<Vector3<f64>>,
}

impl Default for TiltState {
    fn default() -> Self {
        Self { filtered_accel_world: None, elapsed_s: 0.0, error_rad: 0.0, last_correction_world: Vector3::zeros(), averaged_accel_world: None }
    }
}

/// Why a sample was or was not used for tilt correction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TiltVerdict {
    /// Used: the estimate was corrected.
    Used,
    /// Not used: norm too far from g.
    NormRejected,
    /// Not used: too different from the recent accelerometer.
    ChangeRejected,
}

/// The tilt error angle `φ = ∠(â, up)` (rad) and the unit tilt axis `â × up` for a
/// world-frame accelerometer `â`; the axis is `None` when there is no tilt to correct.
#[inline]
pub fn tilt_error(accel_world: &Vector3<f64>) -> (f64, Option<Vector3<f64>>) {
    let norm = accel_world.norm();
    let axis = Vector3::new(accel_world.y, -accel_world.x, 0.0); // â × (0, 0, 1)
    let axis_norm = axis.norm();
    let angle = math::atan2(axis_norm, accel_world.z);
    if axis_norm <= 1e-12 * norm.max(1e-300) {
        (angle, None)
    } else {
        (angle, Some(axis / axis_norm))
    }
}

/// Applies one accelerometer sample (finite, non-zero, unsaturated; m/s², sensor frame) to
/// `world_from_sensor` over `dt_s`, returning the corrected estimate and the verdict.
pub fn correct(
    params: &TiltParams,
    state: &mut TiltState,
    world_from_sensor: &UnitQuaternion<f64>,
    accel: &Vector3<f64>,
    dt_s: f64,
) -> (UnitQuaternion<f64>, TiltVerdict) {
    state.elapsed_s += dt_s;
    state.last_correction_world = Vector3::zeros();
    let accel_world = world_from_sensor * accel; // eq. 8
    let measured = if params.average_time_constant_s > 0.0 {
        let average = state.averaged_accel_world.get_or_insert(accel_world);
        *average += (accel_world - *average) * math::gain_from_time_constant(dt_s, params.average_time_constant_s);
        *average
    } else {
        accel_world
    };
    let (angle, axis) = tilt_error(&measured);
    state.error_rad = angle;

    let filtered = state.filtered_accel_world.get_or_insert(accel_world);
    let change = (accel_world - *filtered).norm();
    *filtered += (accel_world - *filtered) * math::gain_from_time_constant(dt_s, params.change_time_constant_s);

    if (accel.norm() - params.gravity_mps2).abs() > params.norm_tolerance_mps2 {
        return (*world_from_sensor, TiltVerdict::NormRejected);
    }
    if change > params.change_threshold_mps2 {
        return (*world_from_sensor, TiltVerdict::ChangeRejected);
    }
    let Some(axis) = axis else {
        return (*world_from_sensor, TiltVerdict::Used);
    };
    let time_constant = if state.elapsed_s < params.startup_s {
        params.startup_time_constant_s
    } else {
        params.time_constant_s
    };
    let step = math::gain_from_time_constant(dt_s, time_constant) * angle; // eq. 10: α φ
    state.last_correction_world = axis * step;
    let half = 0.5 * step;
    let s = math::sin(half);
    let correction = UnitQuaternion::new_normalize(Quaternion::new(math::cos(half), axis.x * s, axis.y * s, 0.0));
    // The average is expressed in the estimated world frame, which the correction turns.
    if let Some(average) = state.averaged_accel_world.as_mut() {
        *average = correction * *average;
    }
    (UnitQuaternion::new_normalize((correction * world_from_sensor).into_inner()), TiltVerdict::Used)
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE_TOLERANCE: f64 = 1e-9;

    #[test]
    fn tilt_error_of_a_tipped_reading() {
        // Gravity seen 0.1 rad away from up, tipped towards +x: the axis â × up is −y.
        let a = Vector3::new(math::sin(0.1), 0.0, math::cos(0.1)) * 9.81;
        let (angle, axis) = tilt_error(&a);
        assert!((angle - 0.1).abs() < ANGLE_TOLERANCE);
        let axis = axis.unwrap();
        assert!((axis - Vector3::new(0.0, -1.0, 0.0)).norm() < ANGLE_TOLERANCE);
        // Rotating â about the axis by the angle brings it up.
        let up = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), angle) * a;
        assert!((up.normalize() - Vector3::z()).norm() < ANGLE_TOLERANCE);
    }

    #[test]
    fn correction_converges_with_the_time_constant() {
        let params = TiltParams { startup_s: 0.0, ..TiltParams::default() };
        let mut state = TiltState::default();
        let initial = 0.2;
        let mut q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), initial);
        let accel = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        let dt = 0.001;
        let steps = (params.time_constant_s / dt) as usize;
        for _ in 0..steps {
            q = correct(&params, &mut state, &q, &accel, dt).0;
        }
        // After one time constant the error is e⁻¹ of the start (first order).
        let remaining = q.angle();
        let expected = initial * math::exp(-1.0);
        assert!((remaining - expected).abs() < 1e-3 * initial, "{remaining} vs {expected}");
    }

    #[test]
    fn gating_rejects_a_spike() {
        let params = TiltParams { norm_tolerance_mps2: 2.0, change_threshold_mps2: 2.0, ..TiltParams::default() };
        let mut state = TiltState::default();
        let q = UnitQuaternion::identity();
        let rest = Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
        for _ in 0..100 {
            assert_eq!(correct(&params, &mut state, &q, &rest, 0.001).1, TiltVerdict::Used);
        }
        let spike = Vector3::new(3.0, 0.0, STANDARD_GRAVITY);
        let (after, verdict) = correct(&params, &mut state, &q, &spike, 0.001);
        assert_eq!(verdict, TiltVerdict::ChangeRejected);
        assert_eq!(after, q);
        let heavy = Vector3::new(0.0, 0.0, 2.0 * STANDARD_GRAVITY);
        assert_eq!(correct(&params, &mut state, &q, &heavy, 0.001).1, TiltVerdict::NormRejected);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = TiltParams { time_constant_s: -1.0, ..TiltParams::default() };
        assert_eq!(
            params.validate(),
            Err(Error::InvalidParameter { field: "tilt.time_constant_s", reason: "must be finite and > 0" })
        );
    }
}
