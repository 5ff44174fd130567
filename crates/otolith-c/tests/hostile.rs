//! The C ABI as a careless caller uses it: every NULL, every malformed or hostile JSON and
//! line is a status code (and a message where there is a buffer), never a crash.
#![allow(unsafe_code)] // calling the extern "C" functions

use otolith_c::*;
use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

fn message(buffer: &[u8]) -> String {
    CStr::from_bytes_until_nul(buffer).unwrap().to_string_lossy().into_owned()
}

fn blank() -> OtolithSample {
    OtolithSample { t_s: 0.0, gyro: [0.0; 3], accel: [0.0; 3], mag: [0.0; 3], has_mag: 0, temperature_c: 0.0, has_temperature: 0 }
}

const HEADER: &str = "t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n";

#[test]
fn every_pointer_argument_may_be_null() {
    let mut out = OtolithOutput::default();
    let sample = blank();
    let mut q = [0.0; 4];
    let mut needed = 0usize;
    let mut buffer = [0u8; 64];
    let json = CString::new("{}").unwrap();
    let line = CString::new("0,0,0,0,0,0,9.8\n").unwrap();
    unsafe {
        let tracker = otolith_tracker_new(null(), null_mut(), 0);
        assert!(!tracker.is_null());
        assert_eq!(otolith_tracker_update(tracker, null(), &mut out), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_update(tracker, &sample, null_mut()), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_predict(tracker, 0.02, null_mut()), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_predict(null(), 0.02, q.as_mut_ptr()), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_reset(null_mut()), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_save_calibration(null(), buffer.as_mut_ptr().cast(), 64, &mut needed), OTOLITH_ERROR_NULL);
        // A NULL buffer with a length that claims room is "too small", not a write through NULL.
        assert_eq!(otolith_tracker_save_calibration(tracker, null_mut(), 1 << 20, null_mut()), OTOLITH_ERROR_BUFFER_TOO_SMALL);
        assert_eq!(otolith_tracker_load_calibration(null_mut(), json.as_ptr(), null_mut(), 0), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_load_calibration(tracker, null(), buffer.as_mut_ptr().cast(), 64), OTOLITH_ERROR_NULL);
        assert!(otolith_recording_layout_new(null(), buffer.as_mut_ptr().cast(), buffer.len()).is_null());
        assert!(message(&buffer).contains("NULL"));
        assert!(otolith_recording_layout_new(null(), null_mut(), 0).is_null());
        assert_eq!(otolith_recording_is_ignored(null()), 0);
        otolith_recording_layout_free(null_mut());
        let header = CString::new(HEADER).unwrap();
        let layout = otolith_recording_layout_new(header.as_ptr(), null_mut(), 0);
        assert!(!layout.is_null());
        let mut parsed = blank();
        assert_eq!(otolith_recording_parse_line(null(), line.as_ptr(), &mut parsed, null_mut(), 0), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_recording_parse_line(layout, null(), &mut parsed, null_mut(), 0), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_recording_parse_line(layout, line.as_ptr(), null_mut(), null_mut(), 0), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_recording_parse_line(layout, line.as_ptr(), &mut parsed, null_mut(), 0), OTOLITH_LINE_SAMPLE);
        otolith_recording_layout_free(layout);
        otolith_tracker_free(tracker);
    }
}

