//! STUB — being written by a helper. API contract only.
#![allow(missing_docs, unused_variables)]
use crate::Error;
use nalgebra::{Matrix3, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagCalibration { pub offset: Vector3<f64>, pub soft_iron: Matrix3<f64> }
impl MagCalibration {
    pub fn identity() -> Self { Self { offset: Vector3::zeros(), soft_iron: Matrix3::identity() } }
    pub fn correct(&self, raw_mag: &Vector3<f64>) -> Vector3<f64> { self.soft_iron * (raw_mag - self.offset) }
}
#[derive(Debug, Clone, PartialEq)]
pub struct AutoMagCalibrationParams {}
impl Default for AutoMagCalibrationParams { fn default() -> Self { Self {} } }
impl AutoMagCalibrationParams { pub fn validate(&self) -> Result<(), Error> { Ok(()) } }
#[derive(Debug, Clone, PartialEq)]
pub struct AutoMagCalibrator {}
impl AutoMagCalibrator {
    pub fn new(params: AutoMagCalibrationParams) -> Result<Self, Error> { Ok(Self {}) }
    pub fn observe(&mut self, raw_mag: &Vector3<f64>) -> Option<MagCalibration> { None }
    pub fn reset(&mut self) {}
}
