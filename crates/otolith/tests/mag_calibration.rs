//! Integration tests of magnetometer calibration (paper sec. VI): ellipsoid-fit accuracy
//! on simulated hard and soft iron, and the automatic in-use calibrator on simulated
//! rotation streams.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use otolith::mag_calibration::{
    fit_ellipsoid, sphere_through_four, AutoMagCalibrationParams, AutoMagCalibrator, EllipsoidFit,
    MagCalibration, ELLIPSOID_MIN_POINTS,
};
use otolith::Error;
use proptest::prelude::*;

/// Deterministic draws from the simulator's SplitMix64 (the workspace's one generator; these
/// tests' draws are its raw outputs, as they were when the generator was written here).
struct Rng(otolith_sim::rng::SplitMix64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(otolith_sim::rng::SplitMix64::new(seed))
    }

    /// Uniform in [0, 1).
    fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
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
        self.read_noise_free(field_in_sensor) + self.noise_ut * rng.normal3()
    }

    fn read_noise_free(&self, field_in_sensor: &Vector3<f64>) -> Vector3<f64> {
        self.hard_iron + self.distortion * field_in_sensor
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

/// Required accuracy of the ellipsoid fit: offset error relative to the field strength,
/// and soft-iron error relative to ‖S‖ (both S normalised to unit determinant).
const FIT_RELATIVE_TOLERANCE: f64 = 0.01;
/// Magnetometer noise of the simulations, µT per axis (1σ).
const NOISE_UT: f64 = 0.1;
/// Largest spread of corrected magnitudes after auto-calibration, `max |(|m| − F)/F|` over
/// noise-free readings in random orientations (the calibration's error, not the sensor's).
const AUTO_MAGNITUDE_TOLERANCE: f64 = 0.01;
/// Largest auto-calibration offset error relative to the field strength.
const AUTO_OFFSET_TOLERANCE: f64 = 0.01;

/// Offset error / F and soft-iron relative error of `calibration` against the truth.
fn fit_errors(calibration: &MagCalibration, truth: &MagCalibration, field_ut: f64) -> (f64, f64) {
    let offset = (calibration.offset - truth.offset).norm() / field_ut;
    let soft = (calibration.soft_iron - truth.soft_iron).norm() / truth.soft_iron.norm();
    (offset, soft)
}

/// Largest `|(|m| − mean)/mean|` of `calibration` over noise-free readings of `field` in
/// many random orientations.
fn magnitude_spread(
    calibration: &MagCalibration,
    magnetometer: &Magnetometer,
    field: &Vector3<f64>,
    rng: &mut Rng,
) -> f64 {
    let magnitudes: Vec<f64> = (0..2000)
        .map(|_| {
            let q = rng.rotation();
            calibration.correct(&magnetometer.read_noise_free(&(q.inverse() * field))).norm()
        })
        .collect();
    let mean = magnitudes.iter().sum::<f64>() / magnitudes.len() as f64;
    magnitudes.iter().map(|m| ((m - mean) / mean).abs()).fold(0.0, f64::max)
}

/// Simulated raw readings of a field of `field_ut` in `count` random directions.
fn sphere_readings(
    magnetometer: &Magnetometer,
    field_ut: f64,
    count: usize,
    rng: &mut Rng,
) -> Vec<Vector3<f64>> {
    (0..count).map(|_| magnetometer.read(&(field_ut * rng.direction()), rng)).collect()
}

/// A random magnetometer: hard iron within ±50 µT per axis, soft iron with eigenvalues in
/// [0.8, 1.2] and a random principal frame.
fn random_magnetometer(rng: &mut Rng) -> Magnetometer {
    let hard_iron =
        Vector3::new(rng.range(-50.0, 50.0), rng.range(-50.0, 50.0), rng.range(-50.0, 50.0));
    let eigenvalues = Vector3::new(rng.range(0.8, 1.2), rng.range(0.8, 1.2), rng.range(0.8, 1.2));
    Magnetometer::new(hard_iron, soft_iron(eigenvalues, &rng.rotation()), NOISE_UT)
}

/// Feeds `count` readings of a tumbling device; returns the published calibrations.
fn run_tumble(
    calibrator: &mut AutoMagCalibrator,
    magnetometer: &Magnetometer,
    field: &Vector3<f64>,
    count: usize,
    rng: &mut Rng,
) -> Vec<MagCalibration> {
    let mut tumble = Tumble::new(2.0);
    let mut published = Vec::new();
    for _ in 0..count {
        let q = tumble.step(rng);
        if let Some(calibration) =
            calibrator.observe(&magnetometer.read(&(q.inverse() * field), rng))
        {
            published.push(calibration);
        }
    }
    published
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"),
        )),
        ..ProptestConfig::default()
    })]

    /// Sec. VI least-squares ellipsoid: hard and soft iron recovered within 1 %.
    #[test]
    fn ellipsoid_fit_recovers_hard_and_soft_iron(
        hx in -50.0..50.0f64, hy in -50.0..50.0f64, hz in -50.0..50.0f64,
        l1 in 0.8..1.2f64, l2 in 0.8..1.2f64, l3 in 0.8..1.2f64,
        qw in -1.0..1.0f64, qx in -1.0..1.0f64, qy in -1.0..1.0f64, qz in -1.0..1.0f64,
        field_ut in 25.0..65.0f64,
        seed in any::<u64>(),
    ) {
        let quaternion = Quaternion::new(qw, qx, qy, qz);
        prop_assume!(quaternion.norm() > 0.1);
        let rotation = UnitQuaternion::from_quaternion(quaternion);
        let magnetometer = Magnetometer::new(
            Vector3::new(hx, hy, hz),
            soft_iron(Vector3::new(l1, l2, l3), &rotation),
            NOISE_UT,
        );
        let mut rng = Rng::new(seed);
        let points = sphere_readings(&magnetometer, field_ut, 200, &mut rng);
        let fit = fit_ellipsoid(&points).unwrap();
        let truth = magnetometer.truth();
        let (offset_error, soft_error) = fit_errors(&fit.calibration, &truth, field_ut);
        prop_assert!(offset_error <= FIT_RELATIVE_TOLERANCE, "offset error {}", offset_error);
        prop_assert!(soft_error <= FIT_RELATIVE_TOLERANCE, "soft-iron error {}", soft_error);
        // F is the true field over the cube root of det S_true (the unobservable scale).
        let expected_field = field_ut / magnetometer.soft_iron.determinant().cbrt();
        let field_ratio = fit.field_strength_ut / expected_field;
        prop_assert!((field_ratio - 1.0).abs() <= FIT_RELATIVE_TOLERANCE);
        prop_assert!((fit.calibration.soft_iron.determinant() - 1.0).abs() < 1e-9);
        // Directions of corrected vectors match the true ones within 0.01 rad.
        for p in points.iter().take(20) {
            let fitted = fit.calibration.correct(p).normalize();
            let true_direction = truth.correct(p).normalize();
            prop_assert!(fitted.dot(&true_direction) >= (0.01f64).cos());
        }
        prop_assert!(fit.rms_residual_ut < 3.0 * NOISE_UT);
        prop_assert!(fit.coverage > 0.6);
    }
}

