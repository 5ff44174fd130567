"""Leave-one-trial-out cross-validation of otolith's defaults on BROAD.

Defaults tuned on the BROAD trials and scored on the same trials look better than they
are. This module scores every trial with parameters chosen *without* it.

1. :data:`CV_STAGES` lists the knobs that matter, in stages. Each stage names its knobs
   by their serde path (``"tilt.average_time_constant_s"``: the path in
   ``otolith.default_params()``) with the values tried, which must include the current
   default (:func:`candidates` checks that); a new knob is one line. A stage also names
   the filters whose scores choose its knobs, and its search: ``"product"`` tries every
   combination of its values, ``"coordinate"`` one pass of coordinate descent (knob by
   knob, in order, each set to its best value given the others).
2. The stages are chosen in order, each given the choices of the earlier ones: first the
   knobs that both filters share (integration and tilt, then the gyro bias during motion;
   9D and 6D together), then the yaw knobs, which do nothing without a magnetometer, on 9D
   alone. A stage's knobs
   must not change the filters it is not chosen on (so their runs are shared).
3. Every parameter set met is run once on every trial for each filter it concerns (the
   runs are in Rust with the GIL released, two at a time) and scored (degrees; 9D by
   total error, 6D by inclination error). Selection is arithmetic on those scores. The
   criterion of a candidate on a set of trials is the **mean over trials and filters of
   the log score**, i.e. the log of the geometric-mean score. For a fixed set of trials
   VQF's scores are constants, so this ranks candidates exactly as the geometric-mean
   *ratio to VQF* does, without needing VQF. A geometric mean, not the mean, because the
   trials differ tenfold in difficulty (0.4° to 7°): the mean is decided by the few
   hardest trials, while a ratio counts a halving on an easy trial as much as on a hard
   one — "helps every kind of trial".
4. For each held-out trial the whole selection (every stage) is made on the *other*
   trials, and its parameters score the held-out trial (the cross-validated score). The
   selection on *all* trials is what the procedure picks as defaults. Ties go to the
   current defaults.

A candidate that fails or yields no finite score on a trial has criterion +inf on any set
of trials containing it.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence, TextIO, Union

import numpy as np

from . import broad
from .metrics import broad_errors

__all__ = [
    "Stage",
    "CV_STAGES",
    "CV_FILTERS",
    "candidates",
    "nested_params",
    "leave_one_out",
    "select",
    "Runs",
    "cross_validate",
    "summarise_ratios",
]

CV_FILTERS = ("otolith_9d", "otolith_6d")
# The peer each otolith filter's ratio is taken to (same dimension).
REFERENCE_FILTER = {"otolith_9d": "vqf_9d", "otolith_6d": "vqf_6d"}


@dataclass(frozen=True)
class Stage:
    """Knobs chosen together: ``grid`` maps a serde path to the values tried."""

    name: str
    grid: Mapping[str, tuple]
    filters: tuple = CV_FILTERS
    search: str = "product"  # or "coordinate"

    def __post_init__(self):
        if self.search not in ("product", "coordinate"):
            raise ValueError(f"stage {self.name}: search must be 'product' or 'coordinate', not {self.search!r}")
        if not self.grid or not set(self.filters) <= set(CV_FILTERS) or not self.filters:
            raise ValueError(f"stage {self.name}: needs knobs and filters among {CV_FILTERS}")


CV_STAGES: tuple = (
    Stage("tilt", {
        # gyro integration: "euler" takes a reading as the mean rate over the interval
        # ending at it (a real MEMS gyro's decimated output), "coning" as the rate then
        "integration": ("euler", "coning"),
        # the accelerometer's low-pass in the almost-inertial frame, s: how much linear
        # acceleration is averaged out against how much gyro drift gets through
        "tilt.average_time_constant_s": (3.0, 3.5, 4.0),
    }),
    Stage("gyro bias during motion", {
        # steady-state time constant of the estimate from the tilt corrections, s (None: off)
        "motion_bias.time_constant_s": (None, 10.0, 20.0, 40.0),
        # the gyro scale error that makes a fast turn's drift count as noise, not bias
        "motion_bias.scale_error": (0.0, 0.003, 0.01),
    }),
    Stage("yaw", {
        # the magnetometer's delay behind the gyro, s (BROAD's: 2.5 samples at 286 Hz by the
        # optical reference), and whether it is learned from there
        "mag_delay.initial_s": (0.0, 0.005, 0.00875, 0.0125),
        "mag_delay.learn": (False, True),
        "yaw.max_kept_innovation_rad": (0.0, 0.1, 0.2, 0.4),
        "yaw.time_constant_s": (10.0, 20.0, 40.0),
        "yaw.max_correction_rate_rad_s": (0.035, 0.07, 0.14),
        "yaw.field_time_constant_s": (15.0, 30.0, 60.0),
        "yaw.magnitude_tolerance": (0.05, 0.1, 0.2),
        "yaw.dip_tolerance_rad": (0.14, 0.28, 0.42),
        "yaw.max_rejection_s": (30.0, 60.0, 120.0),
        "mag_plausibility.max_spread_fraction": (0.03, 0.06, 0.12),
        # whether the gyro-bias estimate's vertical part (which tilt cannot see) is applied
        # while the magnetometer corrects the heading
        "motion_bias.vertical_while_yaw_corrects": (False, True),
        # whether a raw magnetometer the orientation-aided windows confirmed is kept against
        # a magnitude-only fit they do not show better
        "aided_mag_calibration.holds_confirmed_raw": (True, False),
    }, filters=("otolith_9d",), search="coordinate"),
)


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


def default_point(grid: Mapping[str, Sequence], defaults: Optional[Mapping] = None) -> dict:
    """The current defaults of the grid's knobs (dotted); a knob that is not a parameter, or
    whose values do not hold its default, is a ``ValueError``. ``defaults`` is a nested
    parameter dict (``otolith.default_params()`` when ``None``)."""
    if defaults is None:
        import otolith

        defaults = otolith.default_params()
    point = {}
    for name in grid:
        try:
            value = _lookup(defaults, name)
        except (KeyError, TypeError):
            raise ValueError(f"candidate grid: {name} is not a parameter") from None
        if not any(_same(value, v) for v in grid[name]):
            raise ValueError(f"candidate grid: {name} does not hold the current default {value!r}")
        point[name] = next(v for v in grid[name] if _same(value, v))
    return point


def candidates(grid: Mapping[str, Sequence], defaults: Optional[Mapping] = None) -> tuple[list, int]:
    """Every combination of the grid's values (dotted-name dicts) and the index of the
    current defaults (see :func:`default_point`)."""
    point = default_point(grid, defaults)
    names = list(grid)
    out = [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]
    default_index = next(i for i, c in enumerate(out) if all(_same(c[n], point[n]) for n in names))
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


def _joint_log_scores(matrices: Sequence[np.ndarray]) -> np.ndarray:
    """(C, T): per candidate and trial, the mean over filters of the log score; +inf where
    any filter's run failed."""
    logs = [_log_scores(m) for m in matrices]
    if not logs:
        raise ValueError("no score matrix")
    if any(m.shape != logs[0].shape for m in logs):
        raise ValueError("score matrices differ in shape")
    return sum(logs) / len(logs)


