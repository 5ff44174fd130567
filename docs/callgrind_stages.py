"""Instructions per sample and per pipeline stage from a callgrind profile of ``otolith.track``.

Used by docs/speed.md ("The Python batch on BROAD"):

    valgrind --tool=callgrind --callgrind-out-file=OUT --toggle-collect='_otolith::track::track' \\
        .venv/bin/python -c "import otolith, numpy as np; ...; otolith.track(gyro, accel, mag, rate_hz=r, diagnostics=False)"
    python3 docs/callgrind_stages.py OUT N_SAMPLES [MODULE]

(MODULE, default ``_otolith``, names the object file whose instructions count: ``update_profile``
or ``batch_profile`` for the examples' profiles.) Since ``Tracker::advance_each`` compiles the
pipeline into the batch's loop, the tracker's skeleton (tracker.rs and the arithmetic inlined
into it) and the loop (the input rows, the output rows' pushes, ``q ω``) are one function and one
row, "tracker skeleton and batch loop"; the binding's own source lines (the sample iterator) stay
"batch binding".

Each instruction of the extension module is charged to the source file it was written in
(inlined code included: callgrind's ``fi=``/``fe=`` records), that file naming the stage; an
instruction written in a library file (``core::ops``, nalgebra) goes to the stage of the
function it was inlined into. Calls into code outside the module's own functions (libm's
``atan2``, ``sincos``, ``fmod``, ``memcpy``) are charged, inclusive, to the calling line. The
per-stage figures therefore add up to the whole batch within about 1 %.
"""

import collections
import re
import sys

# (substring of a source path or of a function name, stage); the first match wins.
FILE_STAGES = [
    ("gyro_calibration/", "gyro calibration"), ("gyro_integration", "dead reckoning"), ("tilt.rs", "tilt"),
    ("motion_bias", "motion bias"), ("low_pass", "motion bias"), ("yaw.rs", "yaw"),
    ("mag_plausibility", "mag plausibility"), ("mag_calibration/", "mag calibration"),
    ("prediction/", "predictor"), ("otolith-py/", "batch binding"), ("ndarray", "batch binding"), ("numpy", "batch binding"), ("pyo3", "batch binding"),
]
FUNCTION_STAGES = [
    ("gyro_calibration", "gyro calibration"), ("gyro_integration", "dead reckoning"), ("tilt::", "tilt"),
    ("motion_bias", "motion bias"), ("low_pass", "motion bias"), ("yaw::", "yaw"),
    ("mag_plausibility", "mag plausibility"), ("mag_calibration", "mag calibration"), ("prediction::", "predictor"),
    ("Tracker::magnetometer", "tracker: magnetometer glue"), ("Tracker::output", "output"),
    ("angular_velocity_world", "output"), ("Tracker::orientation", "output"), ("Python::detach", "batch binding"),
    ("_otolith", "batch binding"),
]
OWN_PREFIXES = ("otolith", "_otolith", "<otolith", "<_otolith", "nalgebra", "<nalgebra", "ndarray", "<ndarray",
                "numpy", "pyo3", "<pyo3", "core::", "<core", "alloc::", "<alloc")
EXTERNAL = ("fmod", "memcpy", "memset", "libm", "compiler_builtins")


# The batch loops into which `Tracker::advance_each` compiles the pipeline: their instructions
# written in tracker.rs or in a library (the inlined arithmetic) are the skeleton's and the
# loop's together.
BATCH_LOOPS = ("track::track_motion", "batch_profile::run")
SKELETON_AND_LOOP = "tracker skeleton and batch loop (inlined together)"


def stage(path: str, function: str) -> str:
    for key, name in FILE_STAGES:
        if key in path:
            return name
    if any(loop in function for loop in BATCH_LOOPS):
        return SKELETON_AND_LOOP
    for key, name in FUNCTION_STAGES:
        if key in function:
            return name
    if "tracker.rs" in path or "Tracker::" in function:
        return "tracker: update skeleton (time, checks, dead reckoning)"
    return "other: " + function[:60]


def stages(profile: str, module: str = "_otolith") -> collections.Counter:
    names: dict = {}

    def name(kind: str, value: str) -> str:
        match = re.match(r"\((\d+)\)\s*(.*)", value)
        if not match:
            return value
        if match.group(2):
            names[(kind, match.group(1))] = match.group(2)
        return names[(kind, match.group(1))]

    cost: collections.Counter = collections.Counter()
    function = path = file = obj = callee = ""
    pending_call = False
    for line in open(profile):
        line = line.rstrip("\n")
        if not line or line.startswith("#"):
            continue
        record = re.match(r"(\w+)=(.*)", line)
        if record:
            key, value = record.groups()
            if key == "fn":
                function, path = name("fn", value), file
            elif key == "fl":
                file = path = name("fl", value)
            elif key in ("fi", "fe"):
                path = name("fl", value)
            elif key in ("ob", "cob"):
                value = name("ob", value)
                if key == "ob":
                    obj = value
            elif key == "cfn":
                callee = name("fn", value)
            elif key in ("cfi", "cfl"):
                name("fl", value)
            elif key == "calls":
                pending_call = True
            continue
        parts = line.split()
        # Header lines ("summary: N", "totals: N") are not costs.
        if len(parts) < 2 or parts[0].endswith(":") or not parts[1].isdigit():
            continue
        count = int(parts[1])
        ours = module in obj
        if pending_call:
            pending_call = False
            inside_external = any(x in function for x in ("fmod", "compiler_builtins"))
            if ours and not inside_external and function.startswith(OWN_PREFIXES) and (not callee.startswith(OWN_PREFIXES) or any(x in callee for x in EXTERNAL)):
                cost[stage(path, function)] += count
            continue
        if ours and not ("compiler-builtins" in path or "libm" in path):
            cost[stage(path, function)] += count
    return cost


if __name__ == "__main__":
    samples = float(sys.argv[2])
    cost = stages(sys.argv[1], *sys.argv[3:4])
    for key, value in sorted(cost.items(), key=lambda kv: -kv[1]):
        if value / samples >= 1:
            print(f"{value / samples:8.0f}  {key}")
    print(f"{sum(cost.values()) / samples:8.0f}  all stages (instructions per sample)")
