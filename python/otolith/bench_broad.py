"""The BROAD benchmark: otolith and peer filters on the BROAD trials.

For every trial and filter the whole trial is run as one batch, timed, and
scored with the BROAD metric (:func:`otolith.metrics.broad_errors`): RMSE in
degrees of the total, heading and inclination error over the ``movement``
samples. A group's value is the mean over its trials that were run. The score
of a 9D filter (one that uses the magnetometer) is its total error, of a 6D
filter its inclination error.

Result layout (``json``-ready; missing values are ``None``)::

    {
      "trials": {trial: {filter: {"total_deg", "heading_deg", "inclination_deg",
                                  "score_deg", "ratio_to_vqf", "heading_wander_deg",
                                  "us_per_sample", "n_samples_scored", "n_estimate_nan"}}},
      "filters": {filter: {"mean_score_deg", "mean_reference_deg", "geomean_ratio_to_vqf",
                           "worst_ratio_to_vqf", "worst_trial", "n_trials"}},
      "groups": {group: {filter: {"total_deg", "heading_deg", "inclination_deg",
                                  "score_deg", "n_trials"}}},
      "heading_drift": {"trials": {trial: {"otolith_9d", "otolith_6d", "ratio_9d_to_6d"}},
                        "n_trials", "n_trials_9d_worse", "trials_9d_worse": [trial, ...]},
      "speed_us_per_sample": {filter: float},
      "speed_ratio_to_vqf": {filter: float or null},  # VQF's µs/sample (9D or 6D) / the filter's
      "missing_trials": [trial, ...],          # listed in trials.json, no data file
      "peers_not_installed": [filter, ...],    # requested, package not importable
      "filters_unavailable": {filter: reason}, # requested but not run (incl. the above)
      "failures": [{"trial", "filter", "error"}],  # filter None: the file could not be read
      "empty_groups": [group, ...],            # no trial of the group was run
      "meta": {...}
    }

The otolith filters are run through ``otolith_runner(gyro, accel, mag_or_None,
rate_hz) -> (N, 4)`` (w first, ``world_from_sensor``, ENU); ``otolith_9d``
gets the magnetometer, ``otolith_6d`` gets ``None``.

``ratio_to_vqf`` is a trial's score over VQF's score of the same dimension on the same
trial (``vqf_9d`` for 9D filters, ``vqf_6d`` for 6D; ``None`` when VQF was not run);
per filter, ``geomean_ratio_to_vqf`` and ``worst_ratio_to_vqf`` summarise it over the
trials. Scores with default parameters are in-sample: the defaults were chosen on these
trials. :mod:`otolith.broad_cv` adds the cross-validated figures (``--cv``).

``--start-offsets`` (:func:`add_start_offsets`) runs every filter again with the first k
samples of each trial dropped (the reference and ``movement`` with them): samples that
should not matter. A filter whose decisions depend on when things happen (a calibration fed
at fixed intervals from the start, a fit published when it passes a gate) moves much more
than one that does not; its in-sample and cross-validated figures are then partly one draw.

``heading_wander_deg`` is the heading drift of :mod:`otolith.heading_drift` (the heading
error minus its median over 5–15 s, RMS over the movement samples after 5 s), which removes
any constant heading offset, so a 6D filter has one too; ``heading_drift`` compares
otolith's 9D and 6D on it per trial: the magnetometer must never make heading drift worse
than the gyro alone over the same session (issue 8). A trial counts as worse when its 9D
wander exceeds its 6D wander.
"""

from __future__ import annotations

import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import Callable, Iterable, Optional, TextIO, Union

import numpy as np

from . import broad, peers
from .broad_cv import summarise_ratios
from .heading_drift import heading_wander_deg
from .metrics import broad_errors
from .recording import atomic_write

__all__ = [
    "FILTER_KEYS",
    "known_filters",
    "OTOLITH_FILTERS",
    "run_broad_bench",
    "format_tables",
    "write_bar_plot",
    "write_json",
    "default_otolith_runner",
    "is_9d",
    "reference_filter",
    "add_cross_validation",
    "heading_drift_summary",
]

