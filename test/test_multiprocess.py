"""Separate processes over real DDS (loopback discovery, this run's own domain)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from imu_velocity.bagio import list_topics, read_imu
from imu_velocity.config import EstimatorConfig
from imu_velocity.deadreckoning import planar_strapdown
from imu_velocity.nodes.common import EXECUTOR_ENV
from imu_velocity.types import path_length

from conftest import BAGS

BIN = Path(sys.executable).parent
CASE = BAGS / 'case04_curve_asphalt_fast_low'


def start(args, log):
    env = dict(os.environ)
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env)


def stop(proc, sig=signal.SIGINT, timeout=10.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def wait_for(path: Path, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            return True
        time.sleep(0.05)
    return False


def test_replay_parity_over_dds(isolated_ros, tmp_path):
    """driver (bag replay) -> estimator -> collector: three processes, the odometry equals the offline result."""
    imu = read_imu(CASE)
    result = tmp_path / 'odom.npz'
    log = open(tmp_path / 'nodes.log', 'w')
    collector = start([sys.executable, str(Path(__file__).with_name('dds_collector.py')), str(result),
                       str(len(imu)), '120'], log)
    # odometry kept 10000 deep at the estimator: a collector that stalls for 100 samples loses none
    estimator = start([str(BIN / 'velocity_estimator'), '--ros-args', '-p', 'reliable:=true', '-p', 'queue_depth:=10000'],
                      log)
    driver = None
    try:
        # the whole chain must be matched before the replay starts, or the first samples are lost
        assert wait_for(Path(str(result) + '.ready'), 30), 'estimator not discovered by the collector'
        time.sleep(1.0)
        driver = start([str(BIN / 'imu_driver'), '--ros-args', '-p', 'source:=bag', '-p', f'bag.path:={CASE}',
                        '-p', 'bag.rate:=10.0', '-p', 'reliable:=true', '-p', 'bag.wait_for_subscribers:=1',
                        '-p', 'bag.restamp:=false'], log)
        collector.wait(timeout=150)
    finally:
        for proc in (driver, estimator, collector):
            if proc is not None:
                stop(proc)
        log.close()
    saved = np.load(result)
    rows = saved['rows']
    # reliable DDS at 1.2 kHz is not lossless on Fast DDS (ros2/rmw_fastrtps#338: a message in a few thousand
    # goes missing under load, seen here once in a full suite); the chain must lose no more than that
    assert len(imu) - 6 <= len(rows) <= len(imu), f'{len(rows)} of {len(imu)} odometry messages arrived'
    if saved['tf_available']:  # make test puts the tf2_msgs overlay on the path
        # /tf is keep-last 100 at the estimator, as tf2_ros has it (the collector keeps all it receives): a busy
        # machine may lose a few; those that come are the odometry's
        tf = saved['tf']
        assert len(tf) >= 0.95 * len(rows), f"{len(tf)} of {len(rows)} transforms arrived"
        at = {row[0]: tuple(row[1:]) for row in rows}
        answered = [(stamp, x, y) for stamp, x, y in tf if stamp in at]
        assert len(answered) >= len(tf) - 6 and all(at[stamp] == (x, y) for stamp, x, y in answered)
        assert list(saved['static']) == ['base_link>imu_link']
    else:
        assert os.environ.get('IMU_VELOCITY_REQUIRE_TF2') != '1', 'tf2_msgs not importable in the collector'
    def sample_of(stamps: np.ndarray) -> np.ndarray:
        return np.searchsorted(imu.t, stamps - 1e-6)

    # every odometry message answers one IMU sample, in order
    matched = sample_of(rows[:, 0])
    assert np.all(np.diff(matched) > 0) and matched[-1] < len(imu)
    np.testing.assert_allclose(rows[:, 0], imu.t[matched], atol=1e-6)
    # the offline filter over the samples the estimator took (a sample lost on the way changes the path by
    # tenths of a percent: the filter integrates over the longer step); one answered on /tf was taken
    taken = np.zeros(len(imu), dtype=bool)
    taken[matched] = True
    if saved['tf_available'] and len(saved['tf']):
        taken[sample_of(saved['tf'][:, 0])] = True
    offline, _ = planar_strapdown(replace(imu, t=imu.t[taken], accel=imu.accel[taken], gyro=imu.gyro[taken],
                                          stamp_ns=None if imu.stamp_ns is None else imu.stamp_ns[taken]),
                                  EstimatorConfig())
    xy = rows[:, 1:3]
    assert path_length(xy) == pytest.approx(path_length(offline.xy), rel=1e-3)
    np.testing.assert_allclose(xy[-1], offline.xy[-1], atol=1e-3 * offline.distance)


def test_run_records_and_sigterm_closes_the_bag(isolated_ros, tmp_path):
    out = tmp_path / 'live'
    log = open(tmp_path / 'run.log', 'w')
    proc = start([str(BIN / 'imu-velocity'), 'run', '--record', str(out), '-p', 'imu_driver:source:=sim',
                  '-p', 'imu_driver:sim.case:=2', '-p', 'imu_driver:bag.rate:=5.0'], log)
    try:
        deadline = time.monotonic() + 30
        partial = tmp_path / 'live.partial'
        while time.monotonic() < deadline and not partial.exists():
            time.sleep(0.1)
        time.sleep(3.0)
    finally:
        code = stop(proc, signal.SIGTERM)
        log.close()
    assert code == 0, (tmp_path / 'run.log').read_text()
    assert out.exists() and not (tmp_path / 'live.partial').exists()
    topics = {t.name: t.count for t in list_topics(out)}
    assert topics['/imu/data_raw'] > 100 and topics['/odom'] > 100
    assert len(read_imu(out)) == topics['/imu/data_raw']


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_sigint_delivers_the_last_smoothed_path(isolated_ros, tmp_path, monkeypatch, executor):
    """The estimator in its own process, smoothing live: SIGINT ends it cleanly (exit 0, no traceback,
    no rosout error) after it has published the smoothed path up to the drive's last sample; on either
    executor (IMU_VELOCITY_EXECUTOR)."""
    from nav_msgs.msg import Path as PathMsg
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    imu = read_imu(CASE)
    node = isolated_ros.node('path_listener')
    paths = []
    node.create_subscription(PathMsg, 'smoothed/path', paths.append, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    log_path = tmp_path / 'nodes.log'
    log = open(log_path, 'w')
    monkeypatch.setenv(EXECUTOR_ENV, executor)
    estimator = start([str(BIN / 'velocity_estimator'), '--ros-args', '-p', 'reliable:=true',
                       '-p', 'smoothing.live:=true'], log)
    driver = None
    try:
        assert isolated_ros.spin_until(lambda: node.count_publishers('smoothed/path') > 0, timeout=30)
        driver = start([str(BIN / 'imu_driver'), '--ros-args', '-p', 'source:=bag', '-p', f'bag.path:={CASE}',
                        '-p', 'bag.rate:=10.0', '-p', 'reliable:=true', '-p', 'bag.wait_for_subscribers:=1',
                        '-p', 'bag.restamp:=false'], log)
        assert driver.wait(timeout=120) == 0, 'the driver did not end with its replay'
        time.sleep(2.0)  # the last samples through the estimator
        code = stop(estimator, signal.SIGINT, timeout=30)
        assert isolated_ros.spin_until(
            lambda: paths and paths[-1].poses[-1].header.stamp.sec + paths[-1].poses[-1].header.stamp.nanosec * 1e-9
            > imu.t[-1] - 0.2, timeout=10), 'the final smoothed path did not arrive'
    finally:
        for proc in (driver, estimator):
            if proc is not None:
                stop(proc)
        log.close()
    text = log_path.read_text()
    assert code == 0, text
    assert 'Traceback' not in text and 'Failed to publish log message to rosout' not in text, text


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_starting_up_ends_quietly(isolated_ros, tmp_path, sig):
    log_path = tmp_path / 'node.log'
    ready = tmp_path / 'ready'
    os.environ['IMU_VELOCITY_SIGNALS_READY'] = str(ready)
    try:
        with open(log_path, 'w') as log:
            proc = start([str(BIN / 'velocity_estimator')], log)
            assert wait_for(ready, 30)
            time.sleep(0.05)  # still importing rclpy and numpy (that takes a second or more)
            code = stop(proc, sig)
    finally:
        del os.environ['IMU_VELOCITY_SIGNALS_READY']
    text = log_path.read_text()
    assert code in (0, 128 + sig), text
    assert 'Traceback' not in text, text


@pytest.mark.parametrize('value,expected', [('time_jump_reset_s:=-5.0', 'out of range'),
                                            ('still.window_s:=abc', "expecting type 'DOUBLE'"),
                                            ('queue_depth:=0', 'out of range')])
def test_a_bad_parameter_at_start_up_is_one_line_naming_it(isolated_ros, tmp_path, value, expected):
    out = subprocess.run([str(BIN / 'velocity_estimator'), '--ros-args', '-p', value], capture_output=True,
                         text=True, timeout=60, env=dict(os.environ))
    lines = (out.stdout + out.stderr).strip().splitlines()
    assert out.returncode == 1 and len(lines) == 1, lines
    assert expected in lines[0] and value.split(':=')[0] in lines[0]


def test_an_unknown_executor_is_one_line_naming_it():
    out = subprocess.run([str(BIN / 'velocity_estimator')], capture_output=True, text=True, timeout=60,
                         env={**os.environ, EXECUTOR_ENV: 'multi'})
    lines = (out.stdout + out.stderr).strip().splitlines()
    assert out.returncode == 1 and len(lines) == 1 and EXECUTOR_ENV in lines[0] and 'multi' in lines[0], lines


@pytest.mark.parametrize('seed', range(4))
def test_a_signal_at_any_moment_ends_a_node_cleanly(isolated_ros, tmp_path, seed):
    """SIGINT or SIGTERM at a random moment of a node's life (start-up, spinning, with input or without):
    a clean exit, no traceback, no rosout error."""
    rng = np.random.default_rng(seed)
    sig = (signal.SIGINT, signal.SIGTERM)[seed % 2]
    exe = ('velocity_estimator', 'imu_driver', 'integration_comparison', 'velocity_estimator')[seed]
    log_path = tmp_path / 'node.log'
    with open(log_path, 'w') as log:
        proc = start([str(BIN / exe), '--ros-args', '-p', 'reliable:=true'], log)
        time.sleep(float(rng.uniform(0.2, 4.0)))
        code = stop(proc, sig, timeout=20)
    text = log_path.read_text()
    assert code in (0, 128 + sig), text
    assert 'Traceback' not in text and 'Failed to publish log message' not in text, text
