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
//! ## Models
//! * motion: [`trajectory`] (torso lean ⊗ head moves ⊗ tremor), [`head_moves`], [`body`];
//! * sensors: [`gyro_model`], [`accel_model`], [`mag_model`], [`magnetic_field`],
//!   [`temperature`], [`digitise`];
//! * timing and randomness: [`simulate`](mod@simulate), [`rng`].

pub mod accel_model;
pub mod body;
pub mod config;
pub mod digitise;
pub mod gyro_model;
pub mod head_moves;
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

pub use config::{MagDisturbance, SimConfig};
pub use head_moves::HeadMove;
pub use motion_config::MotionConfig;
pub use neck_angles::NeckAngles;
pub use recording::{Recording, Truth};
pub use sensor_config::SensorConfig;
pub use simulate::simulate;