def _mean_criterion(per_trial: np.ndarray, trials: np.ndarray) -> np.ndarray:
    """Per candidate: the mean of a (C, T) per-trial criterion over the selected trials
    (boolean mask); +inf where any of them is not finite (a failed run)."""
    selected = per_trial[:, trials]
    failed = ~np.isfinite(selected)
    mean = np.where(failed, 0.0, selected).sum(axis=1) / max(selected.shape[1], 1)
    return np.where(failed.any(axis=1), np.inf, mean)


def _criterion(matrices: Sequence[np.ndarray], trials: np.ndarray) -> np.ndarray:
    """Per candidate: the mean over filters and the selected trials (boolean mask) of the
    log score; +inf where any of those runs failed."""
    return _mean_criterion(_joint_log_scores(matrices), trials)


def leave_one_out_of(per_trial: np.ndarray, default_index: int = 0) -> tuple[np.ndarray, int, np.ndarray]:
    """Leave-one-trial-out selection on a (C, T) per-trial criterion (lower is better; a
    non-finite entry is a failed run), the defaults (``default_index``) kept on a tie.

    Returns ``(held_out_pick, all_pick, criterion_all)``: for each trial t the candidate
    minimising the criterion's mean over the trials other than t, the candidate minimising
    it over all trials, and that all-trial mean per candidate.
    """
    per_trial = np.asarray(per_trial, dtype=float)
    n_trials = per_trial.shape[1]
    everything = np.ones(n_trials, dtype=bool)
    all_criterion = _mean_criterion(per_trial, everything)
    held_out = np.empty(n_trials, dtype=int)
    for t in range(n_trials):
        others = everything.copy()
        others[t] = False
        held_out[t] = _pick(_mean_criterion(per_trial, others), default_index)
    return held_out, _pick(all_criterion, default_index), all_criterion


