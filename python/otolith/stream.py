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

from . import Tracker, _otolith
from .recording import RecordingError, layout


def track_stream(source: IO[str], sink: IO[str], *, params: Optional[dict] = None,
                 predict_s: Optional[float] = None, name: str = "<stdin>", errors: IO[str] = sys.stderr) -> dict:
    """Tracks ``source`` line by line into ``sink``; returns the tracker's counts plus
    ``malformed_lines``."""
    tracker = Tracker(params)
    parser = None
    malformed = 0
    for number, line in enumerate(source, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        try:
            if parser is None:
                parser = layout(line)
                header = "t_s,qw,qx,qy,qz" + (",pw,px,py,pz" if predict_s is not None else "")
                sink.write(header + "\n")
                sink.flush()
                continue
            t_s, gyro, accel, mag, temperature_c = parser.parse_line(line)
        except _otolith.RecordingFormatError as error:
            message, _, column = error.args
            if parser is None:
                raise RecordingError(name, message, number, column) from None
            malformed += 1
            where = f" column '{column}':" if column else ""
            errors.write(f"{name}:{number}: skipped:{where} {message}\n")
            continue
        q, _, _ = tracker.update(t_s, gyro, accel, mag, temperature_c)
        row = [t_s, *q]
        if predict_s is not None:
            row += tracker.predict(predict_s)[0]
        sink.write(",".join("nan" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")
        sink.flush()
    if parser is None:
        raise RecordingError(name, "the stream ended before a header line")
    return {**tracker.counts, "malformed_lines": malformed}
