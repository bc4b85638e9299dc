"""The filter's health monitor (issue 9): a runaway is said, bounded, and undone at the next standstill."""

from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.config import EstimatorConfig, HealthConfig
from imu_velocity.estimate import Estimate
from imu_velocity.health import FilterHealth, covariance_ok
from imu_velocity.filter_layout import pack_config
from imu_velocity.recovery import APPROACH_S, clearly_quieter
from imu_velocity.standstill_kernels import STRETCH, moments_add
from imu_velocity.simulator import simulate
from imu_velocity.strapdown import StrapdownEstimator
from imu_velocity.types import GRAVITY, ImuSeries


def standing(seconds: float, rate: float = 100.0, t0: float = 0.0, seed: int = 1):
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    t = t0 + np.arange(n) / rate
    accel = np.array([0.0, 0.0, GRAVITY]) + rng.normal(0.0, 0.05, (n, 3))
    gyro = rng.normal(0.0, 0.002, (n, 3))
    return t, accel, gyro


def test_each_bound_names_itself():
    health = FilterHealth(HealthConfig(max_speed=50.0))
    assert health.check(10.0, 0.0, 0.0, True) is None
    assert 'speed 60.0' in health.check(60.0, 0.0, 0.0, True)
    assert health.fault is not None and 'speed' in health.fault
    health.reset()
    assert 'mount' in health.check(1.0, np.radians(30.0), 0.0, True)
    health.reset()
    assert 'gyro bias' in health.check(1.0, 0.0, np.radians(5.0), True)
    health.reset()
    assert health.check(2.0, 0.0, 0.0, True, backing_speed=2.0) is None
    assert 'backing up at 8.0' in health.check(8.0, 0.0, 0.0, True, backing_speed=8.0)
    health.reset()
    assert 'covariance' in health.check(1.0, 0.0, 0.0, False)
    assert not covariance_ok(np.array([[np.nan]])) and covariance_ok(np.eye(2))


def test_inconsistent_innovations_are_a_fault():
    health = FilterHealth(HealthConfig(nis_window=20, max_mean_nis=5.0))
    for _ in range(20):
        health.innovation(2.0, 2)
    assert health.check(1.0, 0.0, 0.0, True) is None
    for _ in range(20):
        health.innovation(400.0, 2)
    assert 'innovations' in health.check(1.0, 0.0, 0.0, True)


def mid_curve(imu: ImuSeries) -> int:
    """The sample in the middle of case 4's curve: noiseless samples of a steady straight cruise could
    pass for standing, a turn cannot."""
    return int(np.argmax(np.abs(imu.gyro[:, 2])))


def test_a_runaway_is_bounded_said_and_undone_at_the_next_standstill():
    """Without health.cautious_reinit the live filter re-initialises at the first standstill the samples show."""
    est, k, imu, e = runaway(smoother_pass=False)
    est.config.health.cautious_reinit = False
    assert e.fault is not None and 'speed' in e.fault
    assert np.linalg.norm(e.velocity_world) <= est.config.health.max_speed + 1e-9
    assert e.twist_covariance[0, 0] >= 1.0  # the odometry no longer claims to know its speed
    t2, accel2, gyro2 = standing(5.0, t0=imu.t[k] + 0.01)
    for i in range(t2.size):
        e = est.update(t2[i], accel2[i], gyro2[i])
    assert est.counters.faults == 1 and est.counters.reinitialisations == 1
    assert e.fault is None
    assert np.linalg.norm(e.velocity_world) < 0.05


@pytest.mark.parametrize('smoother_pass', [False, True])
def test_a_cautious_filter_waits_for_a_standstill_that_settles_it(smoother_pass):
    """Live (health.cautious_reinit) and in the smoother's passes (smoothing.cautious_reinit), the runaway
    above is not re-initialised at a 5 s standstill no quieter than its (ideal, vibration-free) driving: a
    noisy sensor shows slow driving as standing that long. It is at health.standstill_s."""
    est, k, imu, _ = runaway(smoother_pass)
    t2, accel2, gyro2 = standing(est.config.health.standstill_s + 3.0, t0=imu.t[k] + 0.01)
    short = int(np.searchsorted(t2, t2[0] + 5.0))
    for i in range(short):
        est.update(t2[i], accel2[i], gyro2[i])
    assert est.counters.faults == 1 and est.counters.reinitialisations == 0
    for i in range(short, t2.size):
        e = est.update(t2[i], accel2[i], gyro2[i])
    assert est.counters.reinitialisations == 1 and e.fault is None
    assert np.linalg.norm(e.velocity_world) < 0.05


