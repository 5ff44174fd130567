//! The text format of a gyro calibration (eq. 4's `K` and the bias table `b(T)`; see
//! [`super`] for the model and [`super::bias_table`] for the table).
//!
//! # Text format
//! [`GyroCalibration::to_text`] / [`GyroCalibration::from_text`] save and load the
//! calibration (not the rest-detection parameters or state). Version 1, line oriented,
//! ASCII, values separated by white space, numbers as Rust writes `f64` with `{:?}` (the
//! shortest text that reads back to the same value, so a round trip is exact):
//!
//! ```text
//! otolith-gyro-calibration 1
//! scale K00 K01 K02 K10 K11 K12 K20 K21 K22      (K row by row)
//! temperature_min_c -10.0
//! bin_width_c 1.0
//! bin_count 64
//! no_temperature bx by bz weight_s               (optional, at most once)
//! bin T bx by bz weight_s                        (one per filled bin, any order)
//! end
//! ```
//!
//! The lines must come in this order. `T` is the node's temperature, °C, and selects its
//! bin; biases are rad/s, weights seconds (> 0). Empty lines and lines starting with `#`
//! are ignored. Anything else — a missing or repeated line, a wrong
//! count of values, a value that is not a finite number, a bin outside the table or given
//! twice, a singular `K`, text after `end` — is an [`Error::Parse`]; reading never panics.
//! Reading ([`GyroCalibration::from_text`]) and writing into any [`core::fmt::Write`]
//! ([`GyroCalibration::write_text`]) work without `alloc`; `to_text` needs it.

use super::{BiasBin, BiasEstimate, GyroCalibration, GyroCalibrationParams, MAX_BIN_COUNT};
use crate::Error;
use core::fmt;
use nalgebra::{Matrix3, Vector3};

/// First word of the text format's header line.
pub const TEXT_HEADER: &str = "otolith-gyro-calibration";

/// Version of the text format written by [`GyroCalibration::to_text`].
pub const TEXT_VERSION: u32 = 1;

impl GyroCalibration {
    /// Writes the calibration in the text format of the module docs (version 1).
    pub fn write_text<W: fmt::Write>(&self, out: &mut W) -> fmt::Result {
        writeln!(out, "{TEXT_HEADER} {TEXT_VERSION}")?;
        out.write_str("scale")?;
        for r in 0..3 {
            for c in 0..3 {
                write!(out, " {:?}", self.scale[(r, c)])?;
            }
        }
        out.write_str("\n")?;
        writeln!(out, "temperature_min_c {:?}", self.params.temperature_min_c)?;
        writeln!(out, "bin_width_c {:?}", self.params.bin_width_c)?;
        writeln!(out, "bin_count {}", self.params.bin_count)?;
        if let Some(e) = self.no_temperature_bias() {
            writeln!(
                out,
                "no_temperature {:?} {:?} {:?} {:?}",
                e.bias.x, e.bias.y, e.bias.z, e.weight_s
            )?;
        }
        for bin in self.bias_bins() {
            writeln!(
                out,
                "bin {:?} {:?} {:?} {:?} {:?}",
                bin.temperature_c, bin.bias.x, bin.bias.y, bin.bias.z, bin.weight_s
            )?;
        }
        out.write_str("end\n")
    }

    /// The calibration in the text format of the module docs (version 1).
    #[cfg(feature = "alloc")]
    pub fn to_text(&self) -> alloc::string::String {
        let mut text = alloc::string::String::new();
        // Writing into a String cannot fail.
        let _ = self.write_text(&mut text);
        text
    }

    /// Reads a calibration written by [`GyroCalibration::to_text`]: `K`, the table layout
    /// and the bias estimates; the rest-detection parameters are the defaults. Malformed
    /// text is an [`Error::Parse`].
    pub fn from_text(text: &str) -> Result<Self, Error> {
        Self::from_text_with_params(text, GyroCalibrationParams::default())
    }

