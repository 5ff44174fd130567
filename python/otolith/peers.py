"""Peer orientation filters, run on a batch for comparison with otolith.

Every runner has the same signature::

    runner(gyro, accel, mag, rate_hz) -> (N, 4) quaternions

with ``gyro`` (N, 3) in rad/s, ``accel`` (N, 3) in m/s², ``mag`` (N, 3) in µT
(NaN rows = no reading on that sample) or ``None``, and a constant sample rate.
The result is ``world_from_sensor``, Hamilton, **w first**, world = ENU — each
peer's own quaternion order and earth frame are converted here, explicitly:

=============  ==========  ===========  =========================================
runner         package     peer frame   conversion to ENU
=============  ==========  ===========  =========================================
vqf_9d/_6d     vqf         ENU, wxyz    none (VQF's earth frame is ENU)
fusion_9d      imufusion   chosen: ENU  none; ``convention`` set to ENU (wxyz)
madgwick_9d    ahrs        NWU, wxyz    q_enu = Rz(+90°) ⊗ q_nwu
mahony_9d      ahrs        ENU, wxyz    none
=============  ==========  ===========  =========================================

The ``ahrs`` documentation speaks of NED for Madgwick, but its MARG update
aligns the accelerometer with +z (up) and the horizontal field with +x (north),
which is North-West-Up; its Mahony update puts north on +y and up on +z, which
is ENU. Both were checked numerically (``python/tests/test_peers.py``: a static
sensor in a known orientation must come out in that orientation).

Each runner starts from the peer's own initialisation and default parameters,
except where noted (Fusion gets the settings its README recommends). A peer
whose package is not importable is reported by :func:`status` as
``"not installed"``; :func:`run_peer` raises :class:`PeerNotInstalled`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .metrics import from_axis_angle, multiply, normalise

__all__ = [
    "Peer",
    "PEERS",
    "PeerNotInstalled",
    "available",
    "status",
    "run_peer",
    "vqf_9d",
    "vqf_6d",
    "fusion_9d",
    "madgwick_9d",
    "mahony_9d",
    "initial_orientation_enu",
    "STANDARD_GRAVITY",
]

Runner = Callable[[np.ndarray, np.ndarray, Optional[np.ndarray], float], np.ndarray]

STANDARD_GRAVITY = 9.80665  # m/s² per g, for peers that take acceleration in g

# ENU_from_NWU: north (x of NWU) becomes +y of ENU, west (y of NWU) becomes -x: +90° about z.
ENU_FROM_NWU = from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)


class PeerNotInstalled(ImportError):
    """The Python package of a peer filter is not installed."""


def _import(module: str, peer: str):
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        message = f"peer {peer} needs the Python package '{module}' (pip install {module}): {exc}"
        raise PeerNotInstalled(message) from None


def _check_inputs(gyro, accel, mag, rate_hz, needs_mag: bool, peer: str):
    gyro = np.ascontiguousarray(gyro, dtype=float)
    accel = np.ascontiguousarray(accel, dtype=float)
    if gyro.ndim != 2 or gyro.shape[1] != 3:
        raise ValueError(f"{peer}: gyro must be (N, 3), got {gyro.shape}")
    if accel.shape != gyro.shape:
        raise ValueError(f"{peer}: accel must be {gyro.shape}, got {accel.shape}")
    if mag is not None:
        mag = np.ascontiguousarray(mag, dtype=float)
        if mag.shape != gyro.shape:
            raise ValueError(f"{peer}: mag must be {gyro.shape}, got {mag.shape}")
    elif needs_mag:
        raise ValueError(f"{peer}: a 9D filter needs magnetometer data (mag is None)")
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"{peer}: rate_hz must be a positive number, got {rate_hz}")
    return gyro, accel, mag, float(rate_hz)


def _mag_rows(mag: np.ndarray) -> np.ndarray:
    """True on rows with a magnetometer reading."""
    return np.isfinite(mag).all(axis=1)


# --------------------------------------------------------------------------- VQF


def _run_vqf(gyro, accel, mag, rate_hz, output: str) -> np.ndarray:
    vqf = _import("vqf", "vqf_" + output)
    estimator = vqf.VQF(1.0 / rate_hz)
    if mag is None or _mag_rows(mag).all():
        # updateBatch runs the online filter sample by sample (in C++) and
        # returns its output at every sample, identical to calling update().
        result = estimator.updateBatch(gyro, accel, mag) if mag is not None else estimator.updateBatch(gyro, accel)
        quat = result["quat9D" if output == "9d" else "quat6D"]
    else:  # some samples without a mag reading: online loop, mag only where present
        has_mag = _mag_rows(mag)
        quat = np.empty((gyro.shape[0], 4))
        get = estimator.getQuat9D if output == "9d" else estimator.getQuat6D
        for i in range(gyro.shape[0]):
            estimator.update(gyro[i], accel[i], mag[i] if has_mag[i] else None)
            quat[i] = get()
    return np.asarray(quat, dtype=float)  # VQF: w x y z, earth frame ENU


def vqf_9d(gyro, accel, mag, rate_hz) -> np.ndarray:
    """VQF (Laidig & Seel 2023), 9D output, default parameters."""
    gyro, accel, mag, rate_hz = _check_inputs(gyro, accel, mag, rate_hz, True, "vqf_9d")
    return _run_vqf(gyro, accel, mag, rate_hz, "9d")


def vqf_6d(gyro, accel, mag, rate_hz) -> np.ndarray:
    """VQF 6D output (gyro + accel only; ``mag`` is ignored), default parameters."""
    gyro, accel, _, rate_hz = _check_inputs(gyro, accel, None, rate_hz, False, "vqf_6d")
    return _run_vqf(gyro, accel, None, rate_hz, "6d")


# --------------------------------------------------------------------------- Fusion (x-io)

FUSION_SETTINGS = {
    "convention": "ENU",
    "gain": 0.5,
    "gyroscope_range_dps": 2000.0,
    "acceleration_rejection_deg": 10.0,
    "magnetic_rejection_deg": 10.0,
    "recovery_trigger_period_s": 5.0,
}


def fusion_9d(gyro, accel, mag, rate_hz, gyro_bias_correction: bool = False) -> np.ndarray:
    """x-io Fusion AHRS (package ``imufusion``) with its README's recommended settings.

    Fusion takes the gyro in °/s and the accelerometer in g (the magnetometer in
    any unit). In imufusion ≥ 1.3 the recovery trigger period is the setting
    ``rejection_timeout`` in seconds; older versions call it
    ``recovery_trigger_period`` and count samples — both are handled.
    The settings are assigned attribute by attribute and read back, because the
    ``AhrsSettings`` constructor of imufusion 1.3.3 ignores its ``convention``
    argument. ``gyro_bias_correction`` additionally runs Fusion's gyroscope
    offset estimator (``Bias``/``Offset``) before the AHRS.
    """
    gyro, accel, mag, rate_hz = _check_inputs(gyro, accel, mag, rate_hz, True, "fusion_9d")
    imufusion = _import("imufusion", "fusion_9d")

    settings = imufusion.AhrsSettings()
    wanted = {
        "convention": imufusion.CONVENTION_ENU,
        "gain": FUSION_SETTINGS["gain"],
        "gyroscope_range": FUSION_SETTINGS["gyroscope_range_dps"],
        "acceleration_rejection": FUSION_SETTINGS["acceleration_rejection_deg"],
        "magnetic_rejection": FUSION_SETTINGS["magnetic_rejection_deg"],
    }
    new_api = hasattr(settings, "rejection_timeout")
    if new_api:
        wanted["sample_rate"] = rate_hz
        wanted["rejection_timeout"] = FUSION_SETTINGS["recovery_trigger_period_s"]
    else:
        wanted["recovery_trigger_period"] = int(round(FUSION_SETTINGS["recovery_trigger_period_s"] * rate_hz))
    for name, value in wanted.items():
        setattr(settings, name, value)
        if not np.isclose(float(getattr(settings, name)), float(value), rtol=1e-6):
            raise RuntimeError(f"fusion_9d: imufusion did not accept setting {name}={value}")

    ahrs = imufusion.Ahrs()
    if hasattr(ahrs, "set_settings"):
        ahrs.set_settings(settings)
    else:
        ahrs.settings = settings

    gyro_dps = np.degrees(gyro)
    accel_g = accel / STANDARD_GRAVITY
    mag_filled = np.where(np.isfinite(mag), mag, 0.0)  # a zero vector makes Fusion skip the magnetometer

    bias = None
    if gyro_bias_correction:
        if hasattr(imufusion, "Bias"):
            bias_settings = imufusion.BiasSettings()
            bias_settings.sample_rate = rate_hz
            bias = imufusion.Bias()
            bias.set_settings(bias_settings)
        else:
            bias = imufusion.Offset(int(round(rate_hz)))

    dt = 1.0 / rate_hz
    quat = np.empty((gyro.shape[0], 4))
    for i in range(gyro.shape[0]):
        g = gyro_dps[i]
        if bias is not None:
            g = bias.update(g)
        if new_api:
            ahrs.update(g, accel_g[i], mag_filled[i])
            quat[i] = ahrs.get_quaternion()
        else:
            ahrs.update(g, accel_g[i], mag_filled[i], dt)
            quat[i] = ahrs.quaternion.wxyz
    return quat  # Fusion: w x y z, earth frame = the convention set above (ENU)


# --------------------------------------------------------------------------- ahrs (Madgwick, Mahony)


def _marg_inputs(mag: np.ndarray) -> np.ndarray:
    # ahrs's updateMARG falls back to the 6D update for a zero magnetometer vector.
    return np.where(np.isfinite(mag), mag, 0.0)


def madgwick_9d(gyro, accel, mag, rate_hz) -> np.ndarray:
    """Madgwick MARG filter of the package ``ahrs`` (default gain 0.041, own initialisation).

    Its earth frame is North-West-Up; the output is rotated to ENU.
    """
    gyro, accel, mag, rate_hz = _check_inputs(gyro, accel, mag, rate_hz, True, "madgwick_9d")
    filters = _import("ahrs.filters", "madgwick_9d")
    estimate = filters.Madgwick(gyr=gyro, acc=accel, mag=_marg_inputs(mag), frequency=rate_hz)
    quat_nwu = np.asarray(estimate.Q, dtype=float)  # w x y z, world_from_sensor, NWU
    return normalise(multiply(ENU_FROM_NWU, quat_nwu))


def initial_orientation_enu(accel, mag) -> np.ndarray:
    """``world_from_sensor`` (w first, ENU) from one accelerometer and magnetometer sample, at rest."""
    from scipy.spatial.transform import Rotation

    up = np.asarray(accel, dtype=float)
    up = up / np.linalg.norm(up)
    east = np.cross(np.asarray(mag, dtype=float), up)  # field × up points east
    east = east / np.linalg.norm(east)
    north = np.cross(up, east)
    world_from_sensor = np.vstack([east, north, up])  # rows: world axes in sensor coordinates
    return Rotation.from_matrix(world_from_sensor).as_quat(scalar_first=True)


def mahony_9d(gyro, accel, mag, rate_hz) -> np.ndarray:
    """Mahony MARG filter of the package ``ahrs`` (default k_P = 1, k_I = 0.3, own initialisation).

    Its earth frame is already ENU. Its own initialisation (``am2q`` of the
    first sample) divides by ``w`` and gives NaN when the start orientation has
    ``w = 0`` (e.g. heading 180°, or upside down); only then is it replaced by
    :func:`initial_orientation_enu` of the first sample with a reading.
    """
    gyro, accel, mag, rate_hz = _check_inputs(gyro, accel, mag, rate_hz, True, "mahony_9d")
    filters = _import("ahrs.filters", "mahony_9d")
    orientation = _import("ahrs.common.orientation", "mahony_9d")
    mag_filled = _marg_inputs(mag)
    q0 = None
    with np.errstate(all="ignore"):
        own = np.asarray(orientation.am2q(accel[0], mag_filled[0]), dtype=float)
    if not (np.isfinite(own).all() and abs(np.linalg.norm(own) - 1.0) < 1e-6):
        first = int(np.argmax(_mag_rows(mag)))
        q0 = initial_orientation_enu(accel[first], mag[first])
    estimate = filters.Mahony(gyr=gyro, acc=accel, mag=mag_filled, frequency=rate_hz, q0=q0)
    return normalise(np.asarray(estimate.Q, dtype=float))  # w x y z, world_from_sensor, ENU


# --------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class Peer:
    key: str
    module: str  # what must be importable
    uses_mag: bool  # 9D (scored by total error) or 6D (scored by inclination)
    run: Runner
    description: str


PEERS: dict[str, Peer] = {
    "vqf_9d": Peer("vqf_9d", "vqf", True, vqf_9d, "VQF 9D (vqf package, defaults)"),
    "vqf_6d": Peer("vqf_6d", "vqf", False, vqf_6d, "VQF 6D (vqf package, defaults)"),
    "fusion_9d": Peer("fusion_9d", "imufusion", True, fusion_9d, "x-io Fusion AHRS (imufusion, README settings)"),
    "madgwick_9d": Peer("madgwick_9d", "ahrs", True, madgwick_9d, "Madgwick MARG (ahrs package, defaults)"),
    "mahony_9d": Peer("mahony_9d", "ahrs", True, mahony_9d, "Mahony MARG (ahrs package, defaults)"),
}

_import_cache: dict[str, bool] = {}


def _importable(module: str) -> bool:
    if module not in _import_cache:
        try:
            importlib.import_module(module)
            _import_cache[module] = True
        except ImportError:
            _import_cache[module] = False
    return _import_cache[module]


def status() -> dict[str, str]:
    """``{key: "installed" | "not installed"}`` for every peer."""
    return {key: ("installed" if _importable(peer.module) else "not installed") for key, peer in PEERS.items()}


def available() -> list[str]:
    """Keys of the peers whose package is importable."""
    return [key for key, state in status().items() if state == "installed"]


def run_peer(key: str, gyro, accel, mag, rate_hz) -> np.ndarray:
    """Run peer ``key``; raises ``KeyError`` for an unknown key, :class:`PeerNotInstalled`."""
    if key not in PEERS:
        raise KeyError(f"unknown peer filter {key!r} (known: {', '.join(PEERS)})")
    peer = PEERS[key]
    if not _importable(peer.module):
        raise PeerNotInstalled(f"peer {key} is not installed (needs the Python package '{peer.module}')")
    return peer.run(gyro, accel, mag if peer.uses_mag else None, rate_hz)
