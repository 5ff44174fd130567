//! The magnetometer's delay behind the gyro, learned from the heading innovations (beyond
//! the paper).
//!
//! ## Model
//! A magnetometer reading `m` taken with the gyro reading of time `t` was measured `d`
//! seconds earlier (filters and buses differ between the two sensors: BROAD's readings lag
//! the gyro's by about 2.5 samples at 286 Hz, 9 ms). It belongs to the orientation
//! `q(t − d) = q(t) ⊗ exp(−ω d)` (ω the calibrated sensor-frame rate), so it is brought into
//! the world frame as `f = q(t) ⊗ exp(−ω d̂) ⊗ m` with the estimate `d̂`.
//!
//! With the residual `δ = d − d̂` the world-frame field is turned by `ω_w δ` (`ω_w = q ω`),
//! `f ≈ f₀ + δ (ω_w × f₀)`, and its heading `θ = atan2(f_y, f_x)` by `δ g` with
//!
//! `g = (f_x h_y − f_y h_x) / (f_x² + f_y²)`, `h = ω_w × f`
//!
//! (rad per second of delay). Under a steep field (BROAD's dip is 70°) a turn about a
//! horizontal axis tips the large vertical part into the horizontal: `g` reaches `2.7 |ω|`,
//! so 9 ms at 10 rad/s moves the heading by 14°. The yaw innovation `ε` of a used reading
//! is then `ε = ε₀ + δ g`, where `ε₀` (drift, noise, residual calibration error) does not
//! follow the sign of the rotation rate, so `δ` is observed by regression on `g`: a scalar
//! Kalman filter over `d` (a random walk of `random_walk_s` per √s), measurement noise
//! `noise_rad`, each innovation clamped to ±3 `noise_rad` so that a disturbed reading that
//! slipped through does not throw the estimate. `d̂` stays within ±`max_s`. A slow head says
//! nothing about `d` (`g ≈ 0`) and its heading is not hurt by it; a fast one teaches it
//! within seconds.

use crate::error::{require_non_negative, require_positive};
use crate::Error;
use nalgebra::{UnitQuaternion, Vector3};

/// Parameters of the magnetometer delay estimate. Units in the names.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagDelayParams {
    /// The delay assumed at the start (without learning: throughout), s. Default 0.00875
    /// (BROAD's IMU, 2.5 samples at 286 Hz, as the optical reference shows it; chosen by
    /// `otolith bench broad --cv` over 0, 5, 8.75 and 12.5 ms).
    pub initial_s: f64,
    /// Learn the delay from the heading innovations. Default false: on BROAD it learns
    /// 11–14 ms on the undisturbed trials where the optical reference says 9 ms, and is
    /// thrown by the magnet trials' disturbed readings (see `docs/method.md`).
    pub learn: bool,
    /// Prior spread of the delay, s. Default 0.01.
    pub prior_sigma_s: f64,
    /// Spread of a used reading's heading innovation that is not delay, rad. Default 0.05.
    pub noise_rad: f64,
    /// Random walk of the delay, s per √s. Default 1e-4.
    pub random_walk_s: f64,
    /// The estimate stays within ±this, s. Default 0.05.
    pub max_s: f64,
}

impl Default for MagDelayParams {
    fn default() -> Self {
        Self { initial_s: 0.00875, learn: false, prior_sigma_s: 0.01, noise_rad: 0.05, random_walk_s: 1e-4, max_s: 0.05 }
    }
}

impl MagDelayParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("mag_delay.max_s", self.max_s)?;
        if !(self.initial_s.abs() <= self.max_s) {
            return Err(Error::InvalidParameter { field: "mag_delay.initial_s", reason: "must be within ±max_s" });
        }
        require_positive("mag_delay.prior_sigma_s", self.prior_sigma_s)?;
        require_positive("mag_delay.noise_rad", self.noise_rad)?;
        require_non_negative("mag_delay.random_walk_s", self.random_walk_s)
    }
}

/// The delay estimate `d̂` and its variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagDelayState {
    /// Estimated delay of the magnetometer behind the gyro, s.
    pub delay_s: f64,
    /// Its variance, s².
    pub variance_s2: f64,
}

impl MagDelayState {
    /// The prior of `params`.
    pub fn new(params: &MagDelayParams) -> Self {
        Self { delay_s: params.initial_s, variance_s2: params.prior_sigma_s * params.prior_sigma_s }
    }

