//! Frames at the output edge: the mount (sensor → head), the output convention of world
//! and head axes both, and opentrack's yaw/pitch/roll.
//!
//! Inside, the tracker gives `world_from_sensor` in ENU (x east, y north, z up). The head
//! frame is x right, y forward, z up; `--mount Q` is `head_from_sensor`, so
//! `world_from_head = world_from_sensor ⊗ head_from_sensor⁻¹` (identity: the sensor's
//! axes are the head's).
//!
//! * `enu`: world ENU, head x right, y forward, z up — the internal frame.
//! * `openxr`: x right, y up, −z forward, right-handed, for world and head alike. With
//!   `C` mapping ENU/head axes (x, y, z) → (x, z, −y): `q_xr = C ⊗ q ⊗ C⁻¹`.
//! * `unity`: left-handed, x right, y up, z forward: the reflection `P` swaps y and z, so
//!   the rotation matrix is `P R P` and its quaternion (Unity's components, standard
//!   formula) is `(w, −x, −z, −y)`.
//! * opentrack: yaw, pitch, roll in degrees, the intrinsic yaw–pitch–roll of the head in
//!   the level world — yaw positive to the left (counter-clockwise from above), pitch
//!   positive nose up, roll positive left ear down (LibOVR's y-up convention, which
//!   opentrack's Rift trackers pass on unchanged). Position: x right, y up, z back, cm.

use core::marker::PhantomData;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use otolith::serde_forms::{Named, OneOf};

/// The output convention of orientations (and positions).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFrame {
    /// ENU world, head x right / y forward / z up.
    Enu,
    /// OpenXR: x right, y up, −z forward.
    OpenXr,
    /// Unity: left-handed, x right, y up, z forward.
    Unity,
}

impl Named for OutputFrame {
    const WHAT: &'static str = "output frame";
    const ALL: &'static [Self] = &[Self::Enu, Self::OpenXr, Self::Unity];
    /// The `--frame` name (the one name table).
    fn name(self) -> &'static str {
        match self {
            Self::Enu => "enu",
            Self::OpenXr => "openxr",
            Self::Unity => "unity",
        }
    }
}

impl OutputFrame {
    /// From the `--frame` name.
    pub fn from_name(name: &str) -> Result<Self, String> {
        <Self as Named>::from_name(name).ok_or_else(|| format!("--frame: {name:?} is not {}", OneOf::<Self>(PhantomData)))
    }

    /// The `--frame` name.
    pub fn name(self) -> &'static str {
        Named::name(self)
    }

    /// The `world_from_head` ENU orientation in this convention, w first.
    pub fn quaternion(self, world_from_head: &UnitQuaternion<f64>) -> [f64; 4] {
        let q = world_from_head;
        match self {
            Self::Enu => [q.w, q.i, q.j, q.k],
            Self::OpenXr => {
                let c = openxr_from_enu();
                let r = c * q * c.inverse();
                [r.w, r.i, r.j, r.k]
            }
            Self::Unity => [q.w, -q.i, -q.k, -q.j],
        }
    }

    /// A position in the ENU world, m, in this convention, m.
    pub fn position(self, p: &Vector3<f64>) -> [f64; 3] {
        match self {
            Self::Enu => [p.x, p.y, p.z],
            Self::OpenXr => [p.x, p.z, -p.y],
            Self::Unity => [p.x, p.z, p.y],
        }
    }
}

/// `C`: ENU axes (x, y, z) → OpenXR axes (x, z, −y), a −90° turn about x.
fn openxr_from_enu() -> UnitQuaternion<f64> {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    UnitQuaternion::new_unchecked(Quaternion::new(s, -s, 0.0, 0.0))
}

/// `world_from_head` from `world_from_sensor` and the mount `head_from_sensor`.
pub fn world_from_head(world_from_sensor: &UnitQuaternion<f64>, head_from_sensor: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    world_from_sensor * head_from_sensor.inverse()
}

/// opentrack's (yaw, pitch, roll), degrees, of `world_from_head` (see the module doc).
pub fn opentrack_angles_deg(world_from_head: &UnitQuaternion<f64>) -> [f64; 3] {
    let forward = world_from_head * Vector3::y();
    let right = world_from_head * Vector3::x();
    let up = world_from_head * Vector3::z();
    // R = Rz(yaw) Rx(pitch) Ry(−roll): forward = (−sin y cos p, cos y cos p, sin p);
    // right.z = cos p sin roll, up.z = cos p cos roll.
    let yaw = (-forward.x).atan2(forward.y);
    let pitch = forward.z.clamp(-1.0, 1.0).asin();
    let roll = right.z.atan2(up.z);
    [yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()]
}

