"""`otolith` as a hostile user runs it: every user error is one clear line, never a traceback,
never a replaced device, never a file left behind (issue 10, defects 1, 4, 5 and 7)."""

from __future__ import annotations

import json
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


# --------------------------------------------------------------------------- the user's-eye audit
# Each of these failed before its fix: a traceback, a hang, a misleading message, a replaced
# link target, or a silently empty result.


def _status_and_line(capsys, argv) -> tuple[int, str]:
    try:
        status = main(argv)
    except SystemExit as exit_info:  # a usage error, raised by argparse
        status = exit_info.code
    return status, one_clear_line(capsys.readouterr().err)


def test_a_missing_output_folder_is_the_outputs_error_not_the_recordings(tmp_path, recording, capsys):
    status, line = _status_and_line(capsys, ["track", str(recording), "-o", str(tmp_path / "nowhere" / "out.csv")])
    assert status == 2 and "folder" in line and "nowhere" in line and "recording not found" not in line


@pytest.mark.parametrize("argv, fragment", [
    (["track", "REC", "--predict", "abc", "-o", "OUT"], "argument --predict"),
    (["simulate", "-o", "OUT", "--seed", "-5"], "argument --seed"),
    (["simulate", "-o", "OUT", "--seed", str(2 ** 64)], "argument --seed"),
    (["simulate", "-o", "OUT", "--duration", "0"], "argument --duration"),
    (["demo", "--duration", "nan"], "argument --duration"),
    (["bench", "speed", "--repeats", "0"], "argument --repeats"),
    (["bench", "speed", "--seconds", "0"], "argument --seconds"),
    (["bench", "soak", "--hours", "inf"], "argument --hours"),
    (["bench", "soak", "--seed", "-1"], "argument --seed"),
    (["bench", "sim", "--seeds", "5-1"], "--seeds"),
    (["bench", "sim", "--seeds", "1--3"], "--seeds"),
    (["bench", "position", "--seeds", "-2"], "--seeds"),
    (["live", "--source", "replay:REC", "--duration", "0"], "argument --duration"),
    (["live", "--source", "replay:REC", "--duration", "-1"], "argument --duration"),
])
def test_out_of_range_numbers_are_one_line(tmp_path, recording, capsys, argv, fragment):
    argv = [str(recording) if a == "REC" else a.replace("REC", str(recording)) for a in argv]
    argv = [str(tmp_path / "out.csv") if a == "OUT" else a for a in argv]
    status, line = _status_and_line(capsys, argv)
    assert status == 2 and fragment in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [
    ["demo", "--duration", "0.0005", "--out", "OUT"],
    ["bench", "predict", "--duration", "0.0001"],
    ["bench", "position", "--seeds", "1", "--duration", "0.0001"],
    ["bench", "calibration", "--seeds", "1", "--duration", "0.0001"],
])
def test_a_session_too_short_to_score_is_one_line(tmp_path, capsys, argv):
    argv = [str(tmp_path / "plots") if a == "OUT" else a for a in argv]
    status, line = _status_and_line(capsys, argv)
    assert status == 2 and "sample" in line


def test_a_session_too_big_for_memory_is_one_line_not_an_abort(tmp_path):
    child = otolith("simulate", "-o", tmp_path / "big.csv", "--duration", "1000000")  # 1e9 samples
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 1 and "GB" in one_clear_line(stderr)
    assert list(tmp_path.iterdir()) == []


def test_empty_file_names_are_named_as_such(tmp_path, recording, capsys):
    for argv in (["track", "", "-o", str(tmp_path / "out.csv")], ["track", str(recording), "-o", ""],
                 ["calibrate", "", "-o", str(tmp_path / "cal.json")]):
        status, line = _status_and_line(capsys, argv)
        assert status == 2 and "empty" in line, line


def test_a_broad_trial_without_format_broad_says_so(tmp_path, capsys):
    trial = tmp_path / "01_trial.mat"
    trial.write_bytes(b"MATLAB 5.0 MAT-file\x00\xff\xfe")
    status, line = _status_and_line(capsys, ["track", str(trial), "-o", str(tmp_path / "out.csv")])
    assert status == 2 and "--format broad" in line


def test_demo_outputs_are_checked_before_the_run(tmp_path, capsys):
    plots = tmp_path / "plots.png"
    plots.write_text("not a folder")
    status, line = _status_and_line(capsys, ["demo", "--duration", "1", "--out", str(plots)])
    assert status == 2 and "expected a folder" in line
    taken = tmp_path / "figures.json"
    taken.write_text("precious")
    status, line = _status_and_line(capsys, ["demo", "--duration", "1", "--out", str(tmp_path), "--json", str(taken)])
    assert status == 2 and "--force" in line and taken.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures.json", "plots.png"]  # no run, no plots