/// The accuracy figures of the ellipsoid fit over many random magnetometers (200 points,
/// 0.1 µT noise), printed with `--nocapture`.
#[test]
fn ellipsoid_fit_accuracy_survey() {
    let mut rng = Rng::new(2024);
    let (mut worst_offset, mut worst_soft, mut sum_offset, mut sum_soft) =
        (0.0f64, 0.0f64, 0.0, 0.0);
    const CASES: usize = 300;
    for _ in 0..CASES {
        let magnetometer = random_magnetometer(&mut rng);
        let field_ut = rng.range(25.0, 65.0);
        let points = sphere_readings(&magnetometer, field_ut, 200, &mut rng);
        let fit = fit_ellipsoid(&points).unwrap();
        let (offset, soft) = fit_errors(&fit.calibration, &magnetometer.truth(), field_ut);
        worst_offset = worst_offset.max(offset);
        worst_soft = worst_soft.max(soft);
        sum_offset += offset;
        sum_soft += soft;
        // The reported uncertainty is of the order of the actual error.
        assert!(
            (fit.calibration.offset - magnetometer.hard_iron).norm()
                < 5.0 * fit.offset_uncertainty_ut + 0.05
        );
    }
    println!(
        "ellipsoid fit, {CASES} cases: offset error/F mean {:.4} % max {:.4} %, \
         S error mean {:.4} % max {:.4} %",
        100.0 * sum_offset / CASES as f64,
        100.0 * worst_offset,
        100.0 * sum_soft / CASES as f64,
        100.0 * worst_soft
    );
    assert!(worst_offset <= FIT_RELATIVE_TOLERANCE);
    assert!(worst_soft <= FIT_RELATIVE_TOLERANCE);
}

