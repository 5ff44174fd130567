//! The C ABI as C calls it: status codes, NULLs, messages, ownership, calibration round trip.
#![allow(unsafe_code)] // calling the extern "C" functions

use otolith_c::*;
use std::ffi::{CStr, CString};
use std::ptr::{null, null_mut};

fn still(t_s: f64) -> OtolithSample {
    OtolithSample {
        t_s,
        gyro: [0.01, -0.02, 0.3],
        accel: [0.0, 0.0, 9.81],
        mag: [0.0, 20.0, -40.0],
        has_mag: 1,
        temperature_c: 25.0,
        has_temperature: 1,
    }
}

fn message(buffer: &[u8]) -> String {
    CStr::from_bytes_until_nul(buffer).unwrap().to_str().unwrap().to_owned()
}

#[test]
fn a_tracker_tracks_predicts_and_recentres() {
    let params = CString::new(r#"{"tilt": {"time_constant_s": 1.5}, "position": "neck"}"#).unwrap();
    let mut err = [0u8; 256];
    unsafe {
        let tracker = otolith_tracker_new(params.as_ptr(), err.as_mut_ptr().cast(), err.len());
        assert!(!tracker.is_null(), "{}", message(&err));
        let mut out = OtolithOutput::default();
        for i in 0..2000 {
            assert_eq!(otolith_tracker_update(tracker, &still(i as f64 / 1000.0), &mut out), OTOLITH_OK);
            let norm: f64 = out.quaternion.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-12);
        }
        assert_eq!(out.has_position, 1);
        let mut q = [0.0; 4];
        assert_eq!(otolith_tracker_predict(tracker, 0.02, q.as_mut_ptr()), OTOLITH_OK);
        assert!(q != out.quaternion, "a 0.3 rad/s turn predicts ahead");
        assert_eq!(otolith_tracker_predict(tracker, -1.0, q.as_mut_ptr()), OTOLITH_ERROR_INVALID_ARGUMENT);
        assert_eq!(otolith_tracker_predict(tracker, f64::NAN, q.as_mut_ptr()), OTOLITH_ERROR_INVALID_ARGUMENT);
        assert_eq!(otolith_tracker_recenter(tracker), OTOLITH_OK);
        let mut bad = still(1.0); // time going backwards: skipped, not an error
        bad.gyro = [f64::NAN; 3];
        assert_eq!(otolith_tracker_update(tracker, &bad, &mut out), OTOLITH_OK);
        assert_eq!(out.sample_skipped, 1);
        assert_eq!(otolith_tracker_reset(tracker), OTOLITH_OK);
        otolith_tracker_free(tracker);
    }
}

