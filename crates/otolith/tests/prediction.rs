//! Predictive tracking (sec. VII): the SO(3) integration of the rate profiles, the
//! Savitzky–Golay estimates at variable rate, bad input, and the paper's evaluation on the
//! simulator (fast preset: ~240 °/s, ~850 °/s², 1000 Hz) with the table printed
//! (`cargo test -p otolith --test prediction -- --nocapture`).

use otolith::prediction::{
    integrate_rate_profile, MotionEstimate, PredictionMethod, PredictionParams, Predictor, LONG_HORIZON_S,
};
use otolith::gyro_integration::IntegrationMethod;
use otolith::{Error, Params, Tracker, UnitQuaternion, Vector3};

/// The sub-stepped integration against a fine RK4 solution, rad.
const PROFILE_TOLERANCE_RAD: f64 = 1e-8;
/// The third-order Magnus closed form against the integration at small angles, rad.
const MAGNUS_TOLERANCE_RAD: f64 = 1e-7;
/// Rate estimate of a smooth signal at variable sample times, rad/s.
const RATE_TOLERANCE_RAD_S: f64 = 1e-4;
/// Acceleration estimate of the same, rad/s².
const ACCEL_TOLERANCE_RAD_S2: f64 = 0.05;
/// |q| − 1.
const UNIT_TOLERANCE: f64 = 1e-12;

/// `Δ̇ = ½ Δ ⊗ ω(τ)` by classical RK4 with `steps` steps, renormalised at the end.
fn rk4(profile: &MotionEstimate, horizon_s: f64, steps: usize) -> UnitQuaternion<f64> {
    use nalgebra::Quaternion;
    let derivative = |q: &Quaternion<f64>, tau: f64| {
        let w = profile.rate_at(tau);
        q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5
    };
    let mut q = Quaternion::new(1.0, 0.0, 0.0, 0.0);
    let h = horizon_s / steps as f64;
    for k in 0..steps {
        let tau = k as f64 * h;
        let k1 = derivative(&q, tau);
        let k2 = derivative(&(q + k1 * (0.5 * h)), tau + 0.5 * h);
        let k3 = derivative(&(q + k2 * (0.5 * h)), tau + 0.5 * h);
        let k4 = derivative(&(q + k3 * h), tau + h);
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    UnitQuaternion::new_normalize(q)
}

#[test]
fn constant_acceleration_is_integrated_exactly_on_so3() {
    // Fast and strongly coning: 10 rad/s about x, 300 rad/s² about y, over 100 ms (~60°).
    let profile = MotionEstimate {
        rate: Vector3::new(10.0, 0.0, 1.0),
        acceleration: Vector3::new(0.0, 300.0, -20.0),
        damping_s: None,
    };
    for horizon in [0.005, 0.02, 0.1] {
        let fine = rk4(&profile, horizon, 200_000);
        let predicted = integrate_rate_profile(&profile, horizon);
        assert!(predicted.angle_to(&fine) < PROFILE_TOLERANCE_RAD, "h {horizon}: {}", predicted.angle_to(&fine));
        // A first-order step (no coning) is visibly wrong here.
        let first_order = UnitQuaternion::from_scaled_axis(profile.integral(horizon));
        if horizon >= 0.02 {
            assert!(first_order.angle_to(&fine) > 100.0 * PROFILE_TOLERANCE_RAD);
        }
    }
}

#[test]
fn damped_profiles_are_integrated_exactly_too() {
    let profile = MotionEstimate {
        rate: Vector3::new(-3.0, 8.0, 2.0),
        acceleration: Vector3::new(150.0, 40.0, -90.0),
        damping_s: Some(0.03),
    };
    for horizon in [0.02, 0.1, 0.5] {
        let fine = rk4(&profile, horizon, 200_000);
        let predicted = integrate_rate_profile(&profile, horizon);
        assert!(predicted.angle_to(&fine) < PROFILE_TOLERANCE_RAD, "h {horizon}: {}", predicted.angle_to(&fine));
    }
}

#[test]
fn the_third_order_magnus_expansion_matches_at_small_angles() {
    // φ = ωh + ½αh² + (1/12)(ωh)×(αh²) is exact to third order in h.
    let rate = Vector3::new(2.0, -1.0, 0.5);
    let acceleration = Vector3::new(-10.0, 30.0, 5.0);
    let profile = MotionEstimate { rate, acceleration, damping_s: None };
    let h = 0.01;
    let phi = rate * h + acceleration * (0.5 * h * h) + (rate * h).cross(&(acceleration * (h * h))) / 12.0;
    let closed_form = UnitQuaternion::from_scaled_axis(phi);
    assert!(integrate_rate_profile(&profile, h).angle_to(&closed_form) < MAGNUS_TOLERANCE_RAD);
}

#[test]
fn rate_and_acceleration_are_estimated_at_variable_sample_times() {
    // ω(t) = A sin(2π f t) per axis, sampled with jittered intervals of 0.5–2 ms.
    let omega = |t: f64| {
        let s = (2.0 * std::f64::consts::PI * 1.5 * t).sin();
        Vector3::new(3.0 * s, -2.0 * s, 1.0 * s)
    };
    let alpha = |t: f64| {
        let c = 2.0 * std::f64::consts::PI * 1.5 * (2.0 * std::f64::consts::PI * 1.5 * t).cos();
        Vector3::new(3.0 * c, -2.0 * c, 1.0 * c)
    };
    // Readings are rates at their time stamps here (not means over the interval before).
    let params = PredictionParams { order: 3, ..PredictionParams::default() };
    let mut predictor = Predictor::for_integration(params, IntegrationMethod::ConingCorrected).unwrap();
    let mut t = 0.0;
    let mut state = 12345u64;
    for _ in 0..2000 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        t += 0.0005 + 0.0015 * ((state >> 33) as f64 / (1u64 << 31) as f64);
        predictor.observe(t, &omega(t));
    }
    let estimate = predictor.estimate(PredictionMethod::ConstantAcceleration, 0.02).unwrap();
    assert!((estimate.rate - omega(t)).norm() < RATE_TOLERANCE_RAD_S, "{}", (estimate.rate - omega(t)).norm());
    assert!((estimate.acceleration - alpha(t)).norm() < ACCEL_TOLERANCE_RAD_S2);
}

