"""Prediction benchmark in the paper's protocol (LaValle et al. 2014, sec. VII).

The one prediction harness, run by ``otolith bench predict`` (the one CLI; this module has
no ``main`` of its own): the Rust crate has no second one.

A prediction made at sample ``i`` (time ``t_i``) for ``t_i + h`` is compared with

* the tracker's own estimate at ``t_i + h`` (slerped between the neighbouring samples):
  the paper's evaluation, reported as ``mean_deg`` / ``max_deg``;
* the ground truth at ``t_i + h`` when the dataset has one (``mean_deg_truth`` /
  ``max_deg_truth``); this includes the tracker's own absolute error;
* the true motion over the horizon, ``q_true(t)⁻¹ q_true(t + h)`` against the predicted
  motion ``q̂(t)⁻¹ q_pred`` (``mean_deg_truth_motion`` / ``max_deg_truth_motion``): the
  prediction error without the tracker's absolute error.

Errors are angles in degrees, averaged (and maximised) over the *motion samples*: the
dataset's ``movement`` flag when it has one (BROAD), else a true rate (or, without truth,
a gyro rate) above ``motion_threshold_dps``.

A dataset is a mapping of arrays: ``t_s`` (N,) s, ``gyro`` (N, 3) rad/s, ``accel`` (N, 3)
m/s², optional ``mag`` (N, 3) µT (NaN rows = no reading), ``truth_quaternions`` (N, 4)
w-first ``world_from_sensor`` (NaN rows allowed), ``movement`` (N,) bool,
``truth_angular_velocity_sensor`` (N, 3) rad/s. ``otolith.simulate(...)`` returns such a
mapping; :func:`broad_dataset` makes one from a BROAD trial.

*Jitter* (``jitter_deg``, issue 11): the RMS over the still and slow samples (gyro rate
below ``JITTER_MAX_RATE_DPS``) of ``|δ_pred − δ_ref|``, degrees, where ``δ_pred`` is the
rotation vector of the sample-to-sample change of the prediction and ``δ_ref`` that of the
estimate it predicts (the estimate at ``t + h``): the shake prediction adds to the view.

Result layout (``json``-ready; missing values are ``None``)::

    {
      "default_method": the configured (or library default) prediction method,
      "results": {dataset: {"20ms": {method: {"mean_deg", "max_deg",
                                              "mean_deg_truth", "max_deg_truth",
                                              "mean_deg_truth_motion", "max_deg_truth_motion",
                                              "jitter_deg", "n_samples"}}}},
      "summary": {"20ms": {method: {...same keys: average of the datasets' means (and
                                     jitters), worst of their worsts...}}},
      "meta": {"horizons_s", "methods", "motion_threshold_dps", "jitter_max_rate_dps", "params"}
    }

The predictions come from ``track(gyro, accel, mag, t_s=..., params=..., predict_s=h,
predict_methods=[...])`` (by default :func:`otolith.track`), which returns
``quaternions`` (N, 4) and ``predicted`` = {method: (N, 4)}, the prediction made at each
sample for ``h`` later.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import numpy as np

from .metrics import conjugate, multiply, normalise

__all__ = [
    "METHODS",
    "HORIZONS_S",
    "run_predict_bench",
    "prediction_errors",
    "format_table",
    "write_window_plot",
    "write_json",
    "broad_dataset",
    "broad_rotation_datasets",
    "horizon_key",
    "CV_GRID",
    "cross_validate",
    "format_cv_table",
]

METHODS = ("none", "constant_rate", "constant_acceleration", "adaptive")
HORIZONS_S = (0.02, 0.04, 0.06, 0.1)
MOTION_THRESHOLD_DPS = 10.0
# Jitter is measured where the head is still or slow: gyro rate below this, °/s.
JITTER_MAX_RATE_DPS = 30.0
_VARIANTS = ("", "_truth", "_truth_motion")

TrackFn = Callable[..., Mapping[str, Any]]


def horizon_key(horizon_s: float) -> str:
    """``0.02`` → ``"20ms"``."""
    return f"{round(horizon_s * 1000.0):d}ms"


# --------------------------------------------------------------------------- quaternions


def _angle_deg(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle between orientations, degrees (NaN where either is NaN)."""
    # 2 atan2(|v|, |w|) of the relative rotation: accurate for small angles too.
    relative = multiply(conjugate(normalise(p)), normalise(q))
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1), np.abs(relative[..., 0])))


