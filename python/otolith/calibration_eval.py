"""What calibration is worth: one simulated device tracked with three kinds of calibration.

For a seed, the simulator's ``spin`` preset (the user turning the headset through all
directions) and its ``default`` preset (a seated session) are the same device in the same
room. The seated session is tracked by the full tracker (default parameters) with:

* ``truth`` — the simulator's true gyro scale, accelerometer offset and magnetometer hard
  and soft iron handed over: no user has these;
* ``nothing`` — the defaults, nothing known about the device;
* ``calibrated`` — what a user has: the factory file (``otolith simulate
  --factory-calibration``: gyro scale, accelerometer offset) and the file ``otolith
  calibrate`` made from the spin routine (magnetometer, gyro bias).

Errors against the truth use the BROAD split (``metrics.error_angles``), RMSE over the whole
session, degrees. ``otolith bench calibration`` runs it over seeds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from . import scoreable, simulate, track
from .calibrate import calibrate
from .calibration import new_calibration
from .metrics import error_angles
from .recording import atomic_write

CASES = ("truth", "nothing", "calibrated")

#: Issue 8's target: absolute heading RMSE after ``otolith calibrate``, seeds 1–10, 300 s.
HEADING_TARGET_DEG = 2.0


def truth_calibration(session: dict) -> dict:
    """The simulator's true device errors as a calibration (what no user has)."""
    hard_iron, soft_iron = session["mag_calibration"]
    return new_calibration(gyro={"scale": session["gyro_scale"]}, accel={"offset_mps2": session["accel_offset"]},
                           mag={"hard_iron_ut": hard_iron, "soft_iron": soft_iron})


def user_calibration(seed: int) -> list:
    """What a user of the device of ``seed`` has: the factory file, and ``otolith
    calibrate`` on a spin routine built on it."""
    spin = simulate(seed=seed, preset="spin")
    factory = json.loads(spin["factory_calibration"])
    return [factory, calibrate(spin["t_s"], spin["gyro"], spin["accel"], spin["mag"], spin["temperature_c"],
                               base=factory)]


def errors(result: dict, session: dict) -> dict:
    _, heading, inclination = error_angles(result["quaternions"], session["truth_quaternions"])
    return {"heading_rmse_deg": float(np.degrees(np.sqrt(np.mean(heading ** 2)))),
            "inclination_rmse_deg": float(np.degrees(np.sqrt(np.mean(inclination ** 2)))),
            "final_heading_deg": float(np.degrees(heading[-1])),
            "mag_calibrations": int(result["counts"]["mag_calibrations"])}


def run_cases(seed: int, duration_s: float, preset: str = "default", session: Optional[dict] = None) -> dict:
    """The three cases for one seed: {case: errors}; also ``_heading_deg`` series."""
    session = scoreable(session if session is not None else simulate(seed=seed, duration_s=duration_s, preset=preset),
                        duration_s)
    calibrations = {"truth": truth_calibration(session), "nothing": None, "calibrated": user_calibration(seed)}
    cases, series = {}, {}
    for case, calibration in calibrations.items():
        result = track(session["gyro"], session["accel"], session["mag"], t_s=session["t_s"],
                       temperature_c=session["temperature_c"], calibration=calibration)
        cases[case] = errors(result, session)
        _, heading, _ = error_angles(result["quaternions"], session["truth_quaternions"])
        series[case] = np.degrees(heading)
    return {**cases, "_heading_deg": series, "_t_s": session["t_s"]}


def run(seeds: Sequence[int], duration_s: float) -> dict:
    per_seed = {}
    for seed in seeds:
        cases = run_cases(seed, duration_s)
        per_seed[str(seed)] = {case: cases[case] for case in CASES}
    summary = {}
    for case in CASES:
        headings = [per_seed[s][case]["heading_rmse_deg"] for s in per_seed]
        inclinations = [per_seed[s][case]["inclination_rmse_deg"] for s in per_seed]
        summary[case] = {"heading_rmse_deg_mean": float(np.mean(headings)),
                         "heading_rmse_deg_max": float(np.max(headings)),
                         "inclination_rmse_deg_mean": float(np.mean(inclinations))}
    worst = summary["calibrated"]["heading_rmse_deg_max"]
    return {"seeds": list(seeds), "duration_s": duration_s, "per_seed": per_seed, "summary": summary,
            "heading_target_deg": HEADING_TARGET_DEG, "target_met": bool(worst <= HEADING_TARGET_DEG)}


def format_table(result: dict) -> str:
    lines = [f"Seated default preset, {result['duration_s']:.0f} s, default parameters: heading / inclination "
             "RMSE against truth, degrees",
             f"{'seed':>4} " + " ".join(f"{case + ' heading':>20} {'incl.':>6}" for case in CASES)]
    for seed, cases in result["per_seed"].items():
        lines.append(f"{seed:>4} " + " ".join(f"{cases[c]['heading_rmse_deg']:>20.2f} "
                                               f"{cases[c]['inclination_rmse_deg']:>6.2f}" for c in CASES))
    summary = result["summary"]
    lines.append(f"{'mean':>4} " + " ".join(f"{summary[c]['heading_rmse_deg_mean']:>20.2f} "
                                            f"{summary[c]['inclination_rmse_deg_mean']:>6.2f}" for c in CASES))
    lines.append(f"{'max':>4} " + " ".join(f"{summary[c]['heading_rmse_deg_max']:>20.2f} {'':>6}" for c in CASES))
    verdict = "met" if result["target_met"] else "NOT met"
    lines.append(f"target: calibrated heading RMSE ≤ {result['heading_target_deg']:.1f}° on every seed — {verdict}")
    return "\n".join(lines)


def main(seeds: Sequence[int], duration_s: float, json_path: Optional[str], force: bool) -> int:
    if json_path:
        from .recording import check_output

        check_output(json_path, force)  # before the run, not after it
    result = run(seeds, duration_s)
    print(format_table(result))
    if json_path:
        text = json.dumps(result, indent=2, sort_keys=True) + "\n"
        atomic_write(json_path, lambda handle: handle.write(text), overwrite=force)
        print(f"json: {json_path}")
    return 0 if result["target_met"] else 1
