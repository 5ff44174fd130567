//! A magnet attached to the head and taken off again (BROAD trials 32–36): a hard iron that
//! moves with the sensor, `m̃ = m̃₀ + o` while attached (µT, sensor frame). The in-use
//! calibration may fit it while it is on; once it is off, that fit is wrong and the one
//! before it right again, and the tracker must put the one before it back
//! (`Params::mag_calibration_revert_s`) rather than drift with the gyro until a new fit.
//!
//! The simulated device's true magnetometer calibration is handed to the tracker here (the
//! calibration known good before the magnet), so the test isolates what happens after it.

use nalgebra::Vector3;
use otolith::mag_calibration::{AutoMagCalibrationParams, MagCalibration};
use otolith::{Params, Tracker};
use otolith_sim::heading_wander::signed_heading_error;
use otolith_sim::{simulate, SimConfig};

/// The attached magnet's field at the sensor, µT: 8 µT mostly along the sensor's z, as BROAD
/// trial 35's magnet at 4 cm (0.7, 0.3, −7.9 µT by its stationary start).
const MAGNET_UT: Vector3<f64> = Vector3::new(0.7, 0.3, -7.9);
const SESSION_S: f64 = 120.0;
/// The calibration put back must be the one given, to rounding.
const CALIBRATION_TOLERANCE: f64 = 1e-12;
/// Heading error RMSE over the last 30 s after the magnet is off, degrees (measured 0.29°;
/// 0.73° when the magnet's fit is kept).
const HEADING_BOUND_DEG: f64 = 0.5;

fn true_calibration(recording: &otolith_sim::Recording) -> MagCalibration {
    MagCalibration { offset: recording.mag_hard_iron, soft_iron: recording.mag_soft_iron.try_inverse().unwrap() }
}

/// Tracks seed 1 for 10 s with the given calibration, then as if the in-use calibration had
/// fitted the magnet while it was on (BROAD 35: a sphere fit 34 s after it was attached),
/// with the given one kept as the previous, the magnet now off. Returns the time after
/// which the given calibration was back (if it was), the heading error RMSE over the last
/// 30 s (degrees), and the final state.
fn after_the_magnet(revert_s: f64) -> (Option<f64>, f64, otolith::State, MagCalibration) {
    let recording = simulate(&SimConfig::default().reseeded(1).with_duration_s(SESSION_S));
    let given = true_calibration(&recording);
    let params = Params {
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        initial_mag_calibration: Some(given),
        mag_calibration_revert_s: revert_s,
        ..Params::default()
    };
    let mut tracker = Tracker::new(params).unwrap();
    let settle = (10.0 * recording.samples.len() as f64 / SESSION_S) as usize;
    for sample in &recording.samples[..settle] {
        tracker.update(sample);
    }
    let mut state = tracker.state().clone();
    let with_magnet = MagCalibration { offset: given.offset + given.soft_iron.try_inverse().unwrap() * MAGNET_UT, ..given };
    assert!(state.mag_verified && state.yaw.reference.is_some());
    state.previous_mag_calibration = Some((given, true));
    state.mag_calibration = with_magnet;
    tracker.set_state(state);
    let start_s = recording.samples[settle].t_s;

    let mut squared = 0.0;
    let mut counted = 0usize;
    let mut reverted_after_s = None;
    for (sample, truth) in recording.samples[settle..].iter().zip(&recording.truth[settle..]) {
        let output = tracker.update(sample);
        if reverted_after_s.is_none() && tracker.state().mag_calibration == given {
            reverted_after_s = Some(sample.t_s - start_s);
        }
        if sample.t_s >= SESSION_S - 30.0 {
            squared += signed_heading_error(&output.world_from_sensor, &truth.world_from_sensor).powi(2);
            counted += 1;
        }
    }
    (reverted_after_s, (squared / counted as f64).sqrt().to_degrees(), tracker.state().clone(), with_magnet)
}

#[test]
fn a_wrong_calibration_made_with_a_magnet_attached_is_replaced_by_the_previous_one_once_it_is_off() {
    let revert_s = Params::default().mag_calibration_revert_s;
    let (reverted_after_s, heading_rmse_deg, state, with_magnet) = after_the_magnet(revert_s);
    let (kept, kept_rmse_deg, _, _) = after_the_magnet(1e9);
    println!(
        "put back after {reverted_after_s:?} s; heading RMSE over the last 30 s {heading_rmse_deg:.3}° \
         (never put back: {kept_rmse_deg:.3}°)"
    );
    let reverted_after_s = reverted_after_s.expect("the calibration before the magnet is put back");
    // The evidence needs `mag_calibration_revert_s` of readings that only the previous one
    // explains; the magnet's fit still explains some orientations (where the magnet is
    // across the field), so allow three times that.
    assert!(reverted_after_s <= 3.0 * revert_s, "put back after {reverted_after_s} s");
    let (previous, _) = state.previous_mag_calibration.unwrap();
    assert!((previous.offset - with_magnet.offset).norm() < CALIBRATION_TOLERANCE, "the magnet's fit becomes the previous one");
    assert!(heading_rmse_deg < HEADING_BOUND_DEG, "heading RMSE {heading_rmse_deg:.3}°");
    assert!(kept.is_none());
    assert!(kept_rmse_deg > heading_rmse_deg, "the magnet's fit kept: {kept_rmse_deg:.3}°");
}

