//! The true motion: bounds, limits, rest, and consistency of the truth with itself.

mod common;

use common::{angle_between, default_recording, fast_recording, integration_error, neck_angles, rms, slow_recording};
use nalgebra::{UnitQuaternion, Vector3};
use otolith_sim::{simulate, Recording, SimConfig};

/// Relative slack on analytic bounds (rounding only).
const BOUND_SLACK: f64 = 1e-9;

fn max_rate_dps(recording: &Recording) -> f64 {
    recording.truth.iter().map(|t| t.angular_velocity_sensor.norm()).fold(0.0, f64::max).to_degrees()
}

fn max_acceleration_dps2(recording: &Recording) -> f64 {
    recording.truth.iter().map(|t| t.angular_acceleration_sensor.norm()).fold(0.0, f64::max).to_degrees()
}

fn check_bounds(recording: &Recording) {
    let motion = &recording.config.motion;
    let rate = max_rate_dps(recording);
    let acceleration = max_acceleration_dps2(recording);
    assert!(rate <= motion.peak_rate_max_dps * (1.0 + BOUND_SLACK), "peak rate {rate} °/s");
    assert!(
        acceleration <= motion.max_angular_accel_dps2 * (1.0 + BOUND_SLACK),
        "peak acceleration {acceleration} °/s²"
    );
    for head_move in &recording.moves {
        assert!(head_move.peak_rate.to_degrees() <= motion.peak_rate_max_dps * (1.0 + BOUND_SLACK));
    }
}

#[test]
fn rate_and_acceleration_stay_within_the_configured_bounds() {
    check_bounds(default_recording());
    check_bounds(slow_recording());
    check_bounds(fast_recording());
    check_bounds(&simulate(&SimConfig::spin()));
    for seed in 2..5 {
        check_bounds(&simulate(&SimConfig::fast().reseeded(seed)));
        check_bounds(&simulate(&SimConfig::default().reseeded(seed)));
    }
}

#[test]
fn fast_preset_reaches_the_papers_peaks() {
    /// The fast session must reach this fraction of 240 °/s and of 850 °/s².
    const RATE_FRACTION: f64 = 0.9;
    const ACCELERATION_FRACTION: f64 = 0.8;
    let recording = fast_recording();
    let motion = &recording.config.motion;
    assert!(max_rate_dps(recording) >= RATE_FRACTION * motion.peak_rate_max_dps);
    assert!(max_acceleration_dps2(recording) >= ACCELERATION_FRACTION * motion.max_angular_accel_dps2);
}

#[test]
fn move_peaks_fall_in_the_configured_range() {
    /// Moves may be slower than the minimum only when no long enough target was found.
    const MIN_FRACTION_IN_RANGE: f64 = 0.9;
    /// A 60 s session makes at least this many moves.
    const MIN_MOVES: usize = 15;
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        let motion = &recording.config.motion;
        let in_range = recording
            .moves
            .iter()
            .filter(|m| m.peak_rate.to_degrees() >= motion.peak_rate_min_dps * (1.0 - BOUND_SLACK))
            .count();
        assert!(recording.moves.len() >= MIN_MOVES, "{} moves", recording.moves.len());
        assert!(in_range as f64 >= MIN_FRACTION_IN_RANGE * recording.moves.len() as f64);
        for head_move in &recording.moves {
            assert!(head_move.peak_angular_acceleration.to_degrees() <= motion.max_angular_accel_dps2);
            assert!(angle_between(&head_move.from, &head_move.to) - head_move.angle_rad < 1e-9);
        }
    }
}

#[test]
fn neck_angles_stay_within_limits_and_use_the_range() {
    /// The default session turns at least this fraction of the yaw and pitch limits.
    const USED_FRACTION: f64 = 0.7;
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        let motion = &recording.config.motion;
        let mut largest = (0.0f64, 0.0f64, 0.0f64);
        for truth in &recording.truth {
            let angles = neck_angles(truth);
            largest = (
                largest.0.max(angles.yaw.abs().to_degrees()),
                largest.1.max(angles.pitch.abs().to_degrees()),
                largest.2.max(angles.roll.abs().to_degrees()),
            );
        }
        assert!(largest.0 <= motion.max_yaw_deg, "yaw {}", largest.0);
        assert!(largest.1 <= motion.max_pitch_deg, "pitch {}", largest.1);
        assert!(largest.2 <= motion.max_roll_deg, "roll {}", largest.2);
        assert!(largest.0 >= USED_FRACTION * motion.max_yaw_deg);
        assert!(largest.1 >= USED_FRACTION * motion.max_pitch_deg);
    }
}

#[test]
fn the_session_starts_at_rest_upright_and_at_time_zero() {
    let recording = default_recording();
    assert_eq!(recording.samples[0].t_s, 0.0);
    assert_eq!(recording.samples.len(), 60_000);
    let rest_s = recording.config.motion.initial_rest_s;
    for truth in recording.truth.iter().take_while(|t| t.t_s <= rest_s) {
        assert_eq!(truth.world_from_sensor, UnitQuaternion::identity());
        assert_eq!(truth.angular_velocity_sensor, Vector3::zeros());
        assert_eq!(truth.head_position, Vector3::zeros());
        assert_eq!(truth.head_acceleration, Vector3::zeros());
    }
    for (index, sample) in recording.samples.iter().enumerate() {
        assert_eq!(sample.t_s, index as f64 / 1000.0);
    }
}

