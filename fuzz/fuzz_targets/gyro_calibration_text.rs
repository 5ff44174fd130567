//! A saved gyro calibration (text) from arbitrary bytes: it never panics; what loads writes
//! back to the same calibration, and corrects a plausible rate to a finite one at any
//! temperature (a loaded file never makes the tracker output NaN).
#![no_main]

use libfuzzer_sys::fuzz_target;
use otolith::gyro_calibration::GyroCalibration;
use otolith::Vector3;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = core::str::from_utf8(data) else { return };
    let Ok(calibration) = GyroCalibration::from_text(text) else { return };
    let again = GyroCalibration::from_text(&calibration.to_text()).expect("a written calibration reads back");
    assert_eq!(again.to_text(), calibration.to_text());
    let rate = Vector3::new(30.0, -30.0, 30.0); // rad/s, beyond any head
    for temperature_c in [None, Some(-40.0), Some(25.0), Some(85.0), Some(1e300)] {
        let corrected = calibration.correct(&rate, temperature_c);
        assert!(corrected.iter().all(|v| v.is_finite()), "{corrected:?} at {temperature_c:?}");
    }
});
