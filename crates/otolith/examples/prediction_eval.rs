//! Prediction error table in the paper's protocol (sec. VII), for every method and horizon.
//!
//! ```text
//! cargo run -p otolith --example prediction_eval -- FILE.csv [FILE.csv ...]
//! cargo run -p otolith --example prediction_eval -- --sim fast|slow|default [SEED] [DURATION_S]
//! ```
//!
//! `--dump=PATH` (after `--set`, for one file) writes the per-sample errors against the
//! estimate of every method and horizon, counted samples only, as CSV.
//! `--set=FIELD=VALUE` (repeatable, first) sets a field of `Params` by its dotted name, e.g.
//! `--set=prediction.window_s=0.03`. `--gyro-only` next (before the files) turns the tracker's tilt and yaw corrections off,
//! so that the estimate is pure dead reckoning and the table shows the prediction error
//! alone.
//!
//! A CSV file has a header line naming its columns; required `t_s, gyro_x, gyro_y, gyro_z,
//! accel_x, accel_y, accel_z` (s, rad/s, m/s²), optional `mag_x, mag_y, mag_z` (µT, NaN or
//! empty = no reading), `truth_w, truth_x, truth_y, truth_z` (w-first `world_from_sensor`,
//! NaN rows allowed) and `movement` (1 = the sample counts). Without `movement`, a sample
//! counts when its gyro rate is above 10 °/s.
//!
//! Each sample is run through `otolith::Tracker` (default parameters); after it, every
//! method predicts from the tracker's estimate for each horizon. A prediction made at `t`
//! for `t + h` is compared (angle in degrees) with
//! * `estimate` — the tracker's own estimate at `t + h`, slerped between samples (the
//!   paper's evaluation);
//! * `truth` — the ground truth at `t + h`, when given;
//! * `truth_motion` — the predicted motion `q̂(t)⁻¹ q_pred` against the true motion
//!   `q(t)⁻¹ q(t + h)`: the prediction error without the tracker's absolute error.
//!
//! Average and worst error over the counted samples are printed per file, then over all
//! files (average of the files' averages, worst of the worst).

#[path = "support/set_param.rs"]
mod set_param;

use otolith::prediction::PredictionMethod;
use set_param::set_param;
use otolith::{Params, Sample, Tracker, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::process::ExitCode;

const HORIZONS_S: [f64; 4] = [0.02, 0.04, 0.06, 0.1];
const MOVING_RATE_RAD_S: f64 = 10.0 * std::f64::consts::PI / 180.0;

struct Recording {
    name: String,
    samples: Vec<Sample>,
    truth: Option<Vec<Option<UnitQuaternion<f64>>>>,
    movement: Vec<bool>,
}

fn read_csv(path: &str) -> Result<Recording, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or(format!("{path}: empty file"))?.split(',').map(str::trim).collect();
    let column = |name: &str| header.iter().position(|h| *h == name);
    let required = ["t_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"];
    let mut index = HashMap::new();
    for name in required {
        index.insert(name, column(name).ok_or(format!("{path}: no column `{name}`"))?);
    }
    let mag = match (column("mag_x"), column("mag_y"), column("mag_z")) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let truth_columns = match (column("truth_w"), column("truth_x"), column("truth_y"), column("truth_z")) {
        (Some(w), Some(x), Some(y), Some(z)) => Some([w, x, y, z]),
        _ => None,
    };
    let movement_column = column("movement");
    let mut samples = Vec::new();
    let mut truth = Vec::new();
    let mut movement = Vec::new();
    for (number, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let value = |i: usize| -> f64 { fields.get(i).and_then(|f| f.trim().parse().ok()).unwrap_or(f64::NAN) };
        let v3 = |c: [usize; 3]| Vector3::new(value(c[0]), value(c[1]), value(c[2]));
        let gyro = v3([index["gyro_x"], index["gyro_y"], index["gyro_z"]]);
        let accel = v3([index["accel_x"], index["accel_y"], index["accel_z"]]);
        let t = value(index["t_s"]);
        if !t.is_finite() {
            return Err(format!("{path}:{}: bad t_s", number + 2));
        }
        let mut sample = Sample::new(t, gyro, accel);
        if let Some(c) = mag {
            let m = v3(c);
            if m.iter().all(|v| v.is_finite()) {
                sample = sample.with_mag(m);
            }
        }
        if let Some(c) = truth_columns {
            let q = nalgebra::Quaternion::new(value(c[0]), value(c[1]), value(c[2]), value(c[3]));
            truth.push(q.coords.iter().all(|v| v.is_finite()).then(|| UnitQuaternion::new_normalize(q)));
        }
        movement.push(match movement_column {
            Some(c) => value(c) > 0.5,
            None => gyro.norm() > MOVING_RATE_RAD_S,
        });
        samples.push(sample);
    }
    Ok(Recording { name: path.to_string(), samples, truth: truth_columns.map(|_| truth), movement })
}

