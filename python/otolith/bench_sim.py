"""The BROAD proxy bench: otolith against VQF on simulated stand-ins for BROAD's absent trials.

``/work/shared/broad`` holds 21 of BROAD's 39 trials; the project's figures are also
checked on ones that are not there (combined rotation and translation, a stationary
magnet, phone vibration, office rooms). The simulator's presets ``combined``, ``magnet``,
``room`` and ``vibration`` (``otolith_sim::BROAD_PROXY_PRESETS``, docs/simulator.md)
stand in for those kinds; this bench scores otolith 9D/6D and VQF 9D/6D on them over
seeds with the BROAD metric (:func:`otolith.metrics.broad_errors`: a 9D filter's score is
its total error, a 6D filter's its inclination error, RMSE in degrees), and each run's
ratio to VQF of the same dimension. Each run also gets every filter's heading wander
(:mod:`otolith.heading_drift`), and ``heading_drift`` compares otolith's 9D and 6D on it:
the magnetometer must never make heading drift worse than the gyro alone (issue 8) — the
``room`` preset is the test of that where the field varies.

The data are made BROAD-like before any filter sees them: sampled at BROAD's
285.714 Hz with a magnetometer reading on every sample, the gyro corrected by the
device's true scale matrix and the accelerometer by its true offset (a factory-calibrated
IMU, gyro bias left in), and the magnetometer by its true hard and soft iron (BROAD's
magnetometer data are calibrated). Every filter gets the same arrays and its own
defaults. As in BROAD, each stand-in starts with 30 s of rest, and the samples are scored
from the first motion on (BROAD's ``movement`` mask leaves out the trial's initial rest).

The presets are a test, not training data: nothing in otolith is tuned on them.

Result layout (``json``-ready)::

    {
      "runs": {preset: {seed: {filter: {"total_deg", "heading_deg", "inclination_deg",
                                         "score_deg", "ratio_to_vqf", "heading_wander_deg"}}}},
      "presets": {preset: {filter: {"mean_score_deg", "mean_reference_deg",
                                    "geomean_ratio_to_vqf", "worst_ratio_to_vqf",
                                    "worst_trial", "n_trials", "ratio_to_vqf": {seed: r}}}},
      "filters": {filter: {...the same over every run, runs named "preset/seed"...}},
      "heading_drift": {"trials": {"preset/seed": {"otolith_9d", "otolith_6d", "ratio_9d_to_6d"}},
                        "n_trials", "n_trials_9d_worse", "trials_9d_worse"},
      "meta": {"seeds", "presets", "duration_s", "rate_hz", "filters", "params"}
    }
"""

from __future__ import annotations

import json
import math
from typing import Callable, Iterable, Optional

import numpy as np

from . import peers
from .bench_broad import OTOLITH_FILTERS, _score, default_otolith_runner, heading_drift_summary, reference_filter
from .broad_cv import summarise_ratios
from .heading_drift import heading_wander_deg
from .metrics import broad_errors
from .recording import atomic_write

__all__ = ["PROXY_PRESETS", "FILTERS", "BROAD_RATE_HZ", "broad_like", "movement", "run_sim_bench",
           "format_table", "write_json"]

#: The presets that stand in for BROAD's absent trial kinds (otolith_sim::BROAD_PROXY_PRESETS).
PROXY_PRESETS = ("combined", "magnet", "room", "vibration")
#: The filters scored by default.
FILTERS = ("otolith_9d", "otolith_6d", "vqf_9d", "vqf_6d")
#: BROAD's sample rate, Hz (gyro, accelerometer and magnetometer alike).
BROAD_RATE_HZ = 285.714