#[test]
fn still_preset_never_moves() {
    let recording = simulate(&SimConfig::still().with_duration_s(5.0));
    assert!(recording.moves.is_empty());
    for truth in &recording.truth {
        assert_eq!(truth.world_from_sensor, UnitQuaternion::identity());
        assert_eq!(truth.angular_velocity_sensor, Vector3::zeros());
    }
}

#[test]
fn torso_heading_turns_the_start_orientation() {
    let mut config = SimConfig::default().with_duration_s(1.0);
    config.motion.torso_heading_deg = 30.0;
    let recording = simulate(&config);
    let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians());
    assert!(angle_between(&recording.truth[0].world_from_sensor, &expected) < 1e-12);
}

#[test]
fn true_rates_integrate_to_the_true_orientation() {
    /// Largest orientation error of a 4th-order integration of the true rates over 60 s.
    const MAX_ERROR_RAD: f64 = 1e-6;
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        let error = integration_error(&recording.truth, recording.dt());
        assert!(error < MAX_ERROR_RAD, "integration error {error} rad");
    }
}

#[test]
fn angular_acceleration_is_the_derivative_of_the_rate() {
    /// Central differences at 1 kHz are exact to O(h²) except next to a step of the jerk
    /// (ends of a move's ramps), where the error is O(h · jerk step).
    const MAX_ERROR_RAD_S2: f64 = 0.2;
    const RMS_ERROR_RAD_S2: f64 = 1e-3;
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        let dt = recording.dt();
        let errors: Vec<f64> = recording
            .truth
            .windows(3)
            .map(|window| {
                let derivative =
                    (window[2].angular_velocity_sensor - window[0].angular_velocity_sensor) / (2.0 * dt);
                (derivative - window[1].angular_acceleration_sensor).norm()
            })
            .collect();
        let largest = errors.iter().cloned().fold(0.0, f64::max);
        assert!(largest < MAX_ERROR_RAD_S2, "largest acceleration error {largest}");
        assert!(rms(errors.into_iter()) < RMS_ERROR_RAD_S2);
        for truth in &recording.truth {
            let world = truth.world_from_sensor * truth.angular_velocity_sensor;
            assert!((world - truth.angular_velocity_world).norm() < 1e-12);
        }
    }
}

#[test]
fn head_position_follows_the_two_link_model() {
    const TOLERANCE_M: f64 = 1e-12;
    let recording = default_recording();
    let motion = &recording.config.motion;
    let torso_link = Vector3::new(0.0, 0.0, motion.torso_length_m);
    let head_link = Vector3::new(0.0, motion.neck_to_eye_forward_m, motion.neck_to_eye_up_m);
    let mut largest: f64 = 0.0;
    for truth in &recording.truth {
        let expected =
            truth.world_from_torso * torso_link + truth.world_from_sensor * head_link - torso_link - head_link;
        assert!((expected - truth.head_position).norm() < TOLERANCE_M);
        largest = largest.max(truth.head_position.norm());
    }
    // Turning ±90° with a 0.14 m lever moves the eyes by around a decimetre.
    assert!((0.05..0.4).contains(&largest), "largest displacement {largest} m");
}

#[test]
fn head_velocity_and_acceleration_are_derivatives_of_the_position() {
    /// Central differences at 1 kHz: O(h²) errors, O(h) where the jerk steps.
    const VELOCITY_TOLERANCE_M_S: f64 = 1e-4;
    const ACCELERATION_TOLERANCE_M_S2: f64 = 0.05;
    for recording in [default_recording(), fast_recording()] {
        let dt = recording.dt();
        for window in recording.truth.windows(3) {
            let (before, now, after) = (&window[0], &window[1], &window[2]);
            let velocity = (after.head_position - before.head_position) / (2.0 * dt);
            let acceleration = (after.head_position - now.head_position * 2.0 + before.head_position) / (dt * dt);
            assert!((velocity - now.head_velocity).norm() < VELOCITY_TOLERANCE_M_S);
            assert!((acceleration - now.head_acceleration).norm() < ACCELERATION_TOLERANCE_M_S2);
        }
    }
}

#[test]
fn torso_leans_slowly_by_a_few_degrees() {
    let recording = default_recording();
    let motion = &recording.config.motion;
    let largest_lean = recording
        .truth
        .iter()
        .map(|t| (t.world_from_torso * Vector3::z()).z.clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max);
    let bound = motion.lean_forward_amplitude_deg.hypot(motion.lean_side_amplitude_deg);
    assert!(largest_lean <= bound + 1e-9 && largest_lean > 0.2 * bound, "lean {largest_lean}°");
}

#[test]
fn continuous_trajectory_matches_the_sampled_truth() {
    let recording = default_recording();
    let motion = otolith_sim::trajectory(&recording.config);
    for truth in recording.truth.iter().step_by(97) {
        let state = motion.at(truth.t_s);
        assert_eq!(state.head.rotation, truth.world_from_sensor);
        assert_eq!(state.head.angular_velocity, truth.angular_velocity_sensor);
        assert_eq!(state.eye.position, truth.head_position);
        assert_eq!(state.torso.rotation, truth.world_from_torso);
    }
}
