//! Issue 8's heading target on the simulator, as a user's device would see it: the seated
//! `default` preset with the factory gyro scale and accelerometer offset given and **no
//! magnetometer calibration** (hard iron 20–40 µT, soft iron up to 5 %). The magnetometer
//! must hold the heading within the target and never make it wander more than the same
//! session in 6D (the gyro alone).
//!
//! Measured (`cargo run --release -p otolith --example heading_eval -- --seeds=1-10
//! --duration=300`, 2026-12-15): 9D wander 0.14–1.32°, 6D 1.79–13.7°; these 120 s sessions
//! are a shorter version of the same check.

use otolith::{Params, Sample, Tracker};
use otolith_sim::{simulate, HeadingWander, SimConfig, WANDER_WINDOW_S};

/// Issue 8: heading wander RMSE (heading error minus its 5–15 s median), degrees.
const WANDER_TARGET_DEG: f64 = 1.5;
const SESSION_S: f64 = 120.0;

fn wander_deg(params: &Params, samples: &[Sample], truth: &[otolith_sim::Truth]) -> f64 {
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let mut wander = HeadingWander::new(WANDER_WINDOW_S);
    for (sample, truth) in samples.iter().zip(truth) {
        let output = tracker.update(sample);
        wander.add(truth.t_s, &output.world_from_sensor, &truth.world_from_sensor);
    }
    wander.rms_rad().to_degrees()
}

#[test]
fn an_uncalibrated_magnetometer_holds_heading_better_than_the_gyro_alone() {
    // Seed 1: before the orientation-aided calibration, 9D wandered 3.96° against 6D's 1.79°.
    // Seeds 11, 24 and 30 (out of sample for the defaults): while the raw magnetometer was
    // verified by its magnitudes over the first seconds' orientations, 9D wandered 2.3°,
    // 1.9° and 2.3° (seed 30's 6D: 0.25°) over 300 s.
    for seed in [1, 3, 11, 24, 30] {
        let recording = simulate(&SimConfig::default().reseeded(seed).with_duration_s(SESSION_S));
        let params = Params {
            gyro_scale: Some(recording.gyro_scale),
            accel_offset_mps2: recording.accel_offset,
            ..Params::default()
        };
        let nine = wander_deg(&params, &recording.samples, &recording.truth);
        let six_samples = recording.samples_without_mag();
        let six = wander_deg(&params, &six_samples, &recording.truth);
        println!("seed {seed}: heading wander 9D {nine:.3}°, 6D {six:.3}°");
        assert!(nine <= WANDER_TARGET_DEG, "seed {seed}: 9D wander {nine:.3}°");
        assert!(nine <= six, "seed {seed}: 9D wander {nine:.3}° above 6D's {six:.3}°");
    }
}

/// The reference headings an orientation-aided fit made (`State::fit_reference_heading_rad`,
/// each distinct value once), and the session's heading wander, degrees.
fn fit_references(params: &Params, samples: &[Sample], truth: &[otolith_sim::Truth]) -> (Vec<(f64, f64)>, f64) {
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let mut wander = HeadingWander::new(WANDER_WINDOW_S);
    let mut references: Vec<(f64, f64)> = Vec::new();
    for (sample, truth) in samples.iter().zip(truth) {
        let output = tracker.update(sample);
        wander.add(truth.t_s, &output.world_from_sensor, &truth.world_from_sensor);
        let heading = tracker.state().fit_reference_heading_rad;
        if heading.is_finite() && references.last().map_or(true, |&(_, last)| last != heading) {
            references.push((sample.t_s, heading));
        }
    }
    (references, wander.rms_rad().to_degrees())
}

#[test]
fn a_better_fit_makes_the_first_fits_reference_heading_again() {
    // Seed 36 (`heading_eval --seeds=36 --duration=300`: 9D wandered 0.306° against 6D's
    // 0.277° with the first fit's reference held): the first orientation-aided fit (23 s)
    // makes the reference from its first window, a better one (83 s) sees that window better.
    let recording = simulate(&SimConfig::default().reseeded(36).with_duration_s(SESSION_S));
    let on = Params {
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        ..Params::default()
    };
    let mut off = on.clone();
    off.yaw.remake_reference_on_refit = false;
    let (made_on, wander_on) = fit_references(&on, &recording.samples, &recording.truth);
    let (made_off, wander_off) = fit_references(&off, &recording.samples, &recording.truth);
    println!("references made on: {made_on:?} (wander {wander_on:.3}°), off: {made_off:?} ({wander_off:.3}°)");
    assert_eq!(made_off.len(), 1, "held: the first fit's reference alone");
    assert_eq!(made_on.len(), 2, "made once more, by the better fit");
    assert_eq!(made_on[0], made_off[0], "the first fit's reference is the same either way");
    assert!(wander_on < wander_off, "wander {wander_on:.3}° with the reference made again, {wander_off:.3}° held");
}
