//! A magnetometer that lags the gyro (BROAD's IMU: 2.5 samples, 9 ms): compared with the
//! orientation of its own time (`mag_delay`), its readings agree with the reference field
//! during fast rotation; compared with the present orientation they do not.

use otolith::mag_calibration::MagCalibration;
use otolith::mag_delay::MagDelayParams;
use otolith::{Params, Sample, Tracker, UnitQuaternion, Vector3, STANDARD_GRAVITY};

const RATE_HZ: f64 = 286.0;
const DELAY_SAMPLES: usize = 3;
const FIELD: Vector3<f64> = Vector3::new(0.0, 15.0, -41.0); // 44 µT, dip 70° (BROAD's)
/// RMS yaw error over the fast part that a compensated delay must stay under, rad (0.6°; uncompensated it is 0.1).
const COMPENSATED_RMS_RAD: f64 = 0.01;

/// RMS of the yaw error of the used readings during 20 s of fast nodding (5 rad/s about a
/// horizontal axis, north: it tips the steep field east) after 5 s still, with the readings `DELAY_SAMPLES` late.
fn rms_yaw_error(mag_delay: MagDelayParams) -> f64 {
    let params = Params { mag_delay, initial_mag_calibration: Some(MagCalibration::identity()), ..Params::default() };
    let mut tracker = Tracker::new(params).unwrap();
    let dt = 1.0 / RATE_HZ;
    let mut truth = UnitQuaternion::identity();
    let mut history = Vec::new();
    let (mut sum, mut n) = (0.0, 0usize);
    for i in 0..(25.0 * RATE_HZ) as usize {
        let t_s = i as f64 * dt;
        let rate = if t_s < 5.0 { Vector3::zeros() } else { Vector3::new(0.0, 5.0 * (3.0 * t_s).cos(), 0.0) };
        truth *= UnitQuaternion::from_scaled_axis(rate * dt);
        history.push(truth);
        let late = history[history.len().saturating_sub(DELAY_SAMPLES + 1)];
        let sample = Sample::new(t_s, rate, truth.inverse() * Vector3::new(0.0, 0.0, STANDARD_GRAVITY))
            .with_mag(late.inverse() * FIELD);
        let output = tracker.update(&sample);
        if t_s > 6.0 && !output.diagnostics.mag_rejected {
            sum += output.diagnostics.yaw_error_rad.powi(2);
            n += 1;
        }
    }
    assert!(n > 1000, "too few readings used: {n}");
    (sum / n as f64).sqrt()
}

#[test]
fn a_known_delay_is_compensated_during_fast_rotation() {
    let delay_s = DELAY_SAMPLES as f64 / RATE_HZ;
    let uncompensated = rms_yaw_error(MagDelayParams::default());
    let compensated = rms_yaw_error(MagDelayParams { initial_s: delay_s, ..MagDelayParams::default() });
    assert!(compensated < COMPENSATED_RMS_RAD, "compensated: {compensated} rad");
    assert!(uncompensated > 3.0 * compensated, "uncompensated {uncompensated} rad vs compensated {compensated}");
}

#[test]
fn a_delay_is_learned_in_use() {
    let learned = rms_yaw_error(MagDelayParams { learn: true, ..MagDelayParams::default() });
    let uncompensated = rms_yaw_error(MagDelayParams::default());
    assert!(learned < 0.5 * uncompensated, "learned {learned} rad vs uncompensated {uncompensated}");
}
