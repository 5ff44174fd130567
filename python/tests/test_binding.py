"""The Python binding: batch vs per-sample, parameters and errors, shapes, bad input."""

import numpy as np
import pytest

import otolith

# Batch and per-sample paths run the same Rust code: they must agree to rounding.
SAME_PATH_TOLERANCE = 1e-12
UNIT_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def session():
    return otolith.simulate(seed=3, duration_s=5.0)


def test_batch_matches_per_sample_path(session):
    batch = otolith.track(session["gyro"], session["accel"], session["mag"], t_s=session["t_s"],
                          temperature_c=session["temperature_c"])
    tracker = otolith.Tracker()
    per_sample = np.empty_like(batch["quaternions"])
    for i in range(session["t_s"].shape[0]):
        mag = session["mag"][i]
        q, _, diagnostics = tracker.update(session["t_s"][i], session["gyro"][i], session["accel"][i],
                                           None if np.isnan(mag).all() else mag, session["temperature_c"][i])
        per_sample[i] = q
    assert np.max(np.abs(per_sample - batch["quaternions"])) < SAME_PATH_TOLERANCE
    assert diagnostics["counts"] == batch["counts"]


def test_outputs_have_documented_shapes_and_units(session):
    n = session["t_s"].shape[0]
    result = otolith.track(session["gyro"], session["accel"], session["mag"], rate_hz=session["rate_hz"])
    assert result["quaternions"].shape == (n, 4)
    assert result["angular_velocity_world"].shape == (n, 3)
    for name in ("sample_skipped", "gyro_rejected", "accel_rejected", "mag_rejected", "at_rest"):
        assert result[name].dtype == bool and result[name].shape == (n,)
    norms = np.linalg.norm(result["quaternions"], axis=1)
    assert np.all(np.abs(norms - 1.0) < UNIT_TOLERANCE)
    assert result["counts"]["samples"] == n


def test_six_d_without_magnetometer(session):
    result = otolith.track(session["gyro"], session["accel"], None, rate_hz=1000.0)
    assert np.all(result["mag_reference_count"] == 0)
    assert not result["mag_rejected"].any()


def test_bad_parameter_raises_naming_the_field():
    with pytest.raises(otolith.InvalidParameterError, match="tilt.time_constant_s") as error:
        otolith.Tracker({"tilt": {"time_constant_s": -1.0}})
    assert error.value.field == "tilt.time_constant_s"
    assert isinstance(error.value, ValueError)
    with pytest.raises(ValueError, match="unknown parameter `tilt.time_constant`"):
        otolith.Tracker({"tilt": {"time_constant": 1.0}})
    with pytest.raises(otolith.InvalidParameterError, match="integration"):
        otolith.Tracker({"integration": "rk4"})


def test_default_params_round_trip():
    params = otolith.default_params()
    assert params["tilt"]["average_time_constant_s"] > 0
    assert otolith.Tracker(params).params == params


def test_shape_errors_are_clear():
    gyro = np.zeros((10, 3))
    with pytest.raises(ValueError, match="accel"):
        otolith.track(gyro, np.zeros((9, 3)), rate_hz=100.0)
    with pytest.raises(ValueError, match="rate_hz"):
        otolith.track(gyro, gyro)
    with pytest.raises(ValueError, match="t_s"):
        otolith.track(gyro, gyro, t_s=np.zeros(3))
    with pytest.raises(ValueError, match=r"`t_s` must be an \(N,\) array, got shape \(10, 1\)"):
        otolith.track(gyro, gyro, t_s=np.zeros((10, 1)))
    with pytest.raises(ValueError, match="`temperature_c` must be an"):
        otolith.track(gyro, gyro, rate_hz=100.0, temperature_c=np.zeros((10, 2)))


def test_a_calibration_given_as_bytes_is_named():
    gyro = np.zeros((10, 3))
    with pytest.raises(TypeError, match="got bytes"):
        otolith.track(gyro, gyro, rate_hz=100.0, calibration=b"{}")


def test_bad_samples_never_give_nan():
    n = 2000
    rng = np.random.default_rng(0)
    gyro = rng.normal(0.0, 0.5, (n, 3))
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0.0, 0.1, (n, 3))
    mag = np.tile([0.0, 20.0, -40.0], (n, 1))
    t_s = np.arange(n) / 1000.0
    gyro[100] = np.nan
    accel[200] = np.inf
    accel[300] = 0.0
    mag[400, 1] = np.nan
    t_s[500] = t_s[499]
    t_s[600] = np.nan
    result = otolith.track(gyro, accel, mag, t_s=t_s)
    assert np.isfinite(result["quaternions"]).all()
    counts = result["counts"]
    assert counts["skipped_samples"] == 2
    assert counts["gyro_rejected"] >= 1 and counts["accel_rejected"] >= 2 and counts["mag_rejected"] >= 1


