"""Helper process for the multi-process tests: collects odometry over DDS and saves it.

usage: dds_collector.py OUT.npz COUNT TIMEOUT_S [IMU_TOPIC]
Writes OUT.npz.ready once an odometry publisher is discovered, then OUT.npz
with stamps and positions when COUNT messages arrived (or the stream has been quiet for
QUIET_S, or on timeout); with
tf2_msgs installed, the same of /tf (``tf``) and the /tf_static frames (``static``).
With IMU_TOPIC, it collects that topic's sensor_msgs/Imu instead (reliable, keep
10000) and saves their stamps in nanoseconds (``stamp_ns``).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile

from imu_velocity.nodes.common import imu_qos

QUIET_S = 3.0


def collect_imu(node, out: Path, topic: str, count: int, timeout: float) -> None:
    from sensor_msgs.msg import Imu

    stamps: list[int] = []
    node.create_subscription(Imu, topic, lambda m: stamps.append(
        m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), imu_qos(True, 10000))
    end = time.monotonic() + timeout
    while time.monotonic() < end and len(stamps) < count:
        rclpy.spin_once(node, timeout_sec=0.05)
    np.savez(out, stamp_ns=np.array(stamps, dtype=np.int64))


def collect_odometry(node, out: Path, count: int, timeout: float) -> None:
    rows: list[tuple[float, float, float]] = []

    def on_odom(msg: Odometry) -> None:
        p = msg.pose.pose.position
        rows.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, p.x, p.y))

    # the collector keeps everything that arrives (keep 10000): a slow test process must not count as a lost message
    node.create_subscription(Odometry, 'odom', on_odom, imu_qos(True, 10000))
    tf_rows: list[tuple[float, float, float]] = []
    static: list[str] = []
    try:
        from tf2_msgs.msg import TFMessage

        from imu_velocity.nodes.tf import TF_QOS, TF_STATIC_QOS
    except ImportError:
        TFMessage = None
    if TFMessage is not None:
        def on_tf(msg) -> None:
            for t in msg.transforms:
                tr = t.transform.translation
                tf_rows.append((t.header.stamp.sec + t.header.stamp.nanosec * 1e-9, tr.x, tr.y))

        node.create_subscription(TFMessage, '/tf', on_tf, QoSProfile(
            depth=10000, reliability=TF_QOS.reliability, history=TF_QOS.history))
        node.create_subscription(TFMessage, '/tf_static', lambda m: static.extend(
            f'{t.header.frame_id}>{t.child_frame_id}' for t in m.transforms), TF_STATIC_QOS)
    end = time.monotonic() + timeout
    ready = False
    last = [len(rows), time.monotonic()]
    while time.monotonic() < end and len(rows) < count:
        rclpy.spin_once(node, timeout_sec=0.05)
        if len(rows) != last[0]:
            last[:] = [len(rows), time.monotonic()]
        elif rows and time.monotonic() - last[1] > QUIET_S:
            break  # the stream has ended short of COUNT: what was lost stays lost
        if not ready and node.count_publishers('odom') > 0:
            Path(str(out) + '.ready').write_text('ok')
            ready = True
    settle = time.monotonic() + 3.0  # the last /tf messages, and the static transform (latched)
    while TFMessage is not None and time.monotonic() < settle and not (static and len(tf_rows) >= len(rows)):
        rclpy.spin_once(node, timeout_sec=0.1)
    np.savez(out, rows=np.array(rows).reshape(-1, 3), tf=np.array(tf_rows).reshape(-1, 3),
             static=np.array(sorted(set(static)), dtype=str), tf_available=TFMessage is not None)


def main() -> int:
    out, count, timeout = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('dds_collector')
    if len(sys.argv) > 4:
        collect_imu(node, out, sys.argv[4], count, timeout)
    else:
        collect_odometry(node, out, count, timeout)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
