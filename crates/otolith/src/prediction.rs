//! STUB — being written by a helper. API contract only.
#![allow(missing_docs, unused_variables)]
use crate::Error;
use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PredictionMethod { None, ConstantRate, ConstantAcceleration, #[default] Adaptive }
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionParams { pub method: PredictionMethod }
impl Default for PredictionParams { fn default() -> Self { Self { method: PredictionMethod::default() } } }
impl PredictionParams { pub fn validate(&self) -> Result<(), Error> { Ok(()) } }
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction { pub world_from_sensor: UnitQuaternion<f64>, pub horizon_s: f64, pub long_horizon: bool }
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor { params: PredictionParams }
impl Predictor {
    pub fn new(params: PredictionParams) -> Result<Self, Error> { Ok(Self { params }) }
    pub fn observe(&mut self, t_s: f64, rate: &Vector3<f64>) {}
    pub fn reset(&mut self) {}
    pub fn predict(&self, world_from_sensor: &UnitQuaternion<f64>, horizon_s: f64) -> Result<Prediction, Error> {
        self.predict_with(self.params.method, world_from_sensor, horizon_s)
    }
    pub fn predict_with(&self, method: PredictionMethod, world_from_sensor: &UnitQuaternion<f64>, horizon_s: f64) -> Result<Prediction, Error> {
        Ok(Prediction { world_from_sensor: *world_from_sensor, horizon_s, long_horizon: horizon_s > 1.0 })
    }
}
