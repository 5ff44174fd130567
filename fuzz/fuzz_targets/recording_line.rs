//! The recording CSV parser on arbitrary text: the first line is the header, the rest data
//! lines. It never panics; an accepted sample has finite required fields, and tracking it
//! gives a unit, finite quaternion.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith::recording::{is_ignored, Layout};
use otolith::{Params, Tracker};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = core::str::from_utf8(data) else { return };
    let mut lines = text.split_inclusive('\n');
    let Some(header) = lines.next() else { return };
    let Ok(layout) = Layout::from_header(header) else { return };
    assert!(layout.cells() <= otolith::recording::COLUMN_COUNT);
    let mut tracker = Tracker::new(Params::default()).unwrap();
    for line in lines {
        if is_ignored(line) {
            continue;
        }
        let Ok(sample) = layout.parse_line(line, line.ends_with('\n')) else { continue };
        assert!(sample.t_s.is_finite() && sample.gyro.iter().chain(sample.accel.iter()).all(|v| v.is_finite()));
        assert!(sample.mag.is_none_or(|m| m.iter().all(|v| v.is_finite())));
        assert!(sample.temperature_c.is_none_or(f64::is_finite));
        let q = tracker.update(&sample).world_from_sensor;
        assert!(q.coords.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() < 1e-9);
    }
});
