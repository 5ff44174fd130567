//! # otolith-sim — seeded head-motion and MEMS-sensor simulator with ground truth
//!
//! Produces [`otolith::Sample`]s of a simulated seated user wearing a DK1-class headset
//! (gyro + accelerometer at 1000 Hz, magnetometer at 220 Hz, temperature), together with
//! the exact truth at every sample: orientation, angular velocity and acceleration, eye
//! position/velocity/acceleration, torso orientation, temperature, gyro bias and field.
//! The same [`SimConfig`] (seed included) gives bit-identical output.
//!
//! ```
//! let recording = otolith_sim::simulate(&otolith_sim::SimConfig::fast().with_duration_s(2.0));
//! assert_eq!(recording.samples.len(), 2000);
//! assert_eq!(recording.samples[0].t_s, 0.0);
//! ```
//!
//! ## Frames and units
//! World ENU (x east, y north, z up) with +y along the horizontal part of the total
//! constant field (earth + indoor); sensor frame x right, y forward, z up of the upright
//! head, so the identity orientation looks north, level. Quaternions are `world_from_sensor`;
//! gyro rates are in the sensor frame (`q ← q ⊗ exp(ω Δt)`); the accelerometer reads the
//! specific force `Rᵀ (a + g ẑ)`. SI inside (rad, rad/s, m/s², µT, s); configuration fields
//! carry non-SI units in their names.
//!
//! ## What a tracker author must know
//! * `samples[i].t_s = i / rate_hz` exactly, starting at 0.0; `truth[i]` is the same instant.
//! * The magnetometer reads on sample 0 and then whenever `⌊i · mag_rate_hz / rate_hz⌋`
//!   steps (every 4 or 5 samples at 220/1000 Hz); every other sample has `mag = None`.
//!   Every sample has `temperature_c = Some(..)`, rounded to 0.01 °C.
//! * The session starts with `motion.initial_rest_s` (2 s) of perfect stillness at the
//!   start orientation (identity for heading 0): gyro = bias + noise, accelerometer =
//!   `(0, 0, g)` + offset + noise. Then lean and tremor fade in over `motion.fade_in_s`
//!   (1 s) and head moves begin. Pauses between moves are *not* still: tremor (~1–3 °/s)
//!   and lean continue.
//! * Readings are raw: gyro `K ω + b(T) + n` quantised to 0.061 °/s; accelerometer
//!   `f + o + n` quantised to 0.49 mg; magnetometer `S Rᵀ B + h + n` quantised to 0.15 µT.
//!   The true `K`, `b(T)`, `o`, `S`, `h` and noise levels are in the [`Recording`];
//!   [`SensorConfig::ideal`] turns every error off.
//! * Per-sample noise is `density · √rate_hz` (gyro 0.158 °/s, accelerometer 0.124 m/s²).
//! * Magnetic north (+y) is the horizontal part of the constant field; `mag_disturbances`
//!   change the field temporarily (steps on and off) without moving north.
//! * [`trajectory()`] gives the same motion in continuous time.
//!
//! ## Models
//! * motion: [`trajectory`](mod@trajectory) (torso lean ⊗ head moves ⊗ tremor), [`head_moves`], [`body`];
//! * sensors: [`gyro_model`], [`accel_model`], [`mag_model`], [`magnetic_field`],
//!   [`temperature`], [`digitise`];
//! * timing and randomness: [`simulate`](mod@simulate), [`rng`].

pub mod accel_model;
pub mod activity;
pub mod body;
pub mod config;
pub mod digitise;
pub mod gyro_model;
pub mod head_moves;
pub mod heading_wander;
pub mod kinematics;
pub mod mag_model;
pub mod magnetic_field;
pub mod motion_config;
pub mod neck_angles;
pub mod oscillation;
pub mod profile;
pub mod recording;
pub mod rng;
pub mod sensor_config;
pub mod simulate;
pub mod temperature;
pub mod trajectory;
pub mod translation;
pub mod vibration;

pub use config::{MagDisturbance, SimConfig, BROAD_PROXY_PRESETS, PRESET_NAMES};
pub use magnetic_field::Magnet;
pub use head_moves::HeadMove;
pub use heading_wander::{HeadingWander, WANDER_WINDOW_S};
pub use motion_config::MotionConfig;
pub use neck_angles::NeckAngles;
pub use recording::{Recording, Truth};
pub use sensor_config::SensorConfig;
pub use simulate::{simulate, trajectory, Session};
