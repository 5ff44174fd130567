//! The C ABI of otolith, for game engines (Unity via P/Invoke, Unreal, Godot), OpenXR
//! drivers and firmware: `libotolith_c.so` / `libotolith_c.a` with the header
//! `include/otolith.h`, generated from this file by cbindgen.
//!
//! Every function returning `int32_t` returns a status: [`OTOLITH_OK`] (0) on success, a
//! negative `OTOLITH_ERROR_*` otherwise. A skipped sample is not an error (its flag is set
//! in the output). No panic crosses the boundary: each entry point runs under
//! `catch_unwind` and reports [`OTOLITH_ERROR_PANIC`] (or NULL) instead. Core errors map
//! here, once, onto status codes and messages.
//!
//! Ownership: pointers passed in are borrowed for the call only; a tracker belongs to the
//! caller from `otolith_tracker_new` until `otolith_tracker_free`.

// The C boundary needs raw pointers; every unsafe block below states why it is sound.
#![allow(unsafe_code)]

use otolith::device_calibration::DeviceCalibration;
use otolith::{Params, Sample, Tracker, Vector3};
use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Success.
pub const OTOLITH_OK: i32 = 0;
/// A required pointer was NULL.
pub const OTOLITH_ERROR_NULL: i32 = -1;
/// An argument is out of range (e.g. a negative or non-finite prediction horizon).
pub const OTOLITH_ERROR_INVALID_ARGUMENT: i32 = -2;
/// A string is not UTF-8, or its JSON or calibration content is malformed or invalid.
pub const OTOLITH_ERROR_PARSE: i32 = -3;
/// The caller's buffer is too small; the size needed was written to `*needed`.
pub const OTOLITH_ERROR_BUFFER_TOO_SMALL: i32 = -4;
/// An internal error (a bug): the call was abandoned, the tracker is unchanged or reset.
pub const OTOLITH_ERROR_PANIC: i32 = -5;

/// One IMU reading, SI units, sensor frame, raw (before calibration).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct OtolithSample {
    /// Timestamp, s, on any monotonic clock.
    pub t_s: f64,
    /// Angular rate, rad/s, sensor frame, raw.
    pub gyro: [f64; 3],
    /// Specific force, m/s^2 (about +9.81 along up at rest).
    pub accel: [f64; 3],
    /// Magnetic field, uT (read only when `has_mag` is not 0).
    pub mag: [f64; 3],
    /// 0: no magnetometer reading in this sample.
    pub has_mag: i32,
    /// Sensor temperature, deg C (read only when `has_temperature` is not 0).
    pub temperature_c: f64,
    /// 0: no temperature in this sample.
    pub has_temperature: i32,
}

/// What one update produced.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct OtolithOutput {
    /// w, x, y, z: world_from_sensor, world ENU (after recentring), unit.
    pub quaternion: [f64; 4],
    /// Angular velocity, rad/s, world frame.
    pub angular_velocity_world: [f64; 3],
    /// Head position, m, world frame (valid when `has_position` is not 0).
    pub position: [f64; 3],
    /// 1 when a position model is configured (params `position`).
    pub has_position: i32,
    /// 1 when the sample was unusable and skipped (e.g. time did not advance).
    pub sample_skipped: i32,
    /// 1 when the gyro reading was rejected (non-finite or saturated).
    pub gyro_rejected: i32,
    /// 1 when the accelerometer reading was rejected.
    pub accel_rejected: i32,
    /// 1 when the magnetometer reading was rejected.
    pub mag_rejected: i32,
    /// 1 while the device is at rest.
    pub at_rest: i32,
    /// Angle between measured and estimated gravity, rad.
    pub tilt_error_rad: f64,
    /// Heading error against the magnetometer reference, rad.
    pub yaw_error_rad: f64,
    /// Number of magnetometer reference points.
    pub mag_reference_count: u32,
}

/// An otolith tracker (opaque to C).
pub struct OtolithTracker {
    inner: Tracker,
}

/// Runs `body` so that a panic becomes `on_panic` instead of unwinding into C.
fn guarded<T>(on_panic: T, body: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(body)).unwrap_or(on_panic)
}

