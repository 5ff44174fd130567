//! Head position from one IMU and kinematic constraints (paper sec. VIII, eq. 13–16).
//!
//! The point tracked is the midpoint between the eyes (the paper's retinal centre frame,
//! RCF). Its position `p` (m, world frame ENU, z up) is reported **relative to the neutral
//! pose**: torso upright and head orientation the identity (level, looking along world
//! +y). The sensor frame is assumed aligned with the head: x right, y forward, z up of the
//! upright head, so that a `world_from_sensor` orientation `q` is the head's orientation.
//! The paper writes a y-up world; its up vectors `(0, ℓ, 0)` are our `(0, 0, ℓ)`.
//!
//! ## Symbols (SI units)
//! * `q` — head orientation `world_from_sensor` (the tracker's estimate);
//! * `ω` — head angular velocity, world frame, rad/s;
//! * `ã` — accelerometer reading, sensor frame, m/s² (specific force, `+g` up at rest);
//! * `n = (0, neck_forward_m, neck_vertical_m)` — base of the neck to the eyes' midpoint,
//!   head frame, m; `r = q n q*` the head link in the world;
//! * `ℓt = torso_length_m` — hip pivot to the base of the neck, m; `q₁` the torso
//!   orientation, `r₁ = q₁ (0, 0, ℓt) q₁*` the torso link in the world;
//! * `ã_l = q ã q* − g ẑ` — linear acceleration in the world, m/s² (`g = gravity_mps2`);
//! * `v̂` — estimated velocity of the eyes' midpoint, world, m/s; `ω̂₁` — torso angular
//!   velocity, world, rad/s.
//!
//! ## Methods ([`PositionMethod`])
//! * **Neck** (eq. 13, with a forward part): the head rotates about the base of the neck,
//!   `p = q n q* − n`. Needs only the orientation; it is bounded by construction
//!   (`|p| ≤ 2|n|`) and cannot follow the torso.
//! * **Integrate** (the baseline the paper compares against, Fig. 11): `v̂ ← v̂ + ã_l Δt`,
//!   `p ← p + v̂ Δt + ½ ã_l Δt²`, starting from the neck-model position of the first
//!   sample. No decay and no clamping: an accelerometer offset of `o` m/s² grows into
//!   `½ o t²` of error (≈ 880 m after 60 s for 50 mg). A missing accelerometer sample holds
//!   the velocity.
//! * **Torso** (eq. 14–16): a seated two-link body, `p = r₁ + r − (ℓt ẑ + n)` (eq. 14).
//!   Each sample `v̂` is integrated from `ã_l` and then projected onto the velocities the
//!   two links can produce, `v̂ = ω̂₁ × r₁ + ω × r` (eq. 15). With `b = v̂ − ω × r` this is
//!   `A ω̂₁ = b`, `A = −[r₁]×`, singular (rotation about `r₁` itself moves nothing). The
//!   least-norm solution on the span of `A` is `ω̂₁ = r₁ × b / |r₁|²`, the component
//!   perpendicular to `r₁`, with `A ω̂₁ = b_A = b − (b·r̂₁) r̂₁`, and the velocity is reset to
//!   `v̂ = b_A + ω × r` (eq. 16). The torso then turns by `ω̂₁ Δt`.
//!
//! The paper notes that the kinematic method only stays useful for a few seconds; to keep
//! its error bounded over minutes this implementation adds, each documented in
//! [`PositionParams`]:
//! * decay of the torso velocity, `ω̂₁ ← ω̂₁ e^{−Δt/τ_v}` (the head-rotation part `ω × r`
//!   is measured by the gyro and is never decayed);
//! * a return of the torso toward upright with time constant `τ_r` (a correction, not part
//!   of `v̂`);
//! * a lean limit: the torso never leans more than `max_torso_lean_rad` from vertical; at
//!   the limit the outward part of its velocity is removed;
//! * learned accelerometer errors: what the torso would have to do, `ã_l − d(ω × r)/dt`,
//!   is read as error and split by two low-pass filters sharing one residual into a
//!   sensor-frame offset `ô` (time constant `τ_o`, rotates with the head) and a world-frame
//!   bias `β` (`τ_β`, e.g. a tilt error); `ã_l − q ô q* − β` is integrated. Accelerometer
//!   offsets and tilt errors of a few tens of mg are otherwise read as a push of the torso;
//! * the part of `b` along `r₁`, which eq. 16 discards at once, decays with the rest of the
//!   torso velocity (`τ_v`): the hard projection loses the velocity's radial part relative
//!   to the *estimated* torso, and when that is off by `ε` the centripetal acceleration of a
//!   torso turning at `ω₁` pushes the error further at the rate `|ω₁|`. With ideal sensors
//!   and no decay the model is then exact; with the default short `τ_v` it measures the same
//!   as eq. 16 (within 0.1 mm at 60 s, seeds 1–10), with longer time constants better
//!   (τ_v = 3 s, τ_r = 10 s, τ_β = 10 s, τ_o = 100 s, 10° leans of period 4 s, seeds 1–5:
//!   mean RMS error 0.286 → 0.272 m with the tracker's orientation, 0.077 → 0.041 m with
//!   the true orientation and ideal sensors).
//!
//! ## What to expect (otolith-sim, DK1-class IMU, `otolith bench position`)
//! With accelerometer offsets up to ±50 mg, double integration is off by 60–720 m after a
//! minute while the kinematic model stays within 0.2 m (the paper: > 500 m and < 1.1 m).
//! The accelerometer's information about a seated torso is below these errors, so the
//! default time constants are short: the kinematic model then follows only quick leans
//! (about a third of a 10° lean made in 0.5 s) and is as accurate as the neck model over a
//! session. With better accelerometers, longer time constants let it follow slower leans.
//!
//! The torso's rotation about its own axis (yaw) is unobservable and irrelevant to `p`: the
//! torso is kept as the direction `r̂₁` only, and [`PositionEstimator::torso_orientation`]
//! reports the yaw-free `q₁` (the shortest rotation from `ẑ` to `r̂₁`).
//!
//! ## Robustness
//! `update` never fails and never returns NaN: a non-finite or missing accelerometer
//! reading is not integrated, a non-finite rate is read as zero, `Δt ≤ 0` (first sample,
//! gap) integrates nothing, and a state that stops being finite is reset. Nothing is
//! allocated.

