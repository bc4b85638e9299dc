from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from imu_velocity.config import EstimatorConfig
from imu_velocity.conversions import imu_to_msg, seconds_to_stamp, stamp_to_seconds
from imu_velocity.deadreckoning import planar_strapdown, planar_strapdown_smoothed
from imu_velocity.nodes.common import imu_qos
from imu_velocity.nodes.estimator import VelocityEstimatorNode
from imu_velocity.simulator import drawn, simulate
from imu_velocity.types import ImuSeries


@pytest.fixture
def rig(ros):
    est = ros.add(VelocityEstimatorNode(context=ros.context, parameter_overrides=[
        Parameter('reliable', value=True), Parameter('queue_depth', value=100),
        Parameter('smoothing.live', value=True)]))
    helper = ros.node('helper')
    odom, twist, diags = [], [], []
    helper.create_subscription(Odometry, 'odom', odom.append, imu_qos(True, 100))
    helper.create_subscription(TwistWithCovarianceStamped, 'velocity', twist.append, imu_qos(True, 100))
    helper.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(True, 100))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    return est, helper, pub, odom, twist, diags


def as_sent(series: ImuSeries) -> ImuSeries:
    """The series with the stamps the node reads (seconds from sec and nanosec): on millisecond stamps a
    window test can tie, and the float the node reads must be the one the offline run gets."""
    t = np.array([stamp_to_seconds(seconds_to_stamp(float(t))) for t in series.t])
    return ImuSeries(t, series.accel, series.gyro)


def send(pub, series, start=0, stop=None, received=None, ahead=50):
    """Publish samples ``start:stop``; with ``received`` (a count of what came back), never more than
    ``ahead`` beyond it: a reader's queue (depth 100) overflows if the estimator falls behind on a busy
    machine, and the test would lose samples it waits for."""
    import time

    base = received() if received is not None else 0
    for n, i in enumerate(range(start, stop if stop is not None else len(series))):
        deadline = time.monotonic() + 10.0
        while received is not None and n - (received() - base) > ahead and time.monotonic() < deadline:
            time.sleep(0.001)
        pub.publish(imu_to_msg(series.t[i], series.accel[i], series.gyro[i], 'imu_link', 1e-4, 1e-6))


def test_odometry_matches_the_offline_estimator(ros, rig):
    est, _, pub, odom, twist, _ = rig
    imu, _ = simulate(4, rate_hz=50.0)
    send(pub, imu, received=lambda: min(len(odom), len(twist)))
    assert ros.spin_until(lambda: len(odom) == len(imu) and len(twist) == len(imu), timeout=60)
    offline, _ = planar_strapdown(as_sent(imu), EstimatorConfig())
    last = odom[-1]
    assert last.header.frame_id == 'odom' and last.child_frame_id == 'base_link'
    sent = [imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 0, 0).header.stamp for i in range(len(imu))]
    assert [m.header.stamp for m in odom] == sent and [m.header.stamp for m in twist] == sent  # exact
    assert (last.pose.pose.position.x, last.pose.pose.position.y) == pytest.approx(tuple(offline.xy[-1]), abs=1e-6)
    yaw = 2 * math.atan2(last.pose.pose.orientation.z, last.pose.pose.orientation.w)
    assert yaw == pytest.approx(offline.heading[-1], abs=1e-6)
    cov = np.array(last.pose.covariance).reshape(6, 6)
    assert cov[0, 0] > 0 and cov[5, 5] > 0 and np.allclose(cov, cov.T)
    tcov = np.array(twist[-1].twist.covariance).reshape(6, 6)
    assert tcov[0, 0] > 0 and tcov[5, 5] > 0


