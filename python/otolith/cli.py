"""The ``otolith`` command line: demo, track, calibrate, simulate, live, devices, bench.

Every command reads only what it is given and never replaces an existing output file
unless ``--force`` is given. Errors in the input are reported with the file, line or field
and exit status 2.
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import re
import signal
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ._otolith import SIMULATOR_PRESETS


class _Parser(argparse.ArgumentParser):
    """argparse with a usage error in one line (the rule for every bad input), naming the
    command and pointing at its --help instead of printing the whole usage."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _seed(text: str) -> int:
    """A simulator seed: a whole number the core takes (u64)."""
    if not text.isascii() or not text.isdigit() or int(text) >= 2 ** 64:
        raise argparse.ArgumentTypeError(f"wants a whole number from 0 to 2^64 - 1, got {text!r}")
    return int(text)


def _positive(unit: str):
    """The argparse type of a session length in ``unit``: a finite number > 0 (a session of
    0 s has nothing to show). The bindings check the same for callers of the Python API."""
    def length(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (0.0 < value < float("inf")):
            raise argparse.ArgumentTypeError(f"wants a finite number of {unit} > 0, got {text!r}")
        return value

    return length


_positive_seconds = _positive("seconds")


def _count(text: str) -> int:
    """A number of runs: a whole number >= 1."""
    if not text.isascii() or not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"wants a whole number >= 1, got {text!r}")
    return int(text)


def _offsets(text: str) -> list[int]:
    """Start offsets: comma-separated whole numbers >= 0 (samples dropped from each trial's start)."""
    parts = [part.strip() for part in text.split(",")]
    if not parts or any(not (p.isascii() and p.isdigit()) for p in parts):
        raise argparse.ArgumentTypeError(f"wants comma-separated whole numbers >= 0, got {text!r}")
    return [int(p) for p in parts]


def _parse_param(text: str) -> tuple[list[str], str]:
    """``tilt.time_constant_s=1.5`` → (["tilt", "time_constant_s"], "1.5"); the value is typed by :func:`_params`."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--param wants NAME=VALUE, got {text!r}")
    name, value = text.split("=", 1)
    return name.strip().split("."), value.strip()


# A number as the recording format writes one: plain decimal or scientific.
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def _typed(name: str, text: str, default: object) -> object:
    """``text`` as a value of the type of the parameter's default; one clear error otherwise."""
    def wrong(wanted: str) -> ValueError:
        return ValueError(f"--param {name}: wants {wanted}, got {text!r}")

    if text.lower() == "none" and (default is None or type(default) is float):
        # An optional number turned off (`motion_bias.time_constant_s=none`); the binding
        # refuses None, naming the field, where a number is not optional.
        return None
    if isinstance(default, bool):
        if text.lower() not in ("true", "false"):
            raise wrong("true or false")
        return text.lower() == "true"
    if isinstance(default, int):
        if not text.isascii() or not text.isdigit():
            raise wrong("a whole number >= 0")
        return int(text)
    if isinstance(default, float):
        if not _NUMBER.fullmatch(text):
            raise wrong("a number")
        return float(text)
    if isinstance(default, str):
        return text
    if default is None and _NUMBER.fullmatch(text):
        return float(text)  # an optional number that is off by default
    if isinstance(default, (list, tuple)) or text.startswith("["):
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            raise wrong("a JSON list such as [0.1, 0, 0]") from None
    return text  # a name (e.g. position=neck); the binding checks it


def _params(pairs: Sequence[tuple[list[str], str]]) -> dict:
    """Nested params from ``--param`` pairs, each value typed as its default (``default_params()``)."""
    from . import default_params

    params: dict = {}
    for path, text in pairs:
        name = ".".join(path)
        node, default = params, default_params()
        for key in path:
            if not isinstance(default, dict) or key not in default:
                raise ValueError(f"--param {name}: unknown parameter (see otolith.default_params())")
            default = default[key]
        if isinstance(default, dict):
            raise ValueError(f"--param {name}: is a group of parameters; name one of {', '.join(default)}")
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = _typed(name, text, default)
    return params


