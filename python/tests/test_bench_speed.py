"""``otolith bench speed`` and the speed column of ``otolith bench broad``."""

import json

import numpy as np
import pytest

from otolith import _otolith, track
from otolith.bench_broad import speed_ratio_to_vqf
from otolith.bench_speed import STAGES
from otolith.cli import main

SECONDS = 5.0  # a short session: the figures' shape, not their values, is tested here


def test_bench_speed_writes_the_distribution_and_stages(tmp_path, capsys):
    out = tmp_path / "speed.json"
    status = main(["bench", "speed", "--seconds", str(SECONDS), "--repeats", "1", "--stages", "--json", str(out)])
    result = json.loads(out.read_text())
    assert status == (0 if result["over_20us"] == 0 else 1)
    assert result["samples"] == int(SECONDS * 1000)
    assert 0 < result["p50_ns"] <= result["p99_ns"] <= result["p999_ns"] <= result["max_ns"]
    assert result["mean_ns"] > 0 and result["untimed_mean_ns"] > 0
    assert 0.0 <= result["max_at_s"] <= SECONDS
    assert result["state_bytes"] > 0 and result["tracker_bytes"] >= result["state_bytes"]
    assert set(STAGES) < set(result["stage_ns"])
    assert "p99.9" in capsys.readouterr().out


def test_bench_speed_rejects_a_bad_length():
    with pytest.raises(ValueError, match="seconds"):
        _otolith.speed(0.0)


def test_speed_ratio_to_vqf_pairs_9d_and_6d():
    speed = {"otolith_9d": 0.5, "otolith_6d": 0.25, "vqf_9d": 1.0, "vqf_6d": 1.0, "madgwick_6d": None}
    assert speed_ratio_to_vqf(speed, "otolith_9d") == pytest.approx(2.0)
    assert speed_ratio_to_vqf(speed, "otolith_6d") == pytest.approx(4.0)
    assert speed_ratio_to_vqf(speed, "madgwick_6d") is None
    assert speed_ratio_to_vqf({"otolith_9d": 0.5}, "otolith_9d") is None


def test_a_batch_without_prediction_gives_the_same_orientations():
    session = _otolith.simulate(duration_s=5.0, preset="fast")
    args = (session["gyro"], session["accel"], session["mag"])
    plain = track(*args, t_s=session["t_s"], diagnostics=False)["quaternions"]
    predicting = track(*args, t_s=session["t_s"], predict_s=0.02)["quaternions"]
    np.testing.assert_array_equal(plain, predicting)