use crate::error::require_positive;
use crate::frames::UP;
use crate::gyro_integration;
use crate::serde_forms::{named_serde, Named};
use crate::{math, Error, STANDARD_GRAVITY};
use nalgebra::{UnitQuaternion, Vector3};

/// How head position is estimated (paper sec. VIII).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PositionMethod {
    /// Neck model, eq. 13: the eyes rotate about the base of the neck.
    Neck,
    /// Seated torso–head two-link model, eq. 14–16, with decay and limits.
    Torso,
    /// Double integration of the gravity-free acceleration (the failing baseline).
    Integrate,
}

impl PositionMethod {
    /// All methods, in the order neck, torso, integrate.
    pub const ALL: [PositionMethod; 3] = [PositionMethod::Neck, PositionMethod::Torso, PositionMethod::Integrate];

    /// The lower-case name: `"neck"`, `"torso"` or `"integrate"`.
    pub fn name(self) -> &'static str {
        match self {
            PositionMethod::Neck => "neck",
            PositionMethod::Torso => "torso",
            PositionMethod::Integrate => "integrate",
        }
    }

    /// The method named `name` (as returned by [`PositionMethod::name`]); an error naming
    /// the field `position` otherwise.
    pub fn from_name(name: &str) -> Result<Self, Error> {
        <Self as Named>::from_name(name)
            .ok_or(Error::InvalidParameter { field: "position", reason: "must be neck, torso or integrate" })
    }
}

impl Named for PositionMethod {
    const WHAT: &'static str = "position model";
    const ALL: &'static [Self] = &Self::ALL;
    fn name(self) -> &'static str {
        self.name()
    }
}

named_serde!(PositionMethod);

/// Geometry and limits of the position models. Lengths in m, angles in rad, times in s.
///
/// The geometry defaults are those of an adult and match the simulator's defaults
/// (`otolith_sim::MotionConfig`: torso 0.6 m, eyes 0.12 m above and 0.08 m ahead of the
/// neck base). Only the Torso method uses the fields after `torso_length_m`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PositionParams {
    /// Height of the eyes' midpoint above the base of the neck in the upright head, m
    /// (the paper's `ℓn`). Finite and > 0. Default 0.12.
    pub neck_vertical_m: f64,
    /// Forward offset of the eyes' midpoint from the base of the neck in the upright head,
    /// m. Finite and ≥ 0. Default 0.08.
    pub neck_forward_m: f64,
    /// Torso length `ℓt`, from the hip pivot to the base of the neck, m. Finite and > 0.
    /// Default 0.6.
    pub torso_length_m: f64,
    /// Largest lean of the torso from vertical, rad, in (0, π/2]. Default 0.5236 (30°).
    pub max_torso_lean_rad: f64,
    /// Time constant `τ_v` of the decay of the torso's velocity (its rate, and the radial
    /// part eq. 16 would discard), s; > 0, `INFINITY` for no decay. Default 0.3.
    pub velocity_decay_time_constant_s: f64,
    /// Time constant `τ_r` of the torso's return toward upright, s; > 0, `INFINITY` for no
    /// return. Default 1.0.
    pub torso_return_time_constant_s: f64,
    /// Time constant `τ_β` of the learned world-frame acceleration bias `β`, s (positive;
    /// `INFINITY` for no bias learning). Default 1.0.
    pub accel_bias_time_constant_s: f64,
    /// Time constant `τ_o` of the learned sensor-frame accelerometer offset `ô`, s
    /// (positive; `INFINITY` for no offset learning). Default 10.0.
    pub accel_offset_time_constant_s: f64,
    /// Gravity subtracted from the rotated accelerometer reading, m/s². Finite and > 0.
    /// Default 9.80665.
    pub gravity_mps2: f64,
}

