from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.analysis import score_path
from imu_velocity.config import ClockConfig, EstimatorConfig
from imu_velocity.deadreckoning import planar_strapdown_smoothed
from imu_velocity.sample_clock import SampleClock, sample_times, typical_step
from imu_velocity.sensor_model import logger_times
from imu_velocity.simulator import simulate
from imu_velocity.strapdown import StrapdownEstimator


def test_a_fifo_read_late_and_in_bursts_gets_its_sensor_clock_back():
    """The thesis logger: millisecond stamps as the loop reads the FIFO, bursts after card-write stalls.
    The clock's steps are the sensor's to a fraction of a millisecond, and no time is lost."""
    instants, stamps = logger_times(120.0, 100.0, np.random.default_rng(3))
    clock = SampleClock(ClockConfig())
    times = np.array([clock.add(float(s)) for s in stamps])
    stamp_error = np.diff(stamps) - np.diff(instants)
    clock_error = np.diff(times) - np.diff(instants)
    assert np.abs(stamp_error).max() > 0.02  # a stall's burst: steps of a millisecond for ten
    assert np.std(clock_error) < 0.1 * np.std(stamp_error)
    assert clock.period == pytest.approx(instants[1] - instants[0], rel=1e-3)
    drift = (times - times[0]) - (instants - instants[0])
    assert np.abs(drift).max() < 0.01  # never more than a period off the sensor's own clock
    assert np.array_equal(times, sample_times(stamps, ClockConfig()))


def test_lost_samples_move_the_clock_on_and_keep_their_time():
    instants = np.arange(3000) * 0.01
    kept = np.ones(instants.size, dtype=bool)
    kept[[500, 1200, 1201, 1202, 2500]] = False
    stamps = instants[kept] + np.random.default_rng(1).uniform(0.0, 0.002, int(kept.sum()))
    times = sample_times(stamps, ClockConfig())
    drift = times - instants[kept]
    settled = np.median(drift[100:400])
    t = instants[kept]
    after_the_losses = ((t > t[1198] + 0.5) & (t < instants[2500])) | (t > instants[2500] + 0.5)
    assert np.abs(drift[after_the_losses] - settled).max() < 0.004  # a period is 0.01
    just_after = (t > instants[2500]) & (t < instants[2500] + 0.1)
    assert np.all(np.abs(drift[just_after] - settled) < 0.012)


def test_steady_stamps_pass_and_a_long_gap_starts_the_clock_again():
    stamps = np.concatenate([np.arange(500) / 120.0, 10.0 + np.arange(500) / 120.0])
    times = sample_times(stamps, ClockConfig(), max_step_s=0.2)
    assert np.abs(times - stamps).max() < 1e-6
    assert np.array_equal(sample_times(stamps, ClockConfig(enabled=False)), stamps)


def test_a_stamp_that_does_not_move_on_is_rejected_by_the_filter_as_before():
    config = EstimatorConfig()
    clock, estimator = SampleClock(config.clock), StrapdownEstimator(config)
    g = np.array([0.0, 0.0, 9.81])
    for stamp in list(np.arange(100) * 0.01) + [0.5, 0.99, float('nan')]:
        estimator.update(clock.add(stamp), g, np.zeros(3))
    assert estimator.counters.nonpositive_dt == 2 and estimator.counters.bad_values == 1
    assert clock.add(1.0) > 0.99 - 1e-9


def test_the_period_of_millisecond_stamps_is_their_mean_step_without_gaps_and_bursts():
    steps = np.array([8.0, 9.0, 8.0] * 20 + [40.0, 1.0, 1.0, 1.0]) / 1000.0
    assert typical_step(steps) == pytest.approx(25.0 / 3.0 / 1000.0)


def test_stamps_that_follow_no_clock_pass_as_they_are():
    """A sensor sampling irregularly (steps anywhere from 5 to 45 ms): no clock fits, the stamps stand."""
    stamps = np.cumsum(np.random.default_rng(4).uniform(0.005, 0.045, 4000))
    clock = SampleClock(ClockConfig())
    times = np.array([clock.add(float(s)) for s in stamps])
    assert not clock.follows_a_clock
    assert np.mean(times[1000:] == stamps[1000:]) > 0.99
    assert np.all(np.diff(times) > 0)


def test_a_slow_drive_on_the_thesis_logger_s_stamps_keeps_its_distance():
    """Simulated case 13 (slow, straight, dirt) of seed 17: the road shakes the gyro by degrees a second,
    and the logger's steps are milliseconds off; integrated over the stamps the smoothed distance was
    11.7 % short, over the sensor's clock it is within 6 %."""
    imu, truth = simulate(13, rate_hz=100.0, seed=17)
    config = EstimatorConfig()
    config.noise.accel_range, config.noise.gyro_range = imu.accel_range, imu.gyro_range
    path, _ = planar_strapdown_smoothed(imu, config)
    assert abs(score_path(path, truth, 10.0)[0].distance_error_pct) <= 6.0
