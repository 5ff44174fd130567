//! Latency figures: every value kept (µs, u32), percentiles at the end.

/// Percentiles of a set of latencies, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatencyStats {
    /// Values measured.
    pub count: usize,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

/// Collected latencies.
#[derive(Debug, Clone, Default)]
pub struct Latencies {
    values_us: Vec<u32>,
}

impl Latencies {
    /// Records one latency.
    pub fn record(&mut self, elapsed: std::time::Duration) {
        self.values_us.push(u32::try_from(elapsed.as_micros()).unwrap_or(u32::MAX));
    }

    /// Adds another set.
    pub fn extend(&mut self, other: &Latencies) {
        self.values_us.extend_from_slice(&other.values_us);
    }

    /// The percentiles (nearest rank).
    pub fn stats(&self) -> LatencyStats {
        let mut v = self.values_us.clone();
        if v.is_empty() {
            return LatencyStats::default();
        }
        v.sort_unstable();
        let rank = |p: f64| f64::from(v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]);
        LatencyStats { count: v.len(), p50_us: rank(0.5), p99_us: rank(0.99), max_us: f64::from(v[v.len() - 1]) }
    }
}
