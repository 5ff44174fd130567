//! The magnetometer's weight in the heading follows how far the field has departed from the
//! field its reference heading was made in (beyond the paper: its sec. VI corrects yaw with
//! a fixed gain, eq. 12).
//!
//! ## Why
//! Indoors the field is not the same everywhere. On BROAD's undisturbed trials the field
//! where the head rests (start and end) and where it moves differ by 8 % in magnitude, 2–3°
//! in dip and 2–4.5° in heading (against the optical reference; no calibration of the
//! magnetometer removes it: a full soft-iron, misalignment and hard-iron fit against the
//! true orientation leaves it). Such a field passes the disturbance test of
//! [`crate::yaw`] (10 %, 16°), and the reference heading, made where the head rested, then
//! pulls the heading by the difference — on the fast rotation trial 2.8° of heading wander
//! where the gyro alone drifts 0.6°. The heading part of such a change cannot be seen, but
//! its magnitude and dip parts can, and a local perturbation of the field `δB` changes all
//! three by comparable amounts: the larger the departure, the less the reference heading is
//! known to hold, and the longer the gyro should carry the heading.
//!
//! ## Model
//! With `B` (µT) and `δ` (rad) a used reading's magnitude and dip in the world frame, and Δt_mag
//! the time since the previous reading:
//!
//! * the *anchor* `(B_a, δ_a)` is the reference field's magnitude and dip when its heading
//!   was made (averaged over the reference's `anchor_s`, or the lasting field a rejection
//!   adopted); after a calibration that changes what readings say but keeps the reference
//!   heading, the mean of the readings over the first `smoothing_s` (T_s). It is then held
//!   (the reference's own magnitude and dip keep following the readings);
//! * `(B̄, δ̄) ← (B̄, δ̄) + a_s ((B, δ) − (B̄, δ̄))`, `a_s = 1 − exp(−Δt_mag/T_s)`: the
//!   readings' white noise averaged out;
//! * the departure `D = √((w_B (B̄ − B_a)/B_a)² + (δ̄ − δ_a)²)` (dimensionless: a relative
//!   magnitude change and an angle, both the size of `δB/B`; `w_B = magnitude_weight`);
//! * the yaw correction's time constant is `τ' = τ · max(1, D/D₀)^p`, `D₀ =
//!   reference_departure`, `p = exponent`, at most `max_scale` τ so that the gyro's drift
//!   stays bounded over a long session.
//!
//! `p = 2` is a one-state Kalman filter's: the reference heading's error grows like the
//! departure, `σ_h ∝ D`, and the steady-state gain of a heading random walk measured with an
//! error of variance σ_h² that more readings do not average away goes as `1/σ_h²`.
//!
//! The rate bound of the yaw correction is unchanged: it bounds how fast, this how much.
//!
//! With `correction_interval_s` > 0 (the default) the weight sees what the correction sees:
//! the interval's mean world-frame field ([`crate::yaw`], "Once per interval"), with
//! Δt_mag the interval's length.

use crate::error::require_positive;
use crate::{math, Error};

/// The default of `max_scale`: τ = 20 s grows to at most 2000 s.
pub const MAX_SCALE: f64 = 100.0;

/// Parameters of the magnetometer's weight; field paths `yaw.weight.<name>`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MagWeightParams {
    /// The departure D₀ of the field from the anchor up to which yaw correction keeps its
    /// time constant τ (dimensionless: relative magnitude and dip in rad); `None`: always τ.
    /// Default `None`.
    pub reference_departure: Option<f64>,
    /// Time constant T_s over which readings are averaged (and the anchor is made), s.
    /// Default 1.0.
    pub smoothing_s: f64,
    /// The exponent p of `τ' = τ · max(1, D/D₀)^p`. Default 2.0.
    pub exponent: f64,
    /// The weight w_B of the relative magnitude change in the departure D. Default 1.0.
    pub magnitude_weight: f64,
    /// The largest factor by which τ grows. Default 100 (τ = 20 s: at most 2000 s).
    pub max_scale: f64,
}

impl Default for MagWeightParams {
    fn default() -> Self {
        Self { reference_departure: None, smoothing_s: 1.0, exponent: 2.0, magnitude_weight: 1.0, max_scale: MAX_SCALE }
    }
}

impl MagWeightParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        if let Some(departure) = self.reference_departure {
            require_positive("yaw.weight.reference_departure", departure)?;
        }
        require_positive("yaw.weight.smoothing_s", self.smoothing_s)?;
        require_positive("yaw.weight.exponent", self.exponent)?;
        crate::error::require_non_negative("yaw.weight.magnitude_weight", self.magnitude_weight)?;
        if !(self.max_scale >= 1.0) {
            return Err(Error::InvalidParameter { field: "yaw.weight.max_scale", reason: "must be at least 1" });
        }
        Ok(())
    }
}

/// What the weight remembers between readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MagWeightState {
    /// The anchor's magnitude B_a (µT) and dip δ_a (rad), averaged while `anchor_age_s` <
    /// `smoothing_s`; `None` until the first reading.
    pub anchor: Option<[f64; 2]>,
    /// Time the anchor's readings span, s.
    pub anchor_age_s: f64,
    /// Readings averaged into the anchor.
    pub anchor_readings: u32,
    /// The smoothed magnitude B̄ (µT) and dip δ̄ (rad).
    pub smoothed: [f64; 2],
    /// The last departure D.
    pub departure: f64,
    /// The anchor is made from the next readings, not from the reference field.
    pub from_readings: bool,
}

impl MagWeightState {
    /// Starts again with the anchor from the reference field (a new reference, or a new
    /// field adopted): τ' returns to τ.
    pub fn restart(&mut self) {
        *self = Self::default();
    }

