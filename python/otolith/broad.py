"""Reader for the BROAD benchmark trials.

BROAD (Laidig, Caruso, Cereatti, Seel, "BROAD - A Benchmark for Robust Inertial
Orientation Estimation", Data 6(7), 2021, doi:10.3390/data6070072, CC BY 4.0)
ships each trial as a MATLAB v5 ``.mat`` file and as an ``.hdf5`` file with the
same fields:

==============  =======  ===================================================
field           shape    meaning
==============  =======  ===================================================
imu_gyr         N × 3    angular rate, rad/s, sensor frame
imu_acc         N × 3    specific force, m/s², sensor frame
imu_mag         N × 3    magnetic field, µT, sensor frame
opt_quat        N × 4    optical reference, w x y z, world_from_sensor, ENU;
                         NaN rows where the markers were lost
opt_pos         N × 3    optical reference position, m
sampling_rate   1 × 1    Hz (a root attribute in the ``.hdf5`` files)
movement        N × 1    samples that the error metric counts
                         (uint8 in ``.mat``, bool in ``.hdf5``)
==============  =======  ===================================================

``trials.json`` (next to the data files) lists all 39 trials and the groups
each belongs to. A folder may hold only some of the files: :func:`list_trials`
returns the available trials and the names of the missing ones, so a caller can
report them and go on with the rest.

The data files are reference data: read them where they are (``OTOLITH_BROAD``
or ``../shared/broad``), never copy them into the repository.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "BroadFormatError",
    "Trial",
    "TrialInfo",
    "TrialIndex",
    "load_trial",
    "load_index",
    "list_trials",
    "default_data_dir",
    "DATA_EXTENSIONS",
    "ENV_VAR",
]

ENV_VAR = "OTOLITH_BROAD"
DATA_EXTENSIONS = (".mat", ".hdf5", ".h5")
TRIALS_JSON = "trials.json"

# field name in the file -> (attribute of Trial, number of columns)
_ARRAY_FIELDS = {
    "imu_gyr": ("gyro", 3),
    "imu_acc": ("accel", 3),
    "imu_mag": ("mag", 3),
    "opt_quat": ("quat_ref", 4),
    "opt_pos": ("pos_ref", 3),
}
_REQUIRED_FIELDS = (*_ARRAY_FIELDS, "sampling_rate", "movement")


class BroadFormatError(ValueError):
    """A BROAD data file or ``trials.json`` that cannot be read; the message names the file and field."""


@dataclass
class Trial:
    """One BROAD trial, in otolith's units and conventions.

    ``quat_ref`` is ``world_from_sensor`` (world = ENU), w first, with NaN rows
    where the optical reference is missing. ``movement`` marks the samples the
    error metric counts.
    """

    name: str
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s²
    mag: np.ndarray  # (N, 3) µT
    quat_ref: np.ndarray  # (N, 4) w x y z, world_from_sensor, ENU
    pos_ref: np.ndarray  # (N, 3) m
    rate_hz: float
    movement: np.ndarray  # (N,) bool
    groups: tuple[str, ...] = ()
    description: str = ""
    path: Path | None = None

    @property
    def n_samples(self) -> int:
        return int(self.gyro.shape[0])

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz

    def without_start(self, samples: int) -> "Trial":
        """The trial with its first ``samples`` samples dropped (the reference and ``movement``
        with them): samples that should not matter, for a score's sensitivity to the start."""
        if samples == 0:
            return self
        cut = slice(samples, None)
        return dataclasses.replace(self, gyro=self.gyro[cut], accel=self.accel[cut], mag=self.mag[cut],
                                   quat_ref=self.quat_ref[cut], pos_ref=self.pos_ref[cut],
                                   movement=self.movement[cut])


@dataclass(frozen=True)
class TrialInfo:
    name: str
    groups: tuple[str, ...]
    description: str = ""


@dataclass(frozen=True)
class GroupInfo:
    name: str
    level: int
    category: str = ""


