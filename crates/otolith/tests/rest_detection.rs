//! Rest detection at any sample rate (issue 8): the simulator's `still` preset is at rest,
//! the seated `default` preset is not while the head turns, at 100, 286, 500 and 1000 Hz.
//! The sensor is the simulator's DK1-class one (gyro 0.005 °/s/√Hz, accelerometer
//! 400 µg/√Hz): at 1000 Hz its raw accelerometer spread (0.215 m/s²) used to exceed the
//! threshold, so rest never fired at the DK1's own rate.

use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};

const RATES_HZ: [f64; 4] = [100.0, 286.0, 500.0, 1000.0];
/// Still preset: the share of samples after the first `SETTLE_S` that must be at rest.
const MIN_REST_FRACTION: f64 = 0.8;
const SETTLE_S: f64 = 2.0;
/// Seated preset: a sample whose true angular speed is above this must not be at rest, rad/s.
const TURNING_RAD_S: f64 = 10.0 * core::f64::consts::PI / 180.0;
const DURATION_S: f64 = 30.0;

/// Share of samples at rest after `SETTLE_S`, and the number at rest while turning.
fn rest(config: SimConfig) -> (f64, usize) {
    let recording = simulate(&config);
    // As a headset ships: the factory gyro scale and accelerometer offset, nothing else.
    let params = Params {
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        ..Params::default()
    };
    let mut tracker = Tracker::new(params).unwrap();
    let (mut counted, mut at_rest, mut turning_at_rest) = (0usize, 0usize, 0usize);
    for (sample, truth) in recording.samples.iter().zip(&recording.truth) {
        let output = tracker.update(sample);
        if truth.t_s >= SETTLE_S {
            counted += 1;
            at_rest += usize::from(output.diagnostics.at_rest);
        }
        if output.diagnostics.at_rest && truth.angular_velocity_sensor.norm() > TURNING_RAD_S {
            turning_at_rest += 1;
        }
    }
    (at_rest as f64 / counted as f64, turning_at_rest)
}

fn at_rate(config: SimConfig, rate_hz: f64) -> SimConfig {
    SimConfig { rate_hz, mag_rate_hz: config.mag_rate_hz.min(rate_hz), duration_s: DURATION_S, ..config }
}

#[test]
fn still_device_is_at_rest_at_every_rate() {
    for rate_hz in RATES_HZ {
        let (fraction, _) = rest(at_rate(SimConfig::still(), rate_hz));
        println!("still preset at {rate_hz} Hz: at rest on {:.1} % of samples after {SETTLE_S} s", 100.0 * fraction);
        assert!(fraction >= MIN_REST_FRACTION, "{rate_hz} Hz: at rest on only {:.1} %", 100.0 * fraction);
    }
}

#[test]
fn turning_head_is_never_at_rest_at_any_rate() {
    for rate_hz in RATES_HZ {
        let (fraction, turning) = rest(at_rate(SimConfig::default(), rate_hz));
        println!("seated preset at {rate_hz} Hz: at rest on {:.1} %, {turning} samples while turning", 100.0 * fraction);
        assert_eq!(turning, 0, "{rate_hz} Hz: at rest while turning faster than {TURNING_RAD_S} rad/s");
    }
}
