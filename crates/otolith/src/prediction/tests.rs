use super::*;
use super::profile::{damped_big_g, damped_g};
use super::adaptive::LEARNING_STRIDE_FACTOR;

const EXACT: f64 = 1e-9;

fn feed(predictor: &mut Predictor, rate_hz: f64, seconds: f64, rate: impl Fn(f64) -> Vector3<f64>) {
    let n = (seconds * rate_hz) as usize;
    for i in 0..n {
        let t = i as f64 / rate_hz;
        predictor.observe(t, &rate(t));
    }
}

#[test]
fn the_fit_is_exact_for_a_polynomial_at_variable_rate() {
    // ω = a + b t + c t² is reproduced exactly by the order-2 fit at any sample times
    // (readings as rates at their time stamps).
    let mut predictor = Predictor::for_integration(PredictionParams::default(), IntegrationMethod::ConingCorrected).unwrap();
    let mut t = 0.0;
    let omega = |t: f64| Vector3::new(0.3 + 2.0 * t - 4.0 * t * t, -1.0 + 0.5 * t, 0.2 * t * t);
    for i in 0..200 {
        t += 0.0005 + 0.0015 * ((i * 7919) % 13) as f64 / 13.0;
        predictor.observe(t, &omega(t));
    }
    let (value, slope) = predictor.main_fit();
    let expected_slope = Vector3::new(2.0 - 8.0 * t, 0.5, 0.4 * t);
    assert!((value - omega(t)).norm() < EXACT);
    assert!((slope - expected_slope).norm() < 1e-7);
}

#[test]
fn with_euler_integration_a_reading_stands_for_the_middle_of_its_interval() {
    // A reading is the mean rate over the interval ending at it: for a linear rate
    // ω = a + b t that is ω at the middle, and the fit gives ω and b at the newest time.
    let mut predictor = Predictor::for_integration(PredictionParams::default(), IntegrationMethod::Euler).unwrap();
    let omega = |t: f64| Vector3::new(0.3 + 2.0 * t, -1.0 + 0.5 * t, 0.2 * t);
    let mut t = 0.0;
    for i in 0..200 {
        let dt = 0.0005 + 0.0015 * ((i * 7919) % 13) as f64 / 13.0;
        t += dt;
        predictor.observe(t, &omega(t - 0.5 * dt));
    }
    let (value, slope) = predictor.main_fit();
    assert!((value - omega(t)).norm() < EXACT);
    assert!((slope - Vector3::new(2.0, 0.5, 0.2)).norm() < 1e-7);
}

#[test]
fn a_held_reading_is_integrated_but_not_fitted() {
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    let rate = Vector3::new(1.0, 0.0, 0.0);
    for i in 0..10 {
        predictor.observe(i as f64 * 0.001, &(rate * (1.0 + i as f64)));
    }
    let fitted = predictor.history_len();
    let held = rate * 10.0;
    predictor.observe(0.010, &held);
    predictor.observe(0.011, &held);
    assert_eq!(predictor.history_len(), fitted, "held readings are not fitted");
    assert_eq!(predictor.last_time_s(), Some(0.011));
}

#[test]
fn damped_functions_meet_their_series() {
    for &t in &[1e-6, 1e-3, 0.05, 10.0] {
        for &tau in &[1e-5, 0.01, 0.1] {
            let g = damped_g(tau, Some(t));
            let big_g = damped_big_g(tau, Some(t));
            let x = tau / t;
            let g_exact = t * -libm::expm1(-x);
            let big_g_exact = t * (tau + t * libm::expm1(-x));
            assert!((g - g_exact).abs() <= 1e-12 * tau, "g {t} {tau}");
            assert!((big_g - big_g_exact).abs() <= 1e-9 * tau * tau, "G {t} {tau}");
        }
    }
}

#[test]
fn without_samples_the_prediction_is_the_current_orientation() {
    let predictor = Predictor::new(PredictionParams::default()).unwrap();
    let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
    for method in PredictionMethod::ALL {
        let p = predictor.predict_with(method, &q, 0.05).unwrap();
        assert_eq!(p.world_from_sensor, q);
    }
}

