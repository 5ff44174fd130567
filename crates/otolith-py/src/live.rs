//! The live loop of `otolith-io` for Python: `live`, `bench_live` and `devices`. The loop
//! runs on its own thread with the GIL released; the calling thread wakes every 100 ms to
//! let Python see Ctrl-C, which stops the loop cleanly and still returns its summary.

use crate::params::params_from_dict;
use crate::track::{batch_input, counts_dict};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use otolith::Sample;
use otolith_io::latency::LatencyStats;
use otolith_io::output_frame::{parse_mount, OutputFrame};
use otolith_io::text_line::{Columns, Units};
use otolith_io::{Control, LiveConfig, Pace, Recentre, SinkSpec, SourceSpec, Summary};
use pyo3::exceptions::{PyKeyboardInterrupt, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;
use std::time::Duration;

fn latency_dict<'py>(py: Python<'py>, stats: &LatencyStats) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    dict.set_item("p50", stats.p50_us)?;
    dict.set_item("p99", stats.p99_us)?;
    dict.set_item("max", stats.max_us)?;
    dict.set_item("count", stats.count)?;
    Ok(dict)
}

fn summary_dict<'py>(py: Python<'py>, summary: &Summary) -> PyResult<Bound<'py, PyDict>> {
    let dict = PyDict::new(py);
    let s = &summary.source;
    dict.set_item("duration_s", summary.duration_s)?;
    dict.set_item("samples_in", s.samples)?;
    dict.set_item("samples_out", summary.samples_out)?;
    dict.set_item("lost", summary.lost())?;
    dict.set_item("lost_device", s.lost)?;
    dict.set_item("lost_queue", s.overflow)?;
    dict.set_item("skipped", summary.skipped())?;
    dict.set_item("malformed", s.malformed)?;
    dict.set_item("garbage_bytes", s.garbage_bytes)?;
    dict.set_item("reopened", s.reopened)?;
    dict.set_item("quiet_periods", summary.quiet_periods)?;
    dict.set_item("recentres", summary.recentres)?;
    dict.set_item("interrupted", summary.interrupted)?;
    dict.set_item("realtime", summary.realtime.is_ok())?;
    dict.set_item("latency_us", latency_dict(py, &summary.latency)?)?;
    dict.set_item("tracker", counts_dict(py, &summary.tracker)?)?;
    let sinks = PyDict::new(py);
    for sink in &summary.sinks {
        let d = PyDict::new(py);
        d.set_item("written", sink.written)?;
        d.set_item("dropped", sink.dropped)?;
        d.set_item("closed", sink.closed.as_deref())?;
        d.set_item("note", sink.note.as_deref())?;
        d.set_item("latency_us", latency_dict(py, &sink.latency)?)?;
        sinks.set_item(&sink.name, d)?;
    }
    dict.set_item("sinks", sinks)?;
    dict.set_item("text", summary.format())?;
    Ok(dict)
}

/// Hands `calibration` to the Python callable `saver` as JSON text.
fn hand_out(saver: Option<&Bound<'_, PyAny>>, calibration: &otolith::device_calibration::DeviceCalibration) -> PyResult<()> {
    match saver {
        Some(saver) => saver.call1((crate::calibration::to_json(calibration)?,)).map(|_| ()),
        None => Ok(()),
    }
}

/// Runs `config` on its own thread; Ctrl-C stops it (the summary is still returned). The
/// loop's calibration snapshots go to `saver` as they come; on another signal (SIGTERM)
/// the loop is stopped, its final calibration handed to `saver`, and the signal's
/// exception raised.
fn run_interruptible(
    py: Python<'_>,
    config: LiveConfig,
    control: Arc<Control>,
    tracker: otolith::Tracker,
    saver: Option<&Bound<'_, PyAny>>,
) -> PyResult<(Summary, otolith::Tracker)> {
    let worker = {
        let control = control.clone();
        std::thread::Builder::new()
            .name("otolith-live".into())
            .spawn(move || otolith_io::run_with(&config, control, tracker))
            .map_err(|e| PyValueError::new_err(e.to_string()))?
    };
    while !worker.is_finished() {
        py.detach(|| std::thread::sleep(Duration::from_millis(100)));
        let mut signal = py.check_signals();
        if signal.is_ok() {
            if let Some(calibration) = control.take_calibration() {
                signal = hand_out(saver, &calibration);
            }
        }
        if let Err(error) = signal {
            control.stop();
            if error.is_instance_of::<PyKeyboardInterrupt>(py) {
                continue;
            }
            if let Ok(Ok((_, tracker))) = py.detach(|| worker.join()) {
                hand_out(saver, &tracker.calibration())?;
            }
            return Err(error);
        }
    }
    let result = py.detach(|| worker.join()).map_err(|_| PyValueError::new_err("the live loop panicked"))?;
    result.map_err(PyValueError::new_err)
}

