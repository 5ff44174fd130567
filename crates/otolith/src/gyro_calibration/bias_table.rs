//! The temperature-dependent gyro bias `b(T)` of eq. 4 and Fig. 3 (see [`super`] for the
//! model): a table of nodes, learned while the device is at rest. Biases in rad/s,
//! temperatures in °C, weights in seconds of rest data.
//!
//! # Learning and the bias table
//! The bias is kept in a table of `bin_count` temperature bins of width `bin_width_c` from
//! `temperature_min_c` (bin `i` covers `[min + i·w, min + (i+1)·w)`), plus one estimate for
//! samples without a temperature. Each filled bin holds a node: a temperature inside the
//! bin, the bias there and a weight, the seconds of rest data it has learned from.
//!
//! While at rest, the node of the bin holding the current temperature `T` moves towards
//! `(T, ω̄)`, `ω̄` the short-term mean gyro, temperature and bias with the same gain (so the
//! node stays on a linearly varying `b(T)` while the temperature drifts):
//! `e ← e + g (ω̄ − e)` with `g = max(1 − exp(−Δt/τ), Δt / (w₀ + w + Δt))`, `τ` =
//! `bias_time_constant_s`, `w` the node's weight and `w₀` = `bias_prior_weight_s`. So a new
//! node first averages its data together with its starting value (worth `w₀` seconds of
//! data) and, once it has learned for about `τ`, forgets exponentially with time constant
//! `τ`. A temperature outside the table is not learned.
//!
//! Learning is smooth: an empty bin's node starts at `(T, b(T))`, on the current curve, so
//! filling it leaves `b` unchanged at every temperature; from there `b(T)` moves by at most
//! the fraction `g` of its error per sample. Learning in the middle of a session therefore
//! never makes the corrected rate jump.
//!
//! [`GyroCalibration::bias`]`(Some(T))` interpolates linearly between the nearest filled
//! nodes below and above `T`; outside the filled range it is the nearest node; with no
//! filled bin it is the no-temperature estimate, else zero. `bias(None)` is the
//! no-temperature estimate, else the table at the last temperature observed, else zero.

use super::{GyroCalibration, MAX_BIAS_MAGNITUDE_RAD_S};
use crate::sample::is_finite3;
use crate::Error;
use nalgebra::Vector3;

/// The largest `bin_count` the table can hold (its storage is a fixed-size array).
pub const MAX_BIN_COUNT: usize = 128;

/// One filled bin of the bias table: a node of the piecewise linear `b(T)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasBin {
    /// The node's temperature, °C (for a learned node, the mean temperature of its data);
    /// it lies inside its bin and selects it.
    pub temperature_c: f64,
    /// The bias `b(T)` in raw units, rad/s.
    pub bias: Vector3<f64>,
    /// Seconds of rest data the estimate was learned from (or the weight it was given); > 0.
    pub weight_s: f64,
}

/// The last answer of [`GyroCalibration::table_bias`] and the temperature it was for (NaN:
/// none). A reported temperature stays the same over many samples (the sensor's resolution:
/// 0.01 °C in the simulator) and the table changes only when it learns or is set, so the
/// interpolation (about 80 instructions: the bin, two bit searches) runs once per new
/// temperature instead of every sample; every change of the table forgets it.
#[derive(Debug, Clone, Copy)]
pub(super) struct TableBiasMemo {
    temperature_c: f64,
    bias: Vector3<f64>,
}

impl TableBiasMemo {
    pub(super) const EMPTY: Self = Self { temperature_c: f64::NAN, bias: Vector3::new(0.0, 0.0, 0.0) };
}