def test_recenter_makes_the_current_heading_forward(session):
    tracker = otolith.Tracker({"yaw_correction": False})
    for i in range(3000):
        tracker.update(session["t_s"][i], session["gyro"][i], session["accel"][i])
    tracker.recenter()
    q = np.array(tracker.orientation)
    w, x, y, z = q
    forward = np.array([2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)])
    assert abs(np.arctan2(-forward[0], forward[1])) < 1e-9


def test_per_sample_prediction_position_and_saved_calibration(session):
    tracker = otolith.Tracker({"position": "torso"})
    for i in range(2000):
        mag = session["mag"][i]
        tracker.update(session["t_s"][i], session["gyro"][i], session["accel"][i],
                       None if np.isnan(mag).all() else mag, session["temperature_c"][i])
    now = np.array(tracker.orientation)
    for method in ("none", "constant_rate", "constant_acceleration", "adaptive", None):
        q, long_horizon = tracker.predict(0.02, method)
        assert abs(np.linalg.norm(q) - 1.0) < UNIT_TOLERANCE and not long_horizon
    assert np.allclose(tracker.predict(0.0, "none")[0], now)
    assert tracker.predict(2.0)[1]
    with pytest.raises(otolith.InvalidParameterError, match="horizon_s"):
        tracker.predict(-0.01)
    assert np.isfinite(tracker.position).all()
    assert otolith.Tracker().position is None
    # The learned calibration survives a save and load.
    text = tracker.save_gyro_calibration()
    fresh = otolith.Tracker()
    fresh.load_gyro_calibration(text)
    assert fresh.save_gyro_calibration() == text
    with pytest.raises(otolith.OtolithError):
        fresh.load_gyro_calibration("not a calibration")


def test_python_path_reproduces_the_rust_session_figures():
    """The same figures as crates/otolith/tests/simulated_sessions.rs (Rust path)."""
    from otolith.demo import run_demo

    same_figures_tolerance_deg = 1e-4
    runs = run_demo(seed=1, duration_s=60.0)["runs"]
    measured_in_rust = {"gyro_only": 3.3521, "tilt": 1.7551, "tilt_yaw": 0.6986}
    for name, final in measured_in_rust.items():
        assert abs(runs[name]["final_error_deg"] - final) < same_figures_tolerance_deg, name


def test_diagnostics_false_skips_the_per_sample_arrays_only(session):
    full = otolith.track(session["gyro"], session["accel"], session["mag"], rate_hz=1000.0)
    lean = otolith.track(session["gyro"], session["accel"], session["mag"], rate_hz=1000.0, diagnostics=False)
    assert np.array_equal(full["quaternions"], lean["quaternions"])
    assert np.array_equal(full["angular_velocity_world"], lean["angular_velocity_world"])
    assert lean["counts"] == full["counts"]
    for name in ("sample_skipped", "at_rest", "tilt_error_rad", "mag_reference_count"):
        assert name in full and name not in lean


def test_the_binding_s_name_lists_are_the_names_the_core_accepts(session):
    from otolith import _otolith

    n = 200
    gyro, accel = session["gyro"][:n], session["accel"][:n]
    for name in _otolith.POSITION_METHODS:
        assert otolith.track(gyro, accel, rate_hz=1000.0, position=name)["position"].shape == (n, 3)
    result = otolith.track(gyro, accel, rate_hz=1000.0, predict_s=0.02, predict_methods=_otolith.PREDICTION_METHODS)
    assert set(result["predicted"]) == set(_otolith.PREDICTION_METHODS)
    for name in _otolith.INTEGRATION_METHODS:
        otolith.track(gyro, accel, rate_hz=1000.0, params={"integration": name})
    with pytest.raises(ValueError, match="one of"):
        otolith.track(gyro, accel, rate_hz=1000.0, position="walk")


def test_non_contiguous_inputs_give_the_same_result(session):
    from otolith import _otolith

    columns = {name: np.asfortranarray(session[name]) for name in ("gyro", "accel", "mag")}
    t_s = session["t_s"].repeat(2)[::2]  # a strided view
    assert not columns["gyro"].flags["C_CONTIGUOUS"] and not t_s.flags["C_CONTIGUOUS"]
    strided = _otolith.track(columns["gyro"], columns["accel"], columns["mag"], t_s=t_s, diagnostics=False)
    contiguous = otolith.track(session["gyro"], session["accel"], session["mag"], t_s=session["t_s"],
                               diagnostics=False)
    assert np.array_equal(strided["quaternions"], contiguous["quaternions"])
    assert np.array_equal(strided["t_s"], contiguous["t_s"])