    /// Learns from the yaw innovation `error_rad` (ε) of a used reading `mag` (µT, sensor
    /// frame, turned back by the current `d̂`) under the estimate `world_from_sensor`, with
    /// the calibrated sensor-frame rate `rate` (rad/s), `interval_s` after the previous
    /// reading. Without `learn` it returns at once: the two rotations into the world frame
    /// (about 80 instructions a reading) are made only when the delay is learned.
    #[inline]
    pub fn observe(
        &mut self,
        params: &MagDelayParams,
        world_from_sensor: &UnitQuaternion<f64>,
        mag: &Vector3<f64>,
        rate: &Vector3<f64>,
        error_rad: f64,
        interval_s: f64,
    ) {
        if params.learn {
            self.learn(params, world_from_sensor, mag, rate, error_rad, interval_s);
        }
    }

    /// [`MagDelayState::observe`] when learning: out of line, so that the test of `learn` is
    /// all that a used reading pays without it.
    #[inline(never)]
    fn learn(
        &mut self,
        params: &MagDelayParams,
        world_from_sensor: &UnitQuaternion<f64>,
        mag: &Vector3<f64>,
        rate: &Vector3<f64>,
        error_rad: f64,
        interval_s: f64,
    ) {
        let field_world = world_from_sensor * mag;
        let rate_world = world_from_sensor * rate;
        let horizontal_squared = field_world.x * field_world.x + field_world.y * field_world.y;
        if !(horizontal_squared > 0.0) || !error_rad.is_finite() {
            return;
        }
        let h = rate_world.cross(&field_world);
        let g = (field_world.x * h.y - field_world.y * h.x) / horizontal_squared;
        if !g.is_finite() {
            return;
        }
        let walk = params.random_walk_s * params.random_walk_s * interval_s;
        let prior = (self.variance_s2 + walk).min(params.prior_sigma_s * params.prior_sigma_s);
        let noise = params.noise_rad * params.noise_rad;
        let gain = prior * g / (g * g * prior + noise);
        let innovation = error_rad.clamp(-3.0 * params.noise_rad, 3.0 * params.noise_rad);
        self.delay_s = (self.delay_s + gain * innovation).clamp(-params.max_s, params.max_s);
        self.variance_s2 = (1.0 - gain * g) * prior;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gyro_integration;

    const FIELD: Vector3<f64> = Vector3::new(0.0, 15.0, -41.0); // BROAD's: 44 µT, dip 70°

    fn heading(f: &Vector3<f64>) -> f64 {
        f.y.atan2(f.x)
    }

    #[test]
    fn the_heading_sensitivity_is_the_derivative_of_the_heading_with_the_delay() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7);
        let rate = Vector3::new(4.0, -2.0, 1.0);
        let m = q.inverse() * FIELD;
        let h = 1e-6;
        let f = |d: f64| q * (gyro_integration::exp(&(-d * rate)) * m);
        let numeric = (heading(&f(-h)) - heading(&f(h))) / (2.0 * h);
        let fw = f(0.0);
        let hv = (q * rate).cross(&fw);
        let g = (fw.x * hv.y - fw.y * hv.x) / (fw.x * fw.x + fw.y * fw.y);
        // The residual δ = d − d̂ turns the field by +ω δ: the heading moves by −∂θ/∂d̂.
        assert!((numeric - g).abs() < 1e-6 * g.abs().max(1.0), "{numeric} vs {g}");
    }

    #[test]
    fn a_delay_is_learned_from_fast_turns_and_slow_ones_leave_it() {
        let params = MagDelayParams { learn: true, ..MagDelayParams::default() };
        let true_delay = 0.009;
        let mut state = MagDelayState::new(&params);
        let dt = 1.0 / 286.0;
        let mut q = UnitQuaternion::identity();
        let mut history = std::vec::Vec::new();
        for k in 0..(20.0 / dt) as usize {
            let t = k as f64 * dt;
            let rate = Vector3::new(8.0 * (2.0 * t).sin(), 6.0 * (1.3 * t).cos(), 3.0 * (0.7 * t).sin());
            q = q * gyro_integration::exp(&(rate * dt));
            history.push(q);
            let lag = (true_delay / dt).round() as usize;
            let Some(old) = history.len().checked_sub(lag + 1).map(|i| history[i]) else { continue };
            let m = old.inverse() * FIELD;
            let mag = gyro_integration::exp(&(-state.delay_s * rate)) * m;
            let error = crate::math::wrap_angle(heading(&(q * mag)) - heading(&FIELD));
            state.observe(&params, &q, &mag, &rate, error, dt);
        }
        let learned = state.delay_s;
        assert!((learned - (true_delay / dt).round() * dt).abs() < 1e-3, "learned {learned} s");
        // Held still, the estimate does not move.
        let before = state.delay_s;
        for _ in 0..1000 {
            state.observe(&params, &q, &(q.inverse() * FIELD), &Vector3::zeros(), 0.02, dt);
        }
        assert_eq!(state.delay_s, before);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = MagDelayParams { initial_s: 1.0, ..MagDelayParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "mag_delay.initial_s", .. })));
    }
}