OTOLITH_FILTERS = ("otolith_9d", "otolith_6d")
FILTER_KEYS = (*OTOLITH_FILTERS, *peers.PEERS)  # the filters known at import time


def known_filters() -> tuple:
    """Keys accepted by :func:`run_broad_bench`: the otolith filters and every registered peer."""
    return (*OTOLITH_FILTERS, *peers.PEERS)
_METRICS = ("total_deg", "heading_deg", "inclination_deg")

Runner = Callable[[np.ndarray, np.ndarray, Optional[np.ndarray], float], np.ndarray]


def _runner(key: str, otolith_runner: Optional[Runner]) -> tuple:
    """Filter ``key``'s runner (``otolith_runner`` for otolith's) and whether it is given the
    magnetometer."""
    return (otolith_runner if key in OTOLITH_FILTERS else peers.PEERS[key].run), is_9d(key)


def is_9d(key: str) -> bool:
    """Whether filter ``key`` uses the magnetometer (scored by total error) or not (by inclination)."""
    if key in peers.PEERS:
        return peers.PEERS[key].uses_mag
    return key.endswith("_9d")


def speed_ratio_to_vqf(speed: dict, key: str) -> Optional[float]:
    """How many times faster filter ``key`` ran than VQF with the same sensors (9D or 6D), from
    ``speed_us_per_sample`` (every filter ran on the same trials, one after the other);
    ``None`` without VQF's figure."""
    vqf = speed.get("vqf_9d" if is_9d(key) else "vqf_6d")
    value = speed.get(key)
    return vqf / value if vqf and value else None


def _score(key: str, values: dict) -> Optional[float]:
    return values["total_deg"] if is_9d(key) else values["inclination_deg"]


def default_otolith_runner(params=None) -> Runner:
    """A runner calling ``otolith.track`` (needs the built binding); ``params`` go to every call."""
    import otolith

    track = otolith.track

    def run(gyro, accel, mag, rate_hz):
        # Only the orientations are scored: no per-sample diagnostics arrays (nor prediction).
        return np.asarray(track(gyro, accel, mag, rate_hz=rate_hz, params=params, diagnostics=False)["quaternions"],
                          dtype=float)

    return run


# --------------------------------------------------------------------------- progress


class _Progress:
    def __init__(self, progress: Union[bool, TextIO, None]):
        if progress is True:
            self.stream = sys.stderr
        elif progress:
            self.stream = progress
        else:
            self.stream = None
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.width = 100
        self._open_line = False

    def note(self, text: str) -> None:
        if self.stream is None:
            return
        self._end_line()
        self.stream.write(text + "\n")
        self.stream.flush()

    def status(self, text: str) -> None:
        """A transient line: redrawn in place on a terminal, skipped otherwise."""
        if self.stream is None or not self.tty:
            return
        self.stream.write("\r" + text[: self.width].ljust(self.width))
        self.stream.flush()
        self._open_line = True

    def result(self, text: str) -> None:
        """A per-filter result: on a terminal redrawn in place, else one line each."""
        if self.stream is None:
            return
        if self.tty:
            self.status(text)
        else:
            self.note(text)

    def summary(self, text: str) -> None:
        """A per-trial summary: kept on a terminal (where the per-filter lines are transient)."""
        if self.stream is not None and self.tty:
            self.stream.write("\r" + text.ljust(self.width) + "\n")  # replaces the transient line
            self.stream.flush()
            self._open_line = False

    def _end_line(self) -> None:
        if self._open_line:
            self.stream.write("\n")
            self._open_line = False

    def close(self) -> None:
        if self.stream is not None:
            self._end_line()
            self.stream.flush()


def _fmt(value: Optional[float], digits: int = 2) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _finite_or_none(value: float) -> Optional[float]:
    return float(value) if value is not None and math.isfinite(value) else None


# --------------------------------------------------------------------------- the run


