//! The yaw loop's two error sources over time, against a reference orientation (issue 8: does
//! the gyro's vertical bias, or what the tracker knows of it, tell when a shorter yaw τ pays?).
//! A diagnostic kept for the record in docs/method.md ("The yaw τ from how well the vertical
//! bias is known"), not a bench.
//!
//! ```text
//! cargo run --release -p otolith --example yaw_trace -- IN TRUTH [BIAS|-] [STEP_S] [--set=NAME=VALUE]...
//! ```
//!
//! `IN` is `batch_profile`'s input (little-endian f64: rate Hz, n, n rows of gyro, accel,
//! mag); `TRUTH` n × 4 f64, the reference `world_from_sensor` (w first, NaN where absent);
//! `BIAS` n × 3 f64, the gyro's true bias (the simulator's gyro minus its true rate), or `-`.
//! `yaw_trace_inputs.py` writes them for a stand-in (`vibration/4`) or a BROAD trial (`01`).
//! `SIXD=1` in the environment runs without the magnetometer.
//!
//! Every `STEP_S` (default 10) it prints the means over the step of: the 9D heading error
//! against the reference (deg); the gyro-only heading `D` = the error minus the yaw
//! corrections applied so far (deg) and its rate over the step (the vertical drift the yaw
//! loop must follow, °/s); with `BIAS`, the true vertical bias error `u·(b − b̂_applied)`
//! (`u = Rᵀẑ`, °/s); the motion-bias filter's vertical spread `√(uᵀPu)` (°/s); the applied
//! motion estimate's vertical part (°/s); seconds since the last rest; whether yaw corrects
//! and the table knows the bias; and the magnetometer's heading under the *reference*
//! orientation relative to its first reading, `M` (deg; mean and spread over the step: the
//! field's own heading error, what the loop pulls the heading towards). Last line: the
//! heading RMSE over t ≥ 30 s.

#[path = "support/set_param.rs"]
mod set_param;

use otolith::{Params, Sample, Tracker, UnitQuaternion, Vector3};

fn read(path: &str) -> Vec<f64> {
    std::fs::read(path)
        .expect("an input file")
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

/// The rotation about up of a (nearly vertical-axis) world-frame rotation, rad.
fn twist_about_up(q: &UnitQuaternion<f64>) -> f64 {
    wrap(2.0 * q.k.atan2(q.w))
}

/// Running sums over one step.
#[derive(Default)]
struct Step {
    n: f64,
    error: f64,
    true_vertical: f64,
    applied_vertical: f64,
    vertical_variance: f64,
    mag_n: f64,
    mag: f64,
    mag_sq: f64,
}

fn main() {
    let (sets, args): (Vec<String>, Vec<String>) = std::env::args().partition(|a| a.starts_with("--set="));
    let mut params = Params::default();
    for assignment in &sets {
        set_param::set_param(&mut params, &assignment["--set=".len()..]).expect("a valid --set");
    }
    let with_mag = std::env::var_os("SIXD").is_none();
    let input = read(&args[1]);
    let (rate_hz, n) = (input[0], input[1] as usize);
    let truth = read(&args[2]);
    let bias = args.get(3).filter(|p| *p != "-").map(|p| read(p));
    let step_s: f64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let step_samples = ((step_s * rate_hz).round() as usize).max(1);
    let mut tracker = Tracker::new(params.clone()).expect("valid parameters");
    tracker.set_prediction_history(false);
    let (mut yaw_applied, mut last_yaw_applied, mut since_rest_s) = (0.0f64, 0.0f64, 0.0f64);
    let (mut first_mag_heading, mut last_drift, mut total_sq, mut total_n) = (None::<f64>, 0.0f64, 0.0f64, 0usize);
    let mut step = Step::default();
    println!("    t error_deg D_deg dD/dt_dps true_vertical_dps sqrt(uPu)_dps applied_vertical_dps since_rest_s corrects knows M_deg M_spread_deg");
    for i in 0..n {
        let row = &input[2 + 9 * i..2 + 9 * i + 9];
        let sample = Sample {
            t_s: i as f64 / rate_hz,
            gyro: Vector3::new(row[0], row[1], row[2]),
            accel: Vector3::new(row[3], row[4], row[5]),
            mag: with_mag.then(|| Vector3::new(row[6], row[7], row[8])),
            temperature_c: None,
        };
        let output = tracker.update(&sample);
        let state = tracker.state();
        since_rest_s = if output.diagnostics.at_rest { 0.0 } else { since_rest_s + 1.0 / rate_hz };
        yaw_applied += wrap(state.yaw_applied_rad - last_yaw_applied);
        last_yaw_applied = state.yaw_applied_rad;
        let reference = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            truth[4 * i],
            truth[4 * i + 1],
            truth[4 * i + 2],
            truth[4 * i + 3],
        ));
        let q = output.world_from_sensor;
        let error = twist_about_up(&(q * reference.inverse()));
        let up_sensor = q.inverse() * Vector3::z();
        let table_bias = -state.gyro_calibration.correct(&Vector3::zeros(), None);
        if let Some(bias) = &bias {
            let true_bias = Vector3::new(bias[3 * i], bias[3 * i + 1], bias[3 * i + 2]);
            step.true_vertical += up_sensor.dot(&(true_bias - table_bias - state.motion_bias.applied_bias));
        }
        step.applied_vertical += up_sensor.dot(&state.motion_bias.applied_bias);
        step.vertical_variance += (up_sensor.transpose() * state.motion_bias.covariance * up_sensor)[0];
        step.error += error;
        step.n += 1.0;
        if sample.t_s >= 30.0 && error.is_finite() {
            total_sq += error * error;
            total_n += 1;
        }
        if reference.w.is_finite() {
            let field = reference * Vector3::new(row[6], row[7], row[8]);
            let heading = field.y.atan2(field.x);
            let m = wrap(heading - *first_mag_heading.get_or_insert(heading));
            step.mag += m;
            step.mag_sq += m * m;
            step.mag_n += 1.0;
        }
        if (i + 1) % step_samples == 0 {
            let drift = wrap(error - yaw_applied);
            let drift_rate = wrap(drift - last_drift) / step_s;
            last_drift = drift;
            let mag_mean = step.mag / step.mag_n;
            let mag_spread = (step.mag_sq / step.mag_n - mag_mean * mag_mean).max(0.0).sqrt();
            println!(
                "{:5.0} {:6.2} {:8.2} {:10.4} {:10.4} {:10.4} {:10.4} {:8.1} {} {}  {:7.2} {:6.2}",
                (i + 1) as f64 / rate_hz,
                (step.error / step.n).to_degrees(),
                drift.to_degrees(),
                drift_rate.to_degrees(),
                if bias.is_some() { (step.true_vertical / step.n).to_degrees() } else { f64::NAN },
                (step.vertical_variance / step.n).sqrt().to_degrees(),
                (step.applied_vertical / step.n).to_degrees(),
                since_rest_s,
                u8::from(state.yaw.corrects_heading(&params.yaw)),
                u8::from(state.gyro_calibration.knows_bias(None)),
                mag_mean.to_degrees(),
                mag_spread.to_degrees(),
            );
            step = Step::default();
        }
    }
    println!("heading_rmse_after_30s_deg {:.3}", (total_sq / total_n as f64).sqrt().to_degrees());
}
