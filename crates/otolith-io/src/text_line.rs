//! Text lines in the recording CSV format (docs/recording-format.md), as a microcontroller
//! or a phone sends them over serial or UDP.
//!
//! The format's rules are the core's (`otolith::recording`, the only parser of the format):
//! columns found by name from a header line (or given with `--columns`), an unknown name is
//! an error, every row has as many cells as the header, the three mag cells all numbers or
//! all empty, blank lines and `#` comments ignored. A stream adds two things: the
//! firmware's units, declared once ([`Units`]), are converted to SI here; and a header
//! without `t_s` is allowed — each sample is then stamped with its arrival time by the loop.

use otolith::recording::{is_ignored, Column, HeaderError, Layout, LineError};
use otolith::Sample;

/// The units a firmware writes, converted to SI at parse time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Units {
    /// Seconds per unit of the time column.
    pub time_s: f64,
    /// rad/s per unit of the gyro columns.
    pub gyro_rad_s: f64,
    /// m/s² per unit of the accel columns.
    pub accel_mps2: f64,
    /// µT per unit of the mag columns.
    pub mag_ut: f64,
}

impl Default for Units {
    fn default() -> Self {
        Self { time_s: 1.0, gyro_rad_s: 1.0, accel_mps2: 1.0, mag_ut: 1.0 }
    }
}

impl Units {
    /// Parses `gyro=dps,accel=g,mag=gauss,time=ms` (any subset; SI for what is not named).
    /// Known units: time `s|ms|us`, gyro `rad/s|dps`, accel `m/s2|g`, mag `uT|gauss|mG|nT`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut units = Self::default();
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, unit) = item.split_once('=').ok_or_else(|| format!("--units wants NAME=UNIT, got {item:?}"))?;
            let value = match (name.trim(), unit.trim()) {
                ("time", "s") => 1.0,
                ("time", "ms") => 1e-3,
                ("time", "us") => 1e-6,
                ("gyro", "rad/s") => 1.0,
                ("gyro", "dps") | ("gyro", "deg/s") => std::f64::consts::PI / 180.0,
                ("accel", "m/s2") => 1.0,
                ("accel", "g") => otolith::STANDARD_GRAVITY,
                ("mag", "uT") => 1.0,
                ("mag", "gauss") => 100.0,
                ("mag", "mG") => 0.1,
                ("mag", "nT") => 1e-3,
                (n, u) => return Err(format!("--units: unknown unit {u:?} for {n:?} (time s|ms|us, gyro rad/s|dps, accel m/s2|g, mag uT|gauss|mG|nT)")),
            };
            match name.trim() {
                "time" => units.time_s = value,
                "gyro" => units.gyro_rad_s = value,
                "accel" => units.accel_mps2 = value,
                _ => units.mag_ut = value,
            }
        }
        Ok(units)
    }

    fn apply(&self, sample: &mut Sample) {
        sample.t_s *= self.time_s;
        sample.gyro *= self.gyro_rad_s;
        sample.accel *= self.accel_mps2;
        if let Some(mag) = sample.mag.as_mut() {
            *mag *= self.mag_ut;
        }
    }
}

/// The header of a stream: the core's layout, and whether rows carry their own time.
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    layout: Layout,
    has_time: bool,
}

/// Prefix that gives a time-less row the `t_s` cell the core's layout expects.
const NO_TIME: &str = "0,";

fn header_error(error: &HeaderError, line: &str) -> String {
    match error {
        HeaderError::UnknownName { text } => format!("unknown column name {:?}", line.get(text.clone()).unwrap_or("")),
        other => other.to_string(),
    }
}

impl Columns {
    /// Reads a header line; `t_s` may be absent.
    pub fn parse(header: &str) -> Result<Self, String> {
        match Layout::from_header(header) {
            Ok(layout) => Ok(Self { layout, has_time: true }),
            Err(HeaderError::Missing(Column::TimeS)) => {
                let with_time = format!("t_s,{}", header.trim());
                Layout::from_header(&with_time)
                    .map(|layout| Self { layout, has_time: false })
                    .map_err(|e| header_error(&e, &with_time))
            }
            Err(e) => Err(header_error(&e, header)),
        }
    }

    /// Whether rows carry their own time.
    pub fn has_time(&self) -> bool {
        self.has_time
    }
}

/// What one text line is.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// Blank or a comment.
    Ignored,
    /// A sample; `t_s` is NaN when the row has no time column (stamp it on arrival).
    Sample(Sample),
}

fn line_error(error: &LineError) -> String {
    match error.column() {
        Some(column) => format!("column '{}' {error}", column.name()),
        None => error.to_string(),
    }
}

/// Parses one data line with the given columns and units; `complete` is false for a last
/// line cut off by the end of its input. `scratch` is reused between calls.
pub fn parse_line(line: &str, complete: bool, columns: &Columns, units: &Units, scratch: &mut String) -> Result<Line, String> {
    if is_ignored(line) {
        return Ok(Line::Ignored);
    }
    let mut sample = if columns.has_time {
        columns.layout.parse_line(line, complete)
    } else {
        scratch.clear();
        scratch.push_str(NO_TIME);
        scratch.push_str(line);
        columns.layout.parse_line(scratch, complete)
    }
    .map_err(|e| line_error(&e))?;
    if !columns.has_time {
        sample.t_s = f64::NAN;
    }
    units.apply(&mut sample);
    Ok(Line::Sample(sample))
}