def _command_demo(args: argparse.Namespace) -> int:
    from . import demo

    return demo.main(seed=args.seed, duration_s=args.duration, preset=args.preset, out_dir=Path(args.out),
                     json_path=None if args.json is None else Path(args.json), force=args.force)


def _warn_long_horizon(command: str, predict_s: Optional[float]) -> None:
    """One line when ``--predict`` is beyond what a head's motion tells (the core flags such a
    prediction ``long_horizon``; the CSV has no column for it). Only for a horizon the core
    accepts (finite): called once the arguments passed their checks, never beside an error
    about them."""
    import math

    from ._otolith import LONG_HORIZON_S

    if predict_s is not None and math.isfinite(predict_s) and predict_s > LONG_HORIZON_S:
        print(f"otolith {command}: warning: --predict {predict_s:g} s is beyond LONG_HORIZON_S = {LONG_HORIZON_S:g} s: "
              "the predictions extrapolate the motion that far and mean little", file=sys.stderr)


def _command_track(args: argparse.Namespace) -> int:
    if args.input == "-":
        return _track_live(args)
    params = _params(args.param)
    from .broad import DATA_EXTENSIONS

    if args.format == "csv" and Path(args.input).suffix.lower() in DATA_EXTENSIONS:
        # Read as CSV, a .mat is "not UTF-8 text": say what was meant instead.
        raise ValueError(f"{args.input}: a BROAD trial? otolith track reads it with --format broad")
    if args.format == "broad":
        counts = _track_broad(args, params)
    else:
        from .recording import track_file

        counts = track_file(args.input, args.output, params=params, overwrite=args.force, predict_s=args.predict,
                            no_mag=args.no_mag, progress=_progress_bar("tracking"),
                            calibration=args.calibration or None)
    _warn_long_horizon("track", args.predict)  # after the run: the horizon was accepted
    summary = sys.stderr if args.output == "-" else sys.stdout
    print(f"{counts['samples']} samples → {args.output} "
          f"(skipped {counts['skipped_samples']}, gaps {counts['gaps']}, rejected gyro {counts['gyro_rejected']}, "
          f"accel {counts['accel_rejected']}, mag {counts['mag_rejected']}; "
          f"mag calibrations {counts['mag_calibrations']})", file=summary)
    return 0


def _track_broad(args: argparse.Namespace, params: dict) -> dict:
    """A BROAD trial (small: read whole) with the columns of ``track_file``."""
    from . import _otolith, track
    from .broad import load_trial
    from .recording import check_output, write_orientations

    if args.output == "-":
        raise ValueError("-o -: stdout output is for CSV input; give a file name for a BROAD trial")
    check_output(args.output, args.force, [args.input])  # before the run, not after it
    trial = load_trial(args.input, groups=(), description="")  # trials.json is not needed here
    t_s = np.arange(trial.n_samples) / trial.rate_hz
    result = track(trial.gyro, trial.accel, None if args.no_mag else trial.mag, t_s=t_s, params=params,
                   predict_s=args.predict, calibration=args.calibration or None)
    columns: dict = {}
    if args.predict is not None:
        columns.update(zip(("pw", "px", "py", "pz"), result["predicted"]["default"].T))
    if "position" in result:
        columns["position"] = result["position"]
    for name in _otolith.ORIENTATION_DIAGNOSTICS:  # the columns of the CSV path, named once
        columns[name] = result[name]
    write_orientations(args.output, t_s, result["quaternions"], columns, overwrite=args.force,
                       protected=[args.input])
    return result["counts"]


def _progress_bar(label: str):
    """A progress callback ``(done, total)`` drawing a bar on stderr when it is a terminal, else None."""
    if not sys.stderr.isatty():
        return None

    def draw(done: int, total: int) -> None:
        fraction = done / total if total else 1.0
        bar = "#" * int(30 * fraction)
        end = "\n" if done >= total else ""
        print(f"\r{label} [{bar:<30}] {100 * fraction:5.1f}%", end=end, file=sys.stderr, flush=True)

    return draw


