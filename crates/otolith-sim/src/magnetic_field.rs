//! The magnetic field of the simulated world.
//!
//! Model: the earth's field `F (0, cos I, −sin I)` (magnitude F µT, inclination I below
//! the horizontal) plus a constant indoor field of magnitude `indoor_field_ut` in a uniformly
//! random direction. The world frame is then turned about up so that the horizontal part of
//! this total points along +y: `B = (0, |B_h|, B_z)` — "magnetic north" as a calibrated
//! magnetometer sees it is +y. Temporary [`MagDisturbance`]s add their world-frame field while
//! active (`B(t) = B + Σ active dₖ`); they do not move north.

use crate::config::MagDisturbance;
use crate::rng::Rng;
use crate::sensor_config::SensorConfig;
use nalgebra::Vector3;

/// The constant world field and the disturbances, µT.
#[derive(Debug, Clone, PartialEq)]
pub struct MagneticEnvironment {
    /// Total constant world field (earth + indoor), µT; its x component is 0.
    pub field_world: Vector3<f64>,
    /// Temporary extra fields.
    pub disturbances: Vec<MagDisturbance>,
}

impl MagneticEnvironment {
    /// Draws the indoor field's direction and builds the world field.
    pub fn draw(config: &SensorConfig, disturbances: &[MagDisturbance], rng: &mut Rng) -> Self {
        let inclination = config.inclination_deg.to_radians();
        let earth = Vector3::new(0.0, inclination.cos(), -inclination.sin()) * config.earth_field_ut;
        let indoor = random_unit_vector(rng) * config.indoor_field_ut;
        let total = earth + indoor;
        Self {
            field_world: Vector3::new(0.0, total.x.hypot(total.y), total.z),
            disturbances: disturbances.to_vec(),
        }
    }

    /// World field at `t_s`, µT, with the active disturbances.
    pub fn at(&self, t_s: f64) -> Vector3<f64> {
        self.disturbances
            .iter()
            .filter(|disturbance| disturbance.is_active(t_s))
            .fold(self.field_world, |field, disturbance| field + disturbance.field_ut)
    }
}

/// A direction uniform on the sphere (normalised Gaussian vector).
fn random_unit_vector(rng: &mut Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian());
        let norm = v.norm();
        if norm > 1e-6 {
            return v / norm;
        }
    }
}
