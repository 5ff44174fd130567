"""Summaries of yaw_trace outputs (docs/method.md, "The yaw τ from how well the vertical bias is known").

`python yaw_trace_summary.py table NAME...` reads NAME.trace (STEP_S 10): over motion (more than
5 s since rest) the mean |dD/dt|, true |vertical bias error|, √(uᵀPu); the longest stretch
without rest; the magnetometer's per-reading heading spread at rest and in motion, and the
spread of its 10 s means in motion (its slow heading error).
`python yaw_trace_summary.py loop NAME...` reads NAME.t10.trace1 and NAME.t20.trace1 (STEP_S 1,
yaw τ 10 and 20 s) and predicts the heading error of a proportional loop without gating,
e = LP_τ[τ·dD/dt] − LP_τ[M − M_rest], split into its drift part and its field part."""
import sys

import numpy as np


def load(path):
    rows = []
    for line in open(path):
        fields = line.split()
        if fields and fields[0].replace(".", "").isdigit():
            rows.append([float(x) for x in fields[:12]])
    return np.array(rows)


def low_pass(x, tau, dt=1.0):
    y, gain, acc = np.zeros_like(x), 1 - np.exp(-dt / tau), 0.0
    for i, value in enumerate(x):
        acc += gain * (value - acc)
        y[i] = acc
    return y


def table(names):
    print(f"{'case':12} {'|dD/dt|':>8} {'true':>8} {'√uPu':>6} {'no rest':>7} {'M sd rest':>9} {'M sd motion':>11} {'M slow sd':>9}")
    for name in names:
        a = load(name + ".trace")
        t, rate, true, spread, since, m, m_sd = a[:, 0], a[:, 3], a[:, 4], a[:, 5], a[:, 7], a[:, 10], a[:, 11]
        motion, rest = since > 5, (since == 0) & (t > 10)
        true_mean = np.nanmean(np.abs(true[motion])) if np.isfinite(true).any() else np.nan
        print(f"{name:12} {np.nanmean(np.abs(rate[motion])):8.4f} {true_mean:8.4f} {np.nanmean(spread[motion]):6.3f} {since.max():7.0f} "
              f"{np.nanmean(m_sd[rest]):9.2f} {np.nanmedian(m_sd[motion]):11.2f} {np.nanstd(m[motion]):9.2f}")


def loop(names):
    for name in names:
        print(name)
        for tau in (10, 20):
            a = load(f"{name}.t{tau}.trace1")
            t, error, drift, m = a[:, 0], a[:, 1], a[:, 2], a[:, 10]
            ok = np.isfinite(drift)
            drift = np.interp(t, t[ok], drift[ok])
            start = np.searchsorted(t, 25.0)  # the rest before the motion: the reference's field
            m_rest = np.nanmean(m[5:start])
            field = np.where(np.isfinite(m), m, m_rest) - m_rest
            e_drift, e_field = low_pass(tau * np.gradient(drift), tau), -low_pass(field, tau)
            sel = (t >= 30) & np.isfinite(error)
            measured = error - np.nanmean(error[5:start])
            rms = lambda x: np.sqrt(np.mean(x[sel] ** 2))
            print(f"   tau {tau}: measured {rms(measured):.2f}  predicted {rms(e_drift + e_field):.2f}  drift part {rms(e_drift):.2f}  "
                  f"field part {rms(e_field):.2f}  correlation {np.corrcoef(e_drift[sel], e_field[sel])[0, 1]:+.2f}")


{"table": table, "loop": loop}[sys.argv[1]](sys.argv[2:])