@dataclass
class TrialIndex:
    """The content of ``trials.json``: groups (in file order) and trials (in file order)."""

    groups: list[GroupInfo]
    trials: dict[str, TrialInfo]
    path: Path | None = None

    def members(self, group: str) -> list[str]:
        return [name for name, info in self.trials.items() if group in info.groups]

    def group_names(self) -> list[str]:
        return [g.name for g in self.groups]


def default_data_dir() -> Path | None:
    """``$OTOLITH_BROAD`` if set; else ``../shared/broad`` next to a source checkout, if it exists; else ``None``."""
    value = os.environ.get(ENV_VAR)
    if value:
        return Path(value)
    candidate = Path(__file__).resolve().parents[2].parent / "shared" / "broad"
    return candidate if (candidate / TRIALS_JSON).is_file() else None


# --------------------------------------------------------------------------- trials.json


def load_index(path) -> TrialIndex:
    """Read ``trials.json`` (a path to the file or to the folder that holds it)."""
    path = Path(path)
    if path.is_dir():
        path = path / TRIALS_JSON
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: BROAD trial list not found") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BroadFormatError(f"{path}:{exc.lineno}:{exc.colno}: not valid JSON: {exc.msg}") from None
    if not isinstance(data, dict) or not isinstance(data.get("trials"), dict):
        raise BroadFormatError(f"{path}: expected an object with a 'trials' object")
    groups: list[GroupInfo] = []
    for i, entry in enumerate(data.get("groups", [])):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise BroadFormatError(f"{path}: groups[{i}] needs a string 'name'")
        groups.append(GroupInfo(entry["name"], int(entry.get("level", 0)), str(entry.get("category", ""))))
    trials: dict[str, TrialInfo] = {}
    for name, entry in data["trials"].items():
        if not isinstance(entry, dict) or not isinstance(entry.get("groups"), list):
            raise BroadFormatError(f"{path}: trials.{name} needs a 'groups' list")
        trials[name] = TrialInfo(name, tuple(str(g) for g in entry["groups"]), str(entry.get("description", "")))
    known = {g.name for g in groups}
    for info in trials.values():  # a group used by a trial but not declared still gets a row
        for g in info.groups:
            if g not in known:
                groups.append(GroupInfo(g, 2))
                known.add(g)
    return TrialIndex(groups=groups, trials=trials, path=path)


def _find_file(data_dir: Path, name: str) -> Path | None:
    for ext in DATA_EXTENSIONS:
        candidate = data_dir / f"{name}{ext}"
        if candidate.is_file():
            return candidate
    return None