@pytest.mark.parametrize("kind", ["symlink", "folder"])
def test_bench_predict_plot_is_written_like_every_output(tmp_path, capsys, kind):
    if kind == "symlink":
        (tmp_path / "real.png").write_text("precious")
        target = tmp_path / "link.png"
        target.symlink_to(tmp_path / "real.png")
    else:
        target = tmp_path / "figures"
        target.mkdir()
    status, line = _status_and_line(capsys, ["bench", "predict", "--duration", "1", "--plot", str(target), "--force"])
    assert status == 2 and str(target) in line
    assert kind != "symlink" or (tmp_path / "real.png").read_text() == "precious"
    assert not (tmp_path / "figures.png").exists()  # matplotlib would have added .png to the folder's name


def test_bench_predict_plot_is_png_whatever_its_name(tmp_path, capsys):
    assert main(["bench", "predict", "--duration", "1", "--plot", str(tmp_path / "fig9.csv")]) == 0
    assert (tmp_path / "fig9.csv").read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()


@pytest.mark.parametrize("kind", ["symlink", "fifo", "input"])
def test_a_stream_output_is_checked_like_every_output(tmp_path, recording, kind):
    precious = tmp_path / "precious.csv"
    precious.write_text(recording.read_text())
    if kind == "symlink":
        target = tmp_path / "link.csv"
        target.symlink_to(precious)
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)  # opening it for writing would wait for a reader for ever
    else:
        target = precious  # `otolith track - -o rec.csv --force < rec.csv` emptied rec.csv
    with open(precious) as stdin:
        child = otolith("track", "-", "-o", target, "--force", stdin=stdin)
        _, stderr = child.communicate(timeout=30)
    assert child.returncode == 2 and str(target) in one_clear_line(stderr)
    assert precious.read_text() == recording.read_text()


def test_a_stream_output_without_force_is_not_replaced(tmp_path, recording):
    existing = tmp_path / "out.csv"
    existing.write_text("precious\n")
    with open(recording) as stdin:
        child = otolith("track", "-", "-o", existing, stdin=stdin)
        _, stderr = child.communicate(timeout=30)
    assert child.returncode == 2 and "--force" in one_clear_line(stderr) and existing.read_text() == "precious\n"


def test_stdin_that_is_not_utf8_is_a_skipped_line_or_one_line(tmp_path, recording):
    lines = recording.read_bytes().splitlines(keepends=True)
    garbled = b"".join(lines[:3]) + b"\xe6\x01\xff,garbage\n" + b"".join(lines[3:6])
    child = subprocess.run([sys.executable, "-m", "otolith", "track", "-", "-o", "-"], input=garbled,
                           capture_output=True, timeout=30)
    out, stderr = child.stdout.decode(), child.stderr.decode()
    assert child.returncode == 0, stderr
    assert "<stdin>:4: skipped: not UTF-8 text" in stderr and "malformed lines 1" in stderr
    assert len(out.splitlines()) == 1 + 5
    for command in (["track", "-", "-o", "-"], ["calibrate", "-", "-o", str(tmp_path / "cal.json"), "--quiet"]):
        child = subprocess.run([sys.executable, "-m", "otolith", *command], input=b"\xe6\xff\x00garbage\n",
                               capture_output=True, timeout=30)
        line = one_clear_line(child.stderr.decode())
        assert child.returncode == 2 and "<stdin>:1: not UTF-8 text" in line, line


def test_a_calibration_file_missing_or_a_folder_is_named(tmp_path, recording, capsys):
    for path, fragment in [(tmp_path / "missing.json", "calibration file not found"),
                           (tmp_path, "is a folder, expected a calibration file")]:
        status, line = _status_and_line(capsys, ["track", str(recording), "-o", str(tmp_path / "out.csv"),
                                                 "--calibration", str(path)])
        assert status == 2 and line.endswith(f"{path}: {fragment}"), line


