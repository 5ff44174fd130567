use super::*;
use crate::math;
use crate::Error;
use nalgebra::{Matrix3, Vector3};

/// Exact arithmetic up to rounding.
const EXACT_TOLERANCE: f64 = 1e-9;

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tolerance: f64) -> bool {
    (a - b).norm() <= tolerance
}

/// Points on the axis-aligned ellipsoid with centre `center` and semi-axes `radii`,
/// at the 26 directions of a 3×3×3 grid around the centre, normalised.
fn ellipsoid_grid(center: Vector3<f64>, radii: Vector3<f64>) -> ([Vector3<f64>; 26], usize) {
    let mut points = [Vector3::zeros(); 26];
    let mut n = 0;
    for i in -1i32..=1 {
        for j in -1i32..=1 {
            for k in -1i32..=1 {
                if i == 0 && j == 0 && k == 0 {
                    continue;
                }
                let u = Vector3::new(f64::from(i), f64::from(j), f64::from(k)).normalize();
                points[n] = center + u.component_mul(&radii);
                n += 1;
            }
        }
    }
    (points, n)
}

#[test]
fn identity_and_offset_correction() {
    let raw = Vector3::new(10.0, -20.0, 30.0);
    assert_eq!(MagCalibration::identity().correct(&raw), raw);
    let shifted = MagCalibration::from_offset(Vector3::new(1.0, 2.0, 3.0));
    assert_eq!(shifted.correct(&raw), Vector3::new(9.0, -22.0, 27.0));
    assert!(shifted.is_valid());
    let scaled = MagCalibration {
        offset: Vector3::new(1.0, 0.0, 0.0),
        soft_iron: Matrix3::from_diagonal(&Vector3::new(2.0, 1.0, 0.5)),
    };
    assert_eq!(scaled.correct(&raw), Vector3::new(18.0, -20.0, 15.0));
    let back = scaled.uncorrect(&scaled.correct(&raw)).unwrap();
    assert!(close(&back, &raw, EXACT_TOLERANCE));
}

#[test]
fn validity_rejects_non_finite_and_singular() {
    let mut calibration = MagCalibration::identity();
    calibration.offset.y = f64::NAN;
    assert!(!calibration.is_valid());
    let singular = MagCalibration {
        offset: Vector3::zeros(),
        soft_iron: Matrix3::new(1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0),
    };
    assert!(!singular.is_valid());
    // Invertibility is scale invariant: a tiny but well-conditioned S is valid.
    let tiny =
        MagCalibration { offset: Vector3::zeros(), soft_iron: Matrix3::identity() * 1e-6 };
    assert!(tiny.is_valid());
}

#[test]
fn array_round_trip_and_parse_errors() {
    let calibration = MagCalibration {
        offset: Vector3::new(1.5, -2.5, 3.5),
        soft_iron: Matrix3::new(1.1, 0.1, 0.0, 0.1, 0.9, 0.05, 0.0, 0.05, 1.0),
    };
    let values = calibration.to_array();
    assert_eq!(values[0], 1.5);
    assert_eq!(values[4], 0.1); // S₀₁, row-major
    assert_eq!(MagCalibration::from_array(&values), Ok(calibration));
    let mut bad = values;
    bad[7] = f64::INFINITY;
    assert!(matches!(MagCalibration::from_array(&bad), Err(Error::Parse { .. })));
    let mut singular = [0.0; 12];
    singular[3] = 1.0;
    assert!(matches!(MagCalibration::from_array(&singular), Err(Error::Parse { .. })));
}