def leave_one_out(matrices: Sequence[np.ndarray], default_index: int = 0) -> tuple[np.ndarray, int, np.ndarray]:
    """Selection on (C, T) score matrices (one per filter, same candidates and trials): the
    criterion is the mean log score over filters and trials (``leave_one_out_of``)."""
    return leave_one_out_of(_joint_log_scores(matrices), default_index)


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


class Runs:
    """Every (filter, parameters) pair run once on every trial, kept: ``scores(filter,
    params)`` is the (T,) score array, NaN where a run failed.

    ``knobs[filter]`` are the knobs that change that filter (those of the stages chosen on
    it); the others are left out of its runs, which the stages then share.
    """

    def __init__(self, data_dir, trials: Sequence[str], stages: Sequence[Stage] = CV_STAGES,
                 progress: Union[bool, TextIO] = True, workers: Optional[int] = None, start_offset: int = 0):
        self.trials = list(trials)
        self.stream = sys.stderr if progress is True else (progress or None)
        self.workers = workers or _workers()
        index = broad.load_index(data_dir)
        self.loaded = [broad.load_trial(broad.trial_path(data_dir, name), groups=index.trials[name].groups)
                       .without_start(start_offset) for name in self.trials]
        self.knobs = {f: [k for s in stages if f in s.filters for k in s.grid] for f in CV_FILTERS}
        self.done: dict = {}

    def key(self, f: str, params: Mapping[str, object]) -> str:
        return json.dumps({k: params[k] for k in self.knobs[f] if k in params}, sort_keys=True)

    def ensure(self, pairs: Iterable[tuple]) -> None:
        """Runs the (filter, params) pairs not run yet, two runs at a time."""
        import otolith

        todo = {}
        for f, params in pairs:
            key = self.key(f, params)
            if (f, key) not in self.done and (f, key) not in todo:
                todo[(f, key)] = nested_params(json.loads(key))
        if not todo:
            return
        jobs = [(f, key, t) for (f, key) in todo for t in range(len(self.loaded))]
        out = {pair: np.full(len(self.loaded), np.nan) for pair in todo}

        def run(job):
            f, key, t = job
            trial = self.loaded[t]
            mag = trial.mag if f.endswith("_9d") else None
            try:
                quat = otolith.track(trial.gyro, trial.accel, mag, rate_hz=trial.rate_hz, params=todo[(f, key)],
                                     diagnostics=False)["quaternions"]
                errors = broad_errors(np.asarray(quat, dtype=float), trial.quat_ref, trial.movement)
            except Exception as exc:  # a candidate that breaks the tracker scores NaN, reported
                if self.stream is not None:
                    self.stream.write(f"cv: {f} {key} on {self.trials[t]} FAILED: {type(exc).__name__}: {exc}\n")
                return job, math.nan
            return job, errors.total_deg if f.endswith("_9d") else errors.inclination_deg

        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            for (f, key, t), score in pool.map(run, jobs):
                out[(f, key)][t] = score
        self.done.update(out)
        if self.stream is not None:
            self.stream.write(f"cv: {len(self.done)} parameter sets run on {len(self.loaded)} trials\n")
            self.stream.flush()

    def scores(self, f: str, params: Mapping[str, object]) -> np.ndarray:
        self.ensure([(f, params)])
        return self.done[(f, self.key(f, params))]


