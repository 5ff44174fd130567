//! Seeded pseudo-random numbers for the simulator.
//!
//! Model: a 64-bit seed is expanded by SplitMix64 into the 256-bit state of a xoshiro256**
//! generator (Blackman and Vigna). Uniform variates take the top 53 bits of each output;
//! Gaussian variates use the Box–Muller transform and keep the second value of each pair.
//!
//! Every independent part of the simulation (motion plan, each sensor's constants, each
//! sensor's noise) draws from its own [`Rng::stream`], so changing, say, the magnetometer
//! rate does not change the gyro noise or the head motion. The same seed gives bit-identical
//! numbers on a given platform (the integer part is exact everywhere; the Gaussian uses the
//! platform's `ln`, `sqrt`, `sin` and `cos`).

use core::f64::consts::TAU;

/// SplitMix64: a tiny 64-bit generator used to expand seeds.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator starting from `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256** with uniform and Gaussian helpers.
#[derive(Debug, Clone)]
pub struct Rng {
    state: [u64; 4],
    spare_gaussian: Option<f64>,
}

impl Rng {
    /// A generator whose state is expanded from `seed` by SplitMix64.
    pub fn new(seed: u64) -> Self {
        let mut expander = SplitMix64::new(seed);
        let mut state = [0u64; 4];
        for word in &mut state {
            *word = expander.next_u64();
        }
        if state == [0; 4] {
            // The all-zero state is the one fixed point of xoshiro; never reached from
            // SplitMix64 in practice, but cheap to rule out.
            state[0] = 1;
        }
        Self { state, spare_gaussian: None }
    }

    /// The generator for sub-stream `stream` of `seed`: streams of one seed are independent.
    pub fn stream(seed: u64, stream: u64) -> Self {
        let mut mixer = SplitMix64::new(stream ^ 0x6A09_E667_F3BC_C908);
        Self::new(seed ^ mixer.next_u64())
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.state;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)`, 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[low, high)`.
    pub fn uniform_in(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.uniform()
    }

    /// Uniform in `[-max, max)`.
    pub fn symmetric(&mut self, max: f64) -> f64 {
        self.uniform_in(-max, max)
    }

    /// Standard normal (mean 0, variance 1), Box–Muller.
    pub fn gaussian(&mut self) -> f64 {
        if let Some(value) = self.spare_gaussian.take() {
            return value;
        }
        // 1 − u lies in (0, 1], so the logarithm is finite.
        let radius = (-2.0 * (1.0 - self.uniform()).ln()).sqrt();
        let angle = TAU * self.uniform();
        self.spare_gaussian = Some(radius * angle.sin());
        radius * angle.cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // First outputs of SplitMix64 from seed 0 (published reference sequence).
        let mut generator = SplitMix64::new(0);
        assert_eq!(generator.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(generator.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }

    #[test]
    fn same_seed_same_sequence_and_streams_differ() {
        let mut a = Rng::stream(7, 3);
        let mut b = Rng::stream(7, 3);
        let mut c = Rng::stream(7, 4);
        let xs: Vec<u64> = (0..16).map(|_| a.next_u64()).collect();
        let ys: Vec<u64> = (0..16).map(|_| b.next_u64()).collect();
        let zs: Vec<u64> = (0..16).map(|_| c.next_u64()).collect();
        assert_eq!(xs, ys);
        assert_ne!(xs, zs);
    }

    #[test]
    fn uniform_and_gaussian_moments() {
        const COUNT: usize = 200_000;
        const MEAN_TOLERANCE: f64 = 0.01;
        const VARIANCE_TOLERANCE: f64 = 0.02;
        let mut rng = Rng::new(42);
        let uniforms: Vec<f64> = (0..COUNT).map(|_| rng.uniform()).collect();
        assert!(uniforms.iter().all(|u| (0.0..1.0).contains(u)));
        let mean_u = uniforms.iter().sum::<f64>() / COUNT as f64;
        assert!((mean_u - 0.5).abs() < MEAN_TOLERANCE);

        let gaussians: Vec<f64> = (0..COUNT).map(|_| rng.gaussian()).collect();
        let mean = gaussians.iter().sum::<f64>() / COUNT as f64;
        let variance = gaussians.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / COUNT as f64;
        assert!(mean.abs() < MEAN_TOLERANCE, "mean {mean}");
        assert!((variance - 1.0).abs() < VARIANCE_TOLERANCE, "variance {variance}");
    }
}