#[test]
fn sphere_through_four_known_points() {
    // Centre (1, 2, 3), radius 5: three axis points and one opposite.
    let center = Vector3::new(1.0, 2.0, 3.0);
    let points = [
        center + Vector3::new(5.0, 0.0, 0.0),
        center + Vector3::new(0.0, 5.0, 0.0),
        center + Vector3::new(0.0, 0.0, 5.0),
        center + Vector3::new(-5.0, 0.0, 0.0),
    ];
    let sphere = sphere_through_four(&points).unwrap();
    assert!(close(&sphere.center, &center, EXACT_TOLERANCE));
    assert!((sphere.radius_ut - 5.0).abs() < EXACT_TOLERANCE);
    assert_eq!(sphere.calibration().soft_iron, Matrix3::identity());
    // Noise gain of this tetrahedron, by hand: edges q = 5(−1, 1, 0), 5(−1, 0, 1),
    // 5(−2, 0, 0) from p₀; longest edge 10; the gain is r/ℓ √λ_max(Q⁻¹(I+11ᵀ)Q⁻ᵀ) with
    // Q in units of ℓ. It is of order one for well-spread points.
    assert!(sphere.noise_gain > 0.5 && sphere.noise_gain < 5.0, "{}", sphere.noise_gain);
    let q = Matrix3::new(-0.5, 0.5, 0.0, -0.5, 0.0, 0.5, -1.0, 0.0, 0.0);
    let inverse = q.try_inverse().unwrap();
    let ones = Vector3::new(1.0, 1.0, 1.0);
    let expected = 0.5
        * math::sqrt(
            (inverse * (Matrix3::identity() + ones * ones.transpose()) * inverse.transpose())
                .symmetric_eigenvalues()
                .max(),
        );
    assert!((sphere.noise_gain - expected).abs() < EXACT_TOLERANCE);
    // Far-off, large-scale version: same answer relative to the scale.
    let far: [Vector3<f64>; 4] = core::array::from_fn(|k| points[k] * 1e4);
    let far_sphere = sphere_through_four(&far).unwrap();
    assert!(close(&far_sphere.center, &(center * 1e4), 1e4 * EXACT_TOLERANCE));
    assert!((far_sphere.radius_ut - 5e4).abs() < 1e4 * EXACT_TOLERANCE);
}

#[test]
fn sphere_through_four_rejects_coplanar_and_bad_points() {
    let coplanar = [
        Vector3::new(0.0, 0.0, 7.0),
        Vector3::new(40.0, 0.0, 7.0),
        Vector3::new(0.0, 40.0, 7.0),
        Vector3::new(40.0, 40.0, 7.0),
    ];
    assert!(matches!(sphere_through_four(&coplanar), Err(Error::Degenerate { .. })));
    // Fourth point 0.1 % of the edge off the plane: near-coplanar, rejected.
    let mut nearly = coplanar;
    nearly[3].z += 0.04;
    assert!(matches!(sphere_through_four(&nearly), Err(Error::Degenerate { .. })));
    // The same shape scaled down a million times is rejected just the same.
    let small: [Vector3<f64>; 4] = core::array::from_fn(|k| nearly[k] * 1e-6);
    assert!(matches!(sphere_through_four(&small), Err(Error::Degenerate { .. })));
    let repeated = [Vector3::new(1.0, 1.0, 1.0); 4];
    assert!(matches!(sphere_through_four(&repeated), Err(Error::Degenerate { .. })));
    let mut non_finite = coplanar;
    non_finite[1].x = f64::NAN;
    assert!(matches!(sphere_through_four(&non_finite), Err(Error::Degenerate { .. })));
}

#[test]
fn ellipsoid_fit_of_exact_sphere() {
    let center = Vector3::new(-12.0, 30.0, 5.0);
    let (points, n) = ellipsoid_grid(center, Vector3::new(45.0, 45.0, 45.0));
    let fit = fit_ellipsoid(&points[..n]).unwrap();
    assert!(close(&fit.calibration.offset, &center, EXACT_TOLERANCE));
    assert!((fit.calibration.soft_iron - Matrix3::identity()).norm() < EXACT_TOLERANCE);
    assert!((fit.field_strength_ut - 45.0).abs() < EXACT_TOLERANCE);
    assert!(fit.rms_residual_ut < EXACT_TOLERANCE);
    // Exact data: no residual, so no offset uncertainty.
    assert!(fit.offset_uncertainty_ut < 1e-6);
    assert_eq!(fit.point_count, 26);
    // Exactly nine points leave no degree of freedom: the uncertainty is unknown (∞).
    let nine = fit_ellipsoid(&points[..9]);
    if let Ok(nine) = nine {
        assert_eq!(nine.offset_uncertainty_ut, f64::INFINITY);
    }
    // The 26 grid directions have isotropic scatter (3 λ_min = 1); many lie on cell
    // borders (ties between components), so only a lower bound on the cells is exact:
    // the 8 corners have 8 different sign patterns, hence 8 different cells.
    const GRID_MIN_COVERAGE: f64 = 8.0 / 24.0;
    assert!(fit.coverage >= GRID_MIN_COVERAGE - EXACT_TOLERANCE, "{}", fit.coverage);
}

