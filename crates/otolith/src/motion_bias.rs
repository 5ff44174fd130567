//! Gyro bias during motion, from the tilt corrections (beyond the paper, which learns the
//! bias at rest only, sec. III).
//!
//! Model: after the calibration of [`crate::gyro_calibration`] the gyro keeps a residual
//! bias `b` (rad/s, sensor frame). The estimate integrates `ω − b̂`, so it turns by
//! `R (b − b̂)` per second beyond the head's motion (world frame; `R` is the rotation
//! matrix of `world_from_sensor`). Tilt correction ([`crate::tilt`]) gives the estimate the
//! inclination of the gravity low-passed in the almost-inertial frame (low-pass `LP`, time
//! constant τ, [`crate::low_pass`]), so the correction `c` it applies (a horizontal
//! world-frame rotation vector, rad, made every `Δt_c` = tilt's `correction_interval_s`)
//! answers that drift *through the low-pass*:
//!
//! ```text
//! −c_xy/Δt_c = LP(R (b − b̂))_xy + n = LP(R)_xy b − LP(R b̂)_xy + n
//! z := −c_xy/Δt_c + LP(R b̂)_xy = H b + n,          H = LP(R)_xy  (2×3)
//! ```
//!
//! where `n` is what linear acceleration and gyro scale errors leave after the low-pass.
//! `z` measures the bias *now*: the low-pass's memory of the estimate's own earlier values
//! is taken out (`LP(R b̂)`), so learning adds no delay to the loop, and the drift is mapped
//! to the sensor frame through the orientations the low-pass remembers (`LP(R)`), not the
//! present one. During fast rotation `LP(R)` averages many orientations and shrinks, so the
//! corrections say little about the bias, as they should (the drift of a constant bias then
//! cancels itself); no rate gate is needed. The world-vertical component is not observed,
//! but it changes as the head turns.
//!
//! Estimator: a Kalman filter over `b` (random walk). `n` is low-passed, correlated over
//! about 2τ, so its spread σ (`noise_rad_s`) counts as white noise of density `σ²·2τ`:
//! per correction `r = σ²·2τ/Δt_c`. The random walk's density `q = σ²·2τ/T²` makes a fully
//! observed axis follow the bias with time constant `T` (`time_constant_s`) in steady
//! state (continuous-time gain `√(q/r_density)` = 1/T); with the prior spread σ₀
//! (`initial_sigma_rad_s`, also the cap of each axis' variance) it learns faster at first.
//! A gyro scale error `s` (`scale_error`) makes a turn at rate ω drift by up to `s·ω`,
//! which is not bias: the spread becomes `√(σ² + s²·LP(|ω|²))`. The estimate is bounded
//! by `max_bias_rad_s`.
//!
//! The vertical part. The rate correction subtracts `b̂`; its part along the world vertical
//! in the sensor frame, `u = Rᵀẑ`, turns the heading only, and the tilt corrections never
//! see it: `b̂·u` moves only through the correlations that the head's earlier turns left
//! in the covariance, and with them the noise of the tilt corrections, which the model's
//! white-noise assumption makes overconfident. Where the magnetometer gives a heading
//! reference and the bias is known from rest at the present temperature
//! ([`crate::gyro_calibration::GyroCalibration::knows_bias`]), that part is mostly the
//! filter's noise, and the yaw loop follows the drift it makes with its lag (τ_yaw × the
//! drift rate: on the simulator's stand-ins a 0.02–0.03 °/s drift, 0.4–0.8° of heading).
//! So while yaw corrects the heading ([`crate::yaw::YawState::corrects_heading`]) and the
//! bias is known there, the correction is `b̂ − (u·b̂) u` (`vertical_while_yaw_corrects` =
//! false, the default). Otherwise the whole `b̂` is applied: in 6D and while the
//! magnetometer is disturbed or absent the gyro carries the heading, and where rest never
//! taught the bias (a device warming up while the head keeps moving: the simulator's
//! seated session goes from 25 to 30 °C with 1 s of rest) the motion estimate is the only
//! knowledge of it, its vertical part included. The filter itself is unchanged: the
//! measurement sees only `LP(R b̂)_xy`, and `R (u·b̂) u = (u·b̂) ẑ` has no horizontal
//! part. `u` is taken after each step (every `interval_s`: the head turns by at most a
//! few degrees in between).
//!
//! At rest the bias table learns the whole bias with time constant `bias_time_constant_s`;
//! the motion estimate then decays with the same gain, so that their sum follows the rest
//! readings as the table alone would, and so does its variance.
//!
//! Rate: the filter steps every `interval_s` (default 50 ms; the schedule of
//! [`crate::interval`]), not at every sample or tilt correction: the tilt corrections made
//! since the last step are summed into one measurement, `c` over the `Δt_c` they answer
//! together (the corrections add, the drift they answer is one; `r` above is for that
//! `Δt_c`, so the information is the same); `LP(R)`, `LP(R b̂)` (cutoff `√2/τ` rad/s, far
//! below the step rate) take the orientation of the step's sample, `LP(|ω|²)` the mean over
//! the step; the random walk and the rest decays are those of the step's seconds. All
//! constants are in seconds, so the estimate does not depend on the sample rate.

