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


def _learnt_after(learner: MovingStartLearner, t, accel, gyro, speed: float, faulty: bool = False) -> float | None:
    """The time into the stretch at which ``learner`` took its floor (None: it did not)."""
    for i in range(t.size):
        learner.add(float(t[i]), accel[i], gyro[i], speed, faulty)
        if learner.floor is not None:
            return float(t[i] - t[0])
    return None


@pytest.mark.parametrize('quietest, learnt_by', [(0.4, 'calibration'), (0.26, 'standstill'), (0.2, None),
                                                 (np.nan, 'calibration')])
def test_a_moving_start_learns_its_floor_where_it_stands_quieter_than_it_drove(quietest, learnt_by):
    """A stretch standing as loosely as a still start may, no quieter than the quietest tenth of the driving
    before it (a cruise the filter's drifted speed allows for a stop), is no floor until it has stood for
    ``health.standstill_s``, and then only within the detector's own margin of that driving
    (:data:`~imu_velocity.standstill.SPREAD_FACTOR`: on a board whose white noise drowns the road, the quietest
    tenth of a drive's seconds reads below the noise itself); a steady cruise of 15 s on wid_trial04, shaking 1.6
    times its quietest driving, is none. With too little driving to tell (NaN), the calibration time is enough."""
    cfg = EstimatorConfig()
    asked = []
    learner = MovingStartLearner(cfg, lambda start: asked.append(start) or quietest)
    t, accel, gyro = _samples(cfg.health.standstill_s + 2.0, 0.3)
    at = _learnt_after(learner, t, accel, gyro, speed=0.2)
    if learnt_by is None:
        assert at is None
    else:
        wanted = cfg.calibration.duration_s if learnt_by == 'calibration' else cfg.health.standstill_s
        assert at == pytest.approx(wanted, abs=0.5)
    assert len(set(asked)) == 1  # the driving is weighed once per stretch


@pytest.mark.parametrize('quietest, learnt_by', [(0.4, 'standstill'), (0.8, 'calibration')])
def test_a_faulty_filter_s_speed_does_not_keep_it_from_learning_its_floor(quietest, learnt_by):
    """A faulty filter does not know its speed: its 15 m/s does not keep the learner from the stop it stands at
    (without a floor, a noisy board shows no stop to the tests that would end the fault). Its speed is no
    evidence of standing either: the stretch must shake less than half the quietest driving (a car braking slowly
    to a stop shakes less than it drove, and its deceleration is no tilt to start again from), or stand for
    ``health.standstill_s``."""
    cfg = EstimatorConfig()
    t, accel, gyro = _samples(cfg.health.standstill_s + 2.0, 0.3)
    assert _learnt_after(MovingStartLearner(cfg, lambda start: quietest), t, accel, gyro, speed=15.0) is None
    at = _learnt_after(MovingStartLearner(cfg, lambda start: quietest), t, accel, gyro, speed=15.0, faulty=True)
    wanted = cfg.calibration.duration_s if learnt_by == 'calibration' else cfg.health.standstill_s
    assert at == pytest.approx(wanted, abs=0.5)