#[test]
fn ellipsoid_fit_of_axis_aligned_ellipsoid() {
    // Semi-axes 40, 50, 62.5: geometric mean (125 000)^⅓ = 50 µT, so
    // S = diag(50/40, 50/50, 50/62.5) = diag(1.25, 1, 0.8), det S = 1.
    let center = Vector3::new(20.0, -10.0, 40.0);
    let (points, n) = ellipsoid_grid(center, Vector3::new(40.0, 50.0, 62.5));
    let fit = fit_ellipsoid(&points[..n]).unwrap();
    let expected = Matrix3::from_diagonal(&Vector3::new(1.25, 1.0, 0.8));
    assert!(close(&fit.calibration.offset, &center, EXACT_TOLERANCE));
    assert!((fit.calibration.soft_iron - expected).norm() < EXACT_TOLERANCE);
    assert!((fit.field_strength_ut - 50.0).abs() < EXACT_TOLERANCE);
    assert!(close(&fit.radii_ut, &Vector3::new(40.0, 50.0, 62.5), EXACT_TOLERANCE));
    assert!((fit.axis_ratio() - 62.5 / 40.0).abs() < EXACT_TOLERANCE);
    assert!(fit.rms_residual_ut < EXACT_TOLERANCE);
    for p in &points[..n] {
        assert!((fit.calibration.correct(p).norm() - 50.0).abs() < EXACT_TOLERANCE);
    }
}

#[test]
fn ellipsoid_fit_needs_nine_points() {
    let (points, _) = ellipsoid_grid(Vector3::zeros(), Vector3::new(50.0, 50.0, 50.0));
    assert_eq!(
        fit_ellipsoid(&points[..8]),
        Err(Error::TooFewPoints { needed: ELLIPSOID_MIN_POINTS, got: 8 })
    );
    assert_eq!(fit_ellipsoid(&[]), Err(Error::TooFewPoints { needed: 9, got: 0 }));
}

#[test]
fn ellipsoid_fit_rejects_degenerate_geometry() {
    // Points on a circle in the plane z = 3 (rotation about one axis).
    let circle: [Vector3<f64>; 36] = core::array::from_fn(|k| {
        let angle = k as f64 * core::f64::consts::TAU / 36.0;
        Vector3::new(10.0 + 40.0 * math::cos(angle), 40.0 * math::sin(angle), 3.0)
    });
    assert!(matches!(fit_ellipsoid(&circle), Err(Error::Degenerate { .. })));
    // A plane filled with points.
    let plane: [Vector3<f64>; 25] = core::array::from_fn(|k| {
        Vector3::new((k % 5) as f64 * 10.0, (k / 5) as f64 * 7.0, 1.0)
    });
    assert!(matches!(fit_ellipsoid(&plane), Err(Error::Degenerate { .. })));
    // Collinear.
    let line: [Vector3<f64>; 12] =
        core::array::from_fn(|k| Vector3::new(1.0, 2.0, 3.0) * k as f64);
    assert!(matches!(fit_ellipsoid(&line), Err(Error::Degenerate { .. })));
    // Repeated.
    let same = [Vector3::new(3.0, 4.0, 5.0); 12];
    assert!(matches!(fit_ellipsoid(&same), Err(Error::Degenerate { .. })));
    // Non-finite.
    let (mut points, n) = ellipsoid_grid(Vector3::zeros(), Vector3::new(50.0, 50.0, 50.0));
    points[3].z = f64::INFINITY;
    assert!(matches!(fit_ellipsoid(&points[..n]), Err(Error::Degenerate { .. })));
}

