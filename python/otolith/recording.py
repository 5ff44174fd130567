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
* A cell is a plain decimal or scientific number, ``nan``, or empty; ``t_s``,
  gyro and accel cells hold finite numbers.
* On a sample without a magnetometer reading the three mag cells are empty
  (all three: a row with one empty mag cell is an error). An empty
  ``temperature_c`` cell means "no reading" too.
* Every line ends with a newline, the last one included (a cut-off last line
  is refused).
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

import os
import stat
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, Iterable, Mapping, Optional

import numpy as np

from . import _otolith

__all__ = [
    "RecordingError",
    "Recording",
    "read_recording",
    "write_recording",
    "write_orientations",
    "atomic_write",
    "check_output",
    "layout",
    "track_file",
    "REQUIRED_COLUMNS",
    "MAG_COLUMNS",
    "TEMPERATURE_COLUMN",
]

# The format's columns, named once (in the core, ``otolith::recording::Column``).
KNOWN_COLUMNS = tuple(_otolith.recording_columns())
REQUIRED_COLUMNS = KNOWN_COLUMNS[:7]
MAG_COLUMNS = KNOWN_COLUMNS[7:10]
TEMPERATURE_COLUMN = KNOWN_COLUMNS[10]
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


def _check_name_given(path) -> None:
    if not os.fspath(path):
        raise ValueError("the recording's file name is empty")  # Path("") would be the current folder


@contextmanager
def _format_errors(path):
    """The binding's ``RecordingFormatError(message, line, column)`` as a :class:`RecordingError` of ``path``."""
    try:
        yield
    except _otolith.RecordingFormatError as error:
        message, line, column = error.args
        raise RecordingError(path, message, line, column) from None
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: recording not found") from None


def read_recording(path) -> Recording:
    """Read a recording CSV (format in this module's docstring), in Rust.

    Raises :class:`RecordingError` (a ``ValueError``) naming the file, line and
    column of the first problem, and ``FileNotFoundError`` when there is no file.
    """
    _check_name_given(path)
    path = Path(path)
    with _format_errors(path):
        arrays = _otolith.read_recording(os.fspath(path))
    return Recording(**arrays, path=path)


def layout(header: str):
    """The columns of a recording from its header line, for ``.parse_line(line)`` on each data line
    (the live stream's reader; the same parser as :func:`read_recording`)."""
    return _otolith.RecordingLayout(header)


# --------------------------------------------------------------------------- writing


_KINDS = ((stat.S_ISLNK, "symbolic link"), (stat.S_ISFIFO, "FIFO (named pipe)"), (stat.S_ISCHR, "device"),
          (stat.S_ISBLK, "device"), (stat.S_ISSOCK, "socket"))


def check_output(path, overwrite: bool = False, protected: Iterable = (), what: Optional[str] = None) -> Path:
    """Raise unless ``path`` may be created, or (with ``overwrite``) replaced: only a regular file
    is ever replaced — never a folder, device, FIFO, socket or symbolic link, nor a file in ``protected``.
    ``what``: the option that names the file (``--sink``), put before it in the messages."""
    if not os.fspath(path):
        raise ValueError(f"{what + ': ' if what else ''}the output file name is empty")  # Path("") is the current folder
    path = Path(path)
    name = f"{what} {path}" if what else f"{path}"
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    if mode is not None:
        if stat.S_ISDIR(mode):
            raise IsADirectoryError(f"{name}: is a directory (a folder), expected a file name")
        for test, kind in _KINDS:
            if test(mode):
                raise FileExistsError(f"{name}: is a {kind}, not a regular file; refusing to replace it")
        for other in protected:
            if Path(other).exists() and os.path.samefile(path, other):
                raise FileExistsError(f"{name}: is the input file; refusing to write over it (choose another output)")
        if not overwrite:
            raise FileExistsError(f"{name}: file exists; not replacing it (use --force to overwrite)")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"{name}: folder {path.parent} does not exist")
    return path


