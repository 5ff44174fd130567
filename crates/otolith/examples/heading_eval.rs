//! Heading quality on the simulator, as a user's device would see it (issue 8, part 2).
//!
//! ```text
//! cargo run --release -p otolith --example heading_eval -- [--seeds=1-10] [--duration=300]
//!     [--preset=default|slow|fast|still] [--true-mag-calibration] [--set=FIELD.PATH=VALUE]...
//! ```
//!
//! Each seed's session is tracked twice with default parameters, the factory gyro scale
//! and accelerometer offset given (as a headset ships them) and **no magnetometer
//! calibration** unless `--true-mag-calibration` (the simulator's true hard and soft iron:
//! an upper bound, not a user's device): once in 9D and once in 6D (magnetometer removed).
//!
//! Per session it prints, in degrees: the heading *wander* — the signed heading error minus
//! its median over 5–15 s, RMSE over t ≥ 5 s — for 9D and 6D; the absolute heading error
//! (RMSE over t ≥ 5 s, and at the end); the largest heading step between two samples beyond
//! the gyro's own motion (a calibration snap shows here); and the magnetometer calibrations
//! accepted.

#[path = "support/set_param.rs"]
mod set_param;

use otolith::{Params, Sample, Tracker, UnitQuaternion};
use set_param::set_param;
use otolith_sim::{simulate, SimConfig};
use std::process::ExitCode;

const WANDER_WINDOW_S: (f64, f64) = (5.0, 15.0);

struct Session {
    wander_rmse_deg: f64,
    heading_rmse_deg: f64,
    final_heading_deg: f64,
    max_step_deg: f64,
    calibrations: u64,
    calibrator: String,
}

/// Signed heading error of `estimate` against `truth`, rad in (−π, π]: the rotation about
/// world up of `estimate ⊗ truth*`.
fn signed_heading_error(estimate: &UnitQuaternion<f64>, truth: &UnitQuaternion<f64>) -> f64 {
    let e = estimate * truth.inverse();
    let (w, z) = if e.w < 0.0 { (-e.w, -e.k) } else { (e.w, e.k) };
    2.0 * z.atan2(w)
}

fn wrap(angle: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    angle - two_pi * ((angle + std::f64::consts::PI) / two_pi).floor()
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    if values.is_empty() {
        0.0
    } else {
        values[values.len() / 2]
    }
}

