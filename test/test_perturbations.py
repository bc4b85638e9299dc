"""The robustness suite's changes to a recording (bench/robustness.py) do what they say."""

from __future__ import annotations

import numpy as np
import pytest

from imu_velocity.perturbations import (PERTURBATIONS, add_biases, back_to_back, block_average, insert_idle,
                                        jitter_and_drop, start_engine, start_moving, tilt_mount,
                                        turn_sideways)
from imu_velocity.types import GRAVITY, GroundTruth, ImuSeries


def drive(rate: float = 100.0):
    """10 s standing, 20 s at 5 m/s, 10 s standing."""
    t = np.arange(int(40 * rate)) / rate
    rng = np.random.default_rng(0)
    accel = np.array([0.0, 0.0, GRAVITY]) + rng.normal(0.0, 0.05, (t.size, 3))
    gyro = rng.normal(0.0, 0.001, (t.size, 3))
    tt = np.arange(0.0, 40.0, 0.2)
    speed = np.where((tt > 10) & (tt < 30), 5.0, 0.0)
    xy = np.stack([np.cumsum(speed) * 0.2, np.zeros_like(tt)], axis=1)
    return ImuSeries(t, accel, gyro, source='drive'), GroundTruth(tt, xy, speed, np.zeros_like(tt))


def test_block_average_gives_the_rate_and_keeps_the_mean():
    imu, truth = drive()
    slow, _ = block_average(imu, truth, np.random.default_rng(0), 25.0)
    assert slow.rate_hz == pytest.approx(25.0, rel=0.01)
    np.testing.assert_allclose(slow.accel.mean(0), imu.accel.mean(0), atol=1e-3)


def test_idle_is_inserted_in_the_first_stop_and_the_truth_follows():
    imu, truth = drive()
    longer, moved = insert_idle(imu, truth, np.random.default_rng(0), 60.0)
    assert longer.duration == pytest.approx(imu.duration + 60.0, abs=0.05)
    assert np.all(np.diff(longer.t) > 0)
    assert moved.distance == pytest.approx(truth.distance, rel=1e-6)
    assert moved.t[-1] == pytest.approx(truth.t[-1] + 60.0, abs=0.05)


def test_jitter_keeps_stamps_increasing_and_drops_a_few_percent():
    imu, truth = drive()
    rough, _ = jitter_and_drop(imu, truth, np.random.default_rng(0))
    assert np.all(np.diff(rough.t) > 0)
    assert 0.95 * len(imu) < len(rough) < 0.99 * len(imu)


def test_mount_and_bias_are_what_a_board_does():
    imu, truth = drive()
    crooked, _ = tilt_mount(imu, truth, np.random.default_rng(0), 4.0)
    np.testing.assert_allclose(np.linalg.norm(crooked.accel, axis=1), np.linalg.norm(imu.accel, axis=1))
    biased, _ = add_biases(imu, truth, np.random.default_rng(0))
    offset = (biased.accel - imu.accel)[0]
    assert np.all(np.abs(offset) <= 0.08 * GRAVITY + 1e-12)


def test_the_engine_starts_a_few_seconds_before_the_car_drives_off():
    imu, truth = drive()
    started, same_truth = start_engine(imu, truth, np.random.default_rng(0))
    assert same_truth is truth
    noise = started.accel - imu.accel
    quiet, running = started.t < 10.0 - 8.0, started.t >= 10.0 - 3.0
    assert np.all(noise[quiet] == 0.0)
    assert np.std(noise[running]) == pytest.approx(0.4, rel=0.05)
    assert np.std(started.gyro[running] - imu.gyro[running]) == pytest.approx(0.01, rel=0.05)


def test_a_board_fitted_sideways_turns_forward_to_its_y_axis():
    imu, truth = drive()
    moving = (imu.t > 10.0) & (imu.t < 30.0)
    push = imu.accel.copy()
    push[moving, 0] += 1.0
    turned, _ = turn_sideways(ImuSeries(imu.t, push, imu.gyro), truth, np.random.default_rng(4))
    forward = turned.accel[moving].mean(0) - turned.accel[imu.t < 10.0].mean(0)
    assert abs(forward[1]) > 0.95 and abs(forward[0]) < 0.2
    np.testing.assert_allclose(np.linalg.norm(turned.accel, axis=1), np.linalg.norm(push, axis=1))


def test_back_to_back_doubles_the_route():
    imu, truth = drive()
    twice, truth2 = back_to_back(imu, truth, np.random.default_rng(0))
    assert len(twice) == 2 * len(imu) and np.all(np.diff(twice.t) > 0)
    assert truth2.distance == pytest.approx(2 * truth.distance, rel=0.01)


def test_a_start_while_moving_cuts_in_the_middle_half_at_speed():
    imu, truth = drive()
    for seed in range(5):
        cut, cut_truth = start_moving(imu, truth, np.random.default_rng(seed))
        assert 10.0 <= cut.t[0] <= 30.0 and cut.t[-1] == imu.t[-1]
        assert cut_truth.speed[0] == 5.0 and cut_truth.t[0] >= cut.t[0]
        assert cut_truth.distance == pytest.approx(5.0 * (30.0 - cut.t[0]), abs=2.0)


def test_every_change_runs():
    imu, truth = drive()
    for name, change in PERTURBATIONS.items():
        out, out_truth = change(imu, truth, np.random.default_rng(1))
        assert len(out) > 10 and np.all(np.diff(out.t) > 0), name


def test_every_change_applies_to_a_recording_read_from_a_bag():
    """A bag's series carries its exact stamps (stamp_ns); a change that rewrites the samples drops them."""
    from imu_velocity.bagio import read_recording_imu, read_recording_truth
    from imu_velocity.perturbations import PERTURBATIONS

    from conftest import BAGS

    bag = next(BAGS.glob('case02*'))
    series, truth = read_recording_imu(bag), read_recording_truth(bag)
    assert series.stamp_ns is not None
    for name, change in PERTURBATIONS.items():
        changed, _ = change(series, truth, np.random.default_rng(0))
        assert changed.stamp_ns is None or changed.stamp_ns.size == len(changed), name
