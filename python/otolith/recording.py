"""The canonical otolith CSV formats: IMU recordings in, orientations out.

Recording (input of ``otolith track``)
======================================

A UTF-8 text file of comma-separated values. The first line that is neither
blank nor a comment is the header, naming the columns::

    t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z[,mag_x,mag_y,mag_z][,temperature_c]

=================  ======  ====================================================
column             unit    meaning
=================  ======  ====================================================
t_s                s       sample time (any origin)
gyro_x/y/z         rad/s   angular rate, sensor frame
accel_x/y/z        m/s²    specific force, sensor frame (+9.81 along up at rest)
mag_x/y/z          µT      magnetic field, sensor frame (optional group)
temperature_c      °C      sensor temperature (optional)
=================  ======  ====================================================

Rules:

* Columns are found by name, so their order is free; the required ones must be
  present, ``mag_x, mag_y, mag_z`` come all three or not at all, every name
  appears once, and an unknown name is an error (a misspelt ``mag_X`` would
  otherwise silently drop the magnetometer).
* Every data row has exactly as many cells as the header.
* ``t_s``, gyro and accel cells hold finite decimal numbers.
* On a sample without a magnetometer reading the three mag cells are empty
  (all three: a row with one empty mag cell is an error). An empty
  ``temperature_c`` cell means "no reading" too.
* Blank lines and lines starting with ``#`` are ignored (use them for notes).
* Time should increase from row to row. A file where it does not is still
  read as it is: the tracker counts and skips samples whose time does not
  advance (see :attr:`Recording.n_time_not_increasing`).

Orientations (output of ``otolith track``)
==========================================

Header ``t_s,qw,qx,qy,qz`` followed by diagnostic columns. ``q`` is the
``world_from_sensor`` unit quaternion (Hamilton, w first, world = ENU). A
diagnostic given as an ``(N,)`` array is one column named after it; an
``(N, 3)`` array becomes ``<name>_x, <name>_y, <name>_z``; any other ``(N, k)``
array becomes ``<name>_0 … <name>_<k-1>``. Boolean and integer arrays are
written as integers (0/1 for booleans), missing values (NaN) as empty cells.

The writers never replace an existing file unless asked to (``overwrite=True``,
the CLI's ``--force``), and write through a temporary file in the same folder
that is renamed into place, so an interrupted run leaves no half-written file.
"""

from __future__ import annotations

import io
import os
import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, Iterable, Mapping

import numpy as np

__all__ = [
    "RecordingError",
    "Recording",
    "read_recording",
    "write_recording",
    "write_orientations",
    "atomic_write",
    "track_diagnostics",
    "track_file",
    "REQUIRED_COLUMNS",
    "MAG_COLUMNS",
    "TEMPERATURE_COLUMN",
]

REQUIRED_COLUMNS = ("t_s", "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")
MAG_COLUMNS = ("mag_x", "mag_y", "mag_z")
TEMPERATURE_COLUMN = "temperature_c"
KNOWN_COLUMNS = (*REQUIRED_COLUMNS, *MAG_COLUMNS, TEMPERATURE_COLUMN)
QUATERNION_COLUMNS = ("t_s", "qw", "qx", "qy", "qz")

_CHUNK_ROWS = 65536


class RecordingError(ValueError):
    """A recording file that does not follow the format; the message names file, line and column."""

    def __init__(self, path, message: str, line: int | None = None, column: str | None = None):
        self.path = Path(path)
        self.line = line
        self.column = column
        where = str(path)
        if line is not None:
            where += f":{line}"
        if column is not None:
            where += f": column '{column}'"
        super().__init__(f"{where}: {message}")