def _track_live(args: argparse.Namespace) -> int:
    from .stream import track_stream, utf8_stdin

    if args.format != "csv":
        raise ValueError("a live stream (input -) must be in the CSV recording format")
    params = _params(args.param)
    if args.no_mag:
        params["yaw_correction"] = False
    calibration = args.calibration or None
    source = utf8_stdin()  # first: a closed stdin is one line, before any output is made
    if args.output == "-":
        _warn_long_horizon("track", args.predict)  # at the start: a stream may run for hours
        counts = track_stream(source, sys.stdout, params=params, predict_s=args.predict, calibration=calibration)
    else:
        from .recording import check_output

        # The output is written as the stream arrives, so it cannot be atomic: the checks
        # of every output (only a regular file, only with --force, never the input — here
        # stdin, `otolith track - -o rec.csv --force < rec.csv`) and a link is not followed.
        output = check_output(args.output, args.force)
        if output.exists() and os.path.samestat(os.stat(output), os.fstat(source.fileno())):
            raise FileExistsError(f"{output}: is the input (stdin); refusing to write over it (choose another output)")
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_NOFOLLOW | (0 if args.force else os.O_EXCL)
        try:
            descriptor = os.open(output, flags, 0o666)
        except FileExistsError:
            raise FileExistsError(f"{output}: file exists; not replacing it (use --force to overwrite)") from None
        _warn_long_horizon("track", args.predict)  # the output is accepted; a stream may run for hours
        with open(descriptor, "w", encoding="utf-8", newline="\n") as sink:
            counts = track_stream(source, sink, params=params, predict_s=args.predict, calibration=calibration)
    print(f"{counts['samples']} samples (malformed lines {counts['malformed_lines']}, "
          f"skipped {counts['skipped_samples']})", file=sys.stderr)
    return 0


def _command_simulate(args: argparse.Namespace) -> int:
    from . import simulate
    from .recording import write_recording

    from .recording import check_output

    check_output(args.output, args.force)  # before the simulation, not after it
    if args.factory_calibration:
        # One file cannot be both (the check below compares only files that exist yet).
        if Path(args.factory_calibration).resolve() == Path(args.output).resolve():
            raise ValueError(f"--factory-calibration {args.factory_calibration}: is the recording's output -o; "
                             "choose another file")
        check_output(args.factory_calibration, args.force, [args.output])
    session = simulate(seed=args.seed, duration_s=args.duration, preset=args.preset)
    write_recording(args.output, session["t_s"], session["gyro"], session["accel"], session["mag"],
                    session["temperature_c"], overwrite=args.force)
    print(f"{session['t_s'].shape[0]} samples → {args.output}")
    if args.factory_calibration:
        from .calibration import write_calibration

        write_calibration(args.factory_calibration, json.loads(session["factory_calibration"]), overwrite=args.force,
                          protected=[args.output])
        print(f"factory calibration (gyro scale, accelerometer offset) → {args.factory_calibration}")
    return 0


def _command_calibrate(args: argparse.Namespace) -> int:
    from . import calibrate

    return calibrate.main(args.recording, args.output, args.calibration, force=args.force, quiet=args.quiet)


def _command_bench_calibration(args: argparse.Namespace) -> int:
    from . import calibration_eval

    return calibration_eval.main(seeds=_seeds(args.seeds), duration_s=args.duration, json_path=args.json,
                                 force=args.force)


def _command_bench_position(args: argparse.Namespace) -> int:
    from . import position_eval
    from .recording import atomic_write, check_output

    for output in (args.json, args.plot):
        if output:
            check_output(output, args.force)  # before the run, not after it
    result = position_eval.run_position_eval(_seeds(args.seeds), args.duration, params=_params(args.param) or None,
                                             preset=args.preset, factory_calibration=args.factory_calibration)
    print(f"position error |p_est - p_true|, m: {len(result['seeds'])} {args.preset} session(s) of {args.duration:g} s, "
          f"tracker's own orientation, {'factory calibration' if args.factory_calibration else 'no calibration'}")
    print(position_eval.format_table(result))
    if args.json:
        text = position_eval.summary_json(result)
        atomic_write(args.json, lambda handle: handle.write(text), overwrite=args.force)
        print(f"json: {args.json}")
    if args.plot:
        position_eval.write_position_plot(result, args.plot, overwrite=args.force)
        print(f"plot: {args.plot}")
    return 0


