//! The device calibration through the tracker: loading and saving back, refusing bad
//! values without changing anything, and a calibration made from the simulator's `spin`
//! routine applying to the `default` session of the same seed (the same device).

use otolith::device_calibration::{DeviceCalibration, MagFitMethod, MagSection};
use otolith::frames::error_angles;
use otolith::mag_calibration::fit_ellipsoid;
use otolith::{Error, Params, Sample, Tracker, Vector3};
use otolith_sim::{simulate, SimConfig};

/// Heading RMSE bound on a 60 s `default` session after calibrating on `spin`, degrees
/// (issue 8's target is 2° over 300 s; `otolith bench calibration` measures that).
const HEADING_RMSE_BOUND_DEG: f64 = 2.0;
/// Seeds of the spin → default check.
const SEEDS: [u64; 2] = [1, 4];

fn heading_rmse_deg(tracker: &mut Tracker, recording: &otolith_sim::Recording) -> f64 {
    let mut squared = 0.0;
    for (sample, truth) in recording.samples.iter().zip(&recording.truth) {
        let output = tracker.update(sample);
        let q = output.world_from_sensor;
        assert!(q.coords.iter().all(|v| v.is_finite()));
        squared += error_angles(&q, &truth.world_from_sensor).heading_rad.powi(2);
    }
    (squared / recording.samples.len() as f64).sqrt().to_degrees()
}

/// What a user has: the factory file, and a fit of the spin routine's readings.
fn user_calibration(seed: u64) -> DeviceCalibration {
    let spin = simulate(&SimConfig::spin().reseeded(seed));
    let readings: Vec<Vector3<f64>> = spin.samples.iter().filter_map(|s| s.mag).collect();
    let fit = fit_ellipsoid(&readings).unwrap();
    let routine =
        DeviceCalibration { mag: Some(MagSection::from_fit(&fit, MagFitMethod::Ellipsoid)), ..DeviceCalibration::new() };
    DeviceCalibration::factory(&spin.gyro_scale, &spin.accel_offset).merged(&routine)
}

#[test]
fn a_spin_calibration_applies_to_the_default_session_of_the_same_seed() {
    for seed in SEEDS {
        let session = simulate(&SimConfig::default().reseeded(seed));
        let mut calibrated = Tracker::new(Params::default()).unwrap();
        calibrated.set_calibration(&user_calibration(seed)).unwrap();
        let with = heading_rmse_deg(&mut calibrated, &session);
        let mut uncalibrated = Tracker::new(Params::default()).unwrap();
        let without = heading_rmse_deg(&mut uncalibrated, &session);
        println!("seed {seed}: heading RMSE {with:.2}° calibrated, {without:.2}° with nothing known");
        assert!(with <= HEADING_RMSE_BOUND_DEG, "seed {seed}: {with:.2}°");
        assert!(with < without, "seed {seed}");
        // Another device's calibration does not fit this one.
        let mut wrong = Tracker::new(Params::default()).unwrap();
        wrong.set_calibration(&user_calibration(seed + 100)).unwrap();
        let other = heading_rmse_deg(&mut wrong, &session);
        assert!(other > with, "seed {seed}: another device's calibration gave {other:.2}°");
    }
}

#[test]
fn what_is_loaded_and_learned_is_saved_back() {
    let calibration = user_calibration(2);
    let mut tracker = Tracker::new(Params::default()).unwrap();
    tracker.set_calibration(&calibration).unwrap();
    let saved = tracker.calibration();
    assert_eq!(saved.gyro.scale, calibration.gyro.scale);
    assert_eq!(saved.accel, calibration.accel);
    let mag = saved.mag.unwrap();
    let loaded = calibration.mag.unwrap();
    assert_eq!((mag.hard_iron_ut, mag.soft_iron), (loaded.hard_iron_ut, loaded.soft_iron));
    assert_eq!(mag.field_strength_ut, loaded.field_strength_ut);
    // Nothing learned yet: no bias table. After a still session the learned table is saved.
    assert_eq!(saved.gyro.bias_table, None);
    // At 200 Hz: rest detection at 1000 Hz is issue 8 part 3's.
    let still = simulate(&SimConfig { rate_hz: 200.0, mag_rate_hz: 100.0, ..SimConfig::still().reseeded(2).with_duration_s(10.0) });
    for sample in &still.samples {
        tracker.update(sample);
    }
    let learned = tracker.calibration().gyro.bias_table.expect("a bias learned at rest");
    let mut fresh = Tracker::new(Params::default()).unwrap();
    fresh.set_calibration(&tracker.calibration()).unwrap();
    assert_eq!(fresh.calibration().gyro.bias_table, Some(learned));
    // The scale and offset survive a reset (they are the device's); the learned table not.
    fresh.reset();
    assert_eq!(fresh.calibration().gyro.scale, calibration.gyro.scale);
}

#[test]
fn a_bad_calibration_is_refused_and_changes_nothing() {
    let good = user_calibration(3);
    let mut tracker = Tracker::new(Params::default()).unwrap();
    tracker.set_calibration(&good).unwrap();
    let before = tracker.calibration();
    let mut bad = good.clone();
    bad.mag.as_mut().unwrap().soft_iron = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]];
    bad.accel.as_mut().unwrap().offset_mps2 = [0.0; 3];
    let error = tracker.set_calibration(&bad).unwrap_err();
    assert!(matches!(error, Error::InvalidParameter { field: "mag.soft_iron", .. }), "{error}");
    assert!(format!("{error}").contains("mag.soft_iron"));
    assert_eq!(tracker.calibration(), before);
    // The tracker still runs on finite output.
    let sample = Sample::new(0.0, Vector3::zeros(), Vector3::new(0.0, 0.0, 9.81)).with_mag(Vector3::new(0.0, 20.0, -40.0));
    assert!(tracker.update(&sample).world_from_sensor.coords.iter().all(|v| v.is_finite()));
}
