//! Position error of the three position methods on simulated seated sessions: the
//! paper's Fig. 11 comparison (sec. VIII: after a minute double integration is off by more
//! than 500 m, the kinematic model by less than 1.1 m).
//!
//! ```text
//! cargo run --release -p otolith --example position_eval -- [SEEDS] [DURATION_S] [--truth]
//!     [--set FIELD=VALUE]...
//! ```
//! * `SEEDS` — comma-separated seeds or ranges, e.g. `1,2,7` or `1-5` (default `1-5`);
//! * `DURATION_S` — session length, s (default 60);
//! * `--truth` — feed the position models the true orientation and rate instead of the
//!   tracker's estimate (isolates the position model);
//! * `--lean DEG,PERIOD_S` — sessions whose torso leans by up to `DEG` degrees forward
//!   (half sideways) with a typical period `PERIOD_S` (default: the simulator's slow 3°,
//!   25 s lean);
//! * `--factory-offset` — give the tracker the session's true accelerometer offset (as a
//!   factory calibration would);
//! * `--ideal` — ideal sensors (no noise, offsets, bias or quantisation);
//! * `--every S` — also print each seed's error trace every `S` seconds;
//! * `--set FIELD=VALUE` — override a `PositionParams` field (e.g.
//!   `--set velocity_decay_time_constant_s=1.0`; `1e300` practically disables a time constant: the
//!   values are JSON, which has no infinity).
//!
//! Prints, per seed and method, `|p_est − p_true|` (m) at 10 s and at the end of the
//! session, its RMS and maximum over the session, then the mean and the worst case over the seeds.

#[path = "../tests/position_support/mod.rs"]
mod position_support;
#[path = "support/set_param.rs"]
mod set_param;

use otolith::kinematics::{PositionMethod, PositionParams};
use position_support::{run_all, session_with, OrientationSource};
use set_param::set_param;

fn parse_seeds(text: &str) -> Vec<u64> {
    let mut seeds = Vec::new();
    for part in text.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (a.parse().expect("seed"), b.parse().expect("seed"));
                seeds.extend(a..=b);
            }
            None => seeds.push(part.parse().expect("seed")),
        }
    }
    seeds
}

fn main() {
    let mut positional = Vec::new();
    let mut source = OrientationSource::Tracker;
    let mut model = PositionParams::default();
    let mut lean: Option<(f64, f64)> = None;
    let mut ideal_sensors = false;
    let mut every_s: Option<f64> = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--truth" => source = OrientationSource::Truth,
            "--ideal" => ideal_sensors = true,
            "--factory-offset" => source = OrientationSource::TrackerWithFactoryOffset,
            "--every" => every_s = Some(args.next().expect("--every S").parse().expect("seconds")),
            "--lean" => {
                let text = args.next().expect("--lean DEG,PERIOD_S");
                let (deg, period) = text.split_once(',').expect("--lean DEG,PERIOD_S");
                lean = Some((deg.parse().expect("degrees"), period.parse().expect("seconds")));
            }
            "--set" => {
                if let Err(error) = set_param(&mut model, &args.next().expect("--set FIELD=VALUE")) {
                    eprintln!("{error}");
                    std::process::exit(2);
                }
            }
            _ => positional.push(arg),
        }
    }
    let seeds = parse_seeds(positional.first().map_or("1-5", String::as_str));
    let duration_s: f64 = positional.get(1).map_or(60.0, |d| d.parse().expect("duration in s"));
    if let Err(error) = model.validate() {
        eprintln!("{error}");
        std::process::exit(2);
    }
    let early_s = 10.0_f64.min(duration_s);
    println!(
        "position error |p_est - p_true|, m — {} orientation, {duration_s} s sessions, seeds {seeds:?}",
        match source {
            OrientationSource::Tracker => "tracker",
            OrientationSource::TrackerWithFactoryOffset => "tracker (factory accelerometer offset)",
            OrientationSource::Truth => "true",
        }
    );
    if let Some((deg, period_s)) = lean {
        println!("torso lean up to {deg}° forward, {:.1}° sideways, period ~{period_s} s", 0.5 * deg);
    }
    if ideal_sensors {
        println!("ideal sensors");
    }
    println!("{model:?}");
    println!(
        "{:>6} {:>10} {:>12} {:>12} {:>10} {:>10}   orientation error @{early_s:.0}s, @{duration_s:.0}s",
        "seed",
        "method",
        format!("@{early_s:.0}s"),
        format!("@{duration_s:.0}s"),
        "rms",
        "max"
    );
    let mut worst = [[0.0_f64; 4]; 3];
    let mut mean = [[0.0_f64; 4]; 3];
    for &seed in &seeds {
        let recording = session_with(seed, duration_s, lean, ideal_sensors);
        let traces = run_all(&recording, model, source);
        if let Some(every_s) = every_s {
            println!("{:>8} {:>12} {:>12} {:>12}", "t_s", "neck", "torso", "integrate");
            let mut t = 0.0;
            while t <= duration_s + 1e-9 {
                let e: Vec<f64> = traces.iter().map(|trace| trace.error_at(t)).collect();
                println!("{t:>8.2} {:>12.4} {:>12.4} {:>12.4}", e[0], e[1], e[2]);
                t += every_s;
            }
        }
        for (index, trace) in traces.iter().enumerate() {
            let row = [trace.error_at(early_s), trace.error_at(duration_s), trace.rms(), trace.max()];
            let (heading_early, tilt_early) = trace.orientation_error_at(early_s);
            let (heading_end, tilt_end) = trace.orientation_error_at(duration_s);
            println!(
                "{seed:>6} {:>10} {:>12.4} {:>12.4} {:>10.4} {:>10.4}   heading {:.1}°, {:.1}°; tilt {:.2}°, {:.2}°",
                trace.method.name(),
                row[0],
                row[1],
                row[2],
                row[3],
                heading_early.to_degrees(),
                heading_end.to_degrees(),
                tilt_early.to_degrees(),
                tilt_end.to_degrees(),
            );
            for ((w, m), r) in worst[index].iter_mut().zip(mean[index].iter_mut()).zip(row) {
                *w = w.max(r);
                *m += r / seeds.len() as f64;
            }
        }
    }
    for (label, table) in [("mean", mean), ("worst", worst)] {
        for (method, row) in PositionMethod::ALL.iter().zip(table) {
            println!(
                "{label:>6} {:>10} {:>12.4} {:>12.4} {:>10.4} {:>10.4}",
                method.name(),
                row[0],
                row[1],
                row[2],
                row[3]
            );
        }
    }
}