def broad_like(session: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The session's gyro, accelerometer and magnetometer as BROAD ships them.

    gyro ← K⁻¹ gyro (the true scale, bias left in), accel ← accel − offset,
    mag ← S⁻¹ (mag − h) (the true hard and soft iron).
    """
    scale_inverse = np.linalg.inv(np.asarray(session["gyro_scale"], dtype=float))
    gyro = np.asarray(session["gyro"], dtype=float) @ scale_inverse.T
    accel = np.asarray(session["accel"], dtype=float) - np.asarray(session["accel_offset"], dtype=float)
    hard_iron, soft_iron_inverse = session["mag_calibration"]
    mag = (np.asarray(session["mag"], dtype=float) - np.asarray(hard_iron)) @ np.asarray(soft_iron_inverse).T
    return gyro, accel, mag


def movement(session: dict) -> np.ndarray:
    """BROAD's ``movement`` mask for a simulated session: every sample from the first at
    which the head truly turns (the end of the initial rest) on."""
    rate = np.linalg.norm(np.asarray(session["truth_angular_velocity_sensor"], dtype=float), axis=1)
    moving = np.flatnonzero(rate > 0.0)
    mask = np.zeros(rate.shape[0], dtype=bool)
    if moving.size:
        mask[moving[0]:] = True
    return mask


def _runner(key: str, params) -> Callable:
    if key in OTOLITH_FILTERS:
        run = default_otolith_runner(params)
        nine = key == "otolith_9d"
        return lambda gyro, accel, mag, rate_hz: run(gyro, accel, mag if nine else None, rate_hz)
    return lambda gyro, accel, mag, rate_hz: peers.run_peer(key, gyro, accel, mag, rate_hz)


def run_sim_bench(presets: Iterable[str] = PROXY_PRESETS, seeds: Iterable[int] = range(1, 6),
                  filters: Iterable[str] = FILTERS, duration_s: Optional[float] = None,
                  rate_hz: float = BROAD_RATE_HZ, params: Optional[dict] = None,
                  progress: Optional[Callable[[str], None]] = None) -> dict:
    """Scores every filter on every preset and seed; see the module doc for the layout."""
    from . import simulate

    presets, seeds, filters = list(presets), list(seeds), list(filters)
    runners = {key: _runner(key, params) for key in filters}
    runs: dict = {}
    for preset in presets:
        runs[preset] = {}
        for seed in seeds:
            session = simulate(seed=seed, duration_s=duration_s, preset=preset, rate_hz=rate_hz, mag_rate_hz=rate_hz)
            gyro, accel, mag = broad_like(session)
            scored = movement(session)
            if not scored.any():
                raise ValueError(f"{preset} seed {seed}: no motion to score in {len(scored) / rate_hz:.0f} s (the stand-ins "
                                 f"start with BROAD's 30 s of rest): give a longer --duration")
            truth = np.asarray(session["truth_quaternions"], dtype=float)
            results = {}
            for key in filters:
                quaternions = runners[key](gyro, accel, mag, rate_hz)
                errors = broad_errors(quaternions, truth, scored).as_dict()
                values = {k: errors[k] for k in ("total_deg", "heading_deg", "inclination_deg")}
                values["score_deg"] = _score(key, values)
                values["heading_wander_deg"] = heading_wander_deg(quaternions, truth, rate_hz, scored)
                results[key] = values
            for key, values in results.items():
                reference = results.get(reference_filter(key), {}).get("score_deg")
                ok = reference is not None and math.isfinite(reference) and reference > 0
                values["ratio_to_vqf"] = values["score_deg"] / reference if ok else None
            runs[preset][str(seed)] = results
            if progress:
                progress(f"{preset} seed {seed}: " + "  ".join(f"{k} {v['score_deg']:.2f}" for k, v in results.items()))

    def summary(cells: dict, key: str) -> dict:
        scores = {name: cell[key]["score_deg"] for name, cell in cells.items()}
        reference = {name: cell.get(reference_filter(key), {}).get("score_deg") for name, cell in cells.items()}
        return summarise_ratios(scores, reference)

    by_preset = {preset: {key: summary(runs[preset], key) for key in filters} for preset in presets}
    every = {f"{preset}/{seed}": cell for preset in presets for seed, cell in runs[preset].items()}
    return {
        "runs": runs,
        "presets": by_preset,
        "filters": {key: summary(every, key) for key in filters},
        "heading_drift": heading_drift_summary(every),
        "meta": {"seeds": seeds, "presets": presets, "duration_s": duration_s, "rate_hz": rate_hz,
                 "filters": filters, "params": params or {}},
    }


def _fmt(value: Optional[float]) -> str:
    return "-" if value is None else f"{value:.2f}"


def format_table(result: dict) -> str:
    """Per preset and filter: mean score, geometric-mean and worst ratio to VQF; then the
    per-seed ratios of the otolith filters; then the summary over every run."""
    filters = result["meta"]["filters"]
    seeds = [str(s) for s in result["meta"]["seeds"]]
    lines = ["BROAD proxy presets (simulated, BROAD metric: 9D total, 6D inclination RMSE, deg)", ""]
    lines.append(f"{'preset':<10}  {'filter':<11}  {'mean':>6}  {'VQF':>6}  {'geomean':>7}  {'worst':>6}  per-seed ratio to VQF")
    blocks = [(preset, result["presets"][preset]) for preset in result["meta"]["presets"]]
    blocks.append(("all", result["filters"]))
    for preset, summaries in blocks:
        for key in filters:
            s = summaries[key]
            per_seed = ""
            if preset != "all" and key in OTOLITH_FILTERS:
                per_seed = " ".join(_fmt(s["ratio_to_vqf"].get(seed)) for seed in seeds)
            elif preset == "all" and s["worst_trial"] and key in OTOLITH_FILTERS:
                per_seed = f"worst: {s['worst_trial']}"
            lines.append(f"{preset:<10}  {key:<11}  {_fmt(s['mean_score_deg']):>6}  {_fmt(s['mean_reference_deg']):>6}  "
                         f"{_fmt(s['geomean_ratio_to_vqf']):>7}  {_fmt(s['worst_ratio_to_vqf']):>6}  {per_seed}")
        lines.append("")
    drift = result.get("heading_drift") or {}
    if drift.get("n_trials"):
        worse = drift["trials_9d_worse"]
        lines.append(f"heading wander, otolith 9D worse than 6D: {len(worse)} of {drift['n_trials']} runs"
                     + (f" ({', '.join(worse)})" if worse else ""))
    return "\n".join(lines)


def write_json(result: dict, path, overwrite: bool = False):
    """Writes the result as JSON (atomically; never replaces a file unless ``overwrite``)."""
    text = json.dumps(result, indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda handle: handle.write(text), overwrite=overwrite)
