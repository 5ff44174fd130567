"""``otolith demo``: the paper's Fig. 8 experiment on a simulated session.

A seeded 60 s seated session from the simulator (1000 Hz, DK1-class sensor errors,
magnetometer at 220 Hz with hard and soft iron) is tracked three ways:

* ``gyro_only`` — dead reckoning with the factory gyro calibration only (the simulated
  scale and cross-axis matrix K is given, as a factory calibration would; the residual
  bias and its temperature drift are not; likewise the accelerometer offset), no bias learning, no tilt or yaw correction;
  the simulated factory magnetometer calibration (hard and soft iron) is given too: a
  seated head does not look in enough directions for the in-use calibration to accept a
  fit (it stays on and would refine it);
* ``tilt`` — plus bias learning at rest and tilt correction from the accelerometer;
* ``tilt_yaw`` — plus in-use magnetometer calibration and yaw correction.

These three runs are handed the simulator's **true** calibration, which no user has. The
demo therefore also tracks the same session with the full tracker under three kinds of
calibration (``calibration_eval``): ``truth`` (the true values, as above), ``nothing``
(defaults, nothing known about the device) and ``calibrated`` (what a user has: the
factory file of ``otolith simulate --factory-calibration`` and the file ``otolith
calibrate`` makes from the ``spin`` routine of the same seed, i.e. the same device).

Errors against the simulator's truth use the BROAD split (``metrics.error_angles``):
inclination (tilt) and heading (yaw), in degrees.

Position (paper sec. VIII, Fig. 11): the same session with the full tracker and each
position model (``neck``, ``torso``, ``integrate``), error of the eyes' midpoint against
truth at 10 s and 60 s, metres.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import numpy as np

from . import position_eval, scoreable, simulate, track
from .metrics import error_angles
from .recording import atomic_write

RUNS = {
    "gyro_only": {"tilt_correction": False, "yaw_correction": False, "learn_gyro_bias": False,
                  "auto_mag_calibration": False},
    "tilt": {"tilt_correction": True, "yaw_correction": False},
    "tilt_yaw": {"tilt_correction": True, "yaw_correction": True},
}


#: The plots ``otolith demo`` writes into its --out folder (replaced there when regular files).
PLOT_NAMES = ("demo_drift.png", "demo_position.png", "demo_calibration.png")


def run_demo(seed: int = 1, duration_s: float = 60.0, preset: str = "default") -> dict:
    """Simulate one session and track it the three ways; returns the figures and series."""
    session = scoreable(simulate(seed=seed, duration_s=duration_s, preset=preset), duration_s)
    runs = {}
    series = {"t_s": session["t_s"]}
    for name, params in RUNS.items():
        params = {**params, "gyro_scale": session["gyro_scale"],
                  "accel_offset_mps2": session["accel_offset"],
                  "initial_mag_calibration": session["mag_calibration"]}
        result = track(session["gyro"], session["accel"], session["mag"], t_s=session["t_s"],
                       temperature_c=session["temperature_c"], params=params)
        total, heading, inclination = error_angles(result["quaternions"], session["truth_quaternions"])
        total_deg = np.degrees(total)
        heading_deg, inclination_deg = np.degrees(heading), np.degrees(inclination)
        runs[name] = {
            "inclination_rmse_deg": float(np.sqrt(np.mean(inclination_deg ** 2))),
            "heading_rmse_deg": float(np.sqrt(np.mean(heading_deg ** 2))),
            "final_error_deg": float(total_deg[-1]),
            "final_inclination_deg": float(inclination_deg[-1]),
            "final_heading_deg": float(heading_deg[-1]),
            "counts": result["counts"],
        }
        series[name] = {"inclination_deg": inclination_deg, "heading_deg": heading_deg}
    position = {}
    full = {**RUNS["tilt_yaw"], "gyro_scale": session["gyro_scale"], "accel_offset_mps2": session["accel_offset"],
            "initial_mag_calibration": session["mag_calibration"]}
    for method in position_eval.METHODS:
        error = position_eval.session_errors(session, method, params=full)
        position[method] = {f"error_{int(at)}s_m": _at(session["t_s"], error, at)
                            for at in position_eval.CHECK_TIMES_S}
        series[f"position_{method}"] = error
    from .bench_predict import run_predict_bench
    from .calibration_eval import CASES, run_cases

    cases = run_cases(seed, duration_s, preset, session=session)
    series["calibration_heading_deg"] = cases["_heading_deg"]

    predicted = run_predict_bench({"session": session}, [PREDICTION_HORIZON_S], params=full)
    prediction = next(iter(predicted["results"]["session"].values()))
    return {"seed": seed, "duration_s": duration_s, "preset": preset, "runs": runs, "position": position,
            "prediction_20ms": prediction, "calibration_cases": {case: cases[case] for case in CASES},
            "_series": series}


PREDICTION_HORIZON_S = 0.02

CALIBRATION_CASES = {
    "truth": "the simulator's true K, accel offset, hard and soft iron",
    "nothing": "nothing (defaults)",
    "calibrated": "factory file + otolith calibrate on spin (same seed)",
}




def _at(t_s: np.ndarray, values: np.ndarray, at_s: float) -> Optional[float]:
    """The value at the last sample not after ``at_s`` (a session of N samples at rate f ends
    at (N−1)/f, so "at 60 s" of a 60 s session is its last sample); None when shorter."""
    period = float(np.median(np.diff(t_s))) if t_s.size > 1 else 0.0
    if t_s[-1] < at_s - period - 1e-9:
        return None
    return float(values[np.searchsorted(t_s, at_s + 1e-9) - 1])


def format_table(result: dict) -> str:
    lines = [
        f"Simulated {result['duration_s']:.0f} s session (seed {result['seed']}, preset {result['preset']}): "
        "error against truth, degrees; the simulator's true calibration handed over (no user has it)",
        f"{'run':<10} {'inclination RMSE':>17} {'heading RMSE':>13} {'final total':>12}",
    ]
    for name, run in result["runs"].items():
        lines.append(f"{name:<10} {run['inclination_rmse_deg']:>17.3f} {run['heading_rmse_deg']:>13.3f} "
                     f"{run['final_error_deg']:>12.3f}")
    lines += ["", "Calibration: the full tracker (default parameters) given …, degrees",
              f"{'case':<11} {'given':<58} {'heading RMSE':>13} {'inclination RMSE':>17}"]
    for case, given in CALIBRATION_CASES.items():
        errors = result["calibration_cases"][case]
        lines.append(f"{case:<11} {given:<58} {errors['heading_rmse_deg']:>13.2f} "
                     f"{errors['inclination_rmse_deg']:>17.2f}")
    lines += ["", "Prediction 20 ms ahead vs the tracker's own estimate then, degrees (paper sec. VII)",
              f"{'method':<22} {'average':>8} {'worst':>8}"]
    for method, errors in result["prediction_20ms"].items():
        cells = ["—" if v is None else f"{v:.3f}" for v in (errors["mean_deg"], errors["max_deg"])]
        lines.append(f"{method:<22} {cells[0]:>8} {cells[1]:>8}")
    lines += ["", "Head position error against truth, metres (paper Fig. 11)",
              f"{'model':<10} {'at 10 s':>10} {'at 60 s':>10}"]
    for method, errors in result["position"].items():
        cells = ["—" if v is None else f"{v:.3f}" for v in (errors["error_10s_m"], errors["error_60s_m"])]
        lines.append(f"{method:<10} {cells[0]:>10} {cells[1]:>10}")
    return "\n".join(lines)


def write_plot(result: dict, path: Path, overwrite: bool = False) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = result["_series"]
    t = series["t_s"]
    figure, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name in RUNS:
        axes[0].plot(t, series[name]["inclination_deg"], label=name, linewidth=1)
        axes[1].plot(t, series[name]["heading_deg"], label=name, linewidth=1)
    axes[0].set_ylabel("inclination error (°)")
    axes[1].set_ylabel("heading error (°)")
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("Drift with and without correction (paper Fig. 8), simulated session")
    for axis in axes:
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper left")
    figure.tight_layout()
    atomic_write(path, lambda f: figure.savefig(f, format="png", dpi=110), overwrite=overwrite, binary=True)
    plt.close(figure)
    return path


def write_position_plot(result: dict, path: Path, overwrite: bool = False) -> Path:
    """The session's position error per model over time (paper Fig. 11), at full rate."""
    series = result["_series"]
    curves = {"t_s": series["t_s"], "seeds": [result["seed"]],
              "position": {method: {"error_m": series[f"position_{method}"][None, :]}
                           for method in position_eval.METHODS}}
    return position_eval.write_position_plot(curves, path, overwrite=overwrite)


