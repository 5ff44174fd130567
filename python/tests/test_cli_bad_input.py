"""`otolith` as a hostile user runs it: every user error is one clear line, never a traceback,
never a replaced device, never a file left behind (issue 10, defects 1, 4, 5 and 7)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from otolith.cli import main

HEADER = "t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z"


def otolith(*args, stdin=None, stdout=subprocess.PIPE, **kwargs):
    """The CLI in a child process, as a user starts it."""
    return subprocess.Popen([sys.executable, "-m", "otolith", *map(str, args)], stdin=stdin, stdout=stdout,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def one_clear_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "session.csv"
    assert main(["simulate", "-o", str(path), "--duration", "2"]) == 0
    return path


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    """Long enough (≈ 2 s to track) to be interrupted mid-run."""
    path = tmp_path_factory.mktemp("long") / "long.csv"
    rows = 1_500_000
    with open(path, "w") as handle:
        handle.write(HEADER + "\n")
        for start in range(0, rows, 100_000):
            handle.write("".join(f"{i / 1000.0!r},0.01,0.02,0.03,0.0,0.0,9.81\n" for i in range(start, start + 100_000)))
    return path


@pytest.mark.parametrize("kind", ["device", "fifo", "symlink"])
def test_force_replaces_only_a_regular_file(tmp_path, recording, kind, capsys):
    if kind == "device":
        target = Path("/dev/null")
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)
    else:
        (tmp_path / "real.csv").write_text("precious\n")
        target = tmp_path / "link.csv"
        target.symlink_to(tmp_path / "real.csv")
    before = os.lstat(target)
    assert main(["track", str(recording), "-o", str(target), "--force"]) == 2
    assert "not a regular file" in one_clear_line(capsys.readouterr().err)
    after = os.lstat(target)
    assert (after.st_mode, after.st_ino, after.st_rdev) == (before.st_mode, before.st_ino, before.st_rdev)


@pytest.mark.parametrize("signal_number, status, word", [(signal.SIGINT, 130, "interrupted"),
                                                         (signal.SIGTERM, 143, "terminated")])
def test_a_signal_mid_run_is_one_line_and_leaves_no_temporary_file(tmp_path, long_recording, signal_number,
                                                                   status, word):
    child = otolith("track", long_recording, "-o", tmp_path / "out.csv")
    deadline = time.monotonic() + 30
    while not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):  # the run has started writing
        assert time.monotonic() < deadline and child.poll() is None, child.communicate()
        time.sleep(0.01)
    child.send_signal(signal_number)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == status
    assert word in one_clear_line(stderr)
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_in_stream_mode_is_one_line(recording):
    child = otolith("track", "-", "-o", "-", stdin=subprocess.PIPE)
    child.stdin.write(recording.read_text().splitlines()[0] + "\n")
    child.stdin.flush()
    assert child.stdout.readline().startswith("t_s,qw")
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=30)
    assert child.returncode == 130
    assert "interrupted" in one_clear_line(stderr.replace("0 samples", ""))  # the summary is not printed


@pytest.mark.parametrize("output", ["-", "file"])
def test_a_full_disk_on_stdout_is_one_line(tmp_path, recording, output):
    target = "-" if output == "-" else tmp_path / "out.csv"
    with open("/dev/full", "w") as full:
        child = otolith("track", recording, "-o", target, stdout=full)
        _, stderr = child.communicate(timeout=60)
    assert child.returncode == 1
    assert "No space left on device" in one_clear_line(stderr)


@pytest.mark.parametrize("param, fragment", [("prediction.method=3", "unknown prediction method"),
                                             ("integration=3", "integration"),
                                             ("mag_calibration.min_points=-1", "whole number"),
                                             ("tilt.time_constant_s=1_0", "a number"),
                                             ("tilt.nope=1", "unknown parameter"),
                                             ("tilt=1", "group"),
                                             ("tilt.time_constant_s=none", "tilt.time_constant_s"),
                                             ("mag_delay.learn=none", "true or false")])
def test_bad_param_values_are_one_line(tmp_path, recording, param, fragment, capsys):
    assert main(["track", str(recording), "-o", str(tmp_path / "out.csv"), "--param", param]) == 2
    assert fragment in one_clear_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_a_broad_trial_is_tracked_beside_a_malformed_trials_json(tmp_path, capsys):
    import scipy.io

    n = 500
    rng = np.random.default_rng(1)
    scipy.io.savemat(tmp_path / "01_trial.mat", {
        "imu_gyr": rng.normal(scale=0.01, size=(n, 3)), "imu_acc": np.tile([0.0, 0.0, 9.81], (n, 1)),
        "imu_mag": np.tile([0.0, 20.0, -40.0], (n, 1)), "opt_quat": np.tile([1.0, 0, 0, 0], (n, 1)),
        "opt_pos": np.zeros((n, 3)), "movement": np.ones((n, 1), dtype=np.uint8),
        "sampling_rate": np.array([[286.3]])})
    (tmp_path / "trials.json").write_text('{"trials": {"01_trial": {"groups": 3}')  # cut off
    output = tmp_path / "out.csv"
    assert main(["track", str(tmp_path / "01_trial.mat"), "--format", "broad", "-o", str(output),
                 "--predict", "0.02"]) == 0
    assert output.read_text().splitlines()[0].startswith("t_s,qw,qx,qy,qz,pw,px,py,pz,")
    capsys.readouterr()


def test_dash_output_with_a_file_input_writes_stdout(tmp_path, recording, capfd):
    os.chdir(tmp_path)
    assert main(["track", str(recording), "-o", "-"]) == 0
    out, err = capfd.readouterr()
    assert not (tmp_path / "-").exists()
    lines = out.splitlines()
    assert lines[0].startswith("t_s,qw,qx,qy,qz,sample_skipped") and len(lines) == 2001
    assert "2000 samples" in err


def test_predict_and_position_are_honoured_for_a_file(tmp_path, recording, capsys):
    output = tmp_path / "out.csv"
    assert main(["track", str(recording), "-o", str(output), "--predict", "0.05", "--param", "position=neck"]) == 0
    header = output.read_text().splitlines()[0].split(",")
    assert header[5:12] == ["pw", "px", "py", "pz", "position_x", "position_y", "position_z"]
    values = np.loadtxt(output, delimiter=",", skiprows=1)
    assert np.allclose(np.linalg.norm(values[:, 5:9], axis=1), 1.0)
    assert not np.allclose(values[:, 5:9], values[:, 1:5])  # a prediction, not a copy
    assert np.isfinite(values[:, 9:12]).all()
    capsys.readouterr()


def test_progress_bar_only_on_a_terminal(tmp_path, recording):
    import pty

    controller, terminal = pty.openpty()
    child = subprocess.run([sys.executable, "-m", "otolith", "track", str(recording), "-o", str(tmp_path / "a.csv")],
                           stderr=terminal, stdout=subprocess.PIPE, timeout=60)
    os.close(terminal)
    drawn = os.read(controller, 65536).decode()
    os.close(controller)
    assert child.returncode == 0 and "100.0%" in drawn
    child = otolith("track", recording, "-o", tmp_path / "b.csv")
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 0 and stderr == ""


def test_bench_soak_writes_the_documented_json(tmp_path, capsys):
    import json

    json_path = tmp_path / "soak.json"
    assert main(["bench", "soak", "--hours", "0.02", "--json", str(json_path)]) == 0
    result = json.loads(json_path.read_text())
    assert result["samples"] == 72_000 and result["nan_count"] == 0
    assert result["max_norm_error"] < 1e-12
    for name in ("heading_error_deg", "heading_wander_deg", "inclination_error_deg"):
        assert set(result[name]) == {"max", "final", "rms"}
        assert 0.0 <= result[name]["rms"] <= result[name]["max"] <= 180.0
    assert result["inclination_error_deg"]["max"] < 10.0
    assert result["peak_rss_mb"] > 0 and result["wall_s"] > 0
    assert main(["bench", "soak", "--hours", "0.001", "--json", str(json_path)]) == 2  # not replaced
    assert "--force" in capsys.readouterr().err


def test_an_optional_number_is_turned_off_with_none():
    from otolith.cli import _params

    assert _params([(["motion_bias", "time_constant_s"], "none")]) == {"motion_bias": {"time_constant_s": None}}
    assert _params([(["motion_bias", "time_constant_s"], "5")]) == {"motion_bias": {"time_constant_s": 5.0}}
