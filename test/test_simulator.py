from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imu_velocity.integration import RunningTrapezoid, cumulative_trapezoid
from imu_velocity.mpu6050 import accel_scale
from imu_velocity.sensor_model import LoggerTiming, Mpu6050Unit, dlpf_for_rate, logger_times
from imu_velocity.simulator import ALL_CASES, CASES, DEFAULT_SEED, URBAN_CASE, drawn, scenario, simulate
from imu_velocity.types import GRAVITY


def test_sixteen_cases_in_thesis_order():
    assert len(CASES) == 16 and len(ALL_CASES) == 17
    assert [c.range for c in CASES] == ['low'] * 8 + ['high'] * 8
    first = CASES[:8]
    assert [(c.shape, c.surface, c.speed) for c in first] == [
        ('straight', 'asphalt', 'slow'), ('straight', 'asphalt', 'fast'), ('curve', 'asphalt', 'slow'),
        ('curve', 'asphalt', 'fast'), ('straight', 'dirt', 'slow'), ('straight', 'dirt', 'fast'),
        ('curve', 'dirt', 'slow'), ('curve', 'dirt', 'fast')]
    assert all(500 <= c.route_m <= 800 for c in CASES)
    assert scenario(2).route_m == 556.0
    assert all(c.max_speed_mps <= 6.0 for c in CASES if c.speed == 'slow')
    assert all(11.0 <= c.max_speed_mps <= 14.0 for c in CASES if c.speed == 'fast')


def test_seeded_and_reproducible():
    a, _ = simulate(3, rate_hz=50.0, seed=7)
    b, _ = simulate(3, rate_hz=50.0, seed=7)
    c, _ = simulate(3, rate_hz=50.0, seed=8)
    np.testing.assert_array_equal(a.accel, b.accel)
    assert not np.array_equal(a.accel, c.accel)


def test_truth_route_length_start_and_stop():
    imu, truth = simulate(4, rate_hz=50.0)
    assert truth.distance == pytest.approx(scenario(4).route_m, rel=1e-3)
    assert truth.speed[0] == 0.0 and truth.speed[-1] == 0.0
    yaw_turn = truth.yaw[-1] - truth.yaw[0]
    assert yaw_turn == pytest.approx(np.pi / 2, abs=0.02)