#: The most seeds a bench takes (each is a simulated session of seconds to minutes): a range
#: beyond it is a typing slip, and its list would not fit in memory.
MAX_SEEDS = 100_000


def _seeds(text: str) -> list[int]:
    """``1-10`` or ``1,4,7`` → seeds: whole numbers >= 0, FIRST <= LAST (``5-1`` would be no
    seed at all, and a table of nothing), at most :data:`MAX_SEEDS` of them."""
    def wrong() -> ValueError:
        return ValueError(f"--seeds wants FIRST-LAST (FIRST <= LAST) or a comma-separated list of whole numbers "
                          f">= 0, got {text!r}")

    parts = text.split("-") if "-" in text else text.split(",")
    try:
        values = [_seed(part.strip()) for part in parts]
    except argparse.ArgumentTypeError:
        raise wrong() from None
    if "-" in text:
        if len(values) != 2 or values[0] > values[1]:
            raise wrong()
        count = values[1] - values[0] + 1  # not len(range(...)): an OverflowError beyond 2^63
        if count > MAX_SEEDS:
            raise ValueError(f"--seeds {text!r}: too many seeds ({count}); at most {MAX_SEEDS}")
        return list(range(values[0], values[1] + 1))
    if len(values) > MAX_SEEDS:
        raise ValueError(f"--seeds: too many seeds ({len(values)}); at most {MAX_SEEDS}")
    return values


def _command_bench_sim(args: argparse.Namespace) -> int:
    from . import bench_sim
    from .recording import check_output

    if args.json:
        check_output(args.json, args.force)  # before the run, not after it
    filters = args.filters.split(",") if args.filters else list(bench_sim.FILTERS)
    presets = args.presets.split(",") if args.presets else list(bench_sim.PROXY_PRESETS)
    unknown = [p for p in presets if p not in SIMULATOR_PRESETS]
    if unknown:
        raise ValueError(f"--presets: unknown preset {unknown[0]!r}: use some of {', '.join(SIMULATOR_PRESETS)}")
    note = None if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    result = bench_sim.run_sim_bench(presets, _seeds(args.seeds), filters, duration_s=args.duration,
                                     rate_hz=args.rate_hz, params=_params(args.param) or None, progress=note)
    print(bench_sim.format_table(result))
    if args.json:
        bench_sim.write_json(result, args.json, overwrite=args.force)
        print(f"json: {args.json}")
    return 0


def _command_bench_broad(args: argparse.Namespace) -> int:
    from . import bench_broad

    data = args.data
    if data is None:
        from .broad import default_data_dir

        data = default_data_dir()
        if data is None:
            print("otolith bench broad: give --data DIR (or set OTOLITH_BROAD)", file=sys.stderr)
            return 2
    from .recording import check_output

    for output in (args.json, args.plot, args.ratio_plot):
        if output:
            check_output(output, args.force)  # before a run of minutes, not after it
    filters = args.filters.split(",") if args.filters else list(bench_broad.known_filters())
    result = bench_broad.run_broad_bench(data, filters, trials=args.trials.split(",") if args.trials else None,
                                         progress=not args.quiet, speed_repeats=args.speed_repeats)
    if args.cv:
        bench_broad.add_cross_validation(result, progress=not args.quiet)
    if args.start_offsets:
        bench_broad.add_start_offsets(result, args.start_offsets, progress=not args.quiet)
    if args.json:  # first: a run of minutes is kept whatever the printing does
        bench_broad.write_json(result, args.json, overwrite=args.force)
    print(bench_broad.format_tables(result))
    if args.start_offsets:
        print()
        print(bench_broad.format_start_offsets(result))
    if args.json:
        print(f"json: {args.json}")
    if args.plot:
        bench_broad.write_bar_plot(result, args.plot, overwrite=args.force)
        print(f"plot: {args.plot}")
    if args.ratio_plot:
        from .broad_cv import write_ratio_plot

        write_ratio_plot(result, args.ratio_plot, overwrite=args.force)
        print(f"ratio plot: {args.ratio_plot}")
    return 1 if result.get("failures") else 0