#[test]
fn ellipsoid_fit_errors() {
    let mut rng = Rng::new(11);
    let magnetometer = random_magnetometer(&mut rng);
    let points = sphere_readings(&magnetometer, 45.0, 8, &mut rng);
    assert_eq!(
        fit_ellipsoid(&points),
        Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: 8 })
    );
    // Rotation about a single axis: the readings lie on an ellipse in a plane, with noise.
    let axis = rng.direction();
    let start = rng.direction().cross(&axis).normalize();
    let circle: Vec<Vector3<f64>> = (0..200)
        .map(|k| {
            let q = UnitQuaternion::from_scaled_axis(axis * (k as f64 * 0.0314));
            magnetometer.read(&(45.0 * (q * start)), &mut rng)
        })
        .collect();
    assert!(
        matches!(fit_ellipsoid(&circle), Err(Error::Degenerate { .. })),
        "{:?}",
        fit_ellipsoid(&circle)
    );
    // A filled plane of readings with noise.
    let plane: Vec<Vector3<f64>> = (0..200)
        .map(|_| {
            let (u, v) = (rng.range(-40.0, 40.0), rng.range(-40.0, 40.0));
            Vector3::new(u, v, 0.3 * u - 0.2 * v + 10.0) + NOISE_UT * rng.normal3()
        })
        .collect();
    assert!(
        matches!(fit_ellipsoid(&plane), Err(Error::Degenerate { .. })),
        "{:?}",
        fit_ellipsoid(&plane)
    );
    let mut with_nan = sphere_readings(&magnetometer, 45.0, 50, &mut rng);
    with_nan[17].y = f64::NAN;
    assert!(matches!(fit_ellipsoid(&with_nan), Err(Error::Degenerate { .. })));
}

#[test]
fn sphere_through_four_on_noisy_sphere() {
    // Four well-separated readings of a magnetometer without soft iron.
    let mut rng = Rng::new(5);
    let magnetometer =
        Magnetometer::new(Vector3::new(12.0, -30.0, 7.0), Matrix3::identity(), NOISE_UT);
    let directions = [
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(1.0, -1.0, -1.0).normalize(),
        Vector3::new(-1.0, 1.0, -1.0).normalize(),
        Vector3::new(-1.0, -1.0, 1.0).normalize(),
    ];
    let points: [Vector3<f64>; 4] =
        core::array::from_fn(|k| magnetometer.read(&(50.0 * directions[k]), &mut rng));
    let sphere = sphere_through_four(&points).unwrap();
    // Centre error is about noise × noise_gain.
    assert!((sphere.center - magnetometer.hard_iron).norm() < 5.0 * NOISE_UT * sphere.noise_gain);
    assert!((sphere.radius_ut - 50.0).abs() < 5.0 * NOISE_UT * sphere.noise_gain);
    assert_eq!(sphere.calibration(), MagCalibration::from_offset(sphere.center));
}