use crate::error::require_positive;
use crate::low_pass::{LowPass, LowPassCoefficients};
use crate::Error;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, UnitQuaternion, Vector2, Vector3};

const DEGREE: f64 = core::f64::consts::PI / 180.0;

/// Parameters of the motion bias estimate. Units in the names.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionBiasParams {
    /// Steady-state time constant `T` with which a fully observed axis follows the bias, s;
    /// `None` disables the estimate. Default 10 s (chosen by cross-validation on BROAD,
    /// `otolith bench broad --cv`, over off, 10, 20 and 40 s).
    pub time_constant_s: Option<f64>,
    /// Spread σ of the correction rate that is not bias (low-passed linear acceleration,
    /// gyro scale error), rad/s. Default 0.1 °/s.
    pub noise_rad_s: f64,
    /// Prior spread σ₀ of the residual bias, and the largest spread of each axis, rad/s.
    /// Default 0.5 °/s.
    pub initial_sigma_rad_s: f64,
    /// Largest bias the estimate may reach, rad/s. Default 0.035 (2 °/s).
    pub max_bias_rad_s: f64,
    /// Relative gyro scale error `s` that remains after calibration: a turn at rate ω
    /// drifts by up to `s·ω`, which is not bias, so the measurement spread is
    /// `√(σ² + s²·LP(|ω|²))`. Default 0 (chosen by cross-validation over 0, 0.003 and
    /// 0.01: the drift a fast turn leaves is mostly learned usefully).
    pub scale_error: f64,
    /// Interval at which the filter steps, taking the tilt corrections made since its last
    /// step as one measurement, s; 0 steps at every sample. Default 0.05 (2–3 tilt
    /// corrections of 20 ms; the filter follows with time constants of seconds).
    pub interval_s: f64,
    /// Whether the estimate's part about the world vertical is subtracted while the
    /// magnetometer corrects the heading and the bias is known from rest (module doc, "The
    /// vertical part": tilt corrections cannot see it, so there it is mostly the filter's
    /// noise). Default false (chosen by cross-validation on BROAD over false and true).
    pub vertical_while_yaw_corrects: bool,
}

impl Default for MotionBiasParams {
    fn default() -> Self {
        Self {
            time_constant_s: Some(10.0),
            noise_rad_s: 0.1 * DEGREE,
            initial_sigma_rad_s: 0.5 * DEGREE,
            max_bias_rad_s: 0.035,
            scale_error: 0.0,
            interval_s: 0.05,
            vertical_while_yaw_corrects: false,
        }
    }
}

impl MotionBiasParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(tau) = self.time_constant_s {
            require_positive("motion_bias.time_constant_s", tau)?;
        }
        require_positive("motion_bias.noise_rad_s", self.noise_rad_s)?;
        require_positive("motion_bias.initial_sigma_rad_s", self.initial_sigma_rad_s)?;
        crate::error::require_non_negative("motion_bias.max_bias_rad_s", self.max_bias_rad_s)?;
        crate::error::require_non_negative("motion_bias.scale_error", self.scale_error)?;
        crate::error::require_non_negative("motion_bias.interval_s", self.interval_s)
    }
}

/// What one sample tells the motion bias estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Evidence {
    /// Tilt correction applied this world-frame rotation vector, rad, answering the drift
    /// of the last `over_s` seconds (since its previous correction).
    Correction {
        /// The rotation vector, rad, world frame.
        world: Vector3<f64>,
        /// The seconds it answers, > 0.
        over_s: f64,
    },
    /// At rest: the bias table learns with this time constant, s (its gain over Δt is
    /// `1 − exp(−Δt/τ_bias)`; the estimate decays by `exp(−Δt/τ_bias)`).
    Rest {
        /// The table's time constant τ_bias, s.
        time_constant_s: f64,
    },
    /// Nothing to learn (the low-passes still advance).
    Nothing,
}