fn run(params: &Params, samples: &[Sample], truth: &[otolith_sim::Truth], true_calibration: &otolith::mag_calibration::MagCalibration) -> Session {
    let mut publications = String::new();
    let mut tracker = Tracker::new(params.clone()).expect("valid parameters");
    let mut errors = Vec::with_capacity(samples.len());
    let mut max_step: f64 = 0.0;
    let mut previous: Option<f64> = None;
    let mut calibrations = 0;
    let (mut used, mut first_used) = (0usize, None::<f64>);
    for (sample, truth) in samples.iter().zip(truth) {
        let output = tracker.update(sample);
        let error = signed_heading_error(&output.world_from_sensor, &truth.world_from_sensor);
        if let Some(previous) = previous {
            max_step = max_step.max(wrap(error - previous).abs());
        }
        previous = Some(error);
        errors.push(error);
        if output.diagnostics.counts.mag_calibrations != calibrations {
            let c = tracker.state().mag_calibration;
            let offset_error = (c.offset - true_calibration.offset).norm();
            let ratio = c.soft_iron * true_calibration.soft_iron.try_inverse().unwrap_or_default();
            let scale = ratio.determinant().cbrt();
            let soft_error = (ratio / scale - otolith::Matrix3::identity()).norm();
            let aided = tracker.state().aided_mag_in_use;
            publications += &format!(
                " [{:.0} s {} offset err {:.2} µT soft err {:.3} u {:?}]",
                truth.t_s,
                if aided { "aided" } else { "fit" },
                offset_error,
                soft_error,
                tracker.state().aided_mag_calibrator.published().map(|f| f.uncertainty_rad)
            );
        }
        calibrations = output.diagnostics.counts.mag_calibrations;
        if sample.mag.is_some() && !output.diagnostics.mag_rejected && truth.t_s > 2.0 {
            used += 1;
            first_used.get_or_insert(truth.t_s);
        }
    }
    // Unwrap so that the wander is continuous through ±180°.
    let mut unwrapped = Vec::with_capacity(errors.len());
    let mut last = 0.0;
    for (i, e) in errors.iter().enumerate() {
        let value = if i == 0 { *e } else { last + wrap(e - last) };
        unwrapped.push(value);
        last = value;
    }
    let mut window: Vec<f64> = truth
        .iter()
        .zip(&unwrapped)
        .filter(|(t, _)| t.t_s >= WANDER_WINDOW_S.0 && t.t_s <= WANDER_WINDOW_S.1)
        .map(|(_, e)| *e)
        .collect();
    let offset = median(&mut window);
    let (mut wander, mut absolute, mut n) = (0.0, 0.0, 0usize);
    for (t, (e, raw)) in truth.iter().zip(unwrapped.iter().zip(&errors)) {
        if t.t_s >= WANDER_WINDOW_S.0 {
            wander += (e - offset).powi(2);
            absolute += raw.powi(2);
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    let mut trace = String::new();
    for mark in [1.0, 3.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 45.0, 60.0, 120.0, 200.0, 299.0] {
        if let Some(i) = truth.iter().position(|t| t.t_s >= mark) {
            trace += &format!(" {mark:.0}s:{:.2}", (unwrapped[i] - offset).to_degrees());
        }
    }
    let c = &tracker.state().mag_calibrator;
    let last = tracker.state().aided_mag_calibrator.last_fit();
    let calibrator = format!(
        "wander at{trace}\n      aided windows {:?} last u {:?} rms {:?}; publications{publications}\n      mag used after 2 s: {used} from {first_used:?} s; points {} fits {} rejected {} last: {}",
        tracker.state().aided_mag_calibrator.window_counts(),
        last.map(|f| f.uncertainty_rad),
        last.map(|f| f.rms_residual_ut),
        c.point_count(),
        c.fits_attempted(),
        c.rejected_fits(),
        c.last_rejection().map(|e| e.to_string()).unwrap_or_default()
    );
    Session {
        wander_rmse_deg: (wander / n).sqrt().to_degrees(),
        heading_rmse_deg: (absolute / n).sqrt().to_degrees(),
        final_heading_deg: errors.last().copied().unwrap_or(0.0).to_degrees(),
        max_step_deg: max_step.to_degrees(),
        calibrations,
        calibrator,
    }
}

fn parse_seeds(text: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("--seeds: `{text}` is not N or N-M");
    match text.split_once('-') {
        Some((a, b)) => {
            let (a, b): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
            Ok((a..=b).collect())
        }
        None => Ok(vec![text.parse().map_err(|_| bad())?]),
    }
}

fn main() -> ExitCode {
    let mut seeds: Vec<u64> = (1..=10).collect();
    let mut duration_s = 300.0;
    let mut preset = "default".to_string();
    let mut true_mag = false;
    let mut verbose = false;
    let mut base = Params::default();
    for argument in std::env::args().skip(1) {
        let result = if let Some(v) = argument.strip_prefix("--seeds=") {
            parse_seeds(v).map(|s| seeds = s)
        } else if let Some(v) = argument.strip_prefix("--duration=") {
            v.parse().map(|d| duration_s = d).map_err(|_| format!("--duration: `{v}`"))
        } else if let Some(v) = argument.strip_prefix("--preset=") {
            preset = v.to_string();
            Ok(())
        } else if argument == "--verbose" {
            verbose = true;
            Ok(())
        } else if argument == "--true-mag-calibration" {
            true_mag = true;
            Ok(())
        } else if let Some(v) = argument.strip_prefix("--set=") {
            set_param(&mut base, v)
        } else {
            Err(format!("unknown argument `{argument}`"))
        };
        if let Err(message) = result {
            eprintln!("heading_eval: {message}");
            return ExitCode::FAILURE;
        }
    }
    if let Err(e) = base.validate() {
        eprintln!("heading_eval: {e}");
        return ExitCode::FAILURE;
    }
    let config = match preset.as_str() {
        "default" => SimConfig::default(),
        "slow" => SimConfig::slow(),
        "fast" => SimConfig::fast(),
        "still" => SimConfig::still(),
        other => {
            eprintln!("heading_eval: unknown preset `{other}`");
            return ExitCode::FAILURE;
        }
    };
    println!(
        "preset {preset}, {duration_s} s, factory gyro scale + accel offset, {}",
        if true_mag { "TRUE magnetometer calibration given" } else { "no magnetometer calibration" }
    );
    println!("seed  wander9D  wander6D  heading9D  final9D  step9D  calibrations");
    let (mut sum9, mut sum6, mut worst9, mut worst_ratio) = (0.0, 0.0, 0.0f64, 0.0f64);
    for &seed in &seeds {
        let recording = simulate(&config.clone().reseeded(seed).with_duration_s(duration_s));
        let params = Params {
            gyro_scale: Some(recording.gyro_scale),
            accel_offset_mps2: recording.accel_offset,
            initial_mag_calibration: true_mag.then(|| otolith::mag_calibration::MagCalibration {
                offset: recording.mag_hard_iron,
                soft_iron: recording.mag_soft_iron.try_inverse().expect("invertible soft iron"),
            }),
            ..base.clone()
        };
        let true_calibration = otolith::mag_calibration::MagCalibration {
            offset: recording.mag_hard_iron,
            soft_iron: recording.mag_soft_iron.try_inverse().expect("invertible soft iron"),
        };
        let nine = run(&params, &recording.samples, &recording.truth, &true_calibration);
        let six_samples: Vec<Sample> = recording.samples.iter().map(|s| Sample { mag: None, ..*s }).collect();
        let six = run(&params, &six_samples, &recording.truth, &true_calibration);
        println!(
            "{seed:>4}  {:>8.3}  {:>8.3}  {:>9.3}  {:>7.2}  {:>6.3}  {:>4}",
            nine.wander_rmse_deg, six.wander_rmse_deg, nine.heading_rmse_deg, nine.final_heading_deg,
            nine.max_step_deg, nine.calibrations
        );
        if verbose {
            println!("      {}; hard iron {:.1} µT, field {:.1} µT", nine.calibrator, recording.mag_hard_iron.norm(), recording.magnetic_field_world.norm());
        }
        sum9 += nine.wander_rmse_deg;
        sum6 += six.wander_rmse_deg;
        worst9 = worst9.max(nine.wander_rmse_deg);
        worst_ratio = worst_ratio.max(nine.wander_rmse_deg / six.wander_rmse_deg.max(1e-9));
    }
    let n = seeds.len().max(1) as f64;
    println!(
        "mean wander 9D {:.3}°, 6D {:.3}°; worst 9D {:.3}°; worst 9D/6D ratio {:.3}",
        sum9 / n,
        sum6 / n,
        worst9,
        worst_ratio
    );
    ExitCode::SUCCESS
}
