//! The paper's Fig. 8 experiment as a test: a simulated 60 s session tracked with gyro only,
//! with tilt correction, and with tilt and yaw correction (factory K, accelerometer offset
//! and magnetometer calibration given, as in `otolith demo`).
//!
//! Measured (seed 1, `otolith demo`, the same figures to 4 digits): final total error
//! 3.3521° / 1.7551° / 0.6986°; inclination RMSE 1.6386° / 0.1067° / 0.1066° (with tilt,
//! yaw and rest detection stepping every 20 ms; every 10 ms, 1.7450° / 0.6952°; before rest
//! detection per 10 ms and the motion bias filter per 50 ms, 1.7217° / 0.6880°; seeds 2 and
//! 3 moved the other way, docs/speed.md; before yaw correction per 10 ms, 0.6963°).
//!
//! With both corrections the heading is held to the reference field the magnetometer
//! gives (heading RMSE 0.50°); tilt alone lets it drift with the gyro's residual bias
//! (0.93°; on this seed the motion bias estimate raises that drift, on seeds 2 and 3 it
//! lowers it).

use otolith::frames::error_angles;
use otolith::mag_calibration::MagCalibration;
use otolith::{Params, Tracker};
use otolith_sim::{simulate, SimConfig};

const TILT_BOUND_DEG: f64 = 0.5; // inclination RMSE with tilt correction
const YAW_FINAL_BOUND_DEG: f64 = 1.5; // final total error with both corrections (see above)

struct Run {
    inclination_rmse_deg: f64,
    final_total_deg: f64,
}

fn run(tilt: bool, yaw: bool) -> Run {
    let recording = simulate(&SimConfig::default());
    let params = Params {
        tilt_correction: tilt,
        yaw_correction: yaw,
        learn_gyro_bias: tilt,
        auto_mag_calibration: yaw,
        gyro_scale: Some(recording.gyro_scale),
        accel_offset_mps2: recording.accel_offset,
        initial_mag_calibration: Some(MagCalibration {
            offset: recording.mag_hard_iron,
            soft_iron: recording.mag_soft_iron.try_inverse().unwrap(),
        }),
        ..Params::default()
    };
    let mut tracker = Tracker::new(params).unwrap();
    let mut squared = 0.0;
    let mut last = 0.0;
    for (sample, truth) in recording.samples.iter().zip(&recording.truth) {
        let output = tracker.update(sample);
        let e = error_angles(&output.world_from_sensor, &truth.world_from_sensor);
        squared += e.inclination_rad.powi(2);
        last = e.total_rad;
    }
    Run {
        inclination_rmse_deg: (squared / recording.samples.len() as f64).sqrt().to_degrees(),
        final_total_deg: last.to_degrees(),
    }
}

#[test]
fn corrections_bound_the_drift_of_dead_reckoning() {
    let gyro_only = run(false, false);
    let tilt = run(true, false);
    let tilt_yaw = run(true, true);
    println!(
        "final total: gyro only {:.4}°, tilt {:.4}°, tilt+yaw {:.4}°; inclination RMSE {:.4}° / {:.4}° / {:.4}°",
        gyro_only.final_total_deg, tilt.final_total_deg, tilt_yaw.final_total_deg,
        gyro_only.inclination_rmse_deg, tilt.inclination_rmse_deg, tilt_yaw.inclination_rmse_deg
    );
    assert!(tilt.inclination_rmse_deg < TILT_BOUND_DEG);
    assert!(gyro_only.inclination_rmse_deg > 2.0 * tilt.inclination_rmse_deg);
    assert!(tilt_yaw.final_total_deg < YAW_FINAL_BOUND_DEG);
    assert!(gyro_only.final_total_deg > 2.0 * tilt_yaw.final_total_deg);
}
