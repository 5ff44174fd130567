//! The Python batch's loop (`otolith.track(..., diagnostics=False)`) without Python, for
//! instruction-count profiles of a real recording (docs/speed.md): reads a file of
//! little-endian f64 — the rate (Hz), the number of rows n, then n rows of gyro (rad/s),
//! accel (m/s²) and mag (µT) — runs it through `Tracker::advance` (6D when the second
//! argument is `6d`) and, with a third argument, writes the orientations (n × 4 f64, w
//! first) there (`-` for nowhere), for a bitwise comparison before and after a change; a
//! fourth argument N times N runs and prints the fastest's ns per sample;
//! `--set=NAME=VALUE` arguments (anywhere) change a default parameter (`--set=yaw.correction_interval_s=0`):
//! `valgrind --tool=callgrind --toggle-collect='*batch_profile*run*' target/release/examples/batch_profile FILE 6d`.

#[path = "support/set_param.rs"]
mod set_param;

use otolith::{Params, Sample, Tracker, Vector3};
use std::hint::black_box;

#[inline(never)]
fn run(params: &Params, rows: &[[f64; 9]], rate_hz: f64, with_mag: bool, out: &mut Vec<[f64; 4]>) {
    let mut tracker = Tracker::new(params.clone()).expect("valid parameters");
    tracker.set_prediction_history(false);
    let samples = rows.iter().enumerate().map(|(i, row)| Sample {
        t_s: i as f64 / rate_hz,
        gyro: Vector3::new(row[0], row[1], row[2]),
        accel: Vector3::new(row[3], row[4], row[5]),
        mag: with_mag.then(|| Vector3::new(row[6], row[7], row[8])),
        temperature_c: None,
    });
    tracker.advance_each(samples, |q, angular_velocity_world| {
        black_box(angular_velocity_world);
        out.push([q.w, q.i, q.j, q.k]);
    });
}

fn main() {
    let (sets, args): (Vec<String>, Vec<String>) = std::env::args().partition(|a| a.starts_with("--set="));
    let mut params = Params::default();
    for assignment in &sets {
        set_param::set_param(&mut params, &assignment["--set=".len()..]).expect("a valid --set");
    }
    let bytes = std::fs::read(&args[1]).expect("the recording file");
    let values: Vec<f64> = bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
    let (rate_hz, n) = (values[0], values[1] as usize);
    let rows: Vec<[f64; 9]> = values[2..2 + 9 * n].chunks_exact(9).map(|r| r.try_into().unwrap()).collect();
    let with_mag = args.get(2).map_or(true, |m| m != "6d");
    let mut out = Vec::with_capacity(n);
    run(&params, &rows, rate_hz, with_mag, &mut out);
    let repeats: usize = args.get(4).and_then(|r| r.parse().ok()).unwrap_or(0);
    let fastest = (0..repeats)
        .map(|_| {
            let mut again = Vec::with_capacity(n);
            let start = std::time::Instant::now();
            run(&params, &rows, rate_hz, with_mag, &mut again);
            start.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    if repeats > 0 {
        println!("{:.1} ns per sample (fastest of {repeats})", fastest / n as f64 * 1e9);
    }
    if let Some(path) = args.get(3).filter(|p| *p != "-") {
        let bytes: Vec<u8> = out.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(path, bytes).expect("the output file");
    }
    println!("{n} samples");
}