#[test]
fn auto_calibration_converges_on_tumbling_device() {
    let mut rng = Rng::new(7);
    let magnetometer = random_magnetometer(&mut rng);
    let field = world_field(48.0, 60.0);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    let published = run_tumble(&mut calibrator, &magnetometer, &field, 20_000, &mut rng);
    assert!(!published.is_empty());
    assert!(published.iter().all(MagCalibration::is_valid));
    let calibration = calibrator.current().unwrap();
    assert_eq!(Some(&calibration), published.last());
    let fit: EllipsoidFit = *calibrator.current_fit().unwrap();
    let spread = magnitude_spread(&calibration, &magnetometer, &field, &mut rng);
    let raw_spread = magnitude_spread(&MagCalibration::identity(), &magnetometer, &field, &mut rng);
    let (offset_error, soft_error) = fit_errors(&calibration, &magnetometer.truth(), 48.0);
    println!(
        "auto (tumble): {} publications, offset error/F {:.4} %, S error {:.4} %, \
         corrected magnitude spread {:.3} % (raw {:.1} %), coverage {:.2}",
        published.len(),
        100.0 * offset_error,
        100.0 * soft_error,
        100.0 * spread,
        100.0 * raw_spread,
        fit.coverage
    );
    assert!(spread <= AUTO_MAGNITUDE_TOLERANCE);
    assert!(offset_error <= AUTO_OFFSET_TOLERANCE);
    assert!(soft_error <= FIT_RELATIVE_TOLERANCE);
    // Quiet once good: a handful of publications, none in a further long stretch.
    const MAX_PUBLICATIONS: usize = 6;
    assert!(published.len() <= MAX_PUBLICATIONS, "{} publications", published.len());
    let later = run_tumble(&mut calibrator, &magnetometer, &field, 20_000, &mut rng);
    assert!(later.len() <= 1, "{} later publications", later.len());
    assert!(calibrator.fits_attempted() > 100);
    assert_eq!(calibrator.data_change_restarts(), 0);
}

#[test]
fn auto_calibration_ignores_non_finite_readings() {
    let mut rng = Rng::new(8);
    let magnetometer = random_magnetometer(&mut rng);
    let field = world_field(30.0, 45.0);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    let mut tumble = Tumble::new(2.0);
    let mut published = 0;
    for k in 0..20_000 {
        let q = tumble.step(&mut rng);
        let mut raw = magnetometer.read(&(q.inverse() * field), &mut rng);
        if k % 10 == 3 {
            raw[k % 3] = if k % 20 == 3 { f64::NAN } else { f64::NEG_INFINITY };
        }
        if let Some(calibration) = calibrator.observe(&raw) {
            assert!(calibration.is_valid());
            published += 1;
        }
    }
    assert_eq!(calibrator.ignored_readings(), 2000);
    assert!(published >= 1);
    assert!(calibrator.points().iter().all(|p| p.iter().all(|v| v.is_finite())));
    let spread = magnitude_spread(&calibrator.current().unwrap(), &magnetometer, &field, &mut rng);
    assert!(spread <= AUTO_MAGNITUDE_TOLERANCE);
}

/// Seeds the small-cap rejection (and the seated acceptance) is checked on: acceptance must
/// not depend on the draw.
const SMALL_CAP_SEEDS: u64 = 30;
/// A seated user's sphere fit: its hard iron within this fraction of `F`. The soft iron a
/// sphere cannot see moves its centre over these directions by up to 2.1 times its
/// deviation `‖S − I‖_F` times `F` (first order): up to 11 % for eigenvalues within 3 %. The
/// tracker's orientation-aided fit is the one that gets it right for a seated user.
const SEATED_OFFSET_TOLERANCE: f64 = 0.11;

