//! Reproducibility: same seed, same output; different seeds, different output; independent
//! random streams.

mod common;

use common::all_bits;
use otolith_sim::{simulate, SensorConfig, SimConfig};

const DURATION_S: f64 = 10.0;

#[test]
fn same_seed_gives_bit_identical_output() {
    for config in [SimConfig::default(), SimConfig::fast().reseeded(99)] {
        let config = config.with_duration_s(DURATION_S);
        let (first, second) = (simulate(&config), simulate(&config));
        assert_eq!(all_bits(&first), all_bits(&second));
        assert_eq!(first, second);
    }
}

#[test]
fn different_seeds_give_different_output() {
    let first = simulate(&SimConfig::with_seed(1).with_duration_s(DURATION_S));
    let second = simulate(&SimConfig::with_seed(2).with_duration_s(DURATION_S));
    assert_ne!(first.moves, second.moves);
    assert_ne!(first.gyro_scale, second.gyro_scale);
    assert_ne!(first.mag_hard_iron, second.mag_hard_iron);
    let differing = first.iter().zip(second.iter()).filter(|((a, _), (b, _))| a.gyro != b.gyro).count();
    assert!(differing > first.len() * 9 / 10);
}

#[test]
fn motion_does_not_depend_on_the_sensor_configuration() {
    let config = SimConfig::default().with_duration_s(DURATION_S);
    let ideal = SimConfig { sensors: SensorConfig::ideal(), mag_rate_hz: 100.0, ..config.clone() };
    let (noisy, ideal) = (simulate(&config), simulate(&ideal));
    for (a, b) in noisy.truth.iter().zip(&ideal.truth) {
        assert_eq!(a.world_from_sensor, b.world_from_sensor);
        assert_eq!(a.head_position, b.head_position);
    }
}

#[test]
fn gyro_and_accel_do_not_depend_on_the_magnetometer_rate() {
    let config = SimConfig::default().with_duration_s(DURATION_S);
    let other = SimConfig { mag_rate_hz: 100.0, ..config.clone() };
    let (a, b) = (simulate(&config), simulate(&other));
    for (x, y) in a.samples.iter().zip(&b.samples) {
        assert_eq!((x.gyro, x.accel), (y.gyro, y.accel));
    }
}
