//! STUB — being written by a helper. API contract only.
#![allow(missing_docs, unused_variables)]
use crate::Error;
use nalgebra::{Matrix3, Vector3};

#[derive(Debug, Clone, PartialEq)]
pub struct GyroCalibrationParams {}
impl Default for GyroCalibrationParams { fn default() -> Self { Self {} } }
impl GyroCalibrationParams { pub fn validate(&self) -> Result<(), Error> { Ok(()) } }

#[derive(Debug, Clone, PartialEq)]
pub struct GyroCalibration { scale_inverse: Matrix3<f64> }
impl GyroCalibration {
    pub fn new(params: GyroCalibrationParams) -> Result<Self, Error> { Ok(Self { scale_inverse: Matrix3::identity() }) }
    pub fn correct(&self, raw_gyro: &Vector3<f64>, temperature_c: Option<f64>) -> Vector3<f64> { self.scale_inverse * raw_gyro }
    pub fn observe(&mut self, raw_gyro: &Vector3<f64>, accel: &Vector3<f64>, temperature_c: Option<f64>, dt_s: f64) -> bool { false }
    pub fn bias(&self, temperature_c: Option<f64>) -> Vector3<f64> { Vector3::zeros() }
    pub fn reset_learned(&mut self) {}
}
