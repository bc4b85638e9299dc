from __future__ import annotations

import numpy as np
import json

from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from imu_velocity.conversions import imu_to_msg
from imu_velocity.nodes.common import imu_qos
from imu_velocity.nodes.comparison import IntegrationComparisonNode
from imu_velocity.simulator import simulate


def test_publishes_baselines_and_writes_the_cli_report(ros, tmp_path):
    node = ros.add(IntegrationComparisonNode(context=ros.context, parameter_overrides=[
        Parameter('reliable', value=True), Parameter('report_dir', value=str(tmp_path)),
        Parameter('truth_distance', value=556.0)]))
    helper = ros.node('helper')
    trap, tri = [], []
    helper.create_subscription(Odometry, 'compare/trapezoidal', trap.append, imu_qos(True, 10))
    helper.create_subscription(Odometry, 'compare/triangles', tri.append, imu_qos(True, 10))
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(True, 10))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    # the exact kinematics (on the realistic road the baselines run away, which is not what this tests)
    imu, truth = simulate(4, rate_hz=50.0, ideal=True)
    for i in range(len(imu)):
        pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 0.0, 0.0))
    assert ros.spin_until(lambda: len(trap) == len(imu) and len(tri) == len(imu), timeout=60)
    live = np.array([trap[-1].pose.pose.position.x, trap[-1].pose.pose.position.y])
    assert trap[-1].pose.covariance[0] == trap[-1].twist.covariance[35] == 1e6  # no noise model: unknown
    assert any(abs(m.twist.twist.angular.z) > 0.01 for m in tri)  # case 4 turns
    assert np.linalg.norm(live - truth.xy[-1]) / truth.distance < 0.05
    client = helper.create_client(Trigger, '/integration_comparison/write_report')
    response = ros.call(client, Trigger.Request(), timeout=10)
    assert response.success and 'writing the report' in response.message, response.message
    # the report is written by a worker: the executor takes samples meanwhile
    assert ros.spin_until(lambda: (tmp_path / 'summary.json').exists() and node._worker is None, timeout=120)
    summary = json.loads((tmp_path / 'summary.json').read_text())
    bag = summary['bags'][0]
    assert bag['samples'] == len(imu)
    assert bag['truth']['distance_m'] == 556.0
    assert {'trapezoidal', 'triangles', 'kalman', 'kalman_thesis'} <= set(bag['methods'])
    assert (tmp_path / 'report.md').exists() and (tmp_path / 'live' / 'path.png').exists()


def test_bad_samples_time_jumps_and_a_kill_lose_nothing(ros, tmp_path):
    """A NaN sample is skipped and counted (the baselines stay finite); a 5 s backward jump starts a
    second recording, reported beside the first; every sample is on disk as it comes (live*.csv), so
    a report that does not finish in report_timeout_s at shutdown loses nothing."""
    import numpy as np

    from imu_velocity.importers import read_csv

    node = ros.add(IntegrationComparisonNode(context=ros.context, parameter_overrides=[
        Parameter('reliable', value=True), Parameter('report_dir', value=str(tmp_path)),
        Parameter('report_timeout_s', value=0.0)]))
    helper = ros.node('helper_bad')
    trap = []
    helper.create_subscription(Odometry, 'compare/trapezoidal', trap.append, imu_qos(True, 100))
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(True, 100))
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0)
    imu, _ = simulate(2, rate_hz=50.0)
    n = 800
    for i in range(n):
        accel = imu.accel[i] if i != 400 else np.array([np.nan, 0.0, 9.8])
        pub.publish(imu_to_msg(imu.t[i], accel, imu.gyro[i], 'imu_link', 0.0, 0.0))
        if i % 100 == 0:
            ros.spin_until(lambda: len(trap) >= i - 20, timeout=10)
    for i in range(200):  # a bag that loops: the stamps go back to the start
        pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 0.0, 0.0))
    assert ros.spin_until(lambda: len(trap) == n - 1 + 200, timeout=60)
    assert node.skipped_bad == 1 and len(node.parts) == 1
    from diagnostic_msgs.msg import DiagnosticArray

    diags = []
    helper.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 10)
    mine = lambda: [d for d in diags if d.status[0].name == 'imu_velocity: integration_comparison']  # noqa: E731
    assert ros.spin_until(lambda: mine(), timeout=3)
    values = {kv.key: kv.value for kv in mine()[-1].status[0].values}
    assert values['skipped_bad'] == '1' and values['recordings'] == '2' and values['samples'] == str(n - 1 + 200)
    assert all(np.isfinite(m.pose.pose.position.x) for m in trap)
    node.close()  # shutdown with no time for the report
    first = read_csv(tmp_path / 'live.csv')
    assert np.array_equal(first.t, [sample[0] for sample in node.parts[0]])  # exact, as received
    np.testing.assert_allclose(first.t, np.delete(imu.t[:n], 400), atol=1e-9)
    assert len(read_csv(tmp_path / 'live-2.csv')) == 200
    node.write_report()
    bags = json.loads((tmp_path / 'summary.json').read_text())['bags']
    assert [b['samples'] for b in bags] == [n - 1, 200]


