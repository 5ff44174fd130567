"""Noise-free synthetic IMU streams with a known orientation, for the tests.

The truth is ``world_from_sensor`` (w first, world = ENU). The body turns at a
constant rate about a fixed sensor-frame axis after an optional still phase, so
``q(t) = q0 ⊗ exp(ω (t - t_still) / 2)`` exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from otolith.metrics import conjugate, from_axis_angle, multiply, rotate_vector

GRAVITY_WORLD = np.array([0.0, 0.0, 9.81])  # specific force at rest points up (m/s²)
# Roughly Berlin: 18 µT north, 45 µT down (dip about 68°).
MAG_WORLD = np.array([0.0, 18.0, -45.0])


@dataclass
class Stream:
    rate_hz: float
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    truth: np.ndarray  # (N, 4) world_from_sensor, w first

    @property
    def n(self) -> int:
        return self.gyro.shape[0]


def stream(q0, rate_hz=100.0, still_s=5.0, turn_s=0.0, axis_sensor=(0.0, 0.0, 1.0), rate_rad_s=0.0,
           gyro_noise_rad_s=0.0, seed=0) -> Stream:
    n_still = int(round(still_s * rate_hz))
    n_turn = int(round(turn_s * rate_hz))
    n = n_still + n_turn
    t = np.arange(n) / rate_hz
    turning_time = np.clip(t - (n_still - 1) / rate_hz, 0.0, None) if n_turn else np.zeros(n)
    axis = np.asarray(axis_sensor, dtype=float)
    axis = axis / np.linalg.norm(axis)
    truth = multiply(np.asarray(q0, dtype=float), from_axis_angle(axis, rate_rad_s * turning_time))
    gyro = np.zeros((n, 3))
    gyro[turning_time > 0.0] = axis * rate_rad_s
    if gyro_noise_rad_s:
        gyro = gyro + np.random.default_rng(seed).normal(0.0, gyro_noise_rad_s, gyro.shape)
    sensor_from_world = conjugate(truth)
    accel = rotate_vector(sensor_from_world, np.broadcast_to(GRAVITY_WORLD, (n, 3)))
    mag = rotate_vector(sensor_from_world, np.broadcast_to(MAG_WORLD, (n, 3)))
    return Stream(rate_hz, gyro, accel, mag, truth)
