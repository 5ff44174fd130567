//! `Tracker::update` driven by arbitrary samples (any f64 bit pattern, with or without
//! magnetometer and temperature): every output is a unit, finite quaternion and the
//! diagnostics are finite; prediction after it is too.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith::{Params, Sample, Tracker, Vector3};

/// Bytes per sample: a flags byte, then 11 little-endian f64.
const SAMPLE_BYTES: usize = 1 + 11 * 8;

fuzz_target!(|data: &[u8]| {
    let mut params = Params::default();
    if data.first().is_some_and(|b| b & 1 == 1) {
        params.position = Some(otolith::kinematics::PositionMethod::Neck);
    }
    let mut tracker = Tracker::new(params).unwrap();
    for chunk in data.get(1..).unwrap_or_default().chunks_exact(SAMPLE_BYTES) {
        let flags = chunk[0];
        let v: Vec<f64> = chunk[1..].chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
        // Low flag bits pick "plain" values near a real head's, so that long runs reach
        // the corrections and calibrations, not only the rejection of garbage.
        let value = |i: usize| if flags & 0x80 != 0 { v[i] } else { (v[i] % 20.0).max(-20.0) };
        let sample = Sample {
            t_s: if flags & 0x40 != 0 { v[0] } else { v[0].abs() % 1e6 },
            gyro: Vector3::new(value(1), value(2), value(3)),
            accel: Vector3::new(value(4), value(5), value(6) + 9.8),
            mag: (flags & 1 != 0).then(|| Vector3::new(value(7) * 3.0, value(8) * 3.0, value(9) * 3.0)),
            temperature_c: (flags & 2 != 0).then(|| v[10]),
        };
        let output = tracker.update(&sample);
        let q = output.world_from_sensor;
        assert!(q.coords.iter().all(|x| x.is_finite()) && (q.norm() - 1.0).abs() < 1e-9, "{q:?} after {sample:?}");
        assert!(output.angular_velocity_world().iter().all(|x| x.is_finite()));
        assert!(output.diagnostics.tilt_error_rad.is_finite() && output.diagnostics.yaw_error_rad.is_finite());
        let p = tracker.predict(0.02).unwrap().world_from_sensor;
        assert!(p.coords.iter().all(|x| x.is_finite()) && (p.norm() - 1.0).abs() < 1e-9);
        if let Some(position) = output.position {
            assert!(position.iter().all(|x| x.is_finite()), "{position:?}");
        }
    }
});
