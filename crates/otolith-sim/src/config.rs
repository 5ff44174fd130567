//! The whole simulation's parameters: session timing, motion, sensors, disturbances.
//!
//! Model: samples are taken at `t_s = i / rate_hz` for `i = 0 … round(duration_s · rate_hz) − 1`;
//! the magnetometer reads at `mag_rate_hz` on the same clock (see [`mod@crate::simulate`]).
//! Everything random derives from `seed`.

use crate::magnetic_field::Magnet;
use crate::motion_config::MotionConfig;
use crate::sensor_config::SensorConfig;
use nalgebra::Vector3;
use otolith::Error;

/// Names of the presets of [`SimConfig::preset`].
pub const PRESET_NAMES: [&str; 9] =
    ["default", "slow", "fast", "still", "spin", "combined", "magnet", "room", "vibration"];

/// The presets that stand in for the BROAD trial kinds absent from `../shared/broad`
/// (what `otolith bench sim` scores).
pub const BROAD_PROXY_PRESETS: [&str; 4] = ["combined", "magnet", "room", "vibration"];

/// A temporary extra magnetic field (a magnet, a steel object near the head).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MagDisturbance {
    /// Start time, s (the field switches on as a step).
    pub start_s: f64,
    /// How long it lasts, s (switches off as a step at `start_s + duration_s`).
    pub duration_s: f64,
    /// Extra field in the world frame, µT, added to the constant world field.
    pub field_ut: Vector3<f64>,
}

impl MagDisturbance {
    /// True while the disturbance is on: `start_s ≤ t_s < start_s + duration_s`.
    pub fn is_active(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s < self.start_s + self.duration_s
    }
}

/// Everything that determines a simulated recording.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of every random draw: the same configuration gives bit-identical output.
    pub seed: u64,
    /// Session length, s.
    pub duration_s: f64,
    /// Gyro and accelerometer sample rate, Hz: one [`otolith::Sample`] per period.
    pub rate_hz: f64,
    /// Magnetometer rate, Hz (≤ `rate_hz`; 0 = no magnetometer). Samples between readings
    /// carry `mag = None`.
    pub mag_rate_hz: f64,
    /// How the user moves.
    pub motion: MotionConfig,
    /// Sensor errors and environment.
    pub sensors: SensorConfig,
    /// Temporary world-frame field disturbances.
    pub mag_disturbances: Vec<MagDisturbance>,
    /// Stationary magnets: a field that varies with the head's position.
    pub magnets: Vec<Magnet>,
}

impl Default for SimConfig {
    /// A 60 s seated session at 1000 Hz (magnetometer 220 Hz), default motion and sensors,
    /// seed 1, no disturbances.
    fn default() -> Self {
        Self {
            seed: 1,
            duration_s: 60.0,
            rate_hz: 1000.0,
            mag_rate_hz: 220.0,
            motion: MotionConfig::default(),
            sensors: SensorConfig::default(),
            mag_disturbances: Vec::new(),
            magnets: Vec::new(),
        }
    }
}

impl SimConfig {
    /// The default session with typical slow motion ([`MotionConfig::slow`]).
    pub fn slow() -> Self {
        Self { motion: MotionConfig::slow(), ..Self::default() }
    }

    /// The default session with the paper's fast motion ([`MotionConfig::fast`]).
    pub fn fast() -> Self {
        Self { motion: MotionConfig::fast(), ..Self::default() }
    }

    /// The default session with a head that never moves ([`MotionConfig::still`]).
    pub fn still() -> Self {
        Self { motion: MotionConfig::still(), ..Self::default() }
    }

    /// A 45 s calibration routine: the user turns the headset through all directions
    /// ([`MotionConfig::spin`]); the sensors are those of every other preset, so with the
    /// same seed it is the same simulated device (see [`SimConfig::preset`]).
    pub fn spin() -> Self {
        Self { motion: MotionConfig::spin(), duration_s: 45.0, ..Self::default() }
    }

    /// BROAD's fast combined rotation and translation with breaks (trials 21–23; 08 for
    /// the breaks): 150 s of [`MotionConfig::combined`], three 10 s breaks.
    pub fn combined() -> Self {
        Self { motion: MotionConfig::combined(), duration_s: 150.0, ..Self::default() }
    }