#[test]
fn auto_calibration_rejects_a_small_cap_of_directions() {
    // The device only wobbles within 25° of one orientation: the fit would extrapolate.
    let mut accepted = Vec::new();
    for seed in 0..SMALL_CAP_SEEDS {
        let mut rng = Rng::new(9 + 1000 * seed);
        let magnetometer = random_magnetometer(&mut rng);
        let field = world_field(48.0, 60.0);
        let base = rng.rotation();
        let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
        let mut published = None;
        for k in 0..40_000 {
            let t = k as f64 / 220.0;
            let wobble = UnitQuaternion::from_euler_angles(
                25f64.to_radians() * (0.9 * t).sin(),
                25f64.to_radians() * (0.37 * t).cos(),
                25f64.to_radians() * (0.23 * t).sin(),
            );
            let q = base * wobble;
            if let Some(calibration) = calibrator.observe(&magnetometer.read(&(q.inverse() * field), &mut rng)) {
                published.get_or_insert((k, calibration, calibrator.current_fit().copied()));
            }
        }
        assert!(calibrator.point_count() >= AutoMagCalibrationParams::default().min_points);
        assert!(calibrator.rejected_fits() > 0);
        if let Some((k, calibration, fit)) = published {
            let (offset_error, _) = fit_errors(&calibration, &magnetometer.truth(), 48.0);
            println!(
                "seed {seed}: accepted at reading {k}: offset error/F {offset_error:.3}, coverage {:?}, uncertainty/F {:?}, axis ratio {:?}",
                fit.map(|f| f.coverage),
                fit.map(|f| f.relative_offset_uncertainty()),
                fit.map(|f| f.axis_ratio())
            );
            accepted.push(seed);
        } else {
            assert!(matches!(
                calibrator.last_rejection(),
                Some(Error::PoorFit { .. } | Error::Degenerate { .. })
            ));
        }
    }
    assert!(accepted.is_empty(), "a 25° cap was accepted on seeds {accepted:?}");
}

#[test]
fn auto_calibration_gives_a_seated_user_the_hard_iron() {
    // Yaw ±90°, pitch ±40° (issue 8's seated user), field dip 60°, soft iron within 3 %: at
    // least the hard iron is accepted (the least-squares sphere), on every seed.
    let mut refused = Vec::new();
    for seed in 0..SMALL_CAP_SEEDS {
        let mut rng = Rng::new(31 + 1000 * seed);
        let hard_iron = Vector3::new(rng.range(-50.0, 50.0), rng.range(-50.0, 50.0), rng.range(-50.0, 50.0));
        let eigenvalues = Vector3::new(rng.range(0.97, 1.03), rng.range(0.97, 1.03), rng.range(0.97, 1.03));
        let magnetometer = Magnetometer::new(hard_iron, soft_iron(eigenvalues, &rng.rotation()), NOISE_UT);
        let field = world_field(48.0, 60.0);
        let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
        for k in 0..40_000 {
            let t = k as f64 / 220.0;
            let head = UnitQuaternion::from_euler_angles(
                40f64.to_radians() * (0.37 * t).sin(),
                0.0,
                90f64.to_radians() * (0.21 * t).sin(),
            );
            let _ = calibrator.observe(&magnetometer.read(&(head.inverse() * field), &mut rng));
        }
        match calibrator.current() {
            Some(calibration) => {
                let (offset_error, _) = fit_errors(&calibration, &magnetometer.truth(), 48.0);
                println!("seed {seed}: seated hard iron off {:.2} % of F", 100.0 * offset_error);
                assert!(offset_error <= SEATED_OFFSET_TOLERANCE, "seed {seed}: offset error/F {offset_error:.3}");
            }
            None => refused.push((seed, calibrator.last_rejection().cloned())),
        }
    }
    assert!(refused.is_empty(), "a seated user's motion was refused: {refused:?}");
}

#[test]
fn auto_calibration_rejects_garbage() {
    let mut rng = Rng::new(10);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    for k in 0..20_000 {
        let raw = if k % 2 == 0 {
            Vector3::new(
                rng.range(-100.0, 100.0),
                rng.range(-100.0, 100.0),
                rng.range(-100.0, 100.0),
            )
        } else {
            30.0 * rng.normal3()
        };
        assert_eq!(calibrator.observe(&raw), None);
    }
    assert!(calibrator.rejected_fits() > 0);
    assert_eq!(calibrator.current(), None);
}

