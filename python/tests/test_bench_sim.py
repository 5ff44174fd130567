"""The BROAD proxy bench: BROAD-like inputs, scores against the simulator's truth, ratios to VQF, the CLI."""

from __future__ import annotations

import json

import numpy as np

from otolith import simulate
from otolith.bench_sim import broad_like, format_table, movement, run_sim_bench
from otolith.cli import main

# BROAD's 30 s of initial rest, then 15 s of motion.
SHORT_S = 45.0
INITIAL_REST_S = 30.0
EXACT = 1e-12
# Every filter tracks a 20 s simulated session to within a few degrees.
SANE_SCORE_DEG = 5.0


def test_broad_like_undoes_the_device_errors():
    session = simulate(seed=2, duration_s=2.0, preset="room", rate_hz=285.714, mag_rate_hz=285.714)
    gyro, accel, mag = broad_like(session)
    # At rest (first 2 s) the calibrated magnetometer reads the true field's norm, the
    # accelerometer gravity without the offset.
    assert np.isfinite(mag).all()
    norms = np.linalg.norm(mag, axis=1)
    assert norms.std() < 1.0 and 40.0 < norms.mean() < 60.0
    assert abs(np.linalg.norm(accel, axis=1).mean() - 9.80665) < 0.05
    raw_gyro = np.asarray(session["gyro"])
    assert np.allclose(gyro @ np.asarray(session["gyro_scale"]).T, raw_gyro, atol=EXACT)


def test_scoring_starts_with_the_motion():
    session = simulate(seed=1, duration_s=SHORT_S, preset="vibration", rate_hz=285.714, mag_rate_hz=285.714)
    mask = movement(session)
    t_s = np.asarray(session["t_s"])
    assert not mask[t_s <= INITIAL_REST_S].any() and mask[t_s > INITIAL_REST_S + 0.01].all()


def test_bench_scores_every_filter_and_takes_ratios_to_vqf():
    result = run_sim_bench(["combined", "magnet"], [1, 2], duration_s=SHORT_S)
    for preset in ("combined", "magnet"):
        for seed in ("1", "2"):
            cell = result["runs"][preset][seed]
            assert set(cell) == {"otolith_9d", "otolith_6d", "vqf_9d", "vqf_6d"}
            for key, values in cell.items():
                assert 0.0 < values["score_deg"] < SANE_SCORE_DEG, (preset, seed, key, values)
            assert cell["vqf_9d"]["ratio_to_vqf"] == 1.0
            expected = cell["otolith_9d"]["total_deg"] / cell["vqf_9d"]["total_deg"]
            assert abs(cell["otolith_9d"]["ratio_to_vqf"] - expected) < EXACT
            expected = cell["otolith_6d"]["inclination_deg"] / cell["vqf_6d"]["inclination_deg"]
            assert abs(cell["otolith_6d"]["ratio_to_vqf"] - expected) < EXACT
    summary = result["filters"]["otolith_9d"]
    ratios = [result["runs"][p][s]["otolith_9d"]["ratio_to_vqf"] for p in ("combined", "magnet") for s in ("1", "2")]
    assert abs(summary["geomean_ratio_to_vqf"] - float(np.exp(np.mean(np.log(ratios))))) < EXACT
    assert summary["worst_ratio_to_vqf"] == max(ratios)
    drift = result["heading_drift"]
    assert drift["n_trials"] == 4
    for name, row in drift["trials"].items():
        preset, seed = name.split("/")
        assert row["otolith_9d"] == result["runs"][preset][seed]["otolith_9d"]["heading_wander_deg"]
    table = format_table(result)
    assert "combined" in table and "worst:" in table and "heading wander" in table


def test_cli_writes_json_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "sim.json"
    args = ["bench", "sim", "--presets", "vibration", "--seeds", "3", "--duration", "40", "--quiet",
            "--filters", "otolith_6d,vqf_6d", "--json", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert set(result["runs"]["vibration"]["3"]) == {"otolith_6d", "vqf_6d"}
    assert main(args) != 0
    assert "exists" in capsys.readouterr().err


def test_a_session_without_motion_is_refused_with_one_line(capsys):
    # Shorter than the presets' initial rest: nothing to score, said so (not a table of NaN).
    assert main(["bench", "sim", "--presets", "room", "--seeds", "1", "--duration", "10", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no motion to score" in err
