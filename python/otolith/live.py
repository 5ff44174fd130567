"""``otolith live``, ``otolith devices`` and ``otolith bench live``: the command-line side of
the live loop. Everything per sample runs in Rust (``otolith-io``, through the binding,
with the GIL released); this module checks the arguments, loads what only Python reads
(BROAD trials), and prints the summary.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from . import _otolith
from .broad import DATA_EXTENSIONS  # what a BROAD trial's file name ends with
from .cli import _one_line
from .recording import check_output

# What a Linux user needs once so that hidraw lets them read the headset.
UDEV_RULE = 'SUBSYSTEM=="hidraw", ATTRS{idVendor}=="2833", MODE="0666"'


def _broad_replay(source: str) -> Optional[tuple[Path, Optional[str]]]:
    """``replay:TRIAL.mat[@SPEED]`` → (path, speed) when the file is a BROAD trial."""
    if not source.startswith("replay:"):
        return None
    rest = source[len("replay:"):]
    path, _, speed = rest.rpartition("@") if "@" in rest else (rest, "", "")
    if Path(path).suffix.lower() not in DATA_EXTENSIONS:
        return None
    return Path(path), speed or None


def _input_path(source: str) -> Optional[Path]:
    for kind in ("replay:", "rift-dump:"):
        if source.startswith(kind):
            return Path(source[len(kind):].rsplit("@", 1)[0])
    return None


def run_live(source: str, sinks: Sequence[str], *, params: dict, predict_s: Optional[float], frame: str,
             mount: Optional[str], recentre: str, duration_s: Optional[float], columns: Optional[str],
             units: Optional[str], record_raw: Optional[str], calibration: Sequence[str], force: bool,
             keys: bool = True, save_calibration: Optional[str] = None, save_every_s: float = 10.0,
             before_start: Optional[Callable[[], None]] = None) -> dict:
    """Runs the live loop; returns its summary dict (``text`` is the one-screen summary,
    ``calibration_json`` what the tracker learned, in the device calibration format).

    ``calibration``: device calibration files (docs/calibration-format.md), merged in order
    and loaded before the first sample. ``save_calibration``: the file what the tracker
    learns is saved to, every ``save_every_s`` and at the end, never replacing a better
    calibration (:class:`otolith.calibration.CalibrationFile`); ``saved_calibration`` in the
    summary counts its writes. ``before_start()`` is called once the arguments
    passed the checks made here, before the loop starts.
    """
    calibration_text = None
    if calibration:
        from .calibration import calibration_json

        calibration_text = calibration_json(list(calibration))
    # Checked here before the device is opened, with the input protected; the loop's own
    # open applies the same rule again where nothing can change in between (otolith-io's
    # output_file).
    protected = [p for p in [_input_path(source)] if p is not None]
    for sink in sinks:
        if sink.startswith("jsonl:") and sink != "jsonl:-":
            check_output(sink[len("jsonl:"):], force, protected, what="--sink")
    if record_raw is not None:
        if source != "rift":
            raise ValueError("--record-raw records what `--source rift` reads")
        check_output(record_raw, force, what="--record-raw")
    saver = None
    if save_calibration is not None:
        from .calibration import CalibrationFile

        if not (save_every_s > 0 and np.isfinite(save_every_s)):
            raise ValueError(f"--save-every {save_every_s}: must be a positive number of seconds")
        saver = CalibrationFile(save_calibration, protected)
    options = dict(params=params, predict_s=predict_s, frame=frame, mount=mount, recentre=recentre,
                   duration_s=duration_s, columns=columns, units=units, record_raw=record_raw, keys=keys,
                   calibration=calibration_text, calibration_every_s=save_every_s, overwrite=force,
                   on_calibration=None if saver is None else _saving_while_running(saver))
    if before_start is not None:
        before_start()
    summary = _run(source, sinks, options)
    if saver is not None:
        try:
            saver.save(summary["calibration_json"])
        except (OSError, ValueError) as error:
            summary["calibration_error"] = _one_line(error)
        summary["saved_calibration"] = saver.writes
        summary["text"] += (f"  calibration: saved to {saver.path} ({saver.writes}× during the session)\n" if saver.writes else
                            f"  calibration: {saver.path} kept (nothing learned was better)\n")
    return summary


def _saving_while_running(saver):
    """The loop's periodic callback: saves, and reports a failure once in one line without
    stopping the session (the save at the end reports it again, as the command's error)."""
    failed = []

    def save(learned_json: str) -> None:
        try:
            saver.save(learned_json)
        except (OSError, ValueError) as error:
            if not failed:
                print(f"otolith live: could not save the calibration: {_one_line(error)}", file=sys.stderr)
            failed.append(error)

    return save


def _run(source: str, sinks: Sequence[str], options: dict) -> dict:
    broad = _broad_replay(source)
    if broad is not None:
        from .broad import load_trial

        path, speed = broad
        trial = load_trial(path)
        t_s = np.arange(trial.n_samples, dtype=np.float64) / trial.rate_hz
        mag = None if trial.mag is None else np.ascontiguousarray(trial.mag, dtype=np.float64)
        return _otolith.live(None, list(sinks), gyro=np.ascontiguousarray(trial.gyro, dtype=np.float64),
                             accel=np.ascontiguousarray(trial.accel, dtype=np.float64), mag=mag, t_s=t_s,
                             speed=speed, **options)
    return _otolith.live(source, list(sinks), **options)


def command_live(args) -> int:
    from .cli import _params, _warn_long_horizon

    summary = run_live(args.source, args.sink or ["jsonl:-"], params=_params(args.param), predict_s=args.predict,
                       frame=args.frame, mount=args.mount, recentre=args.recentre, duration_s=args.duration,
                       columns=args.columns, units=args.units, record_raw=args.record_raw,
                       calibration=args.calibration, force=args.force, keys=sys.stdin is not None and sys.stdin.isatty(),
                       save_calibration=args.save_calibration, save_every_s=args.save_every,
                       before_start=lambda: _warn_long_horizon("live", args.predict))
    print(summary["text"], end="", file=sys.stderr)
    if "calibration_error" in summary:
        print(f"otolith live: could not save the calibration: {summary['calibration_error']}", file=sys.stderr)
        return 1
    return 0


def command_devices(args) -> int:
    devices, errors = _otolith.devices()
    for description, source in devices:
        print(f"{description}\n    --source {source}")
    for error in errors:
        print(f"(could not look: {error})", file=sys.stderr)
    if not any(source == "rift" for _, source in devices):
        print("No Rift headset found. On Linux, reading one needs a udev rule, e.g. in "
              f"/etc/udev/rules.d/70-otolith-rift.rules:\n    {UDEV_RULE}\n"
              "then `sudo udevadm control --reload && sudo udevadm trigger` and replug.")
    if not devices:
        print("No serial ports found either. Other sources: --source udp:PORT, freepie:[PORT], "
              "replay:FILE[@SPEED|@max], rift-dump:FILE.")
    return 0


def run_bench_live(duration_s: float, *, seed: int = 1) -> dict:
    """The figures of ``otolith bench live`` (see `_otolith.bench_live`)."""
    with tempfile.TemporaryDirectory(prefix="otolith-bench-live-") as folder:
        result = _otolith.bench_live(duration_s, str(Path(folder) / "out.jsonl"), seed=seed)
    result.pop("text", None)
    return result


def format_bench(result: dict) -> str:
    latency = result["latency_us"]
    lines = [f"bench live: {result['duration_s']:.1f} s of a simulated 1 kHz session at real speed → "
             "jsonl + opentrack (local UDP) + ws (one local client)",
             f"  samples in {result['samples_in']}, out {result['samples_out']}, lost {result['lost']}",
             f"  latency arrival → write, all sinks: p50 {latency['p50']:.0f} µs, p99 {latency['p99']:.0f} µs, "
             f"max {latency['max']:.0f} µs",
             f"  real-time priority: {'yes' if result['realtime'] else 'no (not permitted)'}",
             f"  cpu {result['cpu_percent']:.1f} % of one core; opentrack datagrams received "
             f"{result['opentrack_datagrams_received']}, ws messages received {result['ws_messages_received']}"]
    for name, sink in result["sinks"].items():
        s = sink["latency_us"]
        lines.append(f"  {name}: {sink['written']} written, {sink['dropped']} dropped; "
                     f"p50 {s['p50']:.0f} µs, p99 {s['p99']:.0f} µs, max {s['max']:.0f} µs")
    return "\n".join(lines)


def command_bench_live(args) -> int:
    if args.json:
        # Checked before a run of minutes, not after it.
        check_output(args.json, args.force, what="--json")
    result = run_bench_live(args.duration, seed=args.seed)
    print(format_bench(result))
    if args.json:
        from .recording import atomic_write

        text = json.dumps(result, indent=2) + "\n"
        atomic_write(args.json, lambda handle: handle.write(text), overwrite=args.force)
        print(f"json: {args.json}")
    return 0


def add_commands(commands, benches, parse_param) -> None:
    """The argparse subcommands `live`, `devices` and `bench live`."""
    from .cli import _positive_seconds, _seed

    live = commands.add_parser("live", help="track a live source (Rift, serial, UDP, FreePIE, replay) into sinks")
    live.add_argument("--source", required=True,
                      help="rift | rift-dump:FILE[@SPEED|@max] | replay:FILE[@SPEED|@max] (CSV or BROAD) | "
                           "serial:PATH[@BAUD] | udp:[HOST:]PORT | freepie:[HOST:]PORT")
    live.add_argument("--sink", action="append", default=[],
                      help="jsonl:PATH | jsonl:- | opentrack:[HOST:]PORT[@RATE] | ws:[HOST:]PORT "
                           "(repeatable; default jsonl:-)")
    live.add_argument("--predict", type=float, metavar="S", help="also output where the head will be S seconds later")
    live.add_argument("--frame", choices=_otolith.OUTPUT_FRAMES, default="enu", help="output convention")
    live.add_argument("--mount", metavar="W,X,Y,Z", help="head_from_sensor rotation (default identity)")
    live.add_argument("--recentre", choices=_otolith.RECENTRE_MODES, default="yaw",
                      help="what Enter, SIGUSR1 or the page's button reset (default yaw)")
    live.add_argument("--duration", type=_positive_seconds, metavar="S", help="stop after S seconds")
    live.add_argument("--columns", help="header of a header-less text stream, e.g. gyro_x,gyro_y,gyro_z,accel_x,...")
    live.add_argument("--units", help="firmware units, e.g. gyro=dps,accel=g,mag=gauss,time=ms")
    live.add_argument("--record-raw", metavar="FILE", help="with --source rift: write the raw reports (a rift-dump)")
    live.add_argument("--calibration", action="append", default=[], metavar="FILE",
                      help="device calibration file (docs/calibration-format.md), loaded at start; repeatable, "
                           "later files add to and override earlier ones")
    live.add_argument("--save-calibration", metavar="FILE",
                      help="save what the tracker learns (gyro bias table, magnetometer calibration) to FILE "
                           "every --save-every seconds and at exit, keeping the better of FILE's and the "
                           "learned magnetometer calibration (docs/live.md)")
    live.add_argument("--save-every", type=float, default=10.0, metavar="S",
                      help="with --save-calibration: seconds between saves (default 10)")
    live.add_argument("--param", type=parse_param, action="append", default=[], metavar="NAME=VALUE",
                      help="set a tracker parameter (repeatable)")
    live.add_argument("--force", action="store_true", help="replace existing output files")
    live.set_defaults(run=command_live)

    devices = commands.add_parser("devices", help="Rift headsets and serial ports found, with their --source")
    devices.set_defaults(run=command_devices)

    bench = benches.add_parser("live", help="latency and loss of the live loop (simulated 1 kHz, real speed)")
    bench.add_argument("--duration", type=_positive_seconds, default=60.0,
                       help="seconds (default 60; the README's figure is 600)")
    bench.add_argument("--seed", type=_seed, default=1)
    bench.add_argument("--json", help="write the figures as JSON")
    bench.add_argument("--force", action="store_true", help="replace an existing JSON file")
    bench.set_defaults(run=command_bench_live)
