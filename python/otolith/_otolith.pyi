"""Type stubs of the Rust extension module ``otolith._otolith``.

Units: rad, rad/s, m/s², µT, s, °C. Quaternions are w-first ``[w, x, y, z]``
``world_from_sensor`` (world ENU).
"""

from typing import Any, Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str
LONG_HORIZON_S: float  # a prediction further ahead is flagged long_horizon (otolith::prediction)
CALIBRATION_FORMAT: str
CALIBRATION_VERSION: int
SIMULATOR_PRESETS: list[str]
POSITION_METHODS: list[str]
PREDICTION_METHODS: list[str]
INTEGRATION_METHODS: list[str]
OUTPUT_FRAMES: list[str]
RECENTRE_MODES: list[str]
MAG_FIT_METHODS: list[str]

class OtolithError(ValueError): ...

class InvalidParameterError(OtolithError):
    field: str

class FitError(OtolithError): ...

def default_params() -> dict[str, Any]:
    """Every tracker parameter as a nested dict, SI units in the names."""

def track(
    gyro: npt.NDArray[np.float64],
    accel: npt.NDArray[np.float64],
    mag: Optional[npt.NDArray[np.float64]] = None,
    *,
    rate_hz: Optional[float] = None,
    t_s: Optional[npt.NDArray[np.float64]] = None,
    temperature_c: Optional[npt.NDArray[np.float64]] = None,
    params: Optional[dict[str, Any]] = None,
    predict_s: Optional[float] = None,
    predict_methods: Optional[Sequence[str]] = None,
    position: Optional[str] = None,
    calibration: Optional[str] = None,
    diagnostics: bool = True,
) -> dict[str, Any]:
    """Tracks a recording (see ``otolith.track``); ``calibration`` is device calibration JSON."""

def merge_calibrations(texts: Sequence[str], sources: Sequence[str]) -> str:
    """Validates and merges device calibration JSON texts (later override earlier); merged JSON."""

def improve_calibration(saved: Optional[str], learned: str) -> str:
    """What to save over ``saved`` (JSON or None) after a session that learned ``learned``: the better mag fit, the bias table merged per bin, the rest kept (JSON)."""

def fit_mag(points: npt.NDArray[np.float64], method: str) -> str:
    """``ellipsoid`` or ``four_point_sphere`` fit of raw readings (N, 3) µT: the ``mag`` section as JSON."""

def mag_coverage(points: npt.NDArray[np.float64], hard_iron_ut: Sequence[float]) -> float:
    """Direction coverage in [0, 1] of raw readings about ``hard_iron_ut``."""

def simulate(
    *,
    seed: int = 1,
    duration_s: Optional[float] = None,
    preset: str = "default",
    rate_hz: Optional[float] = None,
    mag_rate_hz: Optional[float] = None,
    mag_disturbances: Optional[Sequence[tuple[float, float, Sequence[float]]]] = None,
) -> dict[str, Any]:
    """A seeded simulated session with ground truth (see ``otolith.simulate``)."""

def live(
    source: Optional[str],
    sinks: Sequence[str],
    *,
    params: Optional[dict[str, Any]] = None,
    predict_s: Optional[float] = None,
    frame: str = "enu",
    mount: Optional[str] = None,
    recentre: str = "yaw",
    duration_s: Optional[float] = None,
    columns: Optional[str] = None,
    units: Optional[str] = None,
    record_raw: Optional[str] = None,
    quiet_after_s: float = 1.0,
    gyro: Optional[np.ndarray] = None,
    accel: Optional[np.ndarray] = None,
    mag: Optional[np.ndarray] = None,
    t_s: Optional[np.ndarray] = None,
    temperature_c: Optional[np.ndarray] = None,
    speed: Optional[str] = None,
    keys: bool = False,
    calibration: Optional[str] = None,
) -> dict[str, Any]:
    """Runs the live loop (GIL released; Ctrl-C stops it) and returns its summary dict."""

def bench_live(duration_s: float, jsonl_path: str, *, seed: int = 1) -> dict[str, Any]:
    """A simulated 1 kHz session at real speed into jsonl, opentrack and ws: loss, latency, CPU."""

def devices() -> tuple[list[tuple[str, str]], list[str]]:
    """Rift headsets and serial ports found: [(description, --source value)], errors."""

class Tracker:
    """A head tracker fed one sample at a time."""

    def __init__(self, params: Optional[dict[str, Any]] = None) -> None: ...
    def update(
        self,
        t_s: float,
        gyro: Sequence[float],
        accel: Sequence[float],
        mag: Optional[Sequence[float]] = None,
        temperature_c: Optional[float] = None,
    ) -> tuple[list[float], list[float], dict[str, Any]]:
        """(quaternion [w,x,y,z], angular velocity world rad/s, diagnostics)."""
    def predict(self, horizon_s: float, method: Optional[str] = None) -> tuple[list[float], bool]:
        """(quaternion [w,x,y,z] ``horizon_s`` after the last sample, long-horizon flag)."""
    @property
    def position(self) -> Optional[list[float]]: ...
    def save_gyro_calibration(self) -> str: ...
    def calibration_json(self) -> str: ...
    def load_calibration_json(self, text: str, source: str = "calibration") -> None: ...
    def load_gyro_calibration(self, text: str) -> None: ...
    @property
    def orientation(self) -> Optional[list[float]]: ...
    @property
    def params(self) -> dict[str, Any]: ...
    @property
    def counts(self) -> dict[str, int]: ...
    def reset(self) -> None: ...
    def reset_orientation(self) -> None: ...
    def recenter(self) -> None: ...
