"""Heading drift (wander) of :mod:`otolith.heading_drift` and its BROAD summary."""

import numpy as np

from otolith.bench_broad import heading_drift_summary
from otolith.heading_drift import heading_wander_deg
from otolith.metrics import from_axis_angle, multiply

RATE_HZ = 100.0
TOLERANCE_DEG = 1e-6


def _session(heading_rad):
    """Reference orientations turning about a tilted axis, and the estimate off by a heading."""
    t = np.arange(3000) / RATE_HZ
    ref = from_axis_angle(np.array([0.3, 0.2, 1.0]) / np.linalg.norm([0.3, 0.2, 1.0]), 0.7 * np.sin(0.5 * t))
    est = multiply(from_axis_angle(np.array([0.0, 0.0, 1.0]), heading_rad(t)), ref)
    return t, est, ref


def test_a_constant_offset_is_no_wander_and_a_drift_is():
    _, est, ref = _session(lambda t: np.full_like(t, 3.1))  # across ±180°
    assert heading_wander_deg(est, ref, RATE_HZ) < TOLERANCE_DEG
    _, est, ref = _session(lambda t: 0.01 * (t - 10.0))
    expected = np.degrees(0.01 * np.sqrt((20.0**3 + 5.0**3) / 3.0 / 25.0))  # wander 0.01 (t − 10) over 5–30 s
    assert abs(heading_wander_deg(est, ref, RATE_HZ) - expected) < 1e-2 * expected


def test_the_summary_counts_trials_where_9d_drifts_more():
    trials = {
        "a": {"otolith_9d": {"heading_wander_deg": 1.0}, "otolith_6d": {"heading_wander_deg": 2.0}},
        "b": {"otolith_9d": {"heading_wander_deg": 3.0}, "otolith_6d": {"heading_wander_deg": 2.0}},
    }
    summary = heading_drift_summary(trials)
    assert summary["n_trials"] == 2
    assert summary["trials_9d_worse"] == ["b"]
    assert summary["trials"]["a"]["ratio_9d_to_6d"] == 0.5
