//! Property tests of the orientation core.

use otolith::gyro_integration::{self, IntegrationMethod};
use otolith::{Params, Sample, Tracker, UnitQuaternion, Vector3};
use proptest::prelude::*;

const UNIT_TOLERANCE: f64 = 1e-12;
const RETURN_TOLERANCE_RAD: f64 = 1e-9;

fn rate() -> impl Strategy<Value = Vector3<f64>> {
    (-20.0..20.0f64, -20.0..20.0f64, -20.0..20.0f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

proptest! {
    #[test]
    fn the_norm_stays_one(rates in proptest::collection::vec(rate(), 1..400), dt in 1e-4..0.02f64) {
        for method in [IntegrationMethod::Euler, IntegrationMethod::Trapezoidal, IntegrationMethod::ConingCorrected] {
            let mut q = UnitQuaternion::identity();
            let mut previous = Vector3::zeros();
            for r in &rates {
                q = gyro_integration::step(&q, method, &previous, r, dt);
                previous = *r;
                prop_assert!((q.norm() - 1.0).abs() < UNIT_TOLERANCE);
            }
        }
    }

    #[test]
    fn integrating_omega_then_minus_omega_returns_to_the_start(
        rates in proptest::collection::vec(rate(), 1..200), dt in 1e-4..0.01f64
    ) {
        // Euler steps exp(ω dt) undone in reverse order by exp(−ω dt) exactly.
        let start = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let mut q = start;
        for r in &rates {
            q = gyro_integration::step(&q, IntegrationMethod::Euler, r, r, dt);
        }
        for r in rates.iter().rev() {
            q = gyro_integration::step(&q, IntegrationMethod::Euler, &-r, &-r, dt);
        }
        prop_assert!(q.angle_to(&start) < RETURN_TOLERANCE_RAD);
    }

    #[test]
    fn the_tracker_output_is_always_a_unit_quaternion(
        values in proptest::collection::vec(
            (rate(), -30.0..30.0f64, -30.0..30.0f64, -30.0..30.0f64, proptest::bool::ANY, -1e-3..3e-3f64),
            1..300
        )
    ) {
        let mut tracker = Tracker::new(Params::default()).unwrap();
        let mut t = 0.0;
        for (gyro, ax, ay, az, with_mag, dt) in values {
            t += dt;
            let mut sample = Sample::new(t, gyro, Vector3::new(ax, ay, az));
            if with_mag {
                sample = sample.with_mag(Vector3::new(ay, az, ax));
            }
            let output = tracker.update(&sample);
            prop_assert!((output.world_from_sensor.norm() - 1.0).abs() < 1e-9);
            prop_assert!(output.world_from_sensor.coords.iter().all(|v| v.is_finite()));
        }
    }
}

/// Coning motion: the rate vector rotates, so the methods differ. Measured against the
/// exact solution of a body spinning about z while that axis precesses.
#[test]
fn higher_order_methods_beat_euler_on_coning_motion() {
    // Orientation q(t) = Rz(Ω t) ⊗ Rx(β) ⊗ Rz(s t): body rate ω = Rz(−s t)·Rx(−β)·(0,0,Ω) + (0,0,s).
    let (precession, tilt, spin) = (3.0f64, 0.4f64, 7.0f64);
    let truth = |t: f64| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), precession * t)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin * t)
    };
    let body_rate = |t: f64| {
        let inverse = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), spin * t).inverse()
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), tilt).inverse();
        inverse * Vector3::new(0.0, 0.0, precession) + Vector3::new(0.0, 0.0, spin)
    };
    let dt = 0.005;
    let steps = 2000; // 10 s
    let mut errors = Vec::new();
    for method in [IntegrationMethod::Euler, IntegrationMethod::Trapezoidal, IntegrationMethod::ConingCorrected] {
        let mut q = truth(0.0);
        for k in 1..=steps {
            let t = k as f64 * dt;
            q = gyro_integration::step(&q, method, &body_rate(t - dt), &body_rate(t), dt);
        }
        errors.push(q.angle_to(&truth(steps as f64 * dt)));
    }
    println!("coning motion, 10 s at 200 Hz: euler {:.3e} rad, trapezoidal {:.3e} rad, coning {:.3e} rad", errors[0], errors[1], errors[2]);
    // Measured: Euler 8.9e-3 rad, trapezoidal 9.4e-4 rad, coning-corrected 4.7e-4 rad.
    const TRAPEZOIDAL_GAIN: f64 = 5.0;
    assert!(errors[1] < errors[0] / TRAPEZOIDAL_GAIN, "trapezoidal must be at least 5x better than Euler");
    assert!(errors[2] < errors[1], "the coning correction must improve on trapezoidal");
}
