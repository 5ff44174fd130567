//! The recording CSV format (`docs/recording-format.md`), one line at a time.
//!
//! A recording is UTF-8 text: a header line naming the columns, then one sample per line,
//! in SI units (`t_s` s, `gyro_*` rad/s, `accel_*` m/s², `mag_*` µT, `temperature_c` °C).
//! This module is the only parser of that format: the Python reader, the live stream and
//! the C example all go through it. It is pure computation over `&str` (no I/O, no
//! allocation), so that it can be fuzzed and run without `std`.
//!
//! A field is a plain decimal or scientific number (`-1.25`, `.5`, `3e-4`), `nan`, or empty
//! (no reading). Anything else — `inf`, `0_1`, `1_000`, non-ASCII digits, hex — is not a
//! number. A line is complete only when it ends with a newline: the caller passes
//! `complete = false` for a last line cut off by the end of the file, since `26` may be what
//! is left of `26.97`.

use crate::Sample;
use core::fmt;
use core::ops::Range;
use nalgebra::Vector3;

/// A column of the recording format, by its name in the header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(missing_docs)] // the names say it: see `Column::name`
pub enum Column {
    TimeS,
    GyroX,
    GyroY,
    GyroZ,
    AccelX,
    AccelY,
    AccelZ,
    MagX,
    MagY,
    MagZ,
    TemperatureC,
}

/// Number of known columns (a header has at most this many cells).
pub const COLUMN_COUNT: usize = 11;

impl Column {
    /// Every column, in the canonical order written by the writers.
    pub const ALL: [Column; COLUMN_COUNT] = [
        Column::TimeS,
        Column::GyroX,
        Column::GyroY,
        Column::GyroZ,
        Column::AccelX,
        Column::AccelY,
        Column::AccelZ,
        Column::MagX,
        Column::MagY,
        Column::MagZ,
        Column::TemperatureC,
    ];
    /// The columns every recording has.
    pub const REQUIRED: [Column; 7] = [
        Column::TimeS,
        Column::GyroX,
        Column::GyroY,
        Column::GyroZ,
        Column::AccelX,
        Column::AccelY,
        Column::AccelZ,
    ];
    /// The magnetometer group: all three or none.
    pub const MAG: [Column; 3] = [Column::MagX, Column::MagY, Column::MagZ];

    /// The column's name in a header.
    pub const fn name(self) -> &'static str {
        match self {
            Column::TimeS => "t_s",
            Column::GyroX => "gyro_x",
            Column::GyroY => "gyro_y",
            Column::GyroZ => "gyro_z",
            Column::AccelX => "accel_x",
            Column::AccelY => "accel_y",
            Column::AccelZ => "accel_z",
            Column::MagX => "mag_x",
            Column::MagY => "mag_y",
            Column::MagZ => "mag_z",
            Column::TemperatureC => "temperature_c",
        }
    }

    /// The column named `name` (exactly, case-sensitive), if any.
    pub fn from_name(name: &str) -> Option<Column> {
        Column::ALL.into_iter().find(|c| c.name() == name)
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// What is wrong with a header line. Cell ranges are byte ranges into the line given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum HeaderError {
    /// Cell number `cell` (from 0) is empty.
    EmptyName {
        /// Cell number, from 0.
        cell: usize,
    },
    /// A name that is not a column of the format.
    UnknownName {
        /// Byte range of the name in the line.
        text: Range<usize>,
    },
    /// A column named twice.
    Duplicate(Column),
    /// A required column is absent.
    Missing(Column),
    /// Some but not all of `mag_x, mag_y, mag_z`; the first absent one.
    IncompleteMag(Column),
}

impl fmt::Display for HeaderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HeaderError::EmptyName { cell } => write!(f, "header cell {} is empty", cell + 1),
            HeaderError::UnknownName { .. } => write!(f, "unknown column name"),
            HeaderError::Duplicate(c) => write!(f, "column '{}' appears twice in the header", c.name()),
            HeaderError::Missing(c) => write!(f, "header lacks required column '{}'", c.name()),
            HeaderError::IncompleteMag(c) => {
                write!(f, "header has some of mag_x, mag_y, mag_z but not '{}'", c.name())
            }
        }
    }
}