def _package_versions() -> dict:
    versions = {"numpy": np.__version__, "python": platform.python_version()}
    try:
        from importlib.metadata import PackageNotFoundError, version
    except ImportError:  # pragma: no cover
        return versions
    for name in ("vqf", "imufusion", "ahrs", "scipy", "otolith"):
        try:
            versions[name] = version(name)
        except PackageNotFoundError:
            pass
    return versions


def run_broad_bench(
    data_dir,
    filters: Iterable[str],
    trials: Optional[Iterable[str]] = None,
    progress: Union[bool, TextIO] = True,
    otolith_runner: Optional[Runner] = None,
    speed_repeats: int = 1,
) -> dict:
    """Run ``filters`` on the BROAD trials found in ``data_dir``; see the module docstring.

    ``speed_repeats`` (≥ 1): each filter runs this many times on each trial, one right after
    the other, and its time there is the fastest run (the first run is the one scored), so
    that on a busy machine a preemption does not count as the filter's cost.

    ``trials`` restricts the run to these names (of ``trials.json``); a name
    not in ``trials.json`` is a ``ValueError``. Listed trials without a data
    file are reported in ``missing_trials`` and skipped. ``progress`` is
    ``True`` (stderr), ``False`` or a text stream.

    A filter that raises on a trial is recorded in ``failures`` (that trial
    gets no value for it) and the run goes on; callers should treat a
    non-empty ``failures`` as an error.
    """
    if not (isinstance(speed_repeats, int) and speed_repeats >= 1):
        raise ValueError(f"speed_repeats must be an integer >= 1, got {speed_repeats!r}")
    data_dir = Path(data_dir)
    filters = list(dict.fromkeys(filters))  # unique, in the order given
    known = known_filters()
    unknown = [f for f in filters if f not in known]
    if unknown:
        raise ValueError(f"unknown filter(s) {', '.join(unknown)} (known: {', '.join(known)})")
    if not filters:
        raise ValueError("no filter to run")

    index = broad.load_index(data_dir)
    available, missing = broad.list_trials(data_dir)
    if trials is not None:
        wanted = list(dict.fromkeys(trials))
        not_listed = [t for t in wanted if t not in index.trials]
        if not_listed:
            raise ValueError(f"trial(s) not in {index.path}: {', '.join(not_listed)}")
        selected = [t for t in wanted if t in available]
        missing = [t for t in wanted if t in missing]
    else:
        selected = available

    out = _Progress(progress)

    peer_state = peers.status()
    not_installed = [f for f in filters if f in peers.PEERS and peer_state[f] != "installed"]
    unavailable = {f: f"not installed (needs the Python package '{peers.PEERS[f].module}')" for f in not_installed}
    runners: dict[str, tuple[Runner, bool]] = {}
    wants_otolith = [f for f in filters if f in OTOLITH_FILTERS]
    if wants_otolith and otolith_runner is None:
        try:
            otolith_runner = default_otolith_runner()
        except (ImportError, AttributeError) as exc:
            for f in wants_otolith:
                unavailable[f] = f"otolith binding not available ({exc})"
    for f in filters:
        if f in unavailable:
            continue
        runners[f] = _runner(f, otolith_runner)

    if missing:
        out.note(f"BROAD: {len(missing)} trial(s) listed in trials.json have no data file in {data_dir}: "
                 + ", ".join(missing))
    for f, reason in unavailable.items():
        out.note(f"filter {f}: {reason}; skipped")
    if not selected:
        out.note(f"BROAD: no trial to run in {data_dir}")

    trial_results: dict[str, dict] = {}
    failures: list[dict] = []
    seconds = {f: 0.0 for f in runners}
    samples = {f: 0 for f in runners}
    trial_groups: dict[str, tuple[str, ...]] = {}

    for number, name in enumerate(selected, start=1):
        prefix = f"[{number}/{len(selected)}] {name}:"
        out.status(f"{prefix} loading")
        try:
            trial = broad.load_trial(broad.trial_path(data_dir, name), groups=index.trials[name].groups,
                                     description=index.trials[name].description)
        except (OSError, ValueError) as exc:  # a damaged file: reported, the other trials go on
            failures.append({"trial": name, "filter": None, "error": f"{type(exc).__name__}: {exc}"})
            out.note(f"{prefix} cannot be read: {exc}")
            continue
        trial_groups[name] = trial.groups
        entry: dict[str, dict] = {}
        for f, (runner, uses_mag) in runners.items():
            out.status(f"{prefix} {f} ...")
            try:
                mag = trial.mag if uses_mag else None
                start = time.perf_counter()
                quat = runner(trial.gyro, trial.accel, mag, trial.rate_hz)
                elapsed = time.perf_counter() - start
                for _ in range(speed_repeats - 1):
                    start = time.perf_counter()
                    runner(trial.gyro, trial.accel, mag, trial.rate_hz)
                    elapsed = min(elapsed, time.perf_counter() - start)
                quat = np.asarray(quat, dtype=float)
                if quat.shape != (trial.n_samples, 4):
                    raise ValueError(f"returned shape {quat.shape}, expected ({trial.n_samples}, 4)")
                errors = broad_errors(quat, trial.quat_ref, trial.movement)
            except Exception as exc:  # recorded and reported; the run goes on
                failures.append({"trial": name, "filter": f, "error": f"{type(exc).__name__}: {exc}"})
                out.note(f"{prefix} {f} FAILED: {type(exc).__name__}: {exc}")
                continue
            seconds[f] += elapsed
            samples[f] += trial.n_samples
            values = {k: _finite_or_none(v) for k, v in errors.as_dict().items()}
            values["score_deg"] = _score(f, values)
            values["heading_wander_deg"] = heading_wander_deg(quat, trial.quat_ref, trial.rate_hz, trial.movement)
            values["us_per_sample"] = 1e6 * elapsed / trial.n_samples
            values["n_samples_scored"] = errors.n_used
            values["n_estimate_nan"] = errors.n_est_nan
            entry[f] = values
            out.result(f"{prefix} {f} score {_fmt(values['score_deg'])}° "
                       f"(total {_fmt(values['total_deg'])}°, inclination {_fmt(values['inclination_deg'])}°, "
                       f"{values['us_per_sample']:.2f} µs/sample)")
        trial_results[name] = entry
        out.summary(f"{prefix} " + ", ".join(f"{f} {_fmt(v['score_deg'])}°" for f, v in entry.items()))
    out.close()

    groups: dict[str, dict] = {}
    empty_groups: list[str] = []
    for group in index.group_names():
        members = [t for t in trial_results if group in trial_groups[t]]
        if not members:
            empty_groups.append(group)
            continue
        per_filter = {}
        for f in runners:
            rows = [trial_results[t][f] for t in members if f in trial_results[t]]
            values: dict = {}
            for metric in (*_METRICS, "score_deg"):
                finite = [r[metric] for r in rows if r[metric] is not None]
                values[metric] = float(np.mean(finite)) if finite and len(finite) == len(rows) else None
            values["n_trials"] = len(rows)
            per_filter[f] = values
        groups[group] = per_filter

    speed = {f: (1e6 * seconds[f] / samples[f] if samples[f] else None) for f in runners}
    return {
        "trials": trial_results,
        "filters": _add_ratios(trial_results, runners),
        "groups": groups,
        "heading_drift": heading_drift_summary(trial_results),
        "speed_us_per_sample": speed,
        "speed_ratio_to_vqf": {f: speed_ratio_to_vqf(speed, f) for f in speed},
        "missing_trials": list(missing),
        "peers_not_installed": not_installed,
        "filters_unavailable": unavailable,
        "failures": failures,
        "empty_groups": empty_groups,
        "meta": {
            "data_dir": str(data_dir),
            "filters": filters,
            "speed_repeats": speed_repeats,
            "trials_run": list(trial_results),
            "group_levels": {g.name: g.level for g in index.groups},
            "versions": _package_versions(),
            "platform": platform.platform(),
        },
    }


