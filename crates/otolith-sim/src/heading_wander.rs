//! Heading wander against the ground truth: how far the heading moves from where it was
//! early in the session (issue 8's heading figure; also in Python as
//! `otolith.heading_drift`, for BROAD).
//!
//! `e(t)` is the signed heading error, the rotation about world up of
//! `estimate ⊗ truth*` (rad), unwrapped through ±π; the wander is `e(t) − ẽ`, with `ẽ` the
//! median of `e` over the window `[window_start_s, window_end_s]`; its RMS and largest
//! magnitude are taken over `t ≥ window_start_s`. A constant offset — a 6D heading's
//! arbitrary north, an uncalibrated magnetometer's — is not wander. Streaming: memory holds
//! only the window's samples.

use otolith::UnitQuaternion;
use std::f64::consts::{PI, TAU};

/// The window of the early median in `heading_eval` and the tests, s.
pub const WANDER_WINDOW_S: (f64, f64) = (5.0, 15.0);

/// Signed heading error of `estimate` against `truth`, rad in (−π, π].
pub fn signed_heading_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    let e = estimate * truth.inverse();
    let (w, z) = if e.w < 0.0 { (-e.w, -e.k) } else { (e.w, e.k) };
    2.0 * z.atan2(w)
}

/// `angle` wrapped into [−π, π).
pub fn wrap(angle: f64) -> f64 {
    angle - TAU * ((angle + PI) / TAU).floor()
}

/// The streaming wander of one session.
#[derive(Debug, Clone)]
pub struct HeadingWander {
    window: (f64, f64),
    unwrapped: Option<f64>,
    pending: Vec<f64>,
    median: Option<f64>,
    sum_squares: f64,
    max: f64,
    count: u64,
}

impl HeadingWander {
    /// A session whose early median is taken over `window` = (start, end), s.
    pub fn new(window: (f64, f64)) -> Self {
        Self { window, unwrapped: None, pending: Vec::new(), median: None, sum_squares: 0.0, max: 0.0, count: 0 }
    }

    /// Adds the output at time `t_s` (non-decreasing).
    pub fn add(&mut self, t_s: f64, estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) {
        let error = signed_heading_error(estimate, truth);
        let e = match self.unwrapped {
            Some(last) => last + wrap(error - last),
            None => error,
        };
        self.unwrapped = Some(e);
        if t_s < self.window.0 {
            return;
        }
        match self.median {
            Some(median) => self.count_one(e - median),
            None if t_s <= self.window.1 => self.pending.push(e),
            None => {
                self.settle();
                self.count_one(e - self.median.unwrap_or(0.0));
            }
        }
    }

    fn count_one(&mut self, wander: f64) {
        self.sum_squares += wander * wander;
        self.max = self.max.max(wander.abs());
        self.count += 1;
    }

    /// Takes the median of the window and counts its samples.
    fn settle(&mut self) {
        let mut window = std::mem::take(&mut self.pending);
        let mut sorted = window.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
        self.median = Some(median);
        for e in window.drain(..) {
            self.count_one(e - median);
        }
    }

    /// RMS of the wander, rad (0 before any sample after the window start).
    pub fn rms_rad(&mut self) -> f64 {
        if self.median.is_none() {
            self.settle();
        }
        if self.count == 0 {
            0.0
        } else {
            (self.sum_squares / self.count as f64).sqrt()
        }
    }

    /// Largest magnitude of the wander, rad.
    pub fn max_rad(&mut self) -> f64 {
        if self.median.is_none() {
            self.settle();
        }
        self.max
    }

    /// The last wander, rad.
    pub fn last_rad(&self) -> f64 {
        match (self.unwrapped, self.median) {
            (Some(e), Some(median)) => e - median,
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use otolith::frames::rotation_about_up;

    #[test]
    fn a_constant_offset_is_no_wander_and_a_drift_is() {
        let truth = UnitQuaternion::from_euler_angles(0.2, -0.1, 3.0);
        let mut offset = HeadingWander::new(WANDER_WINDOW_S);
        let mut drift = HeadingWander::new(WANDER_WINDOW_S);
        for k in 0..3000 {
            let t = k as f64 * 0.01;
            offset.add(t, &(rotation_about_up(3.1) * truth), &truth); // through ±π
            drift.add(t, &(rotation_about_up(0.01 * (t - 10.0)) * truth), &truth);
        }
        assert!(offset.rms_rad() < 1e-9);
        // From 5 to 30 s the drift is 0.01 (t − 10): RMS √(mean over [−5, 20] of x²) × 0.01.
        let expected = 0.01 * ((20f64.powi(3) + 5f64.powi(3)) / 3.0 / 25.0).sqrt();
        assert!((drift.rms_rad() - expected).abs() < 1e-3 * expected, "{}", drift.rms_rad());
        assert!((drift.max_rad() - 0.2).abs() < 1e-3);
    }
}
