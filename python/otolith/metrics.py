"""Quaternion helpers and the BROAD orientation error metric.

Conventions used throughout otolith:

* Quaternions are Hamilton quaternions stored **w first**: ``[w, x, y, z]``.
* A quaternion is named by the frame pair it maps, e.g. ``world_from_sensor``
  maps a vector given in sensor coordinates to world coordinates:
  ``v_world = q ⊗ v_sensor ⊗ conj(q)``.
* The world frame is ENU (x east, y north, z up).
* The rotation maths is SciPy's :class:`scipy.spatial.transform.Rotation`
  (``scalar_first=True`` at the edge); these helpers only keep otolith's w-first arrays and
  give NaN for a row that is not a rotation (NaN, or zero norm) instead of raising.

All helpers are vectorised: they accept a single quaternion of shape ``(4,)``
or a stack of shape ``(..., 4)`` and broadcast like NumPy arithmetic.

The BROAD error metric (Laidig et al., "BROAD - A Benchmark for Robust Inertial
Orientation Estimation", Data 6(7), 2021) is implemented from its definition:

    q_err = q_est ⊗ conj(q_ref)          (both world_from_sensor, world = ENU)
    total       = 2 acos(|w_err|)
    heading     = 2 atan(|z_err / w_err|)
    inclination = 2 acos(sqrt(w_err² + z_err²))

Because ``q_err`` is expressed in the world frame, its rotation about the world
z axis is the heading error and the remainder is the inclination error. Each
error is reported as an RMSE in degrees over the samples with ``movement``
set, ignoring rows where the reference (or the estimate) is NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = [
    "multiply",
    "conjugate",
    "normalise",
    "rotate_vector",
    "from_axis_angle",
    "error_angles",
    "BroadErrors",
    "broad_errors",
]


def _as_quat(q, name: str = "q") -> np.ndarray:
    array = np.asarray(q, dtype=float)
    if array.shape[-1:] != (4,):
        raise ValueError(f"{name} must have a last dimension of 4 ([w, x, y, z]), got shape {array.shape}")
    return array


def _is_rotation(rows: np.ndarray) -> np.ndarray:
    """Rows (N, 4) that are rotations: finite and of non-zero norm."""
    return np.all(np.isfinite(rows), axis=1) & (np.linalg.norm(rows, axis=1) > 0.0)


def _per_rotation(op: Callable[..., np.ndarray], width: int, *arrays: np.ndarray) -> np.ndarray:
    """``op(*rotations)`` (an (M, width) array) over broadcast stacks of w-first
    quaternions (``arrays``: (..., 4) each); NaN where any input row is not a rotation."""
    arrays = np.broadcast_arrays(*arrays)
    shape = arrays[0].shape[:-1]
    rows = [a.reshape(-1, 4) for a in arrays]
    usable = np.logical_and.reduce([_is_rotation(r) for r in rows])
    out = np.full((usable.size, width), np.nan)
    if usable.any():
        out[usable] = op(*(Rotation.from_quat(r[usable], scalar_first=True) for r in rows))
    return out.reshape(shape + (width,))


def multiply(p, q) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of w-first quaternions (broadcasting), normalised."""
    return _per_rotation(lambda a, b: (a * b).as_quat(scalar_first=True), 4, _as_quat(p, "p"), _as_quat(q, "q"))


def conjugate(q) -> np.ndarray:
    """The inverse rotation ``[w, -x, -y, -z]`` (of the normalised quaternion)."""
    return _per_rotation(lambda a: a.inv().as_quat(scalar_first=True), 4, _as_quat(q))


def normalise(q) -> np.ndarray:
    """Scale quaternions to unit norm. Zero-norm rows become NaN (not silently identity)."""
    q = _as_quat(q)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = q / norm
    return np.where(norm > 0.0, out, np.nan)