def heading_drift_summary(trial_results: dict, nine: str = "otolith_9d", six: str = "otolith_6d") -> dict:
    """Per trial, the heading wander of ``nine`` and ``six`` and their ratio; the trials where
    the 9D filter drifts more (see the module docstring)."""
    rows = {}
    for t, entry in trial_results.items():
        w9 = entry.get(nine, {}).get("heading_wander_deg")
        w6 = entry.get(six, {}).get("heading_wander_deg")
        if w9 is None or w6 is None:
            continue
        rows[t] = {nine: w9, six: w6, "ratio_9d_to_6d": w9 / w6 if w6 > 0 else None}
    worse = [t for t, row in rows.items() if row[nine] > row[six]]
    return {"trials": rows, "n_trials": len(rows), "n_trials_9d_worse": len(worse), "trials_9d_worse": worse}


def reference_filter(key: str) -> str:
    """The VQF filter a filter's ratio is taken to: the one of the same dimension."""
    return "vqf_9d" if is_9d(key) else "vqf_6d"


def _add_ratios(trial_results: dict, filters) -> dict:
    """Sets ``ratio_to_vqf`` on every trial's entries; returns the per-filter summaries."""
    summaries = {}
    for f in filters:
        scores = {t: entry[f]["score_deg"] for t, entry in trial_results.items() if f in entry}
        reference = {t: entry.get(reference_filter(f), {}).get("score_deg") for t, entry in trial_results.items()}
        summary = summarise_ratios(scores, reference)
        for t, ratio in summary.pop("ratio_to_vqf").items():
            trial_results[t][f]["ratio_to_vqf"] = ratio
        summaries[f] = summary
    return summaries