#[test]
fn auto_calibration_follows_a_change_of_hard_iron() {
    let mut rng = Rng::new(12);
    let before = random_magnetometer(&mut rng);
    let field = world_field(40.0, 65.0);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    run_tumble(&mut calibrator, &before, &field, 20_000, &mut rng);
    let old = calibrator.current().unwrap();
    // A magnetised part appears: the offset moves by about 11 µT.
    let after = Magnetometer::new(
        before.hard_iron + Vector3::new(8.0, -6.0, 5.0),
        before.soft_iron,
        NOISE_UT,
    );
    let published = run_tumble(&mut calibrator, &after, &field, 20_000, &mut rng);
    assert!(calibrator.data_change_restarts() >= 1);
    assert!(!published.is_empty());
    let current = calibrator.current().unwrap();
    assert_ne!(current, old);
    let (offset_error, _) = fit_errors(&current, &after.truth(), 40.0);
    println!("auto (hard-iron change): offset error/F after {:.4} %", 100.0 * offset_error);
    assert!(offset_error <= AUTO_OFFSET_TOLERANCE);
    assert!(magnitude_spread(&current, &after, &field, &mut rng) <= AUTO_MAGNITUDE_TOLERANCE);
}

#[test]
fn auto_calibration_under_head_motion() {
    // Full yaw, pitch ±60°, roll ±30°, field inclination 60°: directions cover a broad cap.
    let mut rng = Rng::new(13);
    let magnetometer = random_magnetometer(&mut rng);
    let field = world_field(48.0, 60.0);
    let head = |t: f64, pitch_deg: f64, roll_deg: f64| {
        UnitQuaternion::from_euler_angles(
            roll_deg.to_radians() * (0.7 * t).sin(),
            pitch_deg.to_radians() * (0.31 * t).sin(),
            1.2 * std::f64::consts::PI * (0.05 * t).sin(),
        )
    };
    let mut broad = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    let mut narrow = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    for k in 0..40_000 {
        let t = k as f64 / 220.0;
        let _ =
            broad.observe(&magnetometer.read(&(head(t, 60.0, 30.0).inverse() * field), &mut rng));
        // Pitch ±30°, roll ±15° only: too little of the ellipsoid to trust a fit.
        assert_eq!(
            narrow.observe(&magnetometer.read(&(head(t, 30.0, 15.0).inverse() * field), &mut rng)),
            None
        );
    }
    let calibration = broad.current().expect("broad head motion calibrates");
    let (offset_error, _) = fit_errors(&calibration, &magnetometer.truth(), 48.0);
    println!("auto (head motion): offset error/F {:.4} %", 100.0 * offset_error);
    // Partial coverage: the accepted fit is less exact than from a tumble (the uncertainty
    // limit is 1 % at one standard deviation).
    const HEAD_MOTION_OFFSET_TOLERANCE: f64 = 0.02;
    assert!(offset_error <= HEAD_MOTION_OFFSET_TOLERANCE);
    assert_eq!(narrow.current(), None);
    assert!(narrow.rejected_fits() > 0);
    assert!(matches!(
        narrow.last_rejection(),
        Some(Error::PoorFit { .. } | Error::Degenerate { .. })
    ));
}

