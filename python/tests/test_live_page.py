"""The live page in headless Chromium: it connects, renders, the orientation it shows follows
the stream (checked against the jsonl written by the same run), and its Recentre button
recentres. A screenshot goes to out/live_page.png. Chromium (Debian's) and playwright-core
(npm) are installed by `make test`; without them this test fails, saying so."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np

from otolith.cli import main

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
PLAYWRIGHT_CORE = Path(os.environ.get("PLAYWRIGHT_CORE", ROOT / ".venv" / "node" / "node_modules" / "playwright-core"))
SCREENSHOT = ROOT / "out" / "live_page.png"
TIMEOUT_S = 60
# What the page shows is the stream's quaternion converted to three.js axes in float64.
QUATERNION_TOLERANCE = 1e-9


def _enu_to_three(q):
    """ENU/head (x, y, z) → three.js (x, z, −y), both world and head axes: C q C⁻¹."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = q
    c = np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]], dtype=float)
    m = c @ Rotation.from_quat([x, y, z, w]).as_matrix() @ c.T
    xq, yq, zq, wq = Rotation.from_matrix(m).as_quat()
    return np.array([wq, xq, yq, zq])


def _free_tcp_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_page_connects_renders_follows_the_stream_and_recentres(tmp_path):
    assert Path(CHROMIUM).exists(), f"{CHROMIUM} missing: `make test` installs Debian's chromium"
    assert PLAYWRIGHT_CORE.exists(), f"{PLAYWRIGHT_CORE} missing: `make test` installs playwright-core from npm"
    recording = tmp_path / "session.csv"
    assert main(["simulate", "-o", str(recording), "--duration", "30", "--preset", "fast"]) == 0
    port = _free_tcp_port()
    out = tmp_path / "live.jsonl"
    live = subprocess.Popen([sys.executable, "-m", "otolith", "live", "--source", f"replay:{recording}",
                             "--sink", f"ws:127.0.0.1:{port}", "--sink", f"jsonl:{out}", "--duration", "25"],
                            stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        SCREENSHOT.parent.mkdir(exist_ok=True)
        browser = subprocess.run(["node", str(Path(__file__).with_name("live_page.cjs")), f"http://127.0.0.1:{port}/",
                                  str(SCREENSHOT)], capture_output=True, text=True, timeout=TIMEOUT_S,
                                 env={**os.environ, "PLAYWRIGHT_CORE": str(PLAYWRIGHT_CORE), "CHROMIUM": CHROMIUM})
        live.send_signal(signal.SIGINT)
        _, err = live.communicate(timeout=TIMEOUT_S)
    finally:
        live.kill()
    assert browser.returncode == 0, browser.stderr
    result = json.loads(browser.stdout)
    assert not result["errors"], result["errors"]
    snapshots = result["snapshots"]
    assert all(s["connected"] and s["rendered"] > 0 for s in snapshots)
    # The page's orientation is the stream's, sample for sample, and it moves.
    by_time = {line["t_s"]: line for line in map(json.loads, out.read_text().splitlines())}
    for s in snapshots:
        expected = _enu_to_three(by_time[s["t_s"]]["quaternion"])
        shown = np.array(s["shown"])
        assert min(np.abs(shown - expected).max(), np.abs(shown + expected).max()) < QUATERNION_TOLERANCE
    assert len({tuple(s["shown"]) for s in snapshots}) == len(snapshots)
    # The button recentred the loop: the run says so, and the stream's heading was reset.
    assert "recentres 1" in err, err
    assert SCREENSHOT.stat().st_size > 10_000
