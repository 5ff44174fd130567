use super::*;
use crate::math::gain_from_time_constant;
use nalgebra::UnitQuaternion;
use std::vec::Vec;

const DEGREE: f64 = core::f64::consts::PI / 180.0;
const G: f64 = crate::STANDARD_GRAVITY;
/// Per-axis gyro white noise per sample: 0.005 °/s/√Hz at 1 kHz.
const GYRO_NOISE_RAD_S: f64 = 0.16 * DEGREE;
/// Per-axis accelerometer white noise per sample.
const ACCEL_NOISE_MPS2: f64 = 0.05;
/// Rest must be declared within this time after the window has elapsed, s.
const REST_LATENCY_TOLERANCE_S: f64 = 0.05;
/// Learned bias versus truth at a temperature that was learned for a long time, rad/s.
const LEARNED_BIAS_TOLERANCE_RAD_S: f64 = 0.01 * DEGREE;
/// Exact arithmetic checks.
const EXACT_TOLERANCE: f64 = 1e-12;
/// When motion starts, rest may still be answered this long: the band-limiting low-pass
/// (τₙ = 20 ms) and the spread's low-pass need a few samples to see it, and the decision
/// holds until the rest interval (20 ms by default) ends, s.
const MOTION_ONSET_LATENCY_S: f64 = 0.025;

/// Per-axis standard deviation, after the rest detector's band-limiting low-pass, of white
/// noise with per-sample deviation `sigma` at a step `dt_s`: σ √(α/(2 − α)).
fn band_limited(sigma: f64, dt_s: f64) -> f64 {
    let alpha = gain_from_time_constant(dt_s, GyroCalibrationParams::default().rest_noise_time_constant_s);
    sigma * sqrt(alpha / (2.0 - alpha))
}

/// Deterministic noise: the simulator's generator (the one generator of the workspace).
use otolith_sim::rng::Rng;

fn noise3(rng: &mut Rng, sigma: f64) -> Vector3<f64> {
    Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()) * sigma
}

/// A simulated IMU: orientation, bias as a function of temperature, white noise.
struct Sim {
    rng: Rng,
    world_from_sensor: UnitQuaternion<f64>,
    t_s: f64,
    temperature_c: f64,
    report_temperature: bool,
    bias: fn(f64) -> Vector3<f64>,
    gyro_noise: f64,
    accel_noise: f64,
    dt_range_s: (f64, f64),
}

/// What one run of the simulator saw.
#[derive(Debug)]
struct Run {
    /// Time of the first at-rest answer since the start of the run, s.
    first_rest_s: Option<f64>,
    /// Samples answered at rest.
    rest_samples: usize,
    /// Samples not at rest after the first at-rest answer.
    dropouts: usize,
    samples: usize,
}

fn constant_bias(_t: f64) -> Vector3<f64> {
    Vector3::new(0.5, -0.3, 0.2) * DEGREE
}

impl Sim {
    fn new(seed: u64) -> Self {
        Self {
            rng: Rng::new(seed),
            world_from_sensor: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            t_s: 0.0,
            temperature_c: 25.0,
            report_temperature: true,
            bias: constant_bias,
            gyro_noise: GYRO_NOISE_RAD_S,
            accel_noise: ACCEL_NOISE_MPS2,
            dt_range_s: (0.001, 0.001),
        }
    }

    fn dt(&mut self) -> f64 {
        let (low, high) = self.dt_range_s;
        low + (high - low) * self.rng.uniform()
    }

    /// One sample with true sensor-frame rate `omega`; returns (raw gyro, accel, dt).
    fn sample(&mut self, omega: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64) {
        let dt = self.dt();
        self.world_from_sensor *= UnitQuaternion::from_scaled_axis(omega * dt);
        self.t_s += dt;
        let accel = self
            .world_from_sensor
            .inverse_transform_vector(&Vector3::new(0.0, 0.0, G))
            + noise3(&mut self.rng, self.accel_noise);
        let gyro = omega + (self.bias)(self.temperature_c) + noise3(&mut self.rng, self.gyro_noise);
        (gyro, accel, dt)
    }

    /// Runs for `duration_s` with sensor-frame rate `omega(t since start)`.
    fn run(
        &mut self,
        calibration: &mut GyroCalibration,
        duration_s: f64,
        omega: impl Fn(f64) -> Vector3<f64>,
    ) -> Run {
        let start = self.t_s;
        let mut run = Run {
            first_rest_s: None,
            rest_samples: 0,
            dropouts: 0,
            samples: 0,
        };
        while self.t_s - start < duration_s {
            let (gyro, accel, dt) = self.sample(&omega(self.t_s - start));
            let temperature = self.report_temperature.then_some(self.temperature_c);
            let at_rest = calibration.observe(&gyro, &accel, temperature, dt);
            assert_eq!(at_rest, calibration.is_at_rest());
            run.samples += 1;
            if at_rest {
                run.rest_samples += 1;
                run.first_rest_s.get_or_insert(self.t_s - start);
            } else if run.first_rest_s.is_some() {
                run.dropouts += 1;
            }
        }
        run
    }
}

fn still(_t: f64) -> Vector3<f64> {
    Vector3::zeros()
}

fn calibration() -> GyroCalibration {
    GyroCalibration::new(GyroCalibrationParams::default()).unwrap()
}

