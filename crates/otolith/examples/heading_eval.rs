//! Heading quality on the simulator, as a user's device would see it (issue 8, part 2).
//!
//! ```text
//! cargo run --release -p otolith --example heading_eval -- [--seeds=1-10] [--duration=300]
//!     [--preset=default|slow|fast|still] [--true-mag-calibration]
//!     [--given-soft-iron-residual=F] [--given-hard-iron-residual-ut=X] [--set=FIELD.PATH=VALUE]...
//! ```
//!
//! Each seed's session is tracked twice with default parameters, the factory gyro scale
//! and accelerometer offset given (as a headset ships them) and **no magnetometer
//! calibration** unless `--true-mag-calibration` (the simulator's true hard and soft iron:
//! an upper bound, not a user's device), or, with `--given-soft-iron-residual` and/or
//! `--given-hard-iron-residual-ut`, a given calibration as a user routine leaves it: the true
//! one with a residual soft iron `diag(1 + F, 1 − F, 1)` and the hard iron off by `X` µT
//! along `(1, −1, 1)/√3` (`Recording::mag_calibration_with_residual`): once in 9D and once in
//! 6D (magnetometer removed).
//!
//! Per session it prints, in degrees: the heading *wander* — the signed heading error minus
//! its median over 5–15 s, RMSE over t ≥ 5 s — for 9D and 6D; the absolute heading error
//! (RMSE over t ≥ 5 s, and at the end); the largest heading step between two samples beyond
//! the gyro's own motion after the start's alignment (a calibration snap shows here); and
//! the magnetometer calibrations accepted; the 9D/6D ratio of the wander, and a PASS/FAIL
//! line against issue 8's target (every seed's 9D wander ≤ 1.5° and ≤ its 6D wander).
//! `--verbose` adds, per seed, the wander over time and each calibration accepted, how far
//! from the simulator's truth.

#[path = "support/set_param.rs"]
mod set_param;

use otolith::mag_calibration::MagCalibration;
use otolith::{Params, Sample, Tracker};
use set_param::set_param;
use otolith_sim::heading_wander::{signed_heading_error, wrap};
use otolith_sim::{simulate, HeadingWander, SimConfig, WANDER_WINDOW_S};
use std::process::ExitCode;

/// Issue 8's target: heading wander RMSE per seed, degrees.
const WANDER_TARGET_DEG: f64 = 1.5;
/// Steps before this time are the start's heading alignment (the estimate starts from the
/// accelerometer alone and turns to the first magnetometer reading, which may come a few
/// milliseconds later), not a calibration snap, s.
const START_ALIGNMENT_S: f64 = 0.1;

struct Session {
    wander_rmse_deg: f64,
    heading_rmse_deg: f64,
    final_heading_deg: f64,
    max_step_deg: f64,
    calibrations: u64,
    detail: String,
}