def test_report_holds_what_the_estimator_node_published(ros, tmp_path):
    """Estimator and comparison node on one bus: the report scores what the estimator published
    too (odom and smoothed/path), and the offline kalman runs with the estimator settings given
    under ``estimator.``."""
    from imu_velocity.nodes.estimator import VelocityEstimatorNode

    estimator = ros.add(VelocityEstimatorNode(context=ros.context,
                                              parameter_overrides=[Parameter('reliable', value=True),
                                                                   Parameter('smoothing.live', value=True)]))
    node = ros.add(IntegrationComparisonNode(context=ros.context, parameter_overrides=[
        Parameter('reliable', value=True), Parameter('report_dir', value=str(tmp_path)),
        Parameter('estimator.nhc.lateral_sigma', value=0.15)]))
    assert node.estimator_config.nhc.lateral_sigma == 0.15
    helper = ros.node('helper_live')
    odom = []
    helper.create_subscription(Odometry, 'odom', odom.append, imu_qos(True, 10))
    pub = helper.create_publisher(Imu, 'imu/data_raw', imu_qos(True, 10))
    assert ros.spin_until(lambda: pub.get_subscription_count() >= 2)
    imu, truth = simulate(2, rate_hz=50.0)
    for i in range(len(imu)):
        pub.publish(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 0.0, 0.0))
        if i % 200 == 0:
            ros.spin_until(lambda: len(odom) >= i - 50, timeout=10)
    assert ros.spin_until(lambda: len(node.kalman_forward_live) == len(imu), timeout=60)
    estimator.close()  # the end of the drive: the estimator smooths its last segment
    assert ros.spin_until(lambda: node.kalman_live is not None
                          and node.kalman_live.poses[-1].header.stamp.sec == int(imu.t[-1]), timeout=30)
    node.write_report()
    methods = json.loads((tmp_path / 'summary.json').read_text())['bags'][0]['methods']
    for live, offline in (('kalman_forward_live', 'kalman_forward'), ('kalman_live', 'kalman')):
        live, offline = methods[live], methods[offline]
        assert abs(live['distance_m'] - offline['distance_m']) < 0.01 * offline['distance_m']


def test_one_name_per_topic_and_triangle_settings_take_effect_live(ros):
    from imu_velocity.integration import TriangleArea

    node = ros.add(IntegrationComparisonNode(context=ros.context, parameter_overrides=[
        Parameter('imu_topic', value='robot/imu')]))
    assert ros.node('probe').get_subscriptions_info_by_topic('/robot/imu')
    assert not node.has_parameter('input_topic') and not node.has_parameter('ground_truth_topic')
    assert node.set_parameters([Parameter('triangle_area', value='unsigned')])[0].successful
    assert node.online['triangles'].area is TriangleArea('unsigned')
    assert not node.set_parameters([Parameter('imu_topic', value='other')])[0].successful  # read-only


def test_a_recording_too_short_to_report_leaves_the_others_their_names(ros, tmp_path):
    """Each recording keeps the name of its live*.csv in the report, though one before it was too short."""
    node = ros.add(IntegrationComparisonNode(context=ros.context, parameter_overrides=[
        Parameter('report_dir', value=str(tmp_path))]))
    imu, _ = simulate(2, rate_hz=50.0)
    for i in (0, 1):  # two samples, then the stamps go back: a second recording
        node._on_imu(imu_to_msg(imu.t[i] + 100.0, imu.accel[i], imu.gyro[i], 'imu_link', 0.0, 0.0))
    for i in range(200):
        node._on_imu(imu_to_msg(imu.t[i], imu.accel[i], imu.gyro[i], 'imu_link', 0.0, 0.0))
    assert len(node.parts) == 1
    node.write_report()
    bags = json.loads((tmp_path / 'summary.json').read_text())['bags']
    assert [(b['bag'], b['samples']) for b in bags] == [('live-2', 200)]
    assert (tmp_path / 'live-2.csv').exists()