def rotate_vector(q, v) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by unit quaternions ``q``: ``q ⊗ v ⊗ conj(q)``.

    With ``q = world_from_sensor``, a sensor-frame vector becomes a world-frame vector.
    """
    q = _as_quat(q)
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"v must have a last dimension of 3, got shape {v.shape}")
    shape = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    quats = np.broadcast_to(q, shape + (4,)).reshape(-1, 4)
    vectors = np.broadcast_to(v, shape + (3,)).reshape(-1, 3)
    usable = _is_rotation(quats)
    out = np.full(vectors.shape, np.nan)
    if usable.any():
        out[usable] = Rotation.from_quat(quats[usable], scalar_first=True).apply(vectors[usable])
    return out.reshape(shape + (3,))


def from_axis_angle(axis, angle_rad) -> np.ndarray:
    """Unit quaternion rotating by ``angle_rad`` about ``axis`` (normalised here)."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle_rad, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm == 0.0):
        raise ValueError("rotation axis must be non-zero")
    rotation_vector = axis / norm * angle[..., None]
    quat = Rotation.from_rotvec(rotation_vector.reshape(-1, 3)).as_quat(scalar_first=True)
    return quat.reshape(rotation_vector.shape[:-1] + (4,))


def error_angles(q_est, q_ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-sample BROAD error angles in radians: ``(total, heading, inclination)``.

    Both inputs are ``world_from_sensor`` (world = ENU), w first. Rows holding NaN
    in either input give NaN angles. The result does not depend on the sign of
    either quaternion (q and -q are the same rotation).
    """
    q_err = _per_rotation(lambda est, ref: (est * ref.inv()).as_quat(scalar_first=True), 4,
                          _as_quat(q_est, "q_est"), _as_quat(q_ref, "q_ref"))
    w = np.abs(q_err[..., 0])
    z = np.abs(q_err[..., 3])
    total = 2.0 * np.arccos(np.clip(w, 0.0, 1.0))
    # 2·atan(|z/w|), written with arctan2 so that w = 0 gives π instead of a division by zero.
    heading = 2.0 * np.arctan2(z, w)
    inclination = 2.0 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0.0, 1.0))
    return total, heading, inclination


@dataclass(frozen=True)
class BroadErrors:
    """RMSE (degrees) of the BROAD error angles over the counted samples.

    ``n_used`` samples entered the RMSE. Of the samples with ``movement`` set,
    ``n_ref_nan`` were skipped because the reference was NaN and ``n_est_nan``
    because the estimate was NaN (a reference-NaN row is counted only as such).
    """

    total_deg: float
    heading_deg: float
    inclination_deg: float
    n_used: int
    n_ref_nan: int
    n_est_nan: int

    def as_dict(self) -> dict:
        return {
            "total_deg": self.total_deg,
            "heading_deg": self.heading_deg,
            "inclination_deg": self.inclination_deg,
        }


def _rmse_deg(angles_rad: np.ndarray) -> float:
    if angles_rad.size == 0:
        return float("nan")
    return float(np.degrees(np.sqrt(np.mean(angles_rad * angles_rad))))


def broad_errors(q_est, q_ref, movement=None) -> BroadErrors:
    """BROAD total/heading/inclination RMSE in degrees.

    Parameters
    ----------
    q_est, q_ref:
        ``(N, 4)`` w-first ``world_from_sensor`` quaternions (world = ENU).
    movement:
        ``(N,)`` mask of the samples to count (BROAD's ``movement``); ``None``
        counts every sample.
    """
    q_est = _as_quat(q_est, "q_est")
    q_ref = _as_quat(q_ref, "q_ref")
    if q_est.ndim != 2 or q_est.shape != q_ref.shape:
        raise ValueError(f"q_est and q_ref must both be (N, 4); got {q_est.shape} and {q_ref.shape}")
    n = q_est.shape[0]
    if movement is None:
        mask = np.ones(n, dtype=bool)
    else:
        mask = np.asarray(movement).reshape(-1).astype(bool)
        if mask.shape != (n,):
            raise ValueError(f"movement must have {n} entries, got {mask.shape[0]}")
    ref_nan = np.isnan(q_ref).any(axis=1)
    est_nan = np.isnan(q_est).any(axis=1) & ~ref_nan
    used = mask & ~ref_nan & ~est_nan
    total, heading, inclination = error_angles(q_est[used], q_ref[used])
    return BroadErrors(
        total_deg=_rmse_deg(total),
        heading_deg=_rmse_deg(heading),
        inclination_deg=_rmse_deg(inclination),
        n_used=int(used.sum()),
        n_ref_nan=int((mask & ref_nan).sum()),
        n_est_nan=int((mask & est_nan).sum()),
    )
