//! A Rift DK1/DK2 input report from arbitrary bytes (otolith-io's parser): never panics;
//! what decodes encodes back to a report that decodes to the same value.
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith_io::rift::{encode_report, parse_report};

fuzz_target!(|data: &[u8]| {
    if let Ok(report) = parse_report(data) {
        let again = parse_report(&encode_report(&report)).expect("an encoded report decodes");
        assert_eq!(again, report);
    }
});
