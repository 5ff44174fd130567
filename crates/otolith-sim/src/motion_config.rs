//! Parameters of the simulated seated user's head and torso motion.
//!
//! Model (see [`mod@crate::trajectory`]): head orientation = torso orientation ⊗ neck rotation.
//! The neck makes smooth point-to-point moves (yaw ±`max_yaw_deg`, pitch ±`max_pitch_deg`,
//! roll ±`max_roll_deg`, relative to the torso) separated by pauses, plus a small tremor;
//! the torso leans slowly about the hips. Angles in degrees (`_deg`), rates in °/s
//! (`_dps`), accelerations in °/s² (`_dps2`), lengths in metres (`_m`), times in seconds.

use otolith::Error;

/// How the simulated user moves. Angle limits are of the neck relative to the torso.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionConfig {
    /// Time, s, at the start of the session during which the head is perfectly still and
    /// upright (no tremor, no lean): for initial tilt and gyro-bias estimation.
    /// `f64::INFINITY` means the head never moves.
    pub initial_rest_s: f64,
    /// Duration, s, over which tremor and lean fade in after the rest (> 0). Head moves
    /// start when the fade-in ends.
    pub fade_in_s: f64,
    /// Lowest planned peak rate of a move, °/s (reached when the geometry allows).
    pub peak_rate_min_dps: f64,
    /// Highest peak rate, °/s: the total head rate (moves + tremor + lean) never exceeds it.
    pub peak_rate_max_dps: f64,
    /// Bound on the total head angular acceleration, °/s².
    pub max_angular_accel_dps2: f64,
    /// Neck yaw limit (left/right), degrees (< 180).
    pub max_yaw_deg: f64,
    /// Neck pitch limit (up/down), degrees (< 90).
    pub max_pitch_deg: f64,
    /// Neck roll limit, degrees (≤ 179; the last rotation of the decomposition, so it may
    /// pass ±90°: the head upside down).
    pub max_roll_deg: f64,
    /// Smallest rotation angle of a move, degrees.
    pub min_move_deg: f64,
    /// Fraction of the moving time spent in pauses between moves, in `[0, 0.95]`.
    pub pause_fraction: f64,
    /// Peak tremor angle per axis (yaw, pitch, roll), degrees.
    pub tremor_amplitude_deg: f64,
    /// Lowest tremor frequency, Hz.
    pub tremor_min_hz: f64,
    /// Highest tremor frequency, Hz.
    pub tremor_max_hz: f64,
    /// Peak forward/backward torso lean, degrees (positive leans forward).
    pub lean_forward_amplitude_deg: f64,
    /// Peak sideways torso lean, degrees (positive leans right).
    pub lean_side_amplitude_deg: f64,
    /// Typical lean period, s (each axis draws its own within ±30 %).
    pub lean_period_s: f64,
    /// Heading of the torso, degrees counter-clockwise from north seen from above (0 =
    /// facing magnetic north, the start orientation is then the identity).
    pub torso_heading_deg: f64,
    /// Torso length `ℓ_t`, m: from the hip pivot to the base of the neck (head pivot).
    pub torso_length_m: f64,
    /// Height of the eyes' midpoint above the neck base in the upright head, m.
    pub neck_to_eye_up_m: f64,
    /// Forward offset of the eyes' midpoint from the neck base in the upright head, m.
    pub neck_to_eye_forward_m: f64,
    /// Period of the breaks, s: a break ends every `break_every_s` after the first move
    /// (`f64::INFINITY`: no breaks; see [`crate::activity`]). Must exceed
    /// `break_s + 2 fade_in_s`.
    pub break_every_s: f64,
    /// Length of each break, s: the head perfectly still, no moves, tremor or lean.
    pub break_s: f64,
    /// Peak displacement of the body's translation per world axis, m (0: none; see
    /// [`crate::translation`]).
    pub translation_amplitude_m: f64,
    /// Lowest translation frequency, Hz.
    pub translation_min_hz: f64,
    /// Highest translation frequency, Hz.
    pub translation_max_hz: f64,
    /// Peak linear acceleration of an attached vibrating phone, m/s² (0: none; see
    /// [`crate::vibration`]).
    pub vibration_accel_m_s2: f64,
    /// Frequency of the vibration, Hz.
    pub vibration_hz: f64,
    /// Peak rotation of the vibration about the sensor's x axis, degrees.
    pub vibration_rotation_deg: f64,
}

