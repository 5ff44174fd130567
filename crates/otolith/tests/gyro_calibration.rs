//! Integration tests of `otolith::gyro_calibration` through its public API: a session that
//! learns a bias, saves it and loads it again; and the text reader on arbitrary input.

use otolith::gyro_calibration::{BiasBin, GyroCalibration, GyroCalibrationParams, MAX_BIN_COUNT};
use otolith::{Error, Matrix3, Vector3, STANDARD_GRAVITY};
use proptest::prelude::*;

/// A corrected rate at rest after learning, rad/s (0.01 °/s).
const REST_RATE_TOLERANCE_RAD_S: f64 = 1.745e-4;
/// Exact arithmetic checks.
const EXACT_TOLERANCE: f64 = 1e-12;

/// Deterministic, dependency-free pseudo-random numbers (xorshift64*), uniform in [−1, 1).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let bits = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11;
        2.0 * (bits as f64 / (1u64 << 53) as f64) - 1.0
    }
    fn vector(&mut self, amplitude: f64) -> Vector3<f64> {
        Vector3::new(self.next(), self.next(), self.next()) * amplitude
    }
}

/// The true bias of the simulated gyro at `temperature_c`, rad/s.
fn true_bias(temperature_c: f64) -> Vector3<f64> {
    Vector3::new(0.004, -0.003, 0.002) + Vector3::new(2e-4, 1e-4, -1.5e-4) * (temperature_c - 25.0)
}

/// Feeds `seconds` of a still, level device at 1 kHz through the scale matrix `k`.
fn feed_still(
    calibration: &mut GyroCalibration,
    k: &Matrix3<f64>,
    temperature_c: f64,
    seconds: f64,
    noise: &mut Noise,
) {
    let samples = (seconds * 1000.0) as usize;
    for _ in 0..samples {
        // At rest ω = 0, so the reading is b(T) + noise whatever K is.
        let raw = k * Vector3::zeros() + true_bias(temperature_c) + noise.vector(0.003);
        let accel = Vector3::new(0.0, 0.0, STANDARD_GRAVITY) + noise.vector(0.05);
        calibration.observe(&raw, &accel, Some(temperature_c), 0.001);
    }
}

#[test]
fn a_learned_calibration_survives_saving_and_loading() {
    let params = GyroCalibrationParams::default();
    let mut calibration = GyroCalibration::new(params.clone()).unwrap();
    let k = Matrix3::new(1.02, 0.01, 0.0, -0.01, 0.99, 0.005, 0.0, 0.002, 1.01);
    calibration.set_scale(k).unwrap();
    let mut noise = Noise(0x1234_5678);
    feed_still(&mut calibration, &k, 22.25, 20.0, &mut noise);
    feed_still(&mut calibration, &k, 31.75, 20.0, &mut noise);
    assert_eq!(calibration.rest_count(), 1, "one continuous rest");
    assert_eq!(calibration.filled_bin_count(), 2);

    // At rest the corrected rate is (close to) zero at both temperatures and between.
    for t in [22.25, 27.0, 31.75] {
        let rate = calibration.correct(&true_bias(t), Some(t));
        assert!(rate.amax() < REST_RATE_TOLERANCE_RAD_S, "{t} °C: {rate:?}");
    }
    // A known rate is recovered through K.
    let omega = Vector3::new(0.5, -1.0, 2.0);
    let rate = calibration.correct(&(k * omega + true_bias(27.0)), Some(27.0));
    assert!((rate - omega).amax() < REST_RATE_TOLERANCE_RAD_S);

    let text = calibration.to_text();
    let loaded = GyroCalibration::from_text_with_params(&text, params).unwrap();
    assert_eq!(loaded.scale(), calibration.scale());
    assert!(loaded.bias_bins().eq(calibration.bias_bins()));
    for t in [-50.0, 0.0, 22.25, 25.0, 27.0, 31.75, 80.0] {
        assert_eq!(loaded.bias(Some(t)), calibration.bias(Some(t)));
    }
    assert!(!loaded.is_at_rest(), "rest detection is not saved");
    assert_eq!(loaded.to_text(), text);
}

#[test]
fn a_factory_table_is_used_until_learning_refines_it() {
    let mut calibration = GyroCalibration::new(GyroCalibrationParams::default()).unwrap();
    let factory: Vec<BiasBin> = [0.0, 20.0, 40.0]
        .iter()
        .map(|&t| BiasBin {
            temperature_c: t,
            bias: true_bias(t),
            weight_s: 60.0,
        })
        .collect();
    calibration.set_bias_table(&factory).unwrap();
    // Linear truth, linear interpolation: exact between the factory points.
    for t in [0.0, 5.0, 20.0, 33.3, 40.0] {
        assert!((calibration.bias(Some(t)) - true_bias(t)).amax() < EXACT_TOLERANCE);
    }
    // Outside: the nearest point.
    assert_eq!(calibration.bias(Some(-20.0)), true_bias(0.0));
    calibration.reset_learned();
    assert_eq!(calibration.filled_bin_count(), 0);
}

#[test]
fn errors_are_typed() {
    let too_many = GyroCalibrationParams {
        bin_count: MAX_BIN_COUNT + 1,
        ..Default::default()
    };
    assert!(matches!(
        GyroCalibration::new(too_many),
        Err(Error::InvalidParameter {
            field: "gyro_calibration.bin_count",
            ..
        })
    ));
    let mut calibration = GyroCalibration::new(GyroCalibrationParams::default()).unwrap();
    assert!(matches!(
        calibration.set_scale(Matrix3::zeros()),
        Err(Error::InvalidParameter {
            field: "gyro_calibration.scale",
            ..
        })
    ));
    assert!(matches!(
        GyroCalibration::from_text("hello"),
        Err(Error::Parse { .. })
    ));
}

proptest! {
    #[test]
    fn reading_arbitrary_text_never_panics(text in "\\PC*") {
        let result = GyroCalibration::from_text(&text);
        let is_parse_error = matches!(result, Err(Error::Parse { .. }));
        prop_assert!(is_parse_error, "{:?}", result);
    }

    #[test]
    fn reading_plausible_lines_never_panics(
        lines in proptest::collection::vec(
            prop_oneof![
                Just("otolith-gyro-calibration 1".to_string()),
                Just("end".to_string()),
                "scale( -?[0-9]{1,3}(\\.[0-9]{1,3})?){0,10}",
                "(temperature_min_c|bin_width_c|bin_count) -?[0-9]{0,4}(\\.[0-9])?",
                "(bin|no_temperature)( (-?[0-9]{1,2}(\\.[0-9]{1,3})?|NaN|inf|x)){0,6}",
            ],
            0..12,
        )
    ) {
        let text = lines.join("\n");
        match GyroCalibration::from_text(&text) {
            Ok(calibration) => {
                // Whatever is accepted reads back identically.
                prop_assert_eq!(GyroCalibration::from_text(&calibration.to_text()).unwrap(), calibration);
            }
            Err(Error::Parse { .. }) => {}
            Err(other) => prop_assert!(false, "unexpected error {:?}", other),
        }
    }
}