/// What is wrong with a data line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LineError {
    /// The line has `found` cells, the header `expected`.
    CellCount {
        /// Cells on the line.
        found: usize,
        /// Cells in the header.
        expected: usize,
    },
    /// The file ends inside this line (no final newline): it may have been cut off.
    Truncated,
    /// A cell that is not a number; `text` is its byte range in the line.
    NotANumber {
        /// The cell's column.
        column: Column,
        /// Byte range of the cell in the line.
        text: Range<usize>,
    },
    /// An empty cell in a column that needs a number.
    Empty(Column),
    /// `nan` in a column that needs a finite number.
    Nan(Column),
    /// A number too large for a 64-bit float.
    Overflow(Column),
    /// One or two of the three mag cells empty (or `nan`); names the first empty one.
    PartialMag(Column),
}

impl LineError {
    /// The column at fault, when there is one.
    pub fn column(&self) -> Option<Column> {
        match self {
            LineError::CellCount { .. } | LineError::Truncated => None,
            LineError::NotANumber { column, .. } => Some(*column),
            LineError::Empty(c) | LineError::Nan(c) | LineError::Overflow(c) | LineError::PartialMag(c) => {
                Some(*c)
            }
        }
    }
}

impl fmt::Display for LineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LineError::CellCount { found, expected } => {
                write!(f, "has {found} cells, the header has {expected}")
            }
            LineError::Truncated => {
                write!(f, "truncated last line: the file ends without a newline (was the recording cut off?)")
            }
            LineError::NotANumber { .. } => write!(
                f,
                "is not a number (a field is a plain decimal or scientific number, nan, or empty)"
            ),
            LineError::Empty(_) => write!(f, "is empty; this column needs a finite number on every row"),
            LineError::Nan(_) => write!(f, "is nan; this column needs a finite number on every row"),
            LineError::Overflow(_) => write!(f, "is too large for a 64-bit number (not finite)"),
            LineError::PartialMag(_) => {
                write!(f, "mag_x, mag_y, mag_z must be all empty (no reading) or all numbers")
            }
        }
    }
}

/// True for a line that carries nothing: blank, or a `#` comment.
pub fn is_ignored(line: &str) -> bool {
    let line = line.trim();
    line.is_empty() || line.starts_with('#')
}

/// The columns of a recording, as found in its header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// The column of each cell; `cells` of them are used.
    column_at: [Column; COLUMN_COUNT],
    cells: usize,
    present: [bool; COLUMN_COUNT],
}

/// A cell's value: a number, `nan`, or empty.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Field {
    Number(f64),
    Nan,
    Empty,
}

impl Layout {
    /// Reads a header line (its trailing newline, `\r` and a UTF-8 BOM are ignored).
    pub fn from_header(line: &str) -> Result<Layout, HeaderError> {
        let line = line.strip_prefix('\u{feff}').unwrap_or(line);
        let mut layout = Layout { column_at: [Column::TimeS; COLUMN_COUNT], cells: 0, present: [false; COLUMN_COUNT] };
        for (cell, range) in cells(line).enumerate() {
            let name = line[range.clone()].trim();
            if name.is_empty() {
                return Err(HeaderError::EmptyName { cell });
            }
            let column = Column::from_name(name).ok_or(HeaderError::UnknownName { text: trimmed(line, range) })?;
            if layout.present[column.index()] {
                return Err(HeaderError::Duplicate(column));
            }
            // Every known name appears at most once, so a valid header has at most
            // COLUMN_COUNT cells and this index is in range.
            layout.present[column.index()] = true;
            layout.column_at[cell] = column;
            layout.cells = cell + 1;
        }
        if let Some(&missing) = Column::REQUIRED.iter().find(|c| !layout.present[c.index()]) {
            return Err(HeaderError::Missing(missing));
        }
        let mag = Column::MAG.map(|c| layout.present[c.index()]);
        if mag.contains(&true) {
            if let Some(&absent) = Column::MAG.iter().find(|c| !layout.present[c.index()]) {
                return Err(HeaderError::IncompleteMag(absent));
            }
        }
        Ok(layout)
    }

    /// Number of cells per line.
    pub fn cells(&self) -> usize {
        self.cells
    }

    /// True when the header has this column.
    pub fn has(&self, column: Column) -> bool {
        self.present[column.index()]
    }

    /// The header's columns, in its order.
    pub fn columns(&self) -> &[Column] {
        &self.column_at[..self.cells]
    }

