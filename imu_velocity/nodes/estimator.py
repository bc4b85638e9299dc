"""``velocity_estimator``: Imu in, nav_msgs/Odometry and velocity out, sample by sample."""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from ..config import EstimatorConfig
from ..error_state import rotation_angle
from ..input_monitor import InputMonitor
from ..conversions import (
    estimate_to_odometry,
    estimate_to_twist,
    imu_from_msg,
    mount_transform,
    odometry_transform,
    planar_poses,
    seconds_to_stamp,
)
from ..sample_clock import SampleClock
from ..smoother_worker import SmootherWorker
from ..smoothing import SmoothedSegment
from ..strapdown import StrapdownEstimator
from ..warm_up import warm_up
from .common import declare_input_parameters, diagnostic_array, imu_qos, output_qos, spin_nodes
from .params import ConfigParameters
from .tf import TfPublisher, tf_available

__all__ = ['VelocityEstimatorNode', 'main']


class VelocityEstimatorNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__('velocity_estimator', **kwargs)
        ro = ParameterDescriptor(read_only=True)
        self.declare_parameter('imu_topic', 'imu/data_raw', ro)
        declare_input_parameters(self, 'resets the filter')
        self.declare_parameter('smoothed_path_period_s', 0.1, ParameterDescriptor(
            read_only=True, description='one pose of smoothed/path per this much time, s',
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=3600.0)]))
        self.declare_parameter('stale_after_s', 1.0, ParameterDescriptor(
            description='no IMU message for this long is a warning in /diagnostics, s',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=3600.0)]))
        self.declare_parameter('publish_tf', True, ParameterDescriptor(
            read_only=True, description='odom -> base_link on /tf with every odom, base_link -> the IMU frame '
            '(the estimated mount and lever arm) on /tf_static; needs tf2_msgs'))
        self.config = EstimatorConfig()
        self.params = ConfigParameters(self, self.config, on_change=self._on_config_change)
        self.estimator = StrapdownEstimator(self.config)
        self.clock = SampleClock(self.config.clock, self.config.max_dt)
        warm_up()  # the compiled filter is ready before the first sample comes
        qos = imu_qos(self.get_parameter('reliable').value, self.get_parameter('queue_depth').value)
        out = output_qos(self.get_parameter('queue_depth').value)
        self.odom_pub = self.create_publisher(Odometry, 'odom', out)
        self.velocity_pub = self.create_publisher(TwistWithCovarianceStamped, 'velocity', out)
        # published on change, latched: a subscriber that comes late still learns the current state
        self.still_pub = self.create_publisher(Bool, 'still', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # the smoother's process up (its compiled code loaded) before the first sample
        self.smoother = SmootherWorker(self.config) if self.config.smoothing.live else None
        if self.smoother is not None and not self.smoother.wait_ready():
            self.get_logger().warning('the smoother process is not ready yet: its first samples wait in its queue')
        self.subscription = self.create_subscription(Imu, self.get_parameter('imu_topic').value,
                                                     self._on_imu, qos)
        if self.config.aiding.speed_topic:
            self.create_subscription(Odometry, self.config.aiding.speed_topic, self._on_speed, 10)
        self.reset_service = self.create_service(Trigger, '~/reset', self._on_reset)
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        # the smoothed path of the drive so far, a segment at each stop; latched for late subscribers
        self.path_pub = self.create_publisher(Path, 'smoothed/path', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._path_msg = Path()
        self._path_msg.header.frame_id = self.config.frame_id
        self._smoother_lock = threading.Lock()  # close() may come from another thread than the timer
        self.smoothed_segments = 0
        if self.smoother is not None:
            self.smooth_timer = self.create_timer(0.2, self._collect_smoothed)
        self._odom_msg = Odometry()
        self._twist_msg = TwistWithCovarianceStamped()
        self.tf: TfPublisher | None = None
        if self.get_parameter('publish_tf').value:
            if tf_available():
                self.tf = TfPublisher(self)
            else:
                self.get_logger().warning('publish_tf: tf2_msgs is not installed, so no /tf (README: TF)')
        self._tf_msg = None
        self._imu_frame = 'imu_link'
        self._mount_sent: tuple[np.ndarray, float] | None = None
        self.resets = 0
        self.rejected = 0
        self.last_still: bool | None = None
        self.monitor = InputMonitor()
        self._started = time.time()
        self._earlier_counters: dict[str, int] = {}
        """the counters of the filters before the last reset: /diagnostics counts over the node's life"""
        self._bad_reported = 0
        self._lost_reported = 0

    def _on_imu(self, msg: Imu) -> None:
        stamp, accel, gyro = imu_from_msg(msg)
        self.monitor.add(stamp, time.time())
        last = self.clock.stamp if self.clock.stamp is not None else self.estimator.t
        if last is not None and stamp < last - self.get_parameter('time_jump_reset_s').value:
            self.get_logger().warning(f'time jumped back {last - stamp:.3f} s: resetting the filter')
            self._reset()
        t = self.clock.add(stamp)
        if self.smoother is not None:
            self.smoother.add(t, accel, gyro)
        estimate = self.estimator.update(t, accel, gyro)
        if estimate is None:
            self.rejected += 1
            return
        c = self.config
        estimate_to_odometry(estimate, c.frame_id, c.child_frame_id, self._odom_msg)
        estimate_to_twist(estimate, c.child_frame_id, self._twist_msg)
        # the input's own stamp, not one rebuilt from float seconds: exact-time matching works
        self._odom_msg.header.stamp = self._twist_msg.header.stamp = msg.header.stamp
        self.odom_pub.publish(self._odom_msg)
        self.velocity_pub.publish(self._twist_msg)
        if self.tf is not None:
            self._tf_msg = odometry_transform(self._odom_msg, self._tf_msg)
            self.tf.send(self._tf_msg)
            self._imu_frame = msg.header.frame_id or self._imu_frame
        if estimate.still != self.last_still:
            self.still_pub.publish(Bool(data=estimate.still))
            self.last_still = estimate.still

    def _on_speed(self, msg: Odometry) -> None:
        variance = msg.twist.covariance[0]
        sigma = variance**0.5 if variance > 0 else None
        self.estimator.update_speed(float(msg.twist.twist.linear.x), sigma)

    def _on_config_change(self, _names: list[str]) -> None:
        if self.smoother is not None:
            self.smoother.configure(self.config)

    def _collect_smoothed(self) -> None:
        with self._smoother_lock:
            if self.smoother is None:
                return
            if not self.smoother.alive:
                self.get_logger().error('the smoother process is gone: smoothed/path stops here')
                self.smoother.close()
                self.smoother = None
                return
            self.smoother.flush()
            self._publish_smoothed(self.smoother.results())

    def _publish_smoothed(self, segments: list[SmoothedSegment]) -> None:
        segments = [s for s in segments if s.t.size]  # a segment of rejected samples only has no poses
        if not segments:
            return
        period = self.get_parameter('smoothed_path_period_s').value
        for segment in segments:
            self.smoothed_segments += 1
            # only the new segment's poses are built: this runs on the executor of the IMU callback
            self._path_msg.poses.extend(planar_poses(*segment.poses(period), self.config.frame_id))
            self.get_logger().info(f'smoothed {segment.distance:.1f} m up to t = {segment.t[-1]:.1f} s'
                                   + (' (stop)' if segment.ends_at_stop else ''))
        self._path_msg.header.stamp = seconds_to_stamp(float(segments[-1].t[-1]))
        self.path_pub.publish(self._path_msg)

    def _reset(self) -> None:
        self._earlier_counters = self.life_counters()
        self.estimator.reset()
        self.clock.reset()
        self.resets += 1
        self.last_still = None
        if self.smoother is not None:
            self.smoother.results()
            self.smoother.reset()
            self._path_msg.poses = []

    def _on_reset(self, _request, response):
        est = self.estimator
        response.success = True
        if est.initialised and self.last_still is False:
            # moving: recalibrating needs a standstill, so keep what is known and forget where and how fast
            est.restart_moving()
            self.resets += 1
            response.message = ('odometry restarted here while moving: attitude and biases kept, speed unknown '
                                'until the next standstill')
        else:
            self._reset()
            response.message = 'filter reset: calibrating from the next samples'
        return response

    def _publish_mount(self) -> None:
        """base_link -> the IMU frame on /tf_static, when the estimated mount or lever arm has moved
        (1 deg, 5 cm) since it was last sent."""
        est = self.estimator
        if self.tf is None or not est.initialised:
            return
        rotation, lever = est.vehicle_from_sensor.copy(), float(est.lever)
        if self._mount_sent is not None:
            sent_rotation, sent_lever = self._mount_sent
            if rotation_angle(rotation @ sent_rotation.T) < math.radians(1.0) and abs(lever - sent_lever) < 0.05:
                return
        self._mount_sent = (rotation, lever)
        self.tf.send_static(mount_transform(float(est.t), self.config.child_frame_id, self._imu_frame, rotation,
                                            np.array([lever, 0.0, 0.0])))

    def life_counters(self) -> dict[str, int]:
        """The filter's counters summed over every reset of the node's life."""
        now = self.estimator.counters.as_dict()
        return {k: now[k] + self._earlier_counters.get(k, 0) for k in now}

    def _publish_diagnostics(self) -> None:
        self._publish_mount()
        counters = self.life_counters()
        bad = counters['bad_values'] + counters['nonpositive_dt'] + counters['gaps']
        new_bad, self._bad_reported = bad - self._bad_reported, bad
        new_lost, self._lost_reported = self.monitor.lost - self._lost_reported, self.monitor.lost
        fault = self.estimator.health.fault
        now = time.time()
        age = self.monitor.age_s(now)
        silent = now - self._started if age is None else age
        stale = silent > self.get_parameter('stale_after_s').value
        level = DiagnosticStatus.WARN if new_bad or new_lost or fault or stale else DiagnosticStatus.OK
        if stale:
            message = (f'no IMU input for {silent:.1f} s' if age is not None else
                       f'no IMU input yet ({silent:.1f} s)')
        elif fault:
            message = f'filter fault, re-initialising at the next standstill: {fault}'
        elif new_lost:
            message = f'{new_lost} IMU messages lost on the way in the last period (holes in the stamps)'
            self.get_logger().warning(f'{message}: a burst the subscription queue (queue_depth) could not hold?',
                                      throttle_duration_sec=10.0)
        elif new_bad:
            message = f'{new_bad} bad samples skipped in the last period'
        else:
            message = 'calibrating' if not self.estimator.initialised else 'ok'
        values = {**counters, **self.monitor.values(now), 'resets': self.resets,
                  'initialised': self.estimator.initialised, 'smoothed_segments': self.smoothed_segments,
                  'mean_nis': round(self.estimator.health.mean_nis, 3),
                  'last_fault': self.estimator.health.last_fault or ''}
        self.diagnostics.publish(diagnostic_array(self, 'imu_velocity: velocity_estimator', level, message, values))

    def destroy_node(self) -> None:
        with self._smoother_lock:
            if self.smoother is not None:
                self.smoother.close()
                self.smoother = None
        super().destroy_node()

    def close(self) -> None:
        """Smooth the drive's last segment (its end may be moving) and publish the whole path."""
        with self._smoother_lock:
            if self.smoother is None:
                return
            segments = self.smoother.finish()
            self.smoother = None
            try:
                self._publish_smoothed(segments)
            except Exception:  # noqa: BLE001 - the context may already be shut down (Ctrl-C)
                pass


def main(args=None) -> int:
    return spin_nodes([VelocityEstimatorNode], args if args is not None else sys.argv)


if __name__ == '__main__':
    sys.exit(main())
