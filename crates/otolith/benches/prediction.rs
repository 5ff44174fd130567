//! Cost of the predictor alone: `Predictor::observe` per sample (the part of every tracker
//! update that prediction adds) and one `Predictor::predict` with the default method.
//!
//! `cargo bench -p otolith --bench prediction` (also run by `make bench`). The stream is
//! synthetic head motion at 1000 Hz. After criterion, the slowest single `observe` over
//! 1 000 000 samples is printed (issue 11: none above 20 µs).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use otolith::prediction::{PredictionParams, Predictor};
use otolith::{UnitQuaternion, Vector3};
use std::hint::black_box;
use std::time::Instant;

const RATE_HZ: f64 = 1000.0;
/// Samples of the synthetic stream (10 s), replayed with shifted times.
const STREAM_SAMPLES: usize = 10_000;

fn rate_at(t: f64) -> Vector3<f64> {
    Vector3::new(0.8 * (1.3 * t).sin() + 2.0 * (7.0 * t).sin(), 1.5 * (0.7 * t).cos(), 0.3 * (2.1 * t).sin())
}

fn stream() -> Vec<(f64, Vector3<f64>)> {
    (0..STREAM_SAMPLES)
        .map(|i| {
            let t = i as f64 / RATE_HZ;
            (t, rate_at(t))
        })
        .collect()
}

/// A predictor that has seen one second of the stream, and a feeder of the next samples.
fn warmed() -> (Predictor, impl FnMut(&mut Predictor)) {
    let samples = stream();
    let mut predictor = Predictor::new(PredictionParams::default()).unwrap();
    for (t, rate) in &samples[..1000] {
        predictor.observe(*t, rate);
    }
    let mut i = 1000usize;
    let mut offset = 0.0;
    let feed = move |p: &mut Predictor| {
        if i == samples.len() {
            i = 0;
            offset += STREAM_SAMPLES as f64 / RATE_HZ;
        }
        let (t, rate) = samples[i];
        i += 1;
        p.observe(black_box(t + offset), black_box(&rate));
    };
    (predictor, feed)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("predictor");
    group.throughput(Throughput::Elements(1));
    group.bench_function("observe", |b| {
        let (mut predictor, mut feed) = warmed();
        b.iter(|| feed(&mut predictor))
    });
    group.bench_function("predict_20ms", |b| {
        let (mut predictor, mut feed) = warmed();
        let q = UnitQuaternion::identity();
        b.iter(|| {
            feed(&mut predictor);
            black_box(predictor.predict(&q, black_box(0.02)))
        })
    });
    group.finish();

    let (mut predictor, mut feed) = warmed();
    let mut slowest = 0.0f64;
    let mut total = 0.0;
    const TIMED: usize = 1_000_000;
    for _ in 0..TIMED {
        let start = Instant::now();
        feed(&mut predictor);
        let spent = start.elapsed().as_secs_f64();
        total += spent;
        slowest = slowest.max(spent);
    }
    println!(
        "predictor/observe over {TIMED} samples (timer included): mean {:.1} ns, slowest {:.2} µs",
        total / TIMED as f64 * 1e9,
        slowest * 1e6
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
