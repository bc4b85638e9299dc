"""A small MCAP recorder for the package's own topics (rosbag2 layout, via rosbags; no ros2 CLI needed)."""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Bool

from ..bagwriter import BagWriter

__all__ = ['DEFAULT_TOPICS', 'RecorderNode']

DEFAULT_TOPICS = {
    '/imu/data_raw': Imu,
    '/odom': Odometry,
    '/velocity': TwistWithCovarianceStamped,
    '/still': Bool,
    '/compare/trapezoidal': Odometry,
    '/compare/triangles': Odometry,
    '/diagnostics': DiagnosticArray,
}


def _type_name(cls) -> str:
    module = cls.__module__.split('.')[0]
    return f'{module}/msg/{cls.__name__}'


class RecorderNode(Node):
    """Subscribes (serialized, no decoding) and writes each message as it arrives; ``close()`` finishes the bag."""

    def __init__(self, out: Path, topics: dict[str, type] | None = None, **kwargs) -> None:
        super().__init__('imu_velocity_recorder', **kwargs)
        self.writer = BagWriter(Path(out))
        self.closed = False
        self.count = 0
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, cls in (topics or DEFAULT_TOPICS).items():
            self.writer.add_topic(topic, _type_name(cls))
            self.create_subscription(cls, topic, lambda data, topic=topic: self._on_message(topic, data), qos,
                                     raw=True)

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.closed:
            return
        self.writer.write_raw(topic, self.get_clock().now().nanoseconds, data)
        self.count += 1

    def close(self) -> Path | None:
        if self.closed:
            return None
        self.closed = True
        return self.writer.close()