fn simulated(preset: &str, seed: u64, duration_s: f64) -> Recording {
    let config = match preset {
        "slow" => otolith_sim::SimConfig::slow(),
        "default" => otolith_sim::SimConfig::default(),
        _ => otolith_sim::SimConfig::fast(),
    }
    .reseeded(seed)
    .with_duration_s(duration_s);
    let recording = otolith_sim::simulate(&config);
    Recording {
        name: format!("sim {preset} seed {seed} ({} Hz)", config.rate_hz),
        samples: recording.samples.clone(),
        truth: Some(recording.truth.iter().map(|t| Some(t.world_from_sensor)).collect()),
        movement: recording.truth.iter().map(|t| t.angular_velocity_sensor.norm() > MOVING_RATE_RAD_S).collect(),
    }
}

/// The orientation of a series at time `t`, slerped between neighbouring samples.
fn at_time(times: &[f64], series: &[Option<UnitQuaternion<f64>>], t: f64) -> Option<UnitQuaternion<f64>> {
    let k = times.partition_point(|&x| x <= t);
    if k == 0 || k >= times.len() {
        return if k >= 1 && (times[k - 1] - t).abs() < 1e-12 { series[k - 1] } else { None };
    }
    let (a, b) = (series[k - 1]?, series[k]?);
    let f = (t - times[k - 1]) / (times[k] - times[k - 1]);
    Some(a.try_slerp(&b, f, 1e-12).unwrap_or(if f < 0.5 { a } else { b }))
}

#[derive(Default, Clone, Copy)]
struct Stat {
    sum: f64,
    max: f64,
    count: usize,
}

impl Stat {
    fn add(&mut self, error_deg: f64) {
        self.sum += error_deg;
        self.max = self.max.max(error_deg);
        self.count += 1;
    }
    fn mean(&self) -> f64 {
        if self.count == 0 {
            f64::NAN
        } else {
            self.sum / self.count as f64
        }
    }
}

const REFERENCES: [&str; 3] = ["estimate", "truth", "truth_motion"];

/// stats[reference][horizon][method]
type Table = [[[Stat; 4]; 4]; 3];

fn evaluate(recording: &Recording, params: &Params, dump: Option<&str>) -> Table {
    let mut tracker = Tracker::new(params.clone()).expect("parameters are valid");
    let n = recording.samples.len();
    let times: Vec<f64> = recording.samples.iter().map(|s| s.t_s).collect();
    let mut estimates = Vec::with_capacity(n);
    // predictions[i][horizon][method]
    let mut predictions = Vec::with_capacity(n);
    for sample in &recording.samples {
        tracker.update(sample);
        let q = tracker.state().world_from_sensor;
        estimates.push(q);
        let mut row = [[None; 4]; 4];
        if let Some(q) = q {
            for (hi, &h) in HORIZONS_S.iter().enumerate() {
                for (mi, method) in PredictionMethod::ALL.into_iter().enumerate() {
                    let p = tracker.state().predictor.predict_with(method, &q, h).expect("valid horizon");
                    row[hi][mi] = Some(p.world_from_sensor);
                }
            }
        }
        predictions.push(row);
    }
    let predictor = &tracker.state().predictor;
    let gains = predictor.learned_gains_at_anchors();
    println!(
        "\n{}: adaptive at the end: expert {} selected, scores {:?} deg, damping {:.3} s, learned gains {:?}",
        recording.name,
        predictor.selected_expert(),
        predictor.expert_scores_rad().map(|s| (s.to_degrees() * 1e4).round() / 1e4),
        predictor.damping_s(),
        gains.map(|g| g.map(|c| (c * 1e3).round() / 1e3)),
    );
    let mut table: Table = [[[Stat::default(); 4]; 4]; 3];
    let mut dump_rows = String::new();
    for i in 0..n {
        if !recording.movement[i] {
            continue;
        }
        if dump.is_some() {
            dump_rows += &format!("{}", times[i]);
        }
        let Some(now) = estimates[i] else { continue };
        for (hi, &h) in HORIZONS_S.iter().enumerate() {
            let t = times[i] + h;
            let reference = at_time(&times, &estimates, t);
            let truth_now = recording.truth.as_ref().and_then(|tr| tr[i]);
            let truth_then = recording.truth.as_ref().and_then(|tr| at_time(&times, tr, t));
            for mi in 0..4 {
                let Some(predicted) = predictions[i][hi][mi] else { continue };
                if let Some(r) = reference {
                    table[0][hi][mi].add(predicted.angle_to(&r).to_degrees());
                    if dump.is_some() {
                        dump_rows += &format!(",{}", predicted.angle_to(&r).to_degrees());
                    }
                } else if dump.is_some() {
                    dump_rows += ",nan";
                }
                if let Some(r) = truth_then {
                    table[1][hi][mi].add(predicted.angle_to(&r).to_degrees());
                    if let Some(t0) = truth_now {
                        let predicted_motion = now.inverse() * predicted;
                        let true_motion = t0.inverse() * r;
                        table[2][hi][mi].add(predicted_motion.angle_to(&true_motion).to_degrees());
                    }
                }
            }
        }
        if dump.is_some() {
            dump_rows.push('\n');
        }
    }
    if let Some(path) = dump {
        let mut header = String::from("t_s");
        for h in HORIZONS_S {
            for method in PredictionMethod::ALL {
                header += &format!(",{}_{:.0}ms", method.name(), h * 1000.0);
            }
        }
        if let Err(e) = std::fs::write(path, header + "\n" + &dump_rows) {
            eprintln!("{path}: {e}");
        }
    }
    table
}

