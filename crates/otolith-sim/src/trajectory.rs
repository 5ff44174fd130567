//! The true motion of the seated user: torso lean, head moves, tremor, eye position.
//!
//! Model (angles rad, rates rad/s, accelerations rad/s², time s):
//!
//! * torso `world_from_torso = Rz(heading) ⊗ Rx(−λ_f(t)) ⊗ Ry(λ_s(t))`: forward lean `λ_f`
//!   and sideways lean `λ_s`, each one sinusoid of period `P · U(0.7, 1.3)` and random phase;
//! * neck `torso_from_head = M(t) ⊗ Rz(τ_z(t)) ⊗ Rx(τ_x(t)) ⊗ Ry(τ_y(t))`: the planned moves
//!   `M` ([`crate::head_moves`]) and a tremor of three sinusoids per axis in the tremor band;
//! * head `world_from_sensor = world_from_torso ⊗ torso_from_head`;
//! * the eyes' midpoint (and the IMU) from the two-link body ([`crate::body`]), carried by
//!   the body's [`Translation`] when the config has one;
//! * optionally a [`Vibration`] of the whole rigid body (rotation after the head's, and a
//!   displacement).
//!
//! Lean, tremor, translation and vibration are multiplied by the [`Activity`] gate: a
//! smoother-step envelope that fades them in after the initial rest (and out and back in
//! around breaks, during which no move is planned either); moves start once it is complete. All rates and accelerations come from
//! [`Kinematics`] composition, so they are exact derivatives of the orientation.
//!
//! Bounds: moves only run after the fade-in, so they share the rate and acceleration
//! bounds with the steady lean (`W_l`, `A_l`) and tremor (`W_τ`, `A_τ`) only. Each group's
//! bounds come from its sinusoids (orthogonal axes, so the norm of the per-axis bounds plus
//! a small-angle correction, see `GroupBounds`). With `W = W_l + W_τ`, moves are planned with
//! peak rate `v ≤ v_max − W` and acceleration `≤ a_max − A_l − A_τ − W_l W_τ − v W`, which
//! keeps the total `|ω| ≤ v_max` and `|α| ≤ a_max` by the chain bound of
//! [`crate::kinematics`]. During the fade-in (no moves) the envelope's derivatives add to
//! lean and tremor; [`MotionConfig::validate`] keeps that well inside the bounds. The neck
//! limits are shrunk by twice the tremor's total angle plus 0.25° so that tremor and the
//! discrete path check cannot push the neck angles past them.

use crate::activity::Activity;
use crate::body::{PointMotion, TwoLinkBody};
use crate::head_moves::{HeadMove, HeadMoves, MoveBudget};
use crate::kinematics::Kinematics;
use crate::motion_config::MotionConfig;
use crate::neck_angles::NeckAngles;
use crate::oscillation::Oscillation;
use crate::profile::{Derivatives, Envelope};
use crate::rng::Rng;
use crate::translation::Translation;
use crate::vibration::Vibration;
use nalgebra::{Unit, UnitQuaternion, Vector3};

/// Sinusoids per tremor axis.
const TREMOR_COMPONENTS: usize = 3;
/// Slack on the neck limits for the discrete path check, rad.
const PATH_SLACK_RAD: f64 = 0.25 * core::f64::consts::PI / 180.0;

/// Torso, head and eye-point motion at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// `world_from_torso` with its body rates.
    pub torso: Kinematics,
    /// `world_from_sensor` with its body (sensor-frame) rates.
    pub head: Kinematics,
    /// The eyes' midpoint (IMU position) relative to its neutral position, world frame.
    pub eye: PointMotion,
}

/// The planned motion of one session.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    heading: UnitQuaternion<f64>,
    lean_forward: Oscillation,
    lean_side: Oscillation,
    tremor: [Oscillation; 3],
    activity: Activity,
    moves: HeadMoves,
    body: TwoLinkBody,
    translation: Option<Translation>,
    vibration: Option<Vibration>,
}

