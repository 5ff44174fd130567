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

from . import Tracker, _otolith
from .recording import RecordingError, layout


def read_samples(source: IO[str], *, name: str = "<stdin>", errors: IO[str] = sys.stderr,
                 on_header: Optional[Callable[[], None]] = None, malformed: Optional[list] = None) -> Iterator[tuple]:
    """The samples of a CSV stream as they arrive, ``(t_s, gyro, accel, mag, temperature_c)``.
    A malformed data line is reported on ``errors`` (with its line number), counted in
    ``malformed[0]`` and skipped; ``on_header()`` is called once the header is read. Raises
    ``RecordingError`` for a bad header or a stream that ends before one."""
    parser = None
    for number, line in enumerate(source, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        try:
            if not line.isascii():
                _check_utf8(line)
            if parser is None:
                parser = layout(line)
                if on_header is not None:
                    on_header()
                continue
            sample = parser.parse_line(line)
        except _otolith.RecordingFormatError as error:
            message, _, column = error.args
            if parser is None:
                raise RecordingError(name, message, number, column) from None
            if malformed is not None:
                malformed[0] += 1
            where = f" column '{column}':" if column else ""
            errors.write(f"{name}:{number}: skipped:{where} {message}\n")
            continue
        yield sample
    if parser is None:
        raise RecordingError(name, "the stream ended before a header line")


def _check_utf8(line: str) -> None:
    """Raises the format's error for a line read from bytes that are not UTF-8 (decoded by
    :func:`utf8_stdin` with ``surrogateescape``, whose stand-ins cannot be encoded back)."""
    try:
        line.encode("utf-8")
    except UnicodeEncodeError as error:
        # error.start counts characters; the user's bytes are counted in bytes.
        byte = len(line[:error.start].encode("utf-8", errors="surrogateescape")) + 1
        raise _otolith.RecordingFormatError(f"not UTF-8 text (byte {byte} of the line)", None,
                                            None) from None


def utf8_stdin() -> IO[str]:
    """stdin as the recording format reads it: UTF-8 whatever the locale, and a line of
    other bytes (line noise on a serial link) decoded to stand-ins, reported as that line's
    error by :func:`read_samples`, where a strict decoder would end the stream."""
    if sys.stdin is None:  # started with stdin closed (`<&-`)
        raise ValueError("stdin is closed: nothing to read (give a file, or pipe the stream in)")
    if hasattr(sys.stdin, "reconfigure"):  # not a replaced stdin (a test's StringIO: text already)
        sys.stdin.reconfigure(encoding="utf-8", errors="surrogateescape")
    return sys.stdin


def track_stream(source: IO[str], sink: IO[str], *, params: Optional[dict] = None,
                 predict_s: Optional[float] = None, name: str = "<stdin>", errors: IO[str] = sys.stderr,
                 calibration: Any = None) -> dict:
    """Tracks ``source`` line by line into ``sink``; returns the tracker's counts plus
    ``malformed_lines``. ``calibration``: a device calibration (path, dict or list of them)."""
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