/// A memo is no part of the calibration's value: two calibrations with the same table are
/// equal whatever they last looked up.
impl PartialEq for TableBiasMemo {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

pub(super) const EMPTY_BIN: BiasBin = BiasBin {
    temperature_c: 0.0,
    bias: Vector3::new(0.0, 0.0, 0.0),
    weight_s: 0.0,
};

/// The bias estimate used for samples without a temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasEstimate {
    /// The bias in raw units, rad/s.
    pub bias: Vector3<f64>,
    /// Seconds of rest data the estimate was learned from (or the weight it was given); > 0.
    pub weight_s: f64,
}

impl GyroCalibration {
    /// Moves the estimate for `temperature_c` towards the short-term mean gyro.
    /// `dt_s` is the seconds of the `samples` samples the short-term mean last advanced over.
    pub(super) fn learn(&mut self, temperature_c: Option<f64>, dt_s: f64, samples: u64) {
        self.table_bias_memo = TableBiasMemo::EMPTY;
        let forgetting = self.forgetting_gain.get(dt_s, self.params.bias_time_constant_s);
        let prior_s = self.params.bias_prior_weight_s;
        // Running mean of prior and data, then exponential forgetting.
        let gain = |weight_s: f64| forgetting.max(dt_s / (prior_s + weight_s + dt_s));
        let target = self.detector.mean_gyro;
        match temperature_c {
            Some(t) => {
                let Some(i) = self.bin_index(t) else {
                    self.out_of_range_count += samples;
                    return;
                };
                if self.bins[i].weight_s <= 0.0 {
                    // A new node on the current b(T): b(T) stays unchanged everywhere.
                    let bias = self.table_bias(t);
                    self.put_bin(i, BiasBin { temperature_c: t, bias, weight_s: 0.0 });
                }
                let bin = &mut self.bins[i];
                // Node temperature and bias follow the rest data together.
                let gain = gain(bin.weight_s);
                let temperature_c = bin.temperature_c + gain * (t - bin.temperature_c);
                if temperature_c >= bin.temperature_c.min(t)
                    && temperature_c <= bin.temperature_c.max(t)
                {
                    bin.temperature_c = temperature_c;
                }
                bin.bias += gain * (target - bin.bias);
                bin.weight_s += dt_s;
                self.filled |= 1 << i;
            }
            None => {
                if self.no_temperature_weight_s <= 0.0 {
                    self.no_temperature_bias = self.bias(None);
                }
                self.no_temperature_bias +=
                    gain(self.no_temperature_weight_s) * (target - self.no_temperature_bias);
                self.no_temperature_weight_s += dt_s;
            }
        }
        self.learned_s += dt_s;
    }

    /// The bias `b(T)` in raw units, rad/s: linear interpolation between the nearest filled
    /// bins (see the module docs for the fallbacks). A non-finite temperature counts as `None`.
    pub fn bias(&self, temperature_c: Option<f64>) -> Vector3<f64> {
        match temperature_c.filter(|t| t.is_finite()) {
            Some(t) => self.table_bias(t),
            None => {
                if self.no_temperature_weight_s > 0.0 {
                    self.no_temperature_bias
                } else if let Some(t) = self.last_temperature_c {
                    self.table_bias(t)
                } else {
                    Vector3::zeros()
                }
            }
        }
    }

    /// Whether the bias at `temperature_c` was learned at rest (or loaded): the bin of that
    /// temperature is filled, or, without a temperature, the no-temperature estimate has
    /// data (or else the table has a bin at the last temperature seen).
    #[inline]
    pub fn knows_bias(&self, temperature_c: Option<f64>) -> bool {
        let filled = |t: f64| self.bin_index(t).is_some_and(|i| self.filled & (1 << i) != 0);
        match temperature_c.filter(|t| t.is_finite()) {
            Some(t) => filled(t),
            None => self.no_temperature_weight_s > 0.0 || self.last_temperature_c.is_some_and(filled),
        }
    }