#[test]
fn bad_horizons_are_rejected_and_long_ones_flagged() {
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    for i in 0..100 {
        predictor.observe(i as f64 * 0.001, &Vector3::new(0.5, 0.0, 0.0));
    }
    let q = UnitQuaternion::identity();
    for horizon in [-0.01, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for method in PredictionMethod::ALL {
            match predictor.predict_with(method, &q, horizon) {
                Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, "horizon_s"),
                other => panic!("{horizon}: {other:?}"),
            }
        }
    }
    let p = predictor.predict(&q, 2.0).unwrap();
    assert!(p.long_horizon && p.horizon_s == 2.0);
    assert!(!predictor.predict(&q, LONG_HORIZON_S).unwrap().long_horizon);
    assert!((p.world_from_sensor.norm() - 1.0).abs() < UNIT_TOLERANCE);
    assert_eq!(predictor.predict(&q, 0.0).unwrap().world_from_sensor, q);
}

#[test]
fn predictions_stay_unit_and_finite_on_wild_input() {
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    let q = UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1);
    let mut t = 0.0;
    for i in 0..3000u64 {
        t += if i % 97 == 0 { 0.5 } else { 1e-4 + (i % 7) as f64 * 3e-4 };
        let big = if i % 13 == 0 { 30.0 } else { -0.01 };
        let rate = Vector3::new(big, (i as f64).sin() * 20.0, if i % 101 == 0 { f64::NAN } else { 1.0 });
        predictor.observe(t, &rate);
        predictor.observe(t, &rate); // repeated time: ignored
        predictor.observe(f64::NAN, &rate);
        for method in PredictionMethod::ALL {
            for horizon in [0.0, 0.02, 0.1, 5.0] {
                let p = predictor.predict_with(method, &q, horizon).unwrap();
                assert!(p.world_from_sensor.coords.iter().all(|v| v.is_finite()));
                assert!((p.world_from_sensor.norm() - 1.0).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn a_gap_clears_the_history() {
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    for i in 0..50 {
        predictor.observe(i as f64 * 0.001, &Vector3::new(1.0 + 1e-3 * i as f64, 0.0, 0.0));
    }
    assert_eq!(predictor.history_len(), 50);
    predictor.observe(10.0, &Vector3::new(0.0, 1.0, 0.0));
    assert_eq!(predictor.history_len(), 1);
    let estimate = predictor.estimate(PredictionMethod::ConstantAcceleration, 0.02).unwrap();
    assert_eq!(estimate.rate, Vector3::new(0.0, 1.0, 0.0));
    assert_eq!(estimate.acceleration, Vector3::zeros());
}

#[test]
fn the_tracker_passes_held_gyro_readings_as_held() {
    // The tracker's calibrated rate changes at every sample (the gyro bias is re-estimated),
    // so a re-sent raw reading is recognised from the raw values: integrated, not fitted.
    let mut tracker = Tracker::new(Params::default()).unwrap();
    let accel = Vector3::new(0.0, 0.0, 9.81);
    let rate_hz = 100.0;
    let sample = |t_s: f64, gyro: Vector3<f64>| otolith::Sample { t_s, gyro, accel, mag: None, temperature_c: None };
    let moving = |t: f64| Vector3::new(2.0 * (3.0 * t).sin(), 0.5, 0.0);
    // 20 s of motion (the bias estimates are running), then a gap that clears the
    // prediction history and 10 samples.
    for i in 0..2000 {
        let t = i as f64 / rate_hz;
        tracker.update(&sample(t, moving(t)));
    }
    for i in 0..10 {
        let t = 21.0 + i as f64 / rate_hz;
        tracker.update(&sample(t, moving(t)));
    }
    let fitted = tracker.state().predictor.history_len();
    assert_eq!(fitted, 10);
    let held = Vector3::new(1.5, 0.5, 0.0);
    let mut calibrated = Vec::new();
    for i in 10..14 {
        tracker.update(&sample(21.0 + i as f64 / rate_hz, held));
        calibrated.push(tracker.state().rate);
    }
    assert!(calibrated.windows(2).any(|w| w[0] != w[1]), "the premise: calibrated rates differ");
    assert_eq!(tracker.state().predictor.history_len(), fitted + 1, "only the first of four equal readings is fitted");
}

#[test]
fn the_slow_rotation_ramp_shortens_the_horizon() {
    let params = PredictionParams {
        method: PredictionMethod::ConstantRate,
        slow_rate_rad_s: 0.2,
        ..PredictionParams::default()
    };
    let mut predictor = Predictor::new(params).unwrap();
    for i in 0..100 {
        predictor.observe(i as f64 * 0.001, &Vector3::new(0.1, 0.0, 0.0));
    }
    let q = UnitQuaternion::identity();
    // |ω|/r = 0.5: factor 3·0.25 − 2·0.125 = 0.5.
    let angle = predictor.predict(&q, 0.1).unwrap().world_from_sensor.angle();
    assert!((angle - 0.1 * 0.1 * 0.5).abs() < 1e-9, "{angle}");
}

#[test]
fn invalid_parameters_name_their_field() {
    let cases: [(PredictionParams, &str); 5] = [
        (PredictionParams { window_s: 0.0, ..Default::default() }, "prediction.window_s"),
        (PredictionParams { order: 4, ..Default::default() }, "prediction.order"),
        (PredictionParams { slow_rate_rad_s: -1.0, ..Default::default() }, "prediction.slow_rate_rad_s"),
        (
            PredictionParams { adaptive_window_min_s: 0.05, adaptive_window_max_s: 0.01, ..Default::default() },
            "prediction.adaptive_window_max_s",
        ),
        (PredictionParams { selection_power: f64::NAN, ..Default::default() }, "prediction.selection_power"),
    ];
    for (params, expected) in cases {
        match Predictor::new(params) {
            Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, expected),
            other => panic!("{expected}: {other:?}"),
        }
    }
    assert!(PredictionParams::default().validate().is_ok());
    assert_eq!(PredictionMethod::default(), PredictionMethod::Adaptive);
}

// --- The paper's evaluation on the simulator -------------------------------------------

const HORIZONS_S: [f64; 4] = [0.02, 0.04, 0.06, 0.1];
const MOVING_RATE_RAD_S: f64 = 10.0 * std::f64::consts::PI / 180.0;
const SIM_DURATION_S: f64 = 20.0;

/// Mean and worst error, degrees, `[horizon][method]`, against the tracker's own estimate
/// at `t + h` (slerped), over samples with a true rate above 10 °/s.
fn evaluate(params: &Params, recording: &otolith_sim::Recording) -> [[(f64, f64); 4]; 4] {
    let mut tracker = Tracker::new(params.clone()).unwrap();
    let n = recording.len();
    let dt = recording.dt();
    let mut estimates = Vec::with_capacity(n);
    let mut predictions = Vec::with_capacity(n);
    for sample in &recording.samples {
        tracker.update(sample);
        let q = tracker.state().world_from_sensor;
        estimates.push(q);
        let mut row = [[UnitQuaternion::identity(); 4]; 4];
        if let Some(q) = q {
            for (hi, &h) in HORIZONS_S.iter().enumerate() {
                for (mi, method) in PredictionMethod::ALL.into_iter().enumerate() {
                    row[hi][mi] = tracker.state().predictor.predict_with(method, &q, h).unwrap().world_from_sensor;
                }
            }
        }
        predictions.push(row);
    }
    let mut sums = [[(0.0, 0.0, 0usize); 4]; 4];
    for i in 0..n {
        if recording.truth[i].angular_velocity_sensor.norm() < MOVING_RATE_RAD_S || estimates[i].is_none() {
            continue;
        }
        for (hi, &h) in HORIZONS_S.iter().enumerate() {
            let steps = h / dt;
            let k = i + steps.floor() as usize;
            if k + 1 >= n {
                continue;
            }
            let (Some(a), Some(b)) = (estimates[k], estimates[k + 1]) else { continue };
            let reference = a.slerp(&b, steps - steps.floor());
            for mi in 0..4 {
                let e = predictions[i][hi][mi].angle_to(&reference).to_degrees();
                let s = &mut sums[hi][mi];
                s.0 += e;
                s.1 = f64::max(s.1, e);
                s.2 += 1;
            }
        }
    }
    sums.map(|row| row.map(|(sum, max, count)| (sum / count as f64, max)))
}

fn print_table(title: &str, table: &[[(f64, f64); 4]; 4]) {
    println!("\n{title}: average / worst error vs the tracker's estimate at t + h, degrees");
    print!("{:<24}", "method");
    for h in HORIZONS_S {
        print!("{:>18}", format!("{:.0} ms", h * 1000.0));
    }
    println!();
    for (mi, method) in PredictionMethod::ALL.into_iter().enumerate() {
        print!("{:<24}", method.name());
        for row in table {
            print!("{:>18}", format!("{:.3} / {:.3}", row[mi].0, row[mi].1));
        }
        println!();
    }
}

#[test]
fn on_the_simulator_each_method_beats_the_previous_one() {
    let recording = otolith_sim::simulate(&otolith_sim::SimConfig::fast().with_duration_s(SIM_DURATION_S));
    // Dead reckoning only: the reference then differs from the prediction by the
    // prediction error alone (the tracker's tilt and yaw corrections add their own).
    let gyro_only = Params { tilt_correction: false, yaw_correction: false, ..Params::default() };
    let table = evaluate(&gyro_only, &recording);
    print_table("simulator, fast preset, 1000 Hz, dead reckoning", &table);
    print_table("simulator, fast preset, 1000 Hz, default tracker", &evaluate(&Params::default(), &recording));
    let [none, rate, acceleration, adaptive] = [0, 1, 2, 3];
    for (hi, row) in table.iter().enumerate() {
        assert!(row[rate].0 < 0.2 * row[none].0, "horizon {hi}");
        assert!(row[acceleration].0 < 0.6 * row[rate].0, "horizon {hi}");
        assert!(row[adaptive].0 < row[acceleration].0, "horizon {hi}");
    }
    // The paper's 20 ms figures for its fast motion: constant acceleration 0.076° average,
    // 0.359° worst. The simulated sensor is at least as good.
    assert!(table[0][acceleration].0 < 0.076 && table[0][acceleration].1 < 0.359);
    assert!(table[0][adaptive].0 < 0.9 * table[0][acceleration].0);
}

// --- Cost ------------------------------------------------------------------------------

/// Average cost of `Predictor::observe` at 1000 Hz on simulated fast head motion (default
/// checkpoint interval, and 5 ms and every sample for comparison) and of one prediction per
/// method. Timing only, no assertion:
/// `cargo test --release -p otolith --test prediction -- --ignored --nocapture cost`.
#[test]
#[ignore]
fn cost_of_observe_and_predict() {
    use std::hint::black_box;
    use std::time::Instant;
    let recording = otolith_sim::simulate(&otolith_sim::SimConfig::fast().with_duration_s(20.0));
    let rates: Vec<(f64, Vector3<f64>)> = recording.samples.iter().map(|s| (s.t_s, s.gyro)).collect();
    let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
    let default = PredictionParams::default();
    for interval in [default.score_interval_s, 0.005, 0.0] {
        let params = PredictionParams { score_interval_s: interval, ..default };
        let mut best = f64::INFINITY;
        let mut predictor = Predictor::new(params).unwrap();
        for _ in 0..10 {
            predictor = Predictor::new(params).unwrap();
            let start = Instant::now();
            for (t, rate) in &rates {
                predictor.observe(black_box(*t), black_box(rate));
            }
            best = best.min(start.elapsed().as_secs_f64() / rates.len() as f64);
        }
        println!("observe, score_interval_s = {interval}: {:.0} ns per sample (1000 Hz)", best * 1e9);
        if interval != default.score_interval_s {
            continue;
        }
        for method in PredictionMethod::ALL {
            let mut best = f64::INFINITY;
            for _ in 0..10 {
                let start = Instant::now();
                for _ in 0..2000 {
                    black_box(predictor.predict_with(method, black_box(&q), black_box(0.04)).unwrap());
                }
                best = best.min(start.elapsed().as_secs_f64() / 2000.0);
            }
            println!("predict_with({}, 40 ms): {:.0} ns", method.name(), best * 1e9);
        }
    }
}