fn pace(speed: Option<&str>) -> PyResult<Pace> {
    match speed {
        None => Ok(Pace::Speed(1.0)),
        Some("max") => Ok(Pace::Max),
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Ok(Pace::Speed(v)),
            _ => Err(PyValueError::new_err(format!("speed {s:?} is not a positive number or max"))),
        },
    }
}

/// Tracks a live source into sinks until it ends, `duration_s` passes, or Ctrl-C; returns
/// the summary as a dict (its `text` is the one-screen summary). `source` is a `--source`
/// string, or None with arrays (`gyro`, `accel`, …: a recording in memory, paced at
/// `speed`).
#[pyfunction]
#[pyo3(signature = (source, sinks, *, params=None, predict_s=None, frame="enu", mount=None, recentre="yaw",
                    duration_s=None, columns=None, units=None, record_raw=None, quiet_after_s=1.0,
                    gyro=None, accel=None, mag=None, t_s=None, temperature_c=None, speed=None, keys=false,
                    calibration=None, on_calibration=None, calibration_every_s=10.0, overwrite=false))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn live<'py>(
    py: Python<'py>,
    source: Option<&str>,
    sinks: Vec<String>,
    params: Option<Bound<'py, PyDict>>,
    predict_s: Option<f64>,
    frame: &str,
    mount: Option<&str>,
    recentre: &str,
    duration_s: Option<f64>,
    columns: Option<&str>,
    units: Option<&str>,
    record_raw: Option<std::path::PathBuf>,
    quiet_after_s: f64,
    gyro: Option<PyReadonlyArray2<'py, f64>>,
    accel: Option<PyReadonlyArray2<'py, f64>>,
    mag: Option<PyReadonlyArray2<'py, f64>>,
    t_s: Option<PyReadonlyArray1<'py, f64>>,
    temperature_c: Option<PyReadonlyArray1<'py, f64>>,
    speed: Option<&str>,
    keys: bool,
    calibration: Option<&str>,
    on_calibration: Option<Bound<'py, PyAny>>,
    calibration_every_s: f64,
    overwrite: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let value_error = |e: String| PyValueError::new_err(e);
    let source = match (source, gyro, accel) {
        (Some(text), None, None) => SourceSpec::parse(text).map_err(value_error)?,
        (None, Some(gyro), Some(accel)) => {
            let input = batch_input(&gyro, &accel, mag.as_ref(), t_s.as_ref(), None, temperature_c.as_ref())?;
            let samples: Vec<Sample> = input.samples().collect();
            SourceSpec::Memory(Arc::new(samples), pace(speed)?)
        }
        _ => return Err(PyValueError::new_err("give a source string, or gyro and accel arrays")),
    };
    let sinks = sinks.iter().map(|s| SinkSpec::parse(s)).collect::<Result<Vec<_>, _>>().map_err(value_error)?;
    let mut config = LiveConfig::new(source, sinks);
    config.params = params_from_dict(params.as_ref())?;
    config.predict_s = predict_s;
    config.frame = OutputFrame::from_name(frame).map_err(value_error)?;
    if let Some(mount) = mount {
        config.mount = parse_mount(mount).map_err(value_error)?;
    }
    config.recentre = Recentre::from_name(recentre).map_err(value_error)?;
    config.duration_s = duration_s;
    config.quiet_after_s = quiet_after_s;
    config.source_options.columns = columns.map(Columns::parse).transpose().map_err(|e| value_error(format!("--columns: {e}")))?;
    config.source_options.units = units.map(Units::parse).transpose().map_err(value_error)?.unwrap_or_default();
    config.source_options.record_raw = record_raw;
    config.overwrite = overwrite;
    if on_calibration.is_some() {
        if !(calibration_every_s.is_finite() && calibration_every_s > 0.0) {
            return Err(PyValueError::new_err("the calibration saving interval must be a positive number of seconds"));
        }
        config.calibration_every_s = Some(calibration_every_s);
    }
    let control = Control::new();
    let _signal = control.recentre_on_sigusr1().map_err(|e| PyValueError::new_err(e.to_string()))?;
    if keys && control.recentre_on_enter() {
        otolith_io::message("press Enter to recentre, Ctrl-C to stop");
    }
    // The device calibration (JSON text, merged by `otolith.calibration`) is loaded at start;
    // what the tracker learned comes back as `calibration_json`, and every
    // `calibration_every_s` to `on_calibration` (JSON text) while the loop runs.
    let mut tracker = otolith::Tracker::new(config.params.clone()).map_err(crate::to_python_error)?;
    if let Some(text) = calibration {
        tracker.set_calibration(&crate::calibration::parse(text, "calibration")?).map_err(crate::to_python_error)?;
    }
    let (summary, tracker) = run_interruptible(py, config, control, tracker, on_calibration.as_ref())?;
    let dict = summary_dict(py, &summary)?;
    dict.set_item("calibration_json", crate::calibration::to_json(&tracker.calibration())?)?;
    Ok(dict)
}