#[test]
fn nulls_and_bad_params_are_status_codes_and_one_message() {
    let mut err = [0u8; 256];
    unsafe {
        let mut out = OtolithOutput::default();
        assert_eq!(otolith_tracker_update(null_mut(), &still(0.0), &mut out), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_predict(null(), 0.0, null_mut()), OTOLITH_ERROR_NULL);
        assert_eq!(otolith_tracker_recenter(null_mut()), OTOLITH_ERROR_NULL);
        otolith_tracker_free(null_mut());
        for (json, fragment) in [
            (r#"{"tilt": {"time_constant_s": -1}}"#, "tilt.time_constant_s"),
            (r#"{"no_such": 1}"#, "no_such"),
            (r#"{"prediction": {"method": "3"}}"#, "method"),
            ("{", "params_json"),
        ] {
            let json = CString::new(json).unwrap();
            let tracker = otolith_tracker_new(json.as_ptr(), err.as_mut_ptr().cast(), err.len());
            assert!(tracker.is_null());
            assert!(message(&err).contains(fragment), "{}", message(&err));
        }
        // A message is cut to the buffer, always NUL-terminated.
        let json = CString::new(r#"{"no_such": 1}"#).unwrap();
        let mut small = [0xffu8; 8];
        assert!(otolith_tracker_new(json.as_ptr(), small.as_mut_ptr().cast(), small.len()).is_null());
        assert_eq!(message(&small).len(), 7);
        assert!(!CStr::from_ptr(otolith_version()).to_str().unwrap().is_empty());
    }
}

#[test]
fn calibration_saves_and_loads_as_json() {
    unsafe {
        let tracker = otolith_tracker_new(null(), null_mut(), 0);
        let mut out = OtolithOutput::default();
        for i in 0..5000 {
            let mut sample = still(i as f64 / 1000.0);
            sample.gyro = [0.01, -0.02, 0.005]; // at rest: the bias is learned
            otolith_tracker_update(tracker, &sample, &mut out);
        }
        let mut needed = 0usize;
        assert_eq!(otolith_tracker_save_calibration(tracker, null_mut(), 0, &mut needed), OTOLITH_ERROR_BUFFER_TOO_SMALL);
        let mut buffer = vec![0u8; needed];
        assert_eq!(otolith_tracker_save_calibration(tracker, buffer.as_mut_ptr().cast(), needed, &mut needed), OTOLITH_OK);
        let saved = message(&buffer);
        assert!(saved.contains("otolith-device-calibration") && saved.contains("bias_table"), "{saved}");

        let other = otolith_tracker_new(null(), null_mut(), 0);
        let json = CString::new(saved.clone()).unwrap();
        let mut err = [0u8; 256];
        assert_eq!(otolith_tracker_load_calibration(other, json.as_ptr(), err.as_mut_ptr().cast(), err.len()), OTOLITH_OK);
        let mut again = vec![0u8; needed];
        assert_eq!(otolith_tracker_save_calibration(other, again.as_mut_ptr().cast(), needed, null_mut()), OTOLITH_OK);
        assert_eq!(message(&again), saved);

        let bad = CString::new(r#"{"format": "otolith-device-calibration", "version": 1, "gyro": {"scale": [[1e-100, 0, 0], [0, 1e-100, 0], [0, 0, 1e-100]]}}"#).unwrap();
        assert_eq!(otolith_tracker_load_calibration(other, bad.as_ptr(), err.as_mut_ptr().cast(), err.len()), OTOLITH_ERROR_PARSE);
        assert!(message(&err).contains("gyro"), "{}", message(&err));

        // Saving over a file: the core's never-worse rule (tested in the core), through C.
        let factory = CString::new(r#"{"format": "otolith-device-calibration", "version": 1, "accel": {"offset_mps2": [0.1, 0, 0]}}"#).unwrap();
        let mut out = vec![0u8; 4096];
        let status = otolith_calibration_improve(factory.as_ptr(), json.as_ptr(), out.as_mut_ptr().cast(), out.len(), &mut needed, err.as_mut_ptr().cast(), err.len());
        assert_eq!(status, OTOLITH_OK, "{}", message(&err));
        let improved: otolith::device_calibration::DeviceCalibration = serde_json::from_str(&message(&out)).unwrap();
        let learned: otolith::device_calibration::DeviceCalibration = serde_json::from_str(&saved).unwrap();
        assert_eq!(improved.accel_offset_mps2(), Some(otolith::Vector3::new(0.1, 0.0, 0.0)), "the file's offset is kept");
        assert_eq!(improved.gyro.bias_table, learned.gyro.bias_table, "the learned bias is saved");
        assert_eq!(otolith_calibration_improve(null(), json.as_ptr(), null_mut(), 0, &mut needed, null_mut(), 0), OTOLITH_ERROR_BUFFER_TOO_SMALL);
        assert_eq!(otolith_calibration_improve(bad.as_ptr(), json.as_ptr(), out.as_mut_ptr().cast(), out.len(), null_mut(), err.as_mut_ptr().cast(), err.len()), OTOLITH_ERROR_PARSE);
        assert!(message(&err).starts_with("saved calibration") && message(&err).contains("gyro"), "{}", message(&err));
        assert_eq!(otolith_calibration_improve(null(), null(), null_mut(), 0, null_mut(), null_mut(), 0), OTOLITH_ERROR_NULL);
        otolith_tracker_free(tracker);
        otolith_tracker_free(other);
    }
}

#[test]
fn recording_lines_parse_through_the_core() {
    let mut err = [0u8; 256];
    unsafe {
        let header = CString::new("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,mag_x,mag_y,mag_z\n").unwrap();
        let layout = otolith_recording_layout_new(header.as_ptr(), err.as_mut_ptr().cast(), err.len());
        assert!(!layout.is_null(), "{}", message(&err));
        let mut sample = still(0.0);
        let line = CString::new("0.5,1,2,3,4,5,6,,,\n").unwrap();
        assert_eq!(otolith_recording_parse_line(layout, line.as_ptr(), &mut sample, null_mut(), 0), OTOLITH_LINE_SAMPLE);
        assert_eq!((sample.t_s, sample.gyro, sample.has_mag, sample.has_temperature), (0.5, [1.0, 2.0, 3.0], 0, 0));
        let comment = CString::new("# note\n").unwrap();
        assert_eq!(otolith_recording_is_ignored(comment.as_ptr()), 1);
        assert_eq!(otolith_recording_parse_line(layout, comment.as_ptr(), &mut sample, null_mut(), 0), OTOLITH_LINE_IGNORED);
        let bad = CString::new("0.5,1,0_1,3,4,5,6,,,\n").unwrap();
        assert_eq!(otolith_recording_parse_line(layout, bad.as_ptr(), &mut sample, err.as_mut_ptr().cast(), err.len()), OTOLITH_ERROR_PARSE);
        assert!(message(&err).contains("column 'gyro_y'"), "{}", message(&err));
        otolith_recording_layout_free(layout);
        let header = CString::new("t_s,mag_X\n").unwrap();
        assert!(otolith_recording_layout_new(header.as_ptr(), err.as_mut_ptr().cast(), err.len()).is_null());
        assert!(message(&err).contains("unknown column"));
    }
}
