//! The two-link seated body of the paper's sec. VIII (eq. 14, written z-up).
//!
//! Model: a torso of length `ℓ_t` pivots at the hips (world origin) with orientation
//! `R_t = world_from_torso`; the head (stiff neck) pivots at the top of the torso with
//! orientation `R_h = world_from_sensor`. The eyes' midpoint — where the IMU is placed — is
//!
//! `p = R_t r_t + R_h r_h − p₀`, `r_t = (0, 0, ℓ_t)`, `r_h = (0, forward, up)` (m),
//!
//! with `p₀ = r_t + r_h` its position in the neutral pose (both rotations identity). For a
//! body-fixed vector `r` of a rotation with body rates `ω`, `α` (rad/s, rad/s²):
//! `d(R r)/dt = R (ω × r)` and `d²(R r)/dt² = R (α × r + ω × (ω × r))`, which give the
//! velocity (m/s) and linear acceleration (m/s², without gravity) in the world frame.

use crate::kinematics::Kinematics;
use nalgebra::Vector3;

/// Position, velocity and acceleration of a point, world frame (m, m/s, m/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMotion {
    /// Position, m.
    pub position: Vector3<f64>,
    /// Velocity, m/s.
    pub velocity: Vector3<f64>,
    /// Linear acceleration, m/s² (gravity not included).
    pub acceleration: Vector3<f64>,
}

/// Link vectors of the two-link body, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoLinkBody {
    /// `r_t`: hip pivot to neck base, in the torso frame.
    pub torso: Vector3<f64>,
    /// `r_h`: neck base to the eyes' midpoint, in the head (sensor) frame.
    pub head: Vector3<f64>,
}

impl TwoLinkBody {
    /// The body with torso length `torso_length_m` and the eyes `forward_m` ahead of and
    /// `up_m` above the neck base.
    pub fn new(torso_length_m: f64, forward_m: f64, up_m: f64) -> Self {
        Self { torso: Vector3::new(0.0, 0.0, torso_length_m), head: Vector3::new(0.0, forward_m, up_m) }
    }

    /// Motion of the eyes' midpoint relative to its neutral-pose position.
    pub fn eye_point(&self, torso: &Kinematics, head: &Kinematics) -> PointMotion {
        let torso_link = link_motion(torso, &self.torso);
        let head_link = link_motion(head, &self.head);
        PointMotion {
            position: torso_link.position + head_link.position - self.torso - self.head,
            velocity: torso_link.velocity + head_link.velocity,
            acceleration: torso_link.acceleration + head_link.acceleration,
        }
    }
}

/// Motion of the tip of the body-fixed vector `link` of a rotating frame.
fn link_motion(frame: &Kinematics, link: &Vector3<f64>) -> PointMotion {
    let rate = &frame.angular_velocity;
    let tangential = rate.cross(link);
    let acceleration_body = frame.angular_acceleration.cross(link) + rate.cross(&tangential);
    PointMotion {
        position: frame.rotation * link,
        velocity: frame.rotation * tangential,
        acceleration: frame.rotation * acceleration_body,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn frame(t: f64, gain: f64) -> Kinematics {
        Kinematics::fixed(UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3))
            .then(&Kinematics::about_axis(&Vector3::z_axis(), gain * t * t, 2.0 * gain * t, 2.0 * gain))
            .then(&Kinematics::about_axis(&Vector3::x_axis(), (3.0 * t).sin(), 3.0 * (3.0 * t).cos(), -9.0 * (3.0 * t).sin()))
    }

    #[test]
    fn derivatives_match_finite_differences() {
        const STEP_S: f64 = 1e-5;
        const TOLERANCE: f64 = 1e-6;
        let body = TwoLinkBody::new(0.6, 0.08, 0.12);
        let at = |t: f64| body.eye_point(&frame(t, 0.2), &frame(t, 1.1));
        for &t in &[0.0, 0.4, 1.3] {
            let (before, now, after) = (at(t - STEP_S), at(t), at(t + STEP_S));
            let velocity = (after.position - before.position) / (2.0 * STEP_S);
            let acceleration = (after.velocity - before.velocity) / (2.0 * STEP_S);
            assert!((velocity - now.velocity).norm() < TOLERANCE);
            assert!((acceleration - now.acceleration).norm() < TOLERANCE);
        }
        let neutral = body.eye_point(&Kinematics::identity(), &Kinematics::identity());
        assert_eq!(neutral.position, Vector3::zeros());
    }
}
