//! A magnetometer calibration given by the user (`otolith calibrate`, `--calibration`) is
//! never exact: a user routine leaves a few percent of soft iron, and the hard iron changes
//! when the headset's electronics or a strap do. Used as is forever, such a calibration can
//! make heading wander more than the gyro alone (issue 8: a magnetometer must never do
//! that). The in-use calibration refines it once the gyro shows a better one, and keeps the
//! given one as the known-good fallback.
//!
//! The seated `default` preset with the factory gyro scale and accelerometer offset, and the
//! simulator's true magnetometer calibration with a residual error
//! (`Recording::mag_calibration_with_residual`) given.

use nalgebra::{Matrix3, Vector3};
use otolith::device_calibration::{DeviceCalibration, MagSection};
use otolith::mag_calibration::MagCalibration;
use otolith::{Params, Sample, Tracker};
use otolith_sim::heading_wander::signed_heading_error;
use otolith_sim::{simulate, HeadingWander, Recording, SimConfig, WANDER_WINDOW_S};

const SESSION_S: f64 = 120.0;
/// The residual soft iron a user routine leaves: 3 % along x and y, opposite signs
/// (`diag(1.03, 0.97, 1)` after the true correction).
const SOFT_IRON_RESIDUAL: f64 = 0.03;
/// A hard iron changed since the calibration (a strap, the electronics), µT.
const HARD_IRON_CHANGE_UT: f64 = 4.0;
/// Issue 8: heading wander RMSE (heading error minus its 5–15 s median), degrees.
const WANDER_TARGET_DEG: f64 = 1.5;
/// The absolute heading error is scored over the session's last this many seconds, s.
const FINAL_S: f64 = 30.0;
/// Absolute heading error RMSE over the last `FINAL_S` once a changed hard iron is refined,
/// degrees (measured 0.41–1.36° on seeds 1–4; used as is, 4.55° on seed 1).
const REFINED_HEADING_BOUND_DEG: f64 = 2.0;

struct Run {
    wander_deg: f64,
    /// Absolute heading error RMSE over the last `FINAL_S`, degrees.
    final_heading_deg: f64,
    tracker: Tracker,
}

fn run(params: &Params, samples: &[Sample], truth: &[otolith_sim::Truth]) -> Run {
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let mut wander = HeadingWander::new(WANDER_WINDOW_S);
    let (mut squared, mut counted) = (0.0, 0usize);
    for (sample, truth) in samples.iter().zip(truth) {
        let output = tracker.update(sample);
        wander.add(truth.t_s, &output.world_from_sensor, &truth.world_from_sensor);
        if truth.t_s >= SESSION_S - FINAL_S {
            squared += signed_heading_error(&output.world_from_sensor, &truth.world_from_sensor).powi(2);
            counted += 1;
        }
    }
    let final_heading_deg = (squared / counted.max(1) as f64).sqrt().to_degrees();
    Run { wander_deg: wander.rms_rad().to_degrees(), final_heading_deg, tracker }
}

fn session(seed: u64) -> Recording {
    simulate(&SimConfig::default().reseeded(seed).with_duration_s(SESSION_S))
}

fn params_with(recording: &Recording, given: MagCalibration) -> Params {
    Params {
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        initial_mag_calibration: Some(given),
        ..Params::default()
    }
}

/// 9D with `given` against 6D, seed by seed: the 9D wander must meet the target and not
/// exceed the 6D one; returns the 9D runs.
fn never_worse_than_the_gyro_alone(seeds: &[u64], given_of: impl Fn(&Recording) -> MagCalibration) -> Vec<Run> {
    let mut runs = Vec::new();
    for &seed in seeds {
        let recording = session(seed);
        let given = given_of(&recording);
        let params = params_with(&recording, given);
        let nine = run(&params, &recording.samples, &recording.truth);
        let six_samples = recording.samples_without_mag();
        let six = run(&params, &six_samples, &recording.truth);
        report(seed, &nine, given);
        println!("        6D wander {:.3}°", six.wander_deg);
        assert!(nine.wander_deg <= WANDER_TARGET_DEG, "seed {seed}: 9D wander {:.3}°", nine.wander_deg);
        assert!(nine.wander_deg <= six.wander_deg, "seed {seed}: 9D wander {:.3}° above 6D's {:.3}°", nine.wander_deg, six.wander_deg);
        runs.push(nine);
    }
    runs
}

fn report(seed: u64, run: &Run, given: MagCalibration) {
    let state = run.tracker.state();
    println!(
        "seed {seed}: 9D heading wander {:.3}°, heading RMSE over the last {FINAL_S} s {:.3}°; calibrations accepted {}, \
         refined in use: {}, the given one kept as the previous: {}",
        run.wander_deg,
        run.final_heading_deg,
        state.counts.mag_calibrations,
        state.aided_mag_in_use,
        state.previous_mag_calibration.is_some_and(|(previous, _)| previous == given)
    );
}