fn assert_close(a: &Vector3<f64>, b: &Vector3<f64>, tolerance: f64) {
    assert!(
        (a - b).amax() <= tolerance,
        "{a:?} vs {b:?}: {} > {tolerance}",
        (a - b).amax()
    );
}

#[test]
fn defaults_are_valid() {
    GyroCalibrationParams::default().validate().unwrap();
}

#[test]
fn correct_matches_hand_computation() {
    // K = [[2,1,0],[0,4,0],[0,0,0.5]]  =>  K⁻¹ = [[0.5,-0.125,0],[0,0.25,0],[0,0,2]].
    let mut c = calibration();
    let k = Matrix3::new(2.0, 1.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.5);
    c.set_scale(k).unwrap();
    let b = Vector3::new(0.1, 0.2, 0.3);
    c.set_bias_table(&[BiasBin {
        temperature_c: 20.5,
        bias: b,
        weight_s: 1.0,
    }])
    .unwrap();
    // raw − b = (3, 4, 1)  =>  ω = (0.5·3 − 0.125·4, 0.25·4, 2·1) = (1, 1, 2).
    let raw = b + Vector3::new(3.0, 4.0, 1.0);
    assert_close(
        &c.correct(&raw, Some(20.5)),
        &Vector3::new(1.0, 1.0, 2.0),
        EXACT_TOLERANCE,
    );
    // K ω reproduces raw − b (eq. 4).
    assert_close(
        &(k * c.correct(&raw, Some(20.5)) + b),
        &raw,
        EXACT_TOLERANCE,
    );
    // Without a temperature and nothing else known: no bias.
    assert_close(
        &c.correct(&raw, None),
        &(c.scale_inverse() * raw),
        EXACT_TOLERANCE,
    );
}

#[test]
fn stationary_noisy_stream_is_at_rest_after_the_window() {
    let mut c = calibration();
    let mut sim = Sim::new(1);
    sim.report_temperature = false;
    let run = sim.run(&mut c, 6.0, still);
    let first = run.first_rest_s.expect("never at rest");
    let window = c.params().rest_window_s;
    std::println!("stationary 1 kHz: at rest after {first:.4} s");
    assert!(
        first >= window,
        "at rest after {first} s, before the window"
    );
    assert!(
        first <= window + REST_LATENCY_TOLERANCE_S,
        "at rest only after {first} s"
    );
    assert_eq!(run.dropouts, 0, "rest flickered off");
    assert_eq!(c.rest_count(), 1);
    let d = c.diagnostics();
    std::println!(
        "gyro spread {:.4} °/s, accel spread {:.4} m/s²",
        d.gyro_spread_rad_s / DEGREE,
        d.accel_spread_mps2
    );
    // About √3 σ of the band-limited noise.
    assert!((d.gyro_spread_rad_s / (sqrt(3.0) * band_limited(GYRO_NOISE_RAD_S, 0.001)) - 1.0).abs() < 0.2);
}

/// The statistics advanced per interval (the default's) from the interval's mean readings see the
/// same noise spreads as those advanced at every sample (the interval's mean is a band limit
/// narrower than τₙ's), at any rate: the thresholds keep their meaning.
#[test]
fn interval_statistics_see_the_per_sample_spreads() {
    /// Relative difference of the spreads (two estimates of the same noise over 20 s).
    const SPREAD_TOLERANCE: f64 = 0.05;
    for rate_hz in [100.0, 285.714_285_714_285_7, 500.0, 1000.0] {
        let mut spreads = Vec::new();
        for rest_interval_s in [0.0, GyroCalibrationParams::default().rest_interval_s] {
            let params = GyroCalibrationParams { rest_interval_s, ..GyroCalibrationParams::default() };
            let mut c = GyroCalibration::new(params).unwrap();
            let mut sim = Sim::new(21);
            sim.dt_range_s = (1.0 / rate_hz, 1.0 / rate_hz);
            // The same noise density at every rate: σ √(f / 1 kHz) per sample.
            sim.gyro_noise = GYRO_NOISE_RAD_S * sqrt(rate_hz / 1000.0);
            sim.accel_noise = ACCEL_NOISE_MPS2 * sqrt(rate_hz / 1000.0);
            let (mut gyro_sum, mut accel_sum, mut n) = (0.0, 0.0, 0.0);
            while sim.t_s < 20.0 {
                let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
                c.observe(&gyro, &accel, None, dt);
                if sim.t_s > 2.0 {
                    let d = c.diagnostics();
                    gyro_sum += d.gyro_spread_rad_s;
                    accel_sum += d.accel_spread_mps2;
                    n += 1.0;
                }
            }
            spreads.push((gyro_sum / n, accel_sum / n));
        }
        let ((gyro_sample, accel_sample), (gyro_interval, accel_interval)) = (spreads[0], spreads[1]);
        std::println!(
            "{rate_hz:.0} Hz: gyro spread {:.4} / {:.4} °/s, accel {:.4} / {:.4} m/s² (per sample / per interval)",
            gyro_sample / DEGREE,
            gyro_interval / DEGREE,
            accel_sample,
            accel_interval
        );
        assert!((gyro_interval / gyro_sample - 1.0).abs() < SPREAD_TOLERANCE, "{rate_hz} Hz gyro");
        assert!((accel_interval / accel_sample - 1.0).abs() < SPREAD_TOLERANCE, "{rate_hz} Hz accel");
    }
}

