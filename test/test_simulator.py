from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.integration import cumulative_trapezoid
from imu_velocity.simulator import CASES, scenario, simulate
from imu_velocity.types import GRAVITY


def test_sixteen_cases_in_thesis_order():
    assert len(CASES) == 16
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
    imu, _ = simulate(1, rate_hz=50.0)
    still = imu.t < 4.0
    assert np.mean(imu.accel[still, 2]) == pytest.approx(GRAVITY, abs=0.2)


def test_low_range_saturates_on_dirt_spikes_high_range_does_not():
    low, _ = simulate(6, rate_hz=100.0)
    high, _ = simulate(14, rate_hz=100.0)
    assert np.max(np.abs(low.accel)) == pytest.approx(low.accel_range, rel=1e-3)
    assert np.max(np.abs(high.accel)) < 0.9 * high.accel_range


def test_accelerations_integrate_to_the_truth_speed():
    imu, truth = simulate(2, rate_hz=100.0)
    bias = imu.accel[imu.t < 4.0, 0].mean()
    v = cumulative_trapezoid(imu.t, imu.accel[:, 0] - bias)
    v_truth = np.interp(imu.t, truth.t, truth.speed)
    assert np.max(np.abs(v - v_truth)) < 0.5