@contextmanager
def _temporary_beside(path, overwrite: bool, protected: Iterable):
    """Yields ``(descriptor, name)`` of a new temporary file in ``path``'s folder; on success it is
    renamed to ``path`` (see :func:`atomic_write`), on any error or signal it is removed."""
    path = check_output(path, overwrite, protected)
    try:
        descriptor, temp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as error:  # a folder one cannot create files in (read-only, /proc, full)
        raise type(error)(error.errno, f"cannot create a file in {path.parent or '.'} ({error.strerror})",
                          str(path)) from None
    try:
        yield descriptor, temp_name
        os.chmod(temp_name, 0o666 & ~_umask())
        check_output(path, overwrite, protected)  # again: the run may have been long
        if overwrite:
            os.replace(temp_name, path)
        else:
            exists_message = f"{path}: file exists; not replacing it (use --force to overwrite)"
            try:  # a hard link fails if the file appeared meanwhile: never replace it
                os.link(temp_name, path)
            except FileExistsError:
                raise FileExistsError(exists_message) from None
            except OSError:  # file system without hard links
                if os.path.lexists(path):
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


def atomic_write(path, write: Callable[[IO], None], overwrite: bool = False, protected: Iterable = (),
                 binary: bool = False) -> Path:
    """Create ``path`` through a temporary file in the same folder, renamed into place.

    ``write(handle)`` fills the temporary file (text, UTF-8, ``\\n`` line ends,
    or bytes when ``binary``). An existing ``path`` is never replaced unless
    ``overwrite`` is true (``FileExistsError`` suggesting ``--force``), and then
    only if it is a regular file (see :func:`check_output`); a path that is the
    same file as one in ``protected`` (e.g. the input) is refused even then. On
    any error, or SIGTERM in the CLI, the temporary file is removed and ``path``
    is left as it was.
    """
    with _temporary_beside(path, overwrite, protected) as (descriptor, _):
        if binary:
            handle = os.fdopen(descriptor, "wb")
        else:
            handle = os.fdopen(descriptor, "w", encoding="utf-8", newline="\n")
        with handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
    return Path(path)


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


def track_file(input_path, output_path, params=None, overwrite: bool = False, predict_s: float | None = None,
               position: str | None = None, no_mag: bool = False,
               progress: Callable[[int, int], None] | None = None, calibration=None) -> dict:
    """Track a recording CSV into an orientation CSV, streaming in Rust (bounded memory); returns the counts.

    Columns: ``t_s,qw,qx,qy,qz``, then ``pw,px,py,pz`` (where the head will be
    ``predict_s`` later) with ``predict_s``, ``position_x,_y,_z`` (m) with a
    position model (``position`` or ``params['position']``), then the per-sample
    diagnostics. ``calibration``: a device calibration (path, dict or list of them,
    ``otolith.calibration``). ``output_path`` ``"-"`` writes stdout; a file is written
    atomically and never replaces an existing one unless ``overwrite``, nor the
    input. ``progress(bytes_read, total_bytes)`` is called now and then.
    """
    _check_name_given(input_path)
    input_path = Path(input_path)
    from .calibration import calibration_json

    options = dict(params=None if params is None else dict(params), predict_s=predict_s, position=position,
                   no_mag=no_mag, progress=progress,
                   calibration=None if calibration is None else calibration_json(calibration))
    if str(output_path) == "-":
        with _format_errors(input_path):
            return _otolith.track_recording(os.fspath(input_path), None, **options)
    # Only the recording's errors are the recording's: a missing output folder is reported
    # as the output's, not as "recording not found".
    with _temporary_beside(output_path, overwrite, [input_path]) as (descriptor, temp_name):
        os.close(descriptor)
        with _format_errors(input_path):
            counts = _otolith.track_recording(os.fspath(input_path), temp_name, output_name=str(output_path),
                                              **options)
        with open(temp_name, "rb") as written:
            os.fsync(written.fileno())
    return counts