def _command_bench_predict(args: argparse.Namespace) -> int:
    from . import bench_predict, scoreable, simulate

    from .recording import check_output

    for output in (args.json, args.plot):
        if output:
            check_output(output, args.force)  # before the run, not after it
    try:
        horizons = [float(h) for h in args.horizon.split(",")]
    except ValueError:
        raise ValueError(f"--horizon wants seconds separated by commas, got {args.horizon!r}") from None
    if any(not (h >= 0.0 and h < float("inf")) for h in horizons):
        raise ValueError("--horizon: every horizon must be a finite number of seconds >= 0")
    datasets: dict = {}
    for preset in args.sim or (["fast"] if args.data is None else []):
        datasets[f"sim_{preset}_seed{args.seed}"] = scoreable(
            simulate(seed=args.seed, duration_s=args.duration, preset=preset), args.duration)
    if args.data is not None:
        found, missing = bench_predict.broad_rotation_datasets(args.data)
        for name in missing:
            print(f"BROAD trial not in {args.data}: {name}", file=sys.stderr)
        datasets.update(found)
    result = bench_predict.run_predict_bench(datasets, horizons)
    for reference in ("estimate", "truth_motion"):
        print(bench_predict.format_table(result, reference))
        print()
    if args.cv:
        result["cv"] = bench_predict.cross_validate(datasets, horizon_s=horizons[0],
                                                    progress=lambda line: print(line, file=sys.stderr))
        print(bench_predict.format_cv_table(result["cv"]))
        print()
    if args.json:
        bench_predict.write_json(result, args.json, overwrite=args.force)
        print(f"json: {args.json}")
    if args.plot:
        bench_predict.write_window_plot(next(iter(datasets.values())), args.plot, horizon_s=horizons[0],
                                        overwrite=args.force)
        print(f"plot: {args.plot}")
    return 0


