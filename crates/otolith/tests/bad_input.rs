//! Bad input never yields NaN or a non-unit quaternion: it is skipped, counted, recovered.

use otolith::{Params, Sample, Tracker, Vector3, STANDARD_GRAVITY};

const UNIT_TOLERANCE: f64 = 1e-9;
const RATE_HZ: f64 = 1000.0;

fn still(t_s: f64) -> Sample {
    Sample::new(t_s, Vector3::new(0.01, -0.02, 0.005), Vector3::new(0.0, 0.0, STANDARD_GRAVITY))
        .with_mag(Vector3::new(0.0, 20.0, -40.0))
}

fn assert_sane(tracker: &Tracker, output: &otolith::Output) {
    let q = output.world_from_sensor;
    assert!(q.coords.iter().all(|v| v.is_finite()), "NaN orientation");
    assert!((q.norm() - 1.0).abs() < UNIT_TOLERANCE, "non-unit quaternion");
    assert!(output.angular_velocity_world().iter().all(|v| v.is_finite()));
    assert!(output.diagnostics.tilt_error_rad.is_finite());
    assert!(output.diagnostics.yaw_error_rad.is_finite());
    assert!(tracker.orientation().is_none_or(|q| q.coords.iter().all(|v| v.is_finite())));
}

fn bad_samples(t_s: f64) -> Vec<(&'static str, Sample)> {
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let good = still(t_s);
    vec![
        ("nan gyro", Sample { gyro: Vector3::new(nan, 0.0, 0.0), ..good }),
        ("inf accel", Sample { accel: Vector3::new(0.0, inf, 0.0), ..good }),
        ("zero accel", Sample { accel: Vector3::zeros(), ..good }),
        ("nan mag", Sample { mag: Some(Vector3::new(0.0, nan, 1.0)), ..good }),
        ("saturated gyro", Sample { gyro: Vector3::new(1e6, 0.0, 0.0), ..good }),
        ("saturated accel", Sample { accel: Vector3::new(0.0, 0.0, 1e6), ..good }),
        ("saturated mag", Sample { mag: Some(Vector3::new(1e7, 0.0, 0.0)), ..good }),
        ("nan time", Sample { t_s: nan, ..good }),
        ("nan temperature", Sample { temperature_c: Some(nan), ..good }),
    ]
}

#[test]
fn every_kind_of_bad_sample_is_skipped_counted_and_recovered() {
    for index in 0..bad_samples(0.0).len() {
        let mut tracker = Tracker::new(Params::default()).unwrap();
        let mut t = 0.0;
        for _ in 0..500 {
            let output = tracker.update(&still(t));
            assert_sane(&tracker, &output);
            t += 1.0 / RATE_HZ;
        }
        let (name, bad) = bad_samples(t).swap_remove(index);
        let before = tracker.state().counts;
        let output = tracker.update(&bad);
        assert_sane(&tracker, &output);
        let after = tracker.state().counts;
        let counted = after.skipped_samples + after.gyro_rejected + after.accel_rejected + after.mag_rejected
            > before.skipped_samples + before.gyro_rejected + before.accel_rejected + before.mag_rejected;
        if name != "nan temperature" {
            assert!(counted, "{name}: not counted");
        }
        for _ in 0..500 {
            t += 1.0 / RATE_HZ;
            let output = tracker.update(&still(t));
            assert_sane(&tracker, &output);
            assert!(!output.diagnostics.sample_skipped, "{name}: did not recover");
        }
    }
}

#[test]
fn time_repeated_backwards_or_with_a_gap() {
    let mut tracker = Tracker::new(Params::default()).unwrap();
    let mut t = 0.0;
    for _ in 0..100 {
        tracker.update(&still(t));
        t += 0.001;
    }
    // Repeated timestamp: skipped.
    let repeated = tracker.update(&still(t - 0.001));
    assert!(repeated.diagnostics.sample_skipped);
    // Backwards: skipped, and the clock re-synchronises on it.
    let back = tracker.update(&still(t - 10.0));
    assert!(back.diagnostics.sample_skipped);
    let next = tracker.update(&still(t - 10.0 + 0.001));
    assert!(!next.diagnostics.sample_skipped, "must recover after a clock reset");
    // A gap of an hour: counted, nothing integrated across it.
    let q_before = tracker.orientation().unwrap();
    let mut spinning = still(t + 3600.0);
    spinning.gyro = Vector3::new(0.0, 0.0, 5.0);
    let gap = tracker.update(&spinning);
    assert_eq!(tracker.state().counts.gaps, 1);
    assert!(gap.world_from_sensor.angle_to(&q_before) < 0.01, "integrated across a gap");
    assert_eq!(tracker.state().counts.skipped_samples, 2);
}

#[test]
fn no_usable_accelerometer_at_start_keeps_waiting_without_nan() {
    let mut tracker = Tracker::new(Params::default()).unwrap();
    for i in 0..10 {
        let sample = Sample { accel: Vector3::zeros(), ..still(i as f64 * 0.001) };
        let output = tracker.update(&sample);
        assert_sane(&tracker, &output);
        assert!(output.diagnostics.accel_rejected);
    }
    assert!(tracker.orientation().is_none());
    tracker.update(&still(0.011));
    assert!(tracker.orientation().is_some());
}

#[test]
fn a_magnetometer_reading_not_used_is_counted_before_the_estimate_exists_too() {
    // The first sample initialises the estimate on a path of its own; the counts must agree
    // with the per-sample flag there as on every later sample.
    for (name, first) in [
        ("saturated mag", Sample { mag: Some(Vector3::new(1e7, 0.0, 0.0)), ..still(0.0) }),
        ("zero accel", Sample { accel: Vector3::zeros(), ..still(0.0) }),
    ] {
        let mut tracker = Tracker::new(Params::default()).unwrap();
        let output = tracker.update(&first);
        assert!(output.diagnostics.mag_rejected, "{name}: the reading was used");
        assert_eq!(tracker.state().counts.mag_rejected, 1, "{name}: the rejection was not counted");
    }
    let mut tracker = Tracker::new(Params::default()).unwrap();
    let mut flagged = 0;
    for k in 0..200 {
        let output = tracker.update(&still(k as f64 / RATE_HZ));
        flagged += u64::from(output.diagnostics.mag_rejected);
        assert_eq!(tracker.state().counts.mag_rejected, flagged, "sample {k}: counts and flags disagree");
    }
}
