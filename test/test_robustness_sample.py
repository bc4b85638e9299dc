"""A small sample of the robustness suite (`make robustness`, bench/robustness.py) inside `make test`."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from imu_velocity.analysis import compare_recording
from imu_velocity.config import CompareConfig, EstimatorConfig
from imu_velocity.deadreckoning import clocked_times
from imu_velocity.filter_core import R_STILL, R_T
from imu_velocity.perturbations import change_named
from imu_velocity.strapdown import StrapdownEstimator


@pytest.mark.parametrize('change', ['white_noise', 'idle_60s', 'datasheet_bias'])
def test_a_noisy_idle_or_biased_board_keeps_wid_trial04(shared_data, change, bench):
    """wid_trial04 rewritten as from a noisier board, with a minute more of idling, or with datasheet
    biases: the smoothed distance within 10 %, and no run-away speed (before issue 9: +248 %, and
    -47 % with the biases)."""
    row = bench('robustness').run_case((str(shared_data), 'wid_trial04', change, 1, None, {}))
    assert abs(row['kalman']) <= 10.0
    assert not row['diverged']


def test_the_suite_prints_its_json_last(shared_data, capsys, bench):
    suite = bench('robustness')
    assert suite.main(['--data', str(shared_data), '--drives', 'wid_trial02', '--changes', 'as_recorded',
                       '--jobs', '1']) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(last) == {'cases', 'kalman_median_pct', 'kalman_max_pct', 'forward_median_pct', 'forward_max_pct',
                         'diverged'}
    assert last['cases'] == 1 and last['kalman_max_pct'] <= 3.0


def test_a_drive_switched_on_while_moving_keeps_its_smoothed_distance(shared_data, bench):
    """wid_trial02 from halfway, moving at 4 m/s with its gyro bias of a degree per second unknown: smoothed
    within 5 % (+142 % before the moving start took its tilt from a window and the smoother ran such a drive
    again knowing the bias its first stop shows; `make moving-starts` has the rest)."""
    row = bench('robustness').run_case((str(shared_data), 'wid_trial02', 'start_at_0.5', 1, None, {}))
    assert row['initial_speed'] > 3.0
    assert abs(row['kalman']) <= 5.0


def test_a_drive_switched_on_in_a_steady_cruise_takes_no_stop_there(shared_data, bench):
    """wid_trial04 from a fifth in, a steady cruise at 3–6 m/s: its live pass's speed drifts to nothing, and a
    floor learnt from the cruise took the next minute for a stop (smoothed -80 %; later, learnt from 15 s of the
    cruise, the live pass stood 15 s at up to 4.9 m/s). Driving shakes it harder than the stop it reaches:
    smoothed within 5 %, and the live pass declares no stop while the truth moves at 1 m/s or more."""
    suite = bench('robustness')
    row = suite.run_case((str(shared_data), 'wid_trial04', 'start_at_0.2', 1, None, {}))
    assert row['initial_speed'] > 2.0
    assert abs(row['kalman']) <= 5.0 and not row['diverged']
    series, truth = suite.case_recording(shared_data, 'wid_trial04', 'start_at_0.2')
    config = replace(EstimatorConfig(), initial_speed=row['initial_speed'])
    rows = StrapdownEstimator(config).run(clocked_times(series, config), series.accel, series.gyro)
    rows = rows[np.isfinite(rows[:, R_T])]
    moving = np.interp(rows[:, R_T], truth.t, truth.speed) >= 1.0
    assert not np.any(moving & (rows[:, R_STILL] == 1.0))


def test_a_noisy_board_s_filter_that_lost_its_speed_takes_no_cruise_for_a_stop(shared_data, bench):
    """wid_trial07 with white noise as from a cheaper board: on its 100 s cruise the live pass's speed drifts from
    5 to 1 m/s, and it doubts it by 4 m/s; a smooth cruise then shakes the board as its stops do, and it stood 10.6 s
    at up to 5.9 m/s (the smoother's forward pass too, which pulled the smoothed distance to -17 %). A filter that
    does not know its speed to within still.max_speed takes a stop only where the window is clearly still; and
    a pull-away ends its standstill before it reaches 1.5 m/s. Smoothed within 5 %, and the live pass declares
    no stop while the truth moves at 1 m/s or more."""
    suite = bench('robustness')
    row = suite.run_case((str(shared_data), 'wid_trial07', 'white_noise', 1, None, {}))
    assert abs(row['kalman']) <= 5.0 and not row['diverged']
    assert row['kalman_forward_stood_while_moving_s'] == 0.0


def test_a_noisy_board_switched_on_while_driving_is_smoothed_no_worse_than_live(shared_data, bench):
    """wid_trial07 from 0.6 in with white noise as from a cheaper board: with no still start it has no floor,
    sees no stop (the last one is short), and the smoother's segment is its forward pass alone. That pass went
    without the moving start's level prior (the smoother's passes are told the gyro bias by a stop, but none
    came) and reached 44 m/s (+559 %); it is run again as the live filter runs."""
    suite = bench('robustness')
    series, truth = suite._load(shared_data, 'wid_trial07')
    rng = np.random.default_rng([7, suite.CAR_DRIVES.index('wid_trial07'), 99])
    for change in ('start_at_0.6', 'white_noise'):
        series, truth = change_named(change)(series, truth, rng)
    config = replace(EstimatorConfig(), initial_speed=round(float(truth.speed[0]), 2))
    result = compare_recording('wid_trial07', series, truth, CompareConfig(), config,
                               methods=('kalman', 'kalman_forward'), keep_paths=False)
    smoothed, live = result.scores['kalman'], result.scores['kalman_forward']
    assert smoothed.max_speed_mps < 2.0 * float(np.max(truth.speed)) + 5.0
    assert abs(smoothed.distance_error_pct) <= abs(live.distance_error_pct) + 10.0