@pytest.mark.parametrize('smoother_pass', [False, True])
def test_cautious_reinit_is_read_as_the_filter_runs(smoother_pass):
    """A node's new cautious_reinit (health's live, smoothing's in a smoother pass) reaches a filter already
    running: turned off after the fault, the runaway is re-initialised at the 5 s standstill."""
    est, k, imu, _ = runaway(smoother_pass)
    section = est.config.smoothing if smoother_pass else est.config.health
    section.cautious_reinit = False
    t2, accel2, gyro2 = standing(5.0, t0=imu.t[k] + 0.01)
    for i in range(t2.size):
        est.update(t2[i], accel2[i], gyro2[i])
    assert est.counters.faults == 1 and est.counters.reinitialisations == 1


def runaway(smoother_pass: bool) -> tuple[StrapdownEstimator, int, ImuSeries, Estimate]:
    """A healthy filter in the middle of case 4's curve made to run away: the filter, the sample it faulted
    at, the series, and that sample's estimate."""
    imu, _ = simulate(4, ideal=True)
    est = StrapdownEstimator(smoother_pass=smoother_pass)
    k = mid_curve(imu)
    for i in range(k):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    assert est.started_still and est.health.fault is None
    est.v = est.v * 40.0  # what a diverged filter does, sure of itself
    est.P[3:6, 3:6] = np.eye(3) * 1e-4
    e = est.update(imu.t[k], imu.accel[k], imu.gyro[k])
    assert est.counters.faults == 1
    return est, k, imu, e


@pytest.mark.parametrize('time_reversed', [False, True])
def test_a_filter_backing_up_faster_than_a_car_can_is_held_and_said(time_reversed):
    """A car reverses slowly if at all (``health.max_reverse_speed``); in a time-reversed pass (the
    smoother's) driving forwards is what looks like reversing."""
    imu, _ = simulate(4, ideal=True)
    if time_reversed:  # the drive as the smoother's backward pass sees it
        imu = ImuSeries(imu.t[0] + (imu.t[-1] - imu.t[::-1]), imu.accel[::-1], -imu.gyro[::-1])
    est = StrapdownEstimator(time_reversed=time_reversed)
    k = mid_curve(imu)
    for i in range(k):
        est.update(imu.t[i], imu.accel[i], imu.gyro[i])
    assert est.health.fault is None and est.backing_speed < est.config.health.max_reverse_speed
    forward = est.R @ est.vehicle_from_sensor.T @ np.array([1.0, 0.0, 0.0])
    est.v = -est.driving_sign * 12.0 * forward + est.R @ est.vehicle_from_sensor.T @ np.array([0.0, 0.3, 0.0])
    e = est.update(imu.t[k], imu.accel[k], imu.gyro[k])
    assert e.fault is not None and 'backing up' in e.fault
    assert est.backing_speed == pytest.approx(est.config.health.max_reverse_speed, abs=0.2)
    assert e.twist_covariance[0, 0] >= 1.0


@pytest.mark.parametrize('reverse_limit', [False, True])
def test_a_smoother_pass_drifting_backwards_is_held_only_when_asked(reverse_limit):
    """In the smoother's passes (``smoothing.reverse_limit`` off) a pass that drifts backwards keeps its
    state: the combination corrects it through the other pass's tilt and biases, which a held velocity
    and a fault's doubt would take from it. The live filter is held either way."""
    imu, _ = simulate(4, ideal=True)
    k = mid_curve(imu)
    for smoother_pass in (True, False):
        config = EstimatorConfig()
        config.smoothing.reverse_limit = reverse_limit
        est = StrapdownEstimator(config, smoother_pass=smoother_pass)
        for i in range(k):
            est.update(imu.t[i], imu.accel[i], imu.gyro[i])
        forward = est.R @ est.vehicle_from_sensor.T @ np.array([1.0, 0.0, 0.0])
        est.v = -12.0 * forward
        e = est.update(imu.t[k], imu.accel[k], imu.gyro[k])
        held = reverse_limit or not smoother_pass
        assert (e.fault is not None) == held
        assert est.backing_speed == pytest.approx(3.0 if held else 12.0, abs=0.3)


def pulling_away(seconds: float, t0: float, accel_mps2: float = 1.0, rate: float = 100.0, seed: int = 5):
    """Accelerating straight ahead on a road that shakes the sensor well above its standing floor."""
    t, accel, gyro = standing(seconds, rate, t0, seed)
    accel[:, 0] += accel_mps2
    accel += np.random.default_rng(seed + 100).normal(0.0, 0.15, accel.shape)
    return t, accel, gyro