impl Default for PositionParams {
    fn default() -> Self {
        Self {
            neck_vertical_m: 0.12,
            neck_forward_m: 0.08,
            torso_length_m: 0.6,
            max_torso_lean_rad: 30.0 * (core::f64::consts::PI / 180.0),
            velocity_decay_time_constant_s: 0.3,
            torso_return_time_constant_s: 1.0,
            accel_bias_time_constant_s: 1.0,
            accel_offset_time_constant_s: 10.0,
            gravity_mps2: STANDARD_GRAVITY,
        }
    }
}

/// Checks that a time constant is > 0 (infinity allowed: "off").
fn require_time_constant(field: &'static str, value: f64) -> Result<(), Error> {
    if value > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter { field, reason: "must be > 0 (INFINITY to disable)" })
    }
}

impl PositionParams {
    /// Checks every field; the error names the first bad one (`position_model.<field>`).
    pub fn validate(&self) -> Result<(), Error> {
        require_positive("position_model.neck_vertical_m", self.neck_vertical_m)?;
        if !(self.neck_forward_m.is_finite() && self.neck_forward_m >= 0.0) {
            return Err(Error::InvalidParameter {
                field: "position_model.neck_forward_m",
                reason: "must be finite and >= 0",
            });
        }
        require_positive("position_model.torso_length_m", self.torso_length_m)?;
        let lean = self.max_torso_lean_rad;
        if !(lean > 0.0 && lean <= core::f64::consts::FRAC_PI_2) {
            return Err(Error::InvalidParameter {
                field: "position_model.max_torso_lean_rad",
                reason: "must be in (0, pi/2]",
            });
        }
        require_time_constant("position_model.velocity_decay_time_constant_s", self.velocity_decay_time_constant_s)?;
        require_time_constant("position_model.torso_return_time_constant_s", self.torso_return_time_constant_s)?;
        require_time_constant("position_model.accel_bias_time_constant_s", self.accel_bias_time_constant_s)?;
        require_time_constant("position_model.accel_offset_time_constant_s", self.accel_offset_time_constant_s)?;
        require_positive("position_model.gravity_mps2", self.gravity_mps2)
    }

    /// The neck vector `n = (0, neck_forward_m, neck_vertical_m)`: base of the neck to the
    /// eyes' midpoint in the head (sensor) frame, m.
    pub fn neck_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, self.neck_forward_m, self.neck_vertical_m)
    }

    /// The torso vector `(0, 0, ℓt)`: hip pivot to the base of the neck in the torso frame, m.
    pub fn torso_vector(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, self.torso_length_m)
    }
}

/// Eq. 13 relative to the neutral pose: `q n q* − n`, m, world frame.
pub fn neck_position(world_from_sensor: &UnitQuaternion<f64>, neck_vector: &Vector3<f64>) -> Vector3<f64> {
    world_from_sensor * neck_vector - neck_vector
}

/// Eq. 15–16: the torso angular velocity that best explains the residual velocity `b`
/// (m/s) of the torso link `r1` (m), both world frame.
///
/// Solves `A ω₁ = b`, `A = −[r₁]×`, on the span of `A`: returns `(ω₁, b_A)` with the
/// least-norm solution `ω₁ = r₁ × b / |r₁|²` (rad/s, perpendicular to `r₁`) and
/// `b_A = ω₁ × r₁ = b − (b·r̂₁) r̂₁`, the projection of `b` on the span (m/s). A zero `r₁`
/// gives zeros.
pub fn torso_rate_least_norm(r1: &Vector3<f64>, b: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let length_squared = r1.norm_squared();
    if length_squared.is_nan() || length_squared <= 0.0 {
        return (Vector3::zeros(), Vector3::zeros());
    }
    let rate = r1.cross(b) / length_squared;
    (rate, rate.cross(r1))
}

/// Per-sample gains `1 − e^{−Δt/τ}` for the last Δt, cached so that a constant rate costs
/// no `exp` per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gains {
    dt_s: f64,
    /// Velocity decay factor `e^{−Δt/τ_v}` (multiplies the torso rate).
    velocity_keep: f64,
    /// Return gain `1 − e^{−Δt/τ_r}` (fraction of the lean removed).
    torso_return: f64,
    /// Bias learning gain `1 − e^{−Δt/τ_β}`.
    bias: f64,
    /// Offset learning gain `1 − e^{−Δt/τ_o}`.
    offset: f64,
}

impl Gains {
    fn new(params: &PositionParams, dt_s: f64) -> Self {
        Self {
            dt_s,
            velocity_keep: 1.0 - math::gain_from_time_constant(dt_s, params.velocity_decay_time_constant_s),
            torso_return: math::gain_from_time_constant(dt_s, params.torso_return_time_constant_s),
            bias: math::gain_from_time_constant(dt_s, params.accel_bias_time_constant_s),
            offset: math::gain_from_time_constant(dt_s, params.accel_offset_time_constant_s),
        }
    }
}

