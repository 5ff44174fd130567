//! `Params` (de)serialised with serde (the form of `otolith::serde_forms`): every default
//! round-trips, partial objects take defaults, unknown fields and bad names are refused with
//! the field's path, and methods are written by their names.

use otolith::gyro_integration::IntegrationMethod;
use otolith::kinematics::PositionMethod;
use otolith::prediction::PredictionMethod;
use otolith::{Matrix3, Params, Vector3};
use serde_json::json;

fn from_json(value: serde_json::Value) -> Result<Params, String> {
    serde_json::from_value::<Params>(value).map_err(|e| e.to_string())
}

#[test]
fn defaults_round_trip_through_json() {
    let defaults = Params::default();
    let text = serde_json::to_string(&defaults).unwrap();
    assert_eq!(serde_json::from_str::<Params>(&text).unwrap(), defaults);
}

#[test]
fn every_field_round_trips() {
    let mut params = Params::default();
    params.integration = IntegrationMethod::Trapezoidal;
    params.motion_bias.time_constant_s = Some(60.0);
    params.accel_offset_mps2 = Vector3::new(0.1, -0.2, 0.3);
    params.gyro_scale = Some(Matrix3::new(1.01, 0.002, 0.0, -0.001, 0.99, 0.003, 0.0, 0.0, 1.0));
    params.initial_mag_calibration = Some(otolith::mag_calibration::MagCalibration {
        offset: Vector3::new(10.0, -5.0, 2.0),
        soft_iron: Matrix3::new(1.1, 0.01, 0.0, 0.01, 0.9, 0.02, 0.0, 0.02, 1.0),
    });
    params.position = Some(PositionMethod::Torso);
    params.prediction.method = PredictionMethod::ConstantAcceleration;
    params.mag_calibration.min_points = 7;
    let value = serde_json::to_value(&params).unwrap();
    assert_eq!(value["gyro_scale"][0], json!([1.01, 0.002, 0.0]), "matrices are written by rows");
    assert_eq!(value["initial_mag_calibration"][0], json!([10.0, -5.0, 2.0]));
    assert_eq!(value["position"], json!("torso"));
    assert_eq!(value["prediction"]["method"], json!("constant_acceleration"));
    assert_eq!(value["integration"], json!("trapezoidal"));
    assert_eq!(serde_json::from_value::<Params>(value).unwrap(), params);
}

#[test]
fn a_partial_object_sets_only_what_it_names() {
    let params: Params = serde_json::from_str(r#"{"tilt": {"time_constant_s": 3.5}, "prediction": {"method": "none"}}"#).unwrap();
    let mut expected = Params::default();
    expected.tilt.time_constant_s = 3.5;
    expected.prediction.method = PredictionMethod::None;
    assert_eq!(params, expected);
    assert_eq!(serde_json::from_str::<Params>("{}").unwrap(), Params::default());
}

#[test]
fn unknown_fields_and_names_are_refused() {
    let error = from_json(json!({"tilt": {"time_constant": 1.0}})).unwrap_err();
    assert!(error.contains("unknown field `time_constant`"), "{error}");
    let error = from_json(json!({"integration": "rk4"})).unwrap_err();
    assert!(error.contains("unknown integration method `rk4`: use one of \"euler\", \"trapezoidal\", \"coning\""), "{error}");
    assert!(from_json(json!({"prediction": {"method": 3}})).is_err());
    assert!(from_json(json!({"accel_offset_mps2": [1.0, 2.0]})).is_err());
    assert!(from_json(json!({"accel_offset_mps2": [1.0, 2.0, 3.0, 4.0]})).is_err());
    assert!(from_json(json!({"mag_calibration": {"min_points": -1}})).is_err());
}

#[test]
fn names_are_the_one_table() {
    for method in IntegrationMethod::ALL {
        assert_eq!(IntegrationMethod::from_name(method.name()), Some(method));
        assert_eq!(serde_json::to_value(method).unwrap(), json!(method.name()));
    }
    assert_eq!(IntegrationMethod::from_name("coning_corrected"), Some(IntegrationMethod::ConingCorrected));
    for method in PredictionMethod::ALL {
        assert_eq!(serde_json::from_value::<PredictionMethod>(json!(method.name())).unwrap(), method);
    }
    for method in PositionMethod::ALL {
        assert_eq!(serde_json::from_value::<PositionMethod>(json!(method.name())).unwrap(), method);
    }
}

#[test]
fn deserialising_does_not_validate() {
    let params = from_json(json!({"tilt": {"time_constant_s": -1.0}})).unwrap();
    assert!(params.validate().is_err(), "validation is the caller's second step");
}
