"""Fuzzing: whatever goes in, a result or an ImuVelocityError comes out, never another exception.

``make test`` runs a small sample of each (``FUZZ_EXAMPLES``, 25 by default); ``make fuzz`` runs
10,000 of each. Inputs: IMU series with extreme, non-finite, repeated or shuffled values straight into
the Python API; text files (CSV, the thesis logger's format) with random lines; estimator parameter
files; MCAP and sqlite3 bag files with random bytes changed, cut or appended.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imu_velocity.analysis import compare_recording
from imu_velocity.bagio import read_recording_imu, read_recording_truth
from imu_velocity.config import CompareConfig, EstimatorConfig
from imu_velocity.parameter_files import load_config
from imu_velocity.errors import ImuVelocityError
from imu_velocity.types import GroundTruth, ImuSeries

from conftest import BAGS

EXAMPLES = int(os.environ.get('FUZZ_EXAMPLES', '25'))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=EXAMPLES <= 100,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
EXTREMES = st.sampled_from([0.0, -0.0, 1e-300, 1e20, -1e20, 1.7e308, -1.7e308, math.nan, math.inf, -math.inf])
VALUES = st.one_of(st.floats(-50.0, 50.0), EXTREMES, st.floats(allow_nan=True, allow_infinity=True))
METHODS = ('trapezoidal', 'triangles', 'kalman_thesis', 'kalman_forward', 'kalman')


def _finite_or_none(value) -> bool:
    return value is None or math.isfinite(value)


@st.composite
def series(draw) -> ImuSeries:
    n = draw(st.integers(0, 240))
    rate = draw(st.sampled_from([10.0, 40.0, 100.0, 1000.0]))
    t = np.arange(n) / rate + draw(st.sampled_from([0.0, 1.7e9]))
    accel = np.tile([0.0, 0.0, 9.81], (n, 1)) + np.random.default_rng(draw(st.integers(0, 9))).normal(0, 0.05, (n, 3))
    gyro = np.zeros((n, 3))
    for _ in range(draw(st.integers(0, 6)) if n else 0):
        i, j = draw(st.integers(0, n - 1)), draw(st.integers(0, 2))
        target = draw(st.sampled_from(['accel', 'gyro', 't']))
        value = draw(VALUES)
        if target == 'accel':
            accel[i, j] = value
        elif target == 'gyro':
            gyro[i, j] = value
        else:
            t[i] = value if draw(st.booleans()) else t[max(i - 1, 0)]  # a wild stamp or a repeated one
    return ImuSeries(t, accel, gyro, source='fuzz')


@FUZZ
@given(series(), st.sampled_from([None, 0.0, 5.0, -5.0, math.nan, 1e12]))
def test_the_python_api_gives_a_result_or_a_clear_error(s, truth_distance):
    try:
        truth = (None if truth_distance is None else
                 GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=truth_distance))
        result = compare_recording('fuzz', s, truth, CompareConfig(), EstimatorConfig(), methods=METHODS)
    except ImuVelocityError as exc:
        assert str(exc)
        return
    for score in result.scores.values():
        assert _finite_or_none(score.distance_error_pct)
    for path in result.paths.values():
        assert np.all(np.isfinite(path.xy)), path.method


LINE = st.one_of(
    st.text(max_size=40),
    st.lists(st.one_of(VALUES.map(repr), st.integers(-40000, 40000).map(str)), min_size=1, max_size=9).map(','.join),
    st.lists(st.integers(-40000, 40000).map(str), min_size=7, max_size=7).map(' '.join),
)


@FUZZ
@given(st.sampled_from(['imu.csv', 'G0A0R1.txt', 'G3A3R0.txt']), st.lists(LINE, max_size=30), st.booleans())
def test_text_input_gives_samples_or_a_clear_error(tmp_path_factory, name, lines, header):
    path = tmp_path_factory.mktemp('text') / name
    head = ['t,ax,ay,az,gx,gy,gz'] if header and name.endswith('.csv') else []
    path.write_text('\n'.join(head + lines))
    try:
        s = read_recording_imu(path)
    except ImuVelocityError as exc:
        assert str(path.name) in str(exc)
        return
    assert len(s) > 0 and np.all(np.diff(s.t) > 0)


PARAMETER = st.sampled_from(['still.window_s', 'noise.accel_noise_density', 'nhc.enabled', 'health.max_speed',
                             'smoothing.stop_duration_s', 'initial_speed', 'nope', 'still', 'zupt.velocity_sigma'])


@FUZZ
@given(st.dictionaries(PARAMETER, st.one_of(VALUES, st.text(max_size=8), st.booleans(), st.none(),
                                            st.lists(st.integers(), max_size=3)), max_size=4))
def test_parameter_values_are_taken_or_refused_clearly(overrides):
    try:
        load_config(EstimatorConfig, None, 'velocity_estimator', overrides)
    except ImuVelocityError as exc:
        assert str(exc)


BAG = next(BAGS.glob('case02*'))
BAG_BYTES = next(BAG.glob('*.mcap')).read_bytes()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(BAG_BYTES) - 1), st.binary(min_size=1, max_size=16)), max_size=4),
       st.one_of(st.none(), st.integers(0, len(BAG_BYTES))), st.binary(max_size=64))
def test_a_damaged_bag_gives_what_it_can_or_a_clear_error(tmp_path_factory, changes, cut, tail):
    path = tmp_path_factory.mktemp('bag') / 'damaged.mcap'
    path.write_bytes(_damaged(BAG_BYTES, changes, cut) + tail)
    _read_or_clear_error(path)


def _damaged(data: bytes, changes: list[tuple[int, bytes]], cut: int | None) -> bytes:
    out = bytearray(data)
    for at, junk in changes:
        out[at:at + len(junk)] = junk
    return bytes(out[:cut])


def _read_or_clear_error(path) -> None:
    """The IMU samples and truth of a damaged file, or an error naming it."""
    try:
        s = read_recording_imu(path)
    except ImuVelocityError as exc:
        assert path.name in str(exc)
        return
    assert len(s) > 0 and np.all(np.isfinite(s.accel)) and np.all(np.diff(s.t) > 0)
    try:
        truth = read_recording_truth(path)
    except ImuVelocityError as exc:
        assert path.name in str(exc)
        return
    assert truth is None or np.all(np.diff(truth.t) > 0)


def _sqlite_bag_bytes() -> bytes:
    import tempfile
    from pathlib import Path

    from imu_velocity.bagwriter import write_bag

    s = read_recording_imu(BAG)
    with tempfile.TemporaryDirectory() as folder:
        bag = write_bag(Path(folder) / 'b', ImuSeries(s.t[:2000], s.accel[:2000], s.gyro[:2000]),
                        GroundTruth(s.t[:2000:20], np.zeros((100, 2)), np.zeros(100), np.zeros(100)),
                        storage='sqlite3', compress=False)
        return next(bag.glob('*.db3')).read_bytes()


DB3_BYTES = _sqlite_bag_bytes()


@FUZZ
@given(st.lists(st.tuples(st.integers(0, len(DB3_BYTES) - 1), st.binary(min_size=1, max_size=600)), max_size=4),
       st.one_of(st.none(), st.integers(0, len(DB3_BYTES))))
def test_a_damaged_sqlite3_bag_gives_what_it_can_or_a_clear_error(tmp_path_factory, changes, cut):
    path = tmp_path_factory.mktemp('bag') / 'damaged.db3'
    path.write_bytes(_damaged(DB3_BYTES, changes, cut))
    _read_or_clear_error(path)


def test_the_sample_size_is_what_make_asks_for():
    assert EXAMPLES >= 1
    if os.environ.get('FUZZ_EXAMPLES'):
        assert EXAMPLES == int(os.environ['FUZZ_EXAMPLES'])
    else:
        pytest.skip('make fuzz sets FUZZ_EXAMPLES')
