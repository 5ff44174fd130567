"""The prediction benchmark on hand-made motion, with a pure-numpy stand-in for the tracker.

The stand-in integrates the gyro (exact exponential per sample) and predicts with a held
rate (``constant_rate``), a rate changing with the finite-difference acceleration
(``constant_acceleration`` and ``adaptive``) or not at all (``none``): the benchmark's
bookkeeping is then checked against closed-form answers. A last test runs the real
binding.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from otolith import bench_predict as bp
from otolith import metrics

EXACT_DEG = 1e-6  # closed-form cases: rounding and slerp only
RATE_HZ = 200.0
SPIN_RAD_S = 1.0  # constant spin of the test motion


def _exp(v):
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    safe = np.where(angle > 1e-12, angle, 1.0)
    return np.concatenate([np.cos(angle / 2), v * np.where(angle > 1e-12, np.sin(angle / 2) / safe, 0.5)], axis=-1)


def stand_in_track(gyro, accel, mag=None, *, t_s, params=None, predict_s, predict_methods):
    """Same call and result shape as ``otolith.track`` with ``predict_s``."""
    n = len(gyro)
    q = np.zeros((n, 4))
    q[0] = [1.0, 0.0, 0.0, 0.0]
    for i in range(1, n):
        q[i] = metrics.normalise(metrics.multiply(q[i - 1], _exp(gyro[i] * (t_s[i] - t_s[i - 1]))))
    dt = np.diff(t_s, prepend=t_s[0] - (t_s[1] - t_s[0]))
    accel_est = np.vstack([np.zeros(3), np.diff(gyro, axis=0) / dt[1:, None]])
    h = predict_s
    predicted = {}
    for m in predict_methods:
        if m == "none":
            phi = np.zeros_like(gyro)
        elif m == "constant_rate":
            phi = gyro * h
        else:
            phi = gyro * h + 0.5 * accel_est * h * h
        predicted[m] = metrics.normalise(metrics.multiply(q, _exp(phi)))
    return {"quaternions": q, "predicted": predicted, "t_s": t_s}


def spin_dataset(seconds=2.0, with_truth=True):
    """A constant spin about z (the truth is exact), all samples moving."""
    n = int(seconds * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    gyro = np.tile([0.0, 0.0, SPIN_RAD_S], (n, 1))
    data = {"t_s": t, "gyro": gyro, "accel": np.tile([0.0, 0.0, 9.81], (n, 1))}
    if with_truth:
        data["truth_quaternions"] = _exp(np.outer(SPIN_RAD_S * t, [0.0, 0.0, 1.0]))
    return data


def test_result_layout_is_json_ready_with_every_method_and_horizon():
    result = bp.run_predict_bench({"spin": spin_dataset()}, track=stand_in_track)
    json.dumps(result)
    assert set(result["results"]["spin"]) == {"20ms", "40ms", "60ms", "100ms"}
    for horizon in ("20ms", "100ms"):
        row = result["results"]["spin"][horizon]
        assert set(row) == set(bp.METHODS)
        for entry in row.values():
            assert {"mean_deg", "max_deg", "mean_deg_truth", "max_deg_truth",
                    "mean_deg_truth_motion", "max_deg_truth_motion", "n_samples"} <= set(entry)
    assert result["summary"]["20ms"]["adaptive"]["n_datasets"] == 1


def test_errors_against_the_estimate_are_exact_for_a_constant_spin():
    result = bp.run_predict_bench({"spin": spin_dataset()}, track=stand_in_track)
    for h in bp.HORIZONS_S:
        row = result["results"]["spin"][bp.horizon_key(h)]
        # No prediction lags by the angle turned during the horizon.
        assert row["none"]["mean_deg"] == pytest.approx(np.degrees(SPIN_RAD_S * h), abs=EXACT_DEG)
        assert row["none"]["max_deg"] == pytest.approx(np.degrees(SPIN_RAD_S * h), abs=EXACT_DEG)
        for m in ("constant_rate", "constant_acceleration", "adaptive"):
            assert row[m]["mean_deg"] == pytest.approx(0.0, abs=EXACT_DEG)
            assert row[m]["max_deg_truth"] == pytest.approx(0.0, abs=EXACT_DEG)
            assert row[m]["max_deg_truth_motion"] == pytest.approx(0.0, abs=EXACT_DEG)
        # Samples within h of the end have no reference and are not counted.
        n = len(spin_dataset()["t_s"])
        assert row["none"]["n_samples"] == n - int(np.floor(h * RATE_HZ + 1e-9))


def test_slerp_reference_between_samples():
    # 30 ms at 200 Hz falls halfway between samples: still exact for a constant spin.
    result = bp.run_predict_bench({"spin": spin_dataset()}, horizons_s=[0.0325], track=stand_in_track)
    assert result["results"]["spin"]["32ms"]["none"]["mean_deg"] == pytest.approx(np.degrees(0.0325), abs=EXACT_DEG)
    assert result["results"]["spin"]["32ms"]["constant_rate"]["max_deg"] == pytest.approx(0.0, abs=EXACT_DEG)


def test_no_truth_gives_none_and_movement_selects_the_counted_samples():
    data = spin_dataset(with_truth=False)
    data["movement"] = np.zeros(len(data["t_s"]), dtype=bool)
    data["movement"][:100] = True
    result = bp.run_predict_bench({"spin": data}, horizons_s=[0.02], track=stand_in_track)
    entry = result["results"]["spin"]["20ms"]["none"]
    assert entry["mean_deg_truth"] is None and entry["max_deg_truth_motion"] is None
    assert entry["n_samples"] == 100


def test_gyro_threshold_counts_only_moving_samples():
    data = spin_dataset(with_truth=False)
    data["gyro"] = data["gyro"].copy()
    data["gyro"][:200] = 0.0  # still for the first second
    result = bp.run_predict_bench({"s": data}, horizons_s=[0.02], track=stand_in_track)
    assert result["results"]["s"]["20ms"]["none"]["n_samples"] == len(data["t_s"]) - 200 - 4


def test_summary_averages_means_and_takes_the_worst_worst():
    slow = spin_dataset()
    fast = spin_dataset()
    fast["gyro"] = fast["gyro"] * 3.0
    fast.pop("truth_quaternions")
    result = bp.run_predict_bench({"slow": slow, "fast": fast}, horizons_s=[0.02], track=stand_in_track)
    s = result["summary"]["20ms"]["none"]
    assert s["mean_deg"] == pytest.approx(np.degrees(0.02) * 2.0, abs=EXACT_DEG)
    assert s["max_deg"] == pytest.approx(np.degrees(0.06), abs=EXACT_DEG)
    assert s["mean_deg_truth"] == pytest.approx(np.degrees(0.02), abs=EXACT_DEG)  # only `slow` has truth


def test_format_table_lists_methods_and_horizons():
    result = bp.run_predict_bench({"a": spin_dataset(), "b": spin_dataset()}, track=stand_in_track)
    text = bp.format_table(result)
    for word in ("method", "20ms", "100ms", "constant_acceleration", "adaptive", "all datasets"):
        assert word in text
    assert "0.000 / 0.000" in bp.format_table(result, "truth_motion")


def test_window_plot_is_written(tmp_path):
    path = bp.write_window_plot(spin_dataset(5.0), tmp_path / "fig9.png", track=stand_in_track)
    assert path.is_file() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="horizon"):
        bp.prediction_errors(spin_dataset(), -0.01, track=stand_in_track)
    bad = spin_dataset()
    bad["accel"] = bad["accel"][:-1]
    with pytest.raises(ValueError, match="accel"):
        bp.run_predict_bench({"bad": bad}, track=stand_in_track)
    bad = spin_dataset()
    bad["t_s"] = bad["t_s"][::-1]
    with pytest.raises(ValueError, match="t_s"):
        bp.run_predict_bench({"bad": bad}, track=stand_in_track)


def test_real_binding_on_the_simulator_ranks_the_methods():
    import otolith

    sim = otolith.simulate(seed=1, duration_s=12.0, preset="fast")
    result = bp.run_predict_bench({"sim": sim}, horizons_s=[0.02, 0.1])
    row = result["results"]["sim"]["20ms"]
    assert row["none"]["mean_deg"] > row["constant_rate"]["mean_deg"] > row["constant_acceleration"]["mean_deg"]
    assert row["adaptive"]["mean_deg"] <= row["constant_acceleration"]["mean_deg"] * 1.05


# Issue 11's target: on the still preset the default method's jitter at most this times
# that of no prediction at every horizon a user would use (measured 1.00 at 20-100 ms with
# the default horizon shortening, seed 1, 30 s; 1.06/1.51 at 20/40 ms without it).
STILL_JITTER_RATIO_BOUND = 1.2
USER_HORIZONS_S = (0.02, 0.05)


def test_jitter_on_the_still_preset_stays_near_no_prediction():
    import otolith

    sim = otolith.simulate(seed=1, duration_s=30.0, preset="still")
    result = bp.run_predict_bench({"still": sim}, horizons_s=USER_HORIZONS_S)
    default = result["default_method"]
    assert default == otolith.default_params()["prediction"]["method"]
    for horizon in USER_HORIZONS_S:
        row = result["results"]["still"][bp.horizon_key(horizon)]
        assert all(row[m]["jitter_deg"] > 0.0 for m in bp.METHODS)
        assert row[default]["jitter_deg"] <= STILL_JITTER_RATIO_BOUND * row["none"]["jitter_deg"], horizon


def test_without_horizon_shortening_the_still_jitter_grows():
    # What the shortening earns: constant acceleration's jitter without it, well above
    # no prediction's at 50 ms.
    import otolith

    sim = otolith.simulate(seed=1, duration_s=30.0, preset="still")
    params = otolith.default_params()
    params["prediction"]["slow_rate_rad_s"] = 0.0
    result = bp.run_predict_bench({"still": sim}, horizons_s=[0.05], params=params)
    row = result["results"]["still"]["50ms"]
    assert row["constant_acceleration"]["jitter_deg"] > 2.0 * row["none"]["jitter_deg"]
    assert row["adaptive"]["jitter_deg"] > row["none"]["jitter_deg"]


# Issue 11's accuracy targets on the BROAD rotation trials at 20 ms: the default method's
# mean error at most this fraction of constant acceleration's (measured 0.741), and its
# worst case no higher than constant acceleration's, on every trial (measured 4.82° against
# 6.22° over the trials; on each trial 0.37–0.95 of constant acceleration's).
BROAD_MEAN_RATIO_BOUND = 0.75


def test_broad_rotation_accuracy_at_20ms(broad_dir):
    datasets, missing = bp.broad_rotation_datasets(broad_dir)
    assert datasets, f"no BROAD rotation trial in {broad_dir} (missing: {missing})"
    result = bp.run_predict_bench(datasets, horizons_s=[0.02], methods=["constant_acceleration", "adaptive"])
    summary = result["summary"]["20ms"]
    assert summary["adaptive"]["mean_deg"] <= BROAD_MEAN_RATIO_BOUND * summary["constant_acceleration"]["mean_deg"]
    for name, row in result["results"].items():
        assert row["20ms"]["adaptive"]["max_deg"] <= row["20ms"]["constant_acceleration"]["max_deg"], name


def test_cross_validation_layout_and_picks():
    # The stand-in ignores the parameters: every candidate scores alike, so the defaults
    # are picked, in sample and for every held-out dataset.
    import otolith

    datasets = {"a": spin_dataset(1.0), "b": spin_dataset(1.5)}
    default = otolith.default_params()["prediction"]["adaptive_disagreement_ratio"]
    grid = {"prediction.adaptive_disagreement_ratio": (0.05, default)}
    cv = bp.cross_validate(datasets, grid, track=stand_in_track)
    json.dumps(cv)
    assert len(cv["candidates"]) == 2
    assert cv["in_sample_pick"] == cv["default_index"]
    assert set(cv["held_out_pick"].values()) == {cv["default_index"]}
    assert set(cv["per_trial"]) == {"a", "b"}
    summary = cv["summary"]
    assert summary["cross_validated"] == summary["default"]
    assert "cross-validated" in bp.format_cv_table(cv)
    with pytest.raises(ValueError, match="at least 2"):
        bp.cross_validate({"a": spin_dataset(1.0)}, grid, track=stand_in_track)