    /// Reads one data line into a sample. `complete` is false for a last line that the end
    /// of the input cut off (no newline after it): refused, since its last number may be
    /// cut too. Call [`is_ignored`] first to skip blank and comment lines.
    pub fn parse_line(&self, line: &str, complete: bool) -> Result<Sample, LineError> {
        let line = line.strip_suffix('\n').unwrap_or(line);
        let line = line.strip_suffix('\r').unwrap_or(line);
        let mut fields = [Field::Empty; COLUMN_COUNT];
        let mut found = 0;
        for (cell, range) in cells(line).enumerate() {
            found = cell + 1;
            if cell >= self.cells {
                continue; // counted, then reported below
            }
            let column = self.column_at[cell];
            let text = line[range.clone()].trim();
            fields[column.index()] =
                parse_field(text).ok_or(LineError::NotANumber { column, text: trimmed(line, range) })?;
        }
        if found != self.cells {
            return Err(LineError::CellCount { found, expected: self.cells });
        }
        if !complete {
            return Err(LineError::Truncated);
        }
        let mut values = [0.0; COLUMN_COUNT];
        for column in Column::REQUIRED {
            values[column.index()] = match fields[column.index()] {
                Field::Number(x) if x.is_finite() => x,
                Field::Number(_) => return Err(LineError::Overflow(column)),
                Field::Nan => return Err(LineError::Nan(column)),
                Field::Empty => return Err(LineError::Empty(column)),
            };
        }
        let value = |c: Column| values[c.index()];
        let mut sample = Sample::new(
            value(Column::TimeS),
            Vector3::new(value(Column::GyroX), value(Column::GyroY), value(Column::GyroZ)),
            Vector3::new(value(Column::AccelX), value(Column::AccelY), value(Column::AccelZ)),
        );
        if self.has(Column::MagX) {
            // `nan` in an optional column means "no reading", as an empty cell does.
            let mag = Column::MAG.map(|c| match fields[c.index()] {
                Field::Number(x) => Some(x),
                Field::Nan | Field::Empty => None,
            });
            if let Some(i) = mag.iter().position(Option::is_none) {
                if mag.iter().any(Option::is_some) {
                    return Err(LineError::PartialMag(Column::MAG[i]));
                }
            } else {
                let mut reading = [0.0; 3];
                for (i, value) in mag.into_iter().enumerate() {
                    match value {
                        Some(x) if x.is_finite() => reading[i] = x,
                        _ => return Err(LineError::Overflow(Column::MAG[i])),
                    }
                }
                sample.mag = Some(reading.into());
            }
        }
        if self.has(Column::TemperatureC) {
            sample.temperature_c = match fields[Column::TemperatureC.index()] {
                Field::Number(x) if x.is_finite() => Some(x),
                Field::Number(_) => return Err(LineError::Overflow(Column::TemperatureC)),
                Field::Nan | Field::Empty => None,
            };
        }
        Ok(sample)
    }
}

/// Byte ranges of the comma-separated cells of `line`.
fn cells(line: &str) -> impl Iterator<Item = Range<usize>> + '_ {
    let mut start = 0;
    line.split(',').map(move |cell| {
        let range = start..start + cell.len();
        start += cell.len() + 1;
        range
    })
}

/// `range` without the surrounding whitespace.
fn trimmed(line: &str, range: Range<usize>) -> Range<usize> {
    let cell = &line[range.clone()];
    let start = range.start + (cell.len() - cell.trim_start().len());
    start..start + cell.trim().len()
}

/// One field by the format's grammar: `[+-]? (d+ [.d*] | .d+) ([eE] [+-]? d+)?`, `nan`, or
/// empty. `None` for anything else.
fn parse_field(text: &str) -> Option<Field> {
    if text.is_empty() {
        return Some(Field::Empty);
    }
    if text.eq_ignore_ascii_case("nan") {
        return Some(Field::Nan);
    }
    is_plain_number(text.as_bytes()).then(|| text.parse::<f64>().ok().map(Field::Number))?
}