impl Trajectory {
    /// Plans a session of `duration_s` seconds from `config`, drawing from `rng`.
    pub fn plan(config: &MotionConfig, duration_s: f64, rng: &mut Rng) -> Self {
        let envelope = Envelope { start_s: config.initial_rest_s, fade_s: config.fade_in_s };
        let lean_low_hz = 1.0 / (1.3 * config.lean_period_s);
        let lean_high_hz = 1.0 / (0.7 * config.lean_period_s);
        let lean_forward =
            Oscillation::random(rng, config.lean_forward_amplitude_deg.to_radians(), 1, lean_low_hz, lean_high_hz);
        let lean_side =
            Oscillation::random(rng, config.lean_side_amplitude_deg.to_radians(), 1, lean_low_hz, lean_high_hz);
        let tremor_amplitude = config.tremor_amplitude_deg.to_radians();
        let mut tremor_axis = || {
            Oscillation::random(rng, tremor_amplitude, TREMOR_COMPONENTS, config.tremor_min_hz, config.tremor_max_hz)
        };
        let tremor = [tremor_axis(), tremor_axis(), tremor_axis()];

        let lean = GroupBounds::of(&[&lean_forward, &lean_side]);
        let tremor_bounds = GroupBounds::of(&[&tremor[0], &tremor[1], &tremor[2]]);
        let other_rate = lean.rate + tremor_bounds.rate;
        let peak_rate_max = (config.peak_rate_max_dps.to_radians() - other_rate).max(0.0);
        let acceleration_max = (config.max_angular_accel_dps2.to_radians()
            - lean.acceleration
            - tremor_bounds.acceleration
            - lean.rate * tremor_bounds.rate
            - peak_rate_max * other_rate)
            .max(0.0);
        let margin = 2.0 * tremor_bounds.angle + PATH_SLACK_RAD;
        let budget = MoveBudget {
            peak_rate_min: config.peak_rate_min_dps.to_radians().min(peak_rate_max),
            peak_rate_max,
            acceleration_max,
            limits: NeckAngles {
                yaw: (config.max_yaw_deg.to_radians() - margin).max(0.0),
                pitch: (config.max_pitch_deg.to_radians() - margin).max(0.0),
                roll: (config.max_roll_deg.to_radians() - margin).max(0.0),
            },
            min_move: config.min_move_deg.to_radians(),
            pause_fraction: config.pause_fraction,
        };
        let first_move_s = config.initial_rest_s + config.fade_in_s;
        let activity = Activity::new(envelope, first_move_s, config.break_every_s, config.break_s);
        let moves = HeadMoves::plan(&budget, &activity, first_move_s, duration_s, rng);
        // Drawn after the moves, and only when present: the other presets' plans stay as they were.
        let translation = (config.translation_amplitude_m > 0.0).then(|| {
            Translation::random(rng, config.translation_amplitude_m, config.translation_min_hz, config.translation_max_hz)
        });
        let vibration = (config.vibration_accel_m_s2 > 0.0 || config.vibration_rotation_deg > 0.0).then(|| {
            Vibration::random(rng, config.vibration_accel_m_s2, config.vibration_hz, config.vibration_rotation_deg.to_radians())
        });
        Self {
            heading: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), config.torso_heading_deg.to_radians()),
            lean_forward,
            lean_side,
            tremor,
            activity,
            moves,
            body: TwoLinkBody::new(config.torso_length_m, config.neck_to_eye_forward_m, config.neck_to_eye_up_m),
            translation,
            vibration,
        }
    }

    /// The planned head moves.
    pub fn moves(&self) -> &[HeadMove] {
        self.moves.moves()
    }

    /// The motion at `t_s`.
    pub fn at(&self, t_s: f64) -> BodyState {
        let axis_motion = |axis: &Unit<Vector3<f64>>, angle: Derivatives| {
            Kinematics::about_axis(axis, angle.value, angle.rate, angle.acceleration)
        };
        let gate = self.activity.at(t_s);
        let fade = |oscillation: &Oscillation| oscillation.gated_at(&gate, t_s);
        let torso = Kinematics::fixed(self.heading)
            .then(&axis_motion(&Vector3::x_axis(), fade(&self.lean_forward).negated()))
            .then(&axis_motion(&Vector3::y_axis(), fade(&self.lean_side)));
        let neck = self
            .moves
            .at(t_s)
            .then(&axis_motion(&Vector3::z_axis(), fade(&self.tremor[0])))
            .then(&axis_motion(&Vector3::x_axis(), fade(&self.tremor[1])))
            .then(&axis_motion(&Vector3::y_axis(), fade(&self.tremor[2])));
        let mut head = torso.then(&neck);
        if let Some(vibration) = &self.vibration {
            head = head.then(&vibration.rotation(&self.activity, t_s));
        }
        let mut eye = self.body.eye_point(&torso, &head);
        let carried = [
            self.translation.as_ref().map(|translation| translation.at(&self.activity, t_s)),
            self.vibration.as_ref().map(|vibration| vibration.displacement(&self.activity, t_s)),
        ];
        for motion in carried.into_iter().flatten() {
            eye.position += motion.position;
            eye.velocity += motion.velocity;
            eye.acceleration += motion.acceleration;
        }
        BodyState { torso, head, eye }
    }
}

/// Bounds of a group of rotations about the orthogonal axes z, x, y (in chain order) with
/// sinusoidal angles, once the fade-in is over: rate `W` (rad/s), acceleration `A`
/// (rad/s²) and total angle `ε` (rad).
///
/// Each element's rate reaches the group's body frame through the later elements, which
/// rotate it by at most `ε`; so `|Σ Rᵢᵀ ωᵢ| ≤ √(Σ ωᵢ²) + ε Σ ωᵢ` (orthogonal axes), and the
/// same for accelerations plus the chain's coupling `Σ_{i<j} ωᵢ ωⱼ`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GroupBounds {
    angle: f64,
    rate: f64,
    acceleration: f64,
}

impl GroupBounds {
    fn of(group: &[&Oscillation]) -> Self {
        let bounds: Vec<Derivatives> = group.iter().map(|oscillation| oscillation.bounds()).collect();
        let angle: f64 = bounds.iter().map(|b| b.value).sum();
        let rate_sum: f64 = bounds.iter().map(|b| b.rate).sum();
        let rate_norm = bounds.iter().map(|b| b.rate * b.rate).sum::<f64>().sqrt();
        let acceleration_sum: f64 = bounds.iter().map(|b| b.acceleration).sum();
        let acceleration_norm = bounds.iter().map(|b| b.acceleration * b.acceleration).sum::<f64>().sqrt();
        let coupling = 0.5 * (rate_sum * rate_sum - bounds.iter().map(|b| b.rate * b.rate).sum::<f64>());
        Self {
            angle,
            rate: rate_norm + angle * rate_sum,
            acceleration: acceleration_norm + angle * acceleration_sum + coupling,
        }
    }
}