#[test]
fn moving_head_is_never_at_rest() {
    let amplitude = 30.0 * DEGREE;
    for frequency_hz in [0.05, 0.2, 1.0, 5.0] {
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::z(),
            Vector3::new(1.0, 1.0, 1.0).normalize(),
        ] {
            let mut c = calibration();
            let mut sim = Sim::new(2);
            // Level sensor: a z rotation turns about gravity and leaves the accelerometer still.
            sim.world_from_sensor = UnitQuaternion::identity();
            let run = sim.run(&mut c, 40.0, |t| {
                axis * amplitude * crate::math::sin(core::f64::consts::TAU * frequency_hz * t)
            });
            assert_eq!(
                run.rest_samples, 0,
                "{frequency_hz} Hz about {axis:?}: at rest"
            );
            assert_eq!(c.filled_bin_count(), 0);
        }
    }
}

#[test]
fn gyro_spread_just_above_threshold_is_not_rest() {
    let threshold = GyroCalibrationParams::default().rest_gyro_threshold_rad_s;
    for (factor, expect_rest) in [(1.2, false), (0.8, true)] {
        let mut c = calibration();
        let mut sim = Sim::new(3);
        sim.gyro_noise = factor * threshold / (sqrt(3.0) * band_limited(1.0, 0.001));
        let run = sim.run(&mut c, 20.0, still);
        assert_eq!(
            run.rest_samples > 0,
            expect_rest,
            "noise {factor} × threshold"
        );
    }
}

#[test]
fn slowly_changing_rate_just_above_threshold_is_not_rest() {
    // The rate about gravity ramps from −4 °/s to +4 °/s (inside max_bias_rad_s) at
    // 1.25 × threshold per window: the spread stays small, the trend gives it away.
    let p = GyroCalibrationParams::default();
    let slope = 1.25 * p.rest_gyro_threshold_rad_s / p.rest_window_s;
    let start = -4.0 * DEGREE;
    let mut c = calibration();
    let mut sim = Sim::new(4);
    sim.world_from_sensor = UnitQuaternion::identity();
    let run = sim.run(&mut c, -2.0 * start / slope, |t| {
        Vector3::z() * (start + slope * t)
    });
    assert_eq!(run.rest_samples, 0, "{run:?}");
}

#[test]
fn slow_tilt_just_above_threshold_is_not_rest() {
    // A constant rotation about a horizontal axis, 1.25 × tilt threshold per window
    // (0.36 °/s: a constant rate looks like bias to the gyro, the accelerometer turns).
    let p = GyroCalibrationParams::default();
    let rate = 1.25 * p.rest_tilt_threshold_rad / p.rest_window_s;
    let mut c = calibration();
    let mut sim = Sim::new(5);
    sim.world_from_sensor = UnitQuaternion::identity();
    let run = sim.run(&mut c, 30.0, |_| Vector3::x() * rate);
    assert_eq!(run.rest_samples, 0);
}

#[test]
fn bias_learned_at_two_temperatures_is_interpolated_linearly() {
    fn two_level(t: f64) -> Vector3<f64> {
        if t < 25.0 {
            Vector3::new(0.3, -0.2, 0.1) * DEGREE
        } else {
            Vector3::new(0.6, 0.1, -0.3) * DEGREE
        }
    }
    let (b1, b2) = (two_level(20.5), two_level(30.5));
    let mut c = calibration();
    let mut sim = Sim::new(6);
    sim.bias = two_level;
    sim.temperature_c = 20.5;
    sim.run(&mut c, 30.0, still);
    sim.run(&mut c, 2.0, |t| {
        Vector3::new(1.0, 0.5, 0.0) * crate::math::sin(3.0 * t)
    });
    sim.temperature_c = 30.5;
    sim.run(&mut c, 30.0, still);
    assert_eq!(c.filled_bin_count(), 2);
    assert_eq!(c.rest_count(), 2);
    assert_close(&c.bias(Some(20.5)), &b1, LEARNED_BIAS_TOLERANCE_RAD_S);
    assert_close(&c.bias(Some(30.5)), &b2, LEARNED_BIAS_TOLERANCE_RAD_S);
    // Linear between the bin centres, from the learned values themselves.
    let (e1, e2) = (c.bias(Some(20.5)), c.bias(Some(30.5)));
    assert_close(&c.bias(Some(25.5)), &((e1 + e2) / 2.0), EXACT_TOLERANCE);
    assert_close(
        &c.bias(Some(23.0)),
        &(e1 + 0.25 * (e2 - e1)),
        EXACT_TOLERANCE,
    );
    // Constant outside the filled range.
    assert_eq!(c.bias(Some(-40.0)), e1);
    assert_eq!(c.bias(Some(10.0)), e1);
    assert_eq!(c.bias(Some(50.0)), e2);
    assert_eq!(c.bias(Some(1e9)), e2);
    std::println!(
        "two temperatures: errors {:.5} and {:.5} °/s",
        (e1 - b1).amax() / DEGREE,
        (e2 - b2).amax() / DEGREE
    );
}

fn drifting_bias(t: f64) -> Vector3<f64> {
    let d = t - 25.0;
    (Vector3::new(0.4, -0.3, 0.2)
        + Vector3::new(0.02, -0.015, 0.01) * d
        + Vector3::new(5e-4, 3e-4, -4e-4) * d * d)
        * DEGREE
}

