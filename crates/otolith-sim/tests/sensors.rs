//! The sensor models: readings against the truth and the drawn errors.

mod common;

use common::{default_recording, fast_recording, mean, rms, slow_recording};
use nalgebra::Vector3;
use otolith::Error;
use otolith_sim::{simulate, MagDisturbance, Recording, SensorConfig, SimConfig};

/// Relative tolerance on a noise RMS estimated from tens of thousands of samples.
const NOISE_RMS_TOLERANCE: f64 = 0.03;

/// Standard deviation of white noise `sigma` after quantisation to `lsb`.
fn quantised_sigma(sigma: f64, lsb: f64) -> f64 {
    (sigma * sigma + lsb * lsb / 12.0).sqrt()
}

fn assert_close_fraction(measured: f64, expected: f64, fraction: f64, what: &str) {
    assert!(
        (measured / expected - 1.0).abs() < fraction,
        "{what}: measured {measured}, expected {expected}"
    );
}

#[test]
fn accelerometer_at_rest_reads_gravity_along_up_plus_offset() {
    /// Tolerance on the mean over the rest: 5 standard errors.
    const STANDARD_ERRORS: f64 = 5.0;
    let recording = default_recording();
    let rest: Vec<_> = recording.samples.iter().filter(|s| s.t_s < recording.config.motion.initial_rest_s).collect();
    let expected = Vector3::new(0.0, 0.0, otolith::STANDARD_GRAVITY) + recording.accel_offset;
    let tolerance = STANDARD_ERRORS * recording.accel_noise_sigma / (rest.len() as f64).sqrt();
    for axis in 0..3 {
        let measured = mean(rest.iter().map(|s| s.accel[axis]));
        assert!((measured - expected[axis]).abs() < tolerance, "axis {axis}: {measured} vs {}", expected[axis]);
    }
    assert!(recording.accel_offset.norm() > 0.0);
}

#[test]
fn accelerometer_minus_gravity_and_offset_is_the_second_derivative_of_head_position() {
    for recording in [default_recording(), fast_recording()] {
        let dt = recording.dt();
        let gravity = Vector3::new(0.0, 0.0, recording.config.sensors.gravity_m_s2);
        let residuals: Vec<Vector3<f64>> = (1..recording.len() - 1)
            .map(|i| {
                let (before, now, after) = (&recording.truth[i - 1], &recording.truth[i], &recording.truth[i + 1]);
                let linear = (after.head_position - now.head_position * 2.0 + before.head_position) / (dt * dt);
                let expected = now.world_from_sensor.inverse_transform_vector(&(linear + gravity));
                recording.samples[i].accel - recording.accel_offset - expected
            })
            .collect();
        let lsb = recording.config.sensors.accel_lsb_mg * 1e-3 * otolith::STANDARD_GRAVITY;
        let expected_rms = quantised_sigma(recording.accel_noise_sigma, lsb);
        for axis in 0..3 {
            let axis_rms = rms(residuals.iter().map(|r| r[axis]));
            assert_close_fraction(axis_rms, expected_rms, NOISE_RMS_TOLERANCE, "accel residual RMS");
            let axis_mean = mean(residuals.iter().map(|r| r[axis]));
            assert!(axis_mean.abs() < 5.0 * expected_rms / (residuals.len() as f64).sqrt());
        }
    }
}

#[test]
fn gyro_reads_scaled_rate_plus_temperature_bias_plus_noise() {
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        let residuals: Vec<Vector3<f64>> = recording.iter().map(|(s, t)| s.gyro - recording.ideal_gyro(t)).collect();
        let lsb = recording.config.sensors.gyro_lsb_dps.to_radians();
        let expected_rms = quantised_sigma(recording.gyro_noise_sigma, lsb);
        for axis in 0..3 {
            let axis_rms = rms(residuals.iter().map(|r| r[axis]));
            assert_close_fraction(axis_rms, expected_rms, NOISE_RMS_TOLERANCE, "gyro residual RMS");
        }
        let sensors = &recording.config.sensors;
        for truth in &recording.truth {
            let expected = recording.gyro_bias_at_reference
                + recording.gyro_bias_per_c * (truth.temperature_c - sensors.gyro_bias_reference_c);
            assert!((truth.gyro_bias - expected).norm() < 1e-15);
        }
    }
}

#[test]
fn temperature_warms_up_and_is_reported_every_sample() {
    let recording = default_recording();
    let sensors = &recording.config.sensors;
    assert_eq!(recording.truth[0].temperature_c, sensors.temperature_start_c);
    let last = recording.truth.last().unwrap();
    let expected_last = sensors.temperature_start_c
        + sensors.temperature_rise_c * (1.0 - (-last.t_s / sensors.temperature_time_constant_s).exp());
    assert!((last.temperature_c - expected_last).abs() < 1e-12);
    assert!(recording.truth.windows(2).all(|w| w[1].temperature_c >= w[0].temperature_c));
    for (sample, truth) in recording.iter() {
        let reported = sample.temperature_c.expect("every sample reports the temperature");
        assert!((reported - truth.temperature_c).abs() <= 0.5 * sensors.temperature_resolution_c + 1e-12);
    }
}