/// Copies `message` into the caller's `buffer` of `len` bytes, cut to fit and NUL-terminated.
fn write_message(buffer: *mut c_char, len: usize, message: &str) {
    if buffer.is_null() || len == 0 {
        return;
    }
    let mut n = message.len().min(len - 1);
    while !message.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: the caller promises `buffer` holds `len` bytes; we write n + 1 <= len.
    unsafe {
        std::ptr::copy_nonoverlapping(message.as_ptr(), buffer.cast::<u8>(), n);
        *buffer.add(n) = 0;
    }
}

/// A borrowed C string as UTF-8.
///
/// # Safety
/// `text` is NULL or a NUL-terminated string valid for the call.
unsafe fn utf8<'a>(text: *const c_char) -> Result<&'a str, String> {
    // SAFETY: as the function's contract.
    unsafe { CStr::from_ptr(text) }.to_str().map_err(|_| "not UTF-8 text".to_owned())
}

/// Parameters from JSON: an object with the names of Python's `default_params()`; any
/// subset, the rest default; an unknown name is an error.
fn params_from_json(json: &str) -> Result<Params, String> {
    let params: Params = serde_json::from_str(json).map_err(|e| format!("params_json: {e}"))?;
    params.validate().map_err(|e| format!("params_json: {e}"))?;
    Ok(params)
}

/// The library's version, e.g. "0.1.0" (a static string: do not free).
#[no_mangle]
pub extern "C" fn otolith_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// A new tracker. `params_json`: NULL for the defaults, else a JSON object of parameters
/// (the same names as Python's `default_params()`; any subset). On failure returns NULL
/// and, when `err` is not NULL, writes a NUL-terminated message of at most `err_len` bytes
/// there. The caller owns the tracker and frees it with `otolith_tracker_free`.
///
/// # Safety
/// `params_json` is NULL or a NUL-terminated string; `err` is NULL or holds `err_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_new(
    params_json: *const c_char,
    err: *mut c_char,
    err_len: usize,
) -> *mut OtolithTracker {
    let result = guarded(Err("internal error (panic)".to_owned()), || {
        let params = if params_json.is_null() {
            Params::default()
        } else {
            // SAFETY: non-NULL, NUL-terminated by the contract.
            params_from_json(unsafe { utf8(params_json) }?)?
        };
        Tracker::new(params).map_err(|e| e.to_string())
    });
    match result {
        Ok(inner) => Box::into_raw(Box::new(OtolithTracker { inner })),
        Err(message) => {
            write_message(err, err_len, &message);
            std::ptr::null_mut()
        }
    }
}

/// Frees a tracker made by `otolith_tracker_new` (NULL is ignored). The pointer is invalid
/// afterwards.
///
/// # Safety
/// `tracker` is NULL or a tracker from `otolith_tracker_new` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_free(tracker: *mut OtolithTracker) {
    if !tracker.is_null() {
        // SAFETY: made by Box::into_raw in otolith_tracker_new, freed once by the contract.
        drop(unsafe { Box::from_raw(tracker) });
    }
}

/// Processes one sample and writes what it produced to `*out`. Never fails on bad
/// readings: they are skipped or rejected and flagged in `*out`.
///
/// # Safety
/// `tracker`, `sample` and `out` are NULL or valid for the call.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_update(
    tracker: *mut OtolithTracker,
    sample: *const OtolithSample,
    out: *mut OtolithOutput,
) -> i32 {
    if tracker.is_null() || sample.is_null() || out.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: non-NULL and valid for the call by the contract; no aliasing across them.
    let (tracker, sample, out) = unsafe { (&mut *tracker, &*sample, &mut *out) };
    guarded(OTOLITH_ERROR_PANIC, || {
        let s = Sample {
            t_s: sample.t_s,
            gyro: Vector3::from(sample.gyro),
            accel: Vector3::from(sample.accel),
            mag: (sample.has_mag != 0).then(|| Vector3::from(sample.mag)),
            temperature_c: (sample.has_temperature != 0).then_some(sample.temperature_c),
        };
        let o = tracker.inner.update(&s);
        let q = o.world_from_sensor;
        let d = &o.diagnostics;
        *out = OtolithOutput {
            quaternion: [q.w, q.i, q.j, q.k],
            angular_velocity_world: o.angular_velocity_world().into(),
            position: o.position.map_or([0.0; 3], Into::into),
            has_position: i32::from(o.position.is_some()),
            sample_skipped: i32::from(d.sample_skipped),
            gyro_rejected: i32::from(d.gyro_rejected),
            accel_rejected: i32::from(d.accel_rejected),
            mag_rejected: i32::from(d.mag_rejected),
            at_rest: i32::from(d.at_rest),
            tilt_error_rad: d.tilt_error_rad,
            yaw_error_rad: d.yaw_error_rad,
            mag_reference_count: u32::try_from(d.mag_reference_count).unwrap_or(u32::MAX),
        };
        OTOLITH_OK
    })
}