/// Process CPU time, s, from /proc/self/stat (utime + stime at 100 ticks/s, Linux's
/// USER_HZ); None where that file does not exist.
fn process_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after_name = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = after_name.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// A WebSocket client that reads the stream until it closes; returns messages read.
fn ws_client(port: u16) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let stream = loop {
            match std::net::TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(_) if std::time::Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                Err(_) => return 0,
            }
        };
        let Ok((mut socket, _)) = tungstenite::client::client(format!("ws://127.0.0.1:{port}/ws"), stream) else { return 0 };
        let mut messages = 0;
        while let Ok(message) = socket.read() {
            if message.is_text() {
                messages += 1;
            }
        }
        messages
    })
}

/// `otolith bench live`: a simulated 1 kHz session replayed at real speed through the
/// live loop into jsonl (`jsonl_path`), opentrack (a local UDP socket read by this
/// function) and ws (with one local client) at once. Returns samples in/out, lost,
/// latency from arrival to write (µs, over all sinks and per sink) and CPU use.
#[pyfunction]
#[pyo3(signature = (duration_s, jsonl_path, *, seed=1))]
pub(crate) fn bench_live<'py>(py: Python<'py>, duration_s: f64, jsonl_path: &str, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(PyValueError::new_err("--duration must be a positive number of seconds"));
    }
    let config = otolith_sim::SimConfig::fast().reseeded(seed).with_duration_s(duration_s);
    // Validated here: `simulate` panics on an invalid configuration (1e300 s: too many samples).
    config.validate().map_err(|e| PyValueError::new_err(format!("--duration {duration_s:?}: {e}")))?;
    let samples = crate::simulate::simulate_whole(py, &config, 0)?.samples;
    let receiver = std::net::UdpSocket::bind("127.0.0.1:0").map_err(|e| PyValueError::new_err(e.to_string()))?;
    receiver.set_read_timeout(Some(Duration::from_millis(500))).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let udp_port = receiver.local_addr().map_err(|e| PyValueError::new_err(e.to_string()))?.port();
    let datagrams = std::thread::spawn(move || {
        let mut buffer = [0u8; 64];
        let mut n = 0u64;
        while let Ok(len) = receiver.recv(&mut buffer) {
            n += u64::from(len == 48);
        }
        n
    });
    let ws_port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| PyValueError::new_err(e.to_string()))?
        .port();
    let sinks = vec![
        SinkSpec::Jsonl(Some(jsonl_path.into())),
        SinkSpec::Opentrack(format!("127.0.0.1:{udp_port}").parse().expect("address"), 250.0),
        SinkSpec::Ws(format!("127.0.0.1:{ws_port}").parse().expect("address")),
    ];
    let client = ws_client(ws_port);
    let live = LiveConfig::new(SourceSpec::Memory(Arc::new(samples), Pace::Speed(1.0)), sinks);
    let tracker = otolith::Tracker::new(live.params.clone()).map_err(crate::to_python_error)?;
    let cpu0 = process_cpu_s();
    let (summary, _) = run_interruptible(py, live, Control::new(), tracker, None)?;
    let cpu1 = process_cpu_s();
    let received = py.detach(|| datagrams.join().unwrap_or(0));
    let ws_messages = py.detach(|| client.join().unwrap_or(0));
    let dict = summary_dict(py, &summary)?;
    let cpu_percent = match (cpu0, cpu1) {
        (Some(a), Some(b)) => Some(100.0 * (b - a) / summary.duration_s),
        _ => None,
    };
    dict.set_item("cpu_percent", cpu_percent)?;
    dict.set_item("opentrack_datagrams_received", received)?;
    dict.set_item("ws_messages_received", ws_messages)?;
    dict.set_item("rate_hz", 1000.0)?;
    Ok(dict)
}

/// Rift headsets and serial ports found: a list of (description, --source value), and
/// the errors of looking.
#[pyfunction]
pub(crate) fn devices(py: Python<'_>) -> (Vec<(String, String)>, Vec<String>) {
    let (devices, errors) = py.detach(otolith_io::list_devices);
    (devices.into_iter().map(|d| (d.description, d.source)).collect(), errors)
}