# --------------------------------------------------------------------------- reports


def _group_order(result: dict) -> list[str]:
    return list(result["groups"])  # trials.json order: all_trials, undisturbed, its subgroups, disturbed, ...


def format_tables(result: dict) -> str:
    """Plain-text tables: one per group (rows = filters), then speed and what was not run."""
    levels = result.get("meta", {}).get("group_levels", {})
    lines: list[str] = []
    for group in _group_order(result):
        per_filter = result["groups"][group]
        if not per_filter:
            continue
        n_trials = max(v["n_trials"] for v in per_filter.values())
        indent = "  " * int(levels.get(group, 0))
        lines.append(f"{indent}{group} ({n_trials} trial{'s' if n_trials != 1 else ''})")
        width = max(len("filter"), *(len(f) for f in per_filter))
        header = f"{'filter':<{width}}  {'dims':>4}  {'total°':>8}  {'heading°':>8}  {'inclin.°':>8}  {'score°':>8}"
        lines.append(indent + header)
        lines.append(indent + "-" * len(header))
        for f, v in per_filter.items():
            lines.append(indent + f"{f:<{width}}  {'9D' if is_9d(f) else '6D':>4}  {_fmt(v['total_deg']):>8}  "
                         f"{_fmt(v['heading_deg']):>8}  {_fmt(v['inclination_deg']):>8}  {_fmt(v['score_deg']):>8}")
        lines.append("")
    lines.append("score: 9D filters by total error, 6D filters by inclination error (RMSE, degrees, mean over trials)")
    lines.append("")
    summaries = result.get("filters", {})
    if any(s["geomean_ratio_to_vqf"] is not None for s in summaries.values()):
        width = max(len("filter"), *(len(f) for f in summaries))
        header = f"{'filter':<{width}}  {'score°':>7}  {'VQF°':>6}  {'geomean ratio':>13}  {'worst ratio':>11}  worst trial"
        lines.append("ratio to VQF of the same dimension, per trial (defaults, in-sample)")
        lines.append(header)
        lines.append("-" * len(header))
        for f, s in summaries.items():
            lines.append(f"{f:<{width}}  {_fmt(s['mean_score_deg']):>7}  {_fmt(s['mean_reference_deg']):>6}  "
                         f"{_fmt(s['geomean_ratio_to_vqf'], 3):>13}  {_fmt(s['worst_ratio_to_vqf'], 3):>11}  "
                         f"{s['worst_trial'] or '-'}")
        lines.append("")
    drift = result.get("heading_drift", {})
    if drift.get("n_trials"):
        lines.append("heading drift (wander: heading error minus its 5–15 s median, RMS °), otolith 9D vs 6D")
        lines.append(f"{'trial':<48}  {'9D°':>6}  {'6D°':>6}  {'9D/6D':>6}")
        for t, row in drift["trials"].items():
            lines.append(f"{t:<48}  {_fmt(row['otolith_9d']):>6}  {_fmt(row['otolith_6d']):>6}  "
                         f"{_fmt(row['ratio_9d_to_6d'], 3):>6}")
        lines.append(f"9D drifts more than 6D on {drift['n_trials_9d_worse']} of {drift['n_trials']} trials"
                     + (": " + ", ".join(drift["trials_9d_worse"]) if drift["trials_9d_worse"] else ""))
        lines.append("")
    if result.get("cv"):
        from .broad_cv import format_cv_table

        lines.append(format_cv_table(result["cv"]))
    speed = result.get("speed_us_per_sample", {})
    if speed:
        width = max(len("filter"), *(len(f) for f in speed))
        repeats = result.get("meta", {}).get("speed_repeats", 1)
        fastest = f", the fastest of {repeats} runs per trial" if repeats > 1 else ""
        lines.append(f"{'filter':<{width}}  µs/sample (wall clock of the whole batch / samples{fastest})  × VQF "
                     "(VQF's µs/sample on the same trials / this one's)")
        for f, value in speed.items():
            lines.append(f"{f:<{width}}  {_fmt(value, 2):>9}  {_fmt(speed_ratio_to_vqf(speed, f), 2):>5}")
        lines.append("")
    if result.get("missing_trials"):
        lines.append(f"missing trials ({len(result['missing_trials'])}): " + ", ".join(result["missing_trials"]))
    for f, reason in result.get("filters_unavailable", {}).items():
        lines.append(f"not run: {f}: {reason}")
    for failure in result.get("failures", []):
        if failure["filter"] is None:
            lines.append(f"FAILED: reading {failure['trial']}: {failure['error']}")
        else:
            lines.append(f"FAILED: {failure['filter']} on {failure['trial']}: {failure['error']}")
    if result.get("empty_groups"):
        lines.append("groups without any trial run: " + ", ".join(result["empty_groups"]))
    return "\n".join(lines).rstrip() + "\n"


