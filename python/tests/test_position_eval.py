"""The position evaluation (paper Fig. 11): bookkeeping with a stand-in simulator and
tracker whose errors are known in closed form, and, when the binding provides
``simulate``/``track(position=...)``, the comparison itself on real simulated sessions."""

from __future__ import annotations


import json

import numpy as np
import pytest

from otolith import position_eval as pe

RATE_HZ = 50.0
EXACT_M = 1e-12  # closed-form errors: only rounding
NECK_ERROR_M = 0.03
TORSO_ERROR_PER_S = 0.002  # m/s, a linear drift
INTEGRATE_GAIN = 0.2  # m/s², error ½ a t²

# Bounds for the real comparison, from measurement (otolith-sim default sessions, seeds
# 1–3, 60 s, the tracker's own orientation): torso ≤ 0.20 m, neck ≤ 0.21 m, integrate
# ≥ 48 m at 60 s (2026-12-15; it was ≥ 100 m before the inclination improved). The bounds
# leave margin; the paper reports > 500 m and < 1.1 m.
TORSO_BOUND_60S_M = 0.5
NECK_BOUND_60S_M = 0.5
INTEGRATE_MIN_60S_M = 25.0


def stand_in_simulate(seed, duration_s, preset="default"):
    n = int(round(duration_s * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    rng = np.random.default_rng(seed)
    truth = np.column_stack([0.01 * np.sin(t + seed), 0.02 * np.cos(t), np.zeros(n)])
    mag = np.full((n, 3), np.nan)
    mag[::5] = [0.0, 20.0, -40.0]
    return {
        "t_s": t,
        "gyro": rng.normal(0.0, 0.01, (n, 3)),
        "accel": np.tile([0.0, 0.0, 9.81], (n, 1)),
        "mag": mag,
        "truth_quaternions": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
        "truth_position": truth,
        "seed": seed,
        "factory_calibration": '{"format": "otolith-device-calibration", "version": 1}',
    }


def error_of(method, t, seed):
    """The closed-form error each stand-in method makes, m."""
    return {
        "neck": NECK_ERROR_M + 0.0 * t,
        "torso": TORSO_ERROR_PER_S * t * seed,
        "integrate": 0.5 * INTEGRATE_GAIN * t**2,
    }[method]


class StandInTrack:
    """Returns the truth displaced along x by the method's known error; records calls."""

    def __init__(self):
        self.calls = []
        self.sessions = {}
        self.presets = []

    def __call__(self, gyro, accel, mag, *, t_s, position, params=None, temperature_c=None, calibration=None):
        self.calls.append({"position": position, "params": params, "n": len(t_s), "has_mag": mag is not None,
                           "calibration": calibration})
        seed = self.sessions[id(gyro)]
        session = stand_in_simulate(seed, len(t_s) / RATE_HZ)
        estimate = session["truth_position"].copy()
        estimate[:, 0] += error_of(position, np.asarray(t_s), seed)
        return {"position": estimate, "quaternions": session["truth_quaternions"]}


def run_stand_in(seeds, duration_s, **kwargs):
    track = StandInTrack()

    def simulate(seed, duration_s, preset):
        track.presets.append(preset)
        session = stand_in_simulate(seed, duration_s)
        track.sessions[id(session["gyro"])] = seed
        return session

    return pe.run_position_eval(seeds, duration_s, simulate=simulate, track=track, **kwargs), track


def test_errors_at_10_and_60_s_are_the_known_ones():
    seeds = [1, 2, 3]
    result, track = run_stand_in(seeds, 60.0)
    assert result["seeds"] == seeds
    assert set(result["position"]) == set(pe.METHODS)
    last_t = (60.0 * RATE_HZ - 1) / RATE_HZ  # the "60 s" error is the last sample's
    for method in pe.METHODS:
        summary = result["position"][method]
        expected_10 = [error_of(method, 10.0, s) for s in seeds]
        expected_60 = [error_of(method, last_t, s) for s in seeds]
        assert summary["error_10s_m_per_seed"] == pytest.approx(expected_10, abs=EXACT_M)
        assert summary["error_60s_m_per_seed"] == pytest.approx(expected_60, abs=EXACT_M)
        assert summary["error_10s_m"] == pytest.approx(np.mean(expected_10), abs=EXACT_M)
        assert summary["error_60s_m"] == pytest.approx(np.mean(expected_60), abs=EXACT_M)
        assert summary["error_60s_m_max"] == pytest.approx(max(expected_60), abs=EXACT_M)
        assert summary["error_m"].shape == (len(seeds), len(result["t_s"]))
    # One tracker run per seed and method, each asking for its method by name, with the mag.
    assert sorted(c["position"] for c in track.calls) == sorted(list(pe.METHODS) * len(seeds))
    assert all(c["has_mag"] and c["n"] == 60 * RATE_HZ for c in track.calls)


def test_rms_and_curves_match_the_closed_form():
    result, _ = run_stand_in([2], 20.0, methods=["integrate"])
    t = np.arange(int(20.0 * RATE_HZ)) / RATE_HZ
    expected_rms = np.sqrt(np.mean(error_of("integrate", t, 2) ** 2))
    summary = result["position"]["integrate"]
    assert summary["rms_m"] == pytest.approx(expected_rms, rel=1e-12)
    # Curves are sampled at the plotting times (the last sample at or before each).
    plot_t = result["t_s"]
    sample_index = np.minimum(np.floor(plot_t * RATE_HZ + 1e-6), len(t) - 1)
    assert summary["error_m"][0] == pytest.approx(error_of("integrate", sample_index / RATE_HZ, 2), abs=EXACT_M)
    # A session shorter than 60 s reports its last sample as the "60 s" error.
    assert summary["error_60s_m"] == pytest.approx(error_of("integrate", t[-1], 2), abs=EXACT_M)


def test_params_are_passed_through():
    params = {"position_model": {"torso_length_m": 0.55}}
    _, track = run_stand_in([1], 12.0, methods=["torso"], params=params)
    assert track.calls[0]["params"] == params


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="unknown position method"):
        run_stand_in([1], 5.0, methods=["walk"])
    with pytest.raises(ValueError, match="seed"):
        run_stand_in([], 5.0)
    with pytest.raises(ValueError, match="duration_s"):
        run_stand_in([1], float("nan"))


def test_preset_and_factory_calibration_reach_the_simulator_and_the_tracker():
    _, track = run_stand_in([1], 5.0, methods=["neck"], preset="slow", factory_calibration=True)
    assert track.presets == ["slow"]
    assert track.calls[0]["calibration"] == {"format": "otolith-device-calibration", "version": 1}
    _, track = run_stand_in([1], 5.0, methods=["neck"])
    assert track.presets == ["default"] and track.calls[0]["calibration"] is None


def test_bench_position_prints_the_table_and_writes_json_and_plot(tmp_path, capsys):
    from otolith.cli import main

    json_path, png = tmp_path / "position.json", tmp_path / "fig11.png"
    args = ["bench", "position", "--seeds", "1,2", "--duration", "12", "--json", str(json_path), "--plot", str(png),
            "--param", "position_model.torso_length_m=0.55"]
    assert main(args) == 0
    assert "integrate" in capsys.readouterr().out
    result = json.loads(json_path.read_text())
    assert result["seeds"] == [1, 2] and result["params"] == {"position_model": {"torso_length_m": 0.55}}
    for method in pe.METHODS:
        assert len(result["position"][method]["error_10s_m_per_seed"]) == 2
        assert "error_m" not in result["position"][method]
    assert result["position"]["integrate"]["error_10s_m"] > 10 * result["position"]["torso"]["error_10s_m"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(args) == 2, "an existing output is replaced only with --force"
    assert "exists" in capsys.readouterr().err


def test_a_bad_position_shape_is_an_error():
    def track(gyro, accel, mag, **kwargs):
        return {"position": np.zeros((len(gyro), 2))}

    with pytest.raises(ValueError, match="shape"):
        pe.run_position_eval([1], 5.0, simulate=stand_in_simulate, track=track)


def test_plot_is_written_as_png(tmp_path):
    result, _ = run_stand_in([1, 2], 15.0)
    png = tmp_path / "fig11.png"
    assert pe.write_position_plot(result, png) == png
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(data) > 5000
    assert "integrate" in pe.format_table(result)


def test_the_kinematic_model_stays_bounded_while_double_integration_explodes(tmp_path):
    result = pe.run_position_eval([1, 2, 3], 60.0)
    position = result["position"]
    assert position["torso"]["error_60s_m_max"] < TORSO_BOUND_60S_M
    assert position["neck"]["error_60s_m_max"] < NECK_BOUND_60S_M
    assert min(position["integrate"]["error_60s_m_per_seed"]) > INTEGRATE_MIN_60S_M
    pe.write_position_plot(result, tmp_path / "fig11.png")