def test_gravity_included_and_still_start():
    """Standing, the unit reads gravity within what its datasheet allows (zero-g offset up to 80 mg on
    z, 3 % sensitivity), and its 0.3 s block means agree: the still start an estimator calibrates on."""
    imu, _ = simulate(1, rate_hz=50.0)
    still = imu.accel[imu.t < 5.0]
    assert np.linalg.norm(still.mean(axis=0)) == pytest.approx(GRAVITY, abs=0.08 * GRAVITY + 0.03 * GRAVITY)
    blocks = still[: len(still) // 15 * 15].reshape(-1, 15, 3).mean(axis=1)
    assert np.all(blocks.std(axis=0) < 0.1)


def test_low_range_saturates_on_dirt_spikes_high_range_does_not():
    low, _ = simulate(6, rate_hz=100.0)
    high, _ = simulate(14, rate_hz=100.0)
    assert np.max(np.abs(low.accel)) == pytest.approx(low.accel_range, rel=1e-3)
    assert np.max(np.abs(high.accel)) < 0.9 * high.accel_range


def test_ideal_accelerations_integrate_to_the_truth_speed():
    """The exact kinematics (``ideal``): a level sensor on a flat road integrates to the truth."""
    imu, truth = simulate(2, rate_hz=100.0, ideal=True)
    v = cumulative_trapezoid(imu.t, imu.accel[:, 0])
    v_truth = np.interp(imu.t, truth.t, truth.speed)
    assert np.max(np.abs(v - v_truth)) < 0.05


def trapezoidal_errors(rate_hz: float, seed: int) -> np.ndarray:
    """The thesis baseline's distance error on each of the 16 cases, %."""
    from imu_velocity.deadreckoning import baseline_inputs, planar_by_integral

    errors = []
    for sc in CASES:
        imu, truth = simulate(sc, rate_hz=rate_hz, seed=seed)
        accel, gyro = baseline_inputs(imu, True)
        path = planar_by_integral('trapezoidal', imu.t, accel, gyro, RunningTrapezoid)
        distance = float(np.sum(np.linalg.norm(np.diff(path.xy, axis=0), axis=1)))
        errors.append(100.0 * (distance / truth.distance - 1.0))
    return np.array(errors)


def test_the_road_and_the_sensor_make_double_integration_run_away():
    """What the thesis found on the road: integrating the accelerometer twice over-estimates the distance
    on most cases, by tens of percent (issue 13's bar on a seed of its own)."""
    errors = trapezoidal_errors(50.0, seed=23)
    assert np.sum(errors > 0) >= 10
    assert np.median(np.abs(errors)) >= 20.0


def test_the_bundled_cases_come_out_as_the_thesis_s():
    """At the default seed (the bundled bags): the baseline over-estimates most cases and case 2 is among
    the closest, as in the thesis."""
    errors = trapezoidal_errors(100.0, seed=DEFAULT_SEED)
    assert np.sum(errors > 0) >= 12
    assert 2 in [CASES[i].case for i in np.argsort(np.abs(errors))[:3]]


def test_the_urban_route_stops_with_the_engine_idling():
    sc = scenario(URBAN_CASE)
    assert ALL_CASES[-1] == sc and sc.file_stem == 'G0A0R8'
    imu, truth = simulate(URBAN_CASE, rate_hz=100.0)
    assert truth.distance == pytest.approx(sc.route_m, rel=1e-3) and truth.distance > 2000.0
    stopped = truth.speed < 1e-6
    starts = np.flatnonzero(np.diff(stopped.astype(int)) == 1)
    assert len(starts) >= 5  # stops inside the route, not counting the start
    # a stop shakes the sensor well above its white noise: the engine runs
    mid_stop = (imu.t > truth.t[starts[1]] + 1.0) & (imu.t < truth.t[starts[1]] + 4.0)
    assert np.all(imu.accel[mid_stop].std(axis=0) > 3 * 400e-6 * GRAVITY * np.sqrt(dlpf_for_rate(100.0)))


def test_the_car_stands_rolled_at_later_stops_as_on_real_roads():
    """A cross-slope along the route: the urban route's stops stand rolled from its start by what real
    drives show (0.8-1.7 deg), and without it (a road with grade alone) they would not."""
    def roll_shifts(car=None) -> np.ndarray:
        imu, truth = simulate(URBAN_CASE, rate_hz=50.0, car=car)
        stopped = np.interp(imu.t, truth.t, truth.speed) < 1e-6
        edges = np.flatnonzero(np.diff(stopped.astype(int)))
        bounds = [(0, edges[0])] + list(zip(edges[1::2] + 1, edges[2::2]))
        lateral = [imu.accel[a:b, 1].mean() for a, b in bounds if b - a > 100]
        return np.abs(np.array(lateral[1:]) - lateral[0])

    car = drawn(URBAN_CASE)[0]
    assert np.degrees(np.arctan(0.005)) <= np.degrees(car.cross_slope_std) <= np.degrees(np.arctan(0.02))
    rolled = roll_shifts()
    flat = roll_shifts(dataclasses.replace(car, cross_slope_std=0.0))
    assert rolled.size >= 4
    assert 0.05 < rolled.max() < 0.6  # m/s^2: 0.3-3.5 deg of roll
    assert flat.max() < 0.05


def test_a_standing_car_does_not_turn():
    """Once the suspension has settled (a second into a stop) the body of a standing car stays put: no
    grade or cross-slope goes on changing while the distance does not (they once did, for seconds,
    and the stop the smoother's backward pass calibrates on then showed a gyro bias that was not there)."""
    for case, seed in ((1, 8), (URBAN_CASE, 1)):
        car, unit = drawn(case, seed)
        quiet_car = dataclasses.replace(car, engine_gyro=np.zeros(3))
        perfect = dataclasses.replace(unit, gyro_offset=np.zeros(3), gyro_tempco=np.zeros(3), gyro_bias_walk=0.0,
                                      gyro_sensitivity=np.zeros(3), gyro_cross_axis=np.zeros((3, 3)),
                                      gyro_nonlinearity=np.zeros(3))
        imu, truth = simulate(case, 100.0, seed, car=quiet_car, unit=perfect)
        stopped = np.interp(imu.t, truth.t, truth.speed) < 1e-6
        edges = np.flatnonzero(np.diff(stopped.astype(int)))
        stops = list(zip(edges[1::2] + 1, np.append(edges[2::2], imu.t.size)))
        assert len(stops) >= 1
        for a, b in stops:
            settled = (imu.t >= imu.t[a] + 1.0) & (np.arange(imu.t.size) < b)
            assert settled.sum() > 100
            assert np.degrees(np.abs(imu.gyro[settled].mean(axis=0))).max() < 0.01, (case, imu.t[a])


def test_unit_errors_within_the_datasheet():
    """Offsets, sensitivity and cross-axis of many drawn units: nearly all within the datasheet limits,
    and not all the same."""
    units = [Mpu6050Unit.draw(np.random.default_rng(k)) for k in range(300)]
    offsets = np.array([u.accel_offset for u in units]) / (1e-3 * GRAVITY)
    assert np.mean(np.abs(offsets) <= [50.0, 50.0, 80.0]) > 0.98
    assert np.mean(np.abs([u.accel_sensitivity for u in units]) <= 0.03) > 0.98
    cross = np.array([u.gyro_cross_axis for u in units])
    assert np.all(cross[:, [0, 1, 2], [0, 1, 2]] == 0.0) and np.mean(np.abs(cross) <= 0.02) > 0.98
    assert np.std(offsets[:, 0]) > 5.0


def test_the_unit_reads_in_int16_steps_of_its_range():
    imu, _ = simulate(6, rate_hz=100.0)
    step = accel_scale(0)
    assert np.allclose(imu.accel / step, np.round(imu.accel / step))


def test_the_logger_stamps_in_milliseconds_and_reads_in_bursts():
    """The sensor samples on its own clock; the stamps are whole milliseconds of the logger's, strictly
    increasing, mostly a period apart, 1 ms apart in the bursts after an SD card stall."""
    t, stamps = logger_times(120.0, 100.0, np.random.default_rng(3))
    assert np.allclose(np.diff(t), np.diff(t)[0])
    assert np.allclose(stamps * 1000.0, np.round(stamps * 1000.0)) and np.all(np.diff(stamps) > 0)
    gaps = np.round(np.diff(stamps) * 1000.0)
    assert np.median(gaps) == 10.0 and np.sum(gaps == 1.0) > 0 and gaps.max() >= 15.0
    steady, _ = logger_times(10.0, 100.0, np.random.default_rng(3), LoggerTiming(stall_every_s=1e9))
    assert steady.size == pytest.approx(1001, rel=0.01)  # the clocks differ by a fraction of a percent


def test_a_car_or_unit_can_be_given():
    """The same drive with a level-mounted sensor: only what the car model changes moves."""
    base, _ = simulate(4, rate_hz=50.0)
    level = dataclasses.replace(drawn(4)[0], mount_rpy=np.zeros(3))
    other, _ = simulate(4, rate_hz=50.0, car=level)
    assert base.t.size == other.t.size and not np.array_equal(base.accel, other.accel)


def test_the_hill_profile_recurrence_compiled_is_the_loop_it_replaces():
    from imu_velocity.kernels import decaying_sum

    rng = np.random.default_rng(4)
    decay, kicks = np.exp(-rng.uniform(0.0, 0.1, 5000)), rng.standard_normal(5000)
    loop = np.empty(5000)
    loop[0] = 0.3
    for k in range(1, 5000):
        loop[k] = decay[k] * loop[k - 1] + kicks[k]
    np.testing.assert_array_equal(decaying_sum(decay, kicks, 0.3), loop)
    np.testing.assert_array_equal(decaying_sum.py_func(decay, kicks, 0.3), loop)
    assert decaying_sum(np.zeros(0), np.zeros(0), 1.0).size == 0
