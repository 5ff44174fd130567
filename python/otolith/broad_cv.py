"""Leave-one-trial-out cross-validation of otolith's defaults on BROAD.

Defaults tuned on the BROAD trials and scored on the same trials look better than they
are. This module scores every trial with parameters chosen *without* it:

1. :data:`CANDIDATE_GRID` is a small grid of parameter overrides over the knobs that
   matter (it must contain the current defaults; :func:`candidates` checks that against
   ``otolith.default_params()``).
2. Every candidate is run once on every trial, for each otolith filter (``otolith_9d``,
   ``otolith_6d``): the *score matrix* ``S[filter][candidate, trial]`` (degrees; 9D by
   total error, 6D by inclination error). The runs are in Rust with the GIL released,
   two at a time.
3. Selection is arithmetic on that matrix. The criterion of a candidate on a set of trials
   is the **mean over trials and filters of the log score**, i.e. the log of the
   geometric-mean score. For a fixed set of trials VQF's scores are constants, so this
   ranks candidates exactly as the geometric-mean *ratio to VQF* does, without needing
   VQF. A geometric mean, not the mean, because the trials differ tenfold in difficulty
   (0.4° to 7°): the mean is decided by the few hardest trials, while a ratio counts a
   halving on an easy trial as much as on a hard one — "helps every kind of trial".
   Both filters share one set of parameters, so they are selected jointly.
4. For each held-out trial the candidate minimising the criterion over the *other* trials
   scores it (the cross-validated score). The candidate minimising it over *all* trials is
   what the procedure picks as defaults. Ties go to the current defaults.

A candidate that fails or yields no finite score on a trial has criterion +inf on any set
of trials containing it.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence, TextIO, Union

import numpy as np

from . import broad
from .metrics import broad_errors

__all__ = [
    "CANDIDATE_GRID",
    "CV_FILTERS",
    "candidates",
    "nested_params",
    "leave_one_out",
    "score_matrix",
    "cross_validate",
    "summarise_ratios",
]

# The knobs that matter for orientation, each with the values tried; the candidates are
# their product (18). Every axis must hold the current default. A new knob that matters
# (e.g. of yaw correction) joins here, keeping the product small (≤ 30).
CANDIDATE_GRID: dict[str, tuple] = {
    # gyro integration: "euler" takes a reading as the mean rate over the interval ending
    # at it (a real MEMS gyro's decimated output), "coning" as the rate at that instant
    "integration": ("euler", "coning"),
    # the accelerometer's low-pass in the almost-inertial frame, s: how much linear
    # acceleration is averaged out against how much gyro drift gets through
    "tilt.average_time_constant_s": (2.0, 3.0, 4.0),
    # gyro bias estimated during motion from the tilt corrections, s (None: off)
    "motion_bias_time_constant_s": (None, 20.0, 60.0),
}

CV_FILTERS = ("otolith_9d", "otolith_6d")
# The peer each otolith filter's ratio is taken to (same dimension).
REFERENCE_FILTER = {"otolith_9d": "vqf_9d", "otolith_6d": "vqf_6d"}


def nested_params(dotted: Mapping[str, object]) -> dict:
    """``{"tilt.time_constant_s": 1.0}`` → ``{"tilt": {"time_constant_s": 1.0}}``."""
    params: dict = {}
    for name, value in dotted.items():
        node = params
        *parents, leaf = name.split(".")
        for key in parents:
            node = node.setdefault(key, {})
        node[leaf] = value
    return params


def _lookup(params: Mapping, dotted: str):
    node = params
    for key in dotted.split("."):
        node = node[key]
    return node


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(a, b, rel_tol=1e-12)
    return a == b


def candidates(grid: Mapping[str, Sequence] = CANDIDATE_GRID, defaults: Optional[Mapping] = None) -> tuple[list, int]:
    """The grid's candidates (dotted-name dicts) and the index of the current defaults.

    ``defaults`` is a nested parameter dict (``otolith.default_params()`` when ``None``);
    a grid axis that does not hold its default value is a ``ValueError``.
    """
    if defaults is None:
        import otolith

        defaults = otolith.default_params()
    names = list(grid)
    default_point = {}
    for name in names:
        try:
            value = _lookup(defaults, name)
        except (KeyError, TypeError):
            raise ValueError(f"candidate grid: {name} is not a parameter") from None
        if not any(_same(value, v) for v in grid[name]):
            raise ValueError(f"candidate grid: {name} does not hold the current default {value!r}")
        default_point[name] = value
    out = [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]
    default_index = next(i for i, c in enumerate(out)
                         if all(_same(c[n], default_point[n]) for n in names))
    return out, default_index


# --------------------------------------------------------------------------- arithmetic


def _log_scores(matrix: np.ndarray) -> np.ndarray:
    """log of a (C, T) score matrix; a missing, non-finite or non-positive score is +inf."""
    m = np.asarray(matrix, dtype=float)
    out = np.full(m.shape, np.inf)
    good = np.isfinite(m) & (m > 0)
    out[good] = np.log(m[good])
    return out


def _pick(criterion: np.ndarray, default_index: int) -> int:
    best = int(np.argmin(criterion))
    if math.isfinite(criterion[default_index]) and criterion[default_index] <= criterion[best] + 1e-12:
        return default_index
    return best


def leave_one_out(matrices: Sequence[np.ndarray], default_index: int = 0) -> tuple[np.ndarray, int, np.ndarray]:
    """Selection on (C, T) score matrices (one per filter, same candidates and trials).

    Returns ``(held_out_pick, all_pick, criterion_all)``: for each trial t the candidate
    minimising the criterion (mean log score over filters and the trials other than t),
    the candidate minimising it over all trials, and that all-trial criterion per candidate.
    """
    logs = [_log_scores(m) for m in matrices]
    if not logs:
        raise ValueError("no score matrix")
    shape = logs[0].shape
    if any(m.shape != shape for m in logs):
        raise ValueError("score matrices differ in shape")
    n_candidates, n_trials = shape
    joint = sum(logs) / len(logs)  # (C, T): mean over filters
    failed = ~np.isfinite(joint)
    finite = np.where(failed, 0.0, joint)
    total, failures = finite.sum(axis=1), failed.sum(axis=1)

    def criterion(sum_, count, n):
        return np.where(count > 0, np.inf, sum_ / max(n, 1))

    all_criterion = criterion(total, failures, n_trials)
    held_out = np.empty(n_trials, dtype=int)
    for t in range(n_trials):
        held_out[t] = _pick(criterion(total - finite[:, t], failures - failed[:, t], n_trials - 1), default_index)
    return held_out, _pick(all_criterion, default_index), all_criterion


def summarise_ratios(scores: Mapping[str, Optional[float]], reference: Mapping[str, Optional[float]]) -> dict:
    """Per-trial ratio of ``scores`` to ``reference`` and its summary over the trials.

    Returns ``{"ratio_to_vqf": {trial: ratio}, "mean_score_deg", "mean_reference_deg",
    "geomean_ratio_to_vqf", "worst_ratio_to_vqf", "worst_trial", "n_trials"}``; a trial
    without both scores has ratio ``None`` and is left out of the summary.
    """
    ratios: dict[str, Optional[float]] = {}
    for trial, score in scores.items():
        ref = reference.get(trial)
        ok = score is not None and ref is not None and math.isfinite(score) and math.isfinite(ref) and ref > 0
        ratios[trial] = float(score / ref) if ok else None
    used = [t for t, r in ratios.items() if r is not None and r > 0]
    finite_scores = [s for s in scores.values() if s is not None and math.isfinite(s)]
    summary = {
        "ratio_to_vqf": ratios,
        "mean_score_deg": float(np.mean(finite_scores)) if finite_scores and len(finite_scores) == len(scores) else None,
        "mean_reference_deg": None,
        "geomean_ratio_to_vqf": None,
        "worst_ratio_to_vqf": None,
        "worst_trial": None,
        "n_trials": len(used),
    }
    refs = [reference.get(t) for t in scores]
    if refs and all(r is not None and math.isfinite(r) for r in refs):
        summary["mean_reference_deg"] = float(np.mean(refs))
    if used:
        worst = max(used, key=lambda t: ratios[t])
        summary["geomean_ratio_to_vqf"] = float(np.exp(np.mean([np.log(ratios[t]) for t in used])))
        summary["worst_ratio_to_vqf"] = ratios[worst]
        summary["worst_trial"] = worst
    return summary


# --------------------------------------------------------------------------- the runs


def _workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))  # the shared machines have 2 cores


def score_matrix(
    data_dir,
    trials: Sequence[str],
    candidate_list: Sequence[Mapping[str, object]],
    filters: Sequence[str] = CV_FILTERS,
    progress: Union[bool, TextIO] = True,
    workers: Optional[int] = None,
) -> dict[str, np.ndarray]:
    """Run every candidate on every trial for each filter: ``{filter: (C, T) scores, °}``.

    A run that fails or scores non-finite gives NaN.
    """
    import otolith

    stream = sys.stderr if progress is True else (progress or None)
    index = broad.load_index(data_dir)
    loaded = [broad.load_trial(broad.trial_path(data_dir, name), groups=index.trials[name].groups) for name in trials]
    jobs = [(f, c, t) for f in filters for c in range(len(candidate_list)) for t in range(len(loaded))]
    params = [nested_params(c) for c in candidate_list]

    def run(job):
        f, c, t = job
        trial = loaded[t]
        mag = trial.mag if f.endswith("_9d") else None
        try:
            quat = otolith.track(trial.gyro, trial.accel, mag, rate_hz=trial.rate_hz, params=params[c])["quaternions"]
            errors = broad_errors(np.asarray(quat, dtype=float), trial.quat_ref, trial.movement)
        except Exception as exc:  # a candidate that breaks the tracker scores NaN, reported
            if stream is not None:
                stream.write(f"cv: {f} candidate {c} on {trials[t]} FAILED: {type(exc).__name__}: {exc}\n")
            return job, math.nan
        return job, errors.total_deg if f.endswith("_9d") else errors.inclination_deg

    out = {f: np.full((len(candidate_list), len(loaded)), np.nan) for f in filters}
    with ThreadPoolExecutor(max_workers=workers or _workers()) as pool:
        for done, ((f, c, t), score) in enumerate(pool.map(run, jobs), start=1):
            out[f][c, t] = score
            if stream is not None and (done % 50 == 0 or done == len(jobs)):
                stream.write(f"cv: {done}/{len(jobs)} runs\n")
                stream.flush()
    return out


def cross_validate(
    data_dir,
    trials: Sequence[str],
    reference_scores: Mapping[str, Mapping[str, Optional[float]]],
    filters: Iterable[str] = CV_FILTERS,
    grid: Mapping[str, Sequence] = CANDIDATE_GRID,
    progress: Union[bool, TextIO] = True,
    workers: Optional[int] = None,
    matrix: Optional[Mapping[str, np.ndarray]] = None,
) -> dict:
    """The cross-validation result (JSON-ready); see the module docstring.

    ``reference_scores`` is ``{peer: {trial: score}}`` (``vqf_9d``, ``vqf_6d``) for the
    ratios; ``matrix`` (``{filter: (C, T)}``) skips the runs (e.g. a cached matrix).
    Layout::

        {"grid": {...}, "candidates": [{dotted: value}], "default_candidate": i,
         "selected_candidate": i,            # the all-trial pick: what the defaults should be
         "criterion": "...", "criterion_all": [per candidate],
         "matrix": {filter: {trial: [score per candidate]}},
         "trials": {trial: {"candidate": i, filter: {"score_deg", "ratio_to_vqf",
                                                    "in_sample_score_deg", "in_sample_ratio_to_vqf"}}},
         "filters": {filter: {"cross_validated": summary, "in_sample": summary,
                              "defaults": summary}}}

    ``in_sample`` scores every trial with the all-trial pick, ``defaults`` with the
    current defaults; each summary is :func:`summarise_ratios`'s.
    """
    filters = [f for f in filters if f in CV_FILTERS]
    if not filters:
        raise ValueError("cross-validation needs otolith_9d and/or otolith_6d")
    trials = list(trials)
    if len(trials) < 2:
        raise ValueError("cross-validation needs at least 2 trials")
    candidate_list, default_index = candidates(grid)
    if matrix is None:
        matrix = score_matrix(data_dir, trials, candidate_list, filters, progress=progress, workers=workers)
    held_out, picked, criterion_all = leave_one_out([matrix[f] for f in filters], default_index)

    def finite(x):
        return float(x) if x is not None and math.isfinite(x) else None

    per_trial: dict = {t: {"candidate": int(held_out[k])} for k, t in enumerate(trials)}
    summaries: dict = {}
    for f in filters:
        reference = reference_scores.get(REFERENCE_FILTER[f], {})
        columns = {
            "cross_validated": {t: finite(matrix[f][held_out[k], k]) for k, t in enumerate(trials)},
            "in_sample": {t: finite(matrix[f][picked, k]) for k, t in enumerate(trials)},
            "defaults": {t: finite(matrix[f][default_index, k]) for k, t in enumerate(trials)},
        }
        summaries[f] = {name: summarise_ratios(scores, reference) for name, scores in columns.items()}
        for t in trials:
            per_trial[t][f] = {
                "score_deg": columns["cross_validated"][t],
                "ratio_to_vqf": summaries[f]["cross_validated"]["ratio_to_vqf"][t],
                "in_sample_score_deg": columns["in_sample"][t],
                "in_sample_ratio_to_vqf": summaries[f]["in_sample"]["ratio_to_vqf"][t],
            }
    return {
        "grid": {name: list(values) for name, values in grid.items()},
        "candidates": candidate_list,
        "default_candidate": default_index,
        "selected_candidate": picked,
        "defaults_are_selected": picked == default_index,
        "criterion": "mean over filters and trials of log(score): log geometric-mean score, "
                     "ranked as the geometric-mean ratio to VQF",
        "criterion_all": [finite(c) for c in criterion_all],
        "matrix": {f: {t: [finite(v) for v in matrix[f][:, k]] for k, t in enumerate(trials)} for f in filters},
        "trials": per_trial,
        "filters": summaries,
    }


def format_cv_table(cv: dict) -> str:
    """In-sample (all-trial pick), defaults and cross-validated figures per filter, beside VQF."""
    lines = ["cross-validation (leave one trial out; " + cv["criterion"] + ")"]
    names = list(cv["grid"])
    chosen = cv["candidates"][cv["selected_candidate"]]
    lines.append("all-trial pick: candidate %d (%s)%s" % (
        cv["selected_candidate"], ", ".join(f"{n}={chosen[n]}" for n in names),
        "" if cv["defaults_are_selected"] else f"; the defaults are candidate {cv['default_candidate']}: "
                                                "change them only if the cross-validated figures improve"))
    header = f"{'filter':<11} {'figures':<16} {'mean°':>7} {'VQF mean°':>9} {'geomean ratio':>13} {'worst ratio':>11}  worst trial"
    lines.append(header)
    lines.append("-" * len(header))

    def fmt(x, digits=2):
        return "-" if x is None else f"{x:.{digits}f}"

    for f, summaries in cv["filters"].items():
        for name in ("in_sample", "defaults", "cross_validated"):
            s = summaries[name]
            if name == "defaults" and cv["defaults_are_selected"]:
                continue
            lines.append(f"{f:<11} {name.replace('_', '-'):<16} {fmt(s['mean_score_deg']):>7} "
                         f"{fmt(s['mean_reference_deg']):>9} {fmt(s['geomean_ratio_to_vqf'], 3):>13} "
                         f"{fmt(s['worst_ratio_to_vqf'], 3):>11}  {s['worst_trial'] or '-'}")
    held = [v["candidate"] for v in cv["trials"].values()]
    lines.append(f"held-out picks: {len(set(held))} distinct candidate(s); "
                 f"{sum(h == cv['selected_candidate'] for h in held)}/{len(held)} folds pick the all-trial pick")
    return "\n".join(lines) + "\n"


def write_ratio_plot(result: dict, png_path, overwrite: bool = False) -> Path:
    """Per-trial ratio to VQF (log scale) of the otolith filters: in-sample and, with a
    cross-validation in ``result["cv"]``, cross-validated. Agg, no display."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    from .recording import atomic_write

    cv = result.get("cv")
    trials = list(result["trials"])
    filters = [f for f in CV_FILTERS if any(f in result["trials"][t] for t in trials)]
    figure = Figure(figsize=(max(8.0, 0.45 * len(trials) + 2.0), 3.2 * max(1, len(filters))), dpi=120)
    FigureCanvasAgg(figure)
    x = np.arange(len(trials))
    for row, f in enumerate(filters, start=1):
        axes = figure.add_subplot(len(filters), 1, row)
        in_sample = [result["trials"][t].get(f, {}).get("ratio_to_vqf") for t in trials]
        series = [("defaults (in-sample)", in_sample, "o")]
        if cv and f in cv["filters"]:
            series.append(("cross-validated", [cv["trials"][t][f]["ratio_to_vqf"] if t in cv["trials"] else None
                                               for t in trials], "x"))
        for label, values, marker in series:
            y = np.array([np.nan if v is None else v for v in values], dtype=float)
            axes.plot(x, y, marker, label=label, markersize=6)
        axes.axhline(1.0, color="k", linewidth=0.8)
        axes.set_yscale("log")
        axes.yaxis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))

        def minor_label(value, _, axes=axes):
            # Over a wide range only 2, 3 and 5 times a power of ten, so labels do not overlap.
            low, high = axes.get_ylim()
            return f"{value:g}" if high / low < 3.0 or f"{value:.0e}"[0] in "235" else ""

        axes.yaxis.set_minor_formatter(FuncFormatter(minor_label))
        axes.tick_params(axis="y", which="minor", labelsize="x-small")
        axes.set_ylabel(f"{f}: ratio to VQF")
        axes.set_title(f"{f} ({'total' if f.endswith('_9d') else 'inclination'} RMSE / VQF's); below 1 is better",
                       fontsize="medium")
        axes.set_xticks(x)
        axes.set_xticklabels([t.split("_")[0] for t in trials] if row < len(filters) else trials,
                             rotation=0 if row < len(filters) else 60, ha="center" if row < len(filters) else "right",
                             fontsize="small")
        axes.grid(axis="y", which="both", alpha=0.3)
        axes.legend(fontsize="small")
    figure.tight_layout()
    return atomic_write(png_path, lambda handle: figure.savefig(handle, format="png"), overwrite=overwrite, binary=True)
