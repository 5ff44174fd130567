"""Live tracking: a CSV stream in (stdin, a pipe from a serial device), orientations out.

``otolith track - -o -`` reads the recording format of ``docs/recording-format.md`` one line
at a time and writes ``t_s,qw,qx,qy,qz`` (plus ``pw,px,py,pz`` with ``--predict S``: where
the head will be S seconds later) for each sample as soon as it is computed, flushed, so
it can drive a renderer or opentrack through a pipe.

The header must come first. A malformed data line is reported on stderr (with its line
number), counted and skipped: a live stream goes on.
"""

from __future__ import annotations

import math
import sys
from typing import IO, Any, Callable, Iterator, Optional

from . import Tracker
from .recording import MAG_COLUMNS, TEMPERATURE_COLUMN, RecordingError, _parse_header


def _cell(cells: list[str], index: Optional[int]) -> Optional[float]:
    if index is None or index >= len(cells) or cells[index].strip() == "":
        return None
    return float(cells[index])


def read_samples(source: IO[str], *, name: str = "<stdin>", errors: IO[str] = sys.stderr,
                 on_header: Optional[Callable[[], None]] = None, malformed: Optional[list] = None) -> Iterator[tuple]:
    """The samples of a CSV stream as they arrive: ``(t_s, gyro, accel, mag or None,
    temperature_c or None)``. A malformed data line is reported on ``errors``, counted in
    ``malformed[0]`` and skipped; ``on_header`` is called once the header has been read.
    Raises ``RecordingError`` when the stream ends before a header."""
    positions = None
    for number, line in enumerate(source, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        cells = text.split(",")
        if positions is None:
            positions = _parse_header(name, cells, number)
            if on_header is not None:
                on_header()
            continue
        try:
            if len(cells) != len(positions):
                raise ValueError(f"{len(cells)} cells, the header has {len(positions)}")
            t_s = float(cells[positions["t_s"]])
            gyro = [float(cells[positions[f"gyro_{a}"]]) for a in "xyz"]
            accel = [float(cells[positions[f"accel_{a}"]]) for a in "xyz"]
            mag_values = [_cell(cells, positions.get(c)) for c in MAG_COLUMNS]
            if any(v is None for v in mag_values) and not all(v is None for v in mag_values):
                raise ValueError("mag cells must be all present or all empty")
            mag = None if mag_values[0] is None else mag_values
            temperature_c = _cell(cells, positions.get(TEMPERATURE_COLUMN))
        except ValueError as error:
            if malformed is not None:
                malformed[0] += 1
            errors.write(f"{name}:{number}: skipped: {error}\n")
            continue
        yield t_s, gyro, accel, mag, temperature_c
    if positions is None:
        raise RecordingError(name, "the stream ended before a header line")


def track_stream(source: IO[str], sink: IO[str], *, params: Optional[dict] = None,
                 predict_s: Optional[float] = None, name: str = "<stdin>", errors: IO[str] = sys.stderr,
                 calibration: Any = None) -> dict:
    """Tracks ``source`` line by line into ``sink``; returns the tracker's counts plus
    ``malformed_lines``. ``calibration``: a device calibration source (path, dict, list)."""
    tracker = Tracker(params)
    if calibration is not None:
        tracker.load_calibration(calibration)
    malformed = [0]

    def header() -> None:
        sink.write("t_s,qw,qx,qy,qz" + (",pw,px,py,pz" if predict_s is not None else "") + "\n")
        sink.flush()

    for t_s, gyro, accel, mag, temperature_c in read_samples(source, name=name, errors=errors, on_header=header,
                                                             malformed=malformed):
        q, _, _ = tracker.update(t_s, gyro, accel, mag, temperature_c)
        row = [t_s, *q]
        if predict_s is not None:
            row += tracker.predict(predict_s)[0]
        sink.write(",".join("nan" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
        sink.flush()
    return {**tracker.counts, "malformed_lines": malformed[0]}