    /// [`GyroCalibration::bias`], the table's interpolation remembered for the last
    /// temperature (bit for bit the same answer; [`TableBiasMemo`]), for a temperature
    /// already known finite when given (the tracker's, filtered once per sample).
    #[inline(always)]
    pub(super) fn bias_memoized(&mut self, temperature_c: Option<f64>) -> Vector3<f64> {
        debug_assert!(temperature_c.is_none_or(f64::is_finite));
        match temperature_c {
            Some(t) => {
                // Compared as bits: the memo's NaN matches no temperature.
                if t.to_bits() != self.table_bias_memo.temperature_c.to_bits() {
                    self.table_bias_memo = TableBiasMemo { temperature_c: t, bias: self.table_bias(t) };
                }
                self.table_bias_memo.bias
            }
            None => self.bias(None),
        }
    }

    /// The table interpolated at `t` (finite), else the no-temperature estimate, else zero.
    pub(super) fn table_bias(&self, t: f64) -> Vector3<f64> {
        let n = self.params.bin_count;
        let mask = self.filled;
        let filled = |i: usize| mask >> i & 1 == 1;
        // The bin holding t, clamped to the table; nodes lie inside their bins, so the
        // nearest filled nodes below and above t are found from there.
        let p = (t - self.params.temperature_min_c) / self.params.bin_width_c;
        let home = if p <= 0.0 {
            0
        } else if p >= (n - 1) as f64 {
            n - 1
        } else {
            p as usize
        };
        // The highest filled bin below `end`, the lowest at or above `start` (bins at or
        // above `n` are never filled).
        let below = |end: usize| {
            let lower = mask & ((1u128 << end) - 1);
            (lower != 0).then(|| 127 - lower.leading_zeros() as usize)
        };
        let above = |start: usize| {
            let upper = if start >= MAX_BIN_COUNT { 0 } else { mask >> start };
            (upper != 0).then(|| start + upper.trailing_zeros() as usize)
        };
        let (lower, upper) = if filled(home) {
            if t >= self.bins[home].temperature_c {
                (Some(home), above(home + 1))
            } else {
                (below(home), Some(home))
            }
        } else {
            (below(home), above(home + 1))
        };
        match (lower, upper) {
            (Some(l), Some(u)) => {
                let (low, high) = (&self.bins[l], &self.bins[u]);
                let alpha = (t - low.temperature_c) / (high.temperature_c - low.temperature_c);
                low.bias + alpha * (high.bias - low.bias)
            }
            (Some(i), None) | (None, Some(i)) => self.bins[i].bias,
            (None, None) => {
                if self.no_temperature_weight_s > 0.0 {
                    self.no_temperature_bias
                } else {
                    Vector3::zeros()
                }
            }
        }
    }

    /// Stores `bin` as bin `i` and keeps the filled mask in step.
    pub(super) fn put_bin(&mut self, i: usize, bin: BiasBin) {
        self.table_bias_memo = TableBiasMemo::EMPTY;
        self.bins[i] = bin;
        if bin.weight_s > 0.0 {
            self.filled |= 1 << i;
        } else {
            self.filled &= !(1 << i);
        }
    }

    /// Index of the bin holding `temperature_c`, or `None` outside the table (or not finite).
    pub fn bin_index(&self, temperature_c: f64) -> Option<usize> {
        self.params.bin_index(temperature_c)
    }

    /// Centre temperature of bin `index`, °C.
    pub fn bin_centre_c(&self, index: usize) -> f64 {
        self.params.temperature_min_c + (index as f64 + 0.5) * self.params.bin_width_c
    }

