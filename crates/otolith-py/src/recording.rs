//! Recording CSV files read, and tracked, in Rust: streaming, in memory bounded whatever
//! the file's length. The format and its one parser are `otolith::recording`; this module
//! adds the file: lines, line numbers, the header, and errors that name file, line and
//! column (`RecordingFormatError(message, line, column)`, wrapped by `otolith.recording`).

use crate::params::{method_by_name, params_from_dict};
use crate::to_python_error;
use crate::track::counts_dict;
use numpy::ndarray::{Array1, Array2};
use numpy::IntoPyArray;
use otolith::recording::{is_ignored, Column, HeaderError, Layout, LineError};
use otolith::{Output, Sample, Tracker};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};

pyo3::create_exception!(
    _otolith,
    RecordingFormatError,
    crate::OtolithError,
    "A recording that does not follow the format: args (message, line or None, column or None)."
);

/// No line of a recording is longer (a full line of numbers is under 400 bytes): a longer
/// one is not a recording, and is neither buffered whole nor echoed.
const MAX_LINE_BYTES: usize = 64 * 1024;
/// Cell text quoted in a message is cut to this many characters.
const MAX_QUOTED_CHARS: usize = 40;
/// Lines between two looks at Python (signals such as Ctrl-C, and the progress callback).
const LINES_PER_CHECK: u64 = 1 << 16;
const READ_BUFFER_BYTES: usize = 1 << 20;

/// Why reading stopped.
pub(crate) enum ReadError {
    /// An I/O error on the named file (None: the input).
    Io(io::Error, Option<String>),
    Format { message: String, line: Option<u64>, column: Option<String> },
    Python(PyErr),
}

impl From<io::Error> for ReadError {
    fn from(error: io::Error) -> Self {
        ReadError::Io(error, None)
    }
}

impl From<PyErr> for ReadError {
    fn from(error: PyErr) -> Self {
        ReadError::Python(error)
    }
}

impl ReadError {
    fn format(message: impl Into<String>, line: Option<u64>, column: Option<String>) -> Self {
        ReadError::Format { message: message.into(), line, column }
    }

    fn into_py(self, what: &str) -> PyErr {
        match self {
            // OSError(errno, strerror, filename) becomes FileNotFoundError, PermissionError…
            ReadError::Io(error, file) => {
                let file = file.unwrap_or_else(|| what.to_owned());
                match error.raw_os_error() {
                    Some(code) => {
                        let text = io::Error::from_raw_os_error(code).to_string();
                        let text = text.split(" (os error").next().unwrap_or(&text).to_owned();
                        PyOSError::new_err((code, text, file))
                    }
                    None => PyOSError::new_err(format!("{file}: {error}")),
                }
            }
            ReadError::Format { message, line, column } => RecordingFormatError::new_err((message, line, column)),
            ReadError::Python(error) => error,
        }
    }
}

/// `text` cut to a length fit for a one-line message.
fn quoted(text: &str) -> String {
    let mut chars = text.chars();
    let head: String = chars.by_ref().take(MAX_QUOTED_CHARS).collect();
    if chars.next().is_some() {
        format!("{head}… ({} bytes)", text.len())
    } else {
        head
    }
}

/// A recording's samples, one line at a time.
pub(crate) struct SampleReader<R: BufRead> {
    input: R,
    buffer: Vec<u8>,
    line: u64,
    bytes_read: u64,
    layout: Layout,
    header_line: u64,
    samples: u64,
}

impl<R: BufRead> SampleReader<R> {
    /// Reads up to the header.
    pub(crate) fn new(mut input: R) -> Result<Self, ReadError> {
        let mut buffer = Vec::new();
        let mut line = 0;
        let mut bytes_read = 0;
        let mut seen_text = false;
        loop {
            let Some(complete) = next_line(&mut input, &mut buffer, &mut line, &mut bytes_read)? else {
                return Err(if seen_text {
                    ReadError::format("no header row (only blank or comment lines)", None, None)
                } else {
                    ReadError::format("empty file (expected a header row and samples)", None, None)
                });
            };
            let text = utf8(&buffer, line)?;
            let text = text.strip_prefix('\u{feff}').unwrap_or(text);
            seen_text |= !text.trim().is_empty();
            if is_ignored(text) {
                continue;
            }
            if !complete {
                return Err(ReadError::format("has a header but no samples", Some(line), None));
            }
            let layout = Layout::from_header(text).map_err(|error| header_error(text, &error, Some(line)))?;
            return Ok(Self { input, buffer, line, bytes_read, layout, header_line: line, samples: 0 });
        }
    }

