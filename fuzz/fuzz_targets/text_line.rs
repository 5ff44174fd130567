//! Serial/UDP text lines (otolith-io's stream reader over the core's recording parser): the
//! first line is a `--units` spec, the second the header, the rest data lines. Never
//! panics; an accepted sample has finite readings (time may be NaN: stamped on arrival).
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith_io::text_line::{parse_line, Columns, Line, Units};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = core::str::from_utf8(data) else { return };
    let mut lines = text.split_inclusive('\n');
    let units = Units::parse(lines.next().unwrap_or("").trim()).unwrap_or_default();
    let Some(Ok(columns)) = lines.next().map(Columns::parse) else { return };
    let mut scratch = String::new();
    for line in lines {
        if let Ok(Line::Sample(sample)) = parse_line(line, line.ends_with('\n'), &columns, &units, &mut scratch) {
            assert!(sample.gyro.iter().chain(sample.accel.iter()).all(|v| v.is_finite()), "{sample:?}");
            assert!(sample.mag.is_none_or(|m| m.iter().all(|v| v.is_finite())));
        }
    }
});
