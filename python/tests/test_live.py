"""`otolith live`, `otolith devices` and `otolith bench live` as a user runs them. Every
run is bounded (a duration, a file that ends, or a timeout)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from otolith.cli import main
from otolith.recording import read_recording

# Longest a subprocess here may run, s.
TIMEOUT_S = 60


def _jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _simulated_csv(tmp_path, seconds=6):
    path = tmp_path / "session.csv"
    assert main(["simulate", "-o", str(path), "--duration", str(seconds), "--preset", "fast"]) == 0
    return path


def test_replay_at_max_equals_the_batch_result_of_track(tmp_path, capsys):
    recording = _simulated_csv(tmp_path)
    batch = tmp_path / "batch.csv"
    assert main(["track", str(recording), "-o", str(batch)]) == 0
    out = tmp_path / "live.jsonl"
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}"]) == 0
    summary = capsys.readouterr().err
    assert "samples in 6000" in summary and "lost 0" in summary
    lines = _jsonl(out)
    expected = np.loadtxt(batch, delimiter=",", skiprows=1, usecols=(0, 1, 2, 3, 4))
    assert len(lines) == expected.shape[0] == read_recording(recording).t_s.shape[0]
    got = np.array([[line["t_s"], *line["quaternion"]] for line in lines])
    # Exactly: the same samples through the same tracker, numbers written round-trip.
    assert np.array_equal(got, expected)


def test_live_frames_mount_predict_and_parameters(tmp_path, capsys):
    recording = _simulated_csv(tmp_path, seconds=2)
    out = tmp_path / "xr.jsonl"
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}", "--frame", "openxr",
                 "--predict", "0.03", "--param", "tilt.time_constant_s=2.0"]) == 0
    lines = _jsonl(out)
    assert lines[-1]["frame"] == "openxr" and len(lines[-1]["predicted"]) == 4
    assert set(lines[-1]["diagnostics"]) >= {"tilt_error_rad", "yaw_error_rad", "at_rest"}
    # An unknown parameter, a bad source and an existing output are one line and status 2.
    for argv in (["--param", "no_such=1"], ["--mount", "1,2"], []):
        source = "bogus:1" if argv == [] else f"replay:{recording}@max"
        assert main(["live", "--source", source, "--sink", f"jsonl:{tmp_path / 'new.jsonl'}", *argv]) == 2
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}"]) == 2
    assert "--force" in capsys.readouterr().err
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{recording}", "--force"]) == 2


def test_devices_lists_what_is_found_and_says_how_to_use_a_rift(capsys):
    assert main(["devices"]) == 0
    printed = capsys.readouterr().out
    assert "--source" in printed or "udev" in printed


def test_bench_live_writes_the_documented_json(tmp_path, capsys):
    path = tmp_path / "bench.json"
    assert main(["bench", "live", "--duration", "2", "--json", str(path)]) == 0
    result = json.loads(path.read_text())
    assert result["samples_in"] == result["samples_out"] == 2000
    assert result["lost"] == 0
    assert set(result["latency_us"]) >= {"p50", "p99", "max"}
    assert 0 < result["latency_us"]["p50"] <= result["latency_us"]["p99"] <= result["latency_us"]["max"]
    assert result["cpu_percent"] > 0
    assert result["opentrack_datagrams_received"] > 0
    assert main(["bench", "live", "--duration", "1", "--json", str(path)]) == 2


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ctrl_c_stops_cleanly_with_the_summary_and_sigusr1_recentres(tmp_path):
    port = _free_udp_port()
    process = subprocess.Popen([sys.executable, "-m", "otolith", "live", "--source", f"udp:{port}",
                                "--sink", f"jsonl:{tmp_path / 'out.jsonl'}", "--duration", str(TIMEOUT_S)],
                               stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
            time.sleep(1.0)
            sender.sendto(b"gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n", ("127.0.0.1", port))
            for _ in range(50):
                sender.sendto(b"0,0,0.5,0,0,9.8\n", ("127.0.0.1", port))
                time.sleep(0.002)
            sender.sendto(b"garbage\n", ("127.0.0.1", port))
            time.sleep(0.3)
            process.send_signal(signal.SIGUSR1)
            time.sleep(0.2)
            for _ in range(20):
                sender.sendto(b"0,0,0.5,0,0,9.8\n", ("127.0.0.1", port))
            time.sleep(0.3)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=TIMEOUT_S)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert "stopped by the user" in err and "samples in 70" in err and "skipped 1" in err
    assert "recentres 1" in err
    assert "Traceback" not in err


def test_replay_of_a_broad_trial_at_max_equals_track(broad_dir, tmp_path, capsys):
    from otolith import broad

    name = broad.list_trials(broad_dir)[0][0]
    path = broad.trial_path(broad_dir, name)
    batch = tmp_path / "batch.csv"
    assert main(["track", str(path), "--format", "broad", "-o", str(batch)]) == 0
    out = tmp_path / "live.jsonl"
    assert main(["live", "--source", f"replay:{path}@max", "--sink", f"jsonl:{out}"]) == 0
    expected = np.loadtxt(batch, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    got = np.array([line["quaternion"] for line in _jsonl(out)])
    assert np.array_equal(got, expected)


def test_a_file_that_is_not_a_recording_is_one_error(tmp_path, capsys):
    bad = tmp_path / "notes.csv"
    bad.write_text("# notes\nhello,world\n1,2\n")
    assert main(["live", "--source", f"replay:{bad}@max", "--sink", f"jsonl:{tmp_path / 'out.jsonl'}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.csv:2:" in err[0] and "hello" in err[0]


def test_a_device_calibration_is_loaded_at_start_as_track_loads_it(tmp_path, capsys):
    recording = tmp_path / "session.csv"
    factory = tmp_path / "factory.json"
    assert main(["simulate", "-o", str(recording), "--duration", "4", "--preset", "fast",
                 "--factory-calibration", str(factory)]) == 0
    batch = tmp_path / "batch.csv"
    assert main(["track", str(recording), "-o", str(batch), "--calibration", str(factory)]) == 0
    out = tmp_path / "live.jsonl"
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}",
                 "--calibration", str(factory)]) == 0
    expected = np.loadtxt(batch, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    got = np.array([line["quaternion"] for line in _jsonl(out)])
    assert np.array_equal(got, expected)
    # Without it the result differs: the file was used.
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}", "--force"]) == 0
    assert not np.array_equal(np.array([line["quaternion"] for line in _jsonl(out)]), expected)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["live", "--source", f"replay:{recording}@max", "--sink", f"jsonl:{out}", "--force",
                 "--calibration", str(bad)]) == 2