/// A device warming from 20 °C towards 40 °C over 10 minutes, at rest for 20 s of every
/// minute and moving in between. Returns the calibration and the rest temperature range.
fn warm_up_session(dt_range_s: (f64, f64), seed: u64) -> (GyroCalibration, f64, f64) {
    let mut c = calibration();
    let mut sim = Sim::new(seed);
    sim.bias = drifting_bias;
    sim.dt_range_s = dt_range_s;
    let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
    for minute in 0..10 {
        // Rest: temperature follows a first-order warm-up, updated every sample.
        let start = sim.t_s;
        while sim.t_s - start < 20.0 {
            sim.temperature_c = 40.0 - 20.0 * crate::math::exp(-sim.t_s / 200.0);
            let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
            if c.observe(&gyro, &accel, Some(sim.temperature_c), dt) {
                low = low.min(sim.temperature_c);
                high = high.max(sim.temperature_c);
            }
        }
        let start = sim.t_s;
        let phase = minute as f64;
        while sim.t_s - start < 40.0 {
            sim.temperature_c = 40.0 - 20.0 * crate::math::exp(-sim.t_s / 200.0);
            let t = sim.t_s;
            let omega = Vector3::new(
                crate::math::sin(3.1 * t + phase),
                crate::math::sin(1.7 * t),
                crate::math::cos(2.3 * t),
            ) * (30.0 * DEGREE);
            let (gyro, accel, dt) = sim.sample(&omega);
            if c.observe(&gyro, &accel, Some(sim.temperature_c), dt) {
                assert!(
                    sim.t_s - start <= MOTION_ONSET_LATENCY_S,
                    "moving for {} s, yet at rest",
                    sim.t_s - start
                );
            }
        }
    }
    (c, low, high)
}

/// Largest error of the learned `b(T)` over `[low, high]`, rad/s.
fn worst_error(c: &GyroCalibration, low: f64, high: f64) -> f64 {
    let mut worst = 0.0_f64;
    let steps = 200;
    for i in 0..=steps {
        let t = low + (high - low) * i as f64 / steps as f64;
        worst = worst.max((c.bias(Some(t)) - drifting_bias(t)).amax());
    }
    worst
}

/// The warm-up session's bias accuracy over the temperatures learned at rest, rad/s.
const DRIFT_BIAS_TOLERANCE_RAD_S: f64 = 0.03 * DEGREE;

#[test]
fn temperature_drift_is_tracked_by_the_table() {
    let (c, low, high) = warm_up_session((0.001, 0.001), 7);
    assert_eq!(c.rest_count(), 10);
    let worst = worst_error(&c, low, high);
    let uncorrected = (drifting_bias(low) - drifting_bias(high)).amax();
    std::println!(
        "warm-up {low:.2}–{high:.2} °C, {} bins: worst error {:.4} °/s (bias varies {:.3} °/s)",
        c.filled_bin_count(),
        worst / DEGREE,
        uncorrected / DEGREE
    );
    for bin in c.bias_bins() {
        std::println!(
            "  node {:.2} °C, {:.2} s: error {:.4} °/s",
            bin.temperature_c,
            bin.weight_s,
            (bin.bias - drifting_bias(bin.temperature_c)).amax() / DEGREE
        );
    }
    assert!(
        worst < DRIFT_BIAS_TOLERANCE_RAD_S,
        "worst error {} °/s",
        worst / DEGREE
    );
}

#[test]
fn variable_dt_gives_the_same_behaviour() {
    // Rest detection latency.
    let mut fixed = calibration();
    let mut variable = calibration();
    let mut sim_fixed = Sim::new(8);
    let mut sim_variable = Sim::new(8);
    sim_variable.dt_range_s = (0.0005, 0.002);
    let run_fixed = sim_fixed.run(&mut fixed, 20.0, still);
    let run_variable = sim_variable.run(&mut variable, 20.0, still);
    let (a, b) = (
        run_fixed.first_rest_s.unwrap(),
        run_variable.first_rest_s.unwrap(),
    );
    std::println!("at rest after {a:.4} s (1 ms) and {b:.4} s (0.5–2 ms)");
    assert!(b >= 1.0 && (a - b).abs() <= REST_LATENCY_TOLERANCE_S);
    assert_eq!(run_variable.dropouts, 0);
    // Same bias learned.
    assert_close(
        &fixed.bias(Some(25.0)),
        &variable.bias(Some(25.0)),
        LEARNED_BIAS_TOLERANCE_RAD_S,
    );
    assert_close(
        &variable.bias(Some(25.0)),
        &constant_bias(25.0),
        LEARNED_BIAS_TOLERANCE_RAD_S,
    );
    // Moving is still never rest.
    let mut c = calibration();
    let run = sim_variable.run(&mut c, 20.0, |t| {
        Vector3::y() * 30.0 * DEGREE * crate::math::sin(2.0 * t)
    });
    assert_eq!(run.rest_samples, 0);
    // The warm-up session.
    let (c, low, high) = warm_up_session((0.0005, 0.002), 9);
    let worst = worst_error(&c, low, high);
    std::println!(
        "warm-up with 0.5–2 ms: worst error {:.4} °/s",
        worst / DEGREE
    );
    assert!(worst < DRIFT_BIAS_TOLERANCE_RAD_S);
}

