//! Cost of one 9D tracker update, with prediction on (the default), on two streams:
//!
//! * `tracker/update_9d`: synthetic motion in a constant magnetic field (a magnetometer
//!   reading every fifth sample, ≈ 220 Hz at 1 kHz like the DK1): the field seen by the
//!   sensor barely changes, so the in-use magnetometer calibration keeps few points and
//!   almost never fits. Kept for comparison with earlier figures.
//! * `tracker/update_9d_rotating`: the simulator's `fast` preset (the paper's head turns,
//!   a magnetometer with hard and soft iron at 220 Hz): the field turns in the sensor
//!   frame, so points are kept, fits run and get accepted, the reference field is made
//!   and re-learned. Each pass over its 60 s starts a new tracker, so the average includes
//!   the start-up (collection, fits, plausibility checks) every 60 s — the costly part.
//!
//! `cargo bench -p otolith --bench update` (`make bench`). The per-update distribution
//! (p50 … max) is `otolith bench speed` (docs/speed.md).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use otolith::{Params, Sample, Tracker, Vector3, STANDARD_GRAVITY};
use otolith_sim::{simulate, SimConfig};
use std::hint::black_box;
use std::time::{Duration, Instant};

fn constant_field_stream(n: usize) -> Vec<Sample> {
    let field = Vector3::new(0.0, 20.0, -40.0);
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.001;
            let gyro = Vector3::new(0.8 * (1.3 * t).sin(), 1.5 * (0.7 * t).cos(), 0.3 * (2.1 * t).sin());
            let tilt = 0.2 * (0.5 * t).sin();
            let accel = Vector3::new(tilt.sin(), 0.0, tilt.cos()) * STANDARD_GRAVITY;
            let sample = Sample::new(t, gyro, accel).with_temperature_c(25.0);
            if i % 5 == 0 {
                sample.with_mag(field + Vector3::new(0.1 * (t * 3.0).sin(), 0.0, 0.0))
            } else {
                sample
            }
        })
        .collect()
}

/// Length of the rotating-field stream, s: one tracker's life in the benchmark.
pub const ROTATING_STREAM_S: f64 = 60.0;

/// The simulator's `fast` session (head turns, hard and soft iron), seed 1.
fn rotating_field_stream() -> Vec<Sample> {
    simulate(&SimConfig::fast().with_duration_s(ROTATING_STREAM_S)).samples
}

/// Times `iterations` updates over `samples`, starting a new tracker at each pass.
fn run_passes(samples: &[Sample], position: &mut usize, tracker: &mut Tracker, iterations: u64) -> Duration {
    let started = Instant::now();
    for _ in 0..iterations {
        if *position == samples.len() {
            *position = 0;
            tracker.reset();
        }
        // The output is kept where `update` wrote it and the pointer passed to `black_box`:
        // every field is stored, as for a caller, without the copy of its 176 bytes that
        // `black_box(output)` by value made (a `memcpy` call per update, docs/speed.md).
        let output = tracker.update(black_box(&samples[*position]));
        black_box(&output);
        *position += 1;
    }
    started.elapsed()
}

fn bench(c: &mut Criterion) {
    let samples = constant_field_stream(10_000);
    let mut group = c.benchmark_group("tracker");
    group.throughput(Throughput::Elements(1));
    group.bench_function("update_9d", |b| {
        let mut tracker = Tracker::new(Params::default()).unwrap();
        for s in &samples[..1000] {
            tracker.update(s);
        }
        let mut i = 1000usize;
        let mut t_offset = 0.0;
        b.iter(|| {
            if i == samples.len() {
                i = 0;
                t_offset += 10.0;
            }
            let mut s = samples[i];
            s.t_s += t_offset;
            i += 1;
            let output = tracker.update(black_box(&s));
            black_box(&output);
        })
    });

    let rotating = rotating_field_stream();
    group.bench_function("update_9d_rotating", |b| {
        let mut tracker = Tracker::new(Params::default()).unwrap();
        let mut position = 0usize;
        b.iter_custom(|iterations| run_passes(&rotating, &mut position, &mut tracker, iterations))
    });
    group.finish();

    let million = constant_field_stream(1_000_000);
    let mut group = c.benchmark_group("batch");
    group.sample_size(10);
    group.throughput(Throughput::Elements(million.len() as u64));
    group.bench_function("1M_samples_9d", |b| {
        b.iter_batched(
            || Tracker::new(Params::default()).unwrap(),
            |mut tracker| {
                for s in &million {
                    let output = tracker.update(s);
                    black_box(&output);
                }
                tracker
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