def _command_bench_soak(args: argparse.Namespace) -> int:
    import resource

    from . import _otolith
    from .recording import atomic_write, check_output

    if args.json:
        check_output(args.json, args.force)  # before a run of hours, not after it
    result = _otolith.soak(args.hours, seed=args.seed, preset=args.preset, params=_params(args.param),
                           progress=_progress_bar("soak"))
    result["hours"] = args.hours
    result["seed"] = args.seed
    result["preset"] = args.preset
    result["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    result["ns_per_sample"] = 1e9 * result["wall_s"] / max(result["samples"], 1)
    print(f"soak: {result['samples']} samples ({args.hours:g} h simulated, preset {args.preset}, seed {args.seed}) "
          f"in {result['wall_s']:.0f} s wall, peak RSS {result['peak_rss_mb']:.0f} MB")
    print(f"  max |‖q‖ − 1| {result['max_norm_error']:.2e}, NaN outputs {result['nan_count']}")
    for name in ("heading_error_deg", "heading_wander_deg", "inclination_error_deg"):
        e = result[name]
        print(f"  {name} after {result['settle_s']:g} s: max {e['max']:.3f}, final {e['final']:.3f}, rms {e['rms']:.3f}")
    if args.json:
        atomic_write(args.json, lambda handle: json.dump(result, handle, indent=2), overwrite=args.force)
        print(f"json: {args.json}")
    return 0 if result["nan_count"] == 0 else 1


def _command_bench_speed(args: argparse.Namespace) -> int:
    from . import bench_speed
    from .recording import atomic_write, check_output

    if args.json:
        check_output(args.json, args.force)
    result = bench_speed.run(args.seconds, preset=args.preset, seed=args.seed, params=_params(args.param),
                             stages=args.stages, repeats=args.repeats)
    print(bench_speed.report(result))
    if args.json:
        atomic_write(args.json, lambda handle: json.dump(result, handle, indent=2), overwrite=args.force)
        print(f"json: {args.json}")
    return 0 if result["over_20us"] == 0 else 1


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="otolith", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)

    demo = commands.add_parser("demo", help="simulate a session and show drift with and without correction")
    demo.add_argument("--seed", type=_seed, default=1)
    demo.add_argument("--duration", type=_positive_seconds, default=60.0, help="session length, s (default 60)")
    demo.add_argument("--preset", default="default", choices=["default", "slow", "fast"])
    demo.add_argument("--out", default="out",
                      help="folder for the plots (default out/): demo_drift.png, demo_position.png, "
                           "demo_calibration.png, replaced there on every run when they are regular files "
                           "(a link, FIFO or folder of those names is refused)")
    demo.add_argument("--json", help="also write the figures as JSON to this file")
    demo.add_argument("--force", action="store_true", help="replace an existing JSON file")
    demo.set_defaults(run=_command_demo)

    track = commands.add_parser("track", help="track a recording: orientations (and diagnostics) as CSV")
    track.add_argument("input", help="recording: otolith CSV (docs/recording-format.md), a BROAD .mat/.hdf5, "
                                      "or - for a live CSV stream on stdin")
    track.add_argument("-o", "--output", required=True, help="output CSV (- for stdout)")
    track.add_argument("--predict", type=float, metavar="S",
                       help="also write where the head will be S seconds later (columns pw, px, py, pz)")
    track.add_argument("--format", choices=["csv", "broad"], default="csv")
    track.add_argument("--no-mag", action="store_true", help="ignore the magnetometer (6D)")
    track.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                       help="set a parameter, e.g. tilt.time_constant_s=1.5 (repeatable)")
    track.add_argument("--calibration", action="append", default=[], metavar="FILE",
                       help="device calibration file (docs/calibration-format.md); repeatable, later files add to "
                            "and override earlier ones")
    track.add_argument("--force", action="store_true", help="replace an existing output file")
    track.set_defaults(run=_command_track)

    calibrate = commands.add_parser("calibrate", help="magnetometer calibration from a recording of the headset "
                                                      "turned through all directions → device calibration file")
    calibrate.add_argument("recording", help="otolith CSV recording, or - for a live CSV stream on stdin")
    calibrate.add_argument("-o", "--output", required=True, help="device calibration file to write (JSON)")
    calibrate.add_argument("--calibration", action="append", default=[], metavar="FILE",
                           help="calibration file to build on (e.g. the factory file); repeatable")
    calibrate.add_argument("--quiet", action="store_true", help="no coverage progress")
    calibrate.add_argument("--force", action="store_true", help="replace an existing output file")
    calibrate.set_defaults(run=_command_calibrate)

    sim = commands.add_parser("simulate", help="write a simulated recording as otolith CSV")
    sim.add_argument("-o", "--output", required=True)
    sim.add_argument("--seed", type=_seed, default=1)
    sim.add_argument("--duration", type=_positive_seconds, help="session length, s (default: the preset's, 60; spin 45; combined 180; "
                          "magnet, room, vibration 150)")
    sim.add_argument("--preset", default="default", choices=list(SIMULATOR_PRESETS),
                     help="motion; every preset of one seed is the same device (spin: a calibration routine; "
                          "combined, magnet, room, vibration: BROAD's absent trial kinds, docs/simulator.md)")
    sim.add_argument("--factory-calibration", metavar="FILE",
                     help="also write what the device's factory ships (gyro scale, accelerometer offset) as a "
                          "device calibration file")
    sim.add_argument("--force", action="store_true")
    sim.set_defaults(run=_command_simulate)

    bench = commands.add_parser("bench", help="benchmarks")
    benches = bench.add_subparsers(dest="bench", required=True)
    broad = benches.add_parser("broad", help="BROAD error table, otolith beside VQF, Fusion, Madgwick, Mahony")
    broad.add_argument("--data", help="BROAD folder (default: $OTOLITH_BROAD)")
    broad.add_argument("--filters", help="comma-separated filter keys (default: all)")
    broad.add_argument("--trials", help="comma-separated trial names (default: all available)")
    broad.add_argument("--json", help="write the results as JSON")
    broad.add_argument("--plot", help="write a bar plot PNG")
    broad.add_argument("--cv", action="store_true",
                       help="also score every trial with defaults chosen without it (leave one trial out "
                            "over a small parameter grid; see otolith.broad_cv)")
    broad.add_argument("--start-offsets", type=_offsets, metavar="K,K,...",
                       help="also run every filter with the first K samples of each trial dropped "
                            "(e.g. 0,1,7,100,500) and print each trial's score spread over them; "
                            "with --cv, the cross-validation again at each offset")
    broad.add_argument("--ratio-plot", help="write the per-trial ratio-to-VQF plot PNG (with --cv: also cross-validated; "
                                            "with --cv and --start-offsets: each trial's range over the offsets)")
    broad.add_argument("--speed-repeats", type=_count, default=1, metavar="N",
                       help="time each filter on each trial as the fastest of N runs (default 1): "
                            "the speed table then holds on a busy machine")
    broad.add_argument("--quiet", action="store_true", help="no progress display")
    broad.add_argument("--force", action="store_true", help="replace existing output files")
    broad.set_defaults(run=_command_bench_broad)
    simbench = benches.add_parser("sim", help="otolith and VQF on simulated stand-ins for BROAD's absent trial "
                                              "kinds (combined motion, magnet, room field, vibration)")
    simbench.add_argument("--presets", help="comma-separated presets (default: combined,magnet,room,vibration)")
    simbench.add_argument("--seeds", default="1-5", help="seeds, FIRST-LAST or comma-separated (default 1-5)")
    simbench.add_argument("--filters", help="comma-separated filter keys (default: otolith_9d,otolith_6d,vqf_9d,vqf_6d)")
    simbench.add_argument("--duration", type=_positive_seconds, help="session length, s (default: each preset's)")
    simbench.add_argument("--rate-hz", type=float, default=285.714, help="sample rate of every sensor (default: BROAD's)")
    simbench.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                          help="set an otolith parameter (repeatable)")
    simbench.add_argument("--json", help="write the results as JSON")
    simbench.add_argument("--quiet", action="store_true", help="no progress lines")
    simbench.add_argument("--force", action="store_true", help="replace an existing JSON file")
    simbench.set_defaults(run=_command_bench_sim)
    predict = benches.add_parser("predict", help="prediction error per method and horizon (paper sec. VII)")
    predict.add_argument("--data", help="BROAD folder: add its rotation trials")
    predict.add_argument("--sim", action="append", choices=["default", "still", "slow", "fast"],
                         help="simulator preset (repeatable; default fast when --data is not given)")
    predict.add_argument("--seed", type=_seed, default=1)
    predict.add_argument("--duration", type=_positive_seconds, default=60.0, help="simulated session length, s")
    predict.add_argument("--horizon", default="0.02,0.04,0.06,0.1", help="horizons, s, comma-separated")
    predict.add_argument("--json", help="write the results as JSON")
    predict.add_argument("--cv", action="store_true",
                         help="also choose the adaptive method's knobs by leave-one-dataset-out cross-validation at the "
                              "first horizon (see otolith.bench_predict.CV_GRID) and report the held-out figures")
    predict.add_argument("--plot", help="write the paper's Fig. 9 (3 s window) for the first dataset")
    predict.add_argument("--force", action="store_true", help="replace existing output files")
    predict.set_defaults(run=_command_bench_predict)
    soak = benches.add_parser("soak", help="hours of a simulated 1 kHz 9D session streamed through the tracker "
                                            "in bounded memory: NaN, norm, heading and inclination drift")
    soak.add_argument("--hours", type=_positive("hours"), default=1.0, help="simulated hours (default 1; 24 = 86.4 M samples)")
    soak.add_argument("--seed", type=_seed, default=1)
    soak.add_argument("--preset", default="default", choices=SIMULATOR_PRESETS)
    soak.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                      help="set a tracker parameter (repeatable)")
    soak.add_argument("--json", help="write the figures as JSON")
    soak.add_argument("--force", action="store_true", help="replace an existing JSON file")
    soak.set_defaults(run=_command_bench_soak)
    speed = benches.add_parser("speed", help="cost of each tracker update over a simulated session: mean, p50, "
                                              "p99, p99.9, max; --stages: per stage")
    speed.add_argument("--seconds", type=_positive_seconds, default=600.0, help="simulated session length, s (default 600)")
    speed.add_argument("--seed", type=_seed, default=1)
    speed.add_argument("--preset", default="fast", choices=SIMULATOR_PRESETS)
    speed.add_argument("--repeats", type=_count, default=3, help="runs of the session; each update counts its fastest (default 3)")
    speed.add_argument("--stages", action="store_true", help="also the cost of each stage (one switched off at a time)")
    speed.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                       help="set a tracker parameter (repeatable)")
    speed.add_argument("--json", help="write the figures as JSON")
    speed.add_argument("--force", action="store_true", help="replace an existing JSON file")
    speed.set_defaults(run=_command_bench_speed)
    position = benches.add_parser("position", help="head position error of the neck, torso–head and double "
                                                   "integration models on simulated sessions (paper Fig. 11)")
    position.add_argument("--seeds", default="1-10", help="seeds, FIRST-LAST or comma-separated (default 1-10)")
    position.add_argument("--duration", type=_positive_seconds, default=60.0, help="session length, s (default 60)")
    position.add_argument("--preset", default="default", choices=SIMULATOR_PRESETS)
    position.add_argument("--factory-calibration", action="store_true",
                          help="give the tracker the factory's gyro scale and accelerometer offset")
    position.add_argument("--param", type=_parse_param, action="append", default=[], metavar="NAME=VALUE",
                          help="set a tracker parameter, e.g. position_model.velocity_decay_time_constant_s=1 "
                               "(repeatable)")
    position.add_argument("--json", help="write the figures as JSON")
    position.add_argument("--plot", help="write the error-over-time plot PNG (Fig. 11)")
    position.add_argument("--force", action="store_true", help="replace existing output files")
    position.set_defaults(run=_command_bench_position)
    calibration = benches.add_parser("calibration", help="heading after otolith calibrate: spin preset → "
                                                         "calibration file + factory file → default preset")
    calibration.add_argument("--seeds", default="1-10", help="seeds, FIRST-LAST or comma-separated (default 1-10)")
    calibration.add_argument("--duration", type=_positive_seconds, default=300.0, help="default-preset session, s (default 300)")
    calibration.add_argument("--json", help="write the results as JSON")
    calibration.add_argument("--force", action="store_true", help="replace an existing JSON file")
    calibration.set_defaults(run=_command_bench_calibration)
    from .live import add_commands

    add_commands(commands, benches, _parse_param)
    return parser


