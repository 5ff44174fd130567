//! The presets that stand in for BROAD's absent trial kinds: each has the property that
//! makes it that kind (breaks that are still, translation, a field that varies with
//! position, a vibration the gyro sees), and its truth stays consistent with itself.

mod common;

use common::integration_error;
use otolith_sim::{simulate, Recording, SimConfig, BROAD_PROXY_PRESETS};

/// Largest orientation error of integrating the true rates over a whole preset, rad.
const MAX_INTEGRATION_ERROR_RAD: f64 = 1e-5;
/// Central differences at 1 kHz on the translation (0.15 m at ≤ 1.2 Hz): O(h²).
const VELOCITY_TOLERANCE_M_S: f64 = 1e-4;
/// What counts as perfectly still during a break (rad/s, m/s²).
const STILL: f64 = 1e-9;

fn magnitude_and_heading(recording: &Recording) -> (Vec<f64>, Vec<f64>) {
    let fields = recording.truth.iter().map(|truth| truth.magnetic_field_world);
    fields.map(|field| (field.norm(), field.x.atan2(field.y).to_degrees())).unzip()
}

fn range(values: &[f64]) -> f64 {
    values.iter().cloned().fold(f64::MIN, f64::max) - values.iter().cloned().fold(f64::MAX, f64::min)
}

#[test]
fn every_proxy_is_consistent_and_starts_north_at_rest() {
    for name in BROAD_PROXY_PRESETS {
        let recording = simulate(&SimConfig::preset(name).unwrap().reseeded(4));
        let error = integration_error(&recording.truth, recording.dt());
        assert!(error < MAX_INTEGRATION_ERROR_RAD, "{name}: integration error {error} rad");
        let dt = recording.dt();
        // The vibration's 170 Hz is too fast for central differences at 1 kHz.
        let check_velocity = recording.config.motion.vibration_accel_m_s2 == 0.0;
        for window in recording.truth.windows(3) {
            let velocity = (window[2].head_position - window[0].head_position) / (2.0 * dt);
            let error = (velocity - window[1].head_velocity).norm();
            assert!(!check_velocity || error < VELOCITY_TOLERANCE_M_S, "{name}: velocity error {error}");
        }
        // North is the field's horizontal part where the session starts.
        let start = recording.truth[0].magnetic_field_world;
        assert!(start.x.abs() < 1e-9 && start.y > 0.0, "{name}: start field {start:?}");
    }
}

#[test]
fn combined_moves_fast_translates_and_breaks_still() {
    /// Peak linear acceleration of the fast combined motion, m/s² (BROAD fast translation).
    const MIN_PEAK_ACCEL_M_S2: f64 = 4.0;
    const MIN_PEAK_RATE_DPS: f64 = 200.0;
    let recording = simulate(&SimConfig::combined().reseeded(2));
    let motion = &recording.config.motion;
    let first_move_s = motion.initial_rest_s + motion.fade_in_s;
    let peak_accel = recording.truth.iter().map(|truth| truth.head_acceleration.norm()).fold(0.0, f64::max);
    let peak_rate = recording.truth.iter().map(|truth| truth.angular_velocity_sensor.norm()).fold(0.0, f64::max);
    assert!(peak_accel >= MIN_PEAK_ACCEL_M_S2, "peak acceleration {peak_accel}");
    assert!(peak_rate.to_degrees() >= MIN_PEAK_RATE_DPS, "peak rate {}", peak_rate.to_degrees());
    let mut breaks = 0;
    for k in 1.. {
        let end_s = first_move_s + k as f64 * motion.break_every_s;
        if end_s > recording.config.duration_s {
            break;
        }
        breaks += 1;
        let inside = |truth: &&otolith_sim::Truth| truth.t_s > end_s - motion.break_s && truth.t_s < end_s;
        for truth in recording.truth.iter().filter(inside) {
            assert!(truth.angular_velocity_sensor.norm() < STILL, "break {k} at {} s", truth.t_s);
            assert!(truth.head_acceleration.norm() < STILL, "break {k} at {} s", truth.t_s);
        }
    }
    assert_eq!(breaks, 3);
}

#[test]
fn magnet_field_varies_strongly_near_the_magnet() {
    /// The head passes within a few cm: the field changes by tens of µT.
    const MIN_MAGNITUDE_RANGE_UT: f64 = 20.0;
    let recording = simulate(&SimConfig::magnet().reseeded(3));
    let (magnitude, _) = magnitude_and_heading(&recording);
    assert!(range(&magnitude) >= MIN_MAGNITUDE_RANGE_UT, "field range {} µT", range(&magnitude));
}

#[test]
fn room_field_varies_like_broads_undisturbed_rooms() {
    // BROAD 02/06/11/14/15: ~8 % of magnitude and ~3.3° of heading where the head moves;
    // the preset gives 3.6–4.2 % and 3.1–4.1° on these seeds.
    const MAGNITUDE_RANGE: (f64, f64) = (0.03, 0.15);
    const HEADING_RANGE_DEG: (f64, f64) = (1.5, 8.0);
    for seed in [1, 2, 3] {
        let recording = simulate(&SimConfig::room().reseeded(seed));
        let (magnitude, heading) = magnitude_and_heading(&recording);
        let relative = range(&magnitude) / magnitude[0];
        assert!((MAGNITUDE_RANGE.0..MAGNITUDE_RANGE.1).contains(&relative), "seed {seed}: magnitude {relative}");
        let heading = range(&heading);
        assert!((HEADING_RANGE_DEG.0..HEADING_RANGE_DEG.1).contains(&heading), "seed {seed}: heading {heading}°");
    }
}

#[test]
fn vibration_shakes_the_gyro_sample_to_sample() {
    /// 11 °/s at 170 Hz changes by up to ~12 °/s per 1 ms sample; head moves by < 1 °/s.
    const MIN_RATE_STEP_DPS: f64 = 5.0;
    let recording = simulate(&SimConfig::vibration().reseeded(5).with_duration_s(20.0));
    let step = |window: &[otolith_sim::Truth]| (window[1].angular_velocity_sensor - window[0].angular_velocity_sensor).norm();
    let largest = recording.truth.windows(2).map(step).fold(0.0, f64::max).to_degrees();
    assert!(largest >= MIN_RATE_STEP_DPS, "largest rate step {largest} °/s");
    let plain = simulate(&SimConfig::preset("default").unwrap().reseeded(5).with_duration_s(20.0));
    let plain_largest = plain.truth.windows(2).map(step).fold(0.0, f64::max).to_degrees();
    assert!(plain_largest < MIN_RATE_STEP_DPS, "without vibration {plain_largest} °/s");
}
