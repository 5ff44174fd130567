"""Position error of the three position models on simulated sessions (paper Fig. 11).

LaValle et al. (ICRA 2014, sec. VIII) compare double integration of the gravity-free
acceleration with a seated torso–head kinematic model: after one minute the former is off
by more than 500 m, the latter by less than 1.1 m. This module repeats the comparison on the
otolith simulator with the full tracker (its own estimated orientation, not the truth):

* ``neck`` — eq. 13: the eyes rotate about the base of the neck;
* ``torso`` — eq. 14–16: two-link torso + head model, with decay and lean limits;
* ``integrate`` — double integration (the failing baseline).

The error is ``|p_est − p_true|`` in metres, ``p_true`` being the simulator's
``truth_position`` (the eyes' midpoint relative to its neutral position, world frame ENU,
z up). Units: s, m.

Data come from the binding: ``otolith.simulate(seed=, duration_s=, preset=)`` returns a dict of
arrays (``t_s`` (N,), ``gyro``/``accel``/``mag`` (N, 3) with NaN mag rows when there is no
reading, ``truth_quaternions`` (N, 4), ``truth_position`` (N, 3), optionally
``temperature_c`` (N,)), and ``otolith.track(gyro, accel, mag, t_s=, temperature_c=,
params=, position=METHOD[, calibration=])`` returns a dict with ``position`` (N, 3). Both can
be replaced (``simulate=``, ``track=``) by functions with the same contract, e.g. in tests.

The one harness of the comparison: ``otolith bench position --seeds 1-10 --duration 60
[--preset NAME] [--factory-calibration] [--param position_model.FIELD=VALUE]... [--json F]
[--plot F]``. (The Rust integration test ``crates/otolith/tests/position.rs`` also checks the
position models against the true orientation.)
"""

from __future__ import annotations

import json
from typing import Any, Callable, Dict, Mapping, Optional, Sequence

import numpy as np

from . import _otolith

__all__ = ["METHODS", "CHECK_TIMES_S", "session_errors", "run_position_eval", "write_position_plot", "format_table",
           "summary_json"]

#: The position methods, as named by ``otolith.track(..., position=...)`` (the core's names).
METHODS = tuple(_otolith.POSITION_METHODS)
#: The times at which the error is reported, s (the paper's 10 s and one minute).
CHECK_TIMES_S = (10.0, 60.0)
#: Error curves kept for plotting are resampled to this rate, Hz.
PLOT_RATE_HZ = 20.0


def _error_at(t_s: np.ndarray, error_m: np.ndarray, time_s: float) -> float:
    """The error at the last sample with ``t ≤ time_s`` (the last sample of a shorter session)."""
    index = int(np.searchsorted(t_s, time_s + 1e-9, side="right")) - 1
    return float(error_m[min(max(index, 0), len(error_m) - 1)])


def _key(time_s: float) -> str:
    return f"error_{time_s:g}s_m"


def session_errors(
    session: Mapping[str, Any],
    method: str,
    *,
    params: Optional[Mapping[str, Any]] = None,
    factory_calibration: bool = False,
    track: Optional[Callable[..., Mapping[str, Any]]] = None,
) -> np.ndarray:
    """``|p_est − p_true|`` at every sample of one simulated session (a dict of
    ``otolith.simulate``), m: the tracker with ``params`` and position ``method``."""
    if track is None:
        import otolith

        track = otolith.track
    truth = np.asarray(session["truth_position"], dtype=np.float64)
    kwargs: Dict[str, Any] = {"t_s": session["t_s"], "position": method}
    if session.get("temperature_c") is not None:
        kwargs["temperature_c"] = session["temperature_c"]
    if params is not None:
        kwargs["params"] = dict(params)
    if factory_calibration:
        kwargs["calibration"] = json.loads(session["factory_calibration"])
    output = track(session["gyro"], session["accel"], session.get("mag"), **kwargs)
    estimate = np.asarray(output["position"], dtype=np.float64)
    if estimate.shape != truth.shape or truth.ndim != 2 or truth.shape[1] != 3:
        raise ValueError(
            f"position of method {method!r} has shape {estimate.shape}, truth {truth.shape}: expected (N, 3) both"
        )
    if not np.all(np.isfinite(estimate)):
        raise ValueError(f"method {method!r} returned a non-finite position")
    return np.linalg.norm(estimate - truth, axis=1)