def select(stages: Sequence[Stage], runs: Runs, trials: np.ndarray, defaults: Mapping[str, object]) -> dict:
    """The parameters (dotted) the stages choose on the trials of the boolean mask
    ``trials``, starting from ``defaults`` (every stage knob's current default)."""
    chosen = dict(defaults)
    for stage in stages:
        if stage.search == "product":
            options, default_index = candidates(stage.grid, nested_params(defaults))
            groups = [(list(stage.grid), options, default_index)]
        else:  # one pass of coordinate descent, knob by knob
            groups = [([name], [{name: v} for v in values], next(i for i, v in enumerate(values)
                                                               if _same(v, defaults[name])))
                      for name, values in stage.grid.items()]
        for _, options, default_index in groups:
            trial_sets = [{**chosen, **option} for option in options]
            runs.ensure((f, p) for f in stage.filters for p in trial_sets)
            matrices = [np.array([runs.scores(f, p) for p in trial_sets]) for f in stage.filters]
            chosen = trial_sets[_pick(_criterion(matrices, trials), default_index)]
    return chosen


def cross_validate(
    data_dir,
    trials: Sequence[str],
    reference_scores: Mapping[str, Mapping[str, Optional[float]]],
    filters: Iterable[str] = CV_FILTERS,
    stages: Optional[Sequence[Stage]] = None,
    progress: Union[bool, TextIO] = True,
    workers: Optional[int] = None,
    runs: Optional[Runs] = None,
    start_offset: int = 0,
) -> dict:
    """The cross-validation result (JSON-ready); see the module docstring.

    ``reference_scores`` is ``{peer: {trial: score}}`` (``vqf_9d``, ``vqf_6d``) for the
    ratios; ``stages`` defaults to :data:`CV_STAGES`, keeping those chosen on ``filters``
    (and only those filters in them); ``runs`` (a :class:`Runs`) reuses runs already made;
    ``start_offset`` drops each trial's first samples (:meth:`otolith.broad.Trial.without_start`;
    the reference scores must then be of the same samples).
    Layout::

        {"stages": [{"name", "filters", "search", "grid"}],
         "defaults": {knob: default}, "selected": {knob: value},   # the all-trial pick
         "changed_from_defaults": {knob: [default, selected]}, "defaults_are_selected": bool,
         "changed_from_defaults_params": {knob: selected},
         "criterion": "...", "parameter_sets_run": n,
         "runs": [{"filter", "params": {knob: value, differing from the defaults}, "scores": {trial: score}}],
         "trials": {trial: {"params": {knob: value chosen without it, differing from the defaults},
                            filter: {"score_deg", "ratio_to_vqf", "in_sample_score_deg",
                                     "in_sample_ratio_to_vqf"}}},
         "filters": {filter: {"cross_validated": summary, "in_sample": summary,
                              "defaults": summary}}}

    ``in_sample`` scores every trial with the all-trial pick, ``defaults`` with the
    current defaults; each summary is :func:`summarise_ratios`'s.
    """
    filters = [f for f in filters if f in CV_FILTERS]
    if not filters:
        raise ValueError("cross-validation needs otolith_9d and/or otolith_6d")
    stages = [Stage(s.name, s.grid, tuple(f for f in s.filters if f in filters), s.search)
              for s in (CV_STAGES if stages is None else stages) if set(s.filters) & set(filters)]
    trials = list(trials)
    if len(trials) < 2:
        raise ValueError("cross-validation needs at least 2 trials")
    defaults = {}
    for stage in stages:
        defaults.update(default_point(stage.grid))
    if runs is None:
        runs = Runs(data_dir, trials, stages, progress=progress, workers=workers, start_offset=start_offset)
    everything = np.ones(len(trials), dtype=bool)
    picked = select(stages, runs, everything, defaults)
    held_out = []
    for k in range(len(trials)):
        others = everything.copy()
        others[k] = False
        held_out.append(select(stages, runs, others, defaults))

    def finite(x):
        return float(x) if x is not None and math.isfinite(x) else None

    def changes(params):
        return {n: v for n, v in params.items() if not _same(v, defaults[n])}

    per_trial: dict = {t: {"params": changes(held_out[k])} for k, t in enumerate(trials)}
    summaries: dict = {}
    for f in filters:
        reference = reference_scores.get(REFERENCE_FILTER[f], {})
        columns = {
            "cross_validated": {t: finite(runs.scores(f, held_out[k])[k]) for k, t in enumerate(trials)},
            "in_sample": {t: finite(runs.scores(f, picked)[k]) for k, t in enumerate(trials)},
            "defaults": {t: finite(runs.scores(f, defaults)[k]) for k, t in enumerate(trials)},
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
        "stages": [{"name": s.name, "filters": list(s.filters), "search": s.search,
                    "grid": {n: list(v) for n, v in s.grid.items()}} for s in stages],
        "defaults": defaults,
        "selected": picked,
        "changed_from_defaults": {n: [defaults[n], v] for n, v in changes(picked).items()},
        "changed_from_defaults_params": changes(picked),
        "defaults_are_selected": not changes(picked),
        "criterion": "mean over filters and trials of log(score): log geometric-mean score, "
                     "ranked as the geometric-mean ratio to VQF",
        "parameter_sets_run": len(runs.done),
        "runs": [{"filter": f, "params": changes({**defaults, **json.loads(key)}),
                  "scores": {t: finite(v) for t, v in zip(trials, values)}}
                 for (f, key), values in runs.done.items()],
        "trials": per_trial,
        "filters": summaries,
    }