#[test]
fn ellipsoid_fit_rejects_hyperboloid() {
    // x² + y² − z² = 1600 (one sheet): a quadric, but not an ellipsoid.
    let mut points = [Vector3::zeros(); 40];
    for (k, p) in points.iter_mut().enumerate() {
        let z = -30.0 + 60.0 * (k % 8) as f64 / 7.0;
        let angle = k as f64 * 2.399_963; // golden angle
        let rho = math::sqrt(1600.0 + z * z);
        *p = Vector3::new(rho * math::cos(angle), rho * math::sin(angle), z);
    }
    assert!(matches!(fit_ellipsoid(&points), Err(Error::Degenerate { .. })));
}

#[test]
fn ellipsoid_fit_rejects_needle_ellipsoid() {
    // Semi-axes ratio 20 > MAX_ELLIPSOID_AXIS_RATIO.
    let (points, n) = ellipsoid_grid(Vector3::zeros(), Vector3::new(5.0, 50.0, 100.0));
    assert!(matches!(fit_ellipsoid(&points[..n]), Err(Error::Degenerate { .. })));
}

#[test]
fn accumulator_remove_undoes_add() {
    const ROUNDING_TOLERANCE: f64 = 1e-9;
    let center = Vector3::new(5.0, 5.0, -5.0);
    let (points, n) = ellipsoid_grid(center, Vector3::new(40.0, 50.0, 62.5));
    let mut accumulator = EllipsoidAccumulator::new(center, 50.0).unwrap();
    for p in &points[..n] {
        accumulator.add(p).unwrap();
    }
    let reference = accumulator.solve().unwrap();
    let outliers = [Vector3::new(300.0, 1.0, 2.0), Vector3::new(-7.0, 90.0, 3.0)];
    for p in &outliers {
        accumulator.add(p).unwrap();
    }
    assert_eq!(accumulator.count(), n + 2);
    for p in &outliers {
        accumulator.remove(p).unwrap();
    }
    let again = accumulator.solve().unwrap();
    assert!(close(
        &again.calibration.offset,
        &reference.calibration.offset,
        ROUNDING_TOLERANCE
    ));
    assert!((again.field_strength_ut - 50.0).abs() < ROUNDING_TOLERANCE);
    assert!(accumulator.add(&Vector3::new(f64::NAN, 0.0, 0.0)).is_err());
    assert_eq!(accumulator.count(), n);
    accumulator.clear();
    assert!(accumulator.remove(&center).is_err());
    assert_eq!(accumulator.solve(), Err(Error::TooFewPoints { needed: 9, got: 0 }));
    assert!(EllipsoidAccumulator::new(center, 0.0).is_err());
}

#[test]
fn accumulator_with_reference_outside_the_ellipsoid() {
    // Reference at the raw origin, 80 µT from the centre of a 30 µT sphere: the quadric
    // comes out with the opposite sign and is still recognised as an ellipsoid.
    let center = Vector3::new(80.0, 0.0, 0.0);
    let (points, n) = ellipsoid_grid(center, Vector3::new(30.0, 30.0, 30.0));
    let mut accumulator = EllipsoidAccumulator::new(Vector3::zeros(), 30.0).unwrap();
    for p in &points[..n] {
        accumulator.add(p).unwrap();
    }
    let solution = accumulator.solve().unwrap();
    assert!(close(&solution.calibration.offset, &center, 1e-7));
    assert!((solution.field_strength_ut - 30.0).abs() < 1e-7);
}