    /// BROAD's stationary magnet (trials 28–31): 120 s of medium-speed combined motion
    /// ([`MotionConfig::medium_combined`]) past a small magnet (0.54 A·m², about a 1 cm³
    /// neodymium magnet) 33 cm from the head's neutral position: the field reaches tens of
    /// µT where the head comes close and changes with position everywhere.
    pub fn magnet() -> Self {
        let magnet = Magnet {
            position_m: nalgebra::Vector3::new(0.25, 0.2, -0.05),
            moment_am2: nalgebra::Vector3::new(0.3, -0.2, 0.4),
        };
        Self { motion: MotionConfig::medium_combined(), duration_s: 120.0, magnets: vec![magnet], ..Self::default() }
    }

    /// A room whose field varies where the head moves (building steel about 1 m away,
    /// modelled as a 9 A·m² dipole 1.1 m away): where the head moves its magnitude
    /// changes by ~4 % and its heading by 3–4° (BROAD's undisturbed trials 02, 06, 11, 14
    /// and 15: ~8 % and ~3.3°); 120 s of medium-speed combined motion.
    pub fn room() -> Self {
        let steel = Magnet {
            position_m: nalgebra::Vector3::new(-0.8, 0.6, -0.4),
            moment_am2: nalgebra::Vector3::new(6.0, 3.0, -6.0),
        };
        Self { motion: MotionConfig::medium_combined(), duration_s: 120.0, magnets: vec![steel], ..Self::default() }
    }

    /// BROAD's phone vibration (trials 26–27): 120 s of [`MotionConfig::vibration`].
    pub fn vibration() -> Self {
        Self { motion: MotionConfig::vibration(), duration_s: 120.0, ..Self::default() }
    }

    /// The preset called `name` (one of [`PRESET_NAMES`]), or `None`.
    ///
    /// Presets differ only in the motion, the length and stationary magnets: the sensor errors
    /// (gyro `K` and `b(T)`, accelerometer offset, hard and soft iron) and the magnetic
    /// environment are drawn from the seed alone, so `preset("spin")` and
    /// `preset("default")` with the same seed simulate the same device in the same room. A
    /// magnetometer calibration made from one applies to the other (and to `magnet` and
    /// `room`, the same device in a room with a magnet in it).
    pub fn preset(name: &str) -> Option<Self> {
        Some(match name {
            "default" => Self::default(),
            "slow" => Self::slow(),
            "fast" => Self::fast(),
            "still" => Self::still(),
            "spin" => Self::spin(),
            "combined" => Self::combined(),
            "magnet" => Self::magnet(),
            "room" => Self::room(),
            "vibration" => Self::vibration(),
            _ => return None,
        })
    }

    /// The default session with seed `seed`.
    pub fn with_seed(seed: u64) -> Self {
        Self { seed, ..Self::default() }
    }

    /// This configuration with seed `seed` (builder style: `SimConfig::fast().reseeded(7)`).
    pub fn reseeded(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// This configuration with session length `duration_s`.
    pub fn with_duration_s(mut self, duration_s: f64) -> Self {
        self.duration_s = duration_s;
        self
    }

    /// Number of samples the session produces, `round(duration_s · rate_hz)`.
    pub fn sample_count(&self) -> usize {
        (self.duration_s * self.rate_hz).round() as usize
    }

    /// Checks every field; `Err` names the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &'static str, reason: &'static str| Err(Error::InvalidParameter { field, reason });
        if !(self.duration_s.is_finite() && self.duration_s >= 0.0) {
            return bad("duration_s", "must be finite and >= 0");
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0) {
            return bad("rate_hz", "must be finite and > 0");
        }
        if !(self.mag_rate_hz.is_finite() && (0.0..=self.rate_hz).contains(&self.mag_rate_hz)) {
            return bad("mag_rate_hz", "must be in [0, rate_hz]");
        }
        if self.duration_s * self.rate_hz > 1e9 {
            return bad("duration_s", "more than 1e9 samples");
        }
        for disturbance in &self.mag_disturbances {
            let finite = disturbance.start_s.is_finite()
                && disturbance.duration_s.is_finite()
                && disturbance.field_ut.iter().all(|v| v.is_finite());
            if !finite || disturbance.duration_s < 0.0 {
                return bad("mag_disturbances", "must be finite with duration_s >= 0");
            }
        }
        for magnet in &self.magnets {
            if !magnet.position_m.iter().chain(magnet.moment_am2.iter()).all(|v| v.is_finite()) {
                return bad("magnets", "must be finite");
            }
        }
        self.motion.validate()?;
        self.sensors.validate()
    }
}