fn is_plain_number(bytes: &[u8]) -> bool {
    let digits = |from: usize| bytes[from..].iter().take_while(|b| b.is_ascii_digit()).count();
    let mut i = usize::from(matches!(bytes.first(), Some(b'+' | b'-')));
    let integer = digits(i);
    i += integer;
    let mut fraction = 0;
    if bytes.get(i) == Some(&b'.') {
        fraction = digits(i + 1);
        i += 1 + fraction;
    }
    if integer + fraction == 0 {
        return false;
    }
    if matches!(bytes.get(i), Some(b'e' | b'E')) {
        i += 1;
        i += usize::from(matches!(bytes.get(i), Some(b'+' | b'-')));
        let exponent = digits(i);
        if exponent == 0 {
            return false;
        }
        i += exponent;
    }
    i == bytes.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,mag_x,mag_y,mag_z,temperature_c\n";

    fn layout() -> Layout {
        Layout::from_header(HEADER).unwrap()
    }

    #[test]
    fn numbers_follow_the_grammar() {
        for good in ["0", "-1.5", "+2", ".5", "5.", "1e3", "1E-3", "-0.25e+2", "26.97"] {
            assert!(matches!(parse_field(good), Some(Field::Number(_))), "{good}");
        }
        for bad in ["0_1", "1_000", "١٢", "inf", "-inf", "infinity", "0x10", "1e", "e5", ".", "-", "1.2.3", "1 2", "+-1"]
        {
            assert_eq!(parse_field(bad), None, "{bad}");
        }
        assert_eq!(parse_field("NaN"), Some(Field::Nan));
        assert_eq!(parse_field(""), Some(Field::Empty));
    }

    #[test]
    fn a_full_line_reads_into_a_sample() {
        let sample = layout().parse_line("0.5,1,2,3,4,5,6,7,8,9,24.5\n", true).unwrap();
        assert_eq!(sample.t_s, 0.5);
        assert_eq!(sample.gyro, Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(sample.accel, Vector3::new(4.0, 5.0, 6.0));
        assert_eq!(sample.mag, Some(Vector3::new(7.0, 8.0, 9.0)));
        assert_eq!(sample.temperature_c, Some(24.5));
        let sample = layout().parse_line("0.5,1,2,3,4,5,6,,,,\r\n", true).unwrap();
        assert_eq!((sample.mag, sample.temperature_c), (None, None));
    }

    #[test]
    fn bad_lines_name_their_fault() {
        let l = layout();
        assert_eq!(l.parse_line("0,1,2,3,4,5,6,7,8,9,26", false), Err(LineError::Truncated));
        assert_eq!(l.parse_line("0,1,2", true), Err(LineError::CellCount { found: 3, expected: 11 }));
        assert_eq!(l.parse_line("0,1,,3,4,5,6,7,8,9,1", true), Err(LineError::Empty(Column::GyroY)));
        assert_eq!(l.parse_line("0,1,nan,3,4,5,6,7,8,9,1", true), Err(LineError::Nan(Column::GyroY)));
        assert_eq!(l.parse_line("0,1,1e999,3,4,5,6,7,8,9,1", true), Err(LineError::Overflow(Column::GyroY)));
        assert_eq!(l.parse_line("0,1,2,3,4,5,6,7,,9,1", true), Err(LineError::PartialMag(Column::MagY)));
        let line = "0,1,2,3,4,5,6,7,8,9, 0_1 ";
        match l.parse_line(line, true) {
            Err(LineError::NotANumber { column: Column::TemperatureC, text }) => assert_eq!(&line[text], "0_1"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_headers_name_their_fault() {
        assert_eq!(Layout::from_header("t_s,gyro_x"), Err(HeaderError::Missing(Column::GyroY)));
        assert_eq!(
            Layout::from_header("t_s,t_s"),
            Err(HeaderError::Duplicate(Column::TimeS))
        );
        assert_eq!(
            Layout::from_header("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,mag_x"),
            Err(HeaderError::IncompleteMag(Column::MagY))
        );
        assert_eq!(Layout::from_header("t_s, mag_X"), Err(HeaderError::UnknownName { text: 5..10 }));
        assert_eq!(Layout::from_header("t_s,,"), Err(HeaderError::EmptyName { cell: 1 }));
        let reordered = Layout::from_header("\u{feff}accel_x,accel_y,accel_z,t_s,gyro_x,gyro_y,gyro_z\r\n").unwrap();
        assert_eq!(reordered.parse_line("1,2,3,0.5,4,5,6\n", true).unwrap().gyro, Vector3::new(4.0, 5.0, 6.0));
    }
}
