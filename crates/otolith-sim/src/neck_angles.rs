//! Yaw, pitch and roll of the head relative to the torso.
//!
//! Model: `torso_from_head = Rz(yaw) ⊗ Rx(pitch) ⊗ Ry(roll)` in the torso frame (x right,
//! y forward, z up), angles in rad. Positive yaw turns left (counter-clockwise seen from
//! above), positive pitch looks up, positive roll tilts the top of the head to the right.
//! The forward axis `f = R·ŷ = (−sin ψ cos θ, cos ψ cos θ, sin θ)` gives
//! `yaw = atan2(−f_x, f_y)`, `pitch = asin(f_z)`, and `roll = atan2(−(R x̂)_z, (R ẑ)_z)`.
//! The same decomposition of `world_from_sensor` gives heading, elevation and bank.

use nalgebra::{UnitQuaternion, Vector3};

/// Yaw, pitch and roll, rad (see the module documentation for the order and signs).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NeckAngles {
    /// Rotation about up (+z), rad; positive turns left.
    pub yaw: f64,
    /// Rotation about the rotated right axis (+x), rad; positive looks up.
    pub pitch: f64,
    /// Rotation about the rotated forward axis (+y), rad; positive tilts right.
    pub roll: f64,
}

impl NeckAngles {
    /// The rotation `Rz(yaw) ⊗ Rx(pitch) ⊗ Ry(roll)`.
    pub fn to_rotation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.pitch)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.roll)
    }

    /// The angles of `rotation` (pitch in `[−π/2, π/2]`, yaw and roll in `(−π, π]`).
    pub fn from_rotation(rotation: &UnitQuaternion<f64>) -> Self {
        let forward = rotation * Vector3::y();
        let right = rotation * Vector3::x();
        let up = rotation * Vector3::z();
        Self {
            yaw: (-forward.x).atan2(forward.y),
            pitch: forward.z.clamp(-1.0, 1.0).asin(),
            roll: (-right.z).atan2(up.z),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_signs() {
        const TOLERANCE: f64 = 1e-12;
        let angles = NeckAngles { yaw: 1.2, pitch: -0.5, roll: 0.15 };
        let back = NeckAngles::from_rotation(&angles.to_rotation());
        assert!((back.yaw - angles.yaw).abs() < TOLERANCE);
        assert!((back.pitch - angles.pitch).abs() < TOLERANCE);
        assert!((back.roll - angles.roll).abs() < TOLERANCE);
        // Positive yaw turns the forward axis west (−x); positive pitch raises it.
        let left = NeckAngles { yaw: 0.3, ..Default::default() }.to_rotation() * Vector3::y();
        assert!(left.x < 0.0);
        let up = NeckAngles { pitch: 0.3, ..Default::default() }.to_rotation() * Vector3::y();
        assert!(up.z > 0.0);
        let right = NeckAngles { roll: 0.3, ..Default::default() }.to_rotation() * Vector3::z();
        assert!(right.x > 0.0);
    }
}