#[test]
fn magnetometer_reads_at_220_hz_and_none_in_between() {
    let recording = default_recording();
    let indices: Vec<usize> =
        recording.samples.iter().enumerate().filter(|(_, s)| s.mag.is_some()).map(|(i, _)| i).collect();
    let expected = recording.config.mag_rate_hz * recording.config.duration_s;
    assert!((indices.len() as f64 - expected).abs() <= 1.0, "{} readings", indices.len());
    assert_eq!(indices[0], 0);
    assert!(indices.windows(2).all(|w| (4..=5).contains(&(w[1] - w[0]))));
    let without = simulate(&SimConfig { mag_rate_hz: 0.0, ..SimConfig::default().with_duration_s(1.0) });
    assert!(without.samples.iter().all(|s| s.mag.is_none()));
}

fn check_mag_against_model(recording: &Recording) {
    let sensors = &recording.config.sensors;
    let expected_rms = quantised_sigma(sensors.mag_noise_ut, sensors.mag_lsb_ut);
    let bound = 6.0 * sensors.mag_noise_ut + sensors.mag_lsb_ut;
    let mut residuals = Vec::new();
    for (sample, truth) in recording.iter() {
        let Some(mag) = sample.mag else { continue };
        let ideal = recording.ideal_mag(truth);
        assert!((mag.norm() - ideal.norm()).abs() < bound * 3f64.sqrt());
        let residual = mag - ideal;
        assert!(residual.amax() < bound, "mag residual {residual:?}");
        residuals.push(residual);
    }
    for axis in 0..3 {
        let axis_rms = rms(residuals.iter().map(|r| r[axis]));
        assert_close_fraction(axis_rms, expected_rms, NOISE_RMS_TOLERANCE, "mag residual RMS");
    }
}

#[test]
fn magnetometer_reads_soft_and_hard_iron_distorted_field_plus_noise() {
    check_mag_against_model(default_recording());
    check_mag_against_model(fast_recording());
}

#[test]
fn calibrated_magnetometer_sees_north_along_world_y() {
    /// Degrees of error allowed in the heading of the calibrated field over the rest.
    const HEADING_TOLERANCE_DEG: f64 = 1.0;
    let recording = default_recording();
    let inverse = recording.mag_soft_iron.try_inverse().unwrap();
    let rest_s = recording.config.motion.initial_rest_s;
    let calibrated: Vec<Vector3<f64>> = recording
        .iter()
        .filter(|(s, _)| s.t_s < rest_s)
        .filter_map(|(s, t)| s.mag.map(|m| t.world_from_sensor * (inverse * (m - recording.mag_hard_iron))))
        .collect();
    let average = calibrated.iter().sum::<Vector3<f64>>() / calibrated.len() as f64;
    let heading_deg = average.x.atan2(average.y).to_degrees();
    assert!(heading_deg.abs() < HEADING_TOLERANCE_DEG, "heading {heading_deg}°");
    assert!(average.z < 0.0, "field points down in the northern hemisphere");
}

#[test]
fn world_field_is_earth_plus_indoor_with_north_along_y() {
    let recording = default_recording();
    let sensors = &recording.config.sensors;
    let field = recording.magnetic_field_world;
    assert_eq!(field.x, 0.0);
    assert!(field.y > 0.0 && field.z < 0.0);
    let magnitude = field.norm();
    assert!((magnitude - sensors.earth_field_ut).abs() <= sensors.indoor_field_ut + 1e-9);
    for truth in &recording.truth {
        assert_eq!(truth.magnetic_field_world, field);
    }
}

#[test]
fn magnetic_disturbance_adds_its_field_while_active_and_keeps_north() {
    let disturbance = MagDisturbance { start_s: 4.0, duration_s: 2.0, field_ut: Vector3::new(20.0, 0.0, -5.0) };
    let plain = SimConfig::default().with_duration_s(10.0);
    let disturbed = SimConfig { mag_disturbances: vec![disturbance], ..plain.clone() };
    let (plain, disturbed) = (simulate(&plain), simulate(&disturbed));
    assert_eq!(plain.magnetic_field_world, disturbed.magnetic_field_world);
    for (truth, plain_truth) in disturbed.truth.iter().zip(&plain.truth) {
        let extra = truth.magnetic_field_world - plain_truth.magnetic_field_world;
        let expected = if disturbance.is_active(truth.t_s) { disturbance.field_ut } else { Vector3::zeros() };
        assert_eq!(extra, expected);
    }
    check_mag_against_model(&disturbed);
    let shift: Vec<f64> = disturbed
        .samples
        .iter()
        .zip(&plain.samples)
        .filter(|(s, _)| disturbance.is_active(s.t_s))
        .filter_map(|(s, p)| Some((s.mag? - p.mag?).norm()))
        .collect();
    let average_shift = mean(shift.into_iter());
    assert!((average_shift - disturbance.field_ut.norm()).abs() < 0.1 * disturbance.field_ut.norm());
}