/// Where the head will be `horizon_s` seconds after the last sample (the configured
/// prediction method): writes w, x, y, z to `quaternion[0..4]`. A negative or non-finite
/// horizon is `OTOLITH_ERROR_INVALID_ARGUMENT`.
///
/// # Safety
/// `tracker` is NULL or valid; `quaternion` is NULL or holds 4 doubles.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_predict(
    tracker: *const OtolithTracker,
    horizon_s: f64,
    quaternion: *mut f64,
) -> i32 {
    if tracker.is_null() || quaternion.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: valid for the call by the contract.
    let tracker = unsafe { &*tracker };
    guarded(OTOLITH_ERROR_PANIC, || match tracker.inner.predict(horizon_s) {
        Ok(prediction) => {
            let q = prediction.world_from_sensor;
            // SAFETY: `quaternion` holds 4 doubles by the contract.
            unsafe { std::ptr::copy_nonoverlapping([q.w, q.i, q.j, q.k].as_ptr(), quaternion, 4) };
            OTOLITH_OK
        }
        Err(_) => OTOLITH_ERROR_INVALID_ARGUMENT,
    })
}

/// Makes the current forward direction the output's forward (yaw only).
///
/// # Safety
/// `tracker` is NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_recenter(tracker: *mut OtolithTracker) -> i32 {
    with_tracker(tracker, |t| {
        t.recenter();
        OTOLITH_OK
    })
}

/// Forgets everything: as a new tracker with the same parameters.
///
/// # Safety
/// `tracker` is NULL or valid.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_reset(tracker: *mut OtolithTracker) -> i32 {
    with_tracker(tracker, |t| {
        t.reset();
        OTOLITH_OK
    })
}

/// # Safety
/// `tracker` is NULL or valid.
unsafe fn with_tracker(tracker: *mut OtolithTracker, body: impl FnOnce(&mut Tracker) -> i32) -> i32 {
    if tracker.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: valid for the call by the contract.
    let tracker = unsafe { &mut *tracker };
    guarded(OTOLITH_ERROR_PANIC, || body(&mut tracker.inner))
}

/// The tracker's device calibration — what it was given and what it learned (gyro scale
/// and bias table, accelerometer offset, magnetometer calibration) — as the JSON of the
/// device calibration file (docs/calibration-format.md; the same file `otolith calibrate`
/// writes and `otolith track --calibration` reads), to save and restore on the next start.
/// Writes it NUL-terminated into `buffer` (`len` bytes) and its size with the NUL to
/// `*needed` (when not NULL). A `buffer` too small (or NULL with `len` 0, to ask the size)
/// gives `OTOLITH_ERROR_BUFFER_TOO_SMALL` and writes nothing into it.
///
/// # Safety
/// `tracker` is NULL or valid; `buffer` is NULL or holds `len` bytes; `needed` is NULL or
/// valid.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_save_calibration(
    tracker: *const OtolithTracker,
    buffer: *mut c_char,
    len: usize,
    needed: *mut usize,
) -> i32 {
    if tracker.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: valid for the call by the contract.
    let tracker = unsafe { &*tracker };
    guarded(OTOLITH_ERROR_PANIC, || {
        write_calibration(&tracker.inner.calibration(), buffer, len, needed)
    })
}

/// Writes `calibration`'s JSON NUL-terminated into `buffer` (`len` bytes) and its size with
/// the NUL to `*needed` (when not NULL); `OTOLITH_ERROR_BUFFER_TOO_SMALL` when it does not fit.
fn write_calibration(calibration: &DeviceCalibration, buffer: *mut c_char, len: usize, needed: *mut usize) -> i32 {
    let Ok(json) = serde_json::to_string(calibration) else {
        return OTOLITH_ERROR_PANIC; // serialising plain numbers cannot fail
    };
    if !needed.is_null() {
        // SAFETY: the caller's contract: NULL or valid.
        unsafe { *needed = json.len() + 1 };
    }
    if buffer.is_null() || len < json.len() + 1 {
        return OTOLITH_ERROR_BUFFER_TOO_SMALL;
    }
    write_message(buffer, len, &json);
    OTOLITH_OK
}