/// The head-position estimator: one of the [`PositionMethod`]s and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionEstimator {
    method: PositionMethod,
    params: PositionParams,
    /// Current estimate, m, world, relative to the neutral pose.
    position: Vector3<f64>,
    /// Integrate: the integrated velocity; Torso: `v̂` after the projection (eq. 16). m/s.
    velocity: Vector3<f64>,
    /// Unit torso direction `r̂₁`, world.
    torso_direction: Vector3<f64>,
    /// Torso angular velocity `ω̂₁` of the last sample, world, rad/s (after decay).
    torso_rate: Vector3<f64>,
    /// Learned world-frame acceleration bias `β`, m/s².
    accel_bias: Vector3<f64>,
    /// Learned sensor-frame accelerometer offset `ô`, m/s².
    accel_offset: Vector3<f64>,
    /// Head-link velocity `ω × r` of the previous sample, m/s (for `d(ω × r)/dt`).
    previous_head_velocity: Option<Vector3<f64>>,
    /// Whether a first sample has set the starting state.
    started: bool,
    gains: Gains,
}

impl PositionEstimator {
    /// An estimator using `method` with validated `params`.
    pub fn new(method: PositionMethod, params: PositionParams) -> Result<Self, Error> {
        params.validate()?;
        Ok(Self {
            method,
            params,
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            torso_direction: UP,
            torso_rate: Vector3::zeros(),
            accel_bias: Vector3::zeros(),
            accel_offset: Vector3::zeros(),
            previous_head_velocity: None,
            started: false,
            gains: Gains::new(&params, 0.0),
        })
    }

    /// The method in use.
    pub fn method(&self) -> PositionMethod {
        self.method
    }

    /// The parameters.
    pub fn params(&self) -> &PositionParams {
        &self.params
    }

    /// Processes one sample and returns the new position (as [`PositionEstimator::position`]).
    ///
    /// * `world_from_sensor` — the current head orientation estimate `q`;
    /// * `angular_velocity_world` — calibrated head angular velocity `ω`, world, rad/s;
    /// * `accel` — accelerometer reading, sensor frame, m/s² (specific force), or `None`
    ///   when unusable (NaN, saturated, zero);
    /// * `dt_s` — time since the previous sample, s; 0 (first sample, after a gap) or
    ///   non-finite integrates nothing.
    pub fn update(
        &mut self,
        world_from_sensor: &UnitQuaternion<f64>,
        angular_velocity_world: &Vector3<f64>,
        accel: Option<&Vector3<f64>>,
        dt_s: f64,
    ) -> Vector3<f64> {
        let q = world_from_sensor;
        if !q.coords.iter().all(|v| v.is_finite()) {
            return self.position;
        }
        let rate = if finite3(angular_velocity_world) { *angular_velocity_world } else { Vector3::zeros() };
        let accel = accel.filter(|a| finite3(a));
        let dt = if dt_s.is_finite() && dt_s > 0.0 { dt_s } else { 0.0 };
        if dt > 0.0 && dt != self.gains.dt_s {
            self.gains = Gains::new(&self.params, dt);
        }
        let neck = self.params.neck_vector();
        match self.method {
            PositionMethod::Neck => self.position = neck_position(q, &neck),
            PositionMethod::Integrate => self.integrate(q, accel, dt),
            PositionMethod::Torso => self.torso(q, &rate, accel, dt),
        }
        let finite = finite3(&self.position)
            && finite3(&self.velocity)
            && finite3(&self.accel_bias)
            && finite3(&self.accel_offset);
        if !finite {
            self.reset();
            self.position = neck_position(q, &neck);
        }
        self.position
    }

    /// Double integration of `ã_l` (no decay, no clamping).
    fn integrate(&mut self, q: &UnitQuaternion<f64>, accel: Option<&Vector3<f64>>, dt: f64) {
        if !self.started {
            self.position = neck_position(q, &self.params.neck_vector());
            self.velocity = Vector3::zeros();
            self.started = true;
            return;
        }
        if dt <= 0.0 {
            return;
        }
        match accel {
            Some(a) => {
                let linear = self.linear_acceleration(q, a);
                self.position += self.velocity * dt + linear * (0.5 * dt * dt);
                self.velocity += linear * dt;
            }
            None => self.position += self.velocity * dt,
        }
    }

