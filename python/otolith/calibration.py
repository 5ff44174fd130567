"""Device calibration files: read, merge, write; the Tracker that saves and loads them.

A device calibration file (``docs/calibration-format.md``) is JSON holding what is known
about one IMU: magnetometer hard and soft iron, gyro scale and bias table, accelerometer
offset. Its format and every check live in the Rust core
(``otolith::device_calibration``); this module only moves text between files and the
core.

A *source* is a path (``str`` or ``os.PathLike``), a dict (the parsed JSON), the JSON text
itself (a ``str`` that starts with ``{``, as :func:`otolith.simulate` returns its
``factory_calibration``), or a list of sources: later ones add to and override earlier
ones, section by section (``mag``, ``gyro.scale``, ``gyro.bias_table``, ``accel``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable, Union

from . import _otolith
from .recording import atomic_write

Source = Union[str, "os.PathLike[str]", dict, Iterable[Any]]


def _texts(source: Source) -> tuple[list[str], list[str]]:
    """(JSON texts, names for messages) of ``source``, flattened in order."""
    if isinstance(source, dict):
        return [json.dumps(source)], ["calibration"]
    if isinstance(source, (bytes, bytearray)):
        raise TypeError("a calibration is a path, a dict, its JSON text (str) or a list of them, got bytes: decode it")
    if isinstance(source, str) and source.lstrip().startswith("{"):
        return [source], ["calibration"]
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            # utf-8-sig: a byte-order mark (an editor's) is not the JSON's first character.
            text = path.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a device calibration (not UTF-8 text)") from None
        except FileNotFoundError:
            raise FileNotFoundError(f"{path}: calibration file not found") from None
        except IsADirectoryError:
            raise IsADirectoryError(f"{path}: is a folder, expected a calibration file") from None
        return [text], [str(path)]
    texts: list[str] = []
    names: list[str] = []
    try:
        items = list(source)
    except TypeError:
        raise TypeError("a calibration is a path, a dict, its JSON text or a list of them, "
                        f"got {type(source).__name__}") from None
    for item in items:
        more_texts, more_names = _texts(item)
        texts += more_texts
        names += more_names
    return texts, names


def calibration_json(source: Source) -> str:
    """The merged, validated calibration of ``source`` as JSON text. Raises ``ValueError``
    naming the file and the field of the first bad value."""
    texts, names = _texts(source)
    return _otolith.merge_calibrations(texts, names)


def read_calibration(source: Source) -> dict:
    """The merged, validated calibration of ``source`` as a dict."""
    return json.loads(calibration_json(source))


def new_calibration(**sections: Any) -> dict:
    """A calibration dict of this format and version holding ``sections`` (``mag``, ``gyro``,
    ``accel``)."""
    return {"format": _otolith.CALIBRATION_FORMAT, "version": _otolith.CALIBRATION_VERSION, **sections}


def write_calibration(path, calibration: Source, overwrite: bool = False, protected: Iterable = ()) -> Path:
    """Writes ``calibration`` (validated) to ``path``; an existing file is replaced only with
    ``overwrite`` (and only a regular file), never one of ``protected`` (the inputs)."""
    text = calibration_json(calibration) + "\n"
    return atomic_write(path, lambda handle: handle.write(text), overwrite=overwrite, protected=protected)


class Tracker(_otolith.Tracker):
    """A head tracker fed one sample at a time (see ``otolith._otolith.Tracker``), which
    also saves and loads its device calibration."""

    def calibration(self) -> dict:
        """The device calibration in use: gyro scale, the bias table learned so far,
        accelerometer offset, and the magnetometer calibration once loaded or accepted."""
        return json.loads(self.calibration_json())

    def save_calibration(self, path=None, overwrite: bool = False) -> dict:
        """Returns the calibration in use and, given ``path``, writes it there (an existing
        file only with ``overwrite``), so that the next session starts from what this one
        learned."""
        calibration = self.calibration()
        if path is not None:
            write_calibration(path, calibration, overwrite=overwrite)
        return calibration

    def load_calibration(self, source: Source) -> None:
        """Loads a calibration (path, dict or list of them). Each section it holds replaces
        the tracker's; on error nothing changes and ``ValueError`` names the field."""
        self.load_calibration_json(calibration_json(source))


# Saving what a live session learned (docs/calibration-format.md, "What a session learned").


def kept_better(saved, learned: dict) -> dict:
    """The calibration to save over ``saved`` (a dict, or None for no file) after a session
    that learned ``learned``: the core's rule (``DeviceCalibration::improved_by``): the
    better magnetometer section (by fit coverage, then residual), the bias table merged per
    temperature bin, and ``saved``'s other sections (gyro scale, accelerometer offset) as
    they were — a session does not learn those."""
    saved_json = None if saved is None else json.dumps(saved)
    return json.loads(_otolith.improve_calibration(saved_json, json.dumps(learned)))


class CalibrationFile:
    """Where a live session saves what it learned: ``save(json_text)`` merges it into the
    file (:func:`kept_better`) and writes it atomically when that changes it. The file is
    checked on construction: it must be absent or a regular file holding a valid device
    calibration, in a writable folder, and not one of ``protected`` (the inputs)."""

    def __init__(self, path, protected: Iterable = ()):
        from .recording import check_output

        self.protected = list(protected)
        # Every output's checks, now rather than at the end of a session (the save's
        # `atomic_write` makes them again); an existing calibration is what it merges into.
        self.path = check_output(path, overwrite=True, protected=self.protected, what="--save-calibration")
        self.saved = read_calibration(self.path) if self.path.exists() else None
        folder = self.path.parent
        if not os.access(folder, os.W_OK | os.X_OK):
            raise PermissionError(f"--save-calibration {self.path}: folder {folder} is not writable")
        self.writes = 0

    def save(self, learned_json: str) -> bool:
        """Merges the learned calibration in; writes the file if that changed it. Returns
        whether it wrote."""
        merged = read_calibration(kept_better(self.saved, json.loads(learned_json)))
        if merged == self.saved:
            return False
        write_calibration(self.path, merged, overwrite=True, protected=self.protected)
        self.saved = merged
        self.writes += 1
        return True