def test_the_drive_is_smoothed_stop_by_stop_as_it_comes(ros, rig):
    """smoothed/path: a segment each time the vehicle drives off after a stop, the rest when the
    node closes; it is the path ``imu-velocity compare`` reports as ``kalman``."""
    est, helper, pub, odom, _, _ = rig
    paths = []
    helper.create_subscription(Path, 'smoothed/path', paths.append,
                               QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    # a flat road (a car park loop), so the second leg starts on the ground the first ended on
    leg, _ = simulate(4, rate_hz=50.0, car=dataclasses.replace(drawn(4)[0], grade_std=0.0))
    # the drive, then the same drive again from where it stopped (one sensor, one stop between)
    imu = ImuSeries(np.concatenate([leg.t, leg.t + leg.t[-1] + 0.02]), np.concatenate([leg.accel, leg.accel]),
                    np.concatenate([leg.gyro, leg.gyro]))
    send(pub, imu, stop=len(leg), received=lambda: len(odom))
    assert ros.spin_until(lambda: len(odom) == len(leg), timeout=60)
    assert not paths  # standing, not yet driven off: nothing smoothed
    send(pub, imu, start=len(leg), received=lambda: len(odom))
    assert ros.spin_until(lambda: len(paths) == 1, timeout=60)
    assert paths[0].header.frame_id == 'odom'
    # it ends where the second leg drives off (the stop runs on through that leg's still start)
    assert leg.t[-1] < stamp_to_seconds(paths[0].poses[-1].header.stamp) < leg.t[-1] + 7.0
    assert ros.spin_until(lambda: len(odom) == len(imu), timeout=60)
    est.close()
    assert ros.spin_until(lambda: len(paths) == 2, timeout=30)
    offline, _ = planar_strapdown_smoothed(as_sent(imu), EstimatorConfig())
    last = paths[-1]
    end = last.poses[-1].pose.position
    assert (end.x, end.y) == pytest.approx(tuple(offline.xy[-1]), abs=1e-6)
    assert len(last.poses) == pytest.approx(imu.duration / 0.1, abs=3)


def test_bad_samples_are_counted_and_never_published(ros, rig):
    est, _, pub, odom, _, _ = rig
    imu, _ = simulate(1, rate_hz=50.0)
    send(pub, imu, 0, 200)
    assert ros.spin_until(lambda: len(odom) == 200)
    bad = imu_to_msg(imu.t[200], [math.nan, 0, 9.8], [0, 0, 0], 'imu_link', 0, 0)
    pub.publish(bad)
    pub.publish(imu_to_msg(imu.t[190], imu.accel[190], imu.gyro[190], 'imu_link', 0, 0))  # slightly back in time
    send(pub, imu, 201, 260)
    assert ros.spin_until(lambda: len(odom) == 259)
    counters = est.estimator.counters
    assert counters.bad_values == 1 and counters.nonpositive_dt == 1
    assert all(np.isfinite(m.pose.pose.position.x) for m in odom)
    assert est.resets == 0


def test_reset_service_and_backward_time_jump(ros, rig):
    est, helper, pub, odom, _, _ = rig
    imu, _ = simulate(2, rate_hz=50.0)
    send(pub, imu, 0, 150)  # 3 s: calibrated, still standing
    assert ros.spin_until(lambda: len(odom) == 150)
    assert est.estimator.initialised and est.last_still
    client = helper.create_client(Trigger, '/velocity_estimator/reset')
    response = ros.call(client, Trigger.Request())
    assert response.success and not est.estimator.initialised  # standing: calibrates again
    send(pub, imu, 150, 700)
    assert ros.spin_until(lambda: len(odom) == 700)
    send(pub, imu, 0, 10)  # a bag that loops: the stamps jump back 12 s
    assert ros.spin_until(lambda: est.resets == 2)


def test_parameters_validated_on_set(ros, rig):
    est = rig[0]
    bad = est.set_parameters([Parameter('zupt.velocity_sigma', value=-1.0)])[0]
    assert not bad.successful and 'out of range' in bad.reason
    wrong_type = est.set_parameters([Parameter('nhc.enabled', value=3)])[0]
    assert not wrong_type.successful
    assert not est.set_parameters([Parameter('frame_id', value='map')])[0].successful  # read-only
    assert est.set_parameters([Parameter('still.accel_std', value=0.3)])[0].successful
    assert est.estimator.still_detector.config.accel_std == 0.3
    assert est.config.still.accel_std == 0.3
    assert not est.set_parameters([Parameter('time_jump_reset_s', value=-5.0)])[0].successful


def test_diagnostics_report_counters(ros, rig):
    diags = rig[5]
    assert ros.spin_until(lambda: len(diags) > 0, timeout=3)
    keys = {kv.key for kv in diags[-1].status[0].values}
    assert {'samples', 'gaps', 'bad_values', 'zupt_updates', 'gated_nhc', 'spikes_clipped', 'saturated'} <= keys


def _status(diags):
    status = diags[-1].status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def test_diagnostics_recover_count_over_resets_and_see_a_stalled_input(ros, rig):
    """One bad sample warns for one period, not forever; counters survive a reset; arrival rate
    beside stamp rate; no input for longer than stale_after_s is a warning that clears with input."""
    from diagnostic_msgs.msg import DiagnosticStatus

    est, helper, pub, odom, _, diags = rig
    imu, _ = simulate(2, rate_hz=50.0)
    send(pub, imu, 0, 300)
    pub.publish(imu_to_msg(imu.t[300], np.array([np.nan, 0.0, 9.8]), imu.gyro[300], 'imu_link', 1e-4, 1e-6))
    assert ros.spin_until(lambda: est.estimator.counters.bad_values == 1)
    n = len(diags)
    assert ros.spin_until(lambda: len(diags) > n, timeout=3)
    level, message, values = _status(diags)
    assert level == DiagnosticStatus.WARN and 'bad samples' in message
    assert float(values['input_rate_hz']) > 0 and float(values['stamp_rate_hz']) == pytest.approx(50.0, rel=0.05)
    n = len(diags)
    send(pub, imu, 301, 400)
    assert ros.spin_until(lambda: any(d.status[0].level == DiagnosticStatus.OK for d in diags[n:]), timeout=4)
    est._reset()
    send(pub, imu, 400, 420)
    assert ros.spin_until(lambda: len(odom) >= 419)
    n = len(diags)
    assert ros.spin_until(lambda: len(diags) > n, timeout=3)
    values = _status(diags)[2]
    assert int(values['bad_values']) == 1 and int(values['samples']) >= 419
    assert values['input_lost'] == '0'  # the logger's uneven timing is not taken for lost messages
    n = len(diags)
    send(pub, imu, 440, 460)  # samples 420..439 never arrive
    assert ros.spin_until(lambda: any('lost on the way' in d.status[0].message for d in diags[n:]), timeout=4)
    assert int(_status(diags)[2]['input_lost']) >= 19
    # nothing comes for longer than stale_after_s (1 s)
    assert ros.spin_until(lambda: 'no IMU input for' in _status(diags)[1], timeout=5)
    assert _status(diags)[0] == DiagnosticStatus.WARN
    n = len(diags)
    send(pub, imu, 460, 510)
    assert ros.spin_until(lambda: any(d.status[0].level == DiagnosticStatus.OK for d in diags[n:]), timeout=4)


def test_speed_aiding_topic(ros):
    est = ros.add(VelocityEstimatorNode(context=ros.context, parameter_overrides=[
        Parameter('reliable', value=True), Parameter('aiding.speed_topic', value='wheel/odom')]))
    helper = ros.node('aider')
    imu_pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(True, 100))
    speed_pub = helper.create_publisher(Odometry, 'wheel/odom', 10)
    assert ros.spin_until(lambda: imu_pub.get_subscription_count() > 0 and speed_pub.get_subscription_count() > 0)
    imu, truth = simulate(2, rate_hz=50.0)
    for i in range(len(imu)):
        imu_pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 1e-4, 1e-6))
        if i % 5 == 0 and i > 200:  # a wheel reading every 0.1 s, once the IMU before it is in
            assert ros.spin_until(lambda: est.estimator.counters.samples >= i + 1, timeout=10)
            wheel = Odometry()
            wheel.twist.twist.linear.x = float(np.interp(imu.t[i], truth.t, truth.speed))
            speed_pub.publish(wheel)
    assert ros.spin_until(lambda: est.estimator.counters.speed_updates > 100, timeout=60)