#[test]
fn learning_mid_session_converges_smoothly() {
    // The table knows the bias at 20.5 °C; the device's bias has moved by 0.5 °/s.
    let mut c = calibration();
    let old = Vector3::new(0.2, 0.2, 0.2) * DEGREE;
    c.set_bias_table(&[BiasBin {
        temperature_c: 20.5,
        bias: old,
        weight_s: 10.0,
    }])
    .unwrap();
    fn moved(_t: f64) -> Vector3<f64> {
        Vector3::new(0.7, -0.3, 0.2) * DEGREE
    }
    let mut sim = Sim::new(10);
    sim.bias = moved;
    sim.temperature_c = 20.5;
    let initial_error = (moved(20.5) - old).amax();
    // The table learns once per rest interval (`rest_interval_s`), over its seconds.
    let gain = gain_from_time_constant(c.params().rest_interval_s, c.params().bias_time_constant_s);
    let mut previous = c.bias(Some(20.5));
    let mut largest_step = 0.0_f64;
    while sim.t_s < 20.0 {
        let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
        c.observe(&gyro, &accel, Some(20.5), dt);
        let now = c.bias(Some(20.5));
        largest_step = largest_step.max((now - previous).amax());
        previous = now;
    }
    std::println!(
        "largest step {:.2e} °/s for an error of {:.2} °/s",
        largest_step / DEGREE,
        initial_error / DEGREE
    );
    // At most the gain times the error (plus the noise of the short-term mean).
    assert!(largest_step <= 1.1 * gain * initial_error);
    assert_close(&c.bias(Some(20.5)), &moved(20.5), 0.01 * initial_error);

    // From nothing learned the estimate also starts smoothly: the prior (zero) counts
    // for bias_prior_weight_s of data.
    let mut fresh = calibration();
    let mut sim = Sim::new(15);
    sim.bias = moved;
    let interval_s = fresh.params().rest_interval_s;
    let prior_gain = interval_s / (fresh.params().bias_prior_weight_s + interval_s);
    let mut previous = fresh.bias(Some(25.0));
    let mut largest_first_step = 0.0_f64;
    while sim.t_s < 5.0 {
        let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
        fresh.observe(&gyro, &accel, Some(25.0), dt);
        let now = fresh.bias(Some(25.0));
        largest_first_step = largest_first_step.max((now - previous).amax());
        previous = now;
    }
    std::println!(
        "from nothing: largest step {:.2e} °/s",
        largest_first_step / DEGREE
    );
    assert!(largest_first_step <= 1.1 * prior_gain * moved(25.0).amax());

    // Filling a new bin does not move b(T) anywhere at that instant.
    let grid: Vec<f64> = (0..=80).map(|i| -20.0 + i as f64).collect();
    let before: Vec<Vector3<f64>> = grid.iter().map(|&t| c.bias(Some(t))).collect();
    let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
    assert!(c.observe(&gyro, &accel, Some(35.2), dt));
    assert_eq!(c.filled_bin_count(), 2);
    for (t, b) in grid.iter().zip(&before) {
        assert!(
            (c.bias(Some(*t)) - b).amax() <= 2.0 * gain * GYRO_NOISE_RAD_S,
            "jump at {t} °C"
        );
    }
}

#[test]
fn no_temperature_estimate_and_fallbacks() {
    let mut c = calibration();
    assert_eq!(c.bias(None), Vector3::zeros());
    assert_eq!(c.bias(Some(20.0)), Vector3::zeros());
    let mut sim = Sim::new(11);
    sim.report_temperature = false;
    sim.run(&mut c, 30.0, still);
    let learned = c
        .no_temperature_bias()
        .expect("no-temperature estimate learned");
    assert_close(
        &learned.bias,
        &constant_bias(0.0),
        LEARNED_BIAS_TOLERANCE_RAD_S,
    );
    assert!((learned.weight_s - 29.0).abs() < 0.01, "{learned:?}");
    assert_eq!(c.filled_bin_count(), 0);
    // An empty table falls back on it; a non-finite temperature is no temperature.
    assert_eq!(c.bias(Some(20.0)), learned.bias);
    assert_eq!(c.bias(Some(f64::NAN)), learned.bias);
    // Without it, bias(None) is the table at the last temperature observed.
    c.set_no_temperature_bias(None).unwrap();
    c.set_bias_table(&[
        BiasBin {
            temperature_c: 10.5,
            bias: Vector3::repeat(0.01),
            weight_s: 1.0,
        },
        BiasBin {
            temperature_c: 20.5,
            bias: Vector3::repeat(0.03),
            weight_s: 1.0,
        },
    ])
    .unwrap();
    assert_eq!(
        c.bias(None),
        Vector3::zeros(),
        "no temperature observed yet"
    );
    c.reset_rest_detection();
    let (gyro, accel, dt) = sim.sample(&Vector3::zeros());
    assert!(!c.observe(&gyro, &accel, Some(15.5), dt));
    assert_close(&c.bias(None), &Vector3::repeat(0.02), EXACT_TOLERANCE);
}

#[test]
fn temperature_outside_the_table_is_not_learned() {
    let mut c = calibration();
    let mut sim = Sim::new(12);
    sim.temperature_c = 80.0;
    let run = sim.run(&mut c, 5.0, still);
    assert!(run.rest_samples > 0);
    assert_eq!(c.filled_bin_count(), 0);
    // Counted per rest interval, over its samples: the samples answered at rest since the
    // last interval ended are not counted yet (10 samples at 1 kHz).
    let per_interval = (c.params().rest_interval_s / 0.001).round() as i64;
    let counted = c.diagnostics().out_of_range_count as i64;
    assert!((counted - run.rest_samples as i64).abs() < per_interval, "{counted} vs {}", run.rest_samples);
    assert_eq!(c.bias(Some(80.0)), Vector3::zeros());
}