def feed(est: StrapdownEstimator, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray):
    faults = set()
    for i in range(t.size):
        e = est.update(t[i], accel[i], gyro[i])
        faults.add(e.fault)
    return e, faults


def test_a_filter_driving_on_through_a_long_stop_is_stopped_by_the_samples():
    """A filter that reaches a stop sure it still moves (it missed the braking), so that no zero-velocity
    update may touch it, is overruled by the samples alone once they have stood still, shaking no more
    than the floor, for ``health.standstill_s``: a fault that says why, then a restart on that standstill."""
    est = StrapdownEstimator()
    t, accel, gyro = standing(5.0)
    feed(est, t, accel, gyro)
    t, accel, gyro = pulling_away(5.0, t[-1] + 0.01)
    e, _ = feed(est, t, accel, gyro)
    assert est.started_still and np.linalg.norm(e.velocity_world) > 4.0
    limit = est.config.health.standstill_s
    t, accel, gyro = standing(limit - 1.0, t0=t[-1] + 0.01, seed=2)
    e, faults = feed(est, t, accel, gyro)
    assert faults == {None} and np.linalg.norm(e.velocity_world) > 4.0  # not yet: a cruise can look like this
    t, accel, gyro = standing(3.0, t0=t[-1] + 0.01, seed=3)
    e, _ = feed(est, t, accel, gyro)
    assert est.health.last_fault.startswith(f'standing {limit:.0f} s by the samples while the filter moves at 5')
    assert est.counters.faults == 1 and est.counters.reinitialisations == 1
    assert e.fault is None and np.linalg.norm(e.velocity_world) < 0.05


def test_a_cruise_shaking_above_the_floor_is_never_taken_for_that_stop():
    est = StrapdownEstimator()
    t, accel, gyro = standing(5.0)
    feed(est, t, accel, gyro)
    t, accel, gyro = pulling_away(5.0, t[-1] + 0.01)
    feed(est, t, accel, gyro)
    t, accel, gyro = pulling_away(40.0, t[-1] + 0.01, accel_mps2=0.0, seed=7)
    e, faults = feed(est, t, accel, gyro)
    assert faults == {None} and est.counters.faults == 0 and np.linalg.norm(e.velocity_world) > 4.0


def test_after_plenty_of_shaky_driving_a_standstill_overrules_the_filter_sooner():
    """Where driving has shaken the sensor far harder than standing does, a standstill beyond doubt
    overrules the filter after ``health.clear_standstill_s``, not the long ``health.standstill_s``."""
    est = StrapdownEstimator()
    t, accel, gyro = standing(5.0)
    feed(est, t, accel, gyro)
    t, accel, gyro = pulling_away(5.0, t[-1] + 0.01)
    feed(est, t, accel, gyro)
    t, accel, gyro = pulling_away(30.0, t[-1] + 0.01, accel_mps2=0.0, seed=8)  # a rough road
    feed(est, t, accel, gyro)
    c = est.config.health
    assert c.clear_standstill_s < c.standstill_s
    t, accel, gyro = standing(c.clear_standstill_s + 2.0, t0=t[-1] + 0.01, seed=9)
    e, _ = feed(est, t, accel, gyro)
    assert est.counters.reinitialisations == 1 and est.health.last_fault.startswith('standing 5 s')
    assert np.linalg.norm(e.velocity_world) < 0.05


def test_a_moving_start_that_brakes_to_a_stop_at_once_does_not_run_away_there():
    """A logger switched on while braking: the first half second's deceleration is taken for pitch, and at
    the stop that pitch reads as acceleration. The stop shakes far less than the few seconds of braking
    before it (``health.min_driving_s``), and the last of them, the stop's approach, does not count as
    driving: the filter re-initialises at the stop, not after ``health.standstill_s`` of running away."""
    est = StrapdownEstimator(EstimatorConfig(initial_speed=5.0))
    c = est.config
    assert c.health.min_driving_s + APPROACH_S < 6.0
    t, accel, gyro = pulling_away(6.0, 0.0, accel_mps2=-0.8)
    _, faults = feed(est, t, accel, gyro)
    assert faults == {None} and est.counters.reinitialisations == 0
    t, accel, gyro = standing(c.calibration.duration_s + c.health.clear_standstill_s, t0=t[-1] + 0.01, seed=4)
    reinitialised_at = None
    for i in range(t.size):
        est.update(t[i], accel[i], gyro[i])
        if reinitialised_at is None and est.counters.reinitialisations:
            reinitialised_at = t[i] - t[0]
    assert est.counters.reinitialisations == 1 and reinitialised_at < c.calibration.duration_s + 1.0
    assert est.speed < 0.05


