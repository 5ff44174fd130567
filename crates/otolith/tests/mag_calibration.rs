//! Integration tests of magnetometer calibration (paper sec. VI): ellipsoid-fit accuracy
//! on simulated hard and soft iron, and the automatic in-use calibrator on simulated
//! rotation streams.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use otolith::mag_calibration::{
    direction_coverage, fit_ellipsoid, AutoMagCalibrationParams, AutoMagCalibrator,
    MagCalibration,
};
use proptest::prelude::*;

/// Small deterministic generator (SplitMix64) so that tests need no extra dependency.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [low, high).
    fn range(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn normal3(&mut self) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal())
    }

    fn direction(&mut self) -> Vector3<f64> {
        loop {
            let v = self.normal3();
            let n = v.norm();
            if n > 1e-6 {
                return v / n;
            }
        }
    }

    fn rotation(&mut self) -> UnitQuaternion<f64> {
        let q = Quaternion::new(self.normal(), self.normal(), self.normal(), self.normal());
        UnitQuaternion::from_quaternion(q)
    }
}

/// A simulated magnetometer: raw = h + S⁻¹ b + noise, where b is the field in the sensor
/// frame and S the soft-iron correction the calibration should find.
struct Magnetometer {
    hard_iron: Vector3<f64>,
    soft_iron: Matrix3<f64>,
    distortion: Matrix3<f64>,
    noise_ut: f64,
}

impl Magnetometer {
    fn new(hard_iron: Vector3<f64>, soft_iron: Matrix3<f64>, noise_ut: f64) -> Self {
        let distortion = soft_iron.try_inverse().expect("soft iron invertible");
        Self { hard_iron, soft_iron, distortion, noise_ut }
    }

    fn read(&self, field_in_sensor: &Vector3<f64>, rng: &mut Rng) -> Vector3<f64> {
        self.hard_iron + self.distortion * field_in_sensor + self.noise_ut * rng.normal3()
    }

    /// The true calibration, with S normalised to unit determinant like the fits.
    fn truth(&self) -> MagCalibration {
        let scale = self.soft_iron.determinant().cbrt();
        MagCalibration { offset: self.hard_iron, soft_iron: self.soft_iron / scale }
    }
}

/// Symmetric soft iron `R diag(λ) Rᵀ`.
fn soft_iron(eigenvalues: Vector3<f64>, rotation: &UnitQuaternion<f64>) -> Matrix3<f64> {
    let r = rotation.to_rotation_matrix().into_inner();
    r * Matrix3::from_diagonal(&eigenvalues) * r.transpose()
}

/// World field, µT, with `inclination_deg` below the horizontal towards +y (ENU).
fn world_field(strength_ut: f64, inclination_deg: f64) -> Vector3<f64> {
    let inclination = inclination_deg.to_radians();
    strength_ut * Vector3::new(0.0, inclination.cos(), -inclination.sin())
}

/// A smooth tumbling rotation stream: angular velocity (rad/s) doing a random walk, 220 Hz.
struct Tumble {
    orientation: UnitQuaternion<f64>,
    rate: Vector3<f64>,
    rate_scale: f64,
}

impl Tumble {
    const DT_S: f64 = 1.0 / 220.0;

    fn new(rate_scale: f64) -> Self {
        Self { orientation: UnitQuaternion::identity(), rate: Vector3::zeros(), rate_scale }
    }

    fn step(&mut self, rng: &mut Rng) -> UnitQuaternion<f64> {
        self.rate = 0.995 * self.rate + 0.1 * self.rate_scale * rng.normal3();
        self.orientation *= UnitQuaternion::from_scaled_axis(self.rate * Self::DT_S);
        self.orientation
    }
}

#[test]
fn explore() {
    let mut rng = Rng(7);
    let truth_soft = soft_iron(Vector3::new(0.85, 1.0, 1.15), &rng.rotation());
    let magnetometer = Magnetometer::new(Vector3::new(20.0, -35.0, 12.0), truth_soft, 0.1);
    let field = world_field(48.0, 60.0);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    let mut tumble = Tumble::new(2.0);
    for k in 0..40_000 {
        let q = tumble.step(&mut rng);
        let raw = magnetometer.read(&(q.inverse() * field), &mut rng);
        if let Some(c) = calibrator.observe(&raw) {
            let f = calibrator.current_fit().unwrap();
            println!(
                "k={k} offset err {:.4} rms {:.4} cov {:.3} n={} F={:.3}",
                (c.offset - magnetometer.hard_iron).norm(),
                f.rms_residual_ut,
                f.coverage,
                f.point_count,
                f.field_strength_ut
            );
        }
        if k % 2000 == 0 {
            println!("k={k} n={} last={:?} rej={:?}", calibrator.point_count(), calibrator.last_fit().map(|f| (f.coverage, f.rms_residual_ut)), calibrator.last_rejection());
        }
    }
    // head motion
    for (yaw, pitch, roll) in [(180.0, 30.0, 15.0), (180.0, 45.0, 20.0), (180.0, 60.0, 30.0), (180.0f64, 80.0f64, 40.0f64)] {
        let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
        let mut published = 0;
        for k in 0..40_000 {
            let t = k as f64 / 220.0;
            let q = UnitQuaternion::from_euler_angles(
                roll.to_radians() * (0.7 * t).sin(),
                pitch.to_radians() * (0.31 * t).sin(),
                yaw.to_radians() * (0.05 * t).sin() * 1.2,
            );
            let raw = magnetometer.read(&(q.inverse() * field), &mut rng);
            if calibrator.observe(&raw).is_some() {
                published += 1;
            }
        }
        println!(
            "head {yaw} {pitch} {roll}: published {published} n={} last={:?} rej={:?} cur={:?}",
            calibrator.point_count(),
            calibrator.last_fit().map(|f| (f.coverage, f.rms_residual_ut)),
            calibrator.last_rejection(),
            calibrator.current().map(|c| (c.offset - magnetometer.hard_iron).norm())
        );
        let _ = direction_coverage(&MagCalibration::identity(), &[]);
        let _ = fit_ellipsoid(calibrator.points());
    }
}
