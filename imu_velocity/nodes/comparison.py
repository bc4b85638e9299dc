"""``integration_comparison``: baselines live beside the Kalman estimate, and the same report as the CLI."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from ..config import CompareConfig, EstimatorConfig
from ..conversions import imu_from_msg, path_from_msg, planar_odometry, stamp_to_seconds
from ..online import OnlineDeadReckoning
from ..rotation import rotate_planar, yaw_from_quaternion
from ..types import GroundTruth, ImuSeries, PlanarPath
from .common import imu_qos, output_qos, spin_nodes
from .params import ConfigParameters

__all__ = ['IntegrationComparisonNode', 'main']

ONLINE_METHODS = ('trapezoidal', 'triangles')


class IntegrationComparisonNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('integration_comparison', **kwargs)
        ro = ParameterDescriptor(read_only=True)
        self.declare_parameter('input_topic', 'imu/data_raw', ro)
        self.declare_parameter('ground_truth_topic', '', ParameterDescriptor(
            read_only=True, description='nav_msgs/Odometry ground truth (empty = none)'))
        self.declare_parameter('odom_topic', 'odom', ro)
        self.declare_parameter('smoothed_path_topic', 'smoothed/path', ro)
        self.declare_parameter('report_dir', '', ParameterDescriptor(
            description='where summary.json, figures and report.md go on shutdown / ~/write_report (empty = not)'))
        self.declare_parameter('reliable', False, ro)
        self.declare_parameter('queue_depth', 10, ro)
        self.config = CompareConfig()
        self.params = ConfigParameters(self, self.config)
        # the offline kalman runs with the estimator's settings: give the estimator node's section
        # here under ``estimator.`` (or load one YAML file for both nodes)
        self.estimator_config = EstimatorConfig()
        self.estimator_params = ConfigParameters(self, self.estimator_config, prefix='estimator.')
        qos = imu_qos(self.get_parameter('reliable').value, self.get_parameter('queue_depth').value)
        self.online = {m: OnlineDeadReckoning(m, triangle_points=self.config.triangle_points,
                                              triangle_area=self.config.triangle_area,
                                              still=self.estimator_config.still) for m in ONLINE_METHODS}
        out = output_qos(self.get_parameter('queue_depth').value)
        self.pubs = {m: self.create_publisher(Odometry, f'compare/{m}', out) for m in ONLINE_METHODS}
        self.samples: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.truth: list[tuple[float, float, float, float, float]] = []
        self.kalman_forward_live: list[tuple[float, float, float, float, float, float]] = []
        self.kalman_live: PathMsg | None = None
        self.create_subscription(Imu, self.get_parameter('input_topic').value, self._on_imu, qos)
        truth_topic = self.get_parameter('ground_truth_topic').value
        if truth_topic:
            self.create_subscription(Odometry, truth_topic, self._on_truth, 50)
        self.create_subscription(Odometry, self.get_parameter('odom_topic').value, self._on_odom, qos)
        self.create_subscription(PathMsg, self.get_parameter('smoothed_path_topic').value, self._on_smoothed_path,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_service(Trigger, '~/write_report', self._on_write_report)

    def _on_imu(self, msg: Imu) -> None:
        t, accel, gyro = imu_from_msg(msg)
        if self.samples and t <= self.samples[-1][0]:
            return
        self.samples.append((t, accel, gyro))
        for method, integrator in self.online.items():
            xy, heading, velocity = integrator.update(t, accel, gyro)
            self.pubs[method].publish(planar_odometry(t, xy, heading, velocity, 'odom', 'base_link'))

    def _on_truth(self, msg: Odometry) -> None:
        p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
        yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
        self.truth.append((stamp_to_seconds(msg.header.stamp), p.x, p.y, float(np.hypot(v.x, v.y)), yaw))

    def _on_odom(self, msg: Odometry) -> None:
        p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
        self.kalman_forward_live.append((stamp_to_seconds(msg.header.stamp), p.x, p.y,
                                         yaw_from_quaternion(q.x, q.y, q.z, q.w), v.x, v.y))

    def _on_smoothed_path(self, msg: PathMsg) -> None:
        self.kalman_live = msg

    def _on_write_report(self, _request, response):
        try:
            path = self.write_report()
        except Exception as exc:  # noqa: BLE001 - reported to the caller, the node keeps running
            response.success, response.message = False, f'report failed: {exc}'
            return response
        response.success = path is not None
        response.message = f'report written to {path}' if path else 'no report_dir set or no samples yet'
        return response

    def write_report(self) -> Path | None:
        """The offline comparison on everything received so far; returns the report folder."""
        from ..analysis import add_path, compare_recording
        from ..report import write_bag_outputs, write_report, write_summary

        out = self.get_parameter('report_dir').value
        if not out or len(self.samples) < 3:
            return None
        t = np.array([s[0] for s in self.samples])
        series = ImuSeries(t, np.array([s[1] for s in self.samples]), np.array([s[2] for s in self.samples]),
                           source='live')
        truth = None
        if len(self.truth) > 1:
            arr = np.array(self.truth)
            truth = GroundTruth(arr[:, 0], arr[:, 1:3], arr[:, 3], arr[:, 4])
        elif self.config.truth_distance > 0:
            truth = GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=self.config.truth_distance)
        result = compare_recording('live', series, truth, self.config, self.estimator_config)
        for live in (self._forward_live_path(), self._smoothed_live_path()):
            if live is not None:
                add_path(result, live, self.config.align_distance_m)
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        files = {'live': write_bag_outputs(result, out_dir)}
        write_report([result], files, out_dir)
        write_summary([result], out_dir, complete=True)
        self.get_logger().info(f'report written to {out_dir}')
        return out_dir

    def _forward_live_path(self) -> PlanarPath | None:
        """What the estimator node published on ``odom_topic``: method ``kalman_forward_live``."""
        if len(self.kalman_forward_live) < 2:
            return None
        arr = np.array(sorted(self.kalman_forward_live))
        heading = arr[:, 3]
        return PlanarPath('kalman_forward_live', arr[:, 0], arr[:, 1:3], rotate_planar(heading, arr[:, 4:6]),
                          heading)

    def _smoothed_live_path(self) -> PlanarPath | None:
        """The estimator node's latest ``smoothed/path``: method ``kalman_live`` (poses only, so its
        velocity is their finite difference)."""
        if self.kalman_live is None or len(self.kalman_live.poses) < 2:
            return None
        t, xy, heading = path_from_msg(self.kalman_live)
        return PlanarPath('kalman_live', t, xy, np.gradient(xy, t, axis=0), heading)

    def close(self) -> None:
        if self.get_parameter('report_dir').value:
            self.write_report()


def main(args=None) -> int:
    return spin_nodes([IntegrationComparisonNode], args if args is not None else sys.argv)


if __name__ == '__main__':
    sys.exit(main())