#[test]
fn ideal_sensors_read_the_truth_exactly() {
    const TOLERANCE: f64 = 1e-12;
    let config = SimConfig { sensors: SensorConfig::ideal(), ..SimConfig::fast().with_duration_s(8.0) };
    let recording = simulate(&config);
    for (sample, truth) in recording.iter() {
        assert_eq!(sample.gyro, truth.angular_velocity_sensor);
        assert_eq!(sample.accel, truth.specific_force_sensor);
        assert_eq!(sample.temperature_c, Some(truth.temperature_c));
        if let Some(mag) = sample.mag {
            let field = truth.world_from_sensor.inverse_transform_vector(&truth.magnetic_field_world);
            assert!((mag - field).norm() < TOLERANCE);
        }
    }
}

#[test]
fn readings_saturate_at_full_scale() {
    let mut config = SimConfig::fast().with_duration_s(10.0);
    config.sensors.gyro_range_dps = 100.0;
    config.sensors.accel_range_g = 0.5;
    let recording = simulate(&config);
    let gyro_range = 100f64.to_radians();
    let accel_range = 0.5 * otolith::STANDARD_GRAVITY;
    assert!(recording.samples.iter().all(|s| s.gyro.amax() <= gyro_range && s.accel.amax() <= accel_range));
    assert!(recording.samples.iter().any(|s| s.gyro.amax() == gyro_range));
    assert!(recording.samples.iter().filter(|s| s.accel.z == accel_range).count() > recording.len() / 2);
}

#[test]
fn drawn_errors_respect_the_configured_maxima() {
    for seed in 1..20 {
        let recording = simulate(&SimConfig::with_seed(seed).with_duration_s(0.01));
        let sensors = &recording.config.sensors;
        for row in 0..3 {
            for column in 0..3 {
                let identity = if row == column { 1.0 } else { 0.0 };
                let (scale_max, soft_max) = if row == column {
                    (sensors.gyro_scale_error_max, sensors.mag_soft_iron_max)
                } else {
                    (sensors.gyro_cross_axis_max, 0.5 * sensors.mag_soft_iron_max)
                };
                assert!((recording.gyro_scale[(row, column)] - identity).abs() <= scale_max);
                assert!((recording.mag_soft_iron[(row, column)] - identity).abs() <= soft_max);
                assert_eq!(recording.mag_soft_iron[(row, column)], recording.mag_soft_iron[(column, row)]);
            }
        }
        assert!(recording.mag_hard_iron.amax() <= sensors.mag_hard_iron_max_ut);
        assert!(recording.accel_offset.amax() <= sensors.accel_offset_max_mg * 1e-3 * otolith::STANDARD_GRAVITY);
        assert!(recording.gyro_bias_at_reference.amax() <= sensors.gyro_bias_max_dps.to_radians());
        assert!(
            recording.gyro_bias_per_c.amax()
                <= sensors.gyro_bias_temperature_coefficient_max_dps_per_c.to_radians()
        );
    }
}

#[test]
fn every_value_is_finite() {
    for recording in [default_recording(), slow_recording(), fast_recording()] {
        for (sample, truth) in recording.iter() {
            let mut values = vec![sample.t_s, sample.temperature_c.unwrap(), truth.temperature_c];
            values.extend(sample.gyro.iter().chain(&sample.accel).chain(sample.mag.iter().flatten()));
            values.extend(truth.world_from_sensor.coords.iter().chain(truth.world_from_torso.coords.iter()));
            for v in common::truth_vectors(truth) {
                values.extend(v.iter());
            }
            assert!(values.iter().all(|v| v.is_finite()), "non-finite value at t = {}", sample.t_s);
        }
    }
}

#[test]
fn invalid_configurations_are_rejected_by_name() {
    let field_of = |config: SimConfig| match config.validate() {
        Err(Error::InvalidParameter { field, .. }) => field,
        other => panic!("expected InvalidParameter, got {other:?}"),
    };
    assert_eq!(field_of(SimConfig { rate_hz: -1.0, ..SimConfig::default() }), "rate_hz");
    assert_eq!(field_of(SimConfig { mag_rate_hz: 2000.0, ..SimConfig::default() }), "mag_rate_hz");
    let mut config = SimConfig::default();
    config.motion.peak_rate_min_dps = 300.0;
    assert_eq!(field_of(config), "motion.peak_rate_min_dps");
    let mut config = SimConfig::default();
    config.motion.tremor_amplitude_deg = 2.0;
    assert_eq!(field_of(config), "motion.tremor_amplitude_deg");
    let mut config = SimConfig::default();
    config.sensors.mag_soft_iron_max = 0.5;
    assert_eq!(field_of(config), "sensors.mag_soft_iron_max");
    assert!(SimConfig::default().validate().is_ok());
    assert!(SimConfig::slow().validate().is_ok() && SimConfig::fast().validate().is_ok());
    assert!(SimConfig::still().validate().is_ok());
}

#[test]
#[should_panic(expected = "invalid SimConfig")]
fn simulate_panics_on_an_invalid_configuration() {
    simulate(&SimConfig { duration_s: f64::NAN, ..SimConfig::default() });
}
