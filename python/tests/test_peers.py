"""Peer filters: frame and quaternion-order conversions, convergence on synthetic streams.

Each installed peer, given a noise-free synthetic stream, must come out in the
true ``world_from_sensor`` orientation (ENU, w first). A static sensor in
several known orientations (upside down, every heading) pins down the earth
frame of each peer: a wrong frame conversion shows up as a 90° or 180° error.
"""

from __future__ import annotations

import numpy as np
import pytest

from _synthetic_imu import stream
from otolith import peers
from otolith.metrics import error_angles, from_axis_angle, multiply

STATIC_TOLERANCE_DEG = 1.0  # static, noise-free: every peer should be essentially exact
TURNING_TOLERANCE_DEG = 3.0  # while turning at 45°/s, after convergence
VQF_BATCH_VS_ONLINE_TOLERANCE = 1e-9
TINY_GYRO_NOISE = 1e-4  # rad/s; ahrs's Madgwick/Mahony skip the update when the gyro is exactly zero

RATE_HZ = 100.0
BROAD_RATE_HZ = 285.714

# world_from_sensor orientations: level at four headings, tilted, upside down.
ORIENTATIONS = {
    "level_north": from_axis_angle([0, 0, 1], 0.0),
    "level_heading_90": from_axis_angle([0, 0, 1], np.pi / 2),
    "level_heading_180": from_axis_angle([0, 0, 1], np.pi),
    "level_heading_minus_60": from_axis_angle([0, 0, 1], -np.pi / 3),
    "tilted": multiply(from_axis_angle([0, 0, 1], 0.7), from_axis_angle([1, 1, 0], 0.5)),
    "upside_down": from_axis_angle([1, 0, 0], np.pi),
}


def installed(key):
    if peers.status()[key] != "installed":
        pytest.skip(f"peer {key} not installed (needs the Python package '{peers.PEERS[key].module}')")


def degrees(q_est, q_true):
    return [float(np.degrees(np.max(a))) for a in error_angles(q_est, q_true)]


@pytest.mark.parametrize("key", list(peers.PEERS))
@pytest.mark.parametrize("orientation", list(ORIENTATIONS))
def test_static_sensor_gives_its_orientation(key, orientation):
    installed(key)
    data = stream(ORIENTATIONS[orientation], RATE_HZ, still_s=8.0, gyro_noise_rad_s=TINY_GYRO_NOISE)
    quat = peers.run_peer(key, data.gyro, data.accel, data.mag, RATE_HZ)
    assert quat.shape == (data.n, 4)
    assert np.allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-6)
    total, heading, inclination = degrees(quat[-50:], data.truth[-50:])
    assert inclination < STATIC_TOLERANCE_DEG, f"{key}: inclination {inclination:.2f}°"
    if peers.PEERS[key].uses_mag:
        assert total < STATIC_TOLERANCE_DEG, f"{key}: total {total:.2f}° (heading {heading:.2f}°)"


