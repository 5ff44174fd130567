//! A vibrating phone attached to the headset (BROAD's "phone vibration" trials): a fast,
//! small shake of the whole rigid body.
//!
//! Model: one sinusoid `s(t) = sin(2π f t + φ)` (random phase) gated by the [`Activity`]
//! gate `g`: a world-frame displacement `g s(t) (a / (2π f)²) u` (m) along a fixed random
//! unit direction `u`, so the linear acceleration peaks at `a` m/s², and a rotation of
//! `g s(t) θ` about the sensor's x axis composed after the head's orientation, so the gyro
//! sees `θ 2π f` rad/s at peak. The vibration lies outside the motion's rate and
//! acceleration bounds (a motor at 100–250 Hz: its angular acceleration is far above any
//! head's).

use crate::activity::Activity;
use crate::body::PointMotion;
use crate::kinematics::Kinematics;
use crate::magnetic_field::random_unit_vector;
use crate::oscillation::Oscillation;
use crate::profile::Derivatives;
use crate::rng::Rng;
use core::f64::consts::TAU;
use nalgebra::Vector3;

/// The vibration of one session.
#[derive(Debug, Clone, PartialEq)]
pub struct Vibration {
    /// Unit-amplitude sinusoid at the motor's frequency.
    shake: Oscillation,
    /// Displacement amplitude `a / (2π f)²` along `direction`, m.
    displacement_m: f64,
    direction: Vector3<f64>,
    /// Rotation amplitude `θ`, rad.
    rotation_rad: f64,
}

impl Vibration {
    /// Draws the phase and direction of a vibration of peak linear acceleration
    /// `accel_m_s2`, frequency `hz` and rotation amplitude `rotation_rad`.
    pub fn random(rng: &mut Rng, accel_m_s2: f64, hz: f64, rotation_rad: f64) -> Self {
        let shake = Oscillation::random(rng, 1.0, 1, hz, hz);
        let direction = random_unit_vector(rng);
        Self { shake, displacement_m: accel_m_s2 / (TAU * hz).powi(2), direction, rotation_rad }
    }

    fn gated(&self, activity: &Activity, t_s: f64) -> Derivatives {
        activity.at(t_s).times(&self.shake.at(t_s))
    }

    /// The rotation (sensor frame, to compose after the head) at `t_s`.
    pub fn rotation(&self, activity: &Activity, t_s: f64) -> Kinematics {
        let s = self.gated(activity, t_s);
        let theta = self.rotation_rad;
        Kinematics::about_axis(&Vector3::x_axis(), theta * s.value, theta * s.rate, theta * s.acceleration)
    }

    /// The displacement (m, world frame) with its derivatives at `t_s`.
    pub fn displacement(&self, activity: &Activity, t_s: f64) -> PointMotion {
        let s = self.gated(activity, t_s);
        let along = self.direction * self.displacement_m;
        PointMotion { position: along * s.value, velocity: along * s.rate, acceleration: along * s.acceleration }
    }
}
