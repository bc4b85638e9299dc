from __future__ import annotations

import errno
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu

from imu_velocity.calibration import StillCalibration
from imu_velocity.emulator import EmulatedMpu6050
from imu_velocity.nodes.common import imu_qos
from imu_velocity.nodes.driver import ImuDriverNode
from imu_velocity.types import GRAVITY

from conftest import BAGS


def collect(ros, topic='imu/data_raw', reliable=False, depth=1000):
    got = []
    helper = ros.node('collector')
    helper.create_subscription(Imu, topic, got.append, imu_qos(reliable, depth))
    return got


def params(**values):
    return [Parameter(k.replace('__', '.'), value=v) for k, v in values.items()]


def still_tilted(_t):
    return np.array([0.3, -0.2, GRAVITY + 0.1]), np.radians([0.5, -0.4, 0.2]), 28.0


def test_i2c_publishes_si_values_with_covariances(ros):
    emu = EmulatedMpu6050(still_tilted)
    got = collect(ros)
    driver = ros.add(ImuDriverNode(lambda: emu, context=ros.context, parameter_overrides=params(
        source='i2c', i2c__accel_range_code=1, i2c__gyro_range_code=2, i2c__sample_rate_hz=200.0,
        frame_id='imu_link')))
    assert ros.spin_until(lambda: len(got) >= 20)
    msg = got[-1]
    assert msg.header.frame_id == 'imu_link'
    assert msg.orientation_covariance[0] == -1.0
    np.testing.assert_allclose([msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z],
                               [0.3, -0.2, GRAVITY + 0.1], atol=GRAVITY / 8192)
    np.testing.assert_allclose([msg.angular_velocity.z], np.radians([0.2]), atol=np.radians(1 / 32.8))
    assert msg.linear_acceleration_covariance[0] > 0 and msg.angular_velocity_covariance[8] > 0
    assert msg.linear_acceleration_covariance[1] == 0.0
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
    assert np.all(np.diff(stamps) > 0)
    assert driver.i2c.status.errors == 0


def test_i2c_faults_are_survived_and_reported(ros):
    emu = EmulatedMpu6050(still_tilted)
    got = collect(ros)
    diags = []
    ros.node('diag').create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    driver = ros.add(ImuDriverNode(lambda: emu, context=ros.context, parameter_overrides=params(
        source='i2c', i2c__sample_rate_hz=200.0, i2c__retry_initial_s=0.02, i2c__retry_max_s=0.1)))
    assert ros.spin_until(lambda: len(got) >= 5)
    emu.fail_next(3, errno.EIO)
    emu.unplug()
    ros.spin_until(lambda: driver.i2c.status.errors >= 4, timeout=5)
    assert driver.i2c.status.errors >= 4
    n = len(got)
    emu.plug()
    assert ros.spin_until(lambda: len(got) >= n + 20, timeout=10), 'publishing did not resume'
    assert ros.spin_until(lambda: any(kv.key == 'i2c_errors' and int(kv.value) >= 4
                                      for d in diags for kv in d.status[0].values), timeout=3)


def test_still_start_calibration_is_saved_and_loaded(ros, tmp_path):
    emu = EmulatedMpu6050(still_tilted)
    cal_file = tmp_path / 'cal.yaml'
    got = collect(ros)
    ros.add(ImuDriverNode(lambda: emu, context=ros.context, parameter_overrides=params(
        source='i2c', i2c__sample_rate_hz=200.0, i2c__calibrate_on_start=True, i2c__calibration_seconds=0.2,
        i2c__calibration_file=str(cal_file))))
    assert ros.spin_until(lambda: len(got) >= 5)
    a = got[-1].linear_acceleration
    np.testing.assert_allclose([a.x, a.y, a.z], [0.0, 0.0, GRAVITY], atol=0.01)
    cal = StillCalibration.load(cal_file)
    np.testing.assert_allclose(cal.gyro_bias, np.radians([0.5, -0.4, 0.2]), atol=np.radians(0.01))


def test_bag_replay_is_fast_and_keeps_recorded_stamps(isolated_ros, tmp_path):
    """A lossless replay as fast as it goes, received in another process (within one process Fast DDS
    lost the tail of such a burst now and then, between participants too): every message, the recorded
    stamps exactly."""
    import subprocess
    import sys

    from imu_velocity import bagio

    bag = BAGS / 'case02_straight_asphalt_fast_low'
    recorded = bagio._read_imu_objects(bag, None).stamp_ns
    result = tmp_path / 'imu.npz'
    collector = subprocess.Popen([sys.executable, str(Path(__file__).with_name('dds_collector.py')), str(result),
                                  str(len(recorded)), '60', 'imu/data_raw'])
    try:
        driver = isolated_ros.add(ImuDriverNode(context=isolated_ros.context, parameter_overrides=params(
            source='bag', bag__path=str(bag), bag__rate=0.0, reliable=True, queue_depth=10000,
            bag__restamp=False, bag__wait_for_subscribers=1)))  # lossless: none before the match
        assert isolated_ros.spin_until(lambda: driver.finished, timeout=60)
        assert collector.wait(timeout=70) == 0
    finally:
        if collector.poll() is None:
            collector.kill()
    got = np.load(result)['stamp_ns']
    assert len(got) == len(driver.replay.series) and len(got) > 5000
    assert got[0] * 1e-9 == pytest.approx(driver.replay.series.t[0])
    assert list(got) == list(recorded)  # exact, in order