/// A device calibration file's JSON, validated; the message names `what` and the field.
fn calibration_from_json(json: &str, what: &str) -> Result<DeviceCalibration, String> {
    let calibration: DeviceCalibration = serde_json::from_str(json).map_err(|e| format!("{what}: {e}"))?;
    calibration.validate().map_err(|e| format!("{what}: {e}"))?;
    Ok(calibration)
}

/// Loads a device calibration file's JSON (what `otolith_tracker_save_calibration` saved, or
/// a file from `otolith calibrate`; each section present replaces the tracker's). On a
/// malformed or invalid calibration returns `OTOLITH_ERROR_PARSE`, writes a message naming
/// the field to `err` (when not NULL, at most `err_len` bytes) and changes nothing.
///
/// # Safety
/// `tracker` is NULL or valid; `json` is NULL or NUL-terminated; `err` is NULL or holds
/// `err_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn otolith_tracker_load_calibration(
    tracker: *mut OtolithTracker,
    json: *const c_char,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    if tracker.is_null() || json.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: valid for the call by the contract.
    let (tracker, text) = (unsafe { &mut *tracker }, unsafe { utf8(json) });
    let result = guarded(Err("internal error (panic)".to_owned()), || {
        let calibration: DeviceCalibration =
            serde_json::from_str(text?).map_err(|e| format!("device calibration JSON: {e}"))?;
        tracker.inner.set_calibration(&calibration).map_err(|e| e.to_string())
    });
    match result {
        Ok(()) => OTOLITH_OK,
        Err(message) => {
            write_message(err, err_len, &message);
            OTOLITH_ERROR_PARSE
        }
    }
}

/// What to save over a saved device calibration (`saved_json`, NULL when there is no file
/// yet) after a session whose tracker learned `learned_json` (what
/// `otolith_tracker_save_calibration` wrote), never worse than either: the learned
/// magnetometer fit only where it is better (more direction coverage, or within 0.02 of it
/// a lower residual), the gyro bias table merged per temperature bin (the node with more
/// rest data wins), the saved gyro scale and accelerometer offset kept
/// (docs/calibration-format.md, "What a session learned"). Writes the result like
/// `otolith_tracker_save_calibration` (`buffer`, `len`, `needed`). On a malformed or
/// invalid input returns `OTOLITH_ERROR_PARSE` and writes a message naming the input and
/// the field to `err` (when not NULL, at most `err_len` bytes).
///
/// # Safety
/// `saved_json` is NULL or NUL-terminated; `learned_json` is NUL-terminated; `buffer` is
/// NULL or holds `len` bytes; `needed` is NULL or valid; `err` is NULL or holds `err_len`
/// bytes.
#[no_mangle]
pub unsafe extern "C" fn otolith_calibration_improve(
    saved_json: *const c_char,
    learned_json: *const c_char,
    buffer: *mut c_char,
    len: usize,
    needed: *mut usize,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    if learned_json.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: NUL-terminated (or NULL for `saved_json`) by the contract.
    let saved = (!saved_json.is_null()).then(|| unsafe { utf8(saved_json) });
    // SAFETY: as above.
    let learned = unsafe { utf8(learned_json) };
    let result = guarded(Err("internal error (panic)".to_owned()), || {
        let saved = match saved {
            Some(text) => calibration_from_json(&text.map_err(|e| format!("saved calibration: {e}"))?, "saved calibration")?,
            None => DeviceCalibration::new(),
        };
        let learned = learned.map_err(|e| format!("learned calibration: {e}"))?;
        Ok(saved.improved_by(&calibration_from_json(learned, "learned calibration")?))
    });
    match result {
        Ok(improved) => guarded(OTOLITH_ERROR_PANIC, || write_calibration(&improved, buffer, len, needed)),
        Err(message) => {
            write_message(err, err_len, &message);
            OTOLITH_ERROR_PARSE
        }
    }
}

/// `otolith_recording_parse_line` read a sample.
pub const OTOLITH_LINE_SAMPLE: i32 = 0;
/// `otolith_recording_parse_line` met a blank or comment line: no sample.
pub const OTOLITH_LINE_IGNORED: i32 = 1;

/// The columns of a recording CSV (docs/recording-format.md), from its header (opaque).
pub struct OtolithRecordingLayout {
    inner: otolith::recording::Layout,
}

