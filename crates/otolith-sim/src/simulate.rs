//! The simulation loop: motion → truth → sensor readings, sample by sample.
//!
//! Timing: sample `i` is at `t_s = i / rate_hz`, `i = 0 … N − 1`, `N = round(duration_s ·
//! rate_hz)`; the first sample is at exactly 0 s. Sample `i` carries a magnetometer reading
//! when `i = 0` or `⌊i f_m / f⌋ ≠ ⌊(i − 1) f_m / f⌋` (`f_m = mag_rate_hz`, `f = rate_hz`):
//! `f_m` readings per second on average, each of the field at that sample's instant; all
//! other samples have `mag = None`. Every sample reports the temperature.
//!
//! Randomness: the motion plan, each sensor's constant errors, the environment and each
//! sensor's noise draw from separate [`Rng::stream`]s of the seed.

use crate::accel_model::AccelModel;
use crate::config::SimConfig;
use crate::gyro_model::GyroModel;
use crate::mag_model::MagModel;
use crate::magnetic_field::MagneticEnvironment;
use crate::recording::{Recording, Truth};
use crate::rng::Rng;
use crate::temperature::TemperatureModel;
use crate::trajectory::Trajectory;
use otolith::Sample;

/// Stream numbers of the independent random parts.
mod stream {
    pub const MOTION: u64 = 1;
    pub const GYRO_ERRORS: u64 = 2;
    pub const ACCEL_ERRORS: u64 = 3;
    pub const MAG_ERRORS: u64 = 4;
    pub const ENVIRONMENT: u64 = 5;
    pub const GYRO_NOISE: u64 = 6;
    pub const ACCEL_NOISE: u64 = 7;
    pub const MAG_NOISE: u64 = 8;
}

/// True when sample `index` carries a magnetometer reading.
pub fn has_mag_reading(index: usize, rate_hz: f64, mag_rate_hz: f64) -> bool {
    if mag_rate_hz <= 0.0 {
        return false;
    }
    if index == 0 || mag_rate_hz >= rate_hz {
        return true; // (i f_m / f with f_m = f can round below i: every sample reads)
    }
    let reading = |i: usize| (i as f64 * mag_rate_hz / rate_hz).floor();
    reading(index) != reading(index - 1)
}

/// The continuous-time motion that [`simulate`] samples for `config`: evaluate it with
/// [`Trajectory::at`] for truth between (or beyond) the samples.
///
/// # Panics
/// If `config` is invalid ([`SimConfig::validate`] returns an error).
pub fn trajectory(config: &SimConfig) -> Trajectory {
    if let Err(error) = config.validate() {
        panic!("invalid SimConfig: {error}");
    }
    Trajectory::plan(&config.motion, config.duration_s, &mut Rng::stream(config.seed, stream::MOTION))
}

/// Simulates the session described by `config`.
///
/// # Panics
/// If `config` is invalid ([`SimConfig::validate`] returns an error).
pub fn simulate(config: &SimConfig) -> Recording {
    let mut session = Session::new(config);
    let count = config.sample_count();
    let mut samples = Vec::with_capacity(count);
    let mut truth = Vec::with_capacity(count);
    for (sample, true_state) in session.by_ref() {
        samples.push(sample);
        truth.push(true_state);
    }
    let Session { trajectory, gyro, accel, mag, environment, .. } = session;
    Recording {
        samples,
        truth,
        config: config.clone(),
        magnetic_field_world: environment.field_world,
        gyro_scale: gyro.scale,
        gyro_bias_at_reference: gyro.bias_at_reference,
        gyro_bias_per_c: gyro.bias_per_c,
        accel_offset: accel.offset,
        accel_noise_sigma: accel.noise_sigma,
        gyro_noise_sigma: gyro.noise_sigma,
        mag_hard_iron: mag.hard_iron,
        mag_soft_iron: mag.soft_iron,
        moves: trajectory.moves().to_vec(),
    }
}

