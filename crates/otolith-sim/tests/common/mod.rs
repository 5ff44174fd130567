//! Helpers shared by the integration tests.
#![allow(dead_code)]

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use otolith_sim::{simulate, NeckAngles, Recording, SimConfig, Truth};
use std::sync::OnceLock;

/// The default 60 s session, simulated once per test binary.
pub fn default_recording() -> &'static Recording {
    static RECORDING: OnceLock<Recording> = OnceLock::new();
    RECORDING.get_or_init(|| simulate(&SimConfig::default()))
}

/// The fast 60 s session, simulated once per test binary.
pub fn fast_recording() -> &'static Recording {
    static RECORDING: OnceLock<Recording> = OnceLock::new();
    RECORDING.get_or_init(|| simulate(&SimConfig::fast()))
}

/// The slow 60 s session, simulated once per test binary.
pub fn slow_recording() -> &'static Recording {
    static RECORDING: OnceLock<Recording> = OnceLock::new();
    RECORDING.get_or_init(|| simulate(&SimConfig::slow()))
}

/// Neck angles (head relative to torso) of a truth record.
pub fn neck_angles(truth: &Truth) -> NeckAngles {
    NeckAngles::from_rotation(&(truth.world_from_torso.inverse() * truth.world_from_sensor))
}

/// Angle between two orientations, rad.
pub fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    (a.inverse() * b).angle()
}

/// Integrates the true sensor-frame rates with RK4 (rates between samples from the cubic
/// Hermite interpolant of ω and α) from the first true orientation; returns the largest
/// angle between the integrated and the true orientation, rad.
pub fn integration_error(truth: &[Truth], dt: f64) -> f64 {
    let derivative = |q: &Quaternion<f64>, rate: &Vector3<f64>| q * Quaternion::from_imag(*rate) * 0.5;
    let mut q = *truth[0].world_from_sensor.quaternion();
    let mut worst: f64 = 0.0;
    for pair in truth.windows(2) {
        let (start, end) = (&pair[0], &pair[1]);
        let rate_start = start.angular_velocity_sensor;
        let rate_end = end.angular_velocity_sensor;
        let rate_mid = (rate_start + rate_end) * 0.5
            + (start.angular_acceleration_sensor - end.angular_acceleration_sensor) * (dt / 8.0);
        let k1 = derivative(&q, &rate_start);
        let k2 = derivative(&(q + k1 * (0.5 * dt)), &rate_mid);
        let k3 = derivative(&(q + k2 * (0.5 * dt)), &rate_mid);
        let k4 = derivative(&(q + k3 * dt), &rate_end);
        q += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        q = q.normalize();
        worst = worst.max(angle_between(&UnitQuaternion::new_unchecked(q), &end.world_from_sensor));
    }
    worst
}

/// Root-mean-square of a list of values.
pub fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, count) = values.fold((0.0, 0usize), |(sum, count), v| (sum + v * v, count + 1));
    (sum / count as f64).sqrt()
}

/// Mean of a list of values.
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, count) = values.fold((0.0, 0usize), |(sum, count), v| (sum + v, count + 1));
    sum / count as f64
}

/// Every vector of a truth record (the one list of them in the tests).
pub fn truth_vectors(truth: &Truth) -> [&Vector3<f64>; 10] {
    [
        &truth.angular_velocity_sensor,
        &truth.angular_velocity_world,
        &truth.angular_acceleration_sensor,
        &truth.head_position,
        &truth.head_velocity,
        &truth.head_acceleration,
        &truth.specific_force_sensor,
        &truth.torso_angular_velocity_world,
        &truth.gyro_bias,
        &truth.magnetic_field_world,
    ]
}

/// Every number of a recording's samples and truth, as bits (for bit-identity checks).
pub fn all_bits(recording: &Recording) -> Vec<u64> {
    let mut bits = Vec::new();
    let push3 = |bits: &mut Vec<u64>, v: &Vector3<f64>| bits.extend(v.iter().map(|x| x.to_bits()));
    for (sample, truth) in recording.iter() {
        bits.push(sample.t_s.to_bits());
        push3(&mut bits, &sample.gyro);
        push3(&mut bits, &sample.accel);
        if let Some(mag) = &sample.mag {
            push3(&mut bits, mag);
        }
        bits.push(sample.temperature_c.unwrap_or(f64::NAN).to_bits());
        bits.extend(truth.world_from_sensor.coords.iter().map(|x| x.to_bits()));
        bits.extend(truth.world_from_torso.coords.iter().map(|x| x.to_bits()));
        for v in truth_vectors(truth) {
            push3(&mut bits, v);
        }
        bits.push(truth.temperature_c.to_bits());
    }
    bits
}
