//! When the simulated user is active: the fade-in after the initial rest, and breaks.
//!
//! Model: the activity `g(t) ∈ [0, 1]` multiplies every motion that is not a planned head
//! move (tremor, lean, translation, vibration). It is the fade-in [`Envelope`] `e(t)` of the
//! initial rest, times, for each break `k ≥ 1` starting at `s_k = t₁ + k P − B` (`t₁` the
//! first move's time, `P = break_every_s`, `B = break_s`), a fade-out over the fade time
//! `T` before `s_k` and a fade-in over `T` after `s_k + B`, both smoother-steps: during a
//! break the head is perfectly still, as in the initial rest (BROAD's "breaks of 10 s").
//! Head moves are planned outside `[s_k − T, s_k + B + T]` ([`Activity::next_free_s`]).
//! Breaks are `P > B + 2T` apart, so at most one factor differs from 1 at a time, and the
//! envelope's derivative bounds (`|e'| ≤ 1.875/T`) hold for `g` as for the fade-in.

use crate::profile::{Derivatives, Envelope};

/// The activity gate of one session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Activity {
    fade_in: Envelope,
    /// `(t₁, P, B)`, or `None` for no breaks.
    breaks: Option<(f64, f64, f64)>,
}

impl Activity {
    /// The gate for a session whose fade-in is `fade_in`, first move at `first_move_s`,
    /// a break of `break_s` every `break_every_s` (infinite: none).
    pub fn new(fade_in: Envelope, first_move_s: f64, break_every_s: f64, break_s: f64) -> Self {
        let breaks = (break_every_s.is_finite() && break_s > 0.0).then_some((first_move_s, break_every_s, break_s));
        Self { fade_in, breaks }
    }

    /// The break window `[start, end)` that `t_s` falls in or before, widened by the fade
    /// time on both sides; `None` without breaks.
    fn window(&self, t_s: f64) -> Option<(f64, f64)> {
        let (first, every, length) = self.breaks?;
        let fade = self.fade_in.fade_s;
        // Break k's widened window ends at first + k P + fade; the first one not yet over.
        let k = ((t_s - first - fade) / every).floor().max(0.0) + 1.0;
        let start = first + k * every - length;
        Some((start - fade, start + length + fade))
    }

    /// The gate and its derivatives at `t_s`.
    pub fn at(&self, t_s: f64) -> Derivatives {
        let fade_in = self.fade_in.at(t_s);
        let Some((widened_start, widened_end)) = self.window(t_s) else { return fade_in };
        let fade = self.fade_in.fade_s;
        if t_s < widened_start || t_s >= widened_end {
            return fade_in;
        }
        let going = Envelope { start_s: widened_start, fade_s: fade }.at(t_s).negated();
        let coming = Envelope { start_s: widened_end - fade, fade_s: fade }.at(t_s);
        let gate = Derivatives {
            value: 1.0 + going.value + coming.value,
            rate: going.rate + coming.rate,
            acceleration: going.acceleration + coming.acceleration,
        };
        fade_in.times(&gate)
    }

    /// The earliest time `≥ t_s` at which a head move of `duration_s` can start without
    /// overlapping a (widened) break.
    pub fn next_free_s(&self, t_s: f64, duration_s: f64) -> f64 {
        match self.window(t_s) {
            Some((start, end)) if t_s + duration_s > start => end.max(t_s),
            _ => t_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn breaks_are_still_and_smooth() {
        let fade_in = Envelope { start_s: 2.0, fade_s: 1.0 };
        let activity = Activity::new(fade_in, 3.0, 20.0, 5.0);
        // Break 1 runs from 18 to 23 s, fading out from 17 s and back in by 24 s.
        assert_eq!(activity.at(10.0).value, 1.0);
        assert_eq!(activity.at(16.9).value, 1.0);
        assert!(activity.at(17.5).value > 0.0 && activity.at(17.5).value < 1.0);
        for t in [18.0, 20.0, 22.99] {
            let now = activity.at(t);
            assert!(now.value.abs() < 1e-12 && now.rate.abs() < 1e-12, "{t}: {now:?}");
        }
        assert_eq!(activity.at(24.0).value, 1.0);
        assert_eq!(activity.at(36.5).value, 1.0);
        assert!(activity.at(39.0).value < 1e-12);
        const STEP_S: f64 = 1e-6;
        for i in 0..4000 {
            let t = 15.0 + i as f64 * 0.0025;
            let (before, now, after) = (activity.at(t - STEP_S), activity.at(t), activity.at(t + STEP_S));
            assert!(((after.value - before.value) / (2.0 * STEP_S) - now.rate).abs() < 1e-5, "{t}");
            assert!(now.rate.abs() <= fade_in.max_rate() + 1e-9);
        }
        assert_eq!(activity.next_free_s(10.0, 2.0), 10.0);
        assert_eq!(activity.next_free_s(16.0, 2.0), 24.0);
        assert_eq!(activity.next_free_s(20.0, 0.5), 24.0);
        assert_eq!(Activity::new(fade_in, 3.0, f64::INFINITY, 5.0).at(20.0), fade_in.at(20.0));
    }
}
