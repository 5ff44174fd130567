"""``otolith bench speed``: what one tracker update costs, per update and per stage.

A simulated session (default: the ``fast`` preset, head turns with a hard- and soft-iron
magnetometer, so the in-use calibration collects points and fits, and the reference field
is made) is held in memory and streamed through a tracker with the default parameters
(prediction on). Every update is timed alone: the distribution (p50, p99, p99.9, max) and
the number of updates above 20 µs. The session is run ``repeats`` times and each update's
time is its minimum over the runs (the tracker is deterministic: the same update each
time), so that preemptions on a busy machine do not count as the tracker's cost.

``stages=True`` also runs the same stream with one stage switched off at a time: the
difference of means is that stage's cost (a stage's work that another stage's output
changes — e.g. fewer magnetometer readings used — shows in both; the sum need not add up
exactly). See docs/speed.md.
"""

from __future__ import annotations

import copy
from typing import Optional

from . import _otolith

MAX_UPDATE_NS = 20_000  # issue 11: no single update over 20 µs

# Each stage and the parameters that switch it off (the rest of the pipeline unchanged).
STAGES: dict[str, dict] = {
    "prediction": {"prediction": {"method": "none"}},
    "magnetometer (yaw + calibration)": {"yaw_correction": False},
    "magnetometer calibration": {"auto_mag_calibration": False},
    "tilt": {"tilt_correction": False},
    "gyro calibration (rest detection, bias table)": {"learn_gyro_bias": False},
}
BARE = {"prediction": {"method": "none"}, "yaw_correction": False, "tilt_correction": False,
        "learn_gyro_bias": False, "motion_bias": {"time_constant_s": None}}


def _merged(base: dict, change: dict) -> dict:
    merged = copy.deepcopy(base)
    for key, value in change.items():
        if isinstance(value, dict):
            merged[key] = _merged(merged.get(key, {}), value)
        else:
            merged[key] = value
    return merged


def run(seconds: float = 600.0, *, preset: str = "fast", seed: int = 1, params: Optional[dict] = None,
        stages: bool = False, repeats: int = 3) -> dict:
    """The figures of ``otolith bench speed`` (see the module doc) as a dict."""
    params = params or {}
    result = _otolith.speed(seconds, seed=seed, preset=preset, params=params, repeats=repeats)
    result["max_update_ns"] = MAX_UPDATE_NS
    result["repeats"] = repeats
    if stages:
        full = result["mean_ns"]
        costs = {}
        for name, change in STAGES.items():
            without = _otolith.speed(seconds, seed=seed, preset=preset, params=_merged(params, change),
                                     repeats=repeats)["mean_ns"]
            costs[name] = full - without
        costs["bare dead reckoning (all of the above off)"] = _otolith.speed(
            seconds, seed=seed, preset=preset, params=_merged(params, BARE), repeats=repeats)["mean_ns"]
        result["stage_ns"] = costs
    return result


def report(result: dict) -> str:
    """The figures as the lines the command prints."""
    lines = [
        f"speed: {result['samples']} updates ({result['seconds']:g} s of the {result['preset']} preset, seed "
        f"{result['seed']}, 1 kHz, magnetometer 220 Hz)",
        f"  per update (minimum of {result['repeats']} runs, clock read of {result['clock_ns']:.0f} ns included): "
        f"mean {result['mean_ns']:.0f}, p50 {result['p50_ns']}, p99 {result['p99_ns']}, p99.9 {result['p999_ns']}, "
        f"max {result['max_ns']} ns (at t = {result['max_at_s']:.3f} s)",
        f"  untimed runs: {result['untimed_mean_ns']:.0f} ns per update (best of {result['repeats']})",
        f"  updates over {result['max_update_ns'] / 1000:g} µs: {result['over_20us']}",
        f"  size_of: Tracker {result['tracker_bytes']} B, State {result['state_bytes']} B",
    ]
    if "stage_ns" in result:
        lines.append("  per stage (mean with it − mean without it), ns:")
        lines += [f"    {name:48s} {cost:6.0f}" for name, cost in result["stage_ns"].items()]
    return "\n".join(lines)