@pytest.mark.parametrize("key", list(peers.PEERS))
def test_turning_sensor_is_tracked(key):
    installed(key)
    q0 = ORIENTATIONS["tilted"]
    # at BROAD's rate rather than 100 Hz, so that a peer ignoring the sample period would fail
    data = stream(q0, BROAD_RATE_HZ, still_s=6.0, turn_s=10.0, axis_sensor=[0.3, -0.5, 1.0],
                  rate_rad_s=np.radians(45.0), gyro_noise_rad_s=TINY_GYRO_NOISE)
    quat = peers.run_peer(key, data.gyro, data.accel, data.mag, BROAD_RATE_HZ)
    late = slice(data.n // 2, None)  # after convergence, while turning
    total, heading, inclination = degrees(quat[late], data.truth[late])
    assert inclination < TURNING_TOLERANCE_DEG, f"{key}: inclination {inclination:.2f}°"
    if peers.PEERS[key].uses_mag:
        assert total < TURNING_TOLERANCE_DEG, f"{key}: total {total:.2f}°"


@pytest.mark.parametrize("key", [k for k, p in peers.PEERS.items() if p.uses_mag])
def test_sparse_magnetometer_rows(key):
    installed(key)
    # longer than the static test: with a reading on 1 sample in 4, Fusion's heading converges more slowly
    data = stream(ORIENTATIONS["level_heading_90"], RATE_HZ, still_s=15.0, gyro_noise_rad_s=TINY_GYRO_NOISE)
    mag = data.mag.copy()
    mag[np.arange(data.n) % 4 != 0] = np.nan  # a reading on every 4th sample only
    quat = peers.run_peer(key, data.gyro, data.accel, mag, RATE_HZ)
    assert np.isfinite(quat).all()
    total, _, _ = degrees(quat[-50:], data.truth[-50:])
    assert total < STATIC_TOLERANCE_DEG


def test_vqf_batch_is_the_online_filter():
    installed("vqf_9d")
    import vqf

    data = stream(ORIENTATIONS["tilted"], RATE_HZ, still_s=2.0, turn_s=3.0, axis_sensor=[1, 0, 0],
                  rate_rad_s=1.0, gyro_noise_rad_s=TINY_GYRO_NOISE)
    batch = peers.vqf_9d(data.gyro, data.accel, data.mag, RATE_HZ)
    online = vqf.VQF(1.0 / RATE_HZ)
    loop = np.empty_like(batch)
    for i in range(data.n):
        online.update(data.gyro[i], data.accel[i], data.mag[i])
        loop[i] = online.getQuat9D()
    assert np.max(np.abs(batch - loop)) < VQF_BATCH_VS_ONLINE_TOLERANCE


def test_nine_d_peers_need_a_magnetometer():
    installed("vqf_9d")
    data = stream(ORIENTATIONS["level_north"], RATE_HZ, still_s=0.1)
    with pytest.raises(ValueError, match="needs magnetometer"):
        peers.vqf_9d(data.gyro, data.accel, None, RATE_HZ)
    assert peers.run_peer("vqf_6d", data.gyro, data.accel, data.mag, RATE_HZ).shape == (data.n, 4)


def test_input_shapes_are_checked():
    with pytest.raises(ValueError, match="accel must be"):
        peers.vqf_6d(np.zeros((5, 3)), np.zeros((4, 3)), None, RATE_HZ)
    with pytest.raises(ValueError, match="rate_hz"):
        peers.vqf_6d(np.zeros((5, 3)), np.zeros((5, 3)), None, 0.0)


def test_missing_package_is_reported_not_dropped(monkeypatch):
    fake = peers.Peer("fake_9d", "otolith_no_such_package_xyz", True, peers.vqf_9d, "not installable")
    monkeypatch.setitem(peers.PEERS, "fake_9d", fake)
    assert peers.status()["fake_9d"] == "not installed"
    assert "fake_9d" not in peers.available()
    with pytest.raises(peers.PeerNotInstalled, match="otolith_no_such_package_xyz"):
        peers.run_peer("fake_9d", np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), RATE_HZ)
    with pytest.raises(KeyError, match="unknown peer"):
        peers.run_peer("nope", np.zeros((2, 3)), np.zeros((2, 3)), None, RATE_HZ)


@pytest.mark.parametrize("orientation", list(ORIENTATIONS))
def test_initial_orientation_from_one_sample(orientation):
    data = stream(ORIENTATIONS[orientation], RATE_HZ, still_s=0.01)
    total, _, _ = degrees(peers.initial_orientation_enu(data.accel[0], data.mag[0]), data.truth[0])
    assert total < 1e-6


def test_enu_from_nwu_constant():
    # north is +x in NWU and +y in ENU; west is +y in NWU and -x in ENU
    from otolith.metrics import rotate_vector

    assert np.allclose(rotate_vector(peers.ENU_FROM_NWU, [1, 0, 0]), [0, 1, 0], atol=1e-12)
    assert np.allclose(rotate_vector(peers.ENU_FROM_NWU, [0, 1, 0]), [-1, 0, 0], atol=1e-12)