#[test]
fn hostile_json_is_a_status_and_a_message() {
    let deep = format!("{}{}", "[".repeat(100_000), "]".repeat(100_000));
    let long_key = format!(r#"{{"{}": 1}}"#, "k".repeat(1 << 20));
    let hostile: [&[u8]; 14] = [
        b"",
        b"   ",
        b"null",
        b"[1, 2]",
        b"{\"tilt\": NaN}",
        b"{\"tilt\": {\"time_constant_s\": 1e999}}",
        b"{\"tilt\": {\"time_constant_s\": 1e300}} trailing",
        b"{\"tilt\": {\"time_constant_s\": \"1.5\"}}",
        b"{\"mag_calibration\": {\"min_points\": 100000000000000000000000}}",
        b"{\"tilt\": {\"time_constant_s\": 1}, \"tilt\": {\"time_constant_s\": 2}}",
        b"\xff\xfe{}",
        b"{\"format\": \"otolith-device-calibration\", \"version\": 2}",
        deep.as_bytes(),
        long_key.as_bytes(),
    ];
    let mut err = [0u8; 256];
    let mut out = [0u8; 4096];
    unsafe {
        let tracker = otolith_tracker_new(null(), null_mut(), 0);
        for text in hostile {
            let json = CString::new(text).unwrap();
            err[0] = 0;
            let made = otolith_tracker_new(json.as_ptr(), err.as_mut_ptr().cast(), err.len());
            // Every entry is pinned as rejected (a `continue` on acceptance could not fail).
            let shown = String::from_utf8_lossy(&text[..text.len().min(40)]).into_owned();
            if !made.is_null() {
                otolith_tracker_free(made);
            }
            assert!(made.is_null(), "accepted: {shown:?}");
            assert!(!message(&err).is_empty(), "no message for {shown:?}");
            assert_eq!(
                otolith_tracker_load_calibration(tracker, json.as_ptr(), err.as_mut_ptr().cast(), err.len()),
                OTOLITH_ERROR_PARSE
            );
            assert!(!message(&err).is_empty());
            let status = otolith_calibration_improve(json.as_ptr(), json.as_ptr(), out.as_mut_ptr().cast(), out.len(),
                                                     null_mut(), err.as_mut_ptr().cast(), err.len());
            assert_eq!(status, OTOLITH_ERROR_PARSE);
            assert!(message(&err).starts_with("saved calibration"), "{}", message(&err));
        }
        // And what is well formed is accepted: the rejections above are of the hostile part.
        for text in [&b"{}"[..], b"{\"tilt\": {\"time_constant_s\": 1.5}}"] {
            let json = CString::new(text).unwrap();
            let made = otolith_tracker_new(json.as_ptr(), err.as_mut_ptr().cast(), err.len());
            assert!(!made.is_null(), "rejected {:?}: {}", String::from_utf8_lossy(text), message(&err));
            otolith_tracker_free(made);
        }
        // A one-byte message buffer holds just the NUL.
        let bad = CString::new("{").unwrap();
        let mut one = [0xffu8; 1];
        assert!(otolith_tracker_new(bad.as_ptr(), one.as_mut_ptr().cast(), 1).is_null());
        assert_eq!(one[0], 0);
        otolith_tracker_free(tracker);
    }
}

#[test]
fn hostile_lines_and_samples_are_statuses() {
    let mut err = [0u8; 256];
    unsafe {
        for header in [&b""[..], b"\n", b"t_s,t_s\n", b"\xff\n", b"gyro_x\n", b",,,,\n"] {
            let header = CString::new(header).unwrap();
            assert!(otolith_recording_layout_new(header.as_ptr(), err.as_mut_ptr().cast(), err.len()).is_null());
            assert!(!message(&err).is_empty());
        }
        let header = CString::new(HEADER).unwrap();
        let layout = otolith_recording_layout_new(header.as_ptr(), null_mut(), 0);
        let mut sample = blank();
        let long = format!("{}\n", "1".repeat(1 << 20));
        for line in [&b"0,0,0,0,0,0\n"[..], b"0,0,0,0,0,0,9.8", b"inf,0,0,0,0,0,9.8\n", b"\xff,0,0,0,0,0,9.8\n",
                     b"0,0,0,0,0,0,9.8,1\n", long.as_bytes()] {
            let line = CString::new(line).unwrap();
            assert_eq!(otolith_recording_parse_line(layout, line.as_ptr(), &mut sample, err.as_mut_ptr().cast(), err.len()),
                       OTOLITH_ERROR_PARSE);
            assert!(!message(&err).is_empty());
        }
        otolith_recording_layout_free(layout);

        let tracker = otolith_tracker_new(null(), null_mut(), 0);
        let mut out = OtolithOutput::default();
        for (t_s, value) in [(0.0, 0.0), (f64::NAN, 0.0), (0.001, f64::NAN), (0.002, f64::INFINITY), (0.003, 1e300),
                             (f64::INFINITY, 0.0), (-1e300, 0.0), (1e300, 0.0), (1e300 + 1.0, f64::MIN_POSITIVE)] {
            let sample = OtolithSample {
                t_s,
                gyro: [value; 3],
                accel: [value, value, 9.81],
                mag: [value; 3],
                has_mag: 1,
                temperature_c: value,
                has_temperature: 7, // any non-zero is "has"
            };
            assert_eq!(otolith_tracker_update(tracker, &sample, &mut out), OTOLITH_OK);
            let norm: f64 = out.quaternion.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-9, "{t_s} {value}: {:?}", out.quaternion);
        }
        let mut q = [0.0; 4];
        assert_eq!(otolith_tracker_predict(tracker, f64::INFINITY, q.as_mut_ptr()), OTOLITH_ERROR_INVALID_ARGUMENT);
        assert_eq!(otolith_tracker_predict(tracker, 1e300, q.as_mut_ptr()), OTOLITH_OK);
        assert!(q.iter().all(|v| v.is_finite()));
        otolith_tracker_free(tracker);
    }
}
