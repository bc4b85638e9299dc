"""The measurement models' Jacobians match what a perturbed state predicts (error-state conventions:
v + dv, R exp(dtheta), exp(dmount) mount, lever + dlever)."""
from __future__ import annotations

import numpy as np

from imu_velocity.config import NhcConfig
from imu_velocity.error_state import BG, L, M, N_ERR, TH, V
from imu_velocity.measurements import forward_speed, non_holonomic, zero_rate, zero_velocity
from imu_velocity.rotation import exp_so3

RNG = np.random.default_rng(11)
R = exp_so3(np.array([0.03, -0.05, 1.2]))
MOUNT = exp_so3(np.array([0.01, 0.02, -0.04]))
VELOCITY = np.array([8.0, 3.0, 0.2])
LEVER, YAW_RATE = 0.8, 0.15


def _perturbed(dx: np.ndarray):
    return R @ exp_so3(dx[TH]), VELOCITY + dx[V], exp_so3(dx[M]) @ MOUNT, LEVER + float(dx[L])


def _numeric_jacobian(predict, size: int) -> np.ndarray:
    eps = 1e-7
    h = np.zeros((size, N_ERR))
    for k in range(N_ERR):
        dx = np.zeros(N_ERR)
        dx[k] = eps
        plus = predict(*_perturbed(dx))
        dx[k] = -eps
        h[:, k] = (plus - predict(*_perturbed(dx))) / (2 * eps)
    return h


def test_non_holonomic_jacobian_with_the_level_prior():
    c = NhcConfig(level_tilt_sigma_deg=2.0)

    def predict(r, v, mount, lever):
        body = (mount @ r.T @ v)[1:3] - np.array([YAW_RATE * lever, 0.0])
        return np.concatenate([body, (r @ mount.T[:, 2])[0:2]])

    mean = (MOUNT @ R.T @ VELOCITY)[1:3]
    innovation, h, cov = non_holonomic(R, VELOCITY, MOUNT, LEVER, mean, YAW_RATE, c)
    np.testing.assert_allclose(innovation, -predict(R, VELOCITY, MOUNT, LEVER), atol=1e-12)
    # the model leaves out the level prior's dependence on the mount (a small angle times a small angle)
    numeric = _numeric_jacobian(predict, 4)
    numeric[2:4, M] = 0.0
    np.testing.assert_allclose(h, numeric, atol=1e-6)
    assert cov.shape == (4, 4) and np.all(np.diag(cov) > 0)


def test_forward_speed_jacobian():
    def predict(r, v, mount, lever):
        return np.array([(mount @ r.T @ v)[0]])

    innovation, h, cov = forward_speed(R, VELOCITY, MOUNT, 9.0, 0.3)
    np.testing.assert_allclose(innovation, 9.0 - predict(R, VELOCITY, MOUNT, LEVER), atol=1e-12)
    np.testing.assert_allclose(h, _numeric_jacobian(predict, 1), atol=1e-6)
    assert cov[0, 0] == 0.3**2


def test_standing_observes_velocity_and_gyro_bias_only():
    innovation, h, cov = zero_velocity(VELOCITY, 0.02)
    np.testing.assert_array_equal(innovation, -VELOCITY)
    assert np.array_equal(np.flatnonzero(h.any(axis=0)), np.arange(N_ERR)[V])
    gyro, bias = RNG.normal(0, 0.01, 3), RNG.normal(0, 0.01, 3)
    innovation, h, cov = zero_rate(gyro, bias, np.full(3, 1e-6))
    np.testing.assert_allclose(innovation, gyro - bias)
    assert np.array_equal(np.flatnonzero(h.any(axis=0)), np.arange(N_ERR)[BG])