#[test]
fn auto_calibration_with_four_point_sphere() {
    let params = AutoMagCalibrationParams { use_ellipsoid: false, ..Default::default() };
    let mut rng = Rng::new(14);
    // Hard iron only: the four-point sphere suffices.
    let clean = Magnetometer::new(Vector3::new(-25.0, 14.0, 40.0), Matrix3::identity(), NOISE_UT);
    let field = world_field(50.0, 60.0);
    let mut calibrator = AutoMagCalibrator::new(params.clone()).unwrap();
    let published = run_tumble(&mut calibrator, &clean, &field, 40_000, &mut rng);
    assert!(!published.is_empty());
    let calibration = calibrator.current().unwrap();
    assert_eq!(calibration.soft_iron, Matrix3::identity());
    let (offset_error, _) = fit_errors(&calibration, &clean.truth(), 50.0);
    println!("auto (four-point sphere): offset error/F {:.4} %", 100.0 * offset_error);
    assert!(offset_error <= AUTO_OFFSET_TOLERANCE);
    // Strong soft iron (eigenvalues 0.8 and 1.2): the sphere cannot fit, nothing published.
    let eccentric = Magnetometer::new(
        Vector3::new(-25.0, 14.0, 40.0),
        soft_iron(Vector3::new(0.8, 1.0, 1.2), &rng.rotation()),
        NOISE_UT,
    );
    let mut calibrator = AutoMagCalibrator::new(params).unwrap();
    assert!(run_tumble(&mut calibrator, &eccentric, &field, 20_000, &mut rng).is_empty());
    assert!(calibrator.rejected_fits() > 0);
}

#[test]
fn auto_calibration_keeps_a_good_saved_calibration() {
    let mut rng = Rng::new(15);
    let magnetometer = random_magnetometer(&mut rng);
    let field = world_field(45.0, 60.0);
    let truth = magnetometer.truth();
    let strength = 45.0 / magnetometer.soft_iron.determinant().cbrt();
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    calibrator.set_current(truth, strength).unwrap();
    assert!(run_tumble(&mut calibrator, &magnetometer, &field, 20_000, &mut rng).is_empty());
    assert_eq!(calibrator.current(), Some(truth));
    // A wrong saved calibration is replaced.
    let wrong = MagCalibration { offset: truth.offset + Vector3::new(10.0, 0.0, 0.0), ..truth };
    calibrator.set_current(wrong, strength).unwrap();
    assert!(!run_tumble(&mut calibrator, &magnetometer, &field, 20_000, &mut rng).is_empty());
    let (offset_error, _) = fit_errors(&calibrator.current().unwrap(), &truth, 45.0);
    assert!(offset_error <= AUTO_OFFSET_TOLERANCE);
    assert!(calibrator
        .set_current(MagCalibration { soft_iron: Matrix3::zeros(), ..truth }, 45.0)
        .is_err());
    calibrator.reset();
    assert_eq!(calibrator.current(), None);
    assert_eq!(calibrator.point_count(), 0);
}

/// A passing magnet's readings, far from every other point, are what the greedy max–min
/// collection keeps first. A fit the residual test rejects discards every point it names as
/// an outlier, not only the worst one, so the residual test fails a few times, not once an
/// outlier, and how many of them the feed happened to catch no longer sets when the first
/// calibration is published.
#[test]
fn auto_calibration_discards_a_magnets_readings_in_few_attempts() {
    const OUTLIERS: usize = 8;
    /// Residual failures before the first publication (measured 2; 9 when each failure
    /// discarded only the worst point).
    const MAX_RESIDUAL_FAILURES: usize = 3;
    let mut rng = Rng::new(21);
    let magnetometer = Magnetometer::new(Vector3::new(3.0, -2.0, 1.0), Matrix3::identity(), NOISE_UT);
    let field = world_field(44.0, 65.0);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    // The magnet's field adds 30 µT along the earth's: 74 µT readings in eight directions.
    for k in 0..OUTLIERS {
        let direction = Vector3::new(
            if k & 1 == 0 { 1.0 } else { -1.0 },
            if k & 2 == 0 { 1.0 } else { -1.0 },
            if k & 4 == 0 { 1.0 } else { -1.0 },
        )
        .normalize();
        assert_eq!(calibrator.observe(&magnetometer.read_noise_free(&(74.0 * direction))), None);
    }
    let mut tumble = Tumble::new(2.0);
    let mut residual_failures = 0;
    let mut published = false;
    for _ in 0..40_000 {
        let q = tumble.step(&mut rng);
        let rejected = calibrator.rejected_fits();
        published = calibrator.observe(&magnetometer.read(&(q.inverse() * field), &mut rng)).is_some();
        if calibrator.rejected_fits() != rejected
            && matches!(calibrator.last_rejection(), Some(Error::PoorFit { reason: "relative RMS residual", .. }))
        {
            residual_failures += 1;
        }
        if published {
            break;
        }
    }
    println!("auto (a magnet's {OUTLIERS} readings kept first): {residual_failures} residual failures before the first publication");
    assert!(published);
    assert!(residual_failures <= MAX_RESIDUAL_FAILURES, "{residual_failures} residual failures");
    let (offset_error, _) = fit_errors(&calibrator.current().unwrap(), &magnetometer.truth(), 44.0);
    assert!(offset_error <= AUTO_OFFSET_TOLERANCE);
}