fn print_table(title: &str, rows: &[[[(f64, f64); 4]; 4]; 3], has_truth: bool) {
    println!("\n## {title}");
    for (ri, reference) in REFERENCES.iter().enumerate() {
        if ri > 0 && !has_truth {
            continue;
        }
        println!("vs {reference}: average / worst error, degrees");
        print!("{:<24}", "method");
        for h in HORIZONS_S {
            print!("{:>20}", format!("{:.0} ms", h * 1000.0));
        }
        println!();
        for (mi, method) in PredictionMethod::ALL.into_iter().enumerate() {
            print!("{:<24}", method.name());
            for hi in 0..4 {
                let (mean, max) = rows[ri][hi][mi];
                print!("{:>20}", format!("{mean:.3} / {max:.3}"));
            }
            println!();
        }
    }
}

fn summarise(table: &Table) -> [[[(f64, f64); 4]; 4]; 3] {
    let mut out = [[[(f64::NAN, f64::NAN); 4]; 4]; 3];
    for r in 0..3 {
        for h in 0..4 {
            for m in 0..4 {
                out[r][h][m] = (table[r][h][m].mean(), table[r][h][m].max);
            }
        }
    }
    out
}

fn main() -> ExitCode {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let mut params = Params::default();
    while args.first().is_some_and(|a| a.starts_with("--set")) {
        let setting = args.remove(0);
        let Some((name, value)) = setting.trim_start_matches("--set=").split_once('=') else {
            eprintln!("--set=FIELD=VALUE expected, got {setting}");
            return ExitCode::FAILURE;
        };
        if let Err(e) = set_param(&mut params, &format!("{name}={value}")).and_then(|()| params.validate().map_err(|e| e.to_string())) {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    }
    let mut dump = None;
    if let Some(path) = args.first().and_then(|a| a.strip_prefix("--dump=")) {
        dump = Some(path.to_string());
        args.remove(0);
    }
    if args.first().map(String::as_str) == Some("--gyro-only") {
        args.remove(0);
        params.tilt_correction = false;
        params.yaw_correction = false;
    }
    if args.is_empty() {
        eprintln!("usage: prediction_eval [--set=FIELD=VALUE ...] [--dump=PATH] [--gyro-only] FILE.csv [FILE.csv ...] | --sim fast|slow|default [SEED] [DURATION_S]");
        return ExitCode::FAILURE;
    }
    let recordings: Vec<Recording> = if args[0] == "--sim" {
        let preset = args.get(1).map(String::as_str).unwrap_or("fast");
        let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
        let duration = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(60.0);
        vec![simulated(preset, seed, duration)]
    } else {
        let mut out = Vec::new();
        for path in &args {
            match read_csv(path) {
                Ok(r) => out.push(r),
                Err(e) => {
                    eprintln!("{e}");
                    return ExitCode::FAILURE;
                }
            }
        }
        out
    };
    let mut all = Vec::new();
    for recording in &recordings {
        let table = evaluate(recording, &params, dump.as_deref());
        let summary = summarise(&table);
        let counted = table[0][0][0].count;
        print_table(&format!("{} — {} samples counted", recording.name, counted), &summary, recording.truth.is_some());
        all.push((summary, recording.truth.is_some()));
    }
    if all.len() > 1 {
        let mut combined = [[[(0.0, 0.0); 4]; 4]; 3];
        for r in 0..3 {
            for h in 0..4 {
                for m in 0..4 {
                    let values: Vec<(f64, f64)> =
                        all.iter().filter(|(_, t)| r == 0 || *t).map(|(s, _)| s[r][h][m]).collect();
                    let mean = values.iter().map(|v| v.0).sum::<f64>() / values.len().max(1) as f64;
                    let max = values.iter().map(|v| v.1).fold(f64::NAN, f64::max);
                    combined[r][h][m] = (mean, max);
                }
            }
        }
        print_table(
            &format!("all {} files (average of averages, worst of worst)", all.len()),
            &combined,
            all.iter().any(|(_, t)| *t),
        );
    }
    ExitCode::SUCCESS
}
