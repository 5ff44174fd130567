"""Heading drift: how far an estimate's heading wanders from where it was early on.

The figure of issue 8's "a magnetometer must never make heading drift worse than 6D": a 6D
filter's heading is the gyro's alone and has an arbitrary offset from the reference's north;
a 9D filter's may have a constant offset too (an uncalibrated magnetometer's north). Neither
offset is drift, so both are removed the same way:

    e(t)   = signed heading error, the rotation about world up of q_est ⊗ conj(q_ref), unwrapped
    wander = RMS over t ≥ 5 s (of the scored samples) of  e(t) − median{e(t) : 5 s ≤ t ≤ 15 s}

in degrees (the simulator's ``heading_eval`` uses the same definition, in Rust).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .metrics import conjugate, multiply, normalise

__all__ = ["WANDER_WINDOW_S", "signed_heading_error", "heading_wander_deg"]

WANDER_WINDOW_S = (5.0, 15.0)


def signed_heading_error(q_est, q_ref) -> np.ndarray:
    """Signed heading error (rad, in (−π, π]) of ``world_from_sensor`` stacks, w first:
    the rotation about world z of ``q_est ⊗ conj(q_ref)``. NaN rows stay NaN."""
    q_err = normalise(multiply(normalise(np.asarray(q_est, float)), conjugate(normalise(np.asarray(q_ref, float)))))
    sign = np.where(q_err[..., 0] < 0.0, -1.0, 1.0)
    return 2.0 * np.arctan2(sign * q_err[..., 3], sign * q_err[..., 0])


def heading_wander_deg(q_est, q_ref, rate_hz: float, scored=None) -> Optional[float]:
    """Heading wander (see the module docstring) in degrees; ``scored`` is the mask of the
    samples the RMS counts (e.g. BROAD's ``movement``; ``None``: all). Rows where either
    quaternion is NaN are skipped. ``None`` when no sample is left in the window or after it."""
    error = signed_heading_error(q_est, q_ref)
    valid = np.isfinite(error)
    t = np.arange(error.shape[0]) / float(rate_hz)
    unwrapped = np.full_like(error, np.nan)
    unwrapped[valid] = np.unwrap(error[valid])
    in_window = valid & (t >= WANDER_WINDOW_S[0]) & (t <= WANDER_WINDOW_S[1])
    counted = valid & (t >= WANDER_WINDOW_S[0])
    if scored is not None:
        counted &= np.asarray(scored).reshape(-1).astype(bool)
    if not in_window.any() or not counted.any():
        return None
    offset = np.median(unwrapped[in_window])
    return float(np.degrees(np.sqrt(np.mean((unwrapped[counted] - offset) ** 2))))
