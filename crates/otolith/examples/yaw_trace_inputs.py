"""Inputs of the yaw_trace example: `python yaw_trace_inputs.py vibration/4 01 ...` writes, in the
current directory, NAME.bin (batch_profile's layout), NAME.truth and, for a stand-in, NAME.bias
(stand-ins as `otolith bench sim` makes them, `otolith.bench_sim.broad_like`; BROAD trials from
OTOLITH_BROAD or /work/shared/broad)."""
import glob
import os
import sys

import numpy as np

import otolith
from otolith import broad
from otolith.bench_sim import BROAD_RATE_HZ, broad_like

BROAD_DIR = os.environ.get("OTOLITH_BROAD", "/work/shared/broad")
for spec in sys.argv[1:]:
    if "/" in spec:
        preset, seed = spec.split("/")
        session = otolith.simulate(seed=int(seed), preset=preset, rate_hz=BROAD_RATE_HZ, mag_rate_hz=BROAD_RATE_HZ)
        gyro, accel, mag = broad_like(session)
        truth, rate_hz, name = np.asarray(session["truth_quaternions"], float), BROAD_RATE_HZ, preset + seed
        (gyro - np.asarray(session["truth_angular_velocity_sensor"], float)).astype("<f8").tofile(name + ".bias")
    else:
        trial = broad.load_trial(glob.glob(os.path.join(BROAD_DIR, spec + "*.mat"))[0])
        gyro, accel, mag, truth, rate_hz, name = trial.gyro, trial.accel, trial.mag, trial.quat_ref, trial.rate_hz, "broad" + spec
    np.concatenate([[rate_hz, len(gyro)], np.hstack([gyro, accel, mag]).ravel()]).astype("<f8").tofile(name + ".bin")
    np.asarray(truth, float).astype("<f8").tofile(name + ".truth")
    print(name, f"{len(gyro) / rate_hz:.0f} s")