    /// The filled bins, ascending in temperature.
    pub fn bias_bins(&self) -> impl Iterator<Item = BiasBin> + '_ {
        self.bins[..self.params.bin_count]
            .iter()
            .copied()
            .filter(|bin| bin.weight_s > 0.0)
    }

    /// Number of filled bins.
    pub fn filled_bin_count(&self) -> usize {
        self.bias_bins().count()
    }

    pub(super) fn check_bin(&self, bin: &BiasBin) -> Result<usize, &'static str> {
        let i = self
            .bin_index(bin.temperature_c)
            .ok_or("temperature outside the table")?;
        if !is_plausible_bias(&bin.bias) {
            return Err("bias must be finite with a magnitude at most MAX_BIAS_MAGNITUDE_RAD_S = 1 rad/s");
        }
        if !(bin.weight_s.is_finite() && bin.weight_s > 0.0) {
            return Err("weight must be finite and > 0");
        }
        Ok(i)
    }

    /// Replaces the whole table by `bins` (e.g. a factory calibration at several
    /// temperatures). Each bin must lie inside the table, be finite, have a weight > 0, and
    /// no two may fall in the same bin; otherwise [`Error::InvalidParameter`] naming
    /// `gyro_calibration.bias_table` and nothing changes. The no-temperature estimate is kept.
    pub fn set_bias_table(&mut self, bins: &[BiasBin]) -> Result<(), Error> {
        let invalid = |reason| Error::InvalidParameter {
            field: "gyro_calibration.bias_table",
            reason,
        };
        let mut taken = [false; MAX_BIN_COUNT];
        for bin in bins {
            let i = self.check_bin(bin).map_err(invalid)?;
            if taken[i] {
                return Err(invalid("two entries fall in the same bin"));
            }
            taken[i] = true;
        }
        self.bins = [EMPTY_BIN; MAX_BIN_COUNT];
        self.filled = 0;
        self.table_bias_memo = TableBiasMemo::EMPTY;
        for bin in bins {
            if let Some(i) = self.bin_index(bin.temperature_c) {
                self.put_bin(i, *bin);
            }
        }
        Ok(())
    }

    /// Sets (or overwrites) the one bin holding `bin.temperature_c`; errors as
    /// [`GyroCalibration::set_bias_table`].
    pub fn set_bias_bin(&mut self, bin: BiasBin) -> Result<(), Error> {
        let i = self
            .check_bin(&bin)
            .map_err(|reason| Error::InvalidParameter {
                field: "gyro_calibration.bias_table",
                reason,
            })?;
        self.put_bin(i, bin);
        Ok(())
    }

    /// The estimate used without a temperature, if one was learned or set.
    pub fn no_temperature_bias(&self) -> Option<BiasEstimate> {
        (self.no_temperature_weight_s > 0.0).then_some(BiasEstimate {
            bias: self.no_temperature_bias,
            weight_s: self.no_temperature_weight_s,
        })
    }

    /// Sets or (`None`) clears the estimate used without a temperature. A non-finite bias or
    /// a weight not > 0 is rejected with [`Error::InvalidParameter`] naming
    /// `gyro_calibration.no_temperature_bias`.
    pub fn set_no_temperature_bias(&mut self, estimate: Option<BiasEstimate>) -> Result<(), Error> {
        // The table's answer with no filled bin is this estimate.
        self.table_bias_memo = TableBiasMemo::EMPTY;
        match estimate {
            None => {
                self.no_temperature_bias = Vector3::zeros();
                self.no_temperature_weight_s = 0.0;
            }
            Some(e) => {
                if !(is_plausible_bias(&e.bias) && e.weight_s.is_finite() && e.weight_s > 0.0) {
                    return Err(Error::InvalidParameter {
                        field: "gyro_calibration.no_temperature_bias",
                        reason: "bias must be finite and at most MAX_BIAS_MAGNITUDE_RAD_S, weight finite and > 0",
                    });
                }
                self.no_temperature_bias = e.bias;
                self.no_temperature_weight_s = e.weight_s;
            }
        }
        Ok(())
    }
}

/// A bias a gyro can have: finite, magnitude at most [`MAX_BIAS_MAGNITUDE_RAD_S`].
fn is_plausible_bias(bias: &Vector3<f64>) -> bool {
    is_finite3(bias) && bias.norm_squared() <= MAX_BIAS_MAGNITUDE_RAD_S * MAX_BIAS_MAGNITUDE_RAD_S
}
