"""``otolith calibrate``: a magnetometer calibration from a recording of the user turning
the headset through all directions (paper sec. VI), written as a device calibration file.

The readings are fitted two ways: the least-squares ellipsoid (hard and soft iron) and the
paper's sphere through four well-separated readings (hard iron only). A fit is accepted
when it passes every quality test below; the ellipsoid is preferred. The tests use the
in-use calibrator's limits (``default_params()["mag_calibration"]``: residual, soft-iron
axis ratio, field strength, offset uncertainty) and a coverage the routine must reach,
``MIN_COVERAGE``, stricter than in use because the user was asked to look everywhere.

The gyro bias the tracker learns at rest during the recording is saved too (when it
learned any), and ``--calibration`` files (e.g. the factory file) are merged underneath,
so one file holds the whole device.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import IO, Any, Optional, Sequence

import numpy as np

from . import _otolith, default_params, track
from .calibration import new_calibration, read_calibration, write_calibration

#: Smallest direction coverage (``otolith::mag_calibration::direction_coverage``) a
#: calibration routine must reach: about two thirds of the sphere of field directions.
#: A seated session reaches 0.2–0.4, the simulator's ``spin`` routine 0.74–0.78.
MIN_COVERAGE = 0.5

#: Fewest magnetometer readings a calibration is fitted from (a 30 s routine at 100 Hz has
#: 3000).
MIN_READINGS = 200

#: Seconds of data between two progress lines.
PROGRESS_INTERVAL_S = 5.0

#: Readings used for a progress estimate (a subsample of those so far).
PROGRESS_POINTS = 1500

#: The fits tried on the readings (names from the core: `MagFitMethod::OF_READINGS`).
METHODS = tuple(_otolith.MAG_FIT_METHODS)


class CalibrationRefused(ValueError):
    """The readings do not give a calibration good enough to use; the message says why."""


@dataclass
class FitVerdict:
    method: str
    section: Optional[dict]
    refusal: Optional[str]

    @property
    def accepted(self) -> bool:
        return self.section is not None and self.refusal is None


def _limits() -> dict:
    return default_params()["mag_calibration"]


def judge(section: dict) -> Optional[str]:
    """Why the fitted ``mag`` section is too poor to use, or None."""
    limits = _limits()
    fit = section["fit"]
    field = section["field_strength_ut"]
    if not limits["min_field_ut"] <= field <= limits["max_field_ut"]:
        return (f"field strength {field:.1f} µT is outside {limits['min_field_ut']:g}–{limits['max_field_ut']:g} µT "
                "(a magnet or steel nearby?)")
    if fit["coverage"] < MIN_COVERAGE:
        return (f"coverage {fit['coverage']:.2f} is below {MIN_COVERAGE:.2f}: turn the headset through more "
                "directions (all round, up, down, and upside down)")
    residual = fit["rms_residual_ut"] / field
    if residual > limits["max_rms_residual_fraction"]:
        return (f"residual {100 * residual:.1f} % of the field is above {100 * limits['max_rms_residual_fraction']:.1f} %"
                " (the field changed during the routine, or the headset moved near metal)")
    if fit["axis_ratio"] > limits["max_axis_ratio"]:
        return f"soft-iron axis ratio {fit['axis_ratio']:.2f} is above {limits['max_axis_ratio']:.2f}"
    uncertainty = fit.get("offset_uncertainty_ut")
    if uncertainty is None or uncertainty / field > limits["max_offset_uncertainty_fraction"]:
        shown = "unknown" if uncertainty is None else f"{uncertainty:.2f} µT"
        return (f"hard-iron uncertainty {shown} is above {100 * limits['max_offset_uncertainty_fraction']:.1f} % "
                "of the field")
    return None


def fit(points: np.ndarray, method: str) -> FitVerdict:
    """One fit of raw readings (N, 3), µT, with its verdict."""
    try:
        section = json.loads(_otolith.fit_mag(np.ascontiguousarray(points, dtype=np.float64), method))
    except _otolith.FitError as error:
        return FitVerdict(method, None, str(error))
    return FitVerdict(method, section, judge(section))


def describe(verdict: FitVerdict) -> str:
    """One line of quality figures (or the failure) of a fit."""
    name = verdict.method.replace("_", "-")
    if verdict.section is None:
        return f"{name:<18} failed: {verdict.refusal}"
    section, quality = verdict.section, verdict.section["fit"]
    field = section["field_strength_ut"]
    hard_iron = np.asarray(section["hard_iron_ut"])
    uncertainty = quality.get("offset_uncertainty_ut")
    figures = (f"residual {quality['rms_residual_ut']:.2f} µT ({100 * quality['rms_residual_ut'] / field:.1f} % of "
               f"{field:.1f} µT), coverage {quality['coverage']:.2f}, hard iron "
               f"({hard_iron[0]:+.1f}, {hard_iron[1]:+.1f}, {hard_iron[2]:+.1f}) µT, soft-iron axis ratio "
               f"{quality['axis_ratio']:.3f}, hard-iron uncertainty "
               + ("unknown" if uncertainty is None else f"{uncertainty:.3f} µT"))
    verdict_text = "accepted" if verdict.accepted else f"refused: {verdict.refusal}"
    return f"{name:<18} {figures} — {verdict_text}"


class Progress:
    """Coverage as the readings arrive, on ``stream``: ``\\r`` updates on a terminal, one
    line every ``PROGRESS_INTERVAL_S`` of data otherwise."""

    def __init__(self, stream: Optional[IO[str]]):
        self.stream = stream
        self.next_s = PROGRESS_INTERVAL_S
        self.terminal = stream is not None and stream.isatty()

    def update(self, t_s: float, points: np.ndarray, final: bool = False) -> None:
        if self.stream is None or (t_s < self.next_s and not final):
            return
        self.next_s = t_s + (1.0 if self.terminal else PROGRESS_INTERVAL_S)
        coverage = estimate_coverage(points)
        bar = "#" * int(round(20 * min(coverage / MIN_COVERAGE, 1.0)))
        line = (f"{t_s:7.1f} s  {len(points):6d} readings  coverage {coverage:.2f} "
                f"[{bar:<20}] {'enough' if coverage >= MIN_COVERAGE else f'need {MIN_COVERAGE:.2f}'}")
        if self.terminal:
            self.stream.write("\r" + line + ("\n" if final else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def estimate_coverage(points: np.ndarray) -> float:
    """Coverage of the readings so far, about the centre of an ellipsoid fitted to a
    subsample of them (their mean before that is possible)."""
    if len(points) == 0:
        return 0.0
    sample = points[:: max(1, len(points) // PROGRESS_POINTS)]
    centre = np.mean(sample, axis=0)
    try:
        centre = np.asarray(json.loads(_otolith.fit_mag(np.ascontiguousarray(sample), "ellipsoid"))["hard_iron_ut"])
    except _otolith.FitError:
        pass
    return float(_otolith.mag_coverage(np.ascontiguousarray(points), centre.tolist()))


def calibrate(t_s: np.ndarray, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray,
              temperature_c: Optional[np.ndarray] = None, *, base: Any = None,
              progress: Optional[IO[str]] = None, report: Optional[IO[str]] = None) -> dict:
    """The device calibration of a calibration recording (arrays as ``otolith.track``).

    ``base`` (a calibration source, e.g. the factory file) is merged underneath. Fit lines
    go to ``report``, coverage progress to ``progress``. Raises ``CalibrationRefused`` with
    the reason when no fit is good enough.
    """
    mag = np.asarray(mag, dtype=np.float64)
    has_reading = np.all(np.isfinite(mag), axis=1)
    points = mag[has_reading]
    reading_times = np.asarray(t_s, dtype=np.float64)[has_reading]
    meter = Progress(progress)
    for end in range(1, len(points) + 1, max(1, len(points) // 200)):  # a recording: replayed
        meter.update(float(reading_times[end - 1] - reading_times[0]), points[:end])
    if len(points):
        meter.update(float(reading_times[-1] - reading_times[0]), points, final=True)
    if len(points) < MIN_READINGS:
        raise CalibrationRefused(f"{len(points)} magnetometer readings, at least {MIN_READINGS} needed")
    verdicts = [fit(points, method) for method in METHODS]
    for verdict in verdicts:
        if report is not None:
            report.write(describe(verdict) + "\n")
    chosen = next((v for v in verdicts if v.accepted), None)
    if chosen is None:
        raise CalibrationRefused(verdicts[0].refusal or "no fit")
    calibration = new_calibration(mag=chosen.section)
    result = track(gyro, accel, mag, t_s=t_s, temperature_c=temperature_c,
                   calibration=calibration if base is None else [base, calibration])
    learned = result["calibration"]["gyro"].get("bias_table")
    if learned is not None:
        calibration["gyro"] = {"bias_table": learned}
        if report is not None:
            bins = learned["bins"] or ([learned["no_temperature"]] if learned.get("no_temperature") else [])
            largest = max(np.degrees(np.linalg.norm(b["bias_rad_s"])) for b in bins)
            report.write(f"gyro bias learned at rest: {len(learned['bins'])} temperature bin(s), "
                         f"largest {largest:.3f} °/s\n")
    elif report is not None:
        report.write("gyro bias: the headset was never at rest long enough to learn it (not saved)\n")
    return read_calibration(calibration if base is None else [base, calibration])


def read_stream(source: IO[str], name: str = "<stdin>", progress: Optional[IO[str]] = None) -> tuple:
    """All samples of a live CSV stream (until it ends, or Ctrl-C) as arrays, with the
    coverage shown as the readings arrive."""
    from .stream import read_samples

    rows: list = []
    points: list = []
    meter = Progress(progress)
    try:
        for row in read_samples(source, name=name):
            rows.append(row)
            if row[3] is not None:
                points.append(row[3])
                if len(points) % 50 == 0:
                    meter.update(row[0] - rows[0][0], np.asarray(points))
    except KeyboardInterrupt:
        pass
    if not rows:
        raise CalibrationRefused("the stream held no samples")
    t_s = np.array([r[0] for r in rows])
    gyro = np.array([r[1] for r in rows])
    accel = np.array([r[2] for r in rows])
    mag = np.array([r[3] if r[3] is not None else [np.nan] * 3 for r in rows])
    temperature = np.array([np.nan if r[4] is None else r[4] for r in rows])
    return t_s, gyro, accel, mag, temperature


def main(recording: str, output: str, base: Sequence[str], force: bool, quiet: bool) -> int:
    from pathlib import Path

    from .recording import check_output, read_recording

    if not recording:
        raise ValueError("the recording's file name is empty")
    check_output(output, force, [] if recording == "-" else [recording])  # before the routine, not after it
    base_source = list(base) if base else None
    if base_source is not None:
        read_calibration(base_source)  # a bad base file is reported before the routine
    if recording == "-" and not quiet:
        print("reading a live CSV stream on stdin: turn the headset through all directions, "
              "then end the stream (Ctrl-D, or Ctrl-C)", file=sys.stderr)
    if recording == "-":
        from .stream import utf8_stdin

        t_s, gyro, accel, mag, temperature_c = read_stream(utf8_stdin(), progress=None if quiet else sys.stderr)
    else:
        data = read_recording(Path(recording))
        t_s, gyro, accel, mag, temperature_c = data.t_s, data.gyro, data.accel, data.mag, data.temperature_c
        if mag is None:
            raise CalibrationRefused(f"{recording}: the recording has no magnetometer columns")
    try:
        # A live stream showed its coverage as it arrived; a recording is replayed.
        calibration = calibrate(t_s, gyro, accel, mag, temperature_c, base=base_source,
                                progress=None if quiet or recording == "-" else sys.stderr, report=sys.stdout)
    except CalibrationRefused as error:
        print(f"otolith calibrate: refused: {error}", file=sys.stderr)
        return 1
    write_calibration(output, calibration, overwrite=force, protected=[] if recording == "-" else [recording])
    print(f"→ {output}")
    return 0