def write_calibration_plot(result: dict, path: Path, overwrite: bool = False) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = result["_series"]
    figure, axis = plt.subplots(figsize=(9, 4))
    for case, heading in series["calibration_heading_deg"].items():
        axis.plot(series["t_s"], heading, label=f"{case}: {CALIBRATION_CASES[case]}", linewidth=1)
    axis.set_xlabel("time (s)")
    axis.set_ylabel("heading error (°)")
    axis.set_yscale("symlog", linthresh=1.0)
    axis.set_title("Heading error by what the tracker knows about the device")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(loc="center right", fontsize=8)
    figure.tight_layout()
    atomic_write(path, lambda f: figure.savefig(f, format="png", dpi=110), overwrite=overwrite, binary=True)
    plt.close(figure)
    return path


def public(result: dict) -> dict:
    """The result without its time series (what goes into JSON)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


def write_json(result: dict, path: Path, overwrite: bool = False) -> Path:
    text = json.dumps(public(result), indent=2, sort_keys=True) + "\n"
    atomic_write(path, lambda f: f.write(text), overwrite=overwrite)
    return path


def main(seed: int, duration_s: float, preset: str, out_dir: Path, json_path: Optional[Path], force: bool) -> int:
    from .recording import check_output

    # The outputs are checked before the run, not after it.
    if out_dir.exists() and not out_dir.is_dir():
        raise FileExistsError(f"--out {out_dir}: is a file, expected a folder for the plots")
    if json_path is not None:
        check_output(json_path, force)
    # The plots of the demo's own folder are its output, rewritten by every `make demo`: a
    # regular file of one of their names is replaced without --force, anything else there
    # (a link, a FIFO, a folder) never, and that is known before the run.
    plots = [out_dir / name for name in PLOT_NAMES]
    for plot in plots if out_dir.is_dir() else ():
        check_output(plot, overwrite=True)
    result = run_demo(seed=seed, duration_s=duration_s, preset=preset)
    print(format_table(result))
    out_dir.mkdir(parents=True, exist_ok=True)
    for plot in (write_plot(result, plots[0], overwrite=True), write_position_plot(result, plots[1], overwrite=True),
                 write_calibration_plot(result, plots[2], overwrite=True)):
        print(f"plot: {plot}")
    if json_path is not None:
        write_json(result, json_path, overwrite=force)
        print(f"json: {json_path}")
    return 0
