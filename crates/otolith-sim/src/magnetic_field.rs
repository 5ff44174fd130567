//! The magnetic field of the simulated world.
//!
//! Model: the earth's field `F (0, cos I, −sin I)` (magnitude F µT, inclination I below
//! the horizontal) plus a constant indoor field of magnitude `indoor_field_ut` in a uniformly
//! random direction. The world frame is then turned about up so that the horizontal part of
//! this total points along +y: `B = (0, |B_h|, B_z)` — "magnetic north" as a calibrated
//! magnetometer sees it is +y. Temporary [`MagDisturbance`]s add their world-frame field while
//! active (`B(t) = B + Σ active dₖ`); they do not move north.
//!
//! Stationary [`Magnet`]s (point dipoles of moment `m` A·m² at `p` m, world frame) add a
//! field that varies with the head's position `x`: `B_m(x) = (μ₀/4π) (3 r̂ (m·r̂) − m) / |r|³`
//! with `r = x − p`, `μ₀/4π = 0.1 µT·m/A·m²` in these units (`|r|` is kept ≥ 1 cm). With
//! magnets, north is the horizontal part of the whole field at the head's neutral position
//! (`x = 0`, where the session starts): the constant field is turned about up so that
//! `B + Σ B_m(0)` has no x component.

use crate::config::MagDisturbance;
use crate::rng::Rng;
use crate::sensor_config::SensorConfig;
use nalgebra::Vector3;

/// `μ₀/4π` in µT·m³ per A·m².
const DIPOLE_CONSTANT: f64 = 0.1;
/// Closest distance to a magnet's centre, m (its body).
const MAGNET_MIN_DISTANCE_M: f64 = 0.01;

/// A stationary magnet (a point dipole) in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Magnet {
    /// Centre, m, world frame, relative to the head's neutral position.
    pub position_m: Vector3<f64>,
    /// Dipole moment, A·m², world frame (a 1 cm³ neodymium magnet: about 1 A·m²).
    pub moment_am2: Vector3<f64>,
}

impl Magnet {
    /// The magnet's field at `point_m` (m, world frame), µT.
    pub fn field_ut(&self, point_m: &Vector3<f64>) -> Vector3<f64> {
        let offset = point_m - self.position_m;
        let distance = offset.norm().max(MAGNET_MIN_DISTANCE_M);
        let direction = if offset.norm() > 0.0 { offset / offset.norm() } else { Vector3::z() };
        (direction * (3.0 * self.moment_am2.dot(&direction)) - self.moment_am2) * (DIPOLE_CONSTANT / distance.powi(3))
    }
}

/// The constant world field, the disturbances and the magnets, µT.
#[derive(Debug, Clone, PartialEq)]
pub struct MagneticEnvironment {
    /// Total constant world field (earth + indoor), µT; its x component plus the magnets'
    /// at the neutral position is 0.
    pub field_world: Vector3<f64>,
    /// Temporary extra fields.
    pub disturbances: Vec<MagDisturbance>,
    /// Stationary magnets.
    pub magnets: Vec<Magnet>,
}

impl MagneticEnvironment {
    /// Draws the indoor field's direction and builds the world field.
    pub fn draw(config: &SensorConfig, disturbances: &[MagDisturbance], magnets: &[Magnet], rng: &mut Rng) -> Self {
        let inclination = config.inclination_deg.to_radians();
        let earth = Vector3::new(0.0, inclination.cos(), -inclination.sin()) * config.earth_field_ut;
        let indoor = random_unit_vector(rng) * config.indoor_field_ut;
        let total = earth + indoor;
        let horizontal = total.x.hypot(total.y);
        let at_neutral: Vector3<f64> = magnets.iter().map(|magnet| magnet.field_ut(&Vector3::zeros())).sum();
        let field_world = if magnets.is_empty() {
            Vector3::new(0.0, horizontal, total.z)
        } else {
            // Turned so that (B + Σ B_m(0)).x = 0 with a northward y: B_h = (−m_x, √(h² − m_x²)).
            let east = -at_neutral.x.clamp(-horizontal, horizontal);
            Vector3::new(east, (horizontal * horizontal - east * east).sqrt(), total.z)
        };
        Self { field_world, disturbances: disturbances.to_vec(), magnets: magnets.to_vec() }
    }

    /// World field at `t_s` and head position `position_m` (m, world frame, relative to
    /// the neutral position), µT, with the active disturbances and the magnets.
    pub fn at(&self, t_s: f64, position_m: &Vector3<f64>) -> Vector3<f64> {
        let disturbed = self
            .disturbances
            .iter()
            .filter(|disturbance| disturbance.is_active(t_s))
            .fold(self.field_world, |field, disturbance| field + disturbance.field_ut);
        self.magnets.iter().fold(disturbed, |field, magnet| field + magnet.field_ut(position_m))
    }
}

/// A direction uniform on the sphere (normalised Gaussian vector).
pub(crate) fn random_unit_vector(rng: &mut Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.gaussian(), rng.gaussian(), rng.gaussian());
        let norm = v.norm();
        if norm > 1e-6 {
            return v / norm;
        }
    }
}