#[test]
fn a_constant_rate_is_predicted_exactly_by_every_moving_method() {
    let rate = Vector3::new(1.0, -2.0, 0.5);
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    feed(&mut predictor, 1000.0, 3.0, |_| rate);
    let q = UnitQuaternion::identity();
    let expected = UnitQuaternion::from_scaled_axis(rate * 0.04);
    for method in [PredictionMethod::ConstantRate, PredictionMethod::ConstantAcceleration, PredictionMethod::Adaptive] {
        let p = predictor.predict_with(method, &q, 0.04).unwrap();
        assert!(p.world_from_sensor.angle_to(&expected) < 1e-7, "{method:?}");
    }
}

#[test]
fn names_round_trip() {
    for method in PredictionMethod::ALL {
        assert_eq!(PredictionMethod::from_name(method.name()), Some(method));
    }
    assert_eq!(PredictionMethod::from_name("kalman"), None);
}

/// A deterministic pseudo-random number in [−1, 1).
fn noise(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[test]
fn the_running_sum_fits_match_the_direct_fits() {
    // Jittered sampling at 285 Hz, 1000 Hz and 4000 Hz (where the longest window is
    // truncated to the history, less one sample), with noise, a gap, and times far from zero: the
    // experts' fits from the prefix sums agree with the direct least-squares fits to
    // rounding.
    for (rate_hz, start_s) in [(285.7, 0.0), (1000.0, 1e4), (4000.0, 3.0)] {
        let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
        let mut state = 7u64;
        let mut t = start_s;
        let mut worst = (0.0f64, 0.0f64);
        for i in 0..6000 {
            t += (1.0 + 0.3 * noise(&mut state)) / rate_hz + if i == 3000 { 0.5 } else { 0.0 };
            let s = (7.0 * t).sin();
            let rate = Vector3::new(8.0 * s, -3.0 * (5.0 * t).cos(), 2.0 * s * s) + Vector3::new(0.05, -0.02, 0.03) * noise(&mut state);
            predictor.observe(t, &rate);
            if i % 7 != 0 {
                continue;
            }
            let fast = predictor.current_experts();
            // The experts' windows stop one sample short of the history (the predecessor
            // of their first sample must be kept): the direct fits too.
            let direct = fit_nested(predictor.rate_samples().take(HISTORY_CAPACITY - 1), t, &predictor.windows_s, 2);
            for ((value, slope), (value_d, slope_d)) in fast.iter().zip(&direct) {
                worst.0 = worst.0.max((value - value_d).norm() / (1.0 + value_d.norm()));
                worst.1 = worst.1.max((slope - slope_d).norm() / (1.0 + slope_d.norm()));
            }
        }
        // Rounding of the prefix-sum differences, largest for the shortest window (a
        // few samples) with the origin up to `REBASE_WINDOWS` (4) longest windows back:
        // ~5e-8 of the rate and ~1e-5 of the acceleration, far below the gyro noise.
        assert!(worst.0 < 2e-7 && worst.1 < 4e-5, "{rate_hz} Hz: {worst:?}");
    }
}

#[test]
fn checkpoints_keep_their_interval_at_any_sample_rate() {
    for rate_hz in [285.7, 1000.0, 2000.0] {
        let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
        feed(&mut predictor, rate_hz, 2.0, |t| Vector3::new(t.sin(), 0.0, 1.0));
        let expected = 2.0 / predictor.params.score_interval_s;
        let taken = predictor.checkpoints.pushed as f64;
        assert!((taken - expected).abs() <= 1.0, "{rate_hz} Hz: {taken} checkpoints");
    }
    // 0: every sample.
    let params = PredictionParams { score_interval_s: 0.0, ..PredictionParams::default() };
    let mut predictor = Predictor::new(params).unwrap();
    feed(&mut predictor, 1000.0, 0.5, |_| Vector3::new(0.0, 1.0, 0.0));
    assert_eq!(predictor.checkpoints.pushed, 500);
}

#[test]
fn the_score_interval_is_validated() {
    for bad in [-0.001, f64::NAN, f64::INFINITY] {
        match Predictor::new(PredictionParams { score_interval_s: bad, ..PredictionParams::default() }) {
            Err(Error::InvalidParameter { field, .. }) => assert_eq!(field, "prediction.score_interval_s"),
            other => panic!("{bad}: {other:?}"),
        }
    }
    assert!(PredictionParams { score_interval_s: 0.0, ..PredictionParams::default() }.validate().is_ok());
}


#[test]
fn a_kink_in_the_rate_shrinks_the_adaptive_acceleration() {
    let shrunk = PredictionParams::default();
    assert!(shrunk.adaptive_disagreement_ratio.is_finite(), "on by default");
    let kept = PredictionParams { adaptive_disagreement_ratio: f64::INFINITY, ..shrunk };
    let acceleration = |params: PredictionParams, rate: &dyn Fn(f64) -> Vector3<f64>, seconds: f64| {
        let mut predictor = Predictor::new(params).unwrap();
        feed(&mut predictor, 1000.0, seconds, rate);
        predictor.estimate(PredictionMethod::Adaptive, 0.02).unwrap().acceleration
    };
    // A steady acceleration: every window's quadratic is exact, they agree, nothing shrinks.
    let steady = |t: f64| Vector3::new(2.0 * t, 0.5, 0.0);
    let (a, b) = (acceleration(shrunk, &steady, 3.0), acceleration(kept, &steady, 3.0));
    assert!((a - b).norm() < EXACT * b.norm().max(1.0), "{a} vs {b}");
    // The same, then the rate turning at 1000 rad/s² for 4 ms: the short window follows,
    // the long one does not, and the extrapolated acceleration is cut.
    let kinked = |t: f64| steady(t) + Vector3::new(1000.0 * (t - 2.996).max(0.0), 0.0, 0.0);
    let (a, b) = (acceleration(shrunk, &kinked, 3.0), acceleration(kept, &kinked, 3.0));
    assert!(a.norm() < 0.2 * b.norm(), "{a} vs {b}");
}

#[test]
fn each_anchor_learns_from_checkpoints_whose_horizons_do_not_overlap() {
    // 20/40/70/100 ms over 20 ms checkpoints: the horizons stop overlapping at every 1st,
    // 2nd, 3rd, 5th, and every other one of those is learned from (2, 4, 6, 10); every other
    // sample when each sample is a checkpoint.
    assert_eq!(Predictor::strides_for(&PredictionParams::default()), [2, 4, 6, 10]);
    let every_sample = PredictionParams { score_interval_s: 0.0, ..PredictionParams::default() };
    assert_eq!(Predictor::strides_for(&every_sample), [LEARNING_STRIDE_FACTOR; ANCHORS]);
    // The 100 ms anchor learns from a fifth of the checkpoints the 20 ms one does.
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    feed(&mut predictor, 1000.0, 2.0, |t| Vector3::new((5.0 * t).sin(), 0.2, 0.0));
    let (short, long) = (predictor.anchors[0].steps, predictor.anchors[ANCHORS - 1].steps);
    assert!(short.abs_diff(5 * long) <= 5, "{short} vs {long}");
}

#[test]
fn a_step_given_by_the_caller_gives_the_same_predictor() {
    // The tracker hands over its own integration step; it is used only when it starts at
    // the predictor's newest sample, and then the state is the one the predictor would
    // have integrated itself, bit for bit. A step from another sample (one the predictor
    // skipped) is ignored: a wrong rotation given with it changes nothing.
    let params = PredictionParams::default();
    let mut own = Predictor::new(params).unwrap();
    let mut given = Predictor::new(params).unwrap();
    let wrong = gyro_integration::exp(&Vector3::new(0.3, -0.2, 0.1));
    let rate_at = |i: usize| Vector3::new((0.01 * i as f64).sin() * 3.0, 1.0, -0.5 * (0.02 * i as f64).cos());
    let mut previous: Option<(f64, Vector3<f64>)> = None;
    for i in 0..3000 {
        let t = i as f64 * 0.001;
        let rate = rate_at(i);
        own.observe(t, &rate);
        let step = previous.map(|(from_s, from_rate)| {
            let delta = gyro_integration::exp(&gyro_integration::rotation_vector(IntegrationMethod::default(), &from_rate, &rate, t - from_s));
            // Every 50th sample the step claims to start a little later (a skipped sample).
            if i % 50 == 0 { (from_s + 1e-4, wrong) } else { (from_s, delta) }
        });
        given.observe_step(t, &rate, &rate, step.as_ref().map(|(from_s, delta)| (*from_s, delta)));
        previous = Some((t, rate));
    }
    assert_eq!(own, given);
}
