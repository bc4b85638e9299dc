"""Helper process for the multi-process tests: collects odometry over DDS and saves it.

usage: dds_collector.py OUT.npz COUNT TIMEOUT_S
Writes OUT.npz.ready once an odometry publisher is discovered, then OUT.npz
with stamps and positions when COUNT messages arrived (or on timeout).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from nav_msgs.msg import Odometry

from imu_velocity.nodes.common import imu_qos


def main() -> int:
    out, count, timeout = Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node('dds_collector')
    rows: list[tuple[float, float, float]] = []

    def on_odom(msg: Odometry) -> None:
        p = msg.pose.pose.position
        rows.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, p.x, p.y))

    node.create_subscription(Odometry, 'odom', on_odom, imu_qos(True, 100))
    end = time.monotonic() + timeout
    ready = False
    while time.monotonic() < end and len(rows) < count:
        rclpy.spin_once(node, timeout_sec=0.05)
        if not ready and node.count_publishers('odom') > 0:
            Path(str(out) + '.ready').write_text('ok')
            ready = True
    np.savez(out, rows=np.array(rows).reshape(-1, 3))
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
