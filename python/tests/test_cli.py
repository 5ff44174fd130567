"""The `otolith` command as a user runs it: demo, simulate → track, overwrite protection."""

import json

import numpy as np
import pytest

from otolith.cli import main
from otolith.recording import read_recording


def test_demo_writes_table_plot_and_json(tmp_path, capsys):
    json_path = tmp_path / "demo.json"
    assert main(["demo", "--duration", "20", "--out", str(tmp_path / "out"), "--json", str(json_path)]) == 0
    printed = capsys.readouterr().out
    assert "gyro_only" in printed and "tilt_yaw" in printed
    assert (tmp_path / "out" / "demo_drift.png").stat().st_size > 10_000
    result = json.loads(json_path.read_text())
    for run in ("gyro_only", "tilt", "tilt_yaw"):
        for key in ("inclination_rmse_deg", "heading_rmse_deg", "final_error_deg"):
            assert np.isfinite(result["runs"][run][key])
    for method in ("neck", "torso", "integrate"):
        assert np.isfinite(result["position"][method]["error_10s_m"])
        assert result["position"][method]["error_60s_m"] is None  # a 20 s session has no 60 s figure
    for method in ("none", "constant_rate", "constant_acceleration", "adaptive"):
        assert np.isfinite(result["prediction_20ms"][method]["mean_deg"])
    assert (tmp_path / "out" / "demo_position.png").stat().st_size > 10_000
    # The three calibration cases, all measured: true values, nothing known, after otolith calibrate.
    for case in ("truth", "nothing", "calibrated"):
        assert case in printed and np.isfinite(result["calibration_cases"][case]["heading_rmse_deg"])
    assert (tmp_path / "out" / "demo_calibration.png").stat().st_size > 10_000
    # The JSON is not replaced without --force.
    assert main(["demo", "--duration", "2", "--out", str(tmp_path / "out"), "--json", str(json_path)]) == 2
    assert "--force" in capsys.readouterr().err