/// The motion bias estimate and what it remembers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBiasState {
    /// The estimated residual bias `b̂`, rad/s, sensor frame; subtracted from the calibrated
    /// gyro.
    pub bias: Vector3<f64>,
    /// What the rate correction subtracts, rad/s, sensor frame: `bias`, or `b̂ − (u·b̂) u`
    /// (without its part about the world vertical `u`) while yaw corrects the heading and
    /// the bias is known from rest (module doc). Set from `bias` after each step
    /// ([`MotionBiasState::set_applied_bias`]).
    pub applied_bias: Vector3<f64>,
    /// Its covariance, (rad/s)².
    pub covariance: Matrix3<f64>,
    /// `H = LP(R)_xy`: the low-pass of the rotation matrix's x and y rows, the only ones the
    /// measurement uses (the low-pass works element by element, so these are those of
    /// `LP(R)`, without the third row's cost).
    pub rotation: LowPass<Matrix2x3<f64>>,
    /// `LP(R b̂)_xy`, rad/s, world frame (horizontal components, as `rotation`).
    pub bias_world: LowPass<Vector2<f64>>,
    /// `LP(|ω|²)`, (rad/s)².
    pub rate_sq: LowPass<f64>,
    /// Low-pass coefficients for the last step's length.
    pub coefficients: Option<LowPassCoefficients>,
    /// Seconds since the last step.
    pub pending_s: f64,
    /// `Σ |ω|² Δt` since the last step, rad²/s.
    pub pending_rate_sq: f64,
    /// Seconds at rest since the last step, and the bias table's time constant then: the
    /// step decays the estimate by `exp(−pending_rest_s/τ_bias)`, the product of the
    /// samples' decays, computed once.
    pub pending_rest_s: f64,
    /// See `pending_rest_s`.
    pub rest_time_constant_s: f64,
    /// The sum of the tilt corrections (world-frame rotation vectors, rad) since the last
    /// step, and the seconds of drift they answer (0: none).
    pub pending_correction: Vector3<f64>,
    /// See `pending_correction`.
    pub pending_correction_s: f64,
}

impl MotionBiasState {
    /// No bias, the prior spread.
    pub fn new(params: &MotionBiasParams) -> Self {
        Self {
            bias: Vector3::zeros(),
            applied_bias: Vector3::zeros(),
            covariance: Matrix3::identity() * (params.initial_sigma_rad_s * params.initial_sigma_rad_s),
            rotation: LowPass::new(Matrix2x3::zeros()),
            bias_world: LowPass::new(Vector2::zeros()),
            rate_sq: LowPass::new(0.0),
            coefficients: None,
            pending_s: 0.0,
            pending_rate_sq: 0.0,
            pending_rest_s: 0.0,
            rest_time_constant_s: 1.0,
            pending_correction: Vector3::zeros(),
            pending_correction_s: 0.0,
        }
    }

    /// One sample over `dt_s` > 0: `world_from_sensor` is the estimate after this sample's
    /// tilt correction, `rate` the calibrated gyro (rad/s), `average_time_constant_s` the
    /// tilt low-pass' τ. The filter steps (low-passes, random walk, rest decay, and the
    /// measurement of the tilt corrections since the last step) every `params.interval_s`;
    /// in between a sample only adds to sums. Returns whether it stepped (then
    /// [`MotionBiasState::set_applied_bias`] is due); never with the estimate off.
    // The sums inlined into the one per-sample call site; the step, at one sample in
    // several, is not (the call's register saves cost about 20 instructions, docs/speed.md).
    #[inline(always)]
    pub fn update(
        &mut self,
        params: &MotionBiasParams,
        average_time_constant_s: f64,
        world_from_sensor: &UnitQuaternion<f64>,
        rate: &Vector3<f64>,
        evidence: Evidence,
        dt_s: f64,
    ) -> bool {
        let Some(time_constant_s) = params.time_constant_s else { return false };
        self.pending_s += dt_s;
        self.pending_rate_sq += rate.norm_squared() * dt_s;
        match evidence {
            Evidence::Correction { world, over_s } => {
                self.pending_correction += world;
                self.pending_correction_s += over_s;
            }
            Evidence::Rest { time_constant_s } => {
                self.pending_rest_s += dt_s;
                self.rest_time_constant_s = time_constant_s;
            }
            Evidence::Nothing => {}
        }
        let complete = crate::interval::is_complete(self.pending_s, params.interval_s, dt_s);
        if complete {
            self.step_and_measure(params, average_time_constant_s, time_constant_s, world_from_sensor);
        }
        complete
    }