def add_start_offsets(result: dict, offsets: Iterable[int], progress: Union[bool, TextIO] = True,
                      otolith_runner: Optional[Runner] = None) -> dict:
    """Adds ``result["start_offsets"]``: every filter of ``result`` run again on each of its
    trials with the first k samples dropped (the reference and ``movement`` with them), for
    k in ``offsets`` (0: the bench's own run, not repeated). Layout::

        {"offsets": [k, ...],
         "scores": {filter: {trial: {str(k): score_deg or None}}},
         "summary": {filter: {"mean_spread_deg", "max_spread_deg", "max_spread_trial",
                              "mean_score_deg": {str(k): mean over the trials}}},
         "cross_validated": {str(k): {filter: cross-validated summary}}}   # with result["cv"]

    A trial's spread is its largest score minus its smallest over the offsets. With
    ``result["cv"]`` (:func:`add_cross_validation`) the cross-validation is run again at each
    offset, on the same samples as VQF's scores of that offset."""
    offsets = list(dict.fromkeys(int(k) for k in offsets))
    if not offsets or min(offsets) < 0:
        raise ValueError(f"start offsets must be integers >= 0, got {offsets}")
    filters = list(result["speed_us_per_sample"])
    if any(f in OTOLITH_FILTERS for f in filters) and otolith_runner is None:
        otolith_runner = default_otolith_runner()
    runners = {f: _runner(f, otolith_runner) for f in filters}
    data_dir = Path(result["meta"]["data_dir"])
    index = broad.load_index(data_dir)
    out = _Progress(progress)
    scores: dict = {f: {} for f in filters}
    lengths = {}
    for number, name in enumerate(result["trials"], start=1):
        out.status(f"[{number}/{len(result['trials'])}] {name}: start offsets")
        trial = broad.load_trial(broad.trial_path(data_dir, name), groups=index.trials[name].groups)
        lengths[name] = trial.n_samples
        for f, (runner, uses_mag) in runners.items():
            row = {}
            for k in offsets:
                if k == 0:
                    row["0"] = result["trials"][name].get(f, {}).get("score_deg")
                    continue
                if k >= trial.n_samples:
                    row[str(k)] = None
                    continue
                try:
                    later = trial.without_start(k)
                    quat = np.asarray(runner(later.gyro, later.accel, later.mag if uses_mag else None,
                                             later.rate_hz), dtype=float)
                    errors = broad_errors(quat, later.quat_ref, later.movement)
                    row[str(k)] = _score(f, {n: _finite_or_none(v) for n, v in errors.as_dict().items()})
                except Exception as exc:  # recorded like the bench's failures; the run goes on
                    result.setdefault("failures", []).append(
                        {"trial": name, "filter": f, "error": f"start offset {k}: {type(exc).__name__}: {exc}"})
                    row[str(k)] = None
            scores[f][name] = row
    out.close()
    summary = {}
    for f in filters:
        spreads = {t: max(v) - min(v) for t, row in scores[f].items()
                   if len(v := [x for x in row.values() if x is not None]) == len(offsets)}
        worst = max(spreads, key=spreads.get) if spreads else None
        summary[f] = {
            "mean_spread_deg": float(np.mean(list(spreads.values()))) if spreads else None,
            "max_spread_deg": spreads[worst] if worst else None,
            "max_spread_trial": worst,
            "mean_score_deg": {str(k): (float(np.mean(v)) if (v := [row[str(k)] for row in scores[f].values()
                                                                  if row[str(k)] is not None]) else None)
                               for k in offsets},
        }
    result["start_offsets"] = {"offsets": offsets, "scores": scores, "summary": summary}
    if "cv" in result:
        # The cross-validation again at every offset, VQF's scores of the same samples.
        from .broad_cv import cross_validate

        cv_filters = [f for f in OTOLITH_FILTERS if f in result["cv"]["filters"]]
        shortest = min(lengths.values())
        by_offset = {}
        for k in offsets:
            if k == 0:
                by_offset["0"] = {f: result["cv"]["filters"][f]["cross_validated"] for f in cv_filters}
                continue
            if k >= shortest:  # a trial with no samples left: no cross-validation at this offset
                continue
            reference = {peer: {t: row[str(k)] for t, row in scores.get(peer, {}).items()}
                         for peer in ("vqf_9d", "vqf_6d")}
            out.status(f"cross-validation, first {k} samples dropped")
            cv = cross_validate(data_dir, list(result["trials"]), reference, filters=cv_filters, progress=False,
                                start_offset=k)
            by_offset[str(k)] = {f: cv["filters"][f]["cross_validated"] for f in cv_filters}
        out.close()
        result["start_offsets"]["cross_validated"] = by_offset
    return result