/// Reads a stream of lines: the first non-blank, non-comment line is the header unless the
/// columns were given. Bytes are split into lines here, so partial lines across reads are
/// joined; a line longer than `MAX_LINE` bytes (a stream without newlines, garbage) is
/// dropped and counted.
#[derive(Debug, Clone)]
pub struct LineReader {
    columns: Option<Columns>,
    units: Units,
    partial: Vec<u8>,
    scratch: String,
    overlong: bool,
    /// Lines that could not be used (malformed, overlong, not UTF-8).
    pub malformed: u64,
    /// The last error, for the message of the caller.
    pub last_error: Option<String>,
}

/// Longest line accepted, bytes.
pub const MAX_LINE: usize = 1024;

impl LineReader {
    /// A reader with optional fixed columns.
    pub fn new(columns: Option<Columns>, units: Units) -> Self {
        Self { columns, units, partial: Vec::new(), scratch: String::new(), overlong: false, malformed: 0, last_error: None }
    }

    /// Whether rows carry their own time (unknown until the header arrived).
    pub fn has_time(&self) -> Option<bool> {
        self.columns.as_ref().map(Columns::has_time)
    }

    /// One line (without its terminator); `complete` is false for a last line cut off by
    /// the end of its input.
    pub fn line(&mut self, line: &str, complete: bool) -> Option<Sample> {
        match &self.columns {
            None => {
                let text = line.trim();
                if text.is_empty() || text.starts_with('#') {
                    return None;
                }
                match Columns::parse(text) {
                    Ok(columns) => self.columns = Some(columns),
                    Err(error) => self.fail(format!("header: {error}")),
                }
                None
            }
            Some(columns) => match parse_line(line, complete, columns, &self.units, &mut self.scratch) {
                Ok(Line::Sample(sample)) => Some(sample),
                Ok(Line::Ignored) => None,
                Err(error) => {
                    self.fail(error);
                    None
                }
            },
        }
    }

    fn fail(&mut self, error: String) {
        self.malformed += 1;
        self.last_error = Some(error);
    }

    /// Feeds raw bytes; calls `emit` for each sample of the complete lines among them.
    pub fn push_bytes(&mut self, bytes: &[u8], mut emit: impl FnMut(Sample)) {
        for &byte in bytes {
            if byte == b'\n' || byte == b'\r' {
                let line = std::mem::take(&mut self.partial);
                if self.overlong {
                    self.overlong = false;
                    self.fail(format!("line longer than {MAX_LINE} bytes"));
                } else if !line.is_empty() {
                    match std::str::from_utf8(&line) {
                        Ok(text) => {
                            if let Some(sample) = self.line(text, true) {
                                emit(sample);
                            }
                        }
                        Err(_) => self.fail("not UTF-8 text".into()),
                    }
                }
            } else if self.partial.len() >= MAX_LINE {
                self.overlong = true;
                self.partial.clear();
            } else if !self.overlong {
                self.partial.push(byte);
            }
        }
    }

    /// Feeds one datagram: its lines are complete even without a final newline.
    pub fn push_datagram(&mut self, bytes: &[u8], mut emit: impl FnMut(Sample)) {
        self.push_bytes(bytes, &mut emit);
        self.push_bytes(b"\n", emit);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_convert_to_si() {
        let units = Units::parse("gyro=dps,accel=g,time=ms").unwrap();
        let columns = Columns::parse("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z").unwrap();
        let Line::Sample(s) = parse_line("1000,180,0,0,0,0,1", true, &columns, &units, &mut String::new()).unwrap() else { panic!() };
        assert!((s.t_s - 1.0).abs() < 1e-12);
        assert!((s.gyro.x - std::f64::consts::PI).abs() < 1e-12);
        assert!((s.accel.z - otolith::STANDARD_GRAVITY).abs() < 1e-12);
    }

    #[test]
    fn rows_without_time_are_stamped_later() {
        let columns = Columns::parse("gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z").unwrap();
        assert!(!columns.has_time());
        let Line::Sample(s) = parse_line("1,2,3,0,0,9.8", true, &columns, &Units::default(), &mut String::new()).unwrap() else { panic!() };
        assert!(s.t_s.is_nan() && s.gyro.z == 3.0);
        assert!(Columns::parse("gyro_x,gyro_y,accel_x,accel_y,accel_z").is_err());
        assert!(Columns::parse("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,mag_X").unwrap_err().contains("mag_X"));
    }

    #[test]
    fn partial_lines_join_and_garbage_is_counted() {
        let mut reader = LineReader::new(None, Units::default());
        let mut samples = Vec::new();
        reader.push_bytes(b"t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0.0,0,0,", |s| samples.push(s));
        reader.push_bytes(b"0,0,0,9.8\n\xff\xfe\n1,2\n", |s| samples.push(s));
        assert_eq!(samples.len(), 1);
        assert_eq!(reader.malformed, 2);
        reader.push_bytes(&[b'x'; 5000], |s| samples.push(s));
        reader.push_bytes(b"\n0.001,0,0,0,0,0,9.8\n", |s| samples.push(s));
        assert_eq!((samples.len(), reader.malformed), (2, 3));
    }
}
