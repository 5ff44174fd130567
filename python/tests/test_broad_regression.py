"""otolith on three BROAD trials must not get worse than it measures today.

Bounds are the figures measured with the default parameters (`otolith bench broad
--trials ...`, 2026-12-13) plus 10 %. A change that improves them should lower the
bounds here.
"""

import pytest

from otolith import bench_broad

REGRESSION_MARGIN = 1.10
# Measured: trial → filter → score in degrees (9D: total RMSE, 6D: inclination RMSE).
# Trial 06 (9D) rose from 1.70° when the magnetometer calibrator was fed at 20 Hz (its first
# calibration, and the heading alignment with it, comes later); over all 21 trials that
# default measures better (total 2.54° against 2.73° without it), so it stays.
MEASURED_DEG = {
    "01_undisturbed_slow_rotation_A": {"otolith_9d": 2.67, "otolith_6d": 0.70},
    "06_undisturbed_fast_rotation_A": {"otolith_9d": 3.34, "otolith_6d": 1.26},
    "28_disturbed_stationary_magnet_A": {"otolith_9d": 2.59, "otolith_6d": 1.57},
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
