//! Planned point-to-point head moves (the neck rotation without tremor).
//!
//! Model: the neck pose `torso_from_head` holds still, then turns along the geodesic
//! (fixed axis `u`, in the start pose's frame) to a random target pose, following a
//! [`MoveProfile`]: `R(t) = R_start ⊗ Rot(u, d(t − t_start))`, so the body rate is
//! `ω = d'·u` and the acceleration `α = d''·u` exactly, with `|ω| ≤ v` and `|α| ≤ a`.
//!
//! Each move draws a peak rate `v` uniformly in `[v_min, v_max]` and a target whose yaw,
//! pitch and roll are uniform within the limits, keeping the whole path inside them (checked
//! at 48 points) and the angle between 10° (configurable) and 170°. Reaching `v` within the
//! acceleration bound `a_max` needs an angle of at least `π v² / (2 a_max)`; of 32 candidate
//! targets the first long enough is taken, else the longest, and `v` is then lowered to
//! what its angle allows. The acceleration is drawn in `[max(π v²/(2θ), 0.4 a_max), a_max]`.
//! After a move of duration `T` comes a pause of `T · p/(1 − p) · U(0.5, 1.5)` for pause
//! fraction `p`. A move that would overlap a break of the [`Activity`] waits (a hold)
//! until the break and its fades are over.

use crate::activity::Activity;
use crate::kinematics::Kinematics;
use crate::neck_angles::NeckAngles;
use crate::profile::MoveProfile;
use crate::rng::Rng;
use core::f64::consts::PI;
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Candidate targets tried per move.
const CANDIDATES: usize = 32;
/// Points at which a candidate path is checked against the limits.
const PATH_CHECKS: usize = 48;
/// Largest rotation of one move, rad (keeps the geodesic well defined).
const MAX_MOVE_RAD: f64 = 170.0 * PI / 180.0;
/// Lowest peak rate of a move, rad/s (keeps the profile finite).
const MIN_PEAK_RATE: f64 = 1e-6;
/// Hold inserted when no candidate target fits, s.
const FALLBACK_HOLD_S: f64 = 0.5;

/// One planned head move (neck relative to torso, before tremor and lean).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadMove {
    /// Start time, s.
    pub start_s: f64,
    /// Duration, s.
    pub duration_s: f64,
    /// Rotation angle of the move, rad.
    pub angle_rad: f64,
    /// Peak rate of the move, rad/s.
    pub peak_rate: f64,
    /// Peak angular acceleration of the move, rad/s².
    pub peak_angular_acceleration: f64,
    /// Neck pose `torso_from_head` at the start.
    pub from: UnitQuaternion<f64>,
    /// Neck pose `torso_from_head` at the end.
    pub to: UnitQuaternion<f64>,
}

/// What the planner may use: rates in rad/s, accelerations in rad/s², angles in rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MoveBudget {
    /// Lowest planned peak rate.
    pub peak_rate_min: f64,
    /// Highest planned peak rate.
    pub peak_rate_max: f64,
    /// Highest planned acceleration.
    pub acceleration_max: f64,
    /// Limits of the neck angles along the whole path (absolute values).
    pub limits: NeckAngles,
    /// Smallest move angle.
    pub min_move: f64,
    /// Fraction of time spent pausing, `[0, 0.95]`.
    pub pause_fraction: f64,
}

/// A hold (no profile) or a move starting at `start_s` from `start_pose`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    start_s: f64,
    start_pose: UnitQuaternion<f64>,
    axis: Unit<Vector3<f64>>,
    profile: Option<MoveProfile>,
}

/// The planned sequence of holds and moves.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HeadMoves {
    segments: Vec<Segment>,
    moves: Vec<HeadMove>,
}

