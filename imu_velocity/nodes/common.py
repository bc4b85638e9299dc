"""Small pieces every node uses: QoS choice, diagnostics, spinning a node from main()."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from ..errors import ImuVelocityError

__all__ = ['diagnostic_array', 'imu_qos', 'output_qos', 'spin_nodes']


def imu_qos(reliable: bool, depth: int) -> QoSProfile:
    """Sensor-data QoS (best effort, keep last) by default; reliable keep-all for lossless replays."""
    if not reliable:
        profile = QoSProfile(depth=depth)
        profile.reliability = qos_profile_sensor_data.reliability
        profile.durability = qos_profile_sensor_data.durability
        profile.history = HistoryPolicy.KEEP_LAST
        return profile
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)


def output_qos(depth: int) -> QoSProfile:
    """What the nodes compute (odometry, velocity): reliable, keep last. A reliable publisher serves a
    best-effort subscriber too; a best-effort one serves no default-QoS subscriber (Nav2,
    robot_localization, most user code)."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def diagnostic_array(node: Node, name: str, level: bytes, message: str, values: dict[str, object]) -> DiagnosticArray:
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=node.get_name())
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = node.get_clock().now().to_msg()
    array.status = [status]
    return array


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
               stop_when: Callable[[Sequence[Node]], bool] | None = None, linger_s: float = 1.0) -> int:
    """Init rclpy, build the nodes, spin them on one executor until Ctrl-C / SIGTERM (or ``stop_when``).

    One single-threaded executor (rclpy's multi-threaded one costs far more
    per callback than it gains here). On the way out every node's ``close()`` runs (a recorder finishes its bag,
    the comparison writes its report), then the nodes are destroyed.
    """
    rclpy.init(args=args)
    nodes: list[Node] = []
    code = 0
    try:
        nodes = [f() for f in factories]
        executor = SingleThreadedExecutor()
        for n in nodes:
            executor.add_node(n)
        stop_at = None
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
            if stop_when is not None and stop_when(nodes):
                stop_at = stop_at or time.monotonic()
                if time.monotonic() - stop_at >= linger_s:
                    break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ImuVelocityError as exc:
        print(f'error: {exc}', file=sys.stderr)
        code = 1
    except Exception:
        if rclpy.ok():  # a callback failing after SIGTERM invalidated the context is part of shutting down
            raise
    finally:
        for n in reversed(nodes):
            close = getattr(n, 'close', None)
            if close is not None:
                result = close()
                if result is not None:
                    print(f'wrote {result}', file=sys.stderr)
            n.destroy_node()
        rclpy.try_shutdown()
    return code
