"""Device calibration as a user gets it: simulate --factory-calibration, calibrate on the
spin routine, track --calibration; the Python API; bad files refused naming the field."""

import json

import numpy as np
import pytest

import otolith
from otolith.calibration_eval import run_cases
from otolith.cli import main
from otolith.metrics import error_angles

#: Heading RMSE after calibrating, 60 s default session (issue 8: ≤ 2° over 300 s, measured
#: by `otolith bench calibration`).
HEADING_BOUND_DEG = 2.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """spin.csv, factory.json and device.json made with the CLI, as the README shows."""
    folder = tmp_path_factory.mktemp("calibration")
    spin, factory, device = folder / "spin.csv", folder / "factory.json", folder / "device.json"
    assert main(["simulate", "--preset", "spin", "--seed", "3", "-o", str(spin),
                 "--factory-calibration", str(factory)]) == 0
    assert main(["calibrate", str(spin), "-o", str(device), "--quiet"]) == 0
    return {"spin": spin, "factory": factory, "device": device, "folder": folder}


def test_factory_file_holds_scale_and_offset_not_the_magnetometer(files):
    factory = json.loads(files["factory"].read_text())
    session = otolith.simulate(seed=3, preset="spin", duration_s=0.01)
    assert factory["format"] == otolith._otolith.CALIBRATION_FORMAT and factory["version"] == 1
    assert np.allclose(factory["gyro"]["scale"], session["gyro_scale"])
    assert np.allclose(factory["accel"]["offset_mps2"], session["accel_offset"])
    assert "mag" not in factory


def test_calibrate_recovers_the_device_and_refuses_to_overwrite(files, capsys):
    device = json.loads(files["device"].read_text())
    session = otolith.simulate(seed=3, preset="default", duration_s=0.01)
    true_hard_iron, _ = session["mag_calibration"]
    assert np.linalg.norm(np.subtract(device["mag"]["hard_iron_ut"], true_hard_iron)) < 0.1
    assert device["mag"]["fit"]["method"] == "ellipsoid"
    before = files["device"].read_bytes()
    assert main(["calibrate", str(files["spin"]), "-o", str(files["device"]), "--quiet"]) == 2
    assert "--force" in capsys.readouterr().err
    assert files["device"].read_bytes() == before
    # Never the input, even with --force.
    assert main(["calibrate", str(files["spin"]), "-o", str(files["spin"]), "--quiet", "--force"]) == 2


def test_calibrate_a_live_stream(files, monkeypatch, capsys):
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO(files["spin"].read_text()))
    output = files["folder"] / "live.json"
    assert main(["calibrate", "-", "-o", str(output)]) == 0
    captured = capsys.readouterr()
    assert "coverage" in captured.err and "accepted" in captured.out
    assert json.loads(output.read_text())["mag"] == json.loads(files["device"].read_text())["mag"]


def test_calibrate_prints_quality_and_refuses_a_seated_session(files, capsys):
    seated = files["folder"] / "seated.csv"
    assert main(["simulate", "--seed", "3", "--duration", "30", "-o", str(seated)]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(seated), "-o", str(files["folder"] / "no.json")]) == 1
    captured = capsys.readouterr()
    assert "ellipsoid" in captured.out and "residual" in captured.out and "axis ratio" in captured.out
    refusal = [line for line in captured.err.splitlines() if line.startswith("otolith calibrate")]
    assert len(refusal) == 1 and "refused" in refusal[0] and "coverage" in refusal[0]
    assert "coverage" in captured.err  # the progress display
    assert not (files["folder"] / "no.json").exists()