#[test]
fn bad_samples_are_ignored_and_gaps_restart_detection() {
    let mut c = calibration();
    let mut sim = Sim::new(13);
    let run = sim.run(&mut c, 3.0, still);
    assert!(c.is_at_rest(), "{run:?} {:?}", c.diagnostics());
    let snapshot = c.clone();
    let good = Vector3::new(0.0, 0.0, G);
    assert!(c.observe(&Vector3::new(f64::NAN, 0.0, 0.0), &good, Some(25.0), 0.001));
    assert!(c.observe(
        &Vector3::zeros(),
        &Vector3::new(0.0, f64::INFINITY, 0.0),
        Some(25.0),
        0.001
    ));
    assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), 0.0));
    assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), -1.0));
    assert!(c.observe(&Vector3::zeros(), &good, Some(25.0), f64::NAN));
    assert_eq!(c, snapshot, "an ignored sample changed the state");
    // A gap longer than the window: not at rest until a new window has passed.
    let (gyro, accel, _) = sim.sample(&Vector3::zeros());
    assert!(!c.observe(&gyro, &accel, Some(25.0), 5.0));
    let run = sim.run(&mut c, 2.0, still);
    // The gap sample itself started the new window, one sample before this run.
    assert!(run.first_rest_s.unwrap() + 0.001 >= c.params().rest_window_s - EXACT_TOLERANCE);
}

#[test]
fn reset_learned_forgets_the_table_only() {
    let mut c = calibration();
    c.set_scale(Matrix3::identity() * 1.01).unwrap();
    let mut sim = Sim::new(14);
    sim.run(&mut c, 3.0, still);
    assert_eq!(c.filled_bin_count(), 1);
    c.reset_learned();
    assert_eq!(c.filled_bin_count(), 0);
    assert_eq!(c.bias(Some(25.0)), Vector3::zeros());
    assert_eq!(c.scale(), Matrix3::identity() * 1.01);
    assert!(c.is_at_rest(), "rest detection is kept");
    c.reset_rest_detection();
    assert!(!c.is_at_rest());
}

#[test]
fn scale_must_be_finite_and_well_conditioned() {
    let mut c = calibration();
    let field = |e: Error| match e {
        Error::InvalidParameter { field, .. } => field,
        other => panic!("unexpected {other:?}"),
    };
    let singular = Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0);
    assert_eq!(
        field(c.set_scale(singular).unwrap_err()),
        "gyro_calibration.scale"
    );
    assert_eq!(
        field(c.set_scale(Matrix3::zeros()).unwrap_err()),
        "gyro_calibration.scale"
    );
    let ill = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1e-3));
    assert_eq!(
        field(c.set_scale(ill).unwrap_err()),
        "gyro_calibration.scale"
    );
    let mut nan = Matrix3::identity();
    nan[(1, 2)] = f64::NAN;
    assert_eq!(
        field(c.set_scale(nan).unwrap_err()),
        "gyro_calibration.scale"
    );
    assert_eq!(
        c.scale(),
        Matrix3::identity(),
        "a rejected K changed the calibration"
    );
    let realistic = Matrix3::new(1.02, 0.01, -0.005, 0.003, 0.98, 0.02, -0.01, 0.004, 1.01);
    c.set_scale(realistic).unwrap();
    assert!((c.scale() * c.scale_inverse() - Matrix3::identity()).amax() < EXACT_TOLERANCE);
}

#[test]
fn invalid_params_name_the_field() {
    let d = GyroCalibrationParams::default;
    let cases: [(GyroCalibrationParams, &str); 14] = [
        (
            GyroCalibrationParams {
                rest_window_s: 0.0,
                ..d()
            },
            "gyro_calibration.rest_window_s",
        ),
        (
            GyroCalibrationParams {
                rest_window_s: f64::NAN,
                ..d()
            },
            "gyro_calibration.rest_window_s",
        ),
        (
            GyroCalibrationParams {
                rest_filter_time_constant_s: -1.0,
                ..d()
            },
            "gyro_calibration.rest_filter_time_constant_s",
        ),
        (
            GyroCalibrationParams {
                rest_filter_time_constant_s: 2.0,
                ..d()
            },
            "gyro_calibration.rest_filter_time_constant_s",
        ),
        (
            GyroCalibrationParams {
                rest_gyro_threshold_rad_s: 0.0,
                ..d()
            },
            "gyro_calibration.rest_gyro_threshold_rad_s",
        ),
        (
            GyroCalibrationParams {
                rest_accel_threshold_mps2: f64::INFINITY,
                ..d()
            },
            "gyro_calibration.rest_accel_threshold_mps2",
        ),
        (
            GyroCalibrationParams {
                rest_tilt_threshold_rad: 2.0,
                ..d()
            },
            "gyro_calibration.rest_tilt_threshold_rad",
        ),
        (
            GyroCalibrationParams {
                max_bias_rad_s: -0.1,
                ..d()
            },
            "gyro_calibration.max_bias_rad_s",
        ),
        (
            GyroCalibrationParams {
                bias_time_constant_s: 0.0,
                ..d()
            },
            "gyro_calibration.bias_time_constant_s",
        ),
        (
            GyroCalibrationParams {
                temperature_min_c: f64::NEG_INFINITY,
                ..d()
            },
            "gyro_calibration.temperature_min_c",
        ),
        (
            GyroCalibrationParams {
                bin_width_c: 0.0,
                ..d()
            },
            "gyro_calibration.bin_width_c",
        ),
        (
            GyroCalibrationParams {
                bin_width_c: 1e307,
                ..d()
            },
            "gyro_calibration.bin_width_c",
        ),
        (
            GyroCalibrationParams {
                bin_count: 0,
                ..d()
            },
            "gyro_calibration.bin_count",
        ),
        (
            GyroCalibrationParams {
                bin_count: MAX_BIN_COUNT + 1,
                ..d()
            },
            "gyro_calibration.bin_count",
        ),
    ];
    for (params, expected) in cases {
        match GyroCalibration::new(params.clone()) {
            Err(Error::InvalidParameter { field, .. }) => {
                assert_eq!(field, expected, "{params:?}")
            }
            other => panic!("{params:?}: {other:?}"),
        }
    }
}