    pub(crate) fn layout(&self) -> &Layout {
        &self.layout
    }

    pub(crate) fn bytes_read(&self) -> u64 {
        self.bytes_read
    }

    /// The next sample and its line number; `None` at the end of the file.
    pub(crate) fn next_sample(&mut self) -> Result<Option<(u64, Sample)>, ReadError> {
        loop {
            let Some(complete) = next_line(&mut self.input, &mut self.buffer, &mut self.line, &mut self.bytes_read)?
            else {
                if self.samples == 0 {
                    return Err(ReadError::format("has a header but no samples", Some(self.header_line), None));
                }
                return Ok(None);
            };
            let text = utf8(&self.buffer, self.line)?;
            if is_ignored(text) {
                continue;
            }
            let sample = self.layout.parse_line(text, complete).map_err(|error| line_error(text, &error, Some(self.line)))?;
            self.samples += 1;
            return Ok(Some((self.line, sample)));
        }
    }
}

/// Reads the next line into `buffer` (without its newline); `Some(false)` for a last line
/// without a newline, `None` at the end.
fn next_line(input: &mut impl BufRead, buffer: &mut Vec<u8>, line: &mut u64, bytes_read: &mut u64) -> Result<Option<bool>, ReadError> {
    buffer.clear();
    let n = input.by_ref().take(MAX_LINE_BYTES as u64 + 1).read_until(b'\n', buffer)?;
    if n == 0 {
        return Ok(None);
    }
    *line += 1;
    *bytes_read += n as u64;
    let complete = buffer.last() == Some(&b'\n');
    if complete {
        buffer.pop();
    } else if buffer.len() > MAX_LINE_BYTES {
        return Err(ReadError::format(format!("line longer than {MAX_LINE_BYTES} bytes: not a recording"), Some(*line), None));
    }
    if buffer.last() == Some(&b'\r') {
        buffer.pop();
    }
    Ok(Some(complete))
}

fn utf8(buffer: &[u8], line: u64) -> Result<&str, ReadError> {
    std::str::from_utf8(buffer).map_err(|error| {
        ReadError::format(format!("not UTF-8 text (byte {} of the line)", error.valid_up_to() + 1), Some(line), None)
    })
}

fn header_error(text: &str, error: &HeaderError, line: Option<u64>) -> ReadError {
    match error {
        HeaderError::UnknownName { text: range } => {
            let known: Vec<&str> = Column::ALL.iter().map(|c| c.name()).collect();
            ReadError::format(
                format!("unknown column name (known: {})", known.join(", ")),
                line,
                Some(quoted(&text[range.clone()])),
            )
        }
        other => ReadError::format(other.to_string(), line, None),
    }
}

fn line_error(text: &str, error: &LineError, line: Option<u64>) -> ReadError {
    let column = error.column().map(|c| c.name().to_owned());
    let message = match error {
        LineError::NotANumber { text: range, .. } => format!("'{}' {error}", quoted(&text[range.clone()])),
        other => other.to_string(),
    };
    ReadError::format(message, line, column)
}

fn open(path: &str) -> Result<BufReader<File>, ReadError> {
    let file = File::open(path)?;
    if file.metadata()?.is_dir() {
        return Err(ReadError::format("is a folder, expected a CSV file", None, None));
    }
    Ok(BufReader::with_capacity(READ_BUFFER_BYTES, file))
}