/// The session of a config, one `(sample, truth)` at a time, in memory that does not grow
/// with the sample count (only the motion plan does, by one move every few seconds): what
/// [`simulate`] collects, for sessions too long to hold (the 24-hour soak).
pub struct Session {
    trajectory: Trajectory,
    gyro: GyroModel,
    accel: AccelModel,
    mag: MagModel,
    environment: MagneticEnvironment,
    temperature: TemperatureModel,
    gyro_noise: Rng,
    accel_noise: Rng,
    mag_noise: Rng,
    rate_hz: f64,
    mag_rate_hz: f64,
    index: usize,
    count: usize,
}

impl Session {
    /// Plans the session of `config`.
    ///
    /// # Panics
    /// If `config` is invalid ([`SimConfig::validate`] returns an error).
    pub fn new(config: &SimConfig) -> Self {
        let trajectory = trajectory(config);
        let seed = config.seed;
        Self {
            trajectory,
            gyro: GyroModel::draw(&config.sensors, config.rate_hz, &mut Rng::stream(seed, stream::GYRO_ERRORS)),
            accel: AccelModel::draw(&config.sensors, config.rate_hz, &mut Rng::stream(seed, stream::ACCEL_ERRORS)),
            mag: MagModel::draw(&config.sensors, &mut Rng::stream(seed, stream::MAG_ERRORS)),
            environment: MagneticEnvironment::draw(
                &config.sensors,
                &config.mag_disturbances,
                &config.magnets,
                &mut Rng::stream(seed, stream::ENVIRONMENT),
            ),
            temperature: TemperatureModel::new(&config.sensors),
            gyro_noise: Rng::stream(seed, stream::GYRO_NOISE),
            accel_noise: Rng::stream(seed, stream::ACCEL_NOISE),
            mag_noise: Rng::stream(seed, stream::MAG_NOISE),
            rate_hz: config.rate_hz,
            mag_rate_hz: config.mag_rate_hz,
            index: 0,
            count: config.sample_count(),
        }
    }
}

impl Iterator for Session {
    type Item = (Sample, Truth);

    fn next(&mut self) -> Option<(Sample, Truth)> {
        if self.index >= self.count {
            return None;
        }
        let index = self.index;
        self.index += 1;
        let t_s = index as f64 / self.rate_hz;
        let state = self.trajectory.at(t_s);
        let world_from_sensor = state.head.rotation;
        let angular_velocity_sensor = state.head.angular_velocity;
        let temperature_c = self.temperature.at(t_s);
        let specific_force_sensor = self.accel.specific_force(&world_from_sensor, &state.eye.acceleration);
        let magnetic_field_world = self.environment.at(t_s, &state.eye.position);

        let mut sample = Sample::new(
            t_s,
            self.gyro.measure(&angular_velocity_sensor, temperature_c, &mut self.gyro_noise),
            self.accel.measure(&specific_force_sensor, &mut self.accel_noise),
        )
        .with_temperature_c(self.temperature.reported(temperature_c));
        if has_mag_reading(index, self.rate_hz, self.mag_rate_hz) {
            let field_sensor = world_from_sensor.inverse_transform_vector(&magnetic_field_world);
            sample = sample.with_mag(self.mag.measure(&field_sensor, &mut self.mag_noise));
        }
        let truth = Truth {
            t_s,
            world_from_sensor,
            angular_velocity_sensor,
            angular_velocity_world: state.head.angular_velocity_parent(),
            angular_acceleration_sensor: state.head.angular_acceleration,
            head_position: state.eye.position,
            head_velocity: state.eye.velocity,
            head_acceleration: state.eye.acceleration,
            specific_force_sensor,
            world_from_torso: state.torso.rotation,
            torso_angular_velocity_world: state.torso.angular_velocity_parent(),
            temperature_c,
            gyro_bias: self.gyro.bias(temperature_c),
            magnetic_field_world,
        };
        Some((sample, truth))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.count - self.index;
        (left, Some(left))
    }
}