    /// The step at the end of an interval, and the measurement of its tilt corrections.
    #[inline(never)]
    fn step_and_measure(
        &mut self,
        params: &MotionBiasParams,
        average_time_constant_s: f64,
        time_constant_s: f64,
        world_from_sensor: &UnitQuaternion<f64>,
    ) {
        self.step(params, average_time_constant_s, time_constant_s, world_from_sensor);
        let over_s = core::mem::take(&mut self.pending_correction_s);
        if over_s <= 0.0 {
            return;
        }
        let correction_world = core::mem::take(&mut self.pending_correction);
        self.measure(params, average_time_constant_s, &correction_world, over_s);
        // Checked after a measurement only: a step alone keeps finite values finite (it adds
        // the finite random walk and scales by rest decays in [0, 1]).
        if !(self.covariance.iter().all(|x| x.is_finite()) && crate::sample::is_finite3(&self.bias)) {
            // Cannot happen with finite inputs (the innovation's covariance is at least the
            // measurement noise); never let it reach the estimate.
            *self = Self::new(params);
        }
    }

    /// Sets `applied_bias` after a step: the whole estimate `with_vertical`, else without
    /// its part about the world vertical `u = Rᵀẑ` of `world_from_sensor` (module doc).
    #[inline(never)]
    pub fn set_applied_bias(&mut self, world_from_sensor: &UnitQuaternion<f64>, with_vertical: bool) {
        self.applied_bias = if with_vertical {
            self.bias
        } else {
            let up = world_from_sensor.inverse_transform_vector(&Vector3::z());
            self.bias - up * up.dot(&self.bias)
        };
    }

    /// Advances the low-passes (with the orientation of this sample and the mean `|ω|²`),
    /// the random walk and the rest decay over the pending seconds.
    fn step(&mut self, params: &MotionBiasParams, tau: f64, time_constant_s: f64, world_from_sensor: &UnitQuaternion<f64>) {
        let dt_s = core::mem::take(&mut self.pending_s);
        let rate_sq = core::mem::take(&mut self.pending_rate_sq) / dt_s;
        let rest_s = core::mem::take(&mut self.pending_rest_s);
        let c = *self.coefficients.insert(LowPassCoefficients::for_dt(self.coefficients, tau, dt_s));
        let rotation: Matrix2x3<f64> = world_from_sensor.to_rotation_matrix().into_inner().fixed_rows::<2>(0).into_owned();
        self.rotation.update(&c, tau, rotation, dt_s);
        self.bias_world.update(&c, tau, rotation * self.bias, dt_s);
        self.rate_sq.update(&c, tau, rate_sq, dt_s);

        // Random walk, each axis' variance capped at the prior.
        let noise_density = params.noise_rad_s * params.noise_rad_s * 2.0 * tau;
        let walk = noise_density / (time_constant_s * time_constant_s) * dt_s;
        let cap = params.initial_sigma_rad_s * params.initial_sigma_rad_s;
        for axis in 0..3 {
            if self.covariance[(axis, axis)] < cap {
                self.covariance[(axis, axis)] += walk;
            }
        }
        if rest_s > 0.0 {
            let keep = 1.0 - crate::math::gain_from_time_constant(rest_s, self.rest_time_constant_s);
            self.bias *= keep;
            self.covariance *= keep * keep;
        }
    }

