//! The fixed-interval schedule that tilt correction ([`crate::tilt`]), the motion bias
//! estimate ([`crate::motion_bias`]), rest detection
//! ([`crate::gyro_calibration::rest_detector`]) and yaw correction ([`crate::yaw`], over
//! magnetometer readings) share: per sample they only add to sums,
//! and at the end of each interval of about `interval_s` seconds they step once over the
//! interval's seconds. The interval is in seconds, so the steps are the same at any sample
//! rate; at rates below `1/interval_s` every sample ends an interval.

/// Whether `pending_s` seconds of samples, the last of `dt_s`, complete an interval of
/// `interval_s`: *half a sample early*, so that rounding in the sum of Δt never adds a
/// sample to an interval (at a steady rate every interval then holds the same number of
/// samples, `round(interval_s / Δt)`, at least one).
#[inline(always)]
pub(crate) fn is_complete(pending_s: f64, interval_s: f64, dt_s: f64) -> bool {
    pending_s >= interval_s - 0.5 * dt_s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At a steady rate every interval holds the same number of samples, whatever the
    /// rounding of `i/f` timestamps does to the Δt.
    #[test]
    fn intervals_hold_a_steady_number_of_samples() {
        for (rate_hz, expected) in [(100.0, 1), (200.0, 2), (285.714_285_714_285_7, 3), (1000.0, 10), (50.0, 1)] {
            let mut pending_s = 0.0;
            let mut count = 0;
            let mut counts = Vec::new();
            for i in 1..10_000 {
                let dt = i as f64 / rate_hz - (i - 1) as f64 / rate_hz;
                pending_s += dt;
                count += 1;
                if is_complete(pending_s, 0.01, dt) {
                    counts.push(count);
                    pending_s = 0.0;
                    count = 0;
                }
            }
            assert!(counts.iter().all(|&c| c == expected), "{rate_hz} Hz: {counts:?}");
        }
    }
}
