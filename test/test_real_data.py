"""The real drives of ../shared/data (skipped when absent): every format reads, compare runs."""
from __future__ import annotations

import json

import pytest

from imu_velocity.bagio import read_imu, read_recording_imu, read_recording_truth, read_truth
from imu_velocity.cli import main

RECORDINGS = {'rtklib_drive0708': 54858, 'wid_trial02': 16178, 'wid_trial04': 16973, 'wid_trial06': 11033,
              'kitti_0001': 108, 'rl_jackal_test2': 3061}


@pytest.mark.parametrize('name', sorted(RECORDINGS))
def test_reads_every_recording(shared_data, name):
    imu = read_imu(shared_data / name)
    assert len(imu) == RECORDINGS[name]
    assert 9.0 < abs(imu.accel[:, 2].mean()) < 10.5
    truth = read_truth(shared_data / name)
    assert truth is not None and truth.distance > 50


def test_thesis_format_log_matches_its_bag(shared_data):
    txt = shared_data / 'thesis_format' / 'G0A0R1.txt'
    log = read_recording_imu(txt)
    bag = read_imu(shared_data / 'rtklib_drive0708')
    assert len(log) == len(bag)
    assert abs(log.accel - bag.accel).max() < 0.01
    assert read_recording_truth(txt).distance == pytest.approx(4050.8)


def test_compare_on_a_real_drive(shared_data, tmp_path):
    assert main(['compare', str(shared_data / 'wid_trial02'), '--out', str(tmp_path), '--no-figures']) == 0
    bag = json.loads((tmp_path / 'summary.json').read_text())['bags'][0]
    assert bag['truth']['distance_m'] == pytest.approx(526.4, abs=0.5)
    methods = bag['methods']
    # the causal filter with stops and constraints beats plain double integration by far
    forward = methods['kalman_forward']['distance_error_pct']
    assert abs(forward) < abs(methods['trapezoidal']['distance_error_pct']) / 3
    # the issue-4 bar, met once the final stop has smoothed the drive
    kalman = methods['kalman']
    assert abs(kalman['distance_error_pct']) <= 3.0
    assert abs(kalman['distance_error_pct']) * 10 <= abs(methods['trapezoidal']['distance_error_pct'])
    assert kalman['end_error_m'] <= 0.05 * bag['truth']['distance_m']