impl Default for MotionConfig {
    /// A seated session mixing slow and fast moves: peaks 60–240 °/s, ≤ 850 °/s².
    fn default() -> Self {
        Self {
            initial_rest_s: 2.0,
            fade_in_s: 1.0,
            peak_rate_min_dps: 60.0,
            peak_rate_max_dps: 240.0,
            max_angular_accel_dps2: 850.0,
            max_yaw_deg: 90.0,
            max_pitch_deg: 40.0,
            max_roll_deg: 10.0,
            min_move_deg: 10.0,
            pause_fraction: 0.3,
            tremor_amplitude_deg: 0.05,
            tremor_min_hz: 3.0,
            tremor_max_hz: 6.0,
            lean_forward_amplitude_deg: 3.0,
            lean_side_amplitude_deg: 1.5,
            lean_period_s: 25.0,
            torso_heading_deg: 0.0,
            torso_length_m: 0.6,
            neck_to_eye_up_m: 0.12,
            neck_to_eye_forward_m: 0.08,
            break_every_s: f64::INFINITY,
            break_s: 0.0,
            translation_amplitude_m: 0.0,
            translation_min_hz: 0.3,
            translation_max_hz: 1.0,
            vibration_accel_m_s2: 0.0,
            vibration_hz: 170.0,
            vibration_rotation_deg: 0.0,
        }
    }
}

impl MotionConfig {
    /// The paper's typical slow motion: peaks 40–80 °/s, ≤ 500 °/s².
    pub fn slow() -> Self {
        Self {
            peak_rate_min_dps: 40.0,
            peak_rate_max_dps: 80.0,
            max_angular_accel_dps2: 500.0,
            ..Self::default()
        }
    }

    /// The paper's fast motion (sec. VII): turning back and forth with peaks 200–240 °/s,
    /// ≤ 850 °/s², short pauses.
    pub fn fast() -> Self {
        Self {
            peak_rate_min_dps: 200.0,
            peak_rate_max_dps: 240.0,
            max_angular_accel_dps2: 850.0,
            pause_fraction: 0.15,
            ..Self::default()
        }
    }

    /// A head that never moves (no moves, tremor or lean): still upright for the session.
    pub fn still() -> Self {
        Self { initial_rest_s: f64::INFINITY, ..Self::default() }
    }

    /// A calibration routine: the user turns the headset (in the hands or on the head)
    /// through all directions — heading all round (±179°), pitch ±80°, roll ±170°, so
    /// the sensor sees the field from every side — at 60–150 °/s with short pauses
    /// (paper sec. VI: "ask the user to spin the Rift in many directions").
    pub fn spin() -> Self {
        Self {
            peak_rate_min_dps: 60.0,
            peak_rate_max_dps: 150.0,
            max_angular_accel_dps2: 600.0,
            max_yaw_deg: 179.0,
            max_pitch_deg: 80.0,
            max_roll_deg: 170.0,
            min_move_deg: 30.0,
            pause_fraction: 0.1,
            ..Self::default()
        }
    }

    /// BROAD's medium-speed trials: peaks 80–160 °/s, ≤ 700 °/s².
    pub fn medium() -> Self {
        Self {
            peak_rate_min_dps: 80.0,
            peak_rate_max_dps: 160.0,
            max_angular_accel_dps2: 700.0,
            ..Self::default()
        }
    }

    /// BROAD's fast combined rotation and translation with breaks (trials 21–23 and 08):
    /// the [`fast`](Self::fast) head moves while the body is carried ±0.15 m per axis at
    /// 0.4–1.2 Hz (up to ~8 m/s² per axis), with a 10 s break every 40 s.
    pub fn combined() -> Self {
        Self {
            translation_amplitude_m: 0.15,
            translation_min_hz: 0.4,
            translation_max_hz: 1.2,
            break_every_s: 40.0,
            break_s: 10.0,
            ..Self::fast()
        }
    }

    /// BROAD's medium-speed combined motion (trials 28–38): [`medium`](Self::medium) head
    /// moves, the body carried ±0.2 m per axis at 0.2–0.8 Hz.
    pub fn medium_combined() -> Self {
        Self { translation_amplitude_m: 0.2, translation_min_hz: 0.2, translation_max_hz: 0.8, ..Self::medium() }
    }

    /// BROAD's phone vibration (trials 26–27): [`medium`](Self::medium) head moves with
    /// a phone vibrating on the headset at 170 Hz, 5 m/s² and 0.01° (11 °/s at the gyro).
    pub fn vibration() -> Self {
        Self { vibration_accel_m_s2: 5.0, vibration_hz: 170.0, vibration_rotation_deg: 0.01, ..Self::medium() }
    }

