//! A FreePIE (Android IMU) datagram from arbitrary bytes (otolith-io's parser): never
//! panics; an accepted datagram gives finite readings.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith_io::freepie::parse_datagram;

fuzz_target!(|data: &[u8]| {
    if let Ok(sample) = parse_datagram(data) {
        assert!(sample.gyro.iter().chain(sample.accel.iter()).all(|v| v.is_finite()));
        assert!(sample.mag.is_none_or(|m| m.iter().all(|v| v.is_finite())));
    }
});
