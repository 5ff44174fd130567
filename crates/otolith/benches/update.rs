//! Cost of one 9D tracker update, and of a batch of 1 000 000 samples.
//!
//! `cargo bench -p otolith --bench update`. The stream is synthetic head motion with a
//! magnetometer reading every fifth sample (≈ 220 Hz at 1 kHz, like the DK1).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use otolith::{Params, Sample, Tracker, Vector3, STANDARD_GRAVITY};
use std::hint::black_box;

fn stream(n: usize) -> Vec<Sample> {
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

fn bench(c: &mut Criterion) {
    let samples = stream(10_000);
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
            black_box(tracker.update(black_box(&s)))
        })
    });
    group.finish();

    let million = stream(1_000_000);
    let mut group = c.benchmark_group("batch");
    group.sample_size(10);
    group.throughput(Throughput::Elements(million.len() as u64));
    group.bench_function("1M_samples_9d", |b| {
        b.iter_batched(
            || Tracker::new(Params::default()).unwrap(),
            |mut tracker| {
                for s in &million {
                    black_box(tracker.update(s));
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