/// A magnet attached to the device (BROAD trial 35's, µT) while the in-use calibrator fitted
/// it; then taken off, and the calibration before it put back (as the tracker does,
/// `Params::mag_calibration_revert_s`).
const ATTACHED_MAGNET_UT: Vector3<f64> = Vector3::new(0.7, 0.3, -7.9);
/// A publication after the magnet is off counts as the magnet's again when its hard iron
/// is within this fraction of the magnet's field from it.
const MAGNET_AGAIN_FRACTION: f64 = 0.5;

/// Publications within `readings` after the magnet came off and the identity was put back
/// by `put_back` (the kept points are the magnet's).
fn after_the_magnet_is_taken_off(put_back: fn(&mut AutoMagCalibrator), readings: usize) -> Vec<MagCalibration> {
    let mut rng = Rng::new(35);
    let field = world_field(45.0, 69.0);
    let with_magnet = Magnetometer::new(ATTACHED_MAGNET_UT, Matrix3::identity(), NOISE_UT);
    let without = Magnetometer::new(Vector3::zeros(), Matrix3::identity(), NOISE_UT);
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    let published = run_tumble(&mut calibrator, &with_magnet, &field, 20_000, &mut rng);
    let fitted = published.last().expect("the magnet is fitted while it is on").offset;
    assert!((fitted - ATTACHED_MAGNET_UT).norm() < MAGNET_AGAIN_FRACTION * ATTACHED_MAGNET_UT.norm());
    put_back(&mut calibrator);
    run_tumble(&mut calibrator, &without, &field, readings, &mut rng)
}

#[test]
fn a_calibration_put_back_after_a_magnet_is_not_replaced_by_a_fit_of_the_magnet_again() {
    // Ten seconds of readings at 220 Hz after the identity is put back.
    const READINGS: usize = 2200;
    let again = |published: &[MagCalibration]| {
        published.iter().filter(|c| (c.offset - ATTACHED_MAGNET_UT).norm() < MAGNET_AGAIN_FRACTION * ATTACHED_MAGNET_UT.norm()).count()
    };
    let restarted = after_the_magnet_is_taken_off(|c| c.restart_with(MagCalibration::identity(), 45.0).unwrap(), READINGS);
    let kept_points = after_the_magnet_is_taken_off(|c| c.set_current(MagCalibration::identity(), 45.0).unwrap(), READINGS);
    println!(
        "after the magnet: restarted {} published ({} the magnet's), points kept {} published ({} the magnet's)",
        restarted.len(),
        again(&restarted),
        kept_points.len(),
        again(&kept_points)
    );
    // The kept points are the magnet's: a fit of them publishes it again.
    assert!(again(&kept_points) >= 1, "{kept_points:?}");
    assert_eq!(again(&restarted), 0, "{restarted:?}");
    assert!(restarted.iter().all(|c| c.offset.norm() < MAGNET_AGAIN_FRACTION * ATTACHED_MAGNET_UT.norm()), "{restarted:?}");
}
