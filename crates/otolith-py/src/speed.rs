//! `speed`: the cost of each tracker update over a long simulated session (issue 11's
//! "no single update over 20 µs"). The session is simulated first and held in memory, so
//! only `Tracker::update` is timed; each update is timed alone (one clock read per update,
//! whose own cost, measured here as `clock_ns`, is included in every figure). The stream
//! is run `repeats` times from a new tracker (the same updates each time: the tracker is
//! deterministic) and each update's time is its minimum over the runs, so that the
//! figures show what an update costs, not when the operating system took the CPU away (on
//! a shared machine one run's maximum is a preemption of milliseconds). The mean is that of
//! these minima; the best of `repeats` untimed runs (without the clock, but exposed to every
//! preemption) is given beside it.

use crate::params::params_from_dict;
use crate::to_python_error;
use otolith::{Sample, Tracker};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::hint::black_box;
use std::time::Instant;

/// The value at fraction `q` of sorted `values` (nearest rank).
fn quantile(sorted: &[u64], q: f64) -> u64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// The whole stream through a new tracker; returns the wall time, s.
fn untimed_pass(tracker: &mut Tracker, samples: &[Sample]) -> f64 {
    tracker.reset();
    let started = Instant::now();
    for sample in samples {
        black_box(tracker.update(black_box(sample)));
    }
    started.elapsed().as_secs_f64()
}

/// Simulates `seconds` of the `preset` session (seed `seed`, 1 kHz, magnetometer at 220 Hz)
/// and streams it through a tracker with `params` (prediction on by default), timing every
/// update (each update's time: its minimum over `repeats` runs). Returns `samples`,
/// `mean_ns`, `p50_ns`, `p99_ns`, `p999_ns`, `max_ns` (of those minima), `max_at_s` (the
/// sample time of the slowest update), `over_20us` (updates above 20 µs),
/// `untimed_mean_ns` (the best of `repeats` untimed runs), `clock_ns` (cost of one clock
/// read, included in the timed figures), `tracker_bytes` and `state_bytes` (`size_of`),
/// and the tracker's counts.
#[pyfunction]
#[pyo3(signature = (seconds, *, seed=1, preset="fast", params=None, repeats=3))]
pub(crate) fn speed<'py>(
    py: Python<'py>,
    seconds: f64,
    seed: u64,
    preset: &str,
    params: Option<Bound<'py, PyDict>>,
    repeats: usize,
) -> PyResult<Bound<'py, PyDict>> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(PyValueError::new_err(format!("--seconds must be a finite number > 0, got {seconds}")));
    }
    let config = crate::simulate::session_config(preset, seed, seconds)?;
    let params = params_from_dict(params.as_ref())?;
    let mut tracker = Tracker::new(params).map_err(to_python_error)?;
    // The timings: one u64 per sample.
    let samples = crate::simulate::simulate_whole(py, &config, std::mem::size_of::<u64>())?.samples;
    let result = py.detach(|| {
        let mut times = vec![0u64; samples.len()];
        let clock_started = Instant::now();
        let clock_reads = 100_000u32;
        for _ in 0..clock_reads {
            black_box(Instant::now());
        }
        let clock_ns = clock_started.elapsed().as_nanos() as f64 / f64::from(clock_reads);
        let mut best_s = f64::INFINITY;
        for _ in 0..repeats.max(1) {
            best_s = best_s.min(untimed_pass(&mut tracker, &samples));
        }
        times.fill(u64::MAX);
        for _ in 0..repeats.max(1) {
            tracker.reset();
            for (sample, time) in samples.iter().zip(times.iter_mut()) {
                let started = Instant::now();
                black_box(tracker.update(black_box(sample)));
                *time = (*time).min(started.elapsed().as_nanos() as u64);
            }
        }
        let (slowest, &max_ns) = times.iter().enumerate().max_by_key(|(_, t)| **t).unwrap_or((0, &0));
        let max_at_s = samples.get(slowest).map_or(0.0, |s| s.t_s);
        let timed_mean_ns = times.iter().sum::<u64>() as f64 / times.len().max(1) as f64;
        let over_20us = times.iter().filter(|t| **t > 20_000).count();
        times.sort_unstable();
        (samples.len(), best_s, timed_mean_ns, times, max_ns, max_at_s, over_20us, clock_ns)
    });
    let (count, best_s, timed_mean_ns, times, max_ns, max_at_s, over_20us, clock_ns) = result;
    if times.is_empty() {
        return Err(PyValueError::new_err("the session has no samples"));
    }
    let dict = PyDict::new(py);
    dict.set_item("samples", count)?;
    dict.set_item("preset", preset)?;
    dict.set_item("seed", seed)?;
    dict.set_item("seconds", seconds)?;
    dict.set_item("mean_ns", timed_mean_ns)?;
    dict.set_item("untimed_mean_ns", 1e9 * best_s / count as f64)?;
    dict.set_item("p50_ns", quantile(&times, 0.5))?;
    dict.set_item("p99_ns", quantile(&times, 0.99))?;
    dict.set_item("p999_ns", quantile(&times, 0.999))?;
    dict.set_item("max_ns", max_ns)?;
    dict.set_item("max_at_s", max_at_s)?;
    dict.set_item("over_20us", over_20us)?;
    dict.set_item("clock_ns", clock_ns)?;
    dict.set_item("tracker_bytes", std::mem::size_of::<Tracker>())?;
    dict.set_item("state_bytes", std::mem::size_of::<otolith::State>())?;
    dict.set_item("counts", crate::track::counts_dict(py, &tracker.state().counts)?)?;
    Ok(dict)
}