@dataclass
class Recording:
    """An IMU recording in SI units, sensor frame.

    ``mag`` is ``None`` when the file has no mag columns, otherwise ``(N, 3)``
    with NaN rows on samples without a reading. ``temperature_c`` is ``None``
    when the file has no such column, otherwise ``(N,)`` with NaN where empty.
    """

    t_s: np.ndarray  # (N,)
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s²
    mag: np.ndarray | None = None  # (N, 3) µT, NaN rows where absent
    temperature_c: np.ndarray | None = None  # (N,)
    path: Path | None = None

    @property
    def n_samples(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def n_time_not_increasing(self) -> int:
        """Number of samples whose time does not advance past the previous sample's."""
        if self.t_s.size < 2:
            return 0
        return int(np.count_nonzero(np.diff(self.t_s) <= 0.0))

    @property
    def rate_hz(self) -> float:
        """Median sample rate over the increasing time steps (NaN when there are none)."""
        steps = np.diff(self.t_s)
        steps = steps[steps > 0.0]
        return float(1.0 / np.median(steps)) if steps.size else float("nan")


# --------------------------------------------------------------------------- reading


def _parse_header(path: Path, cells: list[str], line: int) -> dict[str, int]:
    names = [c.strip() for c in cells]
    positions: dict[str, int] = {}
    for i, name in enumerate(names):
        if name == "":
            raise RecordingError(path, f"header cell {i + 1} is empty", line)
        if name in positions:
            raise RecordingError(path, "appears twice in the header", line, name)
        if name not in KNOWN_COLUMNS:
            raise RecordingError(
                path, f"unknown column name (known: {', '.join(KNOWN_COLUMNS)})", line, name
            )
        positions[name] = i
    missing = [c for c in REQUIRED_COLUMNS if c not in positions]
    if missing:
        raise RecordingError(path, f"header lacks required column(s) {', '.join(missing)}", line)
    mag_present = [c for c in MAG_COLUMNS if c in positions]
    if mag_present and len(mag_present) != 3:
        absent = [c for c in MAG_COLUMNS if c not in positions]
        raise RecordingError(path, f"header has {', '.join(mag_present)} but not {', '.join(absent)}", line)
    return positions


def _convert_column(path: Path, texts: np.ndarray, line_numbers: np.ndarray, name: str) -> np.ndarray:
    """Strings → floats; empty cells → NaN. Reports the first non-numeric cell."""
    stripped = np.char.strip(texts)
    empty = stripped == ""
    filled = np.where(empty, "nan", stripped)
    try:
        return filled.astype(float)
    except ValueError:
        pass
    for text, line in zip(stripped, line_numbers):  # slow path, only to locate the bad cell
        if text == "":
            continue
        try:
            float(text)
        except ValueError:
            raise RecordingError(path, f"'{text}' is not a number", int(line), name) from None
    raise RecordingError(path, "holds a cell that is not a number", None, name)  # pragma: no cover


def _split_header(path: Path, text: str):
    """Find the header line: returns (positions, n_cells, header line number, body text after it)."""
    position = 0
    number = 0
    while position < len(text):
        end = text.find("\n", position)
        if end < 0:
            end = len(text)
        number += 1
        line = text[position:end]
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            cells = line.split(",")
            return _parse_header(path, cells, number), len(cells), number, text[end + 1 :]
        position = end + 1
    raise RecordingError(path, "no header row (only blank or comment lines)")


_COMMENT_LINE = re.compile(r"^[ \t]*#.*$", re.MULTILINE)


def _parse_fast(body: str, n_cells: int):
    """C-speed parse of a well-formed body; ``None`` when anything looks off (the checked parser explains)."""
    if "#" in body:
        body = _COMMENT_LINE.sub("", body)
    if ",," in body or ",\n" in body or "\n," in body or body.startswith(",") or body.endswith(","):
        # empty cell → "nan"; two passes cover runs of empty cells (",,," → ",nan,nan,")
        body = body.replace(",,", ",nan,").replace(",,", ",nan,")
        body = body.replace(",\n", ",nan\n").replace("\n,", "\nnan,")
        if body.startswith(","):
            body = "nan" + body
        if body.endswith(","):
            body += "nan"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data" and the like
            data = np.loadtxt(io.StringIO(body), delimiter=",", dtype=float, comments=None, ndmin=2)
    except ValueError:
        return None
    if data.shape[0] == 0 or data.shape[1] != n_cells:
        return None
    return data


def _parse_checked(path: Path, text: str, positions: dict, n_cells: int, header_line: int):
    """Line-by-line parse that names the line and column of the first problem."""
    lines = text.split("\n")
    ends_with_newline = text.endswith("\n")
    if ends_with_newline:
        lines.pop()  # the empty string after the final newline
    last_index = len(lines) - 1
    row_cells: list[list[str]] = []
    row_lines: list[int] = []
    for index in range(header_line, len(lines)):
        line_text = lines[index]
        stripped = line_text.strip()
        if stripped == "" or stripped.startswith("#"):
            continue
        cells = line_text.split(",")
        number = index + 1
        if len(cells) != n_cells:
            if index == last_index and not ends_with_newline and len(cells) < n_cells:
                raise RecordingError(
                    path,
                    f"truncated last line: the file ends after {len(cells)} of {n_cells} cells "
                    "(was the recording cut off?)",
                    number,
                )
            raise RecordingError(path, f"has {len(cells)} cells, the header has {n_cells}", number)
        row_cells.append(cells)
        row_lines.append(number)
    if not row_cells:
        raise RecordingError(path, "has a header but no samples", header_line)

    n = len(row_cells)
    line_numbers = np.asarray(row_lines)
    data = np.empty((n, n_cells))
    for start in range(0, n, _CHUNK_ROWS):
        block = np.array(row_cells[start : start + _CHUNK_ROWS], dtype=str)
        block_lines = line_numbers[start : start + _CHUNK_ROWS]
        for name, j in positions.items():
            data[start : start + block.shape[0], j] = _convert_column(path, block[:, j], block_lines, name)
    return data, line_numbers


def _validate(path: Path, positions: dict, data: np.ndarray, line_numbers) -> None:
    """Raise for the first invalid cell; with ``line_numbers=None`` raise a bare ``_Invalid`` instead."""

    def fail(row: int, column: str, message: str):
        if line_numbers is None:
            raise _Invalid()
        raise RecordingError(path, message, int(line_numbers[row]), column)

    for name in REQUIRED_COLUMNS:
        values = data[:, positions[name]]
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            what = "is empty" if np.isnan(values[i]) else f"holds {values[i]!r}"
            fail(i, name, f"{what}; this column needs a finite number on every row")
    if MAG_COLUMNS[0] in positions:
        mag = data[:, [positions[c] for c in MAG_COLUMNS]]
        finite = np.isfinite(mag)
        nan = np.isnan(mag)
        partial = ~(finite.all(axis=1) | nan.all(axis=1))
        if partial.any():
            i = int(np.argmax(partial))
            j = int(np.argmax(~finite[i])) if finite[i].any() else int(np.argmax(~nan[i]))
            fail(i, MAG_COLUMNS[j], "mag_x, mag_y, mag_z must be all empty (no reading) or all finite numbers")
    if TEMPERATURE_COLUMN in positions:
        bad = np.isinf(data[:, positions[TEMPERATURE_COLUMN]])
        if bad.any():
            fail(int(np.argmax(bad)), TEMPERATURE_COLUMN, "holds an infinite value")


class _Invalid(Exception):
    pass


def read_recording(path) -> Recording:
    """Read a recording CSV (format in this module's docstring).

    Raises :class:`RecordingError` (a ``ValueError``) naming the file, line and
    column of the first problem, and ``FileNotFoundError`` when there is no file.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: recording not found") from None
    except IsADirectoryError:
        raise RecordingError(path, "is a folder, expected a CSV file") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise RecordingError(path, f"not UTF-8 text (byte {exc.start})", line) from None
    del raw
    if text.strip() == "":
        raise RecordingError(path, "empty file (expected a header row and samples)")
    if "\r" in text:
        text = text.replace("\r\n", "\n")

    positions, n_cells, header_line, body = _split_header(path, text)
    data = _parse_fast(body, n_cells)
    del body
    if data is not None:
        try:
            _validate(path, positions, data, None)
        except _Invalid:
            data = None
    if data is None:  # something is wrong or unusual: the checked parser finds and names it
        data, line_numbers = _parse_checked(path, text, positions, n_cells, header_line)
        _validate(path, positions, data, line_numbers)

    def columns(names):
        return np.ascontiguousarray(data[:, [positions[c] for c in names]])

    return Recording(
        t_s=np.ascontiguousarray(data[:, positions["t_s"]]),
        gyro=columns(REQUIRED_COLUMNS[1:4]),
        accel=columns(REQUIRED_COLUMNS[4:7]),
        mag=columns(MAG_COLUMNS) if MAG_COLUMNS[0] in positions else None,
        temperature_c=(np.ascontiguousarray(data[:, positions[TEMPERATURE_COLUMN]])
                       if TEMPERATURE_COLUMN in positions else None),
        path=path,
    )


# --------------------------------------------------------------------------- writing


def atomic_write(path, write: Callable[[IO], None], overwrite: bool = False, protected: Iterable = (),
                 binary: bool = False) -> Path:
    """Create ``path`` through a temporary file in the same folder, renamed into place.

    ``write(handle)`` fills the temporary file (text, UTF-8, ``\\n`` line ends,
    or bytes when ``binary``). An existing ``path`` is never replaced unless
    ``overwrite`` is true (``FileExistsError`` suggesting ``--force``), and a
    path that is the same file as one in ``protected`` (e.g. the input) is
    refused even then. On any error the temporary file is removed and
    ``path`` is left as it was.
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder, expected a file name")
    for other in protected:
        other = Path(other)
        if other.exists() and path.exists() and os.path.samefile(path, other):
            raise FileExistsError(f"{path}: is the input file; refusing to write over it (choose another output)")
    exists_message = f"{path}: file exists; not replacing it (use --force to overwrite)"
    if path.exists() and not overwrite:
        raise FileExistsError(exists_message)
    parent = path.parent
    if not parent.is_dir():
        raise FileNotFoundError(f"{path}: folder {parent} does not exist")

    descriptor, temp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    try:
        if binary:
            handle = os.fdopen(descriptor, "wb")
        else:
            handle = os.fdopen(descriptor, "w", encoding="utf-8", newline="\n")
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temp_name, 0o666 & ~_umask())
        if overwrite:
            os.replace(temp_name, path)
        else:
            try:  # a hard link fails if the file appeared meanwhile: never replace it
                os.link(temp_name, path)
            except FileExistsError:
                raise FileExistsError(exists_message) from None
            except OSError:  # file system without hard links
                if path.exists():
                    raise FileExistsError(exists_message) from None
                os.replace(temp_name, path)
            else:
                os.unlink(temp_name)
    except BaseException:
        try:
            os.unlink(temp_name)
        except FileNotFoundError:
            pass
        raise
    return path