    /// The Kalman update for a tilt correction answering `over_s` seconds of drift.
    fn measure(&mut self, params: &MotionBiasParams, tau: f64, correction_world: &Vector3<f64>, over_s: f64) {
        let (Some(low_rotation), Some(low_bias_world), Some(low_rate_sq)) =
            (self.rotation.output, self.bias_world.output, self.rate_sq.output)
        else {
            return;
        };
        let h = low_rotation;
        let z = Vector2::new(-correction_world.x, -correction_world.y) / over_s + low_bias_world;
        let innovation = z - h * self.bias;
        let ph: Matrix3x2<f64> = self.covariance * h.transpose();
        let spread_sq =
            params.noise_rad_s * params.noise_rad_s + params.scale_error * params.scale_error * low_rate_sq.max(0.0);
        let s = h * ph + Matrix2::identity() * (spread_sq * 2.0 * tau / over_s);
        let Some(s_inverse) = s.try_inverse() else { return };
        let gain = ph * s_inverse;
        let bias = self.bias + gain * innovation;
        let covariance = self.covariance - gain * ph.transpose();
        self.covariance = (covariance + covariance.transpose()) * 0.5;
        let norm = bias.norm();
        self.bias = if norm > params.max_bias_rad_s { bias * (params.max_bias_rad_s / norm) } else { bias };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Sample, Tracker, STANDARD_GRAVITY};

    /// The head keeps turning (never at rest) about an axis that wanders, with a gyro bias of
    /// about 0.5 °/s on every axis: the estimate finds the whole bias, the component along
    /// gravity included, since every sensor axis is horizontal at some time.
    #[test]
    fn a_constant_bias_is_found_while_the_head_turns() {
        const RATE_HZ: f64 = 200.0;
        const RELATIVE_TOLERANCE: f64 = 0.1;
        let bias = Vector3::new(0.010, -0.008, 0.006);
        let mut tracker = Tracker::new(crate::Params::default()).unwrap();
        let mut truth = UnitQuaternion::identity();
        let dt = 1.0 / RATE_HZ;
        for i in 0..(400.0 * RATE_HZ) as usize {
            let t = i as f64 * dt;
            let rate = Vector3::new((0.1 * t).sin(), (0.13 * t).cos(), 0.5 * (0.07 * t).sin()) * 0.3;
            truth *= UnitQuaternion::from_scaled_axis(rate * dt);
            let accel = truth.inverse() * Vector3::new(0.0, 0.0, STANDARD_GRAVITY);
            let output = tracker.update(&Sample { t_s: t, gyro: rate + bias, accel, mag: None, temperature_c: None });
            assert!(!output.diagnostics.at_rest);
        }
        let estimate = tracker.state().motion_bias.bias;
        assert!((estimate - bias).norm() < RELATIVE_TOLERANCE * bias.norm(), "{estimate:?}");
    }

    /// At rest the estimate hands over to the bias table: it decays with the table's gain.
    #[test]
    fn rest_decays_the_estimate() {
        let params = MotionBiasParams::default();
        let mut state = MotionBiasState::new(&params);
        state.bias = Vector3::new(0.01, 0.0, 0.0);
        let q = UnitQuaternion::identity();
        for _ in 0..100 {
            state.update(&params, 3.0, &q, &Vector3::zeros(), Evidence::Rest { time_constant_s: 2.0 }, 0.01);
        }
        // 1 s of rest at τ = 2 s.
        assert!((state.bias.x - 0.01 * (-0.5f64).exp()).abs() < 1e-12);
    }

    /// While yaw holds the heading (and rest taught the bias) the rate correction leaves out
    /// the estimate's part about the world vertical `u = Rᵀẑ` and keeps the rest; otherwise
    /// it is the whole estimate. The estimate itself is the same either way.
    #[test]
    fn the_vertical_part_is_left_to_the_heading_reference() {
        const TOLERANCE: f64 = 1e-15;
        let params = MotionBiasParams::default();
        let tilted = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
        let up = tilted.inverse_transform_vector(&Vector3::z());
        for with_vertical in [false, true] {
            let mut state = MotionBiasState::new(&params);
            state.bias = Vector3::new(0.01, -0.02, 0.03);
            // 0.1 s: two steps of `interval_s`, no measurement.
            for _ in 0..10 {
                if state.update(&params, 3.0, &tilted, &Vector3::zeros(), Evidence::Nothing, 0.01) {
                    state.set_applied_bias(&tilted, with_vertical);
                }
            }
            assert_eq!(state.bias, Vector3::new(0.01, -0.02, 0.03));
            if with_vertical {
                assert_eq!(state.applied_bias, state.bias);
            } else {
                assert!(state.applied_bias.dot(&up).abs() < TOLERANCE);
                assert!((state.applied_bias + up * up.dot(&state.bias) - state.bias).norm() < TOLERANCE);
            }
        }
    }
}
