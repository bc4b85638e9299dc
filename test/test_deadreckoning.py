from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.config import CompareConfig, EstimatorConfig
from imu_velocity.deadreckoning import (BASELINE_METHODS, planar_by_integral, planar_kalman_thesis,
                                        planar_strapdown_smoothed)
from imu_velocity.kalman import ThesisKalmanConfig
from imu_velocity.simulator import simulate
from imu_velocity.types import GRAVITY, ImuSeries


def turn(rate_hz=100.0, speed=5.0, yaw_rate=0.25, seconds=30.0):
    """Constant speed on a constant-rate turn: centripetal accel along body +y, gyro z constant."""
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    accel = np.stack([np.zeros_like(t), np.full_like(t, speed * yaw_rate), np.full_like(t, GRAVITY)], 1)
    gyro = np.stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, yaw_rate)], 1)
    return t, accel, gyro


@pytest.mark.parametrize('method', ['trapezoidal', 'triangles', 'triangles_pchip'])
def test_constant_rate_turn_is_a_circle_of_known_radius(method):
    speed, yaw_rate = 5.0, 0.25
    t, accel, gyro = turn(speed=speed, yaw_rate=yaw_rate)
    path = planar_by_integral(method, t, accel, gyro, BASELINE_METHODS[method](CompareConfig()), speed)
    radius = speed / yaw_rate
    centre = np.array([0.0, radius])
    r = np.hypot(*(path.xy - centre).T)
    tol = 0.02 if method == 'triangles' else 0.005  # the half-sample lead of the thesis method
    np.testing.assert_allclose(r, radius, rtol=tol)
    np.testing.assert_allclose(path.speed, speed, rtol=tol)
    assert path.distance == pytest.approx(speed * t[-1], rel=tol)


def test_kalman_thesis_turn():
    speed, yaw_rate = 5.0, 0.25
    t, accel, gyro = turn(speed=speed, yaw_rate=yaw_rate)
    path = planar_kalman_thesis(t, accel, gyro, ThesisKalmanConfig(), speed)
    r = np.hypot(path.xy[:, 0], path.xy[:, 1] - speed / yaw_rate)
    np.testing.assert_allclose(r[100:], speed / yaw_rate, rtol=0.01)


def test_straight_constant_acceleration():
    t = np.arange(0.0, 10.0, 0.01)
    accel = np.stack([np.full_like(t, 1.0), np.zeros_like(t), np.full_like(t, GRAVITY)], 1)
    gyro = np.zeros((t.size, 3))
    path = planar_by_integral('trapezoidal', t, accel, gyro, BASELINE_METHODS['trapezoidal'](CompareConfig()))
    np.testing.assert_allclose(path.velocity[:, 0], t, atol=1e-9)
    np.testing.assert_allclose(path.xy[:, 0], t**2 / 2, atol=1e-3)
    np.testing.assert_allclose(path.xy[:, 1], 0.0)


def test_smoother_on_a_recording_shorter_than_its_still_start():
    imu, _ = simulate(2)
    for n in (1, 2, 50):
        short = ImuSeries(imu.t[:n], imu.accel[:n], imu.gyro[:n])
        path, _ = planar_strapdown_smoothed(short, EstimatorConfig())
        assert path.t.size == n and path.distance == 0.0