#[test]
fn a_calibration_that_explains_the_readings_is_not_swapped_for_the_previous_one() {
    let recording = simulate(&SimConfig::default().reseeded(2).with_duration_s(60.0));
    let given = true_calibration(&recording);
    let params = Params { initial_mag_calibration: Some(given), ..Params::default() };
    let mut tracker = Tracker::new(params).unwrap();
    let mut state = tracker.state().clone();
    // A previous calibration 8 µT off (the magnet's fit, the magnet now off).
    let with_magnet = MagCalibration { offset: given.offset + given.soft_iron.try_inverse().unwrap() * MAGNET_UT, ..given };
    state.previous_mag_calibration = Some((with_magnet, true));
    tracker.set_state(state);
    for sample in &recording.samples {
        tracker.update(sample);
        assert_ne!(tracker.state().mag_calibration, with_magnet, "swapped at {} s", sample.t_s);
    }
}

/// A raw magnetometer that needs no calibration (BROAD's), its readings corrected by the
/// simulated device's true calibration, on BROAD's combined motion (30 s still, then
/// motion), with the magnet attached from `on_s` (while still) to `off_s`: the raw readings
/// are not verified before the magnet goes on (BROAD 35 with its first 100 samples dropped;
/// with 7 dropped they were, 0.03 s before). Returns the heading error RMSE over the last
/// 30 s (degrees), the calibrations published, and the final state. `mag_calibration`: the
/// in-use calibrator's parameters.
fn raw_right_magnet_on_and_off(
    seed: u64,
    on_s: f64,
    off_s: f64,
    mag_calibration: AutoMagCalibrationParams,
) -> (f64, u64, otolith::State) {
    let config = SimConfig::combined().reseeded(seed);
    let duration_s = config.duration_s;
    let mut recording = simulate(&config);
    let truth = true_calibration(&recording);
    for sample in &mut recording.samples {
        if let Some(mag) = sample.mag.as_mut() {
            *mag = truth.correct(mag);
            if (on_s..off_s).contains(&sample.t_s) {
                *mag += MAGNET_UT;
            }
        }
    }
    let params = Params {
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        mag_calibration,
        ..Params::default()
    };
    let mut tracker = Tracker::new(params).unwrap();
    let mut squared = 0.0;
    let mut counted = 0usize;
    let mut calibrations = 0;
    let mut in_use = MagCalibration::identity();
    for (sample, truth) in recording.samples.iter().zip(&recording.truth) {
        let output = tracker.update(sample);
        let state = tracker.state();
        if state.counts.mag_calibrations != calibrations || state.mag_calibration != in_use {
            calibrations = state.counts.mag_calibrations;
            in_use = state.mag_calibration;
            println!("{:7.2} s: {calibrations} published, in use {:?} µT", sample.t_s, in_use.offset);
        }
        if sample.t_s >= duration_s - 30.0 {
            squared += signed_heading_error(&output.world_from_sensor, &truth.world_from_sensor).powi(2);
            counted += 1;
        }
    }
    let state = tracker.state().clone();
    ((squared / counted as f64).sqrt().to_degrees(), state.counts.mag_calibrations, state)
}

/// After the magnet is off, the calibration in use must be the raw magnetometer again (or a
/// fit within this of it, µT): the magnet's 7.9 µT must not stay, nor be fitted again.
const RAW_BACK_TOLERANCE_UT: f64 = 2.0;

/// Seeds of the session; on seed 3 the magnet is fitted before the raw readings are verified
/// (55.8 s), and without keeping the raw magnetometer for that case its fit stayed until a
/// new fit at 162 s (heading RMSE over the last 30 s 0.65°; kept and put back: 0.08°).
const RAW_SEEDS: std::ops::RangeInclusive<u64> = 1..=6;

/// Runs the session of every seed in [`RAW_SEEDS`] with the in-use calibrator's
/// `mag_calibration` parameters, the magnet on from 25 s to 110 s, and checks that the raw
/// magnetometer is back in use at the end with the heading within the bound. Returns the
/// calibrations published in each session.
fn publications_with_the_raw_magnetometer_put_back(mag_calibration: &AutoMagCalibrationParams) -> Vec<u64> {
    RAW_SEEDS
        .map(|seed| {
            let (heading_rmse_deg, published, state) = raw_right_magnet_on_and_off(seed, 25.0, 110.0, mag_calibration.clone());
            let offset = state.mag_calibration.offset;
            println!(
                "seed {seed}: {published} published, in use at the end {offset:?} µT, \
                 heading RMSE over the last 30 s {heading_rmse_deg:.3}°"
            );
            assert!(offset.norm() < RAW_BACK_TOLERANCE_UT, "seed {seed}: in use at the end {offset:?} µT");
            assert!(heading_rmse_deg < HEADING_BOUND_DEG, "seed {seed}: heading RMSE {heading_rmse_deg:.3}°");
            published
        })
        .collect()
}

#[test]
fn the_raw_magnetometer_is_put_back_after_the_magnet_whether_or_not_it_was_verified_before_it() {
    let published = publications_with_the_raw_magnetometer_put_back(&AutoMagCalibrationParams::default());
    let fitted = published.iter().filter(|&&n| n >= 1).count();
    assert!(fitted >= 3, "the magnet fitted while on in {fitted} sessions");
}

/// The same sessions with the magnet's fit refined while it is on: every fit of the same
/// collection that is better determined and no worse on the kept points is published
/// (`uncertainty_improvement_ratio` 1). A refit of the magnet must not become the
/// calibration at hand for the revert in place of the raw magnetometer (without that rule,
/// BROAD 35 with one sample dropped kept the magnet's refit: 0.99° → 1.49°).
#[test]
fn the_raw_magnetometer_is_put_back_after_the_magnets_fit_was_refined() {
    let refining = AutoMagCalibrationParams { uncertainty_improvement_ratio: 1.0, ..AutoMagCalibrationParams::default() };
    let published = publications_with_the_raw_magnetometer_put_back(&refining);
    let refined = published.iter().filter(|&&n| n >= 2).count();
    assert!(refined >= 3, "the magnet's fit refined in {refined} sessions");
}