/// Reads a whole recording CSV: a dict of `t_s` (N,), `gyro`, `accel` (N, 3), `mag` (N, 3,
/// NaN rows without a reading) or None, `temperature_c` (N,, NaN where empty) or None.
#[pyfunction]
pub(crate) fn read_recording<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyDict>> {
    let columns = py
        .detach(|| -> Result<_, ReadError> {
            let mut reader = SampleReader::new(open(path)?)?;
            let layout = *reader.layout();
            let mut t_s = Vec::new();
            let mut imu: Vec<f64> = Vec::new();
            let mut mag: Vec<f64> = Vec::new();
            let mut temperature_c = Vec::new();
            while let Some((_, sample)) = reader.next_sample()? {
                t_s.push(sample.t_s);
                imu.extend(sample.gyro.iter().chain(sample.accel.iter()));
                if layout.has(Column::MagX) {
                    mag.extend(sample.mag.map_or([f64::NAN; 3], Into::into));
                }
                if layout.has(Column::TemperatureC) {
                    temperature_c.push(sample.temperature_c.unwrap_or(f64::NAN));
                }
            }
            Ok((layout, t_s, imu, mag, temperature_c))
        })
        .map_err(|error| error.into_py(path))?;
    let (layout, t_s, imu, mag, temperature_c) = columns;
    let n = t_s.len();
    let imu = Array2::from_shape_vec((n, 6), imu).expect("6 values per sample");
    let dict = PyDict::new(py);
    dict.set_item("t_s", Array1::from(t_s).into_pyarray(py))?;
    dict.set_item("gyro", imu.slice(numpy::ndarray::s![.., 0..3]).to_owned().into_pyarray(py))?;
    dict.set_item("accel", imu.slice(numpy::ndarray::s![.., 3..6]).to_owned().into_pyarray(py))?;
    let mag = layout.has(Column::MagX).then(|| Array2::from_shape_vec((n, 3), mag).expect("3 per sample").into_pyarray(py));
    dict.set_item("mag", mag)?;
    let temperature_c = layout.has(Column::TemperatureC).then(|| Array1::from(temperature_c).into_pyarray(py));
    dict.set_item("temperature_c", temperature_c)?;
    Ok(dict)
}

/// The columns of the orientation file written by `track_recording`.
pub(crate) struct OutputLayout {
    predict_s: Option<f64>,
    position: bool,
}

impl OutputLayout {
    /// The diagnostics columns, in order (also `otolith._otolith.ORIENTATION_DIAGNOSTICS`).
    pub(crate) const DIAGNOSTICS: [&'static str; 8] = [
        "sample_skipped",
        "gyro_rejected",
        "accel_rejected",
        "mag_rejected",
        "at_rest",
        "tilt_error_rad",
        "yaw_error_rad",
        "mag_reference_count",
    ];

    fn header(&self) -> String {
        let mut names = vec!["t_s", "qw", "qx", "qy", "qz"];
        if self.predict_s.is_some() {
            names.extend(["pw", "px", "py", "pz"]);
        }
        if self.position {
            names.extend(["position_x", "position_y", "position_z"]);
        }
        names.extend(Self::DIAGNOSTICS);
        names.join(",")
    }

    fn write_row(&self, out: &mut impl Write, tracker: &Tracker, t_s: f64, o: &Output) -> io::Result<()> {
        let q = o.world_from_sensor;
        write!(out, "{}", Number(t_s))?;
        for value in [q.w, q.i, q.j, q.k] {
            write!(out, ",{}", Number(value))?;
        }
        if let Some(horizon) = self.predict_s {
            // The horizon was validated before the run, so predict cannot fail here.
            let p = tracker.predict(horizon).map_or(q, |p| p.world_from_sensor);
            for value in [p.w, p.i, p.j, p.k] {
                write!(out, ",{}", Number(value))?;
            }
        }
        if self.position {
            let p = o.position.map_or([f64::NAN; 3], Into::into);
            for value in p {
                write!(out, ",{}", Number(value))?;
            }
        }
        let d = &o.diagnostics;
        for flag in [d.sample_skipped, d.gyro_rejected, d.accel_rejected, d.mag_rejected, d.at_rest] {
            write!(out, ",{}", u8::from(flag))?;
        }
        writeln!(out, ",{},{},{}", Number(d.tilt_error_rad), Number(d.yaw_error_rad), d.mag_reference_count)
    }
}

/// A float as the shortest text that reads back to it; NaN as an empty cell.
struct Number(f64);

impl std::fmt::Display for Number {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_nan() {
            Ok(())
        } else {
            write!(f, "{:?}", self.0)
        }
    }
}

