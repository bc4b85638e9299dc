from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.errors import IntegrationInputError
from imu_velocity.kalman import AxisKalman, ThesisKalmanConfig, filter_axes, thesis_sigma


def reference_filter(t, z, density=400e-6 * 9.81):
    """The listing, written out in numpy (no filterpy), per-sample dt, first sample update-only."""
    x = np.zeros(3)
    P = np.eye(3)
    H = np.array([[1.0, 0.0, 0.0]])
    out = []
    for i in range(len(t)):
        if i:
            dt = t[i] - t[i - 1]
            s = density * np.sqrt(dt)
            w = np.array([s, s * dt, s * dt * dt / 2])
            A = np.array([[1, 0, 0], [dt, 1, 0], [dt * dt / 2, dt, 1]])
            x = A @ x
            P = A @ P @ A.T + np.outer(w, w) * dt
            R = s * s
        else:
            R = thesis_sigma(1e-2, density) ** 2
        K = P @ H.T / (H @ P @ H.T + R)
        x = x + (K * (z[i] - H @ x)).ravel()
        IKH = np.eye(3) - K @ H
        P = IKH @ P @ IKH.T + K @ K.T * R
        out.append(x.copy())
    return np.array(out)


def test_constant_acceleration_gives_closed_form():
    t = np.arange(0.0, 20.0, 0.01)
    states = filter_axes(t, np.full_like(t, 1.5))[:, 0, :]
    np.testing.assert_allclose(states[:, 0], 1.5, atol=1e-6)
    np.testing.assert_allclose(states[:, 1], 1.5 * t, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(states[:, 2], 0.75 * t**2, rtol=1e-5, atol=1e-5)


def test_sine_acceleration_velocity():
    t = np.arange(0.0, 10.0, 0.005)
    a = np.sin(t)
    v = filter_axes(t, a)[:, 0, 1]
    np.testing.assert_allclose(v, 1 - np.cos(t), atol=5e-3)


def test_matches_reference_with_jittered_timestamps():
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.008, 0.012, 500))
    z = rng.normal(0.0, 0.3, 500)
    np.testing.assert_allclose(filter_axes(t, z)[:, 0, :], reference_filter(t, z), rtol=1e-9, atol=1e-12)


def test_covariance_stays_symmetric_positive_definite():
    kf = AxisKalman()
    kf.step(0.0, None)
    for _ in range(1000):
        kf.step(0.1, 0.01)
    assert np.allclose(kf.P, kf.P.T)
    assert np.all(np.linalg.eigvalsh(kf.P) > 0)
    assert kf.Q.shape == (3, 3) and kf.R.shape == (1, 1)


def test_thesis_mode_is_random_but_seeded():
    t = np.arange(0, 5, 0.01)
    a = np.zeros_like(t)
    base = filter_axes(t, a)
    one = filter_axes(t, a, ThesisKalmanConfig(thesis_noise=True, seed=1))
    again = filter_axes(t, a, ThesisKalmanConfig(thesis_noise=True, seed=1))
    other = filter_axes(t, a, ThesisKalmanConfig(thesis_noise=True, seed=2))
    assert np.all(base == 0.0)
    np.testing.assert_array_equal(one, again)
    assert not np.allclose(one, other)


def test_nonpositive_dt_is_refused():
    kf = AxisKalman()
    with pytest.raises(IntegrationInputError):
        kf.step(0.0, 0.0)


@pytest.mark.parametrize('thesis_noise', [False, True])
def test_compiled_loop_is_the_filterpy_filter(thesis_noise):
    """The compiled loop (what every command runs) against filterpy, one step at a time, on a
    simulated drive with the logger's jittered stamps and a gap: the same numbers to 1e-9."""
    from imu_velocity.kalman import filter_axes_reference
    from imu_velocity.kernels import thesis_kalman_axes
    from imu_velocity.simulator import simulate

    imu, _ = simulate(4)
    t = imu.t.copy()
    t[3000:] += 0.8  # a gap past max_dt
    cfg = ThesisKalmanConfig(thesis_noise=thesis_noise, seed=3)
    fast = filter_axes(t, imu.accel[:, :2], cfg)
    reference = filter_axes_reference(t, imu.accel[:, :2], cfg)
    assert np.max(np.abs(fast - reference)) <= 1e-9 * max(1.0, np.max(np.abs(reference)))
    dt = np.concatenate([[0.0], np.diff(t)])
    z = np.ascontiguousarray(imu.accel[:500, :2])

    def args():
        return (dt[:500], z, np.zeros((0, 0, 4)), cfg.accel_noise_density, thesis_sigma(1e-2), cfg.max_dt,
                np.zeros((2, 3)), np.repeat(np.eye(3)[None], 2, axis=0), True)

    np.testing.assert_allclose(thesis_kalman_axes(*args()), thesis_kalman_axes.py_func(*args()), atol=1e-12)


@pytest.mark.parametrize('thesis_noise', [False, True])
def test_blocks_of_samples_give_the_numbers_of_one_call(thesis_noise):
    """compare runs the thesis filter a block at a time (flat memory on long drives): the state, covariance
    and noise draws carried across blocks give every block size the numbers of one call, to the bit."""
    from imu_velocity.kalman import RunningThesisKalman
    from imu_velocity.simulator import simulate

    imu, _ = simulate(4)
    cfg = ThesisKalmanConfig(thesis_noise=thesis_noise, seed=3)
    whole = filter_axes(imu.t, imu.accel[:, :2], cfg)
    for size in (1, 7, 1000):
        running = RunningThesisKalman(cfg)
        parts = [running.feed(imu.t[a:a + size], imu.accel[a:a + size, :2]) for a in range(0, imu.t.size, size)]
        assert np.array_equal(np.concatenate(parts), whole)
