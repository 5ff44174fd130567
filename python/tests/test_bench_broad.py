"""The BROAD bench machinery: synthetic trials with exactly known errors, and 2 real trials with VQF."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest

from otolith import bench_broad, peers
from otolith.bench_broad import format_tables, run_broad_bench, write_bar_plot, write_json
from otolith.metrics import from_axis_angle

EXACT_DEG = 1e-9
REAL_TRIAL_SANITY_DEG = 15.0  # VQF 9D on an undisturbed/disturbed BROAD trial is a few degrees

N = 200
RATE_HZ = 100.0
YAW_TRIAL = "91_static_yaw"  # reference turned 20° about world z: identity estimate is 20° off in heading
TILT_TRIAL = "92_static_tilt"  # reference tilted 10°: identity estimate is 10° off in inclination
ABSENT_TRIAL = "93_absent"


def identity_runner(gyro, accel, mag, rate_hz):
    return np.tile([1.0, 0.0, 0.0, 0.0], (gyro.shape[0], 1))


def write_synthetic_broad(folder):
    h5py = pytest.importorskip("h5py")
    import scipy.io

    trials = {
        YAW_TRIAL: ["all_trials", "undisturbed", "rotation"],
        TILT_TRIAL: ["all_trials", "disturbed", "tapping"],
        ABSENT_TRIAL: ["all_trials", "disturbed", "vibration"],
    }
    groups = [("all_trials", 0), ("undisturbed", 1), ("rotation", 2), ("disturbed", 1), ("tapping", 2),
              ("vibration", 2)]
    (folder / "trials.json").write_text(json.dumps({
        "groups": [{"name": g, "level": level, "category": ""} for g, level in groups],
        "trials": {name: {"description": name, "groups": g} for name, g in trials.items()},
    }))
    movement = np.zeros(N, dtype=bool)
    movement[50:150] = True
    rng = np.random.default_rng(0)
    for name, reference in ((YAW_TRIAL, from_axis_angle([0, 0, 1], np.radians(20.0))),
                            (TILT_TRIAL, from_axis_angle([1, 0, 0], np.radians(10.0)))):
        quat = np.tile(reference, (N, 1))
        quat[60:65] = np.nan  # markers lost
        if name == TILT_TRIAL:
            quat[-1] = -quat[-1]  # sign flip must not matter
        fields = {
            "imu_gyr": rng.normal(0, 1e-3, (N, 3)),
            "imu_acc": np.tile([0.0, 0.0, 9.81], (N, 1)),
            "imu_mag": np.tile([0.0, 18.0, -45.0], (N, 1)),
            "opt_quat": quat,
            "opt_pos": np.zeros((N, 3)),
        }
        if name == YAW_TRIAL:
            scipy.io.savemat(folder / f"{name}.mat", {**fields, "movement": movement.astype(np.uint8)[:, None],
                                                      "sampling_rate": np.array([[RATE_HZ]])})
        else:
            with h5py.File(folder / f"{name}.hdf5", "w") as handle:
                for key, value in fields.items():
                    handle.create_dataset(key, data=value)
                handle.create_dataset("movement", data=movement)
                handle.attrs["sampling_rate"] = RATE_HZ
    return folder


@pytest.fixture
def synthetic_broad(tmp_path):
    return write_synthetic_broad(tmp_path)


def test_known_errors_per_trial_and_group(synthetic_broad):
    stream = io.StringIO()
    result = run_broad_bench(synthetic_broad, ["otolith_9d", "otolith_6d"], progress=stream,
                             otolith_runner=identity_runner)
    yaw = result["trials"][YAW_TRIAL]["otolith_9d"]
    assert yaw["heading_deg"] == pytest.approx(20.0, abs=EXACT_DEG)
    assert yaw["total_deg"] == pytest.approx(20.0, abs=EXACT_DEG)
    assert yaw["inclination_deg"] == pytest.approx(0.0, abs=1e-6)
    assert yaw["n_samples_scored"] == 95  # 100 movement samples, 5 without reference
    tilt = result["trials"][TILT_TRIAL]["otolith_6d"]
    assert tilt["inclination_deg"] == pytest.approx(10.0, abs=EXACT_DEG)
    assert tilt["score_deg"] == pytest.approx(10.0, abs=EXACT_DEG)  # 6D: scored by inclination

    everything = result["groups"]["all_trials"]
    assert everything["otolith_9d"]["n_trials"] == 2
    assert everything["otolith_9d"]["total_deg"] == pytest.approx(15.0, abs=EXACT_DEG)
    assert everything["otolith_9d"]["heading_deg"] == pytest.approx(10.0, abs=EXACT_DEG)
    assert everything["otolith_9d"]["inclination_deg"] == pytest.approx(5.0, abs=EXACT_DEG)
    assert everything["otolith_9d"]["score_deg"] == pytest.approx(15.0, abs=EXACT_DEG)  # 9D: by total
    assert everything["otolith_6d"]["score_deg"] == pytest.approx(5.0, abs=EXACT_DEG)
    assert result["groups"]["rotation"]["otolith_9d"]["total_deg"] == pytest.approx(20.0, abs=EXACT_DEG)
    assert result["groups"]["disturbed"]["otolith_9d"]["n_trials"] == 1  # the absent trial is not counted

    assert result["missing_trials"] == [ABSENT_TRIAL]
    assert result["empty_groups"] == ["vibration"]
    assert set(result["speed_us_per_sample"]) == {"otolith_9d", "otolith_6d"}
    assert all(v > 0 for v in result["speed_us_per_sample"].values())
    assert result["failures"] == [] and result["peers_not_installed"] == []
    text = stream.getvalue()
    assert ABSENT_TRIAL in text and f"[1/2] {YAW_TRIAL}: otolith_9d" in text
    json.dumps(result, allow_nan=False)  # JSON-ready


def test_tables_plot_and_json(synthetic_broad, tmp_path_factory):
    result = run_broad_bench(synthetic_broad, ["otolith_9d", "otolith_6d"], progress=False,
                             otolith_runner=identity_runner)
    tables = format_tables(result)
    for fragment in ("all_trials (2 trials)", "undisturbed (1 trial)", "tapping (1 trial)", "otolith_9d", "otolith_6d",
                     "15.00", "µs/sample", f"missing trials (1): {ABSENT_TRIAL}"):
        assert fragment in tables
    out = tmp_path_factory.mktemp("out")
    png = write_bar_plot(result, out / "bench.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(FileExistsError, match="--force"):
        write_bar_plot(result, png)
    saved = write_json(result, out / "bench.json")
    assert json.loads(saved.read_text())["groups"]["all_trials"]["otolith_9d"]["total_deg"] == pytest.approx(15.0)
    with pytest.raises(FileExistsError):
        write_json(result, saved)


def test_failures_missing_peers_and_unavailable_otolith(synthetic_broad, monkeypatch):
    fake = peers.Peer("fake_9d", "otolith_no_such_package_xyz", True, peers.vqf_9d, "not installable")
    monkeypatch.setitem(peers.PEERS, "fake_9d", fake)

    def broken(gyro, accel, mag, rate_hz):
        raise RuntimeError("binding exploded")

    result = run_broad_bench(synthetic_broad, ["otolith_9d", "fake_9d"], progress=False, otolith_runner=broken)
    assert result["peers_not_installed"] == ["fake_9d"]
    assert "not installed" in result["filters_unavailable"]["fake_9d"]
    assert [f["trial"] for f in result["failures"]] == [YAW_TRIAL, TILT_TRIAL]
    assert "binding exploded" in result["failures"][0]["error"]
    assert result["speed_us_per_sample"]["otolith_9d"] is None
    assert "FAILED" in format_tables(result) and "not run: fake_9d" in format_tables(result)


def test_wrong_shape_from_a_runner_is_a_failure(synthetic_broad):
    result = run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False,
                             otolith_runner=lambda g, a, m, r: np.zeros((3, 4)))
    assert len(result["failures"]) == 2 and "shape" in result["failures"][0]["error"]


def test_arguments_are_checked(synthetic_broad):
    with pytest.raises(ValueError, match="unknown filter"):
        run_broad_bench(synthetic_broad, ["kalman_9d"], progress=False)
    with pytest.raises(ValueError, match="not in"):
        run_broad_bench(synthetic_broad, ["vqf_9d"], trials=["99_nope"], progress=False)
    result = run_broad_bench(synthetic_broad, ["otolith_9d"], trials=[TILT_TRIAL, ABSENT_TRIAL], progress=False,
                             otolith_runner=identity_runner)
    assert list(result["trials"]) == [TILT_TRIAL] and result["missing_trials"] == [ABSENT_TRIAL]


def test_score_dimension():
    assert bench_broad.is_9d("otolith_9d") and bench_broad.is_9d("fusion_9d")
    assert not bench_broad.is_9d("otolith_6d") and not bench_broad.is_9d("vqf_6d")


def test_two_real_trials_with_vqf(broad_dir):
    if peers.status()["vqf_9d"] != "installed":
        pytest.skip("peer vqf_9d not installed (pip install vqf)")
    from otolith.broad import list_trials

    available, _ = list_trials(broad_dir)
    chosen = available[:1] + [t for t in available if "disturbed_" in t and "undisturbed" not in t][:1]
    assert len(chosen) == 2
    # the otolith slot gets VQF too: the machinery is tested without the binding
    result = run_broad_bench(broad_dir, ["otolith_9d", "vqf_9d", "vqf_6d"], trials=chosen, progress=False,
                             otolith_runner=peers.vqf_9d)
    assert list(result["trials"]) == chosen and result["failures"] == []
    for name in chosen:
        for key in ("otolith_9d", "vqf_9d", "vqf_6d"):
            values = result["trials"][name][key]
            for metric in ("total_deg", "heading_deg", "inclination_deg"):
                assert np.isfinite(values[metric])
            assert values["score_deg"] < REAL_TRIAL_SANITY_DEG
        assert result["trials"][name]["otolith_9d"]["total_deg"] == result["trials"][name]["vqf_9d"]["total_deg"]
    for key in ("otolith_9d", "vqf_9d", "vqf_6d"):
        assert result["speed_us_per_sample"][key] > 0
    assert result["groups"]["all_trials"]["vqf_9d"]["n_trials"] == 2
    assert "disturbed" in result["groups"] and "undisturbed" in result["groups"]


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_terminal_redraws_in_place(synthetic_broad):
    terminal = FakeTerminal()
    run_broad_bench(synthetic_broad, ["otolith_9d"], progress=terminal, otolith_runner=identity_runner)
    text = terminal.getvalue()
    assert "\r[1/2]" in text  # transient status line
    assert re.search(rf"\r\[2/2\] {TILT_TRIAL}: otolith_9d 10\.00° *\n", text)  # kept per-trial summary


def test_damaged_trial_file_is_reported_and_the_rest_go_on(synthetic_broad):
    (synthetic_broad / f"{YAW_TRIAL}.mat").write_bytes(b"damaged")
    result = run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False, otolith_runner=identity_runner)
    assert result["failures"][0]["trial"] == YAW_TRIAL and result["failures"][0]["filter"] is None
    assert list(result["trials"]) == [TILT_TRIAL]
    assert f"FAILED: reading {YAW_TRIAL}" in format_tables(result)


def test_speed_repeats_time_the_fastest_run_and_score_the_first(synthetic_broad):
    calls = []

    def counting_runner(gyro, accel, mag, rate_hz):
        calls.append(gyro.shape[0])
        return identity_runner(gyro, accel, mag, rate_hz)

    once = run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False, otolith_runner=counting_runner)
    runs_once = len(calls)
    thrice = run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False, otolith_runner=counting_runner,
                             speed_repeats=3)
    assert len(calls) - runs_once == 3 * runs_once
    assert thrice["meta"]["speed_repeats"] == 3
    assert thrice["trials"][YAW_TRIAL]["otolith_9d"]["total_deg"] == once["trials"][YAW_TRIAL]["otolith_9d"]["total_deg"]
    assert thrice["speed_us_per_sample"]["otolith_9d"] > 0
    with pytest.raises(ValueError, match="speed_repeats"):
        run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False, otolith_runner=counting_runner,
                        speed_repeats=0)


def test_start_offsets_score_each_trial_without_its_first_samples(synthetic_broad):
    # An estimate that turns 1° about up for every sample dropped: the spread is known exactly.
    def drifting_runner(gyro, accel, mag, rate_hz):
        dropped = N - gyro.shape[0]
        return np.tile(from_axis_angle([0, 0, 1], np.radians(20.0 + dropped)), (gyro.shape[0], 1))

    result = run_broad_bench(synthetic_broad, ["otolith_9d"], progress=False, otolith_runner=drifting_runner)
    bench_broad.add_start_offsets(result, [0, 1, 7], progress=False, otolith_runner=drifting_runner)
    block = result["start_offsets"]
    assert block["offsets"] == [0, 1, 7]
    yaw = block["scores"]["otolith_9d"][YAW_TRIAL]  # reference 20° about up: the error is the drop
    assert yaw["0"] == pytest.approx(0.0, abs=1e-6)
    assert yaw["1"] == pytest.approx(1.0, abs=EXACT_DEG) and yaw["7"] == pytest.approx(7.0, abs=EXACT_DEG)
    summary = block["summary"]["otolith_9d"]
    assert summary["max_spread_deg"] == pytest.approx(7.0, abs=1e-6)
    assert set(summary["mean_score_deg"]) == {"0", "1", "7"}
    text = bench_broad.format_start_offsets(result)
    assert YAW_TRIAL in text and "mean spread" in text
    json.dumps(result, allow_nan=False)
    with pytest.raises(ValueError):
        bench_broad.add_start_offsets(result, [-1], progress=False, otolith_runner=drifting_runner)


def test_start_offset_cross_validation_without_vqf_prints_dashes_not_a_traceback():
    # Without VQF every ratio is None, and a failed run leaves a mean of None.
    missing = {"mean_score_deg": None, "geomean_ratio_to_vqf": None, "worst_ratio_to_vqf": None, "worst_trial": None}
    result = {"trials": {"t1": {}}, "start_offsets": {
        "offsets": [0, 5], "scores": {"otolith_9d": {"t1": {"0": 1.0, "5": 1.2}}},
        "summary": {"otolith_9d": {"mean_spread_deg": 0.2, "max_spread_deg": 0.2, "max_spread_trial": "t1",
                                   "mean_score_deg": {"0": 1.0, "5": 1.2}}},
        "cross_validated": {"0": {"otolith_9d": {**missing, "mean_score_deg": 1.0}}, "5": {"otolith_9d": missing}}}}
    text = bench_broad.format_start_offsets(result)
    assert "k=5 - / - / - (-)" in text and "mean over k 1.000 / - / -" in text