    /// Worst-case tremor and lean rate (°/s) and acceleration (°/s²) for these parameters,
    /// before any random draw; what is left of the rate and acceleration bounds goes to the
    /// moves.
    pub(crate) fn worst_case_other_motion(&self) -> (f64, f64) {
        use core::f64::consts::TAU;
        let fade_rate = 1.875 / self.fade_in_s;
        let fade_acceleration = 10.0 / 3.0f64.sqrt() / (self.fade_in_s * self.fade_in_s);
        let bound = |amplitude: f64, angular_frequency: f64| {
            let rate = amplitude * angular_frequency;
            (
                rate + fade_rate * amplitude,
                rate * angular_frequency + 2.0 * fade_rate * rate + fade_acceleration * amplitude,
            )
        };
        let tremor = bound(self.tremor_amplitude_deg, TAU * self.tremor_max_hz);
        let lean_frequency = TAU / (0.7 * self.lean_period_s);
        let forward = bound(self.lean_forward_amplitude_deg, lean_frequency);
        let side = bound(self.lean_side_amplitude_deg, lean_frequency);
        let rate = 3.0 * tremor.0 + forward.0 + side.0;
        let acceleration = 3.0 * tremor.1 + forward.1 + side.1;
        (rate, acceleration + rate.to_radians() * (self.peak_rate_max_dps + 0.5 * rate))
    }

    /// Checks every field; `Err` names the first bad one (`motion.<field>`).
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |field: &'static str, reason: &'static str| Err(Error::InvalidParameter { field, reason });
        if self.initial_rest_s.is_nan() || self.initial_rest_s < 0.0 {
            return bad("motion.initial_rest_s", "must be >= 0 (INFINITY for no motion)");
        }
        let positive: [(&'static str, f64); 10] = [
            ("motion.break_every_s", if self.break_every_s == f64::INFINITY { 1.0 } else { self.break_every_s }),
            ("motion.translation_min_hz", self.translation_min_hz),
            ("motion.vibration_hz", self.vibration_hz),
            ("motion.fade_in_s", self.fade_in_s),
            ("motion.peak_rate_max_dps", self.peak_rate_max_dps),
            ("motion.max_angular_accel_dps2", self.max_angular_accel_dps2),
            ("motion.tremor_min_hz", self.tremor_min_hz),
            ("motion.tremor_max_hz", self.tremor_max_hz),
            ("motion.lean_period_s", self.lean_period_s),
            ("motion.min_move_deg", self.min_move_deg),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return bad(field, "must be finite and > 0");
            }
        }
        let non_negative: [(&'static str, f64); 14] = [
            ("motion.break_s", self.break_s),
            ("motion.translation_amplitude_m", self.translation_amplitude_m),
            ("motion.vibration_accel_m_s2", self.vibration_accel_m_s2),
            ("motion.vibration_rotation_deg", self.vibration_rotation_deg),
            ("motion.peak_rate_min_dps", self.peak_rate_min_dps),
            ("motion.max_yaw_deg", self.max_yaw_deg),
            ("motion.max_pitch_deg", self.max_pitch_deg),
            ("motion.max_roll_deg", self.max_roll_deg),
            ("motion.tremor_amplitude_deg", self.tremor_amplitude_deg),
            ("motion.lean_forward_amplitude_deg", self.lean_forward_amplitude_deg),
            ("motion.lean_side_amplitude_deg", self.lean_side_amplitude_deg),
            ("motion.torso_length_m", self.torso_length_m),
            ("motion.neck_to_eye_up_m", self.neck_to_eye_up_m.abs()),
            ("motion.neck_to_eye_forward_m", self.neck_to_eye_forward_m.abs()),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return bad(field, "must be finite and >= 0");
            }
        }
        if !self.torso_heading_deg.is_finite() {
            return bad("motion.torso_heading_deg", "must be finite");
        }
        if self.peak_rate_min_dps > self.peak_rate_max_dps {
            return bad("motion.peak_rate_min_dps", "must be <= peak_rate_max_dps");
        }
        if self.translation_min_hz > self.translation_max_hz {
            return bad("motion.translation_min_hz", "must be <= translation_max_hz");
        }
        if self.break_every_s.is_finite() && self.break_every_s <= self.break_s + 2.0 * self.fade_in_s {
            return bad("motion.break_every_s", "must exceed break_s + 2 fade_in_s");
        }
        if self.tremor_min_hz > self.tremor_max_hz {
            return bad("motion.tremor_min_hz", "must be <= tremor_max_hz");
        }
        if self.max_yaw_deg > 179.0 {
            return bad("motion.max_yaw_deg", "must be <= 179");
        }
        if self.max_pitch_deg > 80.0 {
            return bad("motion.max_pitch_deg", "must be <= 80");
        }
        if self.max_roll_deg > 179.0 {
            return bad("motion.max_roll_deg", "must be <= 179");
        }
        if !(0.0..=0.95).contains(&self.pause_fraction) {
            return bad("motion.pause_fraction", "must be in [0, 0.95]");
        }
        let (rate, acceleration) = self.worst_case_other_motion();
        if rate >= 0.5 * self.peak_rate_max_dps {
            return bad("motion.tremor_amplitude_deg", "tremor and lean use over half of peak_rate_max_dps");
        }
        if acceleration >= 0.8 * self.max_angular_accel_dps2 {
            return bad(
                "motion.tremor_amplitude_deg",
                "tremor and lean use over 80 % of max_angular_accel_dps2",
            );
        }
        Ok(())
    }
}