def test_a_calibration_file_with_a_byte_order_mark_is_read(tmp_path, recording, capsys):
    from otolith.calibration import new_calibration

    calibration = tmp_path / "factory.json"
    calibration.write_bytes(b"\xef\xbb\xbf" + json.dumps(new_calibration(accel={"offset_mps2": [0.1, 0, 0]})).encode())
    assert main(["track", str(recording), "-o", str(tmp_path / "out.csv"), "--calibration", str(calibration)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("kind", ["symlink", "fifo", "device"])
def test_a_live_jsonl_sink_is_only_a_regular_file(tmp_path, recording, kind):
    (tmp_path / "real.jsonl").write_text("precious\n")
    if kind == "symlink":
        target = tmp_path / "link.jsonl"
        target.symlink_to(tmp_path / "real.jsonl")
    elif kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)  # the sink's open waited for a reader, deaf to Ctrl-C
    else:
        target = Path("/dev/null")
    child = otolith("live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{target}", "--force")
    _, stderr = child.communicate(timeout=30)
    assert child.returncode == 2 and str(target) in one_clear_line(stderr)
    assert (tmp_path / "real.jsonl").read_text() == "precious\n"


def test_live_save_calibration_through_a_symlink_is_refused_at_start(tmp_path, recording, capsys):
    from otolith.calibration import new_calibration, write_calibration

    real = tmp_path / "device.json"
    write_calibration(real, new_calibration(accel={"offset_mps2": [0.1, 0, 0]}))
    before = real.read_bytes()
    link = tmp_path / "link.json"
    link.symlink_to(real)
    status, line = _status_and_line(capsys, ["live", "--source", f"replay:{recording}@max", "--sink",
                                             f"jsonl:{tmp_path / 'out.jsonl'}", "--save-calibration", str(link)])
    assert status == 2 and "symbolic link" in line and real.read_bytes() == before


def test_replay_of_a_time_stamp_far_ahead_does_not_panic(tmp_path):
    lines = [HEADER] + [f"{t},0.01,0.02,0.03,0.0,0.0,9.81" for t in (0.0, 0.001, 0.002, 1e300, 0.003, 0.004)]
    path = tmp_path / "stamps.csv"
    path.write_text("\n".join(lines) + "\n")
    child = otolith("live", "--source", f"replay:{path}", "--sink", f"jsonl:{tmp_path / 'out.jsonl'}",
                    "--duration", "5")
    _, stderr = child.communicate(timeout=30)
    assert child.returncode == 0 and "panicked" not in stderr, stderr
    assert len((tmp_path / "out.jsonl").read_text().splitlines()) == 6


@pytest.mark.parametrize("extra", [["--duration", "1e300"], ["--save-calibration", "SAVE", "--save-every", "1e300"]])
def test_live_intervals_too_long_for_a_clock_do_not_panic(tmp_path, recording, extra):
    extra = [str(tmp_path / "device.json") if a == "SAVE" else a for a in extra]
    child = otolith("live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{tmp_path / 'out.jsonl'}", *extra)
    _, stderr = child.communicate(timeout=60)
    assert child.returncode == 0 and "panicked" not in stderr, stderr
    assert len((tmp_path / "out.jsonl").read_text().splitlines()) == 2000


def test_bench_live_too_long_is_one_line(capsys):
    status, line = _status_and_line(capsys, ["bench", "live", "--duration", "1e300"])
    assert status == 2 and "duration" in line


def test_a_prediction_beyond_the_long_horizon_is_flagged(tmp_path, recording, capsys):
    assert main(["track", str(recording), "-o", str(tmp_path / "out.csv"), "--predict", "1000"]) == 0
    assert "LONG_HORIZON_S" in one_clear_line(capsys.readouterr().err)
    assert main(["track", str(recording), "-o", str(tmp_path / "near.csv"), "--predict", "0.05"]) == 0
    assert capsys.readouterr().err == ""


def test_a_live_source_that_cannot_be_opened_is_the_only_line_and_creates_nothing(tmp_path):
    existing = tmp_path / "kept.jsonl"
    existing.write_text("precious\n")
    for sinks in ([f"jsonl:{tmp_path / 'new.jsonl'}"], [f"jsonl:{existing}", "--force"], ["ws:127.0.0.1:0"]):
        child = otolith("live", "--source", f"replay:{tmp_path / 'missing.csv'}", "--sink", *sinks)
        _, stderr = child.communicate(timeout=30)
        assert child.returncode == 2 and "missing.csv" in one_clear_line(stderr)  # no "page at ..." first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.jsonl"] and existing.read_text() == "precious\n"


def test_out_of_memory_is_a_line_with_words(capsys, monkeypatch):
    from otolith import position_eval

    def no_memory(*args, **kwargs):  # a bare MemoryError, as numpy or a list raises one
        raise MemoryError()

    # (A huge --seeds range was the way to it; that is now "too many seeds".)
    monkeypatch.setattr(position_eval, "run_position_eval", no_memory)
    status, line = _status_and_line(capsys, ["bench", "position", "--seeds", "1", "--duration", "1"])
    assert status == 1 and line.endswith("out of memory")


@pytest.mark.parametrize("bench, seeds", [("position", "0-18446744073709551615"), ("sim", "0-9223372036854775807"),
                                          ("calibration", "5-100005")])
def test_too_many_seeds_is_one_line(bench, seeds, capsys):
    assert main(["bench", bench, "--seeds", seeds]) == 2
    assert "too many seeds" in one_clear_line(capsys.readouterr().err)


@pytest.mark.parametrize("duration", ["1e8", "1e300"])
def test_bench_position_refuses_a_huge_duration_before_building_its_plot_times(duration, capsys):
    assert main(["bench", "position", "--seeds", "1", "--duration", duration]) in (1, 2)
    line = one_clear_line(capsys.readouterr().err)
    assert "allocate" not in line and "Maximum allowed size" not in line, line
    assert "simulat" in line, line


@pytest.mark.parametrize("output", ["-", "file"])
def test_a_closed_stdin_is_one_line(tmp_path, output):
    target = "-" if output == "-" else str(tmp_path / "out.csv")
    run = subprocess.run(["sh", "-c", 'exec "$0" -m otolith track - -o "$1" --force <&-', sys.executable, target],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert "stdin is closed" in one_clear_line(run.stderr)
    assert not (tmp_path / "out.csv").exists()


def test_a_line_not_utf8_names_its_byte_offset():
    import io

    from otolith.stream import read_samples

    line = "0.0,é,0,0,0,0,9.81".encode("utf-8") + b"\xff\n"  # é is two bytes: the bad byte is byte 20
    stream = io.StringIO(HEADER + "\n" + line.decode("utf-8", errors="surrogateescape"))
    errors = io.StringIO()
    assert list(read_samples(stream, errors=errors)) == []
    assert "byte 20 of the line" in errors.getvalue(), errors.getvalue()


@pytest.mark.parametrize("predict, missing_input", [("inf", False), ("1e309", False), ("2", True)])
def test_no_long_horizon_warning_beside_an_error(tmp_path, recording, predict, missing_input, capsys):
    source = tmp_path / "absent.csv" if missing_input else recording
    assert main(["track", str(source), "-o", str(tmp_path / "o.csv"), "--predict", predict]) == 2
    assert "LONG_HORIZON_S" not in one_clear_line(capsys.readouterr().err)


def test_a_bench_error_names_its_subcommand(capsys):
    assert main(["bench", "sim", "--seeds", "5-1"]) == 2
    assert one_clear_line(capsys.readouterr().err).startswith("otolith bench sim: ")


def test_simulate_refuses_one_file_for_both_outputs_before_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "-o", "a.csv", "--factory-calibration", "./a.csv", "--duration", "1"]) == 2
    assert "--factory-calibration" in one_clear_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kind", ["fifo", "symlink"])
