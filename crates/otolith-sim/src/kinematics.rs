//! Rotational kinematics of a chain of rotations, exact to second order.
//!
//! Model: a rotation `R(t)` (quaternion `q`) with body-frame angular velocity `ω` (rad/s)
//! and body-frame angular acceleration `α = dω/dt` (rad/s²), so that `dR/dt = R [ω]×` —
//! the same right-multiplication convention as the gyro, `q ← q ⊗ exp(ω Δt)`.
//!
//! Composing a parent `(R₁, ω₁, α₁)` with a child `(R₂, ω₂, α₂)` expressed in the parent's
//! frame gives `R = R₁ R₂` and
//!
//! * `ω = R₂ᵀ ω₁ + ω₂`
//! * `α = R₂ᵀ α₁ − ω₂ × (R₂ᵀ ω₁) + α₂` (from `d(R₂ᵀ)/dt = −[ω₂]× R₂ᵀ`).
//!
//! A rotation by angle `θ(t)` about a fixed unit axis `u` has `ω = θ' u`, `α = θ'' u`.
//! World-frame rates are `R ω` and `R α` (the `R'ω` term of `d(Rω)/dt` vanishes since
//! `[ω]× ω = 0`).
//!
//! For a chain the norms obey `|ω| ≤ Σ|ωᵢ|` and `|α| ≤ Σ|αᵢ| + Σ_{i<j} |ωᵢ||ωⱼ|`, which the
//! motion planner uses to keep the total within the configured bounds.

use nalgebra::{Unit, UnitQuaternion, Vector3};

/// A rotation with its body-frame angular velocity (rad/s) and acceleration (rad/s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// `parent_from_body` rotation.
    pub rotation: UnitQuaternion<f64>,
    /// Angular velocity, rad/s, in the body frame.
    pub angular_velocity: Vector3<f64>,
    /// Angular acceleration, rad/s², in the body frame.
    pub angular_acceleration: Vector3<f64>,
}

impl Kinematics {
    /// A constant rotation (zero velocity and acceleration).
    pub fn fixed(rotation: UnitQuaternion<f64>) -> Self {
        Self { rotation, angular_velocity: Vector3::zeros(), angular_acceleration: Vector3::zeros() }
    }

    /// The identity, at rest.
    pub fn identity() -> Self {
        Self::fixed(UnitQuaternion::identity())
    }

    /// Rotation by `angle` rad about the fixed unit `axis`, turning at `rate` rad/s and
    /// accelerating at `acceleration` rad/s².
    pub fn about_axis(axis: &Unit<Vector3<f64>>, angle: f64, rate: f64, acceleration: f64) -> Self {
        Self {
            rotation: UnitQuaternion::from_axis_angle(axis, angle),
            angular_velocity: axis.into_inner() * rate,
            angular_acceleration: axis.into_inner() * acceleration,
        }
    }

    /// This rotation followed by `child` (expressed in this rotation's body frame).
    pub fn then(&self, child: &Kinematics) -> Kinematics {
        let child_inverse = child.rotation.inverse();
        let parent_rate = child_inverse * self.angular_velocity;
        let parent_acceleration = child_inverse * self.angular_acceleration;
        Kinematics {
            rotation: self.rotation * child.rotation,
            angular_velocity: parent_rate + child.angular_velocity,
            angular_acceleration: parent_acceleration - child.angular_velocity.cross(&parent_rate)
                + child.angular_acceleration,
        }
    }

    /// Angular velocity, rad/s, in the parent (world) frame.
    pub fn angular_velocity_parent(&self) -> Vector3<f64> {
        self.rotation * self.angular_velocity
    }

    /// Angular acceleration, rad/s², in the parent (world) frame.
    pub fn angular_acceleration_parent(&self) -> Vector3<f64> {
        self.rotation * self.angular_acceleration
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A three-axis chain with polynomial angles, for finite-difference checks.
    fn chain(t: f64) -> Kinematics {
        let angle = |a: f64, b: f64, c: f64| (a + b * t + c * t * t, b + 2.0 * c * t, 2.0 * c);
        let (z, zr, za) = angle(0.3, 1.7, -0.9);
        let (x, xr, xa) = angle(-0.2, 0.8, 1.3);
        let (y, yr, ya) = angle(0.1, -1.1, 0.4);
        Kinematics::fixed(UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5))
            .then(&Kinematics::about_axis(&Vector3::z_axis(), z, zr, za))
            .then(&Kinematics::about_axis(&Vector3::x_axis(), x, xr, xa))
            .then(&Kinematics::about_axis(&Vector3::y_axis(), y, yr, ya))
    }

    #[test]
    fn rates_match_finite_differences_of_the_chain() {
        const STEP_S: f64 = 1e-5;
        const RATE_TOLERANCE: f64 = 1e-8;
        const ACCELERATION_TOLERANCE: f64 = 1e-5;
        for &t in &[0.0, 0.37, 1.2] {
            let before = chain(t - STEP_S);
            let now = chain(t);
            let after = chain(t + STEP_S);
            // Body rate from the relative rotation across the step: exp(ω 2h) ≈ q₋* q₊.
            let body_rate = (before.rotation.inverse() * after.rotation).scaled_axis() / (2.0 * STEP_S);
            // The relative rotation's axis is the body rate at the midpoint to O(h²).
            let difference = (body_rate - now.angular_velocity).norm();
            assert!(difference < RATE_TOLERANCE, "rate difference {difference} at t = {t}");
            let acceleration = (after.angular_velocity - before.angular_velocity) / (2.0 * STEP_S);
            let difference = (acceleration - now.angular_acceleration).norm();
            assert!(difference < ACCELERATION_TOLERANCE, "acceleration difference {difference}");
        }
    }
}