def format_cv_table(cv: dict) -> str:
    """In-sample (all-trial pick), defaults and cross-validated figures per filter, beside VQF."""
    lines = ["cross-validation (leave one trial out; " + cv["criterion"] + ")"]
    for stage in cv["stages"]:
        lines.append(f"  stage {stage['name']} ({stage['search']}, chosen on {', '.join(stage['filters'])}): "
                     + ", ".join(f"{k} in {list(v)}" for k, v in stage["grid"].items()))
    changed = cv["changed_from_defaults"]
    lines.append("all-trial pick: " + ("the defaults" if not changed else
                                       ", ".join(f"{k}={v[1]} (default {v[0]})" for k, v in changed.items())
                                       + "; change the defaults only if the cross-validated figures improve"))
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
    held = [json.dumps(v["params"], sort_keys=True) for v in cv["trials"].values()]
    picked = json.dumps(cv["changed_from_defaults_params"], sort_keys=True)
    lines.append(f"held-out picks: {len(set(held))} distinct parameter set(s); "
                 f"{sum(h == picked for h in held)}/{len(held)} folds pick the all-trial pick; "
                 f"{cv['parameter_sets_run']} parameter sets run")
    return "\n".join(lines) + "\n"


def ratio_ranges_over_offsets(result: dict, filter_name: str) -> Optional[dict]:
    """Per trial, the smallest and largest cross-validated ratio to VQF of ``filter_name``
    over the start offsets of ``result["start_offsets"]`` (``otolith bench broad --cv
    --start-offsets``): ``{trial: (low, high)}``, a trial without a ratio at some offset left
    out; None without a cross-validation at the offsets."""
    by_offset = result.get("start_offsets", {}).get("cross_validated")
    if not by_offset or not all(filter_name in s for s in by_offset.values()):
        return None
    ranges = {}
    for trial in result["trials"]:
        ratios = [s[filter_name]["ratio_to_vqf"].get(trial) for s in by_offset.values()]
        if all(r is not None for r in ratios):
            ranges[trial] = (min(ratios), max(ratios))
    return ranges


def write_ratio_plot(result: dict, png_path, overwrite: bool = False) -> Path:
    """Per-trial ratio to VQF (log scale) of the otolith filters: in-sample and, with a
    cross-validation in ``result["cv"]``, cross-validated; with the cross-validation at
    several start offsets (:func:`ratio_ranges_over_offsets`), its range over them as a bar.
    Agg, no display."""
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
        ranges = ratio_ranges_over_offsets(result, f)
        if ranges:
            # One run per trial is one draw: the bar is what the start's timing alone moves.
            offsets = ", ".join(result["start_offsets"]["cross_validated"])
            shown = [i for i, t in enumerate(trials) if t in ranges]
            axes.vlines(x[shown], [ranges[trials[i]][0] for i in shown], [ranges[trials[i]][1] for i in shown],
                        color="tab:orange", alpha=0.45, linewidth=5,
                        label=f"cross-validated, range over start offsets k = {offsets}")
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
        low, high = axes.get_ylim()
        axes.set_ylim(low, high * (high / low) ** 0.4)  # room above the points for the legend's row
        axes.legend(fontsize="small", ncol=3, loc="upper center")
    figure.tight_layout()
    return atomic_write(png_path, lambda handle: figure.savefig(handle, format="png"), overwrite=overwrite, binary=True)
