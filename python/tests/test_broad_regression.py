"""otolith on three BROAD trials must not get worse than it measures today.

Bounds are the figures measured with the default parameters (`otolith bench broad
--trials ...`, re-measured 2026-12-15 after the tilt redesign, Euler integration and
motion bias became the defaults by cross-validation; 9D re-measured after the heading
redesign against a learned reference field; all re-measured after the gyro bias during
motion became a Kalman filter and the orientation-aided magnetometer calibration came, with
trial 01's 9D 11 % worse than before; 9D re-measured after a raw magnetometer is no
longer used for heading before the gyro or well-covered magnitudes verify it: trial 01
1.70 -> 1.47, 06 3.75 -> 3.61, 28 2.86 -> 3.36, its stationary magnet's readings keeping the
magnitudes from verifying it during 40-85 s of fast rotation; then after the magnetometer
delay and the yaw constants chosen by cross-validation: 01 1.47 -> 1.57, 06 3.61 -> 3.40,
28 3.36 -> 3.98, the 21-trial mean 2.11 -> 1.93; trial 35 added after the calibration
before an attached magnet's fit is put back once the magnet is off, 2.12 -> 1.61) plus 10 %. A change that
improves them should lower the bounds here.
"""

import pytest

from otolith import bench_broad

REGRESSION_MARGIN = 1.10
# Measured: trial → filter → score in degrees (9D: total RMSE, 6D: inclination RMSE).
MEASURED_DEG = {
    "01_undisturbed_slow_rotation_A": {"otolith_9d": 1.57, "otolith_6d": 0.54},
    "06_undisturbed_fast_rotation_A": {"otolith_9d": 3.40, "otolith_6d": 0.80},
    "28_disturbed_stationary_magnet_A": {"otolith_9d": 3.98, "otolith_6d": 1.16},
    "35_disturbed_attached_magnet_4cm": {"otolith_9d": 1.61, "otolith_6d": 0.63},
}


@pytest.fixture(scope="module")
def result(broad_dir):
    return bench_broad.run_broad_bench(broad_dir, ["otolith_9d", "otolith_6d"], trials=list(MEASURED_DEG),
                                       progress=False)


@pytest.mark.parametrize("trial", list(MEASURED_DEG))
@pytest.mark.parametrize("filter_key", ["otolith_9d", "otolith_6d"])
def test_error_does_not_regress(result, trial, filter_key):
    values = result["trials"][trial][filter_key]
    score = values["total_deg"] if filter_key.endswith("9d") else values["inclination_deg"]
    bound = MEASURED_DEG[trial][filter_key] * REGRESSION_MARGIN
    assert score <= bound, f"{trial} {filter_key}: {score:.3f}° > bound {bound:.3f}°"
