//! STUB — being written by a helper. API contract only.
#![allow(missing_docs, unused_variables)]
use crate::Error;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionMethod { Neck, Torso, Integrate }
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionParams { pub neck_vertical_m: f64, pub neck_forward_m: f64, pub torso_length_m: f64 }
impl Default for PositionParams { fn default() -> Self { Self { neck_vertical_m: 0.12, neck_forward_m: 0.08, torso_length_m: 0.6 } } }
impl PositionParams { pub fn validate(&self) -> Result<(), Error> { Ok(()) } }
#[derive(Debug, Clone, PartialEq)]
pub struct PositionEstimator { method: PositionMethod, params: PositionParams }
impl PositionEstimator {
    pub fn new(method: PositionMethod, params: PositionParams) -> Result<Self, Error> { Ok(Self { method, params }) }
    pub fn update(&mut self, world_from_sensor: &UnitQuaternion<f64>, angular_velocity_world: &Vector3<f64>, accel: Option<&Vector3<f64>>, dt_s: f64) -> Vector3<f64> { Vector3::zeros() }
    pub fn position(&self) -> Vector3<f64> { Vector3::zeros() }
    pub fn reset(&mut self) {}
}