/// Tracks a recording CSV into an orientation CSV, streaming (see `otolith track`). `output`
/// None writes stdout. `progress(bytes_read, total_bytes)` is called now and then; Python
/// signals (Ctrl-C) are honoured at the same moments. `output_name` is the output's name in
/// messages (when `output` is a temporary file). Returns the tracker's counts.
#[pyfunction]
#[pyo3(signature = (input, output=None, *, params=None, predict_s=None, position=None, no_mag=false, progress=None, output_name=None, calibration=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn track_recording<'py>(
    py: Python<'py>,
    input: &str,
    output: Option<&str>,
    params: Option<Bound<'py, PyDict>>,
    predict_s: Option<f64>,
    position: Option<&str>,
    no_mag: bool,
    progress: Option<Py<PyAny>>,
    output_name: Option<String>,
    calibration: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut params = params_from_dict(params.as_ref())?;
    if let Some(name) = position {
        params.position = Some(method_by_name::<otolith::kinematics::PositionMethod>(name)?);
    }
    if let Some(horizon) = predict_s {
        if !(horizon.is_finite() && horizon >= 0.0) {
            return Err(PyValueError::new_err(format!("--predict: the horizon must be a finite number of seconds >= 0, got {horizon}")));
        }
    }
    let layout = OutputLayout { predict_s, position: params.position.is_some() };
    let mut tracker = Tracker::new(params).map_err(to_python_error)?;
    if let Some(text) = calibration {
        tracker.set_calibration(&crate::calibration::parse(text, "calibration")?).map_err(to_python_error)?;
    }
    let output_name = output_name.unwrap_or_else(|| output.unwrap_or("<stdout>").to_owned());
    let result = py.detach(|| -> Result<(), ReadError> {
        let source = open(input)?;
        let total = source.get_ref().metadata()?.len();
        let mut reader = SampleReader::new(source)?;
        let sink: Box<dyn Write> = match output {
            Some(path) => Box::new(File::create(path).map_err(|e| ReadError::Io(e, Some(output_name.clone())))?),
            None => Box::new(io::stdout().lock()),
        };
        let mut sink = BufWriter::with_capacity(READ_BUFFER_BYTES, sink);
        let write_error = |e: io::Error| ReadError::Io(e, Some(output_name.clone()));
        writeln!(sink, "{}", layout.header()).map_err(write_error)?;
        let mut since_check = 0;
        while let Some((_, mut sample)) = reader.next_sample()? {
            if no_mag {
                sample.mag = None;
            }
            let o = tracker.update(&sample);
            layout.write_row(&mut sink, &tracker, sample.t_s, &o).map_err(write_error)?;
            since_check += 1;
            if since_check == LINES_PER_CHECK {
                since_check = 0;
                let bytes = reader.bytes_read();
                Python::attach(|py| -> PyResult<()> {
                    py.check_signals()?;
                    if let Some(callback) = &progress {
                        callback.call1(py, (bytes, total))?;
                    }
                    Ok(())
                })?;
            }
        }
        sink.flush().map_err(write_error)?;
        if let Some(callback) = &progress {
            Python::attach(|py| callback.call1(py, (total, total)))?;
        }
        Ok(())
    });
    result.map_err(|error| error.into_py(input))?;
    counts_dict(py, &tracker.state().counts)
}

/// Parses a header line: the layout, for `parse_line`. Raises RecordingFormatError.
#[pyclass(name = "RecordingLayout", module = "otolith._otolith", frozen)]
pub(crate) struct PyLayout {
    layout: Layout,
}

#[pymethods]
impl PyLayout {
    #[new]
    fn new(header: &str) -> PyResult<Self> {
        let layout = Layout::from_header(header).map_err(|error| header_error(header, &error, None).into_py("<header>"))?;
        Ok(Self { layout })
    }

    /// One data line → (t_s, gyro, accel, mag or None, temperature_c or None). A line is
    /// complete when it ends with a newline (a cut-off last line is refused). Raises
    /// RecordingFormatError (line None) naming the column.
    #[allow(clippy::type_complexity)]
    fn parse_line(&self, line: &str) -> PyResult<(f64, [f64; 3], [f64; 3], Option<[f64; 3]>, Option<f64>)> {
        let sample = self.layout.parse_line(line, line.ends_with('\n')).map_err(|error| line_error(line, &error, None).into_py("<line>"))?;
        Ok((sample.t_s, sample.gyro.into(), sample.accel.into(), sample.mag.map(Into::into), sample.temperature_c))
    }

    /// Number of cells per line.
    #[getter]
    fn cells(&self) -> usize {
        self.layout.cells()
    }
}

/// The recording format's column names, in canonical order.
#[pyfunction]
pub(crate) fn recording_columns() -> Vec<&'static str> {
    Column::ALL.iter().map(|c| c.name()).collect()
}
