//! Text lines in the recording CSV format (docs/recording-format.md), as a microcontroller
//! or a phone sends them over serial or UDP.
//!
//! The same rules as the file reader: columns found by name from a header line (or given
//! with `--columns`), an unknown name is an error, every row has as many cells as the
//! header, numbers finite, the three mag cells all present or all empty, an empty
//! `temperature_c` means no reading, blank lines and `#` comments ignored. A stream adds
//! two things: the firmware's units, declared once ([`Units`]), are converted to SI here;
//! and without a `t_s` column the caller stamps each sample with its arrival time.

use otolith::{Sample, Vector3};

/// Every column name the format knows, in the file writer's order.
pub const COLUMNS: [&str; 11] = [
    "t_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "mag_x", "mag_y", "mag_z", "temperature_c",
];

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
}

/// Where each known column sits in a row.
#[derive(Debug, Clone, PartialEq)]
pub struct Columns {
    positions: [Option<usize>; COLUMNS.len()],
    cells: usize,
}

impl Columns {
    /// Reads a header line.
    pub fn parse(header: &str) -> Result<Self, String> {
        let mut positions = [None; COLUMNS.len()];
        let names: Vec<&str> = header.trim().split(',').map(str::trim).collect();
        for (i, name) in names.iter().enumerate() {
            let k = COLUMNS.iter().position(|c| c == name).ok_or_else(|| format!("unknown column {name:?}"))?;
            if positions[k].replace(i).is_some() {
                return Err(format!("column {name:?} appears twice"));
            }
        }
        let missing: Vec<&str> = (1..7).filter(|&k| positions[k].is_none()).map(|k| COLUMNS[k]).collect();
        if !missing.is_empty() {
            return Err(format!("header lacks required column(s) {}", missing.join(", ")));
        }
        let mags = (7..10).filter(|&k| positions[k].is_some()).count();
        if mags != 0 && mags != 3 {
            return Err("mag columns must be all three or none".into());
        }
        Ok(Self { positions, cells: names.len() })
    }

    /// Whether rows carry their own time.
    pub fn has_time(&self) -> bool {
        self.positions[0].is_some()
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

fn number(cells: &[&str], at: usize, name: &str) -> Result<f64, String> {
    let cell = cells[at].trim();
    match cell.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("column '{name}': {cell:?} is not a finite number")),
    }
}

/// Parses one data line with the given columns and units.
pub fn parse_line(line: &str, columns: &Columns, units: &Units) -> Result<Line, String> {
    let text = line.trim();
    if text.is_empty() || text.starts_with('#') {
        return Ok(Line::Ignored);
    }
    let cells: Vec<&str> = text.split(',').collect();
    if cells.len() != columns.cells {
        return Err(format!("has {} cells, the header has {}", cells.len(), columns.cells));
    }
    let p = &columns.positions;
    let get = |k: usize| number(&cells, p[k].expect("required column"), COLUMNS[k]);
    let t_s = match p[0] {
        Some(_) => get(0)? * units.time_s,
        None => f64::NAN,
    };
    let gyro = Vector3::new(get(1)?, get(2)?, get(3)?) * units.gyro_rad_s;
    let accel = Vector3::new(get(4)?, get(5)?, get(6)?) * units.accel_mps2;
    let mut sample = Sample::new(t_s, gyro, accel);
    if p[7].is_some() {
        let empty = (7..10).filter(|&k| cells[p[k].expect("mag column")].trim().is_empty()).count();
        match empty {
            0 => sample = sample.with_mag(Vector3::new(get(7)?, get(8)?, get(9)?) * units.mag_ut),
            3 => {}
            _ => return Err("mag cells must be all present or all empty".into()),
        }
    }
    if let Some(at) = p[10] {
        if !cells[at].trim().is_empty() {
            sample = sample.with_temperature_c(get(10)?);
        }
    }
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
        Self { columns, units, partial: Vec::new(), overlong: false, malformed: 0, last_error: None }
    }

    /// Whether rows carry their own time (unknown until the header arrived).
    pub fn has_time(&self) -> Option<bool> {
        self.columns.as_ref().map(Columns::has_time)
    }

    /// One complete line (without its terminator).
    pub fn line(&mut self, line: &str) -> Option<Sample> {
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
            Some(columns) => match parse_line(line, columns, &self.units) {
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
                            if let Some(sample) = self.line(text) {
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
        let Line::Sample(s) = parse_line("1000,180,0,0,0,0,1", &columns, &units).unwrap() else { panic!() };
        assert!((s.t_s - 1.0).abs() < 1e-12);
        assert!((s.gyro.x - std::f64::consts::PI).abs() < 1e-12);
        assert!((s.accel.z - otolith::STANDARD_GRAVITY).abs() < 1e-12);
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