    /// The seated two-link model, eq. 14–16, with decay, return, lean limit and bias.
    fn torso(&mut self, q: &UnitQuaternion<f64>, rate: &Vector3<f64>, accel: Option<&Vector3<f64>>, dt: f64) {
        let neck = self.params.neck_vector();
        let length = self.params.torso_length_m;
        let head_link = q * neck;
        let head_velocity = rate.cross(&head_link);
        if !self.started || dt <= 0.0 {
            // Start (or restart after a gap): keep the torso, take the head velocity as is.
            self.started = true;
            self.velocity = self.torso_rate.cross(&(self.torso_direction * length)) + head_velocity;
            self.previous_head_velocity = Some(head_velocity);
            self.position = self.torso_direction * length + head_link - self.params.torso_vector() - neck;
            return;
        }
        let gains = self.gains;
        // Integrate v̂ from the linear acceleration, less the learned bias.
        if let Some(a) = accel {
            let linear = self.linear_acceleration(q, a);
            if let Some(previous) = self.previous_head_velocity {
                // What the torso would have to do, ã_l − d(ω × r)/dt, is read as error:
                // a sensor-frame offset plus a world-frame bias.
                let torso_acceleration = linear - (head_velocity - previous) / dt;
                let residual = torso_acceleration - q * self.accel_offset - self.accel_bias;
                self.accel_offset += q.inverse_transform_vector(&residual) * gains.offset;
                self.accel_bias += residual * gains.bias;
            }
            self.velocity += (linear - q * self.accel_offset - self.accel_bias) * dt;
        }
        self.previous_head_velocity = Some(head_velocity);

        // Eq. 15–16: project b = v̂ − ω × r onto what the torso can produce, A ω̂₁ = b_A.
        let torso_link = self.torso_direction * length;
        let residual = self.velocity - head_velocity;
        let (torso_rate, projected) = torso_rate_least_norm(&torso_link, &residual);
        // The radial part, which the links cannot produce, is kept and decays with the rest.
        let radial = (residual - projected) * gains.velocity_keep;
        let torso_rate = torso_rate * gains.velocity_keep;
        let mut torso_velocity = projected * gains.velocity_keep;

        // Turn the torso (world-frame rate: left multiplication), pull it toward upright,
        // and keep it within the lean limit, where its outward velocity stops.
        let turned = gyro_integration::exp(&(torso_rate * dt)) * self.torso_direction;
        let returned = rotate_toward_up(&turned, gains.torso_return).try_normalize(1e-12).unwrap_or(UP);
        let (direction, outward) = limit_lean(&returned, self.params.max_torso_lean_rad);
        if let Some(outward) = outward {
            let push = torso_velocity.dot(&outward);
            if push > 0.0 {
                torso_velocity -= outward * push;
            }
        }
        self.torso_direction = direction;
        self.torso_rate = torso_link.cross(&torso_velocity) / (length * length);
        // Eq. 16: v̂ = b_A + ω × r, plus the decaying radial part (see the module doc).
        self.velocity = torso_velocity + radial + head_velocity;
        self.position = direction * length + head_link - self.params.torso_vector() - neck;
    }

    /// `ã_l = q ã q* − g ẑ`, m/s², world frame.
    fn linear_acceleration(&self, q: &UnitQuaternion<f64>, accel: &Vector3<f64>) -> Vector3<f64> {
        q * accel - UP * self.params.gravity_mps2
    }

    /// The current position of the eyes' midpoint relative to the neutral pose, m, world
    /// frame. Zero before the first sample.
    pub fn position(&self) -> Vector3<f64> {
        self.position
    }

    /// The position relative to the neutral pose of a rotated output frame (e.g. the
    /// tracker's recentred frame), m: `R (p + p₀) − p₀` with `R = output_from_world` and
    /// `p₀` the neutral position of the eyes' midpoint relative to the pivot (`n`, plus
    /// `(0, 0, ℓt)` for Torso). Unlike `R p`, this is zero when the head is in the neutral
    /// pose of the output frame.
    pub fn position_in(&self, output_from_world: &UnitQuaternion<f64>) -> Vector3<f64> {
        let mut neutral = self.params.neck_vector();
        if self.method == PositionMethod::Torso {
            neutral += self.params.torso_vector();
        }
        output_from_world * (self.position + neutral) - neutral
    }

    /// The estimated velocity of the eyes' midpoint, m/s, world frame: the integrated one
    /// (Integrate), `v̂` of eq. 16 (Torso), zero for Neck.
    pub fn velocity(&self) -> Vector3<f64> {
        match self.method {
            PositionMethod::Neck => Vector3::zeros(),
            _ => self.velocity,
        }
    }

    /// The estimated torso orientation `q₁` (Torso method; identity otherwise), without yaw:
    /// the shortest rotation from up to the torso direction.
    pub fn torso_orientation(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::rotation_between(&UP, &self.torso_direction).unwrap_or_else(UnitQuaternion::identity)
    }

    /// The torso's lean from vertical, rad (Torso method; 0 otherwise).
    pub fn torso_lean_rad(&self) -> f64 {
        math::acos(math::clamp_unit(self.torso_direction.z))
    }

    /// The estimated torso angular velocity `ω̂₁`, world, rad/s (Torso method; 0 otherwise).
    pub fn torso_angular_velocity(&self) -> Vector3<f64> {
        self.torso_rate
    }