#[test]
fn bias_table_setters_validate() {
    let mut c = calibration();
    let ok = BiasBin {
        temperature_c: 20.0,
        bias: Vector3::repeat(0.001),
        weight_s: 1.0,
    };
    let bad = [
        BiasBin {
            temperature_c: 60.0,
            ..ok
        },
        BiasBin {
            temperature_c: f64::NAN,
            ..ok
        },
        BiasBin {
            bias: Vector3::new(f64::NAN, 0.0, 0.0),
            ..ok
        },
        BiasBin {
            weight_s: 0.0,
            ..ok
        },
    ];
    for bin in bad {
        assert!(matches!(
            c.set_bias_table(&[ok, bin]),
            Err(Error::InvalidParameter {
                field: "gyro_calibration.bias_table",
                ..
            })
        ));
        assert!(c.set_bias_bin(bin).is_err());
    }
    // Two entries in one bin.
    assert!(c
        .set_bias_table(&[
            ok,
            BiasBin {
                temperature_c: 20.9,
                ..ok
            }
        ])
        .is_err());
    assert_eq!(
        c.filled_bin_count(),
        0,
        "a rejected table changed the calibration"
    );
    c.set_bias_table(&[ok]).unwrap();
    let bins: Vec<BiasBin> = c.bias_bins().collect();
    assert_eq!(bins, [ok]);
    assert!(c
        .set_no_temperature_bias(Some(BiasEstimate {
            bias: Vector3::zeros(),
            weight_s: -1.0
        }))
        .is_err());
}

#[cfg(feature = "alloc")]
mod text {
    use super::*;
    use std::string::String;

    fn awkward() -> GyroCalibration {
        let params = GyroCalibrationParams {
            temperature_min_c: -12.3,
            bin_width_c: 0.7,
            bin_count: 100,
            ..Default::default()
        };
        let mut c = GyroCalibration::new(params).unwrap();
        c.set_scale(Matrix3::new(
            1.0 + 1e-9,
            0.1 + 0.2,
            -1.0 / 3.0,
            1e-300,
            0.98,
            -0.0,
            2.5e-17,
            0.0,
            1.0 / 0.9,
        ))
        .unwrap();
        c.set_bias_table(&[
            BiasBin {
                temperature_c: -12.0,
                bias: Vector3::new(0.1 + 0.2, -1e-7, 1.0 / 7.0),
                weight_s: 1e-3,
            },
            BiasBin {
                temperature_c: 25.0,
                bias: Vector3::new(core::f64::consts::PI / 180.0, 0.0, -5e-324),
                weight_s: 12345.678,
            },
            BiasBin {
                temperature_c: 57.6,
                bias: Vector3::new(1e-20, 0.2, -0.3), // within MAX_BIAS_MAGNITUDE_RAD_S
                weight_s: 0.1,
            },
        ])
        .unwrap();
        c.set_no_temperature_bias(Some(BiasEstimate {
            bias: Vector3::new(0.001, 0.002, 1.0 / 3.0),
            weight_s: 7.0,
        }))
        .unwrap();
        c
    }

    #[test]
    fn text_round_trip_is_exact() {
        let c = awkward();
        let text = c.to_text();
        assert!(text.starts_with("otolith-gyro-calibration 1\n"));
        let back = GyroCalibration::from_text(&text).unwrap();
        assert_eq!(back, c);
        assert_eq!(back.to_text(), text);
        // A learned calibration: the calibration parts survive exactly.
        let mut learned = calibration();
        let mut sim = Sim::new(20);
        sim.run(&mut learned, 5.0, still);
        sim.report_temperature = false;
        sim.run(&mut learned, 0.2, |_| Vector3::x());
        sim.run(&mut learned, 5.0, still);
        let back = GyroCalibration::from_text(&learned.to_text()).unwrap();
        assert_eq!(back.scale(), learned.scale());
        assert_eq!(back.no_temperature_bias(), learned.no_temperature_bias());
        assert!(back.bias_bins().eq(learned.bias_bins()));
        assert_eq!(back.params(), learned.params());
        // With other rest parameters the layout comes from the text.
        let params = GyroCalibrationParams {
            rest_window_s: 2.0,
            bin_count: 3,
            ..Default::default()
        };
        let other = GyroCalibration::from_text_with_params(&text, params).unwrap();
        assert_eq!(other.params().rest_window_s, 2.0);
        assert_eq!(other.params().bin_count, 100);
        assert!(other.bias_bins().eq(c.bias_bins()));
    }

