"""Paths made and scored a piece at a time (what lets compare run an hour at 1 kHz in flat memory) give the
numbers of the whole-array computation they replaced."""

from __future__ import annotations

import numpy as np
import pytest

import imu_velocity.deadreckoning as deadreckoning
import imu_velocity.integration as integration
import imu_velocity.smoothing as smoothing
from imu_velocity.config import CompareConfig, EstimatorConfig
from imu_velocity.deadreckoning import BASELINE_METHODS, planar_by_integral, planar_strapdown_smoothed
from imu_velocity.path_score import THIN_PERIOD_S, PathSink, score_path
from imu_velocity.rotation import rotate_planar
from imu_velocity.simulator import simulate
from imu_velocity.types import GroundTruth, PlanarPath


def _whole_array_path(method: str, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray) -> PlanarPath:
    """The baselines as they were written: each integral over the whole recording at once."""
    whole = {'trapezoidal': integration.cumulative_trapezoid, 'triangles': integration.cumulative_triangles,
             'triangles_pchip': integration.cumulative_triangles_pchip}[method]
    tr = t - t[0]
    heading = whole(tr, gyro[:, 2])
    velocity = whole(tr, rotate_planar(heading, accel[:, 0:2]))
    return PlanarPath(method, t, whole(tr, velocity), velocity, heading)


@pytest.mark.parametrize('method', sorted(BASELINE_METHODS))
def test_a_baseline_block_by_block_is_the_whole_array_integral(method, monkeypatch):
    imu, _ = simulate(2)
    whole = _whole_array_path(method, imu.t, imu.accel, imu.gyro)
    for piece in (5, 999):
        monkeypatch.setattr(deadreckoning, 'BASELINE_PIECE', piece)
        path = planar_by_integral(method, imu.t, imu.accel, imu.gyro, BASELINE_METHODS[method](CompareConfig()))
        for name in ('xy', 'velocity', 'heading'):
            assert np.array_equal(getattr(path, name), getattr(whole, name)), (piece, name)


@pytest.mark.parametrize('integral', [integration.RunningTrapezoid, integration.RunningTriangles,
                                      integration.RunningTrianglesPchip])
def test_blocks_of_any_size_in_any_order_of_sizes_give_the_same_bits(integral):
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.uniform(0.005, 0.015, 3000))
    y = rng.normal(size=(3000, 2))
    whole = integral().whole(x, y)
    running = integral()
    cuts = np.unique(np.concatenate([[0, 3000], rng.integers(0, 3000, 60)]))
    parts = [running.feed(x[a:b], y[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    assert np.array_equal(np.concatenate([*parts, running.finish()]), whole)


def test_a_path_scored_in_pieces_scores_as_whole_and_thins_to_its_period():
    imu, truth = simulate(3)
    path = planar_by_integral('trapezoidal', imu.t, imu.accel, imu.gyro, BASELINE_METHODS['trapezoidal'](CompareConfig()))
    whole, aligned = score_path(path, truth, 10.0)
    sink = PathSink('trapezoidal', truth, 10.0, keep=False)
    for a in range(0, path.t.size, 777):
        sink.add(PlanarPath('trapezoidal', path.t[a:a + 777], path.xy[a:a + 777], path.velocity[a:a + 777],
                            path.heading[a:a + 777]))
    thinned, pieces = sink.finish()
    for name, value in whole.as_dict().items():
        other = pieces.as_dict()[name]
        assert (value is None and other is None) or np.allclose(value, other, rtol=1e-12, atol=1e-9), name
    assert whole.max_speed_mps == pytest.approx(float(np.max(path.speed)))
    assert thinned.t[-1] == path.t[-1] and np.all(np.diff(thinned.t) <= THIN_PERIOD_S + 0.05)
    assert thinned.t.size < path.t.size / 5
    first = np.searchsorted(path.t, thinned.t)
    assert np.allclose(thinned.extras['xy_aligned'], aligned[first])


def test_the_smoother_in_small_chunks_gives_the_same_path(monkeypatch):
    """The batch path and the backward pass run a chunk of samples at a time; the chunk's size changes
    nothing (a segment at 1 kHz is hundreds of thousands of samples, its pass's rows hundreds of MB)."""
    imu, _ = simulate(17)
    big, _ = planar_strapdown_smoothed(imu, EstimatorConfig())
    monkeypatch.setattr(smoothing, 'CHUNK', 1000)
    small, _ = planar_strapdown_smoothed(imu, EstimatorConfig())
    assert np.array_equal(big.t, small.t) and np.array_equal(big.velocity, small.velocity)
    assert np.array_equal(big.xy, small.xy)


def test_standing_while_the_truth_moves_is_counted_across_pieces():
    """Issue 9's bar: no stop declared while moving at 1 m/s or more. A filter that says standing for 3 s of a
    truth at 2 m/s (and for 2 s of the truth standing, which counts for nothing), given in two pieces."""
    t = np.arange(0.0, 10.0, 0.01)
    speed = np.where(t < 5.0, 2.0, 0.0)
    truth = GroundTruth(t, np.column_stack([np.cumsum(speed) * 0.01, np.zeros_like(t)]), speed, np.zeros_like(t))
    still = (t >= 2.0) & (t < 5.0) | (t >= 8.0)
    sink = PathSink('kalman_forward', truth)
    for part in (slice(0, 350), slice(350, None)):
        sink.add(PlanarPath('kalman_forward', t[part], np.zeros((t[part].size, 2)), np.zeros((t[part].size, 2)),
                            np.zeros(t[part].size), extras={'still': still[part]}))
    _, score = sink.finish()
    assert score.stood_while_moving_s == pytest.approx(3.0, abs=0.02)
    assert score_path(PlanarPath('trapezoidal', t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros(t.size)),
                      truth, 0.0)[0].stood_while_moving_s is None  # a baseline says nothing of standing
    undecodable = GroundTruth(np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.zeros(0))  # every message damaged
    sink = PathSink('kalman_forward', undecodable)
    sink.add(PlanarPath('kalman_forward', t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), np.zeros(t.size),
                        extras={'still': still}))
    assert sink.finish()[1].stood_while_moving_s is None