def test_outputs_reach_default_and_best_effort_subscribers(ros):
    """Odometry and velocity are reliable whatever the input side is: a default-QoS subscriber (Nav2,
    robot_localization) and a sensor-data one both get every message."""
    ros.add(VelocityEstimatorNode(context=ros.context))
    helper = ros.node('qos_helper')
    reliable, best_effort, twist = [], [], []
    helper.create_subscription(Odometry, 'odom', reliable.append, 10)
    helper.create_subscription(Odometry, 'odom', best_effort.append, imu_qos(False, 10))
    helper.create_subscription(TwistWithCovarianceStamped, 'velocity', twist.append, 10)
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(False, 10))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    imu, _ = simulate(4, rate_hz=50.0)
    for i in range(300):
        pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 1e-4, 1e-6))
        ros.spin_until(lambda: False, timeout=0.005)
    assert ros.spin_until(lambda: len(reliable) >= 250 and len(best_effort) >= 250 and len(twist) >= 250,
                          timeout=30)


def test_still_is_latched_for_a_late_subscriber(ros):
    ros.add(VelocityEstimatorNode(context=ros.context))
    helper = ros.node('still_helper')
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(False, 10))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    imu, _ = simulate(4, rate_hz=50.0)
    for i in range(50):  # the still start: one 'still' message, then nothing until it changes
        pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 1e-4, 1e-6))
        ros.spin_until(lambda: False, timeout=0.005)
    ros.spin_until(lambda: False, timeout=0.3)
    late = []
    helper.create_subscription(Bool, 'still', late.append, QoSProfile(
        depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    assert ros.spin_until(lambda: len(late) == 1, timeout=10) and late[0].data is True


def _tf_message():
    import os

    from imu_velocity.nodes.tf import tf_available

    if not tf_available():
        if os.environ.get('IMU_VELOCITY_REQUIRE_TF2') == '1':
            pytest.fail('tf2_msgs is not importable although make test built its overlay')
        pytest.skip('tf2_msgs not installed (make tf2-overlay; make test puts it on the path)')
    from tf2_msgs.msg import TFMessage
    return TFMessage


def test_tf_states_the_odometry_and_the_mount(ros, rig):
    """/tf: odom -> base_link with each odom, the same stamp and pose; /tf_static (latched): base_link ->
    the IMU frame, the estimated mount and lever arm."""
    tf_message = _tf_message()
    from imu_velocity.nodes.tf import TF_QOS, TF_STATIC_QOS

    est, helper, pub, odom, _, _ = rig
    tf = []
    helper.create_subscription(tf_message, '/tf', tf.append, TF_QOS)
    imu, _ = simulate(10, rate_hz=50.0)  # a drive whose filter stays sound to the end (no fault resets the mount)
    send(pub, imu, received=lambda: min(len(odom), len(tf)))
    assert ros.spin_until(lambda: len(odom) == len(imu) and len(tf) == len(imu), timeout=60)
    for o, m in zip(odom[-50:], tf[-50:]):
        (t,) = m.transforms
        assert (t.header.frame_id, t.child_frame_id) == ('odom', 'base_link')
        assert t.header.stamp == o.header.stamp
        assert (t.transform.translation.x, t.transform.translation.y) == (o.pose.pose.position.x,
                                                                          o.pose.pose.position.y)
        assert t.transform.rotation == o.pose.pose.orientation
    # a listener that comes late still gets the static transform
    static = []
    late = ros.node('late_listener')
    late.create_subscription(tf_message, '/tf_static', static.append, TF_STATIC_QOS)
    assert ros.spin_until(lambda: static, timeout=10)
    # the mount is re-judged with each diagnostics period: let one pass after the last sample
    ros.spin_until(lambda: False, timeout=2.5)
    (mount,) = static[-1].transforms
    assert (mount.header.frame_id, mount.child_frame_id) == ('base_link', 'imu_link')
    assert mount.transform.translation.x == pytest.approx(est.estimator.lever, abs=0.05)
    q = mount.transform.rotation
    assert q.x**2 + q.y**2 + q.z**2 + q.w**2 == pytest.approx(1.0)


def test_a_reset_while_moving_keeps_what_is_known_and_says_the_speed_is_not(ros, rig):
    est, helper, pub, odom, twist, _ = rig
    imu, truth = simulate(2, rate_hz=50.0)
    k = int(np.searchsorted(imu.t, 20.0))
    assert np.interp(imu.t[k], truth.t, truth.speed) > 3.0
    send(pub, imu, 0, k, received=lambda: len(odom))
    assert ros.spin_until(lambda: len(odom) == k, timeout=60)
    bg, mount = est.estimator.bg.copy(), est.estimator.mount.copy()
    client = helper.create_client(Trigger, '/velocity_estimator/reset')
    response = ros.call(client, Trigger.Request())
    assert response.success and 'while moving' in response.message
    send(pub, imu, k, k + 5)
    assert ros.spin_until(lambda: len(odom) == k + 5, timeout=10)
    last = odom[-1]
    assert math.hypot(last.pose.pose.position.x, last.pose.pose.position.y) < 5 * 0.02 * 40.0  # the origin is here
    assert np.array(last.twist.covariance).reshape(6, 6)[0, 0] >= 1.0  # speed: not known
    assert est.estimator.initialised and np.allclose(est.estimator.bg, bg, atol=1e-3)
    assert np.allclose(est.estimator.mount, mount, atol=1e-2)
    assert last.twist.twist.linear.x > 1.0  # still driving, not zeroed