def test_simulate_then_track_round_trip(tmp_path, capsys):
    recording = tmp_path / "session.csv"
    output = tmp_path / "orientation.csv"
    assert main(["simulate", "-o", str(recording), "--duration", "3"]) == 0
    assert read_recording(recording).n_samples == 3000
    assert main(["track", str(recording), "-o", str(output), "--param", "tilt.time_constant_s=1.5"]) == 0
    header = output.read_text().splitlines()[0].split(",")
    assert header[:5] == ["t_s", "qw", "qx", "qy", "qz"]
    quaternions = np.loadtxt(output, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    assert quaternions.shape == (3000, 4)
    assert np.allclose(np.linalg.norm(quaternions, axis=1), 1.0, atol=1e-6)
    # An existing output is kept unless --force; the input is never written over.
    before = output.read_bytes()
    assert main(["track", str(recording), "-o", str(output)]) == 2
    assert output.read_bytes() == before
    assert main(["track", str(recording), "-o", str(recording), "--force"]) == 2
    assert read_recording(recording).n_samples == 3000
    capsys.readouterr()


def test_track_reports_a_bad_parameter_and_a_bad_file(tmp_path, capsys):
    recording = tmp_path / "session.csv"
    main(["simulate", "-o", str(recording), "--duration", "1"])
    assert main(["track", str(recording), "-o", str(tmp_path / "x.csv"), "--param", "yaw.time_constant_s=-2"]) == 2
    assert "yaw.time_constant_s" in capsys.readouterr().err
    broken = tmp_path / "broken.csv"
    broken.write_text("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n0.001,0,zero,0,0,0,9.8\n")
    assert main(["track", str(broken), "-o", str(tmp_path / "y.csv")]) == 2
    error = capsys.readouterr().err
    assert "broken.csv" in error and "3" in error
    assert not (tmp_path / "y.csv").exists()


@pytest.mark.parametrize("args", [["bench"], ["track"], []])
def test_usage_errors_exit_with_status_2(args):
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2


def test_bench_predict_writes_the_documented_json(tmp_path, capsys):
    json_path = tmp_path / "predict.json"
    assert main(["bench", "predict", "--sim", "fast", "--duration", "5", "--horizon", "0.02,0.04",
                 "--json", str(json_path), "--plot", str(tmp_path / "fig9.png")]) == 0
    assert "constant_acceleration" in capsys.readouterr().out
    results = json.loads(json_path.read_text())["results"]
    (dataset,) = results
    for horizon in ("20ms", "40ms"):
        for method in ("none", "constant_rate", "constant_acceleration", "adaptive"):
            entry = results[dataset][horizon][method]
            assert entry["mean_deg"] <= entry["max_deg"]
    assert (tmp_path / "fig9.png").stat().st_size > 10_000
    assert main(["bench", "predict", "--sim", "fast", "--duration", "1", "--horizon", "-0.1"]) == 2
    assert "horizon" in capsys.readouterr().err


def test_bench_predict_cross_validates_over_datasets(tmp_path, capsys):
    json_path = tmp_path / "predict.json"
    assert main(["bench", "predict", "--sim", "fast", "--sim", "default", "--duration", "6", "--horizon", "0.02",
                 "--cv", "--json", str(json_path)]) == 0
    assert "cross-validated" in capsys.readouterr().out
    cv = json.loads(json_path.read_text())["cv"]
    assert set(cv["held_out_pick"]) == set(cv["per_trial"]) == {"sim_fast_seed1", "sim_default_seed1"}
    for row in ("reference", "default", "in_sample", "cross_validated"):
        assert cv["summary"][row]["mean_deg"] <= cv["summary"][row]["max_deg"]


def test_live_stream_tracks_line_by_line_and_skips_malformed_lines(tmp_path):
    import io

    from otolith.stream import track_stream

    recording = tmp_path / "session.csv"
    main(["simulate", "-o", str(recording), "--duration", "0.5"])
    lines = recording.read_text().splitlines()
    stream = io.StringIO("\n".join(lines[:100] + ["0.2,not,a,sample"] + lines[100:]) + "\n")
    sink, errors = io.StringIO(), io.StringIO()
    counts = track_stream(stream, sink, predict_s=0.02, errors=errors)
    rows = sink.getvalue().splitlines()
    assert rows[0] == "t_s,qw,qx,qy,qz,pw,px,py,pz"
    assert len(rows) == 1 + 500 and counts["samples"] == 500 and counts["malformed_lines"] == 1
    assert ":101: skipped" in errors.getvalue()
    values = np.array([[float(v) for v in row.split(",")] for row in rows[1:]])
    assert np.allclose(np.linalg.norm(values[:, 1:5], axis=1), 1.0) and np.allclose(np.linalg.norm(values[:, 5:], axis=1), 1.0)


# The stream and the batch run the same core tracker sample by sample; their outputs differ
# only by float formatting (both round-trip), so they must agree to rounding.
STREAM_BATCH_TOLERANCE = 1e-12


def test_a_stream_through_track_dash_equals_tracking_the_file(tmp_path, monkeypatch):
    recording = tmp_path / "session.csv"
    assert main(["simulate", "-o", str(recording), "--duration", "3"]) == 0
    batch, streamed = tmp_path / "batch.csv", tmp_path / "streamed.csv"
    assert main(["track", str(recording), "-o", str(batch), "--predict", "0.02"]) == 0
    with open(recording, encoding="utf-8") as stdin:
        monkeypatch.setattr("sys.stdin", stdin)
        assert main(["track", "-", "-o", str(streamed), "--predict", "0.02"]) == 0
    batch_table = np.genfromtxt(batch, delimiter=",", names=True)
    stream_table = np.genfromtxt(streamed, delimiter=",", names=True)
    assert len(stream_table) == len(batch_table) == 3000
    for column in ("t_s", "qw", "qx", "qy", "qz", "pw", "px", "py", "pz"):
        assert np.allclose(stream_table[column], batch_table[column], rtol=0, atol=STREAM_BATCH_TOLERANCE), column