    #[test]
    fn comments_and_blank_lines_are_ignored() {
        let text = "# saved\n\notolith-gyro-calibration 1\nscale 1 0 0 0 1 0 0 0 1\n  temperature_min_c -10\nbin_width_c 1\nbin_count 64\n# a bin\nbin 20.2 0.001 0.002 0.003 5\nend\n\n";
        let c = GyroCalibration::from_text(text).unwrap();
        assert_eq!(c.bias(Some(0.0)), Vector3::new(0.001, 0.002, 0.003));
    }

    fn expect_parse_error(text: &str, what: &str) {
        match GyroCalibration::from_text(text) {
            Err(Error::Parse { .. }) => {}
            other => panic!("{what}: expected a Parse error, got {other:?} for\n{text}"),
        }
    }

    #[test]
    fn malformed_text_is_a_parse_error() {
        let text = awkward().to_text();
        let lines: Vec<&str> = text.lines().collect();
        // Truncated at every line and in the middle of every line.
        for n in 0..lines.len() {
            expect_parse_error(&lines[..n].join("\n"), "truncated at a line");
        }
        for cut in 1..text.len() - 4 {
            if text.is_char_boundary(cut)
                && !text[..cut].ends_with('\n')
                && !text[..cut].ends_with("end")
            {
                let truncated = &text[..cut];
                // Cutting a number short can leave a valid but different number; the
                // missing `end` still makes it an error.
                expect_parse_error(truncated, "truncated in a line");
            }
        }
        let replace = |from: &str, to: &str| text.replacen(from, to, 1);
        expect_parse_error("", "empty");
        expect_parse_error(
            &replace("otolith-gyro-calibration 1", "otolith-mag-calibration 1"),
            "wrong header",
        );
        expect_parse_error(
            &replace("otolith-gyro-calibration 1", "otolith-gyro-calibration 2"),
            "wrong version",
        );
        expect_parse_error(
            &replace("otolith-gyro-calibration 1", "otolith-gyro-calibration"),
            "no version",
        );
        expect_parse_error(
            &replace("bin_count 100", "bin_count many"),
            "non-numeric count",
        );
        expect_parse_error(&replace("bin_count 100", "bin_count -1"), "negative count");
        expect_parse_error(
            &replace("bin_count 100", "bin_count 1000"),
            "count too large",
        );
        expect_parse_error(&replace("bin_width_c 0.7", "bin_width_c 0"), "zero width");
        expect_parse_error(
            &replace("bin_width_c 0.7", "bin_width_c abc"),
            "non-numeric",
        );
        expect_parse_error(
            &replace("bin_width_c 0.7", "bin_width_c 0.7 0.8"),
            "too many values",
        );
        expect_parse_error(
            &replace("scale 1.000000001", "scale"),
            "too few scale values",
        );
        expect_parse_error(&replace("scale 1.000000001", "scale NaN"), "NaN");
        expect_parse_error(&replace("scale 1.000000001", "scale inf"), "infinite");
        expect_parse_error(
            &replace("scale 1.000000001", "scale 0"),
            "still invertible?",
        );
        expect_parse_error(
            &text.replace(
                "temperature_min_c -12.3\nbin_width_c 0.7",
                "bin_width_c 0.7\ntemperature_min_c -12.3",
            ),
            "out of order",
        );
        expect_parse_error(
            &replace("\nend", "\nbin 200 0 0 0 1\nend"),
            "bin outside the table",
        );
        expect_parse_error(
            &replace("\nend", "\nbin 25.1 0 0 0 1\nend"),
            "duplicate bin",
        );
        expect_parse_error(&replace("\nend", "\nbin 0 0 0 0 0\nend"), "zero weight");
        expect_parse_error(&replace("\nend", "\nbin 0 0 0 0\nend"), "wrong count");
        expect_parse_error(&replace("\nend", "\nbin 0 0 0 NaN 1\nend"), "NaN bias");
        expect_parse_error(
            &replace("\nend", "\nno_temperature 0 0 0 1\nend"),
            "no_temperature after bins",
        );
        expect_parse_error(&replace("\nend", "\nbogus 1 2 3\nend"), "unknown line");
        expect_parse_error(&replace("\nend", "\nend\nbin 0 0 0 0 1"), "text after end");
        expect_parse_error(&replace("\nend", "\nend now"), "end with values");
    }

    #[test]
    fn mutated_text_never_panics() {
        let text: String = awkward().to_text();
        let bytes = text.as_bytes();
        let mut rng = Rng::new(99);
        let alphabet = b"0123456789.-+eE \nNaNinf#binendscale_";
        for _ in 0..5000 {
            let mut mutated = bytes.to_vec();
            for _ in 0..1 + rng.next_u64() % 4 {
                let i = (rng.next_u64() as usize) % mutated.len();
                match rng.next_u64() % 3 {
                    0 => mutated[i] = alphabet[(rng.next_u64() as usize) % alphabet.len()],
                    1 => {
                        mutated.remove(i);
                    }
                    _ => {
                        mutated.insert(i, alphabet[(rng.next_u64() as usize) % alphabet.len()])
                    }
                }
            }
            let Ok(s) = core::str::from_utf8(&mutated) else {
                continue;
            };
            match GyroCalibration::from_text(s) {
                Ok(c) => {
                    // Whatever was accepted is valid and reads back exactly.
                    assert_eq!(GyroCalibration::from_text(&c.to_text()).unwrap(), c);
                }
                Err(Error::Parse { .. }) => {}
                Err(other) => panic!("{other:?}"),
            }
        }
    }
}