    /// The learned world-frame acceleration bias `β`, m/s² (Torso method; 0 otherwise).
    pub fn accel_bias(&self) -> Vector3<f64> {
        self.accel_bias
    }

    /// The learned sensor-frame accelerometer offset `ô`, m/s² (Torso method; 0 otherwise).
    pub fn accel_offset(&self) -> Vector3<f64> {
        self.accel_offset
    }

    /// Back to the neutral pose at rest: zero position, velocity and bias, torso upright.
    pub fn reset(&mut self) {
        self.position = Vector3::zeros();
        self.velocity = Vector3::zeros();
        self.torso_direction = UP;
        self.torso_rate = Vector3::zeros();
        self.accel_bias = Vector3::zeros();
        self.accel_offset = Vector3::zeros();
        self.previous_head_velocity = None;
        self.started = false;
    }
}

#[inline]
fn finite3(v: &Vector3<f64>) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// `direction` (unit) turned toward up by the fraction `fraction` of its lean angle, about
/// the horizontal axis `direction × up`.
fn rotate_toward_up(direction: &Vector3<f64>, fraction: f64) -> Vector3<f64> {
    if fraction <= 0.0 {
        return *direction;
    }
    let axis = direction.cross(&UP);
    let sin_lean = axis.norm();
    if sin_lean < 1e-12 {
        return *direction;
    }
    let lean = math::atan2(sin_lean, direction.z);
    gyro_integration::exp(&(axis * (fraction * lean / sin_lean))) * direction
}