fn run(params: &Params, samples: &[Sample], truth: &[otolith_sim::Truth], true_calibration: &MagCalibration) -> Session {
    let mut tracker = Tracker::new(params.clone()).expect("valid parameters");
    let mut wander = HeadingWander::new(WANDER_WINDOW_S);
    let (mut max_step, mut previous, mut absolute, mut n, mut last_error) = (0.0f64, None::<f64>, 0.0, 0usize, 0.0);
    let (mut calibrations, mut publications, mut trace) = (0, String::new(), String::new());
    let mut marks = [3.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 45.0, 60.0, 120.0, 200.0, 299.0].into_iter().peekable();
    for (sample, truth) in samples.iter().zip(truth) {
        let output = tracker.update(sample);
        let error = signed_heading_error(&output.world_from_sensor, &truth.world_from_sensor);
        if let Some(previous) = previous.filter(|_| truth.t_s >= START_ALIGNMENT_S) {
            max_step = max_step.max(wrap(error - previous).abs());
        }
        previous = Some(error);
        last_error = error;
        wander.add(truth.t_s, &output.world_from_sensor, &truth.world_from_sensor);
        if truth.t_s >= WANDER_WINDOW_S.0 {
            absolute += error * error;
            n += 1;
        }
        if marks.peek().is_some_and(|mark| truth.t_s >= *mark) {
            trace += &format!(" {:.0}s:{:.2}", marks.next().unwrap_or_default(), wander.last_rad().to_degrees());
        }
        if tracker.state().counts.mag_calibrations != calibrations {
            // How far the calibration now in use is from the simulator's truth.
            let state = tracker.state();
            let c = state.mag_calibration;
            let ratio = c.soft_iron * true_calibration.soft_iron.try_inverse().unwrap_or_default();
            let soft_error = (ratio / ratio.determinant().cbrt() - otolith::Matrix3::identity()).norm();
            publications += &format!(
                " [{:.0} s {}: hard iron off {:.2} µT, soft iron off {:.3}, u {:?}]",
                truth.t_s,
                if state.aided_mag_in_use { "aided" } else { "magnitude fit" },
                (c.offset - true_calibration.offset).norm(),
                soft_error,
                state.aided_mag_calibrator.published().map(|f| f.uncertainty_rad)
            );
        }
        calibrations = tracker.state().counts.mag_calibrations;
    }
    let state = tracker.state();
    let last = state.aided_mag_calibrator.last_fit();
    let detail = format!(
        "wander (° after the 5–15 s median) at{trace}\n      aided windows kept/dropped {:?}, last fit u {:?} rad, residual {:?} µT; calibrations{publications}",
        state.aided_mag_calibrator.window_counts(),
        last.map(|f| f.uncertainty_rad),
        last.map(|f| f.rms_residual_ut),
    );
    Session {
        wander_rmse_deg: wander.rms_rad().to_degrees(),
        heading_rmse_deg: (absolute / n.max(1) as f64).sqrt().to_degrees(),
        final_heading_deg: last_error.to_degrees(),
        max_step_deg: max_step.to_degrees(),
        calibrations,
        detail,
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
    let (mut soft_residual, mut hard_residual_ut) = (None::<f64>, None::<f64>);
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
        } else if let Some(v) = argument.strip_prefix("--given-soft-iron-residual=") {
            v.parse().map(|f| soft_residual = Some(f)).map_err(|_| format!("--given-soft-iron-residual: `{v}`"))
        } else if let Some(v) = argument.strip_prefix("--given-hard-iron-residual-ut=") {
            v.parse().map(|x| hard_residual_ut = Some(x)).map_err(|_| format!("--given-hard-iron-residual-ut: `{v}`"))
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
    let residual = (soft_residual.is_some() || hard_residual_ut.is_some()).then(|| {
        let f = soft_residual.unwrap_or(0.0);
        let soft = otolith::Matrix3::from_diagonal(&otolith::Vector3::new(1.0 + f, 1.0 - f, 1.0));
        (soft, otolith::Vector3::new(1.0, -1.0, 1.0) * (hard_residual_ut.unwrap_or(0.0) / 3f64.sqrt()))
    });
    println!(
        "preset {preset}, {duration_s} s, factory gyro scale + accel offset, {}",
        match (true_mag, residual.is_some()) {
            (_, true) => format!(
                "given magnetometer calibration: truth with soft-iron residual {} and hard iron off {} µT",
                soft_residual.unwrap_or(0.0),
                hard_residual_ut.unwrap_or(0.0)
            ),
            (true, false) => "TRUE magnetometer calibration given".to_string(),
            (false, false) => "no magnetometer calibration".to_string(),
        }
    );
    println!("seed  wander9D  wander6D  9D/6D  heading9D  final9D  step9D  calibrations");
    let (mut sum9, mut sum6, mut worst9, mut worst_ratio) = (0.0, 0.0, 0.0f64, 0.0f64);
    let mut failing = Vec::new();
    for &seed in &seeds {
        let recording = simulate(&config.clone().reseeded(seed).with_duration_s(duration_s));
        let true_calibration = recording.true_mag_calibration();
        let given = match &residual {
            Some((soft, hard)) => Some(recording.mag_calibration_with_residual(soft, hard)),
            None => true_mag.then_some(true_calibration),
        };
        let params = Params {
            gyro_scale: Some(recording.gyro_scale),
            accel_offset_mps2: recording.accel_offset,
            initial_mag_calibration: given,
            ..base.clone()
        };
        let nine = run(&params, &recording.samples, &recording.truth, &true_calibration);
        let six_samples = recording.samples_without_mag();
        let six = run(&params, &six_samples, &recording.truth, &true_calibration);
        let ratio = nine.wander_rmse_deg / six.wander_rmse_deg.max(1e-9);
        println!(
            "{seed:>4}  {:>8.3}  {:>8.3}  {ratio:>5.2}  {:>9.3}  {:>7.2}  {:>6.3}  {:>4}",
            nine.wander_rmse_deg, six.wander_rmse_deg, nine.heading_rmse_deg, nine.final_heading_deg,
            nine.max_step_deg, nine.calibrations
        );
        if verbose {
            println!(
                "      {}\n      hard iron {:.1} µT, field {:.1} µT",
                nine.detail,
                recording.mag_hard_iron.norm(),
                recording.magnetic_field_world.norm()
            );
        }
        if nine.wander_rmse_deg > WANDER_TARGET_DEG || ratio > 1.0 {
            failing.push(seed);
        }
        sum9 += nine.wander_rmse_deg;
        sum6 += six.wander_rmse_deg;
        worst9 = worst9.max(nine.wander_rmse_deg);
        worst_ratio = worst_ratio.max(ratio);
    }
    let n = seeds.len().max(1) as f64;
    println!(
        "mean wander 9D {:.3}°, 6D {:.3}°; worst 9D {:.3}°; worst 9D/6D ratio {:.3}",
        sum9 / n,
        sum6 / n,
        worst9,
        worst_ratio
    );
    if failing.is_empty() {
        println!("PASS: every seed's 9D wander ≤ {WANDER_TARGET_DEG}° and ≤ its 6D wander");
    } else {
        println!("FAIL: 9D wander > {WANDER_TARGET_DEG}° or > 6D on seeds {failing:?}");
    }
    ExitCode::SUCCESS
}
