//! Helpers shared by the integration tests: simulated sessions, Rift reports made from
//! them, temporary files, and reading jsonl output.
#![allow(dead_code)]

use otolith::Sample;
use otolith_io::rift::{encode_report, RawSample, RiftModel, RiftReport, ACCEL_SCALE_MPS2, GYRO_SCALE_RAD_S, MAG_SCALE_UT};
use std::path::PathBuf;

/// A simulated session (the simulator's raw readings, as a headset would give them).
pub fn session(seconds: f64, seed: u64) -> Vec<Sample> {
    otolith_sim::simulate(&otolith_sim::SimConfig::fast().reseeded(seed).with_duration_s(seconds)).samples
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otolith-io-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn counts(v: f64, scale: f64) -> i32 {
    (v / scale).round() as i32
}

/// Reports of `model` carrying `samples`, `per_report(i)` samples in report i (1–3 for the
/// DK1, 1–2 for the DK2), the device clock starting at `start_ticks`; reports in `drop`
/// are built (their samples are taken) but not emitted: samples missed.
pub fn reports(
    model: RiftModel,
    samples: &[Sample],
    per_report: impl Fn(usize) -> usize,
    start_ticks: u64,
    drop: &[usize],
) -> (Vec<Vec<u8>>, Vec<Sample>) {
    let tick_per_ms: u64 = if model == RiftModel::Dk1 { 1 } else { 1000 };
    let (mut out, mut kept) = (Vec::new(), Vec::new());
    let (mut i, mut r) = (0, 0);
    let mut running: u16 = 0;
    while i < samples.len() {
        let n = per_report(r).min(samples.len() - i);
        let chunk = &samples[i..i + n];
        let mut raw = [RawSample::default(); 3];
        for (k, s) in chunk.iter().enumerate() {
            raw[k] = RawSample {
                accel: [s.accel.x, s.accel.y, s.accel.z].map(|v| counts(v, ACCEL_SCALE_MPS2)),
                gyro: [s.gyro.x, s.gyro.y, s.gyro.z].map(|v| counts(v, GYRO_SCALE_RAD_S)),
            };
        }
        let last = chunk.last().unwrap();
        let ms = (last.t_s * 1000.0).round() as u64;
        let mag = chunk.iter().rev().find_map(|s| s.mag).unwrap_or_default();
        running = running.wrapping_add(n as u16);
        let report = RiftReport {
            model,
            sample_count: n as u8,
            running_sample_count: (model == RiftModel::Dk2).then_some(running),
            timestamp: (start_ticks + ms * tick_per_ms) as u32,
            temperature: (last.temperature_c.unwrap_or(25.0) * 100.0).round() as i16,
            samples: raw,
            carried: n,
            mag: [mag.x, mag.y, mag.z].map(|v| (v / MAG_SCALE_UT).round() as i16),
        };
        if !drop.contains(&r) {
            out.push(encode_report(&report));
            kept.extend_from_slice(chunk);
        }
        i += n;
        r += 1;
    }
    (out, kept)
}

/// The lines of a jsonl file as JSON values.
pub fn read_jsonl(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// `[w, x, y, z]` of a jsonl object's `quaternion`.
pub fn quaternion(value: &serde_json::Value) -> [f64; 4] {
    let q = value["quaternion"].as_array().unwrap();
    std::array::from_fn(|i| q[i].as_f64().unwrap())
}
