//! Head position on simulated seated sessions: the paper's Fig. 11 comparison (sec. VIII).
//!
//! The paper reports that after one minute double integration is off by more than 500 m
//! while the kinematic model stays within 1.1 m. The bounds below come from measurement
//! (`otolith bench position --seeds 1-10`, and this module's runs with the true orientation;
//! default `PositionParams`, otolith-sim default sessions: 400 µg/√Hz, offsets up to ±50 mg, 3°
//! torso lean) with margin; the measured values are given next to each.

mod position_support;

use otolith::kinematics::{PositionMethod, PositionParams};
use otolith::{Params, Tracker, Vector3};
use position_support::{run, run_all, session, session_with, OrientationSource};

const SEEDS: [u64; 3] = [1, 2, 3];
const DURATION_S: f64 = 60.0;

/// Kinematic model, tracker orientation, error at 60 s (measured ≤ 0.20 m over seeds 1–10;
/// mostly the tracker's heading error, up to 114° on seed 1, times the neck's forward part).
const TORSO_BOUND_60S_M: f64 = 0.5;
/// Neck model, tracker orientation, largest error over the session (measured ≤ 0.26 m).
const NECK_BOUND_M: f64 = 0.35;
/// Double integration, tracker orientation, smallest error at 60 s (measured ≥ 48 m on
/// seeds 1–3, ≥ 33 m over seeds 1–10, 2026-12-15: less than before since the inclination
/// improved; the tilt error left is mostly the uncorrected accelerometer offset).
const INTEGRATE_MIN_60S_M: f64 = 25.0;
/// Double integration must be worse than the kinematic model by at least this factor at
/// 60 s (measured ≥ 500).
const INTEGRATE_OVER_TORSO_MIN: f64 = 100.0;

/// True orientation: kinematic model at 60 s (measured ≤ 0.035 m) and RMS (≤ 0.033 m).
const TRUE_ORIENTATION_TORSO_60S_M: f64 = 0.1;
const TRUE_ORIENTATION_TORSO_RMS_M: f64 = 0.06;
/// True orientation: the neck model misses only the torso lean (measured ≤ 0.035 m).
const TRUE_ORIENTATION_NECK_BOUND_M: f64 = 0.06;
/// True orientation: double integration at 60 s (measured ≥ 283 m over seeds 1–10).
const TRUE_ORIENTATION_INTEGRATE_MIN_60S_M: f64 = 200.0;

#[test]
fn the_kinematic_model_stays_bounded_where_double_integration_explodes() {
    for seed in SEEDS {
        let recording = session(seed, DURATION_S);
        let traces = run_all(&recording, PositionParams::default(), OrientationSource::Tracker);
        let [neck, torso, integrate] = [&traces[0], &traces[1], &traces[2]];
        assert_eq!(torso.method, PositionMethod::Torso);
        let torso_60 = torso.error_at(DURATION_S);
        let integrate_60 = integrate.error_at(DURATION_S);
        println!(
            "seed {seed}: @10 s neck {:.3} torso {:.3} integrate {:.1}; @60 s neck {:.3} torso {torso_60:.3} \
             integrate {integrate_60:.1} m",
            neck.error_at(10.0),
            torso.error_at(10.0),
            integrate.error_at(10.0),
            neck.error_at(DURATION_S),
        );
        assert!(torso_60 < TORSO_BOUND_60S_M, "seed {seed}: torso {torso_60} m at 60 s");
        assert!(torso.max() < TORSO_BOUND_60S_M, "seed {seed}: torso max {} m", torso.max());
        assert!(neck.max() < NECK_BOUND_M, "seed {seed}: neck max {} m", neck.max());
        assert!(integrate_60 > INTEGRATE_MIN_60S_M, "seed {seed}: integrate only {integrate_60} m");
        assert!(integrate_60 > INTEGRATE_OVER_TORSO_MIN * torso_60, "seed {seed}");
    }
}

