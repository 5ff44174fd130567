"""The BROAD error metric on hand-made quaternion pairs, and the quaternion helpers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from otolith import metrics as m

EXACT_DEG = 1e-9  # closed-form cases: only rounding error
HELPER_TOLERANCE = 1e-12

Z = [0.0, 0.0, 1.0]
X = [1.0, 0.0, 0.0]


def deg(x):
    return np.radians(x)


def some_reference(n=1, seed=3):
    """Arbitrary tilted reference orientations (world_from_sensor)."""
    return Rotation.random(n, random_state=seed).as_quat(scalar_first=True)


def test_identical_orientations_have_zero_error():
    q = some_reference(50)
    errors = m.broad_errors(q, q)
    assert errors.total_deg == pytest.approx(0.0, abs=1e-6)
    assert errors.heading_deg == pytest.approx(0.0, abs=1e-6)
    assert errors.inclination_deg == pytest.approx(0.0, abs=1e-6)
    assert errors.n_used == 50


def test_pure_yaw_error_is_heading_only():
    ref = some_reference(20)
    est = m.multiply(m.from_axis_angle(Z, deg(10.0)), ref)  # a rotation about world z
    errors = m.broad_errors(est, ref)
    assert errors.heading_deg == pytest.approx(10.0, abs=EXACT_DEG)
    assert errors.total_deg == pytest.approx(10.0, abs=EXACT_DEG)
    assert errors.inclination_deg == pytest.approx(0.0, abs=1e-6)


def test_pure_tilt_error_is_inclination_only():
    ref = some_reference(20)
    est = m.multiply(m.from_axis_angle([1.0, 2.0, 0.0], deg(7.0)), ref)  # about a horizontal world axis
    errors = m.broad_errors(est, ref)
    assert errors.inclination_deg == pytest.approx(7.0, abs=EXACT_DEG)
    assert errors.total_deg == pytest.approx(7.0, abs=EXACT_DEG)
    assert errors.heading_deg == pytest.approx(0.0, abs=1e-6)


def test_yaw_then_tilt_splits_exactly():
    ref = some_reference(1)
    yaw, tilt = 30.0, 20.0
    error = m.multiply(m.from_axis_angle(Z, deg(yaw)), m.from_axis_angle(X, deg(tilt)))
    est = m.multiply(error, ref)
    total, heading, inclination = (np.degrees(a) for a in m.error_angles(est, ref))
    assert heading == pytest.approx(yaw, abs=EXACT_DEG)
    assert inclination == pytest.approx(tilt, abs=EXACT_DEG)
    expected_total = np.degrees(2 * np.arccos(np.cos(deg(yaw) / 2) * np.cos(deg(tilt) / 2)))
    assert total == pytest.approx(expected_total, abs=EXACT_DEG)


def test_sensor_frame_error_is_not_mistaken_for_heading():
    # An error about the *sensor* z axis of a tilted sensor is partly inclination in the world frame.
    ref = m.from_axis_angle(X, deg(90.0))  # sensor z points along world -y
    est = m.multiply(ref, m.from_axis_angle(Z, deg(10.0)))
    total, heading, inclination = (np.degrees(a) for a in m.error_angles(est, ref))
    assert total == pytest.approx(10.0, abs=EXACT_DEG)
    assert inclination == pytest.approx(10.0, abs=EXACT_DEG)
    assert heading == pytest.approx(0.0, abs=1e-6)


def test_sign_of_either_quaternion_does_not_matter():
    ref = some_reference(10)
    est = m.multiply(m.from_axis_angle([0.3, -0.2, 1.0], deg(25.0)), ref)
    base = m.broad_errors(est, ref)
    for e, r in ((-est, ref), (est, -ref), (-est, -ref)):
        flipped = m.broad_errors(e, r)
        assert flipped.total_deg == pytest.approx(base.total_deg, abs=EXACT_DEG)
        assert flipped.heading_deg == pytest.approx(base.heading_deg, abs=EXACT_DEG)
        assert flipped.inclination_deg == pytest.approx(base.inclination_deg, abs=EXACT_DEG)


def test_half_turn_heading_error_is_180_degrees():
    ref = some_reference(1)
    est = m.multiply(m.from_axis_angle(Z, np.pi), ref)  # w_err = 0
    total, heading, inclination = (np.degrees(a) for a in m.error_angles(est, ref))
    assert heading == pytest.approx(180.0, abs=1e-6)
    assert total == pytest.approx(180.0, abs=1e-6)
    assert inclination == pytest.approx(0.0, abs=1e-5)


def test_rmse_over_samples():
    ref = some_reference(2)
    est = np.stack([
        m.multiply(m.from_axis_angle(Z, deg(3.0)), ref[0]),
        m.multiply(m.from_axis_angle(Z, deg(4.0)), ref[1]),
    ])
    assert m.broad_errors(est, ref).heading_deg == pytest.approx(np.sqrt((9 + 16) / 2), abs=EXACT_DEG)


def test_nan_rows_of_reference_are_ignored_and_counted():
    ref = some_reference(6)
    est = m.multiply(m.from_axis_angle(Z, deg(5.0)), ref)
    ref = ref.copy()
    ref[[1, 4]] = np.nan
    est[1] = [0.0, 1.0, 0.0, 0.0]  # garbage where the reference is missing
    errors = m.broad_errors(est, ref)
    assert errors.heading_deg == pytest.approx(5.0, abs=EXACT_DEG)
    assert errors.n_used == 4
    assert errors.n_ref_nan == 2
    assert errors.n_est_nan == 0


def test_nan_rows_of_estimate_are_ignored_but_counted():
    ref = some_reference(5)
    est = m.multiply(m.from_axis_angle(Z, deg(5.0)), ref)
    est[2] = np.nan
    errors = m.broad_errors(est, ref)
    assert errors.heading_deg == pytest.approx(5.0, abs=EXACT_DEG)
    assert errors.n_est_nan == 1
    assert errors.n_used == 4


def test_only_movement_samples_count():
    ref = some_reference(4)
    est = ref.copy()
    est[:2] = m.multiply(m.from_axis_angle(Z, deg(90.0)), ref[:2])  # large errors outside movement
    est[2:] = m.multiply(m.from_axis_angle(X, deg(2.0)), ref[2:])
    movement = np.array([0, 0, 1, 1], dtype=np.uint8)
    errors = m.broad_errors(est, ref, movement)
    assert errors.inclination_deg == pytest.approx(2.0, abs=EXACT_DEG)
    assert errors.heading_deg == pytest.approx(0.0, abs=1e-6)
    assert errors.n_used == 2


def test_no_counted_sample_gives_nan():
    ref = some_reference(3)
    errors = m.broad_errors(ref, ref, np.zeros(3, dtype=bool))
    assert np.isnan(errors.total_deg) and errors.n_used == 0


def test_shape_errors_are_explained():
    with pytest.raises(ValueError, match="q_est and q_ref"):
        m.broad_errors(np.zeros((3, 4)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="movement"):
        m.broad_errors(some_reference(3), some_reference(3), np.ones(2))
    with pytest.raises(ValueError, match="last dimension of 4"):
        m.multiply(np.zeros(3), np.zeros(4))


# --------------------------------------------------------------------------- helpers


def test_multiply_is_the_hamilton_product_w_first():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    assert np.allclose(m.multiply(i, j), k, atol=HELPER_TOLERANCE)  # i j = k (Hamilton)
    assert np.allclose(m.multiply(j, i), -k, atol=HELPER_TOLERANCE)
    # Composition order: rotate by b, then by a.
    a, b = m.from_axis_angle(Z, np.pi / 2), m.from_axis_angle(X, np.pi / 2)
    assert np.allclose(m.rotate_vector(m.multiply(a, b), [0.0, 1.0, 0.0]), [-0.0, 0.0, 1.0], atol=HELPER_TOLERANCE)
    assert m.multiply(a, some_reference(5)).shape == (5, 4)


def test_rotate_vector_follows_the_frame_naming():
    # world_from_sensor for a sensor turned +90° about world z: sensor x points north (world +y).
    world_from_sensor = m.from_axis_angle(Z, np.pi / 2)
    assert np.allclose(m.rotate_vector(world_from_sensor, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=HELPER_TOLERANCE)
    assert m.rotate_vector(some_reference(4), np.ones(3)).shape == (4, 3)


def test_a_row_that_is_not_a_rotation_gives_nan_not_an_error():
    q = np.array([[1.0, 0.0, 0.0, 0.0], [np.nan] * 4, [0.0] * 4])
    assert np.isnan(m.multiply(q, q)[1:]).all() and np.allclose(m.multiply(q, q)[0], [1, 0, 0, 0])
    assert np.isnan(m.rotate_vector(q, [1.0, 0.0, 0.0])[1:]).all()
    total, heading, inclination = m.error_angles(q, q)
    assert total[0] == 0.0 and np.isnan(total[1:]).all() and np.isnan(heading[1:]).all()


def test_conjugate_is_inverse_and_normalise():
    q = m.normalise(np.array([[1.0, 2.0, -3.0, 0.5]]))
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=HELPER_TOLERANCE)
    assert np.allclose(m.multiply(q, m.conjugate(q)), [[1.0, 0.0, 0.0, 0.0]], atol=HELPER_TOLERANCE)
    assert np.isnan(m.normalise(np.zeros(4))).all()