def format_start_offsets(result: dict) -> str:
    """The start-offset table of :func:`add_start_offsets`: per trial each filter's smallest
    and largest score over the offsets, then per filter the spread and the mean per offset."""
    block = result["start_offsets"]
    filters, offsets = list(block["scores"]), block["offsets"]
    lines = [f"start offsets (first k samples dropped, k = {', '.join(map(str, offsets))}): score min–max, °",
             "trial".ljust(44) + "".join(f.rjust(16) for f in filters)]
    for trial in result["trials"]:
        cells = []
        for f in filters:
            values = [v for v in block["scores"][f].get(trial, {}).values() if v is not None]
            cells.append(f"{min(values):.2f}–{max(values):.2f}".rjust(16) if values else "-".rjust(16))
        lines.append(trial[:44].ljust(44) + "".join(cells))
    for f in filters:
        s = block["summary"][f]
        means = ", ".join(f"k={k} {_fmt(v, 3)}" for k, v in s["mean_score_deg"].items())
        lines.append(f"{f}: mean spread {_fmt(s['mean_spread_deg'], 3)}°, largest {_fmt(s['max_spread_deg'])}° "
                     f"({s['max_spread_trial']}); mean score {means}")
    by_offset = block.get("cross_validated")
    if by_offset:
        lines.append("cross-validated at each offset: mean° / geomean ratio to VQF / worst ratio (trial)")
        for f in next(iter(by_offset.values())):
            rows = [(k, s[f]) for k, s in by_offset.items()]
            cells = [f"k={k} {_fmt(s['mean_score_deg'], 3)} / {_fmt(s['geomean_ratio_to_vqf'], 3)} / "
                     f"{_fmt(s['worst_ratio_to_vqf'], 3)} ({(s['worst_trial'] or '-')[:2]})" for k, s in rows]
            # Over the offsets where the figure exists (None: no VQF to divide by, a failed run).
            means = [_fmt(float(np.mean(v)) if (v := [s[key] for _, s in rows if s[key] is not None]) else None, 3)
                     for key in ("mean_score_deg", "geomean_ratio_to_vqf", "worst_ratio_to_vqf")]
            lines.append(f"  {f}: " + "; ".join(cells) + f"; mean over k {' / '.join(means)}")
    return "\n".join(lines)