#[test]
fn with_the_true_orientation_the_kinematic_model_is_within_centimetres() {
    for seed in SEEDS {
        let recording = session(seed, DURATION_S);
        let traces = run_all(&recording, PositionParams::default(), OrientationSource::Truth);
        let [neck, torso, integrate] = [&traces[0], &traces[1], &traces[2]];
        assert!(torso.error_at(DURATION_S) < TRUE_ORIENTATION_TORSO_60S_M, "seed {seed}: {}", torso.error_at(60.0));
        assert!(torso.rms() < TRUE_ORIENTATION_TORSO_RMS_M, "seed {seed}: rms {}", torso.rms());
        assert!(neck.max() < TRUE_ORIENTATION_NECK_BOUND_M, "seed {seed}: neck {}", neck.max());
        assert!(integrate.error_at(DURATION_S) > TRUE_ORIENTATION_INTEGRATE_MIN_60S_M, "seed {seed}");
    }
}

#[test]
fn the_undamped_model_follows_a_lean_exactly_with_ideal_sensors() {
    // Ideal sensors, true orientation, a 10° lean with a 4 s period, no decay, return or
    // learning: the radial part of the velocity is kept (eq. 16 would discard it, and its
    // hard projection let direction errors grow while the torso turns: 0.24–0.39 m at
    // 60 s, seeds 1–3), so the model tracks the lean to a millimetre (measured ≤ 0.6 mm).
    const UNDAMPED_BOUND_M: f64 = 0.005;
    let undamped = PositionParams {
        velocity_decay_time_constant_s: f64::INFINITY,
        torso_return_time_constant_s: f64::INFINITY,
        accel_bias_time_constant_s: f64::INFINITY,
        accel_offset_time_constant_s: f64::INFINITY,
        ..PositionParams::default()
    };
    let recording = session_with(2, DURATION_S, Some((10.0, 4.0)), true);
    let follow = run(&recording, PositionMethod::Torso, undamped, OrientationSource::Truth);
    let neck = run(&recording, PositionMethod::Neck, undamped, OrientationSource::Truth);
    assert!(follow.max() < UNDAMPED_BOUND_M, "torso: {} m", follow.max());
    assert!(neck.max() > 10.0 * UNDAMPED_BOUND_M, "the lean must be visible: {}", neck.max());
}

#[test]
fn position_is_never_nan_when_the_accelerometer_saturates_or_drops_out() {
    const DURATION_S: f64 = 12.0;
    /// Torso bound during and after the bad stretch (measured ≤ 0.25 m).
    const TORSO_BOUND_M: f64 = 0.5;
    let recording = session(4, DURATION_S);
    for method in PositionMethod::ALL {
        let params = Params { position: Some(method), ..Params::default() };
        let mut tracker = Tracker::new(params).unwrap();
        let mut first = None;
        for (index, (sample, truth)) in recording.iter().enumerate() {
            let mut sample = *sample;
            let t = truth.t_s;
            if index % 97 == 0 {
                sample.accel = Vector3::new(f64::NAN, 0.0, 9.8);
            } else if (5.0..5.5).contains(&t) {
                sample.accel = Vector3::new(0.0, 1e6, 0.0); // saturated
            } else if (7.0..7.2).contains(&t) {
                sample.accel = Vector3::zeros(); // dropped out
            } else if (9.0..9.01).contains(&t) {
                sample.accel = Vector3::new(0.0, 0.0, 150.0); // just below the range: a shock
            }
            let output = tracker.update(&sample);
            let position = output.position.expect("position enabled");
            assert!(position.iter().all(|v| v.is_finite()), "{method:?} at {t} s: {position:?}");
            first.get_or_insert(position);
            if method != PositionMethod::Integrate {
                let error = (position - truth.head_position).norm();
                assert!(error < TORSO_BOUND_M, "{method:?} at {t} s: {error} m");
            }
        }
        assert!(first.unwrap().norm() < 1e-9, "{method:?} starts at the neutral pose");
    }
}
