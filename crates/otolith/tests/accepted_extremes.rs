//! Input the tracker accepts never turns into NaN: extreme but finite parameters and saved
//! calibrations are either refused with a typed error or tracked to finite, unit outputs
//! (issue 10, defect 2: magnitudes are validated, not only conditioning).

use otolith::gyro_calibration::GyroCalibration;
use otolith::mag_calibration::MagCalibration;
use otolith::{Error, Matrix3, Params, Sample, Tracker, Vector3, STANDARD_GRAVITY};

const RATE_HZ: f64 = 1000.0;
const SAMPLES: usize = 2000;

/// Runs a slowly turning session; true when every output is finite and unit.
fn tracks_finite(params: Params, calibration_text: Option<&str>) -> bool {
    let mut tracker = Tracker::new(params).unwrap();
    if let Some(text) = calibration_text {
        let calibration = GyroCalibration::from_text(text).unwrap();
        let mut state = tracker.state().clone();
        state.gyro_calibration = calibration;
        tracker.set_state(state);
    }
    (0..SAMPLES).all(|i| {
        let t_s = i as f64 / RATE_HZ;
        let sample = Sample::new(t_s, Vector3::new(0.0, 0.0, 0.3), Vector3::new(0.0, 0.0, STANDARD_GRAVITY))
            .with_mag(Vector3::new((0.3 * t_s).sin() * 20.0, (0.3 * t_s).cos() * 20.0, -40.0))
            .with_temperature_c(25.0);
        let q = tracker.update(&sample).world_from_sensor;
        q.coords.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() < 1e-9
    })
}

fn field_of(result: Result<Tracker, Error>) -> &'static str {
    match result {
        Err(Error::InvalidParameter { field, .. }) => field,
        Err(other) => panic!("expected InvalidParameter, got {other}"),
        Ok(_) => "(accepted)",
    }
}

#[test]
fn a_gyro_scale_far_from_one_is_refused() {
    for gain in [1e-100, 1e-3, 1e3, 1e100] {
        let params = Params { gyro_scale: Some(Matrix3::identity() * gain), ..Params::default() };
        assert_eq!(field_of(Tracker::new(params)), "gyro_scale", "gain {gain}");
    }
    for gain in [0.5, 2.0] {
        let params = Params { gyro_scale: Some(Matrix3::identity() * gain), ..Params::default() };
        assert!(tracks_finite(params, None), "gain {gain}");
    }
}

#[test]
fn offsets_beyond_the_sensor_range_are_refused() {
    let params = Params { accel_offset_mps2: Vector3::new(1e200, 0.0, 0.0), ..Params::default() };
    assert_eq!(field_of(Tracker::new(params)), "accel_offset_mps2");
    let calibration = MagCalibration { offset: Vector3::new(0.0, 1e200, 0.0), soft_iron: Matrix3::identity() };
    let params = Params { initial_mag_calibration: Some(calibration), ..Params::default() };
    assert_eq!(field_of(Tracker::new(params)), "initial_mag_calibration");
    for gain in [1e-100, 1e100] {
        let calibration = MagCalibration { offset: Vector3::zeros(), soft_iron: Matrix3::identity() * gain };
        let params = Params { initial_mag_calibration: Some(calibration), ..Params::default() };
        assert_eq!(field_of(Tracker::new(params)), "initial_mag_calibration", "soft iron gain {gain}");
    }
}

#[test]
fn a_saved_gyro_bias_of_implausible_size_does_not_load() {
    let text = |bias: f64| {
        let mut calibration = GyroCalibration::new(Default::default()).unwrap();
        calibration
            .set_no_temperature_bias(Some(otolith::gyro_calibration::BiasEstimate {
                bias: Vector3::new(0.01, 0.0, 0.0),
                weight_s: 10.0,
            }))
            .unwrap();
        calibration.to_text().replace("0.01", &format!("{bias:e}"))
    };
    assert!(matches!(GyroCalibration::from_text(&text(1e200)), Err(Error::Parse { .. })));
    assert!(matches!(GyroCalibration::from_text(&text(100.0)), Err(Error::Parse { .. })));
    assert!(tracks_finite(Params::default(), Some(&text(0.05))));
    let mut calibration = GyroCalibration::new(Default::default()).unwrap();
    let huge = otolith::gyro_calibration::BiasEstimate { bias: Vector3::new(1e200, 0.0, 0.0), weight_s: 1.0 };
    assert!(calibration.set_no_temperature_bias(Some(huge)).is_err());
    let bin = otolith::gyro_calibration::BiasBin { temperature_c: 25.0, bias: huge.bias, weight_s: 1.0 };
    assert!(calibration.set_bias_bin(bin).is_err());
}