    /// As [`GyroCalibration::from_text`], with the rest-detection and learning parameters
    /// of `params`; its table layout (`temperature_min_c`, `bin_width_c`, `bin_count`) is
    /// replaced by the text's. Invalid `params` are an [`Error::InvalidParameter`].
    pub fn from_text_with_params(text: &str, params: GyroCalibrationParams) -> Result<Self, Error> {
        params.validate()?;
        let parse = |reason| Error::Parse { reason };
        let mut lines = text
            .lines()
            .map(str::trim)
            .filter(|line| !line.is_empty() && !line.starts_with('#'));

        let header = lines.next().ok_or(parse("empty text"))?;
        let mut words = header.split_ascii_whitespace();
        if words.next() != Some(TEXT_HEADER) {
            return Err(parse("not an otolith gyro calibration (wrong header)"));
        }
        match (words.next(), words.next()) {
            (Some("1"), None) => {}
            (Some(_), None) => return Err(parse("unsupported format version")),
            _ => return Err(parse("header must be `otolith-gyro-calibration <version>`")),
        }

        let k: [f64; 9] = keyed_numbers(lines.next(), "scale")?;
        let [temperature_min_c] = keyed_numbers(lines.next(), "temperature_min_c")?;
        let [bin_width_c] = keyed_numbers(lines.next(), "bin_width_c")?;
        let bin_count = keyed_count(lines.next(), "bin_count")?;
        let params = GyroCalibrationParams {
            temperature_min_c,
            bin_width_c,
            bin_count,
            ..params
        };
        params
            .validate()
            .map_err(|_| parse("invalid table layout"))?;
        let mut calibration = Self::new(params)?;
        calibration
            .set_scale(Matrix3::from_row_slice(&k))
            .map_err(|_| parse("scale matrix is not finite, singular or ill-conditioned"))?;

        let mut taken = [false; MAX_BIN_COUNT];
        let mut seen_no_temperature = false;
        let mut seen_bin = false;
        loop {
            let line = lines
                .next()
                .ok_or(parse("missing `end` line (truncated?)"))?;
            let key = line.split_ascii_whitespace().next().unwrap_or("");
            match key {
                "end" => {
                    if line != "end" {
                        return Err(parse("`end` takes no values"));
                    }
                    break;
                }
                "no_temperature" => {
                    if seen_no_temperature || seen_bin {
                        return Err(parse("`no_temperature` repeated or after a `bin` line"));
                    }
                    seen_no_temperature = true;
                    let [x, y, z, weight_s] = keyed_numbers(Some(line), "no_temperature")?;
                    calibration
                        .set_no_temperature_bias(Some(BiasEstimate {
                            bias: Vector3::new(x, y, z),
                            weight_s,
                        }))
                        .map_err(|_| parse("no_temperature weight must be > 0"))?;
                }
                "bin" => {
                    seen_bin = true;
                    let [temperature_c, x, y, z, weight_s] = keyed_numbers(Some(line), "bin")?;
                    let bin = BiasBin {
                        temperature_c,
                        bias: Vector3::new(x, y, z),
                        weight_s,
                    };
                    let i = calibration.check_bin(&bin).map_err(parse)?;
                    if taken[i] {
                        return Err(parse("two `bin` lines fall in the same bin"));
                    }
                    taken[i] = true;
                    calibration.put_bin(i, bin);
                }
                _ => return Err(parse("unexpected line")),
            }
        }
        if lines.next().is_some() {
            return Err(parse("text after the `end` line"));
        }
        Ok(calibration)
    }
}

/// The `N` finite numbers of a line `key v1 … vN`.
fn keyed_numbers<const N: usize>(line: Option<&str>, key: &'static str) -> Result<[f64; N], Error> {
    let parse = |reason| Error::Parse { reason };
    let line = line.ok_or(parse("text ends early (truncated?)"))?;
    let mut words = line.split_ascii_whitespace();
    if words.next() != Some(key) {
        return Err(parse("missing line or lines out of order"));
    }
    let mut values = [0.0; N];
    for value in values.iter_mut() {
        let word = words.next().ok_or(parse("too few values on a line"))?;
        *value = word
            .parse::<f64>()
            .map_err(|_| parse("value is not a number"))?;
        if !value.is_finite() {
            return Err(parse("value is not finite"));
        }
    }
    if words.next().is_some() {
        return Err(parse("too many values on a line"));
    }
    Ok(values)
}

/// The count of a line `key n`.
fn keyed_count(line: Option<&str>, key: &'static str) -> Result<usize, Error> {
    let parse = |reason| Error::Parse { reason };
    let line = line.ok_or(parse("text ends early (truncated?)"))?;
    let mut words = line.split_ascii_whitespace();
    if words.next() != Some(key) {
        return Err(parse("missing line or lines out of order"));
    }
    let count = words
        .next()
        .ok_or(parse("too few values on a line"))?
        .parse::<usize>()
        .map_err(|_| parse("count is not a whole number"))?;
    if words.next().is_some() {
        return Err(parse("too many values on a line"));
    }
    Ok(count)
}