/// opentrack's position (x right, y up, z back), cm, of an ENU position in m with the head
/// looking north (+y).
pub fn opentrack_position_cm(p: &Vector3<f64>) -> [f64; 3] {
    [100.0 * p.x, 100.0 * p.z, -100.0 * p.y]
}

/// Parses `--mount` as `w,x,y,z` (normalised) or a name: `identity`.
pub fn parse_mount(text: &str) -> Result<UnitQuaternion<f64>, String> {
    if text == "identity" {
        return Ok(UnitQuaternion::identity());
    }
    let values: Result<Vec<f64>, _> = text.split(',').map(|v| v.trim().parse::<f64>()).collect();
    match values.as_deref() {
        Ok([w, x, y, z]) => otolith::frames::quat_from_wxyz([*w, *x, *y, *z])
            .ok_or_else(|| format!("--mount: {text:?} is not a rotation (zero or non-finite)")),
        _ => Err(format!("--mount wants the quaternion head_from_sensor as w,x,y,z, got {text:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    const TOLERANCE: f64 = 1e-12;

    fn turn(axis: Vector3<f64>, angle_deg: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle_deg.to_radians())
    }

    #[test]
    fn frames_and_recentre_modes_are_named_once() {
        for &frame in <OutputFrame as Named>::ALL {
            assert_eq!(OutputFrame::from_name(frame.name()), Ok(frame));
        }
        let error = OutputFrame::from_name("xyz").unwrap_err();
        assert!(error.contains("\"enu\", \"openxr\", \"unity\""), "{error}");
        for &mode in <crate::Recentre as Named>::ALL {
            assert_eq!(crate::Recentre::from_name(Named::name(mode)), Ok(mode));
        }
        assert!(crate::Recentre::from_name("pitch").unwrap_err().contains("\"yaw\", \"full\""));
    }

    #[test]
    fn opentrack_angles_have_their_signs() {
        let left = opentrack_angles_deg(&turn(Vector3::z(), 30.0));
        assert!((left[0] - 30.0).abs() < 1e-9 && left[1].abs() < 1e-9 && left[2].abs() < 1e-9);
        let up = opentrack_angles_deg(&turn(Vector3::x(), 20.0));
        assert!((up[1] - 20.0).abs() < 1e-9);
        // Left ear down: a rotation about −forward.
        let roll = opentrack_angles_deg(&turn(-Vector3::y(), 10.0));
        assert!((roll[2] - 10.0).abs() < 1e-9);
        // Composed: yaw, then pitch, then roll about the head's axes.
        let q = turn(Vector3::z(), 40.0) * turn(Vector3::x(), -15.0) * turn(-Vector3::y(), 25.0);
        let a = opentrack_angles_deg(&q);
        assert!((a[0] - 40.0).abs() < 1e-9 && (a[1] + 15.0).abs() < 1e-9 && (a[2] - 25.0).abs() < 1e-9);
    }

    #[test]
    fn frames_map_world_and_head_axes_both() {
        let q = turn(Vector3::new(0.3, -0.5, 0.8), 70.0);
        let r: Matrix3<f64> = *q.to_rotation_matrix().matrix();
        // OpenXR: the matrix in the new axes is C R Cᵀ.
        let c = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0);
        let xr = OutputFrame::OpenXr.quaternion(&q);
        let xr_m = *UnitQuaternion::from_quaternion(Quaternion::new(xr[0], xr[1], xr[2], xr[3])).to_rotation_matrix().matrix();
        assert!((xr_m - c * r * c.transpose()).norm() < TOLERANCE);
        // Unity: P R P with P swapping y and z.
        let p = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0);
        let u = OutputFrame::Unity.quaternion(&q);
        let u_m = *UnitQuaternion::from_quaternion(Quaternion::new(u[0], u[1], u[2], u[3])).to_rotation_matrix().matrix();
        assert!((u_m - p * r * p).norm() < TOLERANCE);
        // Looking north and level is the identity in every convention.
        for frame in [OutputFrame::Enu, OutputFrame::OpenXr, OutputFrame::Unity] {
            let q = frame.quaternion(&UnitQuaternion::identity());
            assert!((q[0] - 1.0).abs() < TOLERANCE && q[1..].iter().all(|v| v.abs() < TOLERANCE));
        }
    }

    #[test]
    fn mount_is_removed_from_the_sensor_orientation() {
        let mount = parse_mount("0.7071067811865476,0,0,0.7071067811865476").unwrap();
        let world_from_sensor = mount;
        assert!(world_from_head(&world_from_sensor, &mount).angle() < TOLERANCE);
        assert!(parse_mount("1,2").is_err() && parse_mount("0,0,0,0").is_err());
    }
}