def test_track_with_factory_and_device_files(files, capsys):
    session = files["folder"] / "session.csv"
    output = files["folder"] / "orientation.csv"
    assert main(["simulate", "--seed", "3", "--duration", "60", "-o", str(session)]) == 0
    assert main(["track", str(session), "-o", str(output), "--calibration", str(files["factory"]),
                 "--calibration", str(files["device"])]) == 0
    capsys.readouterr()
    truth = otolith.simulate(seed=3, duration_s=60)["truth_quaternions"]
    quaternions = np.loadtxt(output, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    _, heading, _ = error_angles(quaternions, truth)
    assert np.degrees(np.sqrt(np.mean(heading ** 2))) <= HEADING_BOUND_DEG


def test_the_simulators_factory_text_is_a_calibration(files):
    """simulate()'s factory_calibration (JSON text) goes straight into track(), the same as
    the file the CLI wrote from it."""
    session = otolith.simulate(seed=3, duration_s=2.0, preset="spin")
    args = (session["gyro"], session["accel"], session["mag"])
    from_text = otolith.track(*args, t_s=session["t_s"], calibration=session["factory_calibration"])
    from_file = otolith.track(*args, t_s=session["t_s"], calibration=files["factory"])
    assert np.array_equal(from_text["quaternions"], from_file["quaternions"])


def test_calibrated_heading_matches_the_truth_case():
    cases = run_cases(seed=5, duration_s=60.0)
    assert cases["calibrated"]["heading_rmse_deg"] <= HEADING_BOUND_DEG
    assert cases["nothing"]["heading_rmse_deg"] > cases["calibrated"]["heading_rmse_deg"]


def test_tracker_saves_and_loads_its_calibration(files, tmp_path):
    tracker = otolith.Tracker()
    tracker.load_calibration([files["factory"], files["device"]])
    saved = tracker.save_calibration(tmp_path / "saved.json")
    assert saved["mag"]["hard_iron_ut"] == json.loads(files["device"].read_text())["mag"]["hard_iron_ut"]
    assert saved["gyro"]["scale"] == json.loads(files["factory"].read_text())["gyro"]["scale"]
    other = otolith.Tracker()
    other.load_calibration(tmp_path / "saved.json")
    assert other.calibration() == saved
    with pytest.raises(FileExistsError):
        tracker.save_calibration(tmp_path / "saved.json")
    # otolith.track returns what the tracker ended with, ready to save back.
    session = otolith.simulate(seed=3, duration_s=2)
    result = otolith.track(session["gyro"], session["accel"], session["mag"], t_s=session["t_s"],
                           calibration=saved)
    assert result["calibration"]["mag"]["hard_iron_ut"] == saved["mag"]["hard_iron_ut"]


def _refusal(tmp_path, text):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError) as caught:
        otolith.Tracker().load_calibration(path)
    message = str(caught.value)
    assert str(path) in message
    return message


def test_bad_files_are_refused_naming_the_field(files, tmp_path, capsys):
    good = json.loads(files["device"].read_text())

    def with_value(section, key, value):
        changed = json.loads(json.dumps(good))
        changed[section][key] = value
        return json.dumps(changed)

    assert "version" in _refusal(tmp_path, json.dumps({**good, "version": 2}))
    assert "format" in _refusal(tmp_path, json.dumps({**good, "format": "something-else"}))
    assert "not valid JSON" in _refusal(tmp_path, '{"format": "otolith-device-calibration", "versi')
    assert "not a device calibration" in _refusal(tmp_path, '[1, 2]')
    assert "not a device calibration" in _refusal(tmp_path, '{"version": 1}')
    assert "mag.soft_iron" in _refusal(tmp_path, with_value("mag", "soft_iron", [[1, 0, 0], [0, 1, 0], [0, 0, 0]]))
    assert "mag.soft_iron" in _refusal(tmp_path, with_value("mag", "soft_iron", [[1e-100, 0, 0], [0, 1e-100, 0],
                                                                                  [0, 0, 1e-100]]))
    assert "mag.hard_iron_ut" in _refusal(tmp_path, with_value("mag", "hard_iron_ut", [1e200, 0, 0]))
    assert "mag.hard_iron_ut" in _refusal(tmp_path, with_value("mag", "hard_iron_ut", [1, 2]))
    assert "mag.hard_iron_ut" in _refusal(tmp_path, with_value("mag", "hard_iron_ut", ["a", 2, 3]))
    assert "unknown field" in _refusal(tmp_path, with_value("mag", "hard_iron", [1, 2, 3]))
    assert "mag.hard_iron_ut" in _refusal(tmp_path, json.dumps(good).replace(
        str(good["mag"]["hard_iron_ut"][0]), "1e999", 1))
    table = {"temperature_min_c": -10.0, "bin_width_c": 1.0, "bin_count": 64,
             "bins": [{"temperature_c": 25.0, "bias_rad_s": [10.0, 0.0, 0.0], "weight_s": 1.0}]}
    assert "gyro.bias_table.bins" in _refusal(tmp_path, json.dumps({**good, "gyro": {"bias_table": table}}))
    tiny = [[1e-100, 0, 0], [0, 1e-100, 0], [0, 0, 1e-100]]
    assert "gyro.scale" in _refusal(tmp_path, json.dumps({**good, "gyro": {"scale": tiny}}))
    # Nothing bad was loaded: a tracker given the good file after refusals tracks finitely.
    tracker = otolith.Tracker()
    tracker.load_calibration(good)
    session = otolith.simulate(seed=3, duration_s=1)
    for i in range(0, 1000, 10):
        q, _, _ = tracker.update(session["t_s"][i], session["gyro"][i], session["accel"][i])
        assert np.all(np.isfinite(q))
    # Through the CLI: one line, exit status 2.
    session = tmp_path / "session.csv"
    assert main(["simulate", "--duration", "1", "-o", str(session)]) == 0
    capsys.readouterr()
    (tmp_path / "bad.json").write_text(json.dumps({**good, "version": 2}))
    assert main(["track", str(session), "-o", str(tmp_path / "o.csv"), "--calibration", str(tmp_path / "bad.json")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "version" in error and "bad.json" in error