def _step_rotation_vectors(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, body frame) of each sample-to-sample step ``q[i-1]⁻¹ q[i]``;
    row 0 is NaN."""
    step = multiply(conjugate(normalise(q[:-1])), normalise(q[1:]))
    step = np.where(step[:, :1] < 0.0, -step, step)
    v = step[:, 1:]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, step[:, 0])
    scale = np.where(s > 1e-15, angle / np.where(s > 1e-15, s, 1.0), 2.0)
    out = np.full((len(q), 3), np.nan)
    out[1:] = v * scale[:, None]
    return out


def _slerp(a: np.ndarray, b: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Row-wise slerp from ``a`` to ``b`` by fractions ``f`` (shorter arc)."""
    dot = np.sum(a * b, axis=-1)
    b = np.where(dot[:, None] < 0.0, -b, b)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-9
    s = np.sin(np.where(small, 1.0, theta))
    wa = np.where(small, 1.0 - f, np.sin((1.0 - f) * theta) / s)
    wb = np.where(small, f, np.sin(f * theta) / s)
    return normalise(wa[:, None] * a + wb[:, None] * b)


def _at_times(times: np.ndarray, q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Orientations of the series ``q`` at times ``t``, slerped; NaN outside or next to NaN."""
    k = np.searchsorted(times, t, side="right")
    out = np.full((len(t), 4), np.nan)
    inside = (k >= 1) & (k < len(times))
    exact_last = (k == len(times)) & np.isclose(t, times[-1], rtol=0.0, atol=1e-12)
    if exact_last.any():
        out[exact_last] = q[-1]
    i = np.nonzero(inside)[0]
    if len(i):
        lo, hi = k[i] - 1, k[i]
        f = (t[i] - times[lo]) / (times[hi] - times[lo])
        out[i] = _slerp(q[lo], q[hi], f)
    return out


# --------------------------------------------------------------------------- datasets


def _rows(name: str, value: Any, columns: int, n: Optional[int]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or a.shape[1] != columns or (n is not None and a.shape[0] != n):
        want = f"({n if n is not None else 'N'}, {columns})"
        raise ValueError(f"dataset field `{name}` must have shape {want}, got {a.shape}")
    return np.ascontiguousarray(a)


def _prepare(name: str, dataset: Mapping[str, Any], motion_threshold_dps: float) -> dict:
    for key in ("gyro", "accel"):
        if key not in dataset:
            raise ValueError(f"dataset {name!r} has no `{key}`")
    gyro = _rows("gyro", dataset["gyro"], 3, None)
    n = gyro.shape[0]
    accel = _rows("accel", dataset["accel"], 3, n)
    mag = None if dataset.get("mag") is None else _rows("mag", dataset["mag"], 3, n)
    if dataset.get("t_s") is not None:
        t_s = np.ascontiguousarray(dataset["t_s"], dtype=float).reshape(-1)
    elif dataset.get("rate_hz"):
        t_s = np.arange(n) / float(dataset["rate_hz"])
    else:
        raise ValueError(f"dataset {name!r} needs `t_s` or `rate_hz`")
    if len(t_s) != n or not np.all(np.diff(t_s) > 0):
        raise ValueError(f"dataset {name!r}: `t_s` must have N strictly increasing values")
    truth = None if dataset.get("truth_quaternions") is None else _rows("truth_quaternions", dataset["truth_quaternions"], 4, n)
    if dataset.get("movement") is not None:
        movement = np.asarray(dataset["movement"]).reshape(-1).astype(bool)
        if len(movement) != n:
            raise ValueError(f"dataset {name!r}: `movement` must have N entries")
    else:
        rate = dataset.get("truth_angular_velocity_sensor")
        rate = gyro if rate is None else _rows("truth_angular_velocity_sensor", rate, 3, n)
        movement = np.degrees(np.linalg.norm(rate, axis=1)) > motion_threshold_dps
    return {"t_s": t_s, "gyro": gyro, "accel": accel, "mag": mag, "truth": truth, "movement": movement}


def broad_dataset(trial) -> dict:
    """A dataset mapping from an :class:`otolith.broad.Trial`."""
    n = trial.n_samples
    return {
        "t_s": np.arange(n) / trial.rate_hz,
        "gyro": trial.gyro,
        "accel": trial.accel,
        "mag": trial.mag,
        "truth_quaternions": trial.quat_ref,
        "movement": trial.movement,
    }


def broad_rotation_datasets(data_dir, group: str = "rotation") -> tuple[dict, list]:
    """The BROAD trials of ``group`` found in ``data_dir`` as datasets, and the missing ones."""
    from . import broad

    available, missing = broad.list_trials(data_dir)
    index = broad.load_index(data_dir)
    members = index.members(group)
    datasets = {}
    for name in members:
        if name in available:
            datasets[name] = broad_dataset(broad.load_trial(broad.trial_path(data_dir, name)))
    return datasets, [name for name in members if name in missing]


# --------------------------------------------------------------------------- evaluation


def _default_track() -> TrackFn:
    from . import track

    return track


def prediction_errors(
    dataset: Mapping[str, Any],
    horizon_s: float,
    methods: Sequence[str] = METHODS,
    *,
    track: Optional[TrackFn] = None,
    params: Optional[Mapping[str, Any]] = None,
    motion_threshold_dps: float = MOTION_THRESHOLD_DPS,
    name: str = "dataset",
) -> dict:
    """Per-sample errors (degrees) of each method at one horizon.

    Returns ``{"t_s", "movement", "estimate": {method: (N,)}, "truth": {...} or None,
    "truth_motion": {...} or None}``; NaN where no reference exists (the end of the
    recording, missing truth, an uninitialised estimate).
    """
    if not (math.isfinite(horizon_s) and horizon_s >= 0.0):
        raise ValueError(f"horizon {horizon_s!r} s must be finite and >= 0")
    d = _prepare(name, dataset, motion_threshold_dps)
    track = track or _default_track()
    out = track(
        d["gyro"], d["accel"], d["mag"], t_s=d["t_s"], params=None if params is None else dict(params),
        predict_s=horizon_s, predict_methods=list(methods),
    )
    estimates = np.asarray(out["quaternions"], dtype=float)
    predicted = {m: np.asarray(out["predicted"][m], dtype=float) for m in methods}
    t_s = d["t_s"]
    target = t_s + horizon_s
    reference = _at_times(t_s, estimates, target)
    quiet = np.degrees(np.linalg.norm(d["gyro"], axis=-1)) < JITTER_MAX_RATE_DPS
    result = {"t_s": t_s, "movement": d["movement"], "quiet": quiet, "estimate": {}, "jitter": {},
              "truth": None, "truth_motion": None}
    reference_steps = _step_rotation_vectors(reference)
    for m in methods:
        result["estimate"][m] = _angle_deg(predicted[m], reference)
        # Sample-to-sample change of the prediction minus that of the estimate it predicts.
        result["jitter"][m] = np.degrees(np.linalg.norm(_step_rotation_vectors(predicted[m]) - reference_steps, axis=-1))
    if d["truth"] is not None:
        truth_then = _at_times(t_s, d["truth"], target)
        true_motion = multiply(conjugate(d["truth"]), truth_then)
        result["truth"], result["truth_motion"] = {}, {}
        for m in methods:
            result["truth"][m] = _angle_deg(predicted[m], truth_then)
            predicted_motion = multiply(conjugate(estimates), predicted[m])
            result["truth_motion"][m] = _angle_deg(predicted_motion, true_motion)
    return result


def _library_default_method() -> str:
    from . import default_params

    return default_params()["prediction"]["method"]


def _stats(errors: np.ndarray, counted: np.ndarray) -> tuple[Optional[float], Optional[float]]:
    e = errors[counted & np.isfinite(errors)]
    if e.size == 0:
        return None, None
    return float(e.mean()), float(e.max())


def run_predict_bench(
    datasets: Mapping[str, Mapping[str, Any]],
    horizons_s: Iterable[float] = HORIZONS_S,
    methods: Sequence[str] = METHODS,
    *,
    track: Optional[TrackFn] = None,
    params: Optional[Mapping[str, Any]] = None,
    motion_threshold_dps: float = MOTION_THRESHOLD_DPS,
) -> dict:
    """Average and worst prediction error per dataset, horizon and method (see the module doc)."""
    horizons_s = [float(h) for h in horizons_s]
    methods = list(methods)
    results: dict = {}
    for name, dataset in datasets.items():
        per_horizon = {}
        for h in horizons_s:
            errors = prediction_errors(
                dataset, h, methods, track=track, params=params,
                motion_threshold_dps=motion_threshold_dps, name=name,
            )
            counted = errors["movement"]
            row = {}
            for m in methods:
                entry = {"n_samples": int(np.sum(counted & np.isfinite(errors["estimate"][m])))}
                jitter = errors["jitter"][m][errors["quiet"] & np.isfinite(errors["jitter"][m])]
                entry["jitter_deg"] = float(np.sqrt(np.mean(jitter**2))) if jitter.size else None
                for variant, key in zip(_VARIANTS, ("estimate", "truth", "truth_motion")):
                    values = errors[key]
                    mean, worst = (None, None) if values is None else _stats(values[m], counted)
                    entry[f"mean_deg{variant}"] = mean
                    entry[f"max_deg{variant}"] = worst
                row[m] = entry
            per_horizon[horizon_key(h)] = row
        results[name] = per_horizon

    summary: dict = {}
    for h in horizons_s:
        hk = horizon_key(h)
        summary[hk] = {}
        for m in methods:
            entry = {"n_datasets": len(results)}
            for variant in _VARIANTS:
                means = [r[hk][m][f"mean_deg{variant}"] for r in results.values() if r[hk][m][f"mean_deg{variant}"] is not None]
                worsts = [r[hk][m][f"max_deg{variant}"] for r in results.values() if r[hk][m][f"max_deg{variant}"] is not None]
                entry[f"mean_deg{variant}"] = float(np.mean(means)) if means else None
                entry[f"max_deg{variant}"] = float(np.max(worsts)) if worsts else None
            jitters = [r[hk][m]["jitter_deg"] for r in results.values() if r[hk][m]["jitter_deg"] is not None]
            entry["jitter_deg"] = float(np.mean(jitters)) if jitters else None
            summary[hk][m] = entry
    configured = (params or {}).get("prediction", {}).get("method") if isinstance(params, Mapping) else None
    return {
        "default_method": configured or _library_default_method(),
        "results": results,
        "summary": summary,
        "meta": {
            "horizons_s": horizons_s,
            "methods": methods,
            "motion_threshold_dps": motion_threshold_dps,
            "jitter_max_rate_dps": JITTER_MAX_RATE_DPS,
            "params": None if params is None else json.loads(json.dumps(params, default=str)),
        },
    }


# --------------------------------------------------------------------------- cross-validation

# The adaptive method's knobs chosen by leave-one-trial-out cross-validation (dotted
# parameter names; each list holds the current default).
CV_GRID = {
    "prediction.adaptive_disagreement_ratio": (float("inf"), 2.0, 3.0, 4.0, 6.0, 8.0),
}
CV_REFERENCE_METHOD = "constant_acceleration"


def _cv_criterion(mean: np.ndarray, worst: np.ndarray, ref_mean: np.ndarray, ref_worst: np.ndarray) -> np.ndarray:
    """Per candidate and trial: the mean and the worst error, each over the reference
    method's (issue 11 has a target on each), plus the excess of the worst over the
    reference's worst (0 when not higher: a missed target counts twice)."""
    worst_ratio = worst / ref_worst
    return mean / ref_mean + worst_ratio + np.maximum(worst_ratio - 1.0, 0.0)


def cross_validate(
    datasets: Mapping[str, Mapping[str, Any]],
    grid: Mapping[str, Sequence] = CV_GRID,
    horizon_s: float = 0.02,
    *,
    track: Optional[TrackFn] = None,
    progress: Optional[Callable[[str], None]] = None,
) -> dict:
    """Leave-one-trial-out choice of the adaptive method's knobs in ``grid``.

    Every combination of the grid runs on every dataset at ``horizon_s``; a candidate's
    criterion on a trial is its mean error over constant acceleration's, plus its worst error
    over constant acceleration's worst, plus the excess of that ratio over 1. For each trial, the candidate
    with the lowest criterion averaged over the *other* trials scores it (cross-validated,
    ``broad_cv.leave_one_out_of``);
    the in-sample pick minimises it over all trials. Returns ``{"grid", "candidates",
    "default_index", "in_sample_pick", "held_out_pick": {trial: index}, "per_trial":
    {trial: {"reference": {mean, worst}, "default", "in_sample", "cross_validated": {mean,
    worst}}}, "summary": {reference, default, in_sample, cross_validated: {mean_deg,
    max_deg}}, "per_candidate": [{mean_deg, max_deg, mean_deg_per_trial, max_deg_per_trial,
    criterion}]}`` (means
    averaged over the trials, worsts the largest).
    """
    from .broad_cv import candidates as grid_candidates, leave_one_out_of, nested_params

    if len(datasets) < 2:
        raise ValueError("cross-validation needs at least 2 datasets")
    options, default_index = grid_candidates(grid)
    names = list(datasets)
    shape = (len(options), len(names))
    mean, worst = np.full(shape, np.nan), np.full(shape, np.nan)
    ref_mean, ref_worst = np.full(len(names), np.nan), np.full(len(names), np.nan)
    for c, option in enumerate(options):
        methods = ["adaptive"] + ([CV_REFERENCE_METHOD] if c == 0 else [])
        for t, name in enumerate(names):
            errors = prediction_errors(datasets[name], horizon_s, methods, track=track,
                                       params=nested_params(option), name=name)
            counted = errors["movement"]
            mean[c, t], worst[c, t] = _stats(errors["estimate"]["adaptive"], counted)
            if c == 0:
                ref_mean[t], ref_worst[t] = _stats(errors["estimate"][CV_REFERENCE_METHOD], counted)
                if not ref_mean[t] > 0.0:
                    raise ValueError(f"cross-validation: dataset {name!r} has no motion sample to score")
        if progress:
            progress(f"cv: candidate {c + 1}/{len(options)} {option}")
    criterion = _cv_criterion(mean, worst, ref_mean[None, :], ref_worst[None, :])
    held_out_picks, in_sample, _ = leave_one_out_of(criterion, default_index)
    held_out = [int(c) for c in held_out_picks]
    rows = {"reference": (ref_mean, ref_worst),
            "default": (mean[default_index], worst[default_index]),
            "in_sample": (mean[in_sample], worst[in_sample]),
            "cross_validated": (mean[held_out, range(len(names))], worst[held_out, range(len(names))])}
    per_trial = {name: {row: {"mean_deg": float(m[t]), "max_deg": float(w[t])} for row, (m, w) in rows.items()}
                 for t, name in enumerate(names)}
    summary = {row: {"mean_deg": float(np.mean(m)), "max_deg": float(np.max(w))} for row, (m, w) in rows.items()}
    return {
        "horizon_s": horizon_s,
        "reference_method": CV_REFERENCE_METHOD,
        "grid": {k: list(v) for k, v in grid.items()},
        "candidates": options,
        "default_index": default_index,
        "in_sample_pick": in_sample,
        "held_out_pick": dict(zip(names, held_out)),
        "per_trial": per_trial,
        "summary": summary,
        "per_candidate": [{"mean_deg": float(np.mean(mean[c])), "max_deg": float(np.max(worst[c])),
                           "mean_deg_per_trial": dict(zip(names, map(float, mean[c]))),
                           "max_deg_per_trial": dict(zip(names, map(float, worst[c]))),
                           "criterion": float(criterion[c].sum())} for c in range(len(options))],
    }


def format_cv_table(cv: Mapping[str, Any]) -> str:
    """Per trial and overall: constant acceleration, the adaptive method at the defaults, at
    the in-sample pick and cross-validated (mean / worst error, degrees)."""
    rows = ("reference", "default", "in_sample", "cross_validated")
    labels = {"reference": cv["reference_method"], "default": "adaptive, defaults",
              "in_sample": "adaptive, in-sample pick", "cross_validated": "adaptive, cross-validated"}
    lines = [f"cross-validation at {horizon_key(cv['horizon_s'])} (leave one trial out over {len(cv['candidates'])} "
             f"candidates): average / worst error, degrees",
             f"in-sample pick: {cv['candidates'][cv['in_sample_pick']]}"
             + ("" if cv["in_sample_pick"] != cv["default_index"] else " (the defaults)")]
    lines.append(f"{'trial':<44}" + "".join(f"{labels[r]:>28}" for r in rows))
    for name, entry in list(cv["per_trial"].items()) + [("all (average / worst)", cv["summary"])]:
        lines.append(f"{name:<44}" + "".join(f"{_fmt(entry[r]['mean_deg'], entry[r]['max_deg']):>28}" for r in rows))
    return "\n".join(lines)


# --------------------------------------------------------------------------- output


def _fmt(mean, worst) -> str:
    if mean is None:
        return "—"
    return f"{mean:.3f} / {worst:.3f}"


def format_table(result: Mapping[str, Any], reference: str = "estimate", include_summary: bool = True) -> str:
    """The paper's table (method, average and worst error in degrees) for every horizon.

    ``reference`` is ``"estimate"`` (the paper's protocol), ``"truth"`` or ``"truth_motion"``.
    """
    variant = {"estimate": "", "truth": "_truth", "truth_motion": "_truth_motion"}[reference]
    methods = result["meta"]["methods"]
    horizons = [horizon_key(h) for h in result["meta"]["horizons_s"]]
    blocks = []
    tables = list(result["results"].items())
    if include_summary and len(tables) > 1:
        tables.append(("all datasets (average of averages, worst of worst)", result["summary"]))
    for name, per_horizon in tables:
        lines = [f"{name} — vs {reference}: average / worst error, degrees"]
        lines.append(f"{'method':<24}" + "".join(f"{h:>20}" for h in horizons))
        for m in methods:
            cells = [_fmt(per_horizon[h][m][f"mean_deg{variant}"], per_horizon[h][m][f"max_deg{variant}"]) for h in horizons]
            lines.append(f"{m:<24}" + "".join(f"{c:>20}" for c in cells))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def write_json(result: Mapping[str, Any], path, overwrite: bool = False) -> Path:
    """Writes ``result`` as indented JSON (atomically; an existing file only with ``overwrite``)."""
    from .recording import atomic_write

    text = json.dumps(result, indent=2) + "\n"
    return atomic_write(path, lambda handle: handle.write(text), overwrite=overwrite)


def write_window_plot(
    dataset: Mapping[str, Any],
    path,
    *,
    horizon_s: float = 0.02,
    window_s: float = 3.0,
    start_s: Optional[float] = None,
    methods: Sequence[str] = METHODS,
    track: Optional[TrackFn] = None,
    params: Optional[Mapping[str, Any]] = None,
    title: Optional[str] = None,
    overwrite: bool = False,
) -> Path:
    """The paper's Fig. 9: error over a ``window_s`` window for each method at ``horizon_s``.

    Without ``start_s`` the window with the most motion (largest mean gyro rate) is shown.
    Writes a PNG (matplotlib, Agg backend) and returns its path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    errors = prediction_errors(dataset, horizon_s, methods, track=track, params=params)
    t = errors["t_s"]
    if start_s is None:
        gyro = np.asarray(dataset["gyro"], dtype=float)
        speed = np.nan_to_num(np.linalg.norm(gyro, axis=1))
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        width = max(1, int(round(window_s / dt)))
        if len(speed) > width:
            cumulative = np.concatenate([[0.0], np.cumsum(speed)])
            mean_speed = cumulative[width:] - cumulative[:-width]
            start_s = float(t[int(np.argmax(mean_speed))])
        else:
            start_s = float(t[0])
    shown = (t >= start_s) & (t <= start_s + window_s)
    fig, ax = plt.subplots(figsize=(8, 3.5), dpi=120)
    for m in methods:
        ax.plot(t[shown] - start_s, errors["estimate"][m][shown], label=m, linewidth=1.0)
    ax.set_xlabel(f"time from {start_s:.2f} s, s")
    ax.set_ylabel("prediction error, degrees")
    ax.set_title(title or f"prediction error, {horizon_s * 1000:.0f} ms horizon")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    from .recording import atomic_write

    # Through the writer of every output: never over a link, device or folder, nor an
    # existing file without ``overwrite``; PNG whatever the name ends with.
    path = atomic_write(path, lambda handle: fig.savefig(handle, format="png"), overwrite=overwrite, binary=True)
    plt.close(fig)
    return path