@pytest.mark.parametrize('stop_starts_at, clear', [(6.5, True), (10.5, False)])
def test_a_standstill_is_weighed_against_the_driving_before_its_approach(stop_starts_at, clear):
    """Four seconds of shaky driving, then two quiet ones as the car settles into the stop: those two are the
    stop's approach when the standstill begins right after them, and driving as quiet as the stop when
    it begins seconds later."""
    est = StrapdownEstimator(EstimatorConfig(initial_speed=5.0))
    a = est.arrays
    spreads = [0.15, 0.16, 0.14, 0.15, 0.02, 0.02]
    a.driving_spread[:6] = np.column_stack([spreads, np.arange(1.0, 7.0)])
    a.driving_head_count[:] = 0, 6
    rng = np.random.default_rng(3)
    for t in np.arange(stop_starts_at, stop_starts_at + 2.5, 0.01):
        moments_add(a.beyond_doubt, STRETCH, t, np.array([0.0, 0.0, GRAVITY]) + rng.normal(0.0, 0.02, 3), np.zeros(3))
    assert clearly_quieter(a, pack_config(est.config)) is clear


def test_a_moving_start_calibrates_at_its_first_standstill_beyond_doubt():
    """A filter that started rolling has had no still start: its gyro bias is a guess. Its first standstill
    beyond doubt for the calibration time, and clearly quieter than the driving by its own spread (not by
    the threshold it had to stay under, which without a still start comes from the configuration or from a
    floor learned while rolling, here the road's own shaking), is its still start: it re-initialises there
    without a fault, whatever it believed of its speed, long before a fault's ``health.clear_standstill_s``."""
    bias = np.radians([0.3, 1.0, -0.5])
    est = StrapdownEstimator(EstimatorConfig(initial_speed=5.0))
    t, accel, gyro = pulling_away(30.0, 0.0, accel_mps2=0.0, seed=8)  # a rough road, in a long left curve
    accel[:, 1] += 5.0 * 0.05
    gyro[:, 2] += 0.05
    e, _ = feed(est, t, accel, gyro + bias)
    assert not est.started_still and est.counters.reinitialisations == 0
    assert np.linalg.norm(e.velocity_world) > 2.0  # sure it moves
    c = est.config
    assert c.calibration.duration_s + 1.0 < c.health.clear_standstill_s
    t, accel, gyro = standing(c.calibration.duration_s + 1.0, t0=t[-1] + 0.01, seed=9)
    e, faults = feed(est, t, accel, gyro + bias)
    assert faults == {None} and est.counters.faults == 0
    assert est.counters.reinitialisations == 1 and est.started_still
    np.testing.assert_allclose(est.bg, bias, atol=np.radians(0.02))
    assert np.linalg.norm(e.velocity_world) < 0.05


def test_a_moving_start_whose_speed_drifted_away_learns_no_floor_from_the_cruise():
    """A logger switched on while cruising has no gyro bias to hold its tilt: on a steady cruise its speed may
    drift to nothing. The stretch it then finds standing, as loosely as a still start may be, shakes no less
    than the driving before it did: no floor is learnt there (one would take the rest of the cruise for
    standing: wid_trial04 from a fifth in, -80 % smoothed), and the stop that follows is the one it learns at."""
    est = StrapdownEstimator(EstimatorConfig(initial_speed=5.0))
    rough = np.random.default_rng(11)
    t, accel, gyro = pulling_away(20.0, 0.0, accel_mps2=0.0, seed=8)
    feed(est, t, accel + rough.normal(0.0, 0.25, accel.shape), gyro)
    assert est.noise_floor is None and est.speed > 2.0
    est.v = est.v * (0.3 / est.speed)  # drifted
    t, accel, gyro = pulling_away(15.0, t[-1] + 0.01, accel_mps2=0.0, seed=9)
    stills = []
    for i in range(t.size):
        stills.append(est.update(t[i], accel[i] + rough.normal(0.0, 0.25, 3), gyro[i]).still)
    assert est.noise_floor is None and not any(stills)
    t, accel, gyro = standing(est.config.calibration.duration_s + 1.0, t0=t[-1] + 0.01, seed=4)
    feed(est, t, accel, gyro)
    assert est.noise_floor is not None and est.noise_floor.accel_norm_std < 0.1
