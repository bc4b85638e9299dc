"""Standstill detection against the vibration floor (issue 9): idling engines, noisy boards, slow driving."""

from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.calibration import RunningMoments, StillStretch
from imu_velocity.config import StillConfig
from imu_velocity.filter_core import R_CALIBRATING, R_STILL, R_VW
from imu_velocity.kernels import accumulate_moments
from imu_velocity.standstill import SPREAD_FACTOR, NoiseFloor, StillDetector, spread_factor
from imu_velocity.standstill_kernels import holding_spread_factor
from imu_velocity.strapdown import StrapdownEstimator
from imu_velocity.types import GRAVITY


def idling(seconds: float, accel_rms: float, gyro_rms: float, rate: float = 100.0, seed: int = 3,
           bias=(0.01, -0.02, 0.005)):
    """A car standing with its engine running: vibration as white noise on every axis, a gyro bias."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    t = np.arange(n) / rate
    accel = np.array([0.0, 0.0, GRAVITY]) + rng.normal(0.0, accel_rms, (n, 3))
    gyro = np.array(bias) + rng.normal(0.0, gyro_rms, (n, 3))
    return t, accel, gyro


@pytest.mark.parametrize('accel_rms', [0.3, 0.6, 1.0])
def test_a_long_idle_stays_standing(accel_rms):
    """Five minutes of idling up to 1 m/s² RMS vibration: the still start calibrates, and the speed
    stays within 0.05 m/s to the end (a fixed 0.17 m/s² threshold never saw this car stand)."""
    t, accel, gyro = idling(300.0, accel_rms, 0.07)
    est = StrapdownEstimator()
    speeds = []
    for i in range(t.size):
        e = est.update(t[i], accel[i], gyro[i])
        speeds.append(float(np.linalg.norm(e.velocity_world)))
    assert est.started_still
    assert max(speeds) <= 0.05
    assert est.counters.still > 0.9 * (t.size - est.counters.calibrating)


def test_a_10_hz_idle_keeps_its_standstill():
    """Two minutes of idling at 10 Hz (0.6 m/s² of vibration): the floor comes from the still start's 22 samples
    and each 3 s window holds 30, so either spread is a sixth off by chance, and a window past the entry's 1.25x
    of the floor ended the standstill: three seeds of six drove off while parked (1.7-3.0 m/s). A standstill
    already declared ends on the spread only past the ratio's own three standard errors (1.49x here). Left: a
    floor that happens to be 2 sigma low still lets go now and then (one seed, 0.38 m/s)."""
    worst = []
    for seed in range(3, 9):
        t, accel, gyro = idling(120.0, 0.6, 0.01, rate=10.0, seed=seed)
        rows = StrapdownEstimator().run(t, accel, gyro)
        moving = rows[rows[:, R_CALIBRATING] != 1.0]
        worst.append(float(np.max(np.hypot(moving[:, R_VW], moving[:, R_VW + 1]))))
    assert sum(w > 0.05 for w in worst) <= 1
    assert max(worst) < 0.5


def test_a_standstill_holds_on_the_spread_by_what_the_samples_leave_in_doubt():
    var = np.full(7, 0.6**2)
    floor = NoiseFloor.from_moments(var, None, 3, 0.3, samples=22)
    assert holding_spread_factor(floor.packed, 30) > 1.4
    for n in (10, 30, 300, 3000, 30000):
        assert holding_spread_factor(floor.packed, n) >= spread_factor(floor, n)
    measured = NoiseFloor.from_moments(var, None, 3, 0.3, samples=3000)
    assert holding_spread_factor(measured.packed, 30000) == SPREAD_FACTOR  # the sampling doubt within the cap


def test_the_window_grows_with_the_noise_floor():
    config = StillConfig()
    quiet = NoiseFloor.from_moments(np.array([0.05, 0.05, 0.05, 0.005, 0.005, 0.005, 0.05]) ** 2, None, 30,
                                    config.window_s)
    noisy = NoiseFloor.from_moments(np.array([0.6, 0.6, 0.6, 0.005, 0.005, 0.005, 0.6]) ** 2, None, 30,
                                    config.window_s)
    assert quiet.window_s(config) == pytest.approx(config.window_s)
    assert config.window_s < noisy.window_s(config) <= config.max_window_s


def test_the_spread_margin_narrows_with_the_samples_behind_it():
    """A window or a stretch may shake more than the floor by what the two sample counts leave in doubt,
    never by more than SPREAD_FACTOR (a floor of unknown size, or a short window, keeps that)."""
    var = np.full(7, 0.4**2)
    unknown = NoiseFloor.from_moments(var, None, 30, 0.3)
    measured = NoiseFloor.from_moments(var, None, 30, 0.3, samples=200)
    assert spread_factor(unknown, 2000) == SPREAD_FACTOR
    assert spread_factor(measured, None) == SPREAD_FACTOR
    assert spread_factor(measured, 10) == SPREAD_FACTOR
    factors = [spread_factor(measured, n) for n in (100, 300, 1000, 10000)]
    assert all(a > b for a, b in zip(factors, factors[1:]))
    assert 1.0 < factors[-1] < 1.15


@pytest.mark.parametrize('seed', [3, 4, 5])
def test_a_cruise_on_a_noisy_board_is_no_standstill_beyond_doubt(seed):
    """A noisy board (0.4 m/s² white noise) cruising steadily shakes only 30 % more than it stands.
    Over many seconds that is beyond the sampling doubt: the strict stretch that overrules a moving
    filter never grows past a few blocks, while the standstill itself is one stretch throughout."""
    t, accel, gyro = idling(2.0, 0.4, 0.01, seed=seed)
    start = StillStretch(StillConfig(), start=True)
    for i in range(t.size):
        start.add(t[i], accel[i], gyro[i])
    floor = start.noise_floor()
    spans = {}
    for name, rms in (('standing', 0.4), ('cruising', 0.52)):
        t, accel, gyro = idling(30.0, rms, 0.01, seed=seed + 10)
        strict = StillStretch(StillConfig(), floor, strict=True)
        longest = 0.0
        for i in range(t.size):
            strict.add(t[i], accel[i], gyro[i])
            longest = max(longest, strict.stretch.span)
        spans[name] = longest
    assert spans['standing'] > 25.0
    assert spans['cruising'] < 8.0


def test_a_noisy_floor_does_not_make_a_pull_away_still():
    """With the floor of a noisy board, a steady 0.5 m/s² pull-away on the same noise is not still."""
    t, accel, gyro = idling(20.0, 0.4, 0.01)
    finder = StillStretch(StillConfig(), start=True)
    for i in range(200):
        finder.add(t[i], accel[i], gyro[i])
    detector = StillDetector(StillConfig(), finder.noise_floor())
    still = [detector.push(t[i], float(np.linalg.norm(accel[i])), gyro[i] - gyro[:200].mean(0),
                           accel[i] - [0.5, 0.0, GRAVITY]) for i in range(200, t.size)]
    assert not any(still[100:])


def test_a_noisy_board_s_pull_away_ends_its_standstill_at_once():
    """A noisy board (0.4 m/s² white noise: its window grown to 2-3 s) stands 30 s and pulls away at 1 m/s².
    The standstill ends before the car does 1.5 m/s (held for a whole window of 'moving', as before, it went
    on to 3-4 m/s), and the pull-away's speed is kept: the samples' own still stretch judges a window at a
    time and has not seen the pull-away yet, so it must not overrule the filter as one that denies a
    standstill (it did: the speed back to nothing, a metre a second short for the rest of the drive)."""
    t, accel, gyro = idling(40.0, 0.4, 0.01)
    moving = t >= 30.0
    accel[moving, 0] += 1.0
    truth = np.where(moving, t - 30.0, 0.0)
    rows = StrapdownEstimator().run(t, accel, gyro)
    speed = np.hypot(rows[:, R_VW], rows[:, R_VW + 1])
    ended = np.flatnonzero(moving & (rows[:, R_STILL] == 0.0))[0]
    assert truth[ended] < 1.5
    after = t >= 33.0
    np.testing.assert_allclose(speed[after], truth[after], rtol=0.1)


def test_the_floor_comes_from_the_still_start():
    t, accel, gyro = idling(10.0, 0.5, 0.02)
    est = StrapdownEstimator()
    for i in range(t.size):
        est.update(t[i], accel[i], gyro[i])
    floor = est.noise_floor
    assert floor is not None
    np.testing.assert_allclose(floor.accel_std, 0.5, rtol=0.2)
    np.testing.assert_allclose(floor.gyro_std, 0.02, rtol=0.2)
    # a window mean's noise is the sample noise over sqrt(samples per block), for white noise
    np.testing.assert_allclose(floor.accel_block_std, 0.5 / np.sqrt(30), rtol=0.6)


def test_a_start_that_was_not_still_learns_the_floor_at_its_first_stop():
    """A recording that starts rolling (initial speed given) has no still start: the first stretch
    that looks standing while the filter's speed allows it gives the floor, and the noisy board's
    stop is then seen as one."""
    from imu_velocity.config import EstimatorConfig

    t, accel, gyro = idling(40.0, 0.25, 0.01, bias=(0.0, 0.0, 0.0))
    accel[0] = [0.0, 0.0, GRAVITY]  # a moving start takes its tilt from the first sample
    est = StrapdownEstimator(EstimatorConfig(initial_speed=0.3))
    for i in range(t.size):
        e = est.update(t[i], accel[i], gyro[i])
    assert not est.started_still and est.noise_floor is not None
    assert est.counters.still > 0
    assert np.linalg.norm(e.velocity_world) < 0.1


def _engine_started(quiet_s: float, idle_s: float, accel_rms: float = 0.5, drive_s: float = 0.0, seed: int = 5):
    """The logger on before the engine: ``quiet_s`` of a parked car (the sensor's own noise), then the engine idling
    (``accel_rms`` of vibration) for ``idle_s``, then, with ``drive_s``, 5 s at 1 m/s² and a cruise at 5 m/s, the
    road shaking the sensor as much again."""
    t, accel, gyro = idling(quiet_s + idle_s + drive_s, 0.02, 0.002, seed=seed)
    rng = np.random.default_rng(seed + 1)
    engine = t >= quiet_s
    accel[engine] += rng.normal(0.0, accel_rms, (int(engine.sum()), 3))
    gyro[engine] += rng.normal(0.0, 0.01, (int(engine.sum()), 3))
    pulling_away = (t >= quiet_s + idle_s) & (t < quiet_s + idle_s + 5.0)
    accel[pulling_away, 0] += 1.0
    driving = t >= quiet_s + idle_s
    accel[driving] += rng.normal(0.0, accel_rms, (int(driving.sum()), 3))
    return t, accel, gyro


def _max_speed_after(rows: np.ndarray, t: np.ndarray, after: float) -> float:
    later = t >= after
    return float(np.max(np.hypot(rows[later, R_VW], rows[later, R_VW + 1])))


def test_a_stop_that_shakes_more_than_the_still_start_becomes_the_floor():
    """Parked with the engine off, then idling at 0.5 m/s² RMS: against the quiet start's floor the idle is no
    standstill, and the speed wanders off (no zero-velocity update, nothing to overrule the filter); the idle,
    once it has stood the calibration time, slow and quieter than any driving, is the floor from then on."""
    from imu_velocity.config import EstimatorConfig, from_flat

    t, accel, gyro = _engine_started(10.0, 60.0)
    est = StrapdownEstimator()
    rows = est.run(t, accel, gyro)
    assert est.counters.floor_updates == 1
    assert est.noise_floor.accel_norm_std == pytest.approx(0.5, rel=0.2)
    assert _max_speed_after(rows, t, 20.0) <= 0.05
    assert est.accel_density > EstimatorConfig().noise.accel_noise_density  # the idle's noise is the filter's now

    untracked = StrapdownEstimator(from_flat(EstimatorConfig, {'still.track_floor': False}))
    assert _max_speed_after(untracked.run(t, accel, gyro), t, 20.0) > 0.2
    assert untracked.counters.floor_updates == 0


def test_a_filter_faulted_by_the_engine_starting_still_takes_the_idle_for_its_floor():
    """At 25 Hz the idle's samples against the quiet floor make the filter's innovations unreasonable at once: it is
    faulty a second after the engine starts, and a faulty filter's speed is no evidence of standing. The idle
    continues the standstill the filter last saw, and that is evidence enough (before: no new floor, 58 m/s)."""
    t, accel, gyro = idling(130.0, 0.02, 0.002, rate=25.0, seed=6)
    rng = np.random.default_rng(7)
    engine = t >= 10.0
    accel[engine] += rng.normal(0.0, 0.6, (int(engine.sum()), 3))
    gyro[engine] += rng.normal(0.0, 0.01, (int(engine.sum()), 3))
    est = StrapdownEstimator()
    rows = est.run(t, accel, gyro)
    assert est.counters.faults >= 1 and est.counters.floor_updates == 1
    assert _max_speed_after(rows, t, 25.0) <= 0.05


def test_a_noisy_cruise_teaches_the_floor_nothing():
    """The same engine, then a pull-away to 5 m/s and a steady cruise: a cruise on a noisy board reads like
    standing to a still stretch as loose as a still start, but the filter knows it is not slow."""
    t, accel, gyro = _engine_started(10.0, 8.0, drive_s=25.0)
    est = StrapdownEstimator()
    rows = est.run(t, accel, gyro)
    assert est.counters.floor_updates == 1  # the idle's
    cruise = t >= 24.0
    assert np.min(np.hypot(rows[cruise, R_VW], rows[cruise, R_VW + 1])) > 3.5
    assert not rows[cruise, R_STILL].any()


def test_a_stretch_judges_its_open_block_when_the_samples_end():
    """A recording that ends 4.6 s into its last stop, on a board noisy enough for 3 s blocks, leaves a block and a
    half: the stretch has stood one block until the open half is judged (the smoother's last segment then ends at
    the stop, and its backward pass calibrates there). A half block that moves off breaks it instead."""
    config = StillConfig()
    t, accel, gyro = idling(4.6, 0.4, 0.01)
    floor = NoiseFloor.from_moments(np.r_[np.full(6, 0.4**2), 0.4**2], None, 60, 2.0, samples=400)
    stretch = StillStretch(config, floor)
    assert floor.window_s(config) == pytest.approx(3.0)
    for i in range(t.size):
        stretch.add(t[i], accel[i], gyro[i])
    assert stretch.stretch.span == pytest.approx(3.0, abs=0.02)
    moved = StillStretch(config, floor, state=stretch.state.copy())
    stretch.flush()
    assert stretch.stretch.span == pytest.approx(4.6, abs=0.02) and stretch.broken == 0

    block = int(np.sum(t >= t[-1] - 1.5))
    moved.state[:] = 0.0
    drive_off = accel.copy()
    drive_off[-block:, 0] += 1.5
    for i in range(t.size):
        moved.add(t[i], drive_off[i], gyro[i])
    moved.flush()
    assert moved.stretch.span < 2.0 and moved.broken == 1


def test_running_moments_are_the_samples_mean_and_variance_compiled_or_not():
    rng = np.random.default_rng(3)
    accel, gyro = rng.normal(0.0, 1.0, (500, 3)) + [0.0, 0.0, 9.8], rng.normal(0.0, 0.01, (500, 3))
    moments = RunningMoments()
    sums, squares = np.zeros(7), np.zeros(7)
    for i in range(500):
        moments.add(0.01 * i, accel[i], gyro[i])
        accumulate_moments.py_func(sums, squares, accel[i], gyro[i])
    rows = np.column_stack([accel, gyro, np.linalg.norm(accel, axis=1)])
    np.testing.assert_allclose(moments.mean, rows.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(moments.var, rows.var(axis=0), rtol=1e-9)
    np.testing.assert_array_equal(moments.state[3:10], sums)
    np.testing.assert_array_equal(moments.state[10:17], squares)
    assert moments.span == pytest.approx(4.99)


def test_the_window_keeps_its_last_seconds_as_it_grows_past_its_first_room():
    """A window of seconds at 1 kHz holds thousands of samples: its ring grows, and the window is still
    exactly the last ``window_s`` of samples (their sums, their span)."""
    det = StillDetector(StillConfig(window_s=2.0, max_window_s=2.0))
    rng = np.random.default_rng(4)
    t = np.arange(5000) * 1e-3
    norms = 9.8 + rng.normal(0, 0.01, 5000)
    rates, linear = rng.normal(0, 1e-3, (5000, 3)), rng.normal(0, 1e-3, (5000, 3))
    for i in range(5000):
        det.push(t[i], norms[i], rates[i], linear[i])
    assert det.times.size > 2000 and det.is_still
    inside = t >= t[-1] - 2.0 - 1e-9
    head, count = det.head_count
    assert count == inside.sum() and det.times[(head + count - 1) % det.times.size] - det.times[head] == pytest.approx(2.0)
    np.testing.assert_allclose(det.sums[0], norms[inside].sum(), rtol=1e-12)
    np.testing.assert_allclose(det.sums[2:5], rates[inside].sum(axis=0), atol=1e-12)
