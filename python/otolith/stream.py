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
from typing import IO, Optional

from . import Tracker
from .recording import MAG_COLUMNS, TEMPERATURE_COLUMN, RecordingError, _parse_header


def _cell(cells: list[str], index: Optional[int]) -> Optional[float]:
    if index is None or index >= len(cells) or cells[index].strip() == "":
        return None
    return float(cells[index])


def track_stream(source: IO[str], sink: IO[str], *, params: Optional[dict] = None,
                 predict_s: Optional[float] = None, name: str = "<stdin>", errors: IO[str] = sys.stderr) -> dict:
    """Tracks ``source`` line by line into ``sink``; returns the tracker's counts plus
    ``malformed_lines``."""
    tracker = Tracker(params)
    positions = None
    malformed = 0
    for number, line in enumerate(source, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        cells = text.split(",")
        if positions is None:
            positions = _parse_header(name, cells, number)
            header = "t_s,qw,qx,qy,qz" + (",pw,px,py,pz" if predict_s is not None else "")
            sink.write(header + "\n")
            sink.flush()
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
            malformed += 1
            errors.write(f"{name}:{number}: skipped: {error}\n")
            continue
        q, _, _ = tracker.update(t_s, gyro, accel, mag, temperature_c)
        row = [t_s, *q]
        if predict_s is not None:
            row += tracker.predict(predict_s)[0]
        sink.write(",".join("nan" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
        sink.flush()
    if positions is None:
        raise RecordingError(name, "the stream ended before a header line")
    return {**tracker.counts, "malformed_lines": malformed}