def _write_csv(path, header: list[str], columns: list[np.ndarray], overwrite: bool, protected: Iterable = (),
               integer: Iterable[bool] = ()) -> Path:
    matrix = np.column_stack(columns)
    has_nan = bool(np.isnan(matrix).any())
    integer = list(integer)
    integer += [False] * (len(columns) - len(integer))
    # repr: the shortest text that reads back to the same float; %d for integer and boolean columns
    row_format = ",".join("%d" if is_integer else "%r" for is_integer in integer)

    def write(handle) -> None:
        handle.write(",".join(header) + "\n")
        for start in range(0, matrix.shape[0], _CHUNK_ROWS):
            chunk = "\n".join([row_format % tuple(row) for row in matrix[start : start + _CHUNK_ROWS].tolist()])
            if has_nan:
                chunk = chunk.replace("nan", "")  # NaN → empty cell ("nan" is in no other number's text)
            handle.write(chunk + "\n")

    return atomic_write(path, write, overwrite=overwrite, protected=protected)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _column(values, n: int, name: str, width: int | None = None) -> np.ndarray:
    array = np.asarray(values)
    if array.dtype == bool:
        array = array.astype(float)
    try:
        array = array.astype(float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric") from None
    if array.shape[0:1] != (n,):
        raise ValueError(f"{name} has {array.shape[0] if array.ndim else 0} rows, t_s has {n}")
    if width is not None and array.shape != (n, width):
        raise ValueError(f"{name} must be ({n}, {width}), got {array.shape}")
    if array.ndim > 2:
        raise ValueError(f"{name} must be (N,) or (N, k), got {array.shape}")
    return array


def _check_name(name: str, taken: set) -> None:
    if not isinstance(name, str) or not name or any(c in name for c in ',"\n\r') or name != name.strip():
        raise ValueError(f"diagnostic name {name!r} is not usable as a CSV column name")
    if name in taken:
        raise ValueError(f"diagnostic column {name!r} clashes with another column")
    taken.add(name)


def write_orientations(path, t_s, quat_wxyz, diagnostics: Mapping[str, np.ndarray] | None = None,
                       overwrite: bool = False, protected: Iterable = ()) -> Path:
    """Write ``t_s,qw,qx,qy,qz,<diagnostic columns>`` to ``path``.

    ``quat_wxyz`` is ``(N, 4)`` ``world_from_sensor``. Refuses to replace an
    existing file unless ``overwrite`` is true (``FileExistsError`` suggesting
    ``--force``), and always refuses to write over any file in ``protected``
    (pass the input recording). Written atomically.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t_s must be (N,), got {t.shape}")
    n = t.shape[0]
    quat = _column(quat_wxyz, n, "quat_wxyz", 4)
    header = list(QUATERNION_COLUMNS)
    columns = [t, *quat.T]
    integer = [False] * len(columns)
    taken = set(header)
    for name, values in (diagnostics or {}).items():
        is_integer = np.asarray(values).dtype.kind in "biu"
        array = _column(values, n, f"diagnostic {name!r}")
        if array.ndim == 1:
            _check_name(name, taken)
            header.append(name)
            columns.append(array)
            integer.append(is_integer)
            continue
        suffixes = ("x", "y", "z") if array.shape[1] == 3 else [str(k) for k in range(array.shape[1])]
        for k, suffix in enumerate(suffixes):
            _check_name(f"{name}_{suffix}", taken)
            header.append(f"{name}_{suffix}")
            columns.append(array[:, k])
            integer.append(is_integer)
    return _write_csv(path, header, columns, overwrite, protected, integer)


def write_recording(path, t_s, gyro, accel, mag=None, temperature_c=None, overwrite: bool = False) -> Path:
    """Write a recording CSV that :func:`read_recording` reads back exactly.

    ``mag`` rows that are NaN are written as empty cells (no reading on that
    sample); a row with only some NaN cells is refused.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t_s must be (N,), got {t.shape}")
    n = t.shape[0]
    gyro = _column(gyro, n, "gyro", 3)
    accel = _column(accel, n, "accel", 3)
    for name, array in (("t_s", t[:, None]), ("gyro", gyro), ("accel", accel)):
        if not np.isfinite(array).all():
            raise ValueError(f"{name} holds non-finite values; the format needs finite numbers there")
    header = list(REQUIRED_COLUMNS)
    columns = [t, *gyro.T, *accel.T]
    if mag is not None:
        mag = _column(mag, n, "mag", 3)
        nan = np.isnan(mag)
        if (nan.any(axis=1) & ~nan.all(axis=1)).any() or np.isinf(mag).any():
            raise ValueError("mag rows must be all finite or all NaN (no reading)")
        header += list(MAG_COLUMNS)
        columns += list(mag.T)
    if temperature_c is not None:
        temperature = _column(temperature_c, n, "temperature_c")
        if temperature.ndim != 1:
            raise ValueError(f"temperature_c must be (N,), got {temperature.shape}")
        header.append(TEMPERATURE_COLUMN)
        columns.append(temperature)
    return _write_csv(path, header, columns, overwrite)


# --------------------------------------------------------------------------- glue for ``otolith track``


def track_diagnostics(result: Mapping, n: int) -> dict:
    """The per-sample arrays of a tracker result (length ``n``), except the quaternions, in result order."""
    out = {}
    for name, value in result.items():
        if name == "quaternions" or isinstance(value, Mapping):
            continue
        array = np.asarray(value)
        if array.ndim in (1, 2) and array.shape[0] == n and array.dtype.kind in "biuf":
            out[name] = array
    return out


def track_file(input_path, output_path, track: Callable, params=None, overwrite: bool = False) -> dict:
    """Read a recording, run ``track`` on it, write the orientations; returns the tracker result.

    ``track`` is ``otolith.track`` (or anything with its signature: ``track(gyro,
    accel, mag, t_s=..., temperature_c=..., params=...)`` returning a dict with
    ``quaternions`` and per-sample diagnostics). The output never replaces an
    existing file unless ``overwrite``, and never the input file.
    """
    input_path = Path(input_path)
    output_path = Path(output_path)
    # check the output before the (possibly long) run, and again when writing
    if output_path.exists() and not overwrite:
        raise FileExistsError(f"{output_path}: file exists; not replacing it (use --force to overwrite)")
    if output_path.exists() and os.path.samefile(output_path, input_path):
        raise FileExistsError(f"{output_path}: is the input file; refusing to write over it (choose another output)")
    recording = read_recording(input_path)
    result = track(recording.gyro, recording.accel, recording.mag, t_s=recording.t_s,
                   temperature_c=recording.temperature_c, params=params)
    write_orientations(output_path, recording.t_s, result["quaternions"],
                       track_diagnostics(result, recording.n_samples), overwrite=overwrite, protected=[input_path])
    return result