def test_demo_never_replaces_a_plot_that_is_not_a_regular_file_and_says_so_before_the_run(tmp_path, kind, capsys):
    target = tmp_path / "demo_position.png"
    if kind == "fifo":
        os.mkfifo(target)
    else:
        (tmp_path / "real.png").write_text("precious\n")
        target.symlink_to(tmp_path / "real.png")
    before = os.lstat(target)
    started = time.monotonic()
    assert main(["demo", "--out", str(tmp_path), "--duration", "600"]) == 2
    assert "not a regular file" in one_clear_line(capsys.readouterr().err)
    assert time.monotonic() - started < 5  # refused before a 600 s session was simulated
    assert os.lstat(target).st_ino == before.st_ino and not (tmp_path / "demo_drift.png").exists()


def test_plot_writers_replace_a_file_only_when_told(tmp_path):
    from otolith import demo, position_eval

    png = tmp_path / "plot.png"
    png.write_text("precious\n")
    result = {"t_s": np.arange(3.0), "seeds": [1], "position": {"neck": {"error_m": np.ones((1, 3))}}}
    with pytest.raises(FileExistsError):
        position_eval.write_position_plot(result, png)
    assert png.read_text() == "precious\n"
    import inspect

    for write in (demo.write_plot, demo.write_position_plot, demo.write_calibration_plot):
        assert inspect.signature(write).parameters["overwrite"].default is False, write


def test_bench_predict_has_one_cli():
    """`otolith bench predict` is the CLI; a second (`python -m otolith.bench_predict`) wrote
    its outputs over existing files without --force."""
    import otolith.bench_predict

    assert not hasattr(otolith.bench_predict, "main")


def test_bench_speed_too_long_is_one_line_not_an_abort():
    run = subprocess.run([sys.executable, "-m", "otolith", "bench", "speed", "--seconds", "1e6"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run
    assert "GB" in one_clear_line(run.stderr)


def test_one_line_and_the_broad_suffixes_are_each_written_once():
    from otolith import broad, cli, live

    assert live._one_line is cli._one_line
    assert not hasattr(live, "BROAD_SUFFIXES") and live.DATA_EXTENSIONS is broad.DATA_EXTENSIONS
