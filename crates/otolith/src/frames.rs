//! Frames and quaternion conventions (conversions to other conventions happen at the output edge).
//!
//! otolith's world frame is ENU: x east, y north (magnetic north with a magnetometer,
//! the start heading without one), z up. An orientation is a unit quaternion
//! `world_from_sensor`: `v_world = q ⊗ v_sensor ⊗ q*`. Written as an array it is Hamilton,
//! w first: `[w, x, y, z]`.
//!
//! The paper (sec. IV–VI) writes a y-up world; its "vertical axis" is our `UP` (+z) and its
//! horizontal XZ plane is our XY plane.

use crate::math;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The world's up direction, +z in ENU.
pub const UP: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// A unit quaternion from a w-first array `[w, x, y, z]`, normalised.
///
/// Returns `None` when the array is not finite or has (near) zero norm.
pub fn quat_from_wxyz(wxyz: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let n = q.norm();
    if !(n.is_finite() && n > 1e-12) {
        return None;
    }
    Some(UnitQuaternion::new_unchecked(q / n))
}

/// The w-first array `[w, x, y, z]` of a unit quaternion.
#[inline]
pub fn quat_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Rotation by `angle_rad` about the world's vertical (+z), counter-clockwise seen from above.
#[inline]
pub fn rotation_about_up(angle_rad: f64) -> UnitQuaternion<f64> {
    let half = 0.5 * angle_rad;
    UnitQuaternion::new_unchecked(Quaternion::new(math::cos(half), 0.0, 0.0, math::sin(half)))
}

/// Total, heading and inclination angles (rad) of the error between an estimate and a
/// reference, both `world_from_sensor` in the same world frame.
///
/// `q_err = estimate ⊗ reference*`, a world-frame rotation; total = `2 acos|w|`, heading
/// = `2 atan|z/w|`, inclination = `2 acos √(w² + z²)` (the BROAD metric: swing–twist about
/// the vertical).
pub fn error_angles(
    estimate: &UnitQuaternion<f64>,
    reference: &UnitQuaternion<f64>,
) -> ErrorAngles {
    let e = estimate * reference.inverse();
    let (w, z) = (e.w.abs(), e.k);
    let total = 2.0 * math::acos(math::clamp_unit(w));
    let heading = if w > 0.0 { 2.0 * math::atan((z / w).abs()) } else { core::f64::consts::PI };
    let inclination = 2.0 * math::acos(math::clamp_unit(math::sqrt(w * w + z * z)));
    ErrorAngles { total_rad: total, heading_rad: heading, inclination_rad: inclination }
}

/// Error angles between two orientations, rad (see [`error_angles`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorAngles {
    /// Whole rotation angle of the error.
    pub total_rad: f64,
    /// Part about the vertical (yaw).
    pub heading_rad: f64,
    /// Part about a horizontal axis (tilt).
    pub inclination_rad: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;
    const TOLERANCE: f64 = 1e-12;

    #[test]
    fn wxyz_round_trip_is_w_first() {
        let q = quat_from_wxyz([0.5, 0.5, 0.5, 0.5]).unwrap();
        assert_eq!(quat_to_wxyz(&q), [0.5, 0.5, 0.5, 0.5]);
        assert!(quat_from_wxyz([0.0; 4]).is_none());
        assert!(quat_from_wxyz([f64::NAN, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn rotation_about_up_turns_east_to_north() {
        let v = rotation_about_up(FRAC_PI_2) * Vector3::x();
        assert!((v - Vector3::y()).norm() < TOLERANCE);
    }

    #[test]
    fn error_angles_split_heading_and_inclination() {
        let reference = UnitQuaternion::identity();
        let yaw_only = rotation_about_up(0.3);
        let e = error_angles(&yaw_only, &reference);
        assert!((e.heading_rad - 0.3).abs() < TOLERANCE);
        assert!(e.inclination_rad.abs() < 1e-7);
        let tilt_only = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2);
        let e = error_angles(&tilt_only, &reference);
        assert!((e.inclination_rad - 0.2).abs() < TOLERANCE);
        assert!(e.heading_rad.abs() < TOLERANCE);
        assert!((e.total_rad - 0.2).abs() < TOLERANCE);
    }
}