    /// Starts again with the anchor from the next readings (a new calibration that keeps
    /// the reference heading: the reference's magnitude and dip are then one reading's).
    pub fn restart_from_readings(&mut self) {
        *self = Self { from_readings: true, ..Self::default() };
    }

    /// Takes a used reading's world-frame magnitude (µT) and dip (rad), `interval_s` after
    /// the previous one, with the reference field's (`reference_shape`: magnitude, dip), and
    /// returns the factor `max(1, D/D₀)^p` (≤ `max_scale`) for τ.
    pub fn observe(
        &mut self,
        params: &MagWeightParams,
        magnitude_ut: f64,
        dip_rad: f64,
        reference_shape: [f64; 2],
        interval_s: f64,
    ) -> f64 {
        let Some(reference) = params.reference_departure else { return 1.0 };
        let reading = [magnitude_ut, dip_rad];
        let Some(anchor) = self.anchor.as_mut() else {
            self.smoothed = reading;
            self.departure = 0.0;
            if self.from_readings {
                self.anchor = Some(reading);
                self.anchor_readings = 1;
            } else {
                self.anchor = Some(reference_shape);
                self.anchor_age_s = params.smoothing_s;
            }
            return 1.0;
        };
        let gain = math::gain_from_time_constant(interval_s, params.smoothing_s);
        for (smoothed, value) in self.smoothed.iter_mut().zip(reading) {
            *smoothed += gain * (value - *smoothed);
        }
        if self.anchor_age_s < params.smoothing_s {
            // The anchor is the plain mean of the readings of its first T_s.
            self.anchor_age_s += interval_s;
            self.anchor_readings = self.anchor_readings.saturating_add(1);
            let weight = 1.0 / f64::from(self.anchor_readings);
            for (value, new) in anchor.iter_mut().zip(reading) {
                *value += weight * (new - *value);
            }
            return 1.0;
        }
        let magnitude = params.magnitude_weight * (self.smoothed[0] - anchor[0]) / anchor[0].max(1e-9);
        let dip = self.smoothed[1] - anchor[1];
        self.departure = math::sqrt(magnitude * magnitude + dip * dip);
        let ratio = self.departure / reference;
        if ratio <= 1.0 {
            return 1.0;
        }
        // (D/D₀)^p = exp(p ln(D/D₀))
        math::exp(params.exponent * math::ln(ratio)).min(params.max_scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INTERVAL_S: f64 = 0.01;
    const SCALE_TOLERANCE: f64 = 0.02;
    const FIELD_UT: f64 = 42.0;
    const DIP_RAD: f64 = 1.25;

    fn params() -> MagWeightParams {
        MagWeightParams { reference_departure: Some(0.02), ..MagWeightParams::default() }
    }

    /// Feeds `seconds` of readings `field(t)` (magnitude, dip); returns the last factor.
    fn feed(state: &mut MagWeightState, params: &MagWeightParams, seconds: f64, field: impl Fn(f64) -> (f64, f64)) -> f64 {
        let mut scale = 1.0;
        for k in 0..(seconds / INTERVAL_S).round() as usize {
            let (magnitude, dip) = field(k as f64 * INTERVAL_S);
            scale = state.observe(params, magnitude, dip, [FIELD_UT, DIP_RAD], INTERVAL_S);
        }
        scale
    }

    #[test]
    fn off_by_default() {
        let mut state = MagWeightState::default();
        for _ in 0..1000 {
            assert_eq!(state.observe(&MagWeightParams::default(), FIELD_UT * 2.0, 0.0, [FIELD_UT, DIP_RAD], INTERVAL_S), 1.0);
        }
    }

    #[test]
    fn the_field_of_the_anchor_keeps_tau_and_white_noise_is_averaged_out() {
        let params = params();
        let mut state = MagWeightState::default();
        // ±2 µT alternating reading to reading: a 5 % departure per reading, white.
        let scale = feed(&mut state, &params, 60.0, |t| {
            let sign = if ((t / INTERVAL_S).round() as i64) % 2 == 0 { 1.0 } else { -1.0 };
            (FIELD_UT + 2.0 * sign, DIP_RAD)
        });
        assert!((scale - 1.0).abs() < SCALE_TOLERANCE, "{scale}");
    }

    #[test]
    fn a_field_that_departed_lengthens_tau_by_the_squared_departure_ratio() {
        let params = params();
        let mut state = MagWeightState::default();
        feed(&mut state, &params, 5.0, |_| (FIELD_UT, DIP_RAD));
        // BROAD's motion volume: 8 % stronger, 0.04 rad less dip.
        let (magnitude, dip) = (0.08, 0.04);
        let scale = feed(&mut state, &params, 10.0, |_| (FIELD_UT * (1.0 + magnitude), DIP_RAD - dip));
        let expected = (magnitude * magnitude + dip * dip) / (0.02 * 0.02);
        assert!((scale / expected - 1.0).abs() < SCALE_TOLERANCE, "{scale} vs {expected}");
        // Back where the reference was made: τ again.
        let scale = feed(&mut state, &params, 10.0, |_| (FIELD_UT, DIP_RAD));
        assert!((scale - 1.0).abs() < SCALE_TOLERANCE, "{scale}");
        // A field far away is bounded.
        let scale = feed(&mut state, &params, 10.0, |_| (2.0 * FIELD_UT, DIP_RAD));
        assert_eq!(scale, MAX_SCALE);
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let params = MagWeightParams { reference_departure: Some(0.0), ..MagWeightParams::default() };
        assert!(matches!(params.validate(), Err(Error::InvalidParameter { field: "yaw.weight.reference_departure", .. })));
    }
}