#[test]
fn coverage_cells_and_spread() {
    let identity = MagCalibration::identity();
    // The six axis directions: six cells of 24, isotropic scatter.
    let axes =
        [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y(), Vector3::z(), -Vector3::z()];
    assert!((direction_coverage(&identity, &axes) - 6.0 / 24.0).abs() < EXACT_TOLERANCE);
    // Directions in one plane: no spread out of it.
    let planar = [Vector3::x(), Vector3::y(), -Vector3::x(), -Vector3::y()];
    assert!(direction_coverage(&identity, &planar) < EXACT_TOLERANCE);
    // Every cell index is distinct for the 24 (±a, ±b, ±c) permutations of a face cell.
    let mut seen = 0u32;
    for axis in 0..3 {
        for signs in 0..8 {
            let mut u = Vector3::new(0.3, 0.3, 0.3);
            u[axis] = 0.9;
            for k in 0..3 {
                if signs & (1 << k) != 0 {
                    u[k] = -u[k];
                }
            }
            seen |= 1 << coverage_cell(&u);
        }
    }
    assert_eq!(seen.count_ones(), 24);
    assert_eq!(direction_coverage(&identity, &[]), 0.0);
    assert_eq!(direction_coverage(&identity, &[Vector3::zeros()]), 0.0);
}

#[test]
fn default_params_are_valid_and_each_field_is_checked() {
    let defaults = AutoMagCalibrationParams::default();
    assert_eq!(defaults.validate(), Ok(()));
    let field_of = |params: AutoMagCalibrationParams| match params.validate() {
        Err(Error::InvalidParameter { field, .. }) => field,
        other => panic!("expected InvalidParameter, got {other:?}"),
    };
    let d = defaults;
    assert_eq!(
        field_of(AutoMagCalibrationParams { capacity: 65, ..d }),
        "mag_calibration.capacity"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { capacity: 0, ..d }),
        "mag_calibration.capacity"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { min_points: 9, ..d }),
        "mag_calibration.min_points"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { capacity: 20, ..d }),
        "mag_calibration.min_points"
    );
    assert_eq!(
        AutoMagCalibrationParams { min_points: 4, use_ellipsoid: false, ..d }.validate(),
        Ok(())
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { min_separation_ut: 0.0, ..d }),
        "mag_calibration.min_separation_ut"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { max_rms_residual_fraction: f64::NAN, ..d }),
        "mag_calibration.max_rms_residual_fraction"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { min_coverage: 1.5, ..d }),
        "mag_calibration.min_coverage"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { max_offset_uncertainty_fraction: 0.0, ..d }),
        "mag_calibration.max_offset_uncertainty_fraction"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { uncertainty_improvement_ratio: 1.5, ..d }),
        "mag_calibration.uncertainty_improvement_ratio"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { min_field_ut: -1.0, ..d }),
        "mag_calibration.min_field_ut"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { max_field_ut: 5.0, ..d }),
        "mag_calibration.max_field_ut"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { max_axis_ratio: 0.5, ..d }),
        "mag_calibration.max_axis_ratio"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { refit_interval: 0, ..d }),
        "mag_calibration.refit_interval"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { min_improvement_fraction: -0.1, ..d }),
        "mag_calibration.min_improvement_fraction"
    );
    assert_eq!(
        field_of(AutoMagCalibrationParams { mismatch_window_readings: 0, ..d }),
        "mag_calibration.mismatch_window_readings"
    );
    assert!(AutoMagCalibrator::new(AutoMagCalibrationParams { capacity: 0, ..d }).is_err());
}

#[test]
fn non_finite_readings_are_ignored_and_counted() {
    let mut calibrator = AutoMagCalibrator::new(AutoMagCalibrationParams::default()).unwrap();
    assert_eq!(calibrator.observe(&Vector3::new(f64::NAN, 1.0, 2.0)), None);
    assert_eq!(calibrator.observe(&Vector3::new(1.0, f64::INFINITY, 2.0)), None);
    assert_eq!(calibrator.ignored_readings(), 2);
    assert_eq!(calibrator.point_count(), 0);
}

#[test]
fn four_point_selection_picks_a_spread_tetrahedron() {
    let (points, n) =
        ellipsoid_grid(Vector3::new(1.0, 2.0, 3.0), Vector3::new(30.0, 30.0, 30.0));
    let chosen = best_separated_four(&points[..n]).unwrap();
    let sphere = sphere_through_four(&chosen).unwrap();
    assert!(close(&sphere.center, &Vector3::new(1.0, 2.0, 3.0), EXACT_TOLERANCE));
    assert!((sphere.radius_ut - 30.0).abs() < EXACT_TOLERANCE);
}