def list_trials(data_dir) -> tuple[list[str], list[str]]:
    """Trials of ``trials.json`` whose data file is present, and those whose file is absent.

    Both lists keep the order of ``trials.json``. Raises ``FileNotFoundError`` when
    ``data_dir`` or its ``trials.json`` does not exist.
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise FileNotFoundError(f"{data_dir}: BROAD data folder not found")
    index = load_index(data_dir)
    available, missing = [], []
    for name in index.trials:
        (available if _find_file(data_dir, name) else missing).append(name)
    return available, missing


def trial_path(data_dir, name: str) -> Path:
    """Path of the data file of trial ``name`` (``.mat`` preferred over ``.hdf5``)."""
    data_dir = Path(data_dir)
    path = _find_file(data_dir, name)
    if path is None:
        raise FileNotFoundError(f"{data_dir}: no data file for trial {name} ({', '.join(DATA_EXTENSIONS)})")
    return path


# --------------------------------------------------------------------------- data files


def _read_mat(path: Path) -> dict:
    import scipy.io

    try:
        raw = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises several types for damaged files
        raise BroadFormatError(f"{path}: not a readable MATLAB v5 file ({exc})") from None
    return {k: v for k, v in raw.items() if not k.startswith("__")}


def _read_hdf5(path: Path) -> dict:
    try:
        import h5py
    except ImportError:
        message = f"{path}: reading BROAD .hdf5 files needs h5py (pip install h5py, or otolith[hdf5])"
        raise ImportError(message) from None

    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise BroadFormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    with handle:
        out = {}
        for key in _REQUIRED_FIELDS:
            if key in handle:
                node = handle[key]
                if not isinstance(node, h5py.Dataset):
                    raise BroadFormatError(f"{path}: field '{key}' is a group, expected a dataset")
                out[key] = node[()]
        if "sampling_rate" in handle.attrs:
            out["sampling_rate"] = handle.attrs["sampling_rate"]
    return out


def _array(path: Path, raw: dict, key: str, columns: int, n: int | None) -> np.ndarray:
    try:
        value = np.asarray(raw[key], dtype=float)
    except (TypeError, ValueError):
        raise BroadFormatError(f"{path}: field '{key}' is not numeric") from None
    if value.ndim != 2 or value.shape[1] != columns:
        raise BroadFormatError(f"{path}: field '{key}' has shape {value.shape}, expected (N, {columns})")
    if n is not None and value.shape[0] != n:
        raise BroadFormatError(f"{path}: field '{key}' has {value.shape[0]} rows, imu_gyr has {n}")
    return np.ascontiguousarray(value)


def load_trial(path, groups=None, description: str | None = None) -> Trial:
    """Read one BROAD trial from a ``.mat`` or ``.hdf5`` file.

    ``groups`` (and ``description``) default to the entry of the trial in the
    ``trials.json`` next to the file, when there is one.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: BROAD trial file not found")
    suffix = path.suffix.lower()
    if suffix == ".mat":
        raw = _read_mat(path)
    elif suffix in (".hdf5", ".h5"):
        raw = _read_hdf5(path)
    else:
        expected = ", ".join(DATA_EXTENSIONS)
        raise BroadFormatError(f"{path}: unknown BROAD file type '{path.suffix}' (expected {expected})")

    missing = [k for k in _REQUIRED_FIELDS if k not in raw]
    if missing:
        where = " (a root attribute in .hdf5 files)" if missing == ["sampling_rate"] and suffix != ".mat" else ""
        raise BroadFormatError(f"{path}: missing field(s) {', '.join(missing)}{where}")

    gyro = _array(path, raw, "imu_gyr", 3, None)
    n = gyro.shape[0]
    if n == 0:
        raise BroadFormatError(f"{path}: field 'imu_gyr' has no samples")
    arrays = {"gyro": gyro}
    for key, (attribute, columns) in _ARRAY_FIELDS.items():
        if key != "imu_gyr":
            arrays[attribute] = _array(path, raw, key, columns, n)

    rate = np.asarray(raw["sampling_rate"], dtype=float)
    if rate.size != 1 or not np.isfinite(rate).all() or rate.item() <= 0.0:
        raise BroadFormatError(f"{path}: field 'sampling_rate' must be one positive number, got {', '.join(f'{v:g}' for v in rate.ravel()[:3]) or 'nothing'}")

    movement = np.asarray(raw["movement"])
    if movement.size != n:
        raise BroadFormatError(f"{path}: field 'movement' has {movement.size} entries, imu_gyr has {n} rows")
    movement = movement.reshape(-1)
    if movement.dtype != bool:
        if not np.isin(movement, (0, 1)).all():
            raise BroadFormatError(f"{path}: field 'movement' must hold only 0 and 1")
        movement = movement.astype(bool)

    name = path.stem
    if groups is None or description is None:
        info = None
        index_path = path.parent / TRIALS_JSON
        if index_path.is_file():
            info = load_index(index_path).trials.get(name)
        if groups is None:
            groups = info.groups if info else ()
        if description is None:
            description = info.description if info else ""

    return Trial(
        name=name,
        rate_hz=float(rate.item()),
        movement=movement,
        groups=tuple(groups),
        description=description,
        path=path,
        **arrays,
    )