/// Reads a recording's header line (the core's parser, the same as Python's and the live
/// stream's). On failure returns NULL and writes a message to `err` (when not NULL, at most
/// `err_len` bytes). Free the layout with `otolith_recording_layout_free`.
///
/// # Safety
/// `header` is NULL or NUL-terminated; `err` is NULL or holds `err_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn otolith_recording_layout_new(
    header: *const c_char,
    err: *mut c_char,
    err_len: usize,
) -> *mut OtolithRecordingLayout {
    if header.is_null() {
        write_message(err, err_len, "header is NULL");
        return std::ptr::null_mut();
    }
    // SAFETY: NUL-terminated by the contract.
    let text = unsafe { utf8(header) };
    let result = guarded(Err("internal error (panic)".to_owned()), || {
        otolith::recording::Layout::from_header(text?).map_err(|e| e.to_string())
    });
    match result {
        Ok(inner) => Box::into_raw(Box::new(OtolithRecordingLayout { inner })),
        Err(message) => {
            write_message(err, err_len, &message);
            std::ptr::null_mut()
        }
    }
}

/// 1 when `line` carries no sample (blank, or a `#` comment: skip it, also before the
/// header), 0 otherwise (NULL or not UTF-8: 0, and parsing will say why).
///
/// # Safety
/// `line` is NULL or NUL-terminated.
#[no_mangle]
pub unsafe extern "C" fn otolith_recording_is_ignored(line: *const c_char) -> i32 {
    if line.is_null() {
        return 0;
    }
    // SAFETY: NUL-terminated by the contract.
    let text = unsafe { utf8(line) };
    guarded(0, || i32::from(text.is_ok_and(otolith::recording::is_ignored)))
}

/// Frees a layout (NULL is ignored).
///
/// # Safety
/// `layout` is NULL or from `otolith_recording_layout_new`, not yet freed.
#[no_mangle]
pub unsafe extern "C" fn otolith_recording_layout_free(layout: *mut OtolithRecordingLayout) {
    if !layout.is_null() {
        // SAFETY: made by Box::into_raw, freed once by the contract.
        drop(unsafe { Box::from_raw(layout) });
    }
}

/// Reads one line of a recording into `*sample`: returns `OTOLITH_LINE_SAMPLE`,
/// `OTOLITH_LINE_IGNORED` (blank or comment), or `OTOLITH_ERROR_PARSE` with a message in
/// `err` naming the column. The line is complete when it ends with a newline; a last line
/// without one is refused (it may be cut inside a number).
///
/// # Safety
/// `layout` and `sample` are NULL or valid; `line` is NULL or NUL-terminated; `err` is NULL
/// or holds `err_len` bytes.
#[no_mangle]
pub unsafe extern "C" fn otolith_recording_parse_line(
    layout: *const OtolithRecordingLayout,
    line: *const c_char,
    sample: *mut OtolithSample,
    err: *mut c_char,
    err_len: usize,
) -> i32 {
    if layout.is_null() || line.is_null() || sample.is_null() {
        return OTOLITH_ERROR_NULL;
    }
    // SAFETY: valid for the call by the contract.
    let (layout, text, sample) = unsafe { (&*layout, utf8(line), &mut *sample) };
    let result = guarded(Err("internal error (panic)".to_owned()), || {
        let text = text?;
        if otolith::recording::is_ignored(text) {
            return Ok(None);
        }
        let s = layout.inner.parse_line(text, text.ends_with('\n')).map_err(|e| match e.column() {
            Some(column) => format!("column '{}': {e}", column.name()),
            None => e.to_string(),
        })?;
        Ok(Some(s))
    });
    match result {
        Ok(None) => OTOLITH_LINE_IGNORED,
        Ok(Some(s)) => {
            *sample = OtolithSample {
                t_s: s.t_s,
                gyro: s.gyro.into(),
                accel: s.accel.into(),
                mag: s.mag.map_or([0.0; 3], Into::into),
                has_mag: i32::from(s.mag.is_some()),
                temperature_c: s.temperature_c.unwrap_or(0.0),
                has_temperature: i32::from(s.temperature_c.is_some()),
            };
            OTOLITH_LINE_SAMPLE
        }
        Err(message) => {
            write_message(err, err_len, &message);
            OTOLITH_ERROR_PARSE
        }
    }
}
