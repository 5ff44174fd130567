//! One output of the live loop, as every sink receives it, and its JSON line.

use crate::output_frame::OutputFrame;
use otolith::Diagnostics;
use std::fmt::Write as _;
use std::time::Instant;

/// A tracked sample in the output frame, with the time it arrived.
#[derive(Debug, Clone, Copy)]
pub struct Pose {
    /// Sample time, s (device clock, or arrival time for streams without one).
    pub t_s: f64,
    /// When the sample's bytes arrived (for latency).
    pub arrival: Instant,
    /// The convention of `quaternion`, `predicted` and `position`.
    pub frame: OutputFrame,
    /// `world_from_head` in the output frame, w first.
    pub quaternion: [f64; 4],
    /// The predicted orientation (with `--predict`), same frame.
    pub predicted: Option<[f64; 4]>,
    /// Head position, m, in the output frame (with a position model).
    pub position: Option<[f64; 3]>,
    /// opentrack's yaw, pitch, roll, degrees (of the predicted orientation when predicting).
    pub opentrack_angles_deg: [f64; 3],
    /// opentrack's x, y, z, cm.
    pub opentrack_position_cm: [f64; 3],
    /// The tracker's diagnostics of this sample.
    pub diagnostics: Diagnostics,
    /// Magnetometer calibrations the tracker accepted so far (its running count).
    pub mag_calibrations: u64,
}

fn number(out: &mut String, v: f64) {
    if v.is_finite() {
        // Display of f64 is the shortest text that reads back to the same value.
        let _ = write!(out, "{v}");
    } else {
        out.push_str("null");
    }
}

fn array(out: &mut String, values: &[f64]) {
    out.push('[');
    for (i, &v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        number(out, v);
    }
    out.push(']');
}

impl Pose {
    /// Appends the JSON object of this pose (one line, no newline) to `out`.
    pub fn write_json(&self, out: &mut String) {
        out.push_str("{\"t_s\":");
        number(out, self.t_s);
        out.push_str(",\"frame\":\"");
        out.push_str(self.frame.name());
        out.push_str("\",\"quaternion\":");
        array(out, &self.quaternion);
        if let Some(p) = &self.predicted {
            out.push_str(",\"predicted\":");
            array(out, p);
        }
        if let Some(p) = &self.position {
            out.push_str(",\"position\":");
            array(out, p);
        }
        let d = &self.diagnostics;
        let _ = write!(
            out,
            ",\"diagnostics\":{{\"sample_skipped\":{},\"gyro_rejected\":{},\"accel_rejected\":{},\"mag_rejected\":{},\
             \"at_rest\":{},\"tilt_error_rad\":",
            d.sample_skipped, d.gyro_rejected, d.accel_rejected, d.mag_rejected, d.at_rest
        );
        number(out, d.tilt_error_rad);
        out.push_str(",\"yaw_error_rad\":");
        number(out, d.yaw_error_rad);
        let _ = write!(out, ",\"mag_reference_count\":{},\"mag_calibrations\":{}}}}}", d.mag_reference_count, self.mag_calibrations);
    }
}
