//! One reading of the IMU, in SI units and the sensor frame.

use nalgebra::Vector3;

/// One IMU sample. All vectors are in the sensor frame.
///
/// Any field may be bad (NaN, infinite, saturated): the tracker checks each sensor on its
/// own, skips what is unusable and counts it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Timestamp, s, on any monotonic clock. Δt is taken from consecutive timestamps.
    pub t_s: f64,
    /// Angular rate, rad/s, as read by the gyro (before calibration).
    pub gyro: Vector3<f64>,
    /// Specific force, m/s² (reads about +9.81 along "up" at rest).
    pub accel: Vector3<f64>,
    /// Magnetic field, µT, as read (before calibration); `None` when this sample carries no
    /// magnetometer reading (a magnetometer slower than the gyro is normal).
    pub mag: Option<Vector3<f64>>,
    /// Sensor temperature, °C, if the device reports it (drives the gyro bias table).
    pub temperature_c: Option<f64>,
}

impl Sample {
    /// A sample with gyro and accelerometer only.
    pub fn new(t_s: f64, gyro: Vector3<f64>, accel: Vector3<f64>) -> Self {
        Self { t_s, gyro, accel, mag: None, temperature_c: None }
    }

    /// The same sample with a magnetometer reading, µT.
    pub fn with_mag(mut self, mag: Vector3<f64>) -> Self {
        self.mag = Some(mag);
        self
    }

    /// The same sample with a temperature, °C.
    pub fn with_temperature_c(mut self, temperature_c: f64) -> Self {
        self.temperature_c = Some(temperature_c);
        self
    }
}

/// True when every component is finite: `x − x` is zero for a finite `x` and NaN for an
/// infinite or NaN one, so the sum of the three differences is zero exactly when all are
/// finite (one test without a branch per component: about 8 instructions instead of 20).
#[inline]
pub(crate) fn is_finite3(v: &Vector3<f64>) -> bool {
    (v.x - v.x) + (v.y - v.y) + (v.z - v.z) == 0.0
}

/// True when every component is finite and below `range` in magnitude: the same as
/// `is_finite3(v) && v.amax() < range` (a NaN or an infinity fails `|x| < range` for any
/// `range`, an infinite one included), in three comparisons (nalgebra's `amax` iterates;
/// the pair measured about 20 instructions a vector more). Short-circuited: the
/// branch-free `&` of the three measured 2 instructions a sample more and 10–15 ns slower
/// on criterion's `update_9d` (docs/speed.md).
#[inline]
pub(crate) fn is_within3(v: &Vector3<f64>, range: f64) -> bool {
    v.x.abs() < range && v.y.abs() < range && v.z.abs() < range
}