def test_replay_stamps_on_the_node_clock_and_takes_its_speed_live(ros):
    """By default a replay is stamped on the node's clock with the recorded spacing (TF and RViz take
    recorded stamps for the past); bag.rate set while it plays changes its speed from then on."""
    import time

    got = collect(ros, reliable=True)
    driver = ros.add(ImuDriverNode(context=ros.context, parameter_overrides=params(
        source='bag', bag__path=str(BAGS / 'case02_straight_asphalt_fast_low'), bag__rate=1.0, reliable=True,
        queue_depth=1000)))
    assert ros.spin_until(lambda: len(got) >= 100, timeout=10)
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got[:100]])
    assert abs(stamps[-1] - time.time()) < 2.0
    recorded = driver.replay.series.t[:100]
    np.testing.assert_allclose(np.diff(stamps), np.diff(recorded), atol=1e-6)
    n, start = len(got), time.monotonic()
    assert ros.spin_until(lambda: len(got) >= n + 100, timeout=10)
    slow = (len(got) - n) / (time.monotonic() - start)
    assert driver.set_parameters([Parameter('bag.rate', value=10.0)])[0].successful
    n, start = len(got), time.monotonic()
    assert ros.spin_until(lambda: len(got) >= n + 1000, timeout=10)
    assert (len(got) - n) / (time.monotonic() - start) > 4 * slow
    late = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got])
    assert np.all(np.diff(late) > 0)


def test_sim_source_and_invalid_parameter_is_refused(ros):
    got = collect(ros)
    driver = ros.add(ImuDriverNode(context=ros.context, parameter_overrides=params(
        source='sim', sim__case=4, bag__rate=50.0)))
    assert ros.spin_until(lambda: len(got) >= 50)
    result = driver.set_parameters([Parameter('i2c.accel_range_code', value=7)])[0]
    assert not result.successful and 'out of range' in result.reason
    result = driver.set_parameters([Parameter('source', value='i2c')])[0]
    assert not result.successful  # read-only once running
    assert driver.set_parameters([Parameter('bag.rate', value=2.0)])[0].successful


def test_missing_bag_path_is_a_clear_error(ros):
    from imu_velocity.errors import ConfigError

    with pytest.raises(ConfigError, match='bag.path is required'):
        ImuDriverNode(context=ros.context, parameter_overrides=params(source='bag'))


def _transition(ros, helper, transition_id):
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    client = helper.create_client(ChangeState, '/imu_driver/change_state')
    return ros.call(client, ChangeState.Request(transition=Transition(id=transition_id))).success


def _state(ros, helper):
    from lifecycle_msgs.srv import GetState

    client = helper.create_client(GetState, '/imu_driver/get_state')
    return ros.call(client, GetState.Request()).current_state.label


def test_the_lifecycle_driver_publishes_only_while_active(ros):
    """configure -> activate -> deactivate -> activate -> cleanup, over the lifecycle services."""
    from lifecycle_msgs.msg import Transition

    from imu_velocity.nodes.driver import LifecycleImuDriverNode

    got = collect(ros, reliable=True)
    helper = ros.node('lifecycle_manager')
    ros.add(LifecycleImuDriverNode(context=ros.context, parameter_overrides=params(
        source='bag', bag__path=str(BAGS / 'case02_straight_asphalt_fast_low'), bag__rate=2.0, reliable=True,
        queue_depth=1000)))
    assert _state(ros, helper) == 'unconfigured'
    assert _transition(ros, helper, Transition.TRANSITION_CONFIGURE) and _state(ros, helper) == 'inactive'
    ros.spin_until(lambda: False, timeout=0.5)
    assert not got  # configured, not active: nothing published
    assert _transition(ros, helper, Transition.TRANSITION_ACTIVATE) and _state(ros, helper) == 'active'
    assert ros.spin_until(lambda: len(got) > 100, timeout=10)
    assert _transition(ros, helper, Transition.TRANSITION_DEACTIVATE)
    ros.spin_until(lambda: False, timeout=0.3)
    paused = len(got)
    ros.spin_until(lambda: False, timeout=0.5)
    assert len(got) == paused
    assert _transition(ros, helper, Transition.TRANSITION_ACTIVATE)
    assert ros.spin_until(lambda: len(got) > paused + 100, timeout=10)
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got])
    assert np.all(np.diff(stamps) > 0)
    assert _transition(ros, helper, Transition.TRANSITION_DEACTIVATE)
    assert _transition(ros, helper, Transition.TRANSITION_CLEANUP) and _state(ros, helper) == 'unconfigured'


def test_a_lifecycle_driver_whose_source_cannot_open_fails_configure(ros):
    from lifecycle_msgs.msg import Transition

    from imu_velocity.nodes.driver import LifecycleImuDriverNode

    helper = ros.node('lifecycle_manager_2')
    ros.add(LifecycleImuDriverNode(context=ros.context, parameter_overrides=params(
        source='bag', bag__path='/no/such/bag')))
    assert not _transition(ros, helper, Transition.TRANSITION_CONFIGURE)
    assert _state(ros, helper) == 'unconfigured'
