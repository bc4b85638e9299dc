"""``/tf`` and ``/tf_static`` for a node, when the ROS install has ``tf2_msgs``.

The PyPI wheels this package is tested with have no ``tf2_msgs``; ``make tf2-overlay`` builds one from
its message definition (``interfaces/tf2_msgs``). Without it, :func:`tf_available` is False and the
node says once that it publishes no TF. The QoS are tf2_ros's: ``/tf`` reliable, depth 100;
``/tf_static`` reliable, transient local, depth 1 (a late listener still gets the static transforms).
"""

from __future__ import annotations

from geometry_msgs.msg import TransformStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['TF_QOS', 'TF_STATIC_QOS', 'TfPublisher', 'tf_available']

TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _message_type():
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError:
        return None
    return TFMessage


def tf_available() -> bool:
    return _message_type() is not None


class TfPublisher:
    """A node's transforms: :meth:`send` on /tf (one message per call), :meth:`send_static` on /tf_static
    (all static transforms so far, by child frame, as tf2_ros's static broadcaster keeps them)."""

    def __init__(self, node: Node) -> None:
        tf_message = _message_type()
        if tf_message is None:
            raise RuntimeError('tf2_msgs is not installed')
        self._type = tf_message
        self._pub = node.create_publisher(tf_message, '/tf', TF_QOS)
        self._static_pub = node.create_publisher(tf_message, '/tf_static', TF_STATIC_QOS)
        self._static: dict[str, TransformStamped] = {}
        self._msg = tf_message()

    def send(self, transform: TransformStamped) -> None:
        self._msg.transforms = [transform]
        self._pub.publish(self._msg)

    def send_static(self, transform: TransformStamped) -> None:
        self._static[transform.child_frame_id] = transform
        self._static_pub.publish(self._type(transforms=list(self._static.values())))
