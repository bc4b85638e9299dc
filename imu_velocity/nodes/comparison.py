"""``integration_comparison``: baselines live beside the Kalman estimate, and the same report as the CLI."""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import Imu
from std_srvs.srv import Trigger

from ..config import CompareConfig, EstimatorConfig
from ..conversions import imu_from_msg, path_from_msg, planar_odometry, stamp_to_seconds
from ..online import OnlineDeadReckoning
from ..rotation import rotate_planar, yaw_from_quaternion
from ..input_monitor import InputMonitor
from ..sample_log import SampleLog
from ..types import GroundTruth, ImuSeries, PlanarPath
from .common import declare_input_parameters, diagnostic_array, imu_qos, output_qos, spin_nodes
from .params import ConfigParameters

__all__ = ['IntegrationComparisonNode', 'main']

ONLINE_METHODS = ('trapezoidal', 'triangles')
REPORT_FAILED = 'report failed'
"""how a failed report's outcome begins (the log, /diagnostics, write_report's error)"""


class IntegrationComparisonNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('integration_comparison', **kwargs)
        ro = ParameterDescriptor(read_only=True)
        self.declare_parameter('odom_topic', 'odom', ro)
        self.declare_parameter('smoothed_path_topic', 'smoothed/path', ro)
        self.declare_parameter('report_dir', '', ParameterDescriptor(
            read_only=True, description='where summary.json, figures and report.md go on shutdown / '
            '~/write_report (empty = not), and where the samples are logged as they come (live*.csv)'))
        declare_input_parameters(self, 'starts a new recording')
        self.declare_parameter('report_timeout_s', 8.0, ParameterDescriptor(
            description='shutdown waits this long for the last report (ros2 launch kills a node 10 s after '
            'SIGINT); the logged samples are kept either way, s',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)]))
        self.config = CompareConfig()
        self.params = ConfigParameters(self, self.config, on_change=self._on_config_change)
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
        self.parts: list[list[tuple[float, np.ndarray, np.ndarray]]] = []
        """earlier recordings of this run, each ended by a backward time jump"""
        self.skipped_bad = 0
        self.skipped_stamps = 0
        report_dir = self.get_parameter('report_dir').value
        self.log = SampleLog(Path(report_dir)) if report_dir else None
        self._worker: threading.Thread | None = None
        self._worker_outcome: str | None = None
        self._last_outcome = ''
        self.monitor = InputMonitor()
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.truth: list[tuple[float, float, float, float, float]] = []
        self.kalman_forward_live: list[tuple[float, float, float, float, float, float]] = []
        self.kalman_live: PathMsg | None = None
        self.create_subscription(Imu, self.config.imu_topic or 'imu/data_raw', self._on_imu, qos)
        truth_topic = self.config.truth_topic
        if truth_topic:
            self.create_subscription(Odometry, truth_topic, self._on_truth, 50)
        self.create_subscription(Odometry, self.get_parameter('odom_topic').value, self._on_odom, qos)
        self.create_subscription(PathMsg, self.get_parameter('smoothed_path_topic').value, self._on_smoothed_path,
                                 QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_service(Trigger, '~/write_report', self._on_write_report)
        self.create_timer(1.0, self._tick)

    def _on_imu(self, msg: Imu) -> None:
        t, accel, gyro = imu_from_msg(msg)
        self.monitor.add(t, time.time())
        if not (math.isfinite(t) and np.all(np.isfinite(accel)) and np.all(np.isfinite(gyro))):
            self.skipped_bad += 1
            self.get_logger().warning('IMU sample with a NaN or infinite value skipped', throttle_duration_sec=5.0)
            return
        if self.samples and t <= self.samples[-1][0]:
            if t >= self.samples[-1][0] - self.get_parameter('time_jump_reset_s').value:
                self.skipped_stamps += 1
                return
            self.get_logger().warning(f'time jumped back {self.samples[-1][0] - t:.3f} s: a new recording starts')
            self._new_part()
        self.samples.append((t, accel, gyro))
        if self.log is not None:
            self.log.add(len(self.parts), t, accel, gyro)
        for method, integrator in self.online.items():
            xy, heading, velocity = integrator.update(t, accel, gyro)
            odom = planar_odometry(t, xy, heading, velocity, 'odom', 'base_link', integrator.yaw_rate)
            odom.header.stamp = msg.header.stamp
            self.pubs[method].publish(odom)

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

    def _on_config_change(self, _names: list[str]) -> None:
        """The live triangles take the triangle settings as they are set."""
        for integrator in self.online.values():
            integrator.configure(self.config.triangle_points, self.config.triangle_area)

    def _new_part(self) -> None:
        self.parts.append(self.samples)
        self.samples = []
        for integrator in self.online.values():
            integrator.reset()

    def _tick(self) -> None:
        if self.log is not None:
            self.log.flush()
        if self._worker is not None and not self._worker.is_alive():
            self._worker = None
            if self._worker_outcome:
                self._last_outcome = self._worker_outcome
                self.get_logger().info(self._worker_outcome)
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        now = time.time()
        age = self.monitor.age_s(now)
        level, message = DiagnosticStatus.OK, 'ok'
        if self._last_outcome.startswith(REPORT_FAILED):
            level, message = DiagnosticStatus.WARN, self._last_outcome
        if age is None:
            message = 'waiting for IMU input'
        values = {'samples': sum(map(len, self.parts)) + len(self.samples), 'recordings': len(self.parts) + 1,
                  'skipped_bad': self.skipped_bad, 'skipped_stamps': self.skipped_stamps,
                  'report_running': self._worker is not None, 'last_report': self._last_outcome,
                  **self.monitor.values(now)}
        self.diagnostics.publish(diagnostic_array(self, 'imu_velocity: integration_comparison', level, message,
                                                  values))

    def _on_write_report(self, _request, response):
        started = self.start_report()
        response.success = started is not None
        response.message = (f'writing the report to {started} (the log says when it is done)' if started else
                            'no report_dir set, no samples yet, or a report is being written')
        return response

    def start_report(self) -> Path | None:
        """Write the report of everything received so far in a worker thread (the executor goes on
        taking samples); returns the folder, or None when there is nothing to do or a report is running."""
        out = self.get_parameter('report_dir').value
        # each recording by its number (its name and its live*.csv), the ones too short to compare left out
        parts = [(k, list(p)) for k, p in enumerate(self.parts + [self.samples]) if len(p) >= 3]
        if not out or not parts or self._worker is not None:
            return None
        inputs = (parts, len(self.parts), list(self.truth), self._forward_live_path(), self._smoothed_live_path())
        self._worker_outcome = None
        self._worker = threading.Thread(target=self._report_worker, args=(Path(out), *inputs), daemon=True)
        self._worker.start()
        return Path(out)

    def _report_worker(self, out: Path, *inputs) -> None:
        started = time.monotonic()
        try:
            self._write_report(out, *inputs)
        except Exception as exc:  # noqa: BLE001 - said in the log, the node keeps running
            self._worker_outcome = f'{REPORT_FAILED}: {type(exc).__name__}: {exc}'
        else:
            self._worker_outcome = f'report written to {out} in {time.monotonic() - started:.1f} s'

    def write_report(self) -> Path | None:
        """The report of everything received so far, here and now; returns the report folder."""
        if self.start_report() is None and self._worker is None:
            return None
        worker = self._worker
        worker.join()
        self._worker = None
        if self._worker_outcome and self._worker_outcome.startswith(REPORT_FAILED):
            raise RuntimeError(self._worker_outcome)
        return Path(self.get_parameter('report_dir').value)

    def _write_report(self, out_dir: Path, parts, latest: int, truth_rows, forward_live, smoothed_live) -> None:
        """``parts``: (number, samples) of each recording; ``latest``: the number of the current one, to
        which what the estimator node published belongs."""
        from ..analysis import add_path, compare_recording
        from ..report import write_bag_outputs, write_report, write_summary

        truth = None
        if len(truth_rows) > 1:
            arr = np.array(truth_rows)
            truth = GroundTruth(arr[:, 0], arr[:, 1:3], arr[:, 3], arr[:, 4])
        elif self.config.truth_distance > 0:
            truth = GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=self.config.truth_distance)
        results, files = [], {}
        out_dir.mkdir(parents=True, exist_ok=True)
        for k, part in parts:
            name = SampleLog.part_name(k)
            t = np.array([s[0] for s in part])
            series = ImuSeries(t, np.array([s[1] for s in part]), np.array([s[2] for s in part]), source='live')
            result = compare_recording(name, series, truth if len(parts) == 1 else None, self.config,
                                       self.estimator_config)
            if k == latest:
                for live in (forward_live, smoothed_live):
                    if live is not None:
                        add_path(result, live, self.config.align_distance_m)
            files[name] = write_bag_outputs(result, out_dir)
            results.append(result)
        write_report(results, files, out_dir)
        write_summary(results, out_dir, complete=True)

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
        """The last report, waited for up to ``report_timeout_s``; the logged samples stay either way."""
        if self.log is not None:
            self.log.close()
        if self._worker is None and self.start_report() is None:
            return
        timeout = self.get_parameter('report_timeout_s').value
        self._worker.join(timeout)
        if self._worker.is_alive():
            self.get_logger().error(
                f'the report was not done in {timeout:g} s (report_timeout_s); the samples are in '
                f'{self.log.folder}: imu-velocity compare {self.log.folder}/live*.csv --out {self.log.folder}')
        elif self._worker_outcome:
            self.get_logger().info(self._worker_outcome)


def main(args=None) -> int:
    return spin_nodes([IntegrationComparisonNode], args if args is not None else sys.argv)


if __name__ == '__main__':
    sys.exit(main())
