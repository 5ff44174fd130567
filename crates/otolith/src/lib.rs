//! # otolith — head tracking from a MEMS IMU
//!
//! The method of LaValle, Yershova, Katsev and Antonov, "Head Tracking for the Oculus Rift"
//! (ICRA 2014): gyro dead reckoning on SO(3), tilt correction from gravity, yaw correction
//! from the magnetometer with reference points, magnetometer and gyro calibration,
//! predictive tracking and position from kinematic constraints.
//!
//! ## Conventions
//! * SI units inside: rad, rad/s, m/s², µT, s. A non-SI value carries its unit in its name
//!   (`temperature_c`, `rate_dps`).
//! * Quaternions are Hamilton and **w first** when written as arrays `[w, x, y, z]`; in code
//!   they are [`nalgebra::UnitQuaternion`] values named after their frame pair:
//!   `world_from_sensor` rotates sensor-frame vectors into the world frame.
//! * The world frame is ENU (x east, y north, z up). With a magnetometer +y is magnetic
//!   north; without one heading is relative to the start. The paper writes y-up; its
//!   equations are translated, not its axes. Other conventions are converted at the edge
//!   ([`frames`]).
//! * Gyro rates are in the sensor frame and integrate by right multiplication,
//!   `q ← q ⊗ exp(ω Δt)`; world-frame corrections multiply from the left.
//!
//! ## Crate features
//! `std` (default) and `alloc`. Without either the crate is `no_std`; the per-sample path
//! never allocates in any configuration.
#![cfg_attr(not(feature = "std"), no_std)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "alloc")]
pub mod device_calibration;
pub mod error;
pub mod frames;
pub mod gyro_calibration;
pub mod gyro_integration;
pub(crate) mod interval;
pub mod kinematics;
pub mod low_pass;
pub mod mag_calibration;
pub mod mag_delay;
pub mod mag_plausibility;
pub mod motion_bias;
pub mod math;
pub mod prediction;
pub mod recording;
pub mod sample;
pub mod serde_forms;
pub mod tilt;
pub mod tracker;
pub mod yaw;

pub use error::Error;
pub use sample::Sample;
pub use tracker::{Diagnostics, Output, Params, State, Tracker};

/// Re-exported so that users name the same types as the crate.
pub use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Standard gravity, m/s², used as the expected accelerometer norm at rest.
pub const STANDARD_GRAVITY: f64 = 9.806_65;
