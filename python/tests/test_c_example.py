"""examples/c/track.c, compiled with `cc` against include/otolith.h and libotolith_c.a, tracks a
recording to the same orientations as the Rust path (`otolith track`), bit for bit."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np

from otolith.cli import main

ROOT = Path(__file__).resolve().parents[2]


def build_example(tmp_path: Path) -> Path:
    subprocess.run(["cargo", "build", "-q", "-p", "otolith-c"], cwd=ROOT, check=True)
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    binary = tmp_path / "track"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(ROOT / "crates/otolith-c/include"),
                    str(ROOT / "examples/c/track.c"), str(target / "debug/libotolith_c.a"),
                    "-lm", "-lpthread", "-ldl", "-o", str(binary)], check=True)
    return binary


def test_the_c_example_tracks_as_the_rust_path(tmp_path, capsys):
    binary = build_example(tmp_path)
    recording = tmp_path / "session.csv"
    assert main(["simulate", "-o", str(recording), "--duration", "3"]) == 0
    assert main(["track", str(recording), "-o", str(tmp_path / "rust.csv"), "--param", "tilt.time_constant_s=1.5"]) == 0
    capsys.readouterr()
    printed = subprocess.run([str(binary), str(recording), '{"tilt": {"time_constant_s": 1.5}}'],
                             capture_output=True, text=True, check=True).stdout
    (tmp_path / "c.csv").write_text(printed)
    c = np.loadtxt(tmp_path / "c.csv", delimiter=",", skiprows=1)
    rust = np.loadtxt(tmp_path / "rust.csv", delimiter=",", skiprows=1, usecols=range(5))
    assert c.shape == (3000, 5)
    assert np.array_equal(c, rust)


def test_the_c_example_reports_bad_input_in_one_line(tmp_path):
    binary = build_example(tmp_path)
    broken = tmp_path / "broken.csv"
    broken.write_text("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n0.001,0,1_0,0,0,0,9.8\n")
    child = subprocess.run([str(binary), str(broken)], capture_output=True, text=True)
    assert child.returncode == 2
    assert child.stderr.count("\n") == 1 and f"{broken}:3: column 'gyro_y'" in child.stderr
    child = subprocess.run([str(binary), str(broken), '{"tilt": {"time_constant_s": -1}}'], capture_output=True,
                           text=True)
    assert child.returncode == 2 and "tilt.time_constant_s" in child.stderr