class _Terminated(Exception):
    """SIGTERM, raised where the program is so that temporary files are removed on the way out."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    # The command an error names: a bench by its subcommand (`otolith bench speed: ...`).
    command = f"bench {args.bench}" if args.command == "bench" else args.command
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        status = args.run(args)
        sys.stdout.flush()  # here, where a full disk can still be reported
        return status
    except BrokenPipeError:
        # The reader went away (`otolith demo | head`): not an error of ours.
        _drop_stdout()
        return 0
    except KeyboardInterrupt:
        print(f"otolith {command}: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print(f"otolith {command}: terminated", file=sys.stderr)
        return 143
    except (ValueError, FileExistsError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as error:
        print(f"otolith {command}: {_one_line(error)}", file=sys.stderr)
        return 2
    except MemoryError as error:
        print(f"otolith {command}: {str(error) or 'out of memory'}", file=sys.stderr)
        return 1
    except OSError as error:  # a full disk, a permission, a device gone
        if error.errno in (errno.ENOSPC, errno.EDQUOT, errno.EIO):
            _drop_stdout()
        where = f"{error.filename}: " if error.filename else ""
        print(f"otolith {command}: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


def _one_line(error: Exception) -> str:
    """``name: problem`` for an OSError the system raised (``[Errno 2] No such file or
    directory: 'x'`` → ``x: No such file or directory``), the message for the others."""
    if isinstance(error, OSError) and error.filename is not None and error.strerror:
        return f"{error.filename}: {error.strerror}"
    return str(error)


def _drop_stdout() -> None:
    """Points stdout at devnull, so that the flush at exit does not fail again."""
    try:
        sys.stdout.flush()
    except OSError:
        pass
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == "__main__":
    sys.exit(main())