def add_cross_validation(result: dict, progress: Union[bool, TextIO] = True, workers: Optional[int] = None) -> dict:
    """Adds ``result["cv"]`` (:func:`otolith.broad_cv.cross_validate`) for the otolith
    filters and trials of ``result``, with VQF's scores from ``result`` for the ratios."""
    from .broad_cv import cross_validate

    filters = [f for f in OTOLITH_FILTERS if f in result["speed_us_per_sample"]]
    trials = list(result["trials"])
    reference = {peer: {t: e.get(peer, {}).get("score_deg") for t, e in result["trials"].items()}
                 for peer in ("vqf_9d", "vqf_6d")}
    result["cv"] = cross_validate(result["meta"]["data_dir"], trials, reference, filters=filters,
                                  progress=progress, workers=workers)
    return result


def write_json(result: dict, path, overwrite: bool = False) -> Path:
    """Write the result as JSON (atomically; never replaces a file unless ``overwrite``)."""
    text = json.dumps(result, indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda handle: handle.write(text), overwrite=overwrite)


def write_bar_plot(result: dict, png_path, overwrite: bool = False) -> Path:
    """Grouped bar chart of the scores: one cluster per group, one bar per filter (Agg, no display)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    group_names = [g for g in _group_order(result) if result["groups"][g]]
    filters = list(result.get("speed_us_per_sample") or {})
    if not filters:
        filters = list(dict.fromkeys(f for g in group_names for f in result["groups"][g]))
    figure = Figure(figsize=(min(16.0, max(8.0, 0.8 * len(group_names) + 2.0)), 5.0), dpi=120)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    x = np.arange(len(group_names))
    width = 0.8 / max(1, len(filters))
    for k, f in enumerate(filters):
        heights = [result["groups"][g].get(f, {}).get("score_deg") for g in group_names]
        heights = [np.nan if h is None else h for h in heights]
        axes.bar(x - 0.4 + width * (k + 0.5), heights, width, label=f"{f} ({'9D total' if is_9d(f) else '6D incl.'})")
    axes.set_xticks(x)
    axes.set_xticklabels(group_names, rotation=35, ha="right")
    axes.set_ylabel("score: RMSE (°), mean over trials")
    axes.set_title("BROAD benchmark")
    axes.grid(axis="y", alpha=0.3)
    axes.legend(fontsize="small", ncol=2)
    figure.tight_layout()

    def write(handle) -> None:
        figure.savefig(handle, format="png")

    return atomic_write(png_path, write, overwrite=overwrite, binary=True)
