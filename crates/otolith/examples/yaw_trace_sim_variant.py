"""otolith bench sim with the stand-ins' magnetometer made BROAD-like: after the true calibration,
a residual soft iron diag(1.03, 0.97, 1) and per-axis noise of 1.2 µT more (about 3° a reading,
BROAD's 0.7 µT on its 13 µT horizontal field). `python yaw_trace_sim_variant.py SEEDS VARIANT TAU OUT.json`
(VARIANT: asis | soft | both)."""
import json, sys
import numpy as np
import otolith.bench_sim as bench_sim
seeds = range(int(sys.argv[1].split('-')[0]), int(sys.argv[1].split('-')[1]) + 1)
variant, tau, out = sys.argv[2], float(sys.argv[3]), sys.argv[4]
original = bench_sim.broad_like
def broad_like(session):
    gyro, accel, mag = original(session)
    if variant in ("soft", "both"):
        mag = mag * np.array([1.03, 0.97, 1.0])
    if variant == "both":
        mag = mag + np.random.default_rng(len(mag)).normal(0.0, 1.2, mag.shape)
    return gyro, accel, mag
bench_sim.broad_like = broad_like
result = bench_sim.run_sim_bench(seeds=seeds, params={"yaw": {"time_constant_s": tau}})
json.dump(result, open(out, "w"))
f = result["filters"]["otolith_9d"]
print(variant, tau, "9D geomean ratio to VQF", round(f["geomean_ratio_to_vqf"], 3), "worst", round(f["worst_ratio_to_vqf"], 2), f["worst_trial"],
      {p: round(v["otolith_9d"]["geomean_ratio_to_vqf"], 3) for p, v in result["presets"].items()})