fn soft_iron_residual() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0 + SOFT_IRON_RESIDUAL, 1.0 - SOFT_IRON_RESIDUAL, 1.0))
}

#[test]
fn a_given_calibration_with_residual_soft_iron_never_makes_heading_wander_more_than_the_gyro_alone() {
    // Used as is: 9D wander 0.869° against 6D's 0.661° on seed 4 (the others 0.13–1.09°,
    // mean 0.517°; refined, 0.10–0.80°, mean 0.394°).
    let runs = never_worse_than_the_gyro_alone(&(1..=10).collect::<Vec<_>>(), |recording| {
        recording.mag_calibration_with_residual(&soft_iron_residual(), &Vector3::zeros())
    });
    for (seed, run) in (1..).zip(&runs) {
        let state = run.tracker.state();
        assert!(state.aided_mag_in_use, "seed {seed}: the given calibration was not refined");
    }
}

#[test]
fn a_given_calibration_whose_hard_iron_changed_is_refined_towards_north_and_kept_as_the_fallback() {
    // The heading moves to the refined calibration's north at the yaw correction's rate
    // bound: away from the start's heading, which the given calibration had put off north
    // (so the wander after the start's median is that offset, not a drift of the gyro's).
    let change = Vector3::new(1.0, -1.0, 1.0) * (HARD_IRON_CHANGE_UT / 3f64.sqrt());
    for seed in 1..=4 {
        let recording = session(seed);
        let given = recording.mag_calibration_with_residual(&Matrix3::identity(), &change);
        let refined = run(&params_with(&recording, given), &recording.samples, &recording.truth);
        report(seed, &refined, given);
        let state = refined.tracker.state();
        assert!(state.aided_mag_in_use, "seed {seed}: the given calibration was not refined");
        assert_eq!(state.previous_mag_calibration.map(|(previous, _)| previous), Some(given), "seed {seed}");
        assert!(
            refined.final_heading_deg <= REFINED_HEADING_BOUND_DEG,
            "seed {seed}: heading RMSE {:.3}° over the last {FINAL_S} s",
            refined.final_heading_deg
        );
    }
}

#[test]
fn a_given_calibration_that_is_right_is_kept() {
    // The simulator's truth, given: no in-use fit beats it by the margin (before the
    // refinement test, a magnitude-only fit replaced it on seed 2).
    for seed in 1..=4 {
        let recording = session(seed);
        let given = recording.true_mag_calibration();
        let kept = run(&params_with(&recording, given), &recording.samples, &recording.truth);
        report(seed, &kept, given);
        let state = kept.tracker.state();
        assert_eq!(state.counts.mag_calibrations, 0, "seed {seed}: a calibration replaced the true one");
        assert_eq!(state.mag_calibration, given, "seed {seed}");
    }
}

#[test]
fn a_calibration_file_loaded_into_the_tracker_is_refined_too() {
    // As `otolith track --calibration` loads it: `Tracker::set_calibration`, with the file's
    // field strength seeding the magnitude-only calibrator. Seed 4 is the one whose 9D
    // wander exceeded 6D's with the calibration used as is.
    let seed = 4;
    let recording = session(seed);
    let given = recording.mag_calibration_with_residual(&soft_iron_residual(), &Vector3::zeros());
    let file = DeviceCalibration {
        mag: Some(MagSection::from_calibration(&given, Some(recording.magnetic_field_world.norm()))),
        ..DeviceCalibration::factory(&recording.gyro_scale, &recording.accel_offset)
    };
    let mut tracker = Tracker::new(Params::default()).unwrap();
    tracker.set_calibration(&file).unwrap();
    let mut wander = HeadingWander::new(WANDER_WINDOW_S);
    for (sample, truth) in recording.samples.iter().zip(&recording.truth) {
        let output = tracker.update(sample);
        wander.add(truth.t_s, &output.world_from_sensor, &truth.world_from_sensor);
    }
    let six_samples = recording.samples_without_mag();
    let six_wander = run(&params_with(&recording, given), &six_samples, &recording.truth).wander_deg;
    let nine = wander.rms_rad().to_degrees();
    println!("seed {seed}, loaded: 9D heading wander {nine:.3}°, 6D {six_wander:.3}°");
    assert!(tracker.state().aided_mag_in_use, "the loaded calibration was not refined");
    assert_eq!(tracker.state().previous_mag_calibration.map(|(previous, _)| previous), Some(given));
    assert!(nine <= six_wander, "9D wander {nine:.3}° above 6D's {six_wander:.3}°");
}
