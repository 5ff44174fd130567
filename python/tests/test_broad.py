"""BROAD readers: a real .mat trial (OTOLITH_BROAD), synthetic .hdf5/.mat files, trials.json handling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from otolith import broad
from otolith.broad import BroadFormatError, list_trials, load_index, load_trial

BROAD_RATE_HZ = 285.714  # every BROAD trial
RATE_TOLERANCE_HZ = 1e-3
UNIT_NORM_TOLERANCE = 1e-6
GRAVITY_TOLERANCE = 0.5  # |mean accel| at rest vs 9.81 m/s², generous for sensor scale errors

FIRST_TRIAL = "01_undisturbed_slow_rotation_A"


# --------------------------------------------------------------------------- real data


def test_real_trial_mat(broad_dir):
    available, _ = list_trials(broad_dir)
    name = FIRST_TRIAL if FIRST_TRIAL in available else available[0]
    trial = load_trial(broad.trial_path(broad_dir, name))
    n = trial.n_samples
    assert trial.name == name
    assert n > 1000
    for array, width in ((trial.gyro, 3), (trial.accel, 3), (trial.mag, 3), (trial.quat_ref, 4), (trial.pos_ref, 3)):
        assert array.shape == (n, width) and array.dtype == np.float64
    assert trial.rate_hz == pytest.approx(BROAD_RATE_HZ, abs=RATE_TOLERANCE_HZ)
    assert trial.movement.dtype == bool and trial.movement.shape == (n,)
    assert 0 < trial.movement.sum() < n
    assert "all_trials" in trial.groups
    assert np.isfinite(trial.gyro).all() and np.isfinite(trial.accel).all()
    finite = np.isfinite(trial.quat_ref).all(axis=1)
    assert finite.sum() > 0.9 * n
    assert np.allclose(np.linalg.norm(trial.quat_ref[finite], axis=1), 1.0, atol=UNIT_NORM_TOLERANCE)
    # the first samples are at rest: the accelerometer reads gravity
    assert np.linalg.norm(trial.accel[:100].mean(axis=0)) == pytest.approx(9.81, abs=GRAVITY_TOLERANCE)


def test_real_folder_lists_available_and_missing(broad_dir):
    index = load_index(broad_dir)
    available, missing = list_trials(broad_dir)
    assert len(index.trials) == 39
    assert sorted(available + missing) == sorted(index.trials)
    assert available and set(available).isdisjoint(missing)
    assert list(index.trials)[:1] == [FIRST_TRIAL]
    assert index.group_names()[:2] == ["all_trials", "undisturbed"]
    assert len(index.members("all_trials")) == 39


# --------------------------------------------------------------------------- synthetic files


def synthetic_fields(n=40, seed=0):
    rng = np.random.default_rng(seed)
    quat = rng.normal(size=(n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[3] = np.nan
    movement = np.zeros(n, dtype=bool)
    movement[10:30] = True
    return {
        "imu_gyr": rng.normal(size=(n, 3)),
        "imu_acc": rng.normal(size=(n, 3)) + [0, 0, 9.81],
        "imu_mag": rng.normal(size=(n, 3)) * 40,
        "opt_quat": quat,
        "opt_pos": rng.normal(size=(n, 3)),
        "movement": movement,
    }


def write_trials_json(folder, names, missing=()):
    data = {
        "groups": [{"name": "all_trials", "level": 0, "category": ""},
                   {"name": "disturbed", "level": 1, "category": ""}],
        "trials": {name: {"description": f"trial {name}", "groups": ["all_trials", "disturbed"]}
                   for name in (*names, *missing)},
    }
    (folder / "trials.json").write_text(json.dumps(data))


def write_hdf5(path, fields, rate=BROAD_RATE_HZ, drop=()):
    h5py = pytest.importorskip("h5py")
    with h5py.File(path, "w") as handle:
        for key, value in fields.items():
            if key not in drop:
                handle.create_dataset(key, data=value)
        if "sampling_rate" not in drop:
            handle.attrs["sampling_rate"] = rate


def write_mat(path, fields, rate=BROAD_RATE_HZ):
    import scipy.io

    data = dict(fields)
    data["movement"] = fields["movement"].astype(np.uint8).reshape(-1, 1)
    data["sampling_rate"] = np.array([[rate]])
    scipy.io.savemat(path, data)


def test_synthetic_hdf5(tmp_path):
    fields = synthetic_fields()
    write_trials_json(tmp_path, ["90_synthetic"])
    write_hdf5(tmp_path / "90_synthetic.hdf5", fields)
    trial = load_trial(tmp_path / "90_synthetic.hdf5")
    assert trial.name == "90_synthetic"
    assert trial.rate_hz == pytest.approx(BROAD_RATE_HZ)
    assert np.array_equal(trial.gyro, fields["imu_gyr"])
    assert np.array_equal(trial.accel, fields["imu_acc"])
    assert np.array_equal(trial.mag, fields["imu_mag"])
    assert np.array_equal(trial.quat_ref, fields["opt_quat"], equal_nan=True)
    assert np.array_equal(trial.pos_ref, fields["opt_pos"])
    assert np.array_equal(trial.movement, fields["movement"]) and trial.movement.dtype == bool
    assert trial.groups == ("all_trials", "disturbed")
    assert trial.description == "trial 90_synthetic"


def test_synthetic_mat_matches_hdf5(tmp_path):
    fields = synthetic_fields(seed=1)
    write_mat(tmp_path / "a.mat", fields)
    write_hdf5(tmp_path / "a.hdf5", fields)
    from_mat = load_trial(tmp_path / "a.mat")
    from_hdf5 = load_trial(tmp_path / "a.hdf5")
    for attribute in ("gyro", "accel", "mag", "pos_ref", "movement"):
        assert np.array_equal(getattr(from_mat, attribute), getattr(from_hdf5, attribute))
    assert np.array_equal(from_mat.quat_ref, from_hdf5.quat_ref, equal_nan=True)
    assert from_mat.groups == ()  # no trials.json next to the files


def test_hdf5_without_sampling_rate_attribute(tmp_path):
    write_hdf5(tmp_path / "b.hdf5", synthetic_fields(), drop=("sampling_rate",))
    with pytest.raises(BroadFormatError, match=r"b\.hdf5.*sampling_rate.*root attribute"):
        load_trial(tmp_path / "b.hdf5")


def test_missing_field_is_named(tmp_path):
    write_hdf5(tmp_path / "c.hdf5", synthetic_fields(), drop=("imu_mag",))
    with pytest.raises(BroadFormatError, match=r"c\.hdf5: missing field\(s\) imu_mag"):
        load_trial(tmp_path / "c.hdf5")


def test_wrong_shape_is_named(tmp_path):
    fields = synthetic_fields()
    fields["opt_quat"] = fields["opt_quat"][:, :3]
    write_hdf5(tmp_path / "d.hdf5", fields)
    with pytest.raises(BroadFormatError, match=r"d\.hdf5: field 'opt_quat' has shape \(40, 3\), expected \(N, 4\)"):
        load_trial(tmp_path / "d.hdf5")
    fields = synthetic_fields()
    fields["imu_acc"] = fields["imu_acc"][:-1]
    write_mat(tmp_path / "e.mat", fields)
    with pytest.raises(BroadFormatError, match=r"e\.mat: field 'imu_acc' has 39 rows, imu_gyr has 40"):
        load_trial(tmp_path / "e.mat")


def test_damaged_and_unknown_files(tmp_path):
    (tmp_path / "f.mat").write_bytes(b"not a mat file at all")
    with pytest.raises(BroadFormatError, match=r"f\.mat"):
        load_trial(tmp_path / "f.mat")
    (tmp_path / "g.csv").write_text("x")
    with pytest.raises(BroadFormatError, match="unknown BROAD file type"):
        load_trial(tmp_path / "g.csv")
    with pytest.raises(FileNotFoundError):
        load_trial(tmp_path / "none.mat")


def test_list_trials_reports_missing_files(tmp_path):
    write_trials_json(tmp_path, ["91_here_mat", "92_here_hdf5"], missing=["93_absent"])
    write_mat(tmp_path / "91_here_mat.mat", synthetic_fields())
    write_hdf5(tmp_path / "92_here_hdf5.hdf5", synthetic_fields())
    available, missing = list_trials(tmp_path)
    assert available == ["91_here_mat", "92_here_hdf5"]
    assert missing == ["93_absent"]
    with pytest.raises(FileNotFoundError, match="93_absent"):
        broad.trial_path(tmp_path, "93_absent")


def test_list_trials_needs_folder_and_index(tmp_path):
    with pytest.raises(FileNotFoundError, match="folder not found"):
        list_trials(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="trial list not found"):
        list_trials(tmp_path)
    (tmp_path / "trials.json").write_text("{\n  \"trials\": [\n")
    with pytest.raises(BroadFormatError, match=r"trials\.json:3:"):
        list_trials(tmp_path)


def test_default_data_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(broad.ENV_VAR, str(tmp_path))
    assert broad.default_data_dir() == tmp_path