/// `direction` (unit) limited to `max_lean` rad from up. Returns the limited direction and,
/// when the limit is active, the unit outward tangent (direction of increasing lean).
fn limit_lean(direction: &Vector3<f64>, max_lean: f64) -> (Vector3<f64>, Option<Vector3<f64>>) {
    let horizontal = Vector3::new(direction.x, direction.y, 0.0);
    let sin_lean = horizontal.norm();
    let lean = math::atan2(sin_lean, direction.z);
    if lean <= max_lean || sin_lean < 1e-12 {
        return (*direction, None);
    }
    let away = horizontal / sin_lean;
    let (s, c) = (math::sin(max_lean), math::cos(max_lean));
    let limited = away * s + UP * c;
    let outward = away * c - UP * s;
    (limited, Some(outward))
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{FRAC_PI_2, PI};

    /// Closed-form results: only rounding error.
    const EXACT: f64 = 1e-12;
    const DT_S: f64 = 0.001;

    fn estimator(method: PositionMethod) -> PositionEstimator {
        PositionEstimator::new(method, PositionParams::default()).unwrap()
    }

    fn at_rest() -> Vector3<f64> {
        Vector3::new(0.0, 0.0, STANDARD_GRAVITY)
    }

    #[test]
    fn neck_model_is_zero_in_the_neutral_pose_and_follows_pitch() {
        let mut neck = estimator(PositionMethod::Neck);
        let p = neck.update(&UnitQuaternion::identity(), &Vector3::zeros(), Some(&at_rest()), DT_S);
        assert!(p.norm() < EXACT);
        // Pitch down by 90° (about −x): the neck vector (0, f, v) becomes (0, v, −f).
        let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -FRAC_PI_2);
        let p = neck.update(&q, &Vector3::zeros(), None, DT_S);
        let params = PositionParams::default();
        let expected = Vector3::new(0.0, params.neck_vertical_m, -params.neck_forward_m) - params.neck_vector();
        assert!((p - expected).norm() < EXACT, "{p:?} vs {expected:?}");
        // A yaw of 180° moves the eyes 2 f backwards.
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), PI);
        let p = neck.update(&q, &Vector3::zeros(), None, DT_S);
        assert!((p - Vector3::new(0.0, -2.0 * params.neck_forward_m, 0.0)).norm() < EXACT);
    }

    #[test]
    fn position_in_a_recentred_frame_is_zero_in_its_neutral_pose() {
        // The head turned 70° left; recentring makes that the output's forward.
        let heading = 70.0 * PI / 180.0;
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), heading);
        let output_from_world = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -heading);
        for method in PositionMethod::ALL {
            let mut e = estimator(method);
            e.update(&q, &Vector3::zeros(), Some(&at_rest()), 0.0);
            e.update(&q, &Vector3::zeros(), Some(&at_rest()), DT_S);
            assert!(e.position().norm() > 0.05, "{method:?}: off the world's neutral pose");
            assert!(e.position_in(&output_from_world).norm() < EXACT, "{method:?}");
            assert!((e.position_in(&UnitQuaternion::identity()) - e.position()).norm() < EXACT);
        }
    }

    #[test]
    fn least_norm_solution_is_perpendicular_and_reproduces_the_projection() {
        let r1 = Vector3::new(0.1, -0.2, 0.55);
        let b = Vector3::new(0.3, 0.7, -0.4);
        let (rate, projected) = torso_rate_least_norm(&r1, &b);
        assert!(rate.dot(&r1).abs() < EXACT);
        let unit = r1.normalize();
        assert!((projected - (b - unit * b.dot(&unit))).norm() < EXACT);
        assert!((rate.cross(&r1) - projected).norm() < EXACT);
        // b along r1 is not producible: zero rate.
        let (rate, projected) = torso_rate_least_norm(&r1, &(r1 * 2.0));
        assert!(rate.norm() < EXACT && projected.norm() < EXACT);
    }

    #[test]
    fn integrate_grows_quadratically_with_an_offset() {
        const OFFSET_MPS2: f64 = 0.1;
        const SECONDS: usize = 10;
        const RELATIVE_TOLERANCE: f64 = 1e-3;
        let mut e = estimator(PositionMethod::Integrate);
        let accel = at_rest() + Vector3::new(OFFSET_MPS2, 0.0, 0.0);
        e.update(&UnitQuaternion::identity(), &Vector3::zeros(), Some(&accel), 0.0);
        for _ in 0..SECONDS * 1000 {
            e.update(&UnitQuaternion::identity(), &Vector3::zeros(), Some(&accel), DT_S);
        }
        let expected = 0.5 * OFFSET_MPS2 * (SECONDS * SECONDS) as f64;
        assert!((e.position().x - expected).abs() < RELATIVE_TOLERANCE * expected, "{:?}", e.position());
        // A dropped accelerometer holds the velocity.
        let before = e.velocity();
        e.update(&UnitQuaternion::identity(), &Vector3::zeros(), None, DT_S);
        assert_eq!(e.velocity(), before);
    }

    #[test]
    fn torso_stays_bounded_under_a_constant_offset() {
        const OFFSET_MPS2: f64 = 0.5; // 51 mg
        const BOUND_M: f64 = 0.6 * 0.5 + 1e-9; // ℓt sin(30°) at most
        let mut e = estimator(PositionMethod::Torso);
        let accel = at_rest() + Vector3::new(OFFSET_MPS2, -OFFSET_MPS2, -OFFSET_MPS2);
        for i in 0..60_000 {
            e.update(&UnitQuaternion::identity(), &Vector3::zeros(), Some(&accel), if i == 0 { 0.0 } else { DT_S });
            assert!(e.torso_lean_rad() <= PositionParams::default().max_torso_lean_rad + EXACT);
        }
        assert!(e.position().norm() < BOUND_M, "{:?}", e.position());
    }

    #[test]
    fn torso_model_explains_pure_head_rotation_without_torso_motion() {
        // A head turning about the neck base: the accelerometer reads exactly the lever-arm
        // acceleration; the torso should not move.
        const RATE_RAD_S: f64 = 2.0;
        const TOLERANCE_M: f64 = 2e-3;
        let params = PositionParams::default();
        let neck = params.neck_vector();
        let mut e = estimator(PositionMethod::Torso);
        let axis = Vector3::z_axis();
        for i in 0..3000 {
            let t = i as f64 * DT_S;
            let angle = (RATE_RAD_S * t).sin();
            let rate = RATE_RAD_S * (RATE_RAD_S * t).cos();
            let acceleration_rate = -RATE_RAD_S * RATE_RAD_S * (RATE_RAD_S * t).sin();
            let q = UnitQuaternion::from_axis_angle(&axis, angle);
            let w = axis.into_inner() * rate;
            let alpha = axis.into_inner() * acceleration_rate;
            let r = q * neck;
            let linear = alpha.cross(&r) + w.cross(&w.cross(&r));
            let accel = q.inverse_transform_vector(&(linear + UP * STANDARD_GRAVITY));
            e.update(&q, &w, Some(&accel), if i == 0 { 0.0 } else { DT_S });
            let truth = neck_position(&q, &neck);
            assert!((e.position() - truth).norm() < TOLERANCE_M, "t = {t}: {:?} vs {truth:?}", e.position());
        }
    }

    /// A torso leaning forward smoothly by `lean_rad` over `duration_s`, the head rigid on
    /// it, ideal sensors: returns (estimated, true) position at the end, m.
    fn lean(params: PositionParams, lean_rad: f64, duration_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let mut e = PositionEstimator::new(PositionMethod::Torso, params).unwrap();
        let neck = params.neck_vector();
        let speed = PI / duration_s;
        let angle = |t: f64| lean_rad * 0.5 * (1.0 - (speed * t).cos());
        let rate = |t: f64| lean_rad * 0.5 * speed * (speed * t).sin();
        let acceleration = |t: f64| lean_rad * 0.5 * speed * speed * (speed * t).cos();
        let steps = (duration_s / DT_S).round() as usize;
        let mut truth = Vector3::zeros();
        for i in 0..=steps {
            let t = i as f64 * DT_S;
            // Leaning forward = rotating about −x.
            let q = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -angle(t));
            let w = -Vector3::x() * rate(t);
            let alpha = -Vector3::x() * acceleration(t);
            let r = q * (params.torso_vector() + neck);
            let linear = alpha.cross(&r) + w.cross(&w.cross(&r));
            let accel = q.inverse_transform_vector(&(linear + UP * STANDARD_GRAVITY));
            e.update(&q, &w, Some(&accel), if i == 0 { 0.0 } else { DT_S });
            truth = r - params.torso_vector() - neck;
        }
        (e.position(), truth)
    }

    #[test]
    fn the_undamped_torso_follows_a_lean_exactly() {
        const LEAN_RAD: f64 = 20.0 * PI / 180.0;
        const TOLERANCE_M: f64 = 1e-3;
        let params = PositionParams {
            velocity_decay_time_constant_s: f64::INFINITY,
            torso_return_time_constant_s: f64::INFINITY,
            accel_bias_time_constant_s: f64::INFINITY,
            accel_offset_time_constant_s: f64::INFINITY,
            ..PositionParams::default()
        };
        let (estimate, truth) = lean(params, LEAN_RAD, 1.0);
        assert!(truth.y > 0.2);
        assert!((estimate - truth).norm() < TOLERANCE_M, "{estimate:?} vs {truth:?}");
    }

    #[test]
    fn the_default_torso_sees_part_of_a_quick_lean() {
        // Decay and return are tuned for DK1-class accelerometer errors: the default model
        // follows only the quick part of a lean (measured 32 % of a 10° lean in 0.5 s).
        const LEAN_RAD: f64 = 10.0 * PI / 180.0;
        const MIN_FRACTION: f64 = 0.2;
        let (estimate, truth) = lean(PositionParams::default(), LEAN_RAD, 0.5);
        assert!(estimate.y > MIN_FRACTION * truth.y, "{estimate:?} vs {truth:?}");
        assert!(estimate.y < truth.y);
    }

    #[test]
    fn never_nan_and_zero_dt_integrates_nothing() {
        for method in PositionMethod::ALL {
            let mut e = estimator(method);
            let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
            let w = Vector3::new(0.5, -0.2, 0.1);
            e.update(&q, &w, Some(&at_rest()), 0.0);
            let p = e.update(&q, &w, Some(&at_rest()), 0.0);
            let again = e.update(&q, &w, Some(&Vector3::new(1e3, 0.0, 0.0)), 0.0);
            assert!((p - again).norm() < EXACT, "{method:?}");
            for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300] {
                let accel = Vector3::new(bad, 0.0, STANDARD_GRAVITY);
                let p = e.update(&q, &Vector3::new(bad, 0.0, 0.0), Some(&accel), DT_S);
                assert!(finite3(&p), "{method:?} {bad}");
                let p = e.update(&q, &w, None, f64::NAN);
                assert!(finite3(&p), "{method:?} {bad}");
            }
        }
    }

    #[test]
    fn parameters_are_validated_by_name() {
        let bad = |params: PositionParams| match params.validate() {
            Err(Error::InvalidParameter { field, .. }) => field,
            other => panic!("expected an error, got {other:?}"),
        };
        let d = PositionParams::default();
        assert!(d.validate().is_ok());
        assert_eq!(bad(PositionParams { torso_length_m: 0.0, ..d }), "position_model.torso_length_m");
        assert_eq!(bad(PositionParams { torso_length_m: f64::INFINITY, ..d }), "position_model.torso_length_m");
        assert_eq!(bad(PositionParams { neck_vertical_m: f64::NAN, ..d }), "position_model.neck_vertical_m");
        assert_eq!(bad(PositionParams { neck_forward_m: -0.1, ..d }), "position_model.neck_forward_m");
        assert_eq!(bad(PositionParams { max_torso_lean_rad: 2.0, ..d }), "position_model.max_torso_lean_rad");
        assert_eq!(
            bad(PositionParams { velocity_decay_time_constant_s: 0.0, ..d }),
            "position_model.velocity_decay_time_constant_s"
        );
        assert_eq!(
            bad(PositionParams { torso_return_time_constant_s: f64::NAN, ..d }),
            "position_model.torso_return_time_constant_s"
        );
        assert_eq!(
            bad(PositionParams { accel_bias_time_constant_s: -1.0, ..d }),
            "position_model.accel_bias_time_constant_s"
        );
        assert_eq!(bad(PositionParams { gravity_mps2: 0.0, ..d }), "position_model.gravity_mps2");
        assert_eq!(
            bad(PositionParams { accel_offset_time_constant_s: 0.0, ..d }),
            "position_model.accel_offset_time_constant_s"
        );
        assert!(PositionParams { velocity_decay_time_constant_s: f64::INFINITY, ..d }.validate().is_ok());
        assert!(PositionEstimator::new(PositionMethod::Torso, PositionParams { torso_length_m: -1.0, ..d }).is_err());
        for method in PositionMethod::ALL {
            assert_eq!(PositionMethod::from_name(method.name()), Ok(method));
        }
        assert!(PositionMethod::from_name("walk").is_err());
    }
}
