"""otolith — head tracking from a MEMS IMU.

Orientation, prediction and position from a gyro, accelerometer and magnetometer, after
LaValle, Yershova, Katsev and Antonov, "Head Tracking for the Oculus Rift" (ICRA 2014).

Conventions: SI units (rad, rad/s, m/s², µT, s); quaternions are Hamilton, **w first**
``[w, x, y, z]``, ``world_from_sensor``; the world frame is ENU (z up, +y magnetic north
with a magnetometer, the start heading without one).
"""

from __future__ import annotations

import json
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from . import _otolith
from ._otolith import SIMULATOR_PRESETS, FitError, InvalidParameterError, OtolithError, default_params
from .calibration import Tracker, calibration_json, read_calibration, write_calibration

__all__ = [
    "FitError",
    "InvalidParameterError",
    "OtolithError",
    "SIMULATOR_PRESETS",
    "Tracker",
    "default_params",
    "read_calibration",
    "simulate",
    "track",
    "write_calibration",
]
__version__ = _otolith.__version__


def _as_rows(name: str, array: Any, columns: int) -> np.ndarray:
    a = np.ascontiguousarray(array, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != columns:
        raise ValueError(f"`{name}` must be an (N, {columns}) array, got shape {a.shape}")
    return a


def _as_column(name: str, array: Any) -> np.ndarray:
    a = np.ascontiguousarray(array, dtype=np.float64)
    if a.ndim != 1:  # the binding's own message is numpy's "dimensionality mismatch: from=2, to=1"
        raise ValueError(f"`{name}` must be an (N,) array, got shape {a.shape}")
    return a


def track(
    gyro: Any,
    accel: Any,
    mag: Any = None,
    *,
    rate_hz: Optional[float] = None,
    t_s: Any = None,
    temperature_c: Any = None,
    params: Optional[Mapping[str, Any]] = None,
    predict_s: Optional[float] = None,
    predict_methods: Optional[Sequence[str]] = None,
    position: Optional[str] = None,
    calibration: Any = None,
    diagnostics: bool = True,
) -> dict:
    """Track a whole recording in Rust, with the GIL released.

    Parameters
    ----------
    gyro : (N, 3) float64, rad/s, sensor frame, raw (before calibration).
    accel : (N, 3) float64, m/s², sensor frame (about +9.81 along up at rest).
    mag : (N, 3) float64, µT, or None (6D). A row of NaN means "no reading this sample".
    rate_hz : sample rate, Hz, when ``t_s`` is not given.
    t_s : (N,) float64 timestamps, s (variable rate allowed).
    temperature_c : (N,) float64, °C, optional (drives the gyro bias table).
    params : nested dict of parameters (see ``default_params()``); unknown keys and values
        out of range raise ``InvalidParameterError`` naming the field.
    predict_s : prediction horizon, s (>= 0): also return, for every sample, where the head
        will be ``predict_s`` after it (paper sec. VII).
    predict_methods : names among ``none``, ``constant_rate``, ``constant_acceleration``,
        ``adaptive`` (default: the configured method, under the key ``default``).
    position : ``"neck"``, ``"torso"`` or ``"integrate"``: also return head position
        (paper sec. VIII).
    calibration : the device calibration (``docs/calibration-format.md``): a path, a dict,
        its JSON text, or a list of them (later ones add to and override earlier ones). Its gyro scale and
        accelerometer offset override ``params``; a bad file raises ``ValueError`` naming
        the file and the field.
    diagnostics : False skips the per-sample diagnostics arrays (faster; ``counts`` is
        still returned).

    Returns
    -------
    dict with ``quaternions`` (N, 4) w-first ``world_from_sensor``,
    ``angular_velocity_world`` (N, 3) rad/s, per-sample diagnostics (``sample_skipped``,
    ``gyro_rejected``, ``accel_rejected``, ``mag_rejected``, ``at_rest``,
    ``tilt_error_rad``, ``yaw_error_rad``, ``mag_reference_count``), final ``counts`` and
    ``t_s``; with ``predict_s``, ``predicted`` = {method: (N, 4)}; with ``position``,
    ``position`` (N, 3), m, world frame, relative to the neutral pose; ``calibration``,
    the device calibration at the end (what was loaded plus what was learned: the gyro
    bias table, an accepted magnetometer calibration), to save with
    ``write_calibration``.
    Float64 C-contiguous inputs are used without copying.
    """
    gyro = _as_rows("gyro", gyro, 3)
    accel = _as_rows("accel", accel, 3)
    mag = None if mag is None else _as_rows("mag", mag, 3)
    t_s = None if t_s is None else _as_column("t_s", t_s)
    temperature_c = None if temperature_c is None else _as_column("temperature_c", temperature_c)
    result = _otolith.track(
        gyro, accel, mag, rate_hz=rate_hz, t_s=t_s, temperature_c=temperature_c,
        params=None if params is None else dict(params), predict_s=predict_s,
        predict_methods=_names(predict_methods), position=position,
        calibration=None if calibration is None else calibration_json(calibration),
        diagnostics=bool(diagnostics),
    )
    result["calibration"] = json.loads(result.pop("calibration_json"))
    return result


def _names(methods: Optional[Sequence[str]]) -> Optional[list]:
    """One name or a sequence of names (a string is one name, not its letters)."""
    if methods is None:
        return None
    return [methods] if isinstance(methods, str) else list(methods)


def simulate(**config: Any) -> dict:
    """A seeded head-motion session from the simulator, as numpy arrays (see ``_otolith.simulate``)."""
    return _otolith.simulate(**config)


#: Fewest samples a simulated session is scored on (its errors and plots need a time axis).
MIN_SCORED_SAMPLES = 2


def scoreable(session: dict, duration_s: float) -> dict:
    """``session`` (simulated for ``duration_s``) when it has the samples a score needs; else a
    ``ValueError`` saying so: a positive duration shorter than a sample interval has none."""
    count = session["t_s"].shape[0]
    if count < MIN_SCORED_SAMPLES:
        raise ValueError(f"a {duration_s:g} s session has {count} sample(s): too short to score "
                         f"(at least {MIN_SCORED_SAMPLES / session['rate_hz']:g} s)")
    return session