def run_position_eval(
    seeds: Sequence[int] = (1, 2, 3),
    duration_s: float = 60.0,
    *,
    methods: Sequence[str] = METHODS,
    params: Optional[Mapping[str, Any]] = None,
    preset: str = "default",
    factory_calibration: bool = False,
    simulate: Optional[Callable[..., Mapping[str, Any]]] = None,
    track: Optional[Callable[..., Mapping[str, Any]]] = None,
) -> dict:
    """Runs the tracker with each position method on simulated sessions.

    Parameters
    ----------
    seeds : simulator seeds, one session each.
    duration_s : session length, s (the "60 s" error is taken at the end when shorter).
    methods : position methods to compare (default all three).
    params : tracker parameters passed to ``track`` (e.g. ``{"position_model": {...}}``).
    preset : the simulator preset of the sessions.
    factory_calibration : give the tracker what the device's factory ships (gyro scale,
        accelerometer offset: the session's ``factory_calibration``); otherwise it knows
        nothing of the device.
    simulate, track : stand-ins for ``otolith.simulate`` and ``otolith.track``.

    Returns
    -------
    dict with ``seeds``, ``duration_s``, ``check_times_s``, ``t_s`` (M,) plotting times, s,
    and ``position.<method>`` for each method holding

    * ``error_10s_m``, ``error_60s_m`` — mean over the seeds of the error at 10 s and 60 s, m;
    * ``error_10s_m_max``, ``error_60s_m_max`` — worst seed, m;
    * ``error_10s_m_per_seed``, ``error_60s_m_per_seed`` — one value per seed, m;
    * ``rms_m`` — mean over the seeds of the RMS error over the session, m;
    * ``error_m`` — (n_seeds, M) error curves at ``t_s``, m.
    """
    if simulate is None or track is None:
        import otolith

        simulate = simulate or otolith.simulate
        track = track or otolith.track
    from . import scoreable

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("at least one seed is needed")
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be finite and > 0, got {duration_s}")
    for method in methods:
        if method not in METHODS:
            raise ValueError(f"unknown position method {method!r}: expected one of {METHODS}")

    plot_t = None  # built once the first session exists: the simulator validates duration_s first
    per_method: Dict[str, Dict[str, Any]] = {
        m: {"per_time": {t: [] for t in CHECK_TIMES_S}, "rms": [], "curves": []} for m in methods
    }
    for seed in seeds:
        session = scoreable(simulate(seed=seed, duration_s=duration_s, preset=preset), duration_s)
        t_s = np.asarray(session["t_s"], dtype=np.float64)
        if plot_t is None:
            plot_t = np.arange(0.0, duration_s + 1e-9, 1.0 / PLOT_RATE_HZ)
        for method in methods:
            errors = session_errors(session, method, params=params, factory_calibration=factory_calibration,
                                    track=track)
            record = per_method[method]
            for time_s in CHECK_TIMES_S:
                record["per_time"][time_s].append(_error_at(t_s, errors, time_s))
            record["rms"].append(float(np.sqrt(np.mean(errors**2))))
            indices = np.clip(np.searchsorted(t_s, plot_t + 1e-9, side="right") - 1, 0, len(t_s) - 1)
            record["curves"].append(errors[indices])

    position: Dict[str, Dict[str, Any]] = {}
    for method, record in per_method.items():
        summary: Dict[str, Any] = {}
        for time_s in CHECK_TIMES_S:
            values = record["per_time"][time_s]
            summary[_key(time_s)] = float(np.mean(values))
            summary[_key(time_s) + "_max"] = float(np.max(values))
            summary[_key(time_s) + "_per_seed"] = list(values)
        summary["rms_m"] = float(np.mean(record["rms"]))
        summary["error_m"] = np.vstack(record["curves"])
        position[method] = summary
    return {
        "seeds": seeds,
        "duration_s": float(duration_s),
        "preset": preset,
        "factory_calibration": bool(factory_calibration),
        "params": dict(params or {}),
        "check_times_s": list(CHECK_TIMES_S),
        "t_s": plot_t,
        "position": position,
    }


def write_position_plot(result: Mapping[str, Any], png: Any, overwrite: bool = False) -> Any:
    """Plots the error over time of each method on a log scale (the paper's Fig. 11).

    ``result``: ``t_s`` (M,) and, per method, ``position.<method>.error_m`` (n_seeds, M), as
    :func:`run_position_eval` returns. One line per method: the median over the seeds, with
    the range of the seeds shaded. Writes ``png`` (a path; an existing regular file only
    with ``overwrite``) with matplotlib's Agg backend and returns it.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .recording import atomic_write

    t_s = np.asarray(result["t_s"])
    colours = {"neck": "tab:green", "torso": "tab:blue", "integrate": "tab:red"}
    labels = {
        "neck": "neck model (eq. 13)",
        "torso": "torso–head kinematic model (eq. 14–16)",
        "integrate": "double integration",
    }
    # Log scale: keep zero errors (the neutral start) visible.
    floor_m = 1e-4
    figure, axes = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    for method, summary in result["position"].items():
        curves = np.maximum(np.asarray(summary["error_m"]), floor_m)
        colour = colours.get(method)
        axes.plot(t_s, np.median(curves, axis=0), color=colour, label=labels.get(method, method))
        if curves.shape[0] > 1:
            axes.fill_between(t_s, curves.min(axis=0), curves.max(axis=0), color=colour, alpha=0.2, linewidth=0)
    axes.set_yscale("log")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("position error |p_est − p_true| (m)")
    axes.set_xlim(float(t_s[0]), float(t_s[-1]))
    axes.grid(True, which="both", alpha=0.3)
    seeds = result.get("seeds", [])
    axes.set_title(f"Position error, {len(seeds)} simulated seated session(s) (cf. paper Fig. 11)")
    axes.legend(loc="lower right", fontsize="small")
    figure.tight_layout()
    atomic_write(png, lambda handle: figure.savefig(handle, format="png"), overwrite=overwrite, binary=True)
    plt.close(figure)
    return png


def format_table(result: Mapping[str, Any]) -> str:
    """The result as a text table: per method, mean and worst error at 10 s and 60 s, RMS."""
    lines = [f"{'method':>10} {'@10s mean':>10} {'@10s max':>10} {'@60s mean':>10} {'@60s max':>10} {'rms':>10}"]
    for method, s in result["position"].items():
        lines.append(
            f"{method:>10} {s['error_10s_m']:>10.4f} {s['error_10s_m_max']:>10.4f} "
            f"{s['error_60s_m']:>10.4f} {s['error_60s_m_max']:>10.4f} {s['rms_m']:>10.4f}"
        )
    return "\n".join(lines)


def summary_json(result: Mapping[str, Any]) -> str:
    """The result as JSON text: everything but the plotting curves (``t_s``, ``error_m``)."""
    summary = {key: value for key, value in result.items() if key not in ("t_s", "position")}
    summary["position"] = {
        method: {key: value for key, value in figures.items() if key != "error_m"}
        for method, figures in result["position"].items()
    }
    return json.dumps(summary, indent=2, sort_keys=True) + "\n"
