"""Noise from the data (issue 9): the still start's wait, and the densities it and a moving start learn."""
from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.config import EstimatorConfig
from imu_velocity.noise_adaptation import MovingStartLearner
from imu_velocity.still_start import StillStart
from imu_velocity.types import GRAVITY

RATE_HZ = 200.0


def _samples(seconds: float, accel_std: float, seed: int = 3, moving: bool = False):
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * RATE_HZ)) / RATE_HZ
    accel = np.array([0.0, 0.0, GRAVITY]) + rng.normal(0.0, accel_std, (t.size, 3))
    if moving:
        accel[:, 0] += 1.5 * np.sin(2.0 * np.pi * 0.3 * t)  # pulling away and braking, again and again
    gyro = rng.normal(0.0, 0.002, (t.size, 3))
    return t, accel, gyro


def _wait(config: EstimatorConfig, t, accel, gyro):
    start = StillStart(config)
    for i in range(t.size):
        found = start.add(float(t[i]), accel[i], gyro[i])
        if found is not None:
            return float(t[i]), found
    return None, None


@pytest.mark.parametrize('accel_std', [0.05, 0.3])
def test_a_still_start_measures_the_accelerometer_noise_density(accel_std):
    cfg = EstimatorConfig()
    at, found = _wait(cfg, *_samples(10.0, accel_std))
    assert found is not None and found.still and found.floor is not None
    assert at == pytest.approx(cfg.calibration.duration_s, abs=1.0)
    accel_density, gyro_density = found.densities
    # white noise of std s at fs has density s * sqrt(2 / fs)
    assert accel_density == pytest.approx(max(accel_std * np.sqrt(2.0 / RATE_HZ),
                                              cfg.noise.accel_noise_density), rel=0.1)
    assert gyro_density >= cfg.noise.gyro_noise_density


def test_a_quiet_still_start_keeps_the_configured_noise():
    cfg = EstimatorConfig()
    cfg.noise.accel_noise_density = 0.05
    _, found = _wait(cfg, *_samples(10.0, 0.01))
    assert found.densities[0] == cfg.noise.accel_noise_density


def test_a_start_that_never_stands_times_out_not_still():
    cfg = EstimatorConfig()
    at, found = _wait(cfg, *_samples(cfg.calibration.max_wait_s + 5.0, 0.05, moving=True))
    assert found is not None and not found.still
    assert found.floor is None and found.densities is None
    assert at == pytest.approx(cfg.calibration.max_wait_s, abs=0.05)


def test_a_moving_start_learns_the_density_from_sample_to_sample_steps():
    """The vehicle's own smooth acceleration does not pass into the steps; the white noise does."""
    cfg = EstimatorConfig()
    learner = MovingStartLearner(cfg)
    t, accel, gyro = _samples(10.0, 0.3, moving=True)
    for i in range(t.size):
        learner.add(float(t[i]), accel[i], gyro[i], speed=5.0)
    assert learner.accel_density == pytest.approx(0.3 * np.sqrt(2.0 / RATE_HZ), rel=0.1)
    assert learner.floor is None  # it never stopped