impl HeadMoves {
    /// Plans moves from `first_move_s` until `end_s` (the neck is at identity before),
    /// outside the breaks of `activity`.
    pub fn plan(budget: &MoveBudget, activity: &Activity, first_move_s: f64, end_s: f64, rng: &mut Rng) -> Self {
        let mut pose = UnitQuaternion::identity();
        let hold = |start_s: f64, pose: UnitQuaternion<f64>| Segment {
            start_s,
            start_pose: pose,
            axis: Vector3::z_axis(),
            profile: None,
        };
        let mut segments = vec![hold(0.0, pose)];
        let mut moves = Vec::new();
        let mut t = first_move_s;
        let usable = budget.peak_rate_max > 0.0 && budget.acceleration_max > 0.0;
        while usable && t < end_s {
            let peak_rate = rng.uniform_in(budget.peak_rate_min, budget.peak_rate_max).max(MIN_PEAK_RATE);
            let needed_angle = PI * peak_rate * peak_rate / (2.0 * budget.acceleration_max);
            let Some(relative) = choose_target(budget, &pose, needed_angle, rng) else {
                segments.push(hold(t, pose));
                t += FALLBACK_HOLD_S;
                continue;
            };
            let Some((axis, angle)) = relative.axis_angle() else {
                segments.push(hold(t, pose));
                t += FALLBACK_HOLD_S;
                continue;
            };
            let peak_rate = if angle >= needed_angle {
                peak_rate
            } else {
                (2.0 * budget.acceleration_max * angle / PI).sqrt()
            };
            let lowest = (PI * peak_rate * peak_rate / (2.0 * angle))
                .max(0.4 * budget.acceleration_max)
                .min(budget.acceleration_max);
            let acceleration = rng.uniform_in(lowest, budget.acceleration_max);
            let profile = MoveProfile::new(angle, peak_rate, acceleration);
            let start_s = activity.next_free_s(t, profile.duration_s());
            if start_s > t {
                segments.push(hold(t, pose));
                t = start_s;
            }
            let end_pose = pose * UnitQuaternion::from_axis_angle(&axis, profile.distance());
            segments.push(Segment { start_s: t, start_pose: pose, axis, profile: Some(profile) });
            moves.push(HeadMove {
                start_s: t,
                duration_s: profile.duration_s(),
                angle_rad: profile.distance(),
                peak_rate: profile.peak_rate,
                peak_angular_acceleration: profile.peak_acceleration(),
                from: pose,
                to: end_pose,
            });
            pose = end_pose;
            t += profile.duration_s();
            let pause_fraction = budget.pause_fraction.clamp(0.0, 0.95);
            let pause_s = profile.duration_s() * pause_fraction / (1.0 - pause_fraction)
                * rng.uniform_in(0.5, 1.5);
            if pause_s > 0.0 {
                segments.push(hold(t, pose));
                t += pause_s;
            }
        }
        Self { segments, moves }
    }

    /// The planned moves, in time order.
    pub fn moves(&self) -> &[HeadMove] {
        &self.moves
    }

    /// Neck pose `torso_from_head` with its body rates at `t_s`.
    pub fn at(&self, t_s: f64) -> Kinematics {
        let index = self.segments.partition_point(|segment| segment.start_s <= t_s).saturating_sub(1);
        let segment = &self.segments[index];
        match &segment.profile {
            None => Kinematics::fixed(segment.start_pose),
            Some(profile) => {
                let progress = profile.at(t_s - segment.start_s);
                Kinematics::fixed(segment.start_pose).then(&Kinematics::about_axis(
                    &segment.axis,
                    progress.value,
                    progress.rate,
                    progress.acceleration,
                ))
            }
        }
    }
}

/// A random target pose reachable from `pose` within the limits, as `pose⁻¹ ⊗ target`.
fn choose_target(
    budget: &MoveBudget,
    pose: &UnitQuaternion<f64>,
    needed_angle: f64,
    rng: &mut Rng,
) -> Option<UnitQuaternion<f64>> {
    let limits = &budget.limits;
    let mut best: Option<(f64, UnitQuaternion<f64>)> = None;
    for _ in 0..CANDIDATES {
        let target = NeckAngles {
            yaw: rng.symmetric(limits.yaw),
            pitch: rng.symmetric(limits.pitch),
            roll: rng.symmetric(limits.roll),
        }
        .to_rotation();
        let relative = pose.inverse() * target;
        let angle = relative.angle();
        if angle < budget.min_move || angle > MAX_MOVE_RAD || !path_within_limits(pose, &relative, limits) {
            continue;
        }
        if best.is_none_or(|(best_angle, _)| angle > best_angle) {
            best = Some((angle, relative));
        }
        if angle >= needed_angle {
            break;
        }
    }
    best.map(|(_, relative)| relative)
}

/// True when the geodesic from `pose` by `relative` keeps yaw, pitch and roll in `limits`.
fn path_within_limits(pose: &UnitQuaternion<f64>, relative: &UnitQuaternion<f64>, limits: &NeckAngles) -> bool {
    let scaled_axis = relative.scaled_axis();
    (1..=PATH_CHECKS).all(|k| {
        let along = pose * UnitQuaternion::from_scaled_axis(scaled_axis * (k as f64 / PATH_CHECKS as f64));
        let angles = NeckAngles::from_rotation(&along);
        angles.yaw.abs() <= limits.yaw && angles.pitch.abs() <= limits.pitch && angles.roll.abs() <= limits.roll
    })
}
