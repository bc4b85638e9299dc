"""Writing rosbag2 bags with rosbags (MCAP or sqlite3).

A bag is written to a temporary folder first and renamed into place when complete, so an
interrupted write never leaves a bag that looks whole.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

from .bagio import IMU_TYPE, ODOM_TYPE, typestore
from .errors import BagError
from .types import GroundTruth, ImuSeries, PlanarPath, split_stamp

__all__ = ['BagWriter', 'imu_message', 'odometry_message', 'write_bag', 'write_odometry_bag']

TYPESTORE = typestore()


def _header(stamp: float, frame_id: str):
    std = TYPESTORE.types
    sec, nsec = split_stamp(stamp)
    return std['std_msgs/msg/Header'](stamp=std['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec),
                                      frame_id=frame_id)


def _vec(x: float, y: float, z: float):
    return TYPESTORE.types['geometry_msgs/msg/Vector3'](x=float(x), y=float(y), z=float(z))


def imu_message(stamp: float, accel, gyro, frame_id: str, accel_var: float = 0.0, gyro_var: float = 0.0):
    """A rosbags sensor_msgs/Imu; orientation unknown (covariance[0] = -1) as REP-145 asks."""
    types = TYPESTORE.types
    orientation_cov = np.zeros(9)
    orientation_cov[0] = -1.0
    return types[IMU_TYPE](
        header=_header(stamp, frame_id),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=orientation_cov,
        angular_velocity=_vec(*gyro),
        angular_velocity_covariance=np.diag([gyro_var] * 3).ravel(),
        linear_acceleration=_vec(*accel),
        linear_acceleration_covariance=np.diag([accel_var] * 3).ravel(),
    )


def odometry_message(stamp: float, x: float, y: float, yaw: float, speed: float,
                     frame_id: str = 'odom', child_frame_id: str = 'base_link'):
    types = TYPESTORE.types
    g = 'geometry_msgs/msg/'
    pose = types[g + 'Pose'](position=types[g + 'Point'](x=float(x), y=float(y), z=0.0),
                             orientation=types[g + 'Quaternion'](x=0.0, y=0.0, z=float(np.sin(yaw / 2)),
                                                                 w=float(np.cos(yaw / 2))))
    twist = types[g + 'Twist'](linear=_vec(speed, 0.0, 0.0), angular=_vec(0.0, 0.0, 0.0))
    return types[ODOM_TYPE](header=_header(stamp, frame_id), child_frame_id=child_frame_id,
                            pose=types[g + 'PoseWithCovariance'](pose=pose, covariance=np.zeros(36)),
                            twist=types[g + 'TwistWithCovariance'](twist=twist, covariance=np.zeros(36)))


_TOPIC_NAME = re.compile(r'/?[A-Za-z_~][A-Za-z0-9_/]*')


class BagWriter:
    """Writes a rosbag2 (MCAP by default) atomically: into ``OUT.partial``, renamed on close.

    ``abort()`` (or an exception inside ``with``) removes the partial folder.
    Use ``keep_partial=True`` for recorders that must keep what they have on a
    crash: then close() is still the only way to get the final name.
    """

    def __init__(self, path: Path, storage: str = 'mcap', compress: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f'{self.path}: exists already; not overwriting')
        self.partial = self.path.with_name(self.path.name + '.partial')
        if self.partial.exists():
            shutil.rmtree(self.partial)
        plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}.get(storage)
        if plugin is None:
            raise BagError(f'{self.path}: unknown storage {storage!r}; expected mcap or sqlite3')
        self.writer = Writer(self.partial, version=9, storage_plugin=plugin)
        if compress:
            mode = CompressionMode.STORAGE if plugin is StoragePlugin.MCAP else CompressionMode.FILE
            self.writer.set_compression(mode, CompressionFormat.ZSTD)
        self.writer.open()
        self.connections: dict[str, object] = {}
        self.count = 0

    def add_topic(self, topic: str, msgtype: str) -> None:
        if not _TOPIC_NAME.fullmatch(topic) or '//' in topic or topic.endswith('/'):
            raise BagError(f'{self.path}: {topic!r} is not a ROS 2 topic name (letters, digits, _ and /, not starting '
                           'with a digit, no empty parts), e.g. /imu/data_raw')
        self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)

    def write(self, topic: str, stamp: float, msg) -> None:
        conn = self.connections[topic]
        self.writer.write(conn, int(round(stamp * 1e9)), TYPESTORE.serialize_cdr(msg, conn.msgtype))
        self.count += 1

    def write_raw(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self.writer.write(self.connections[topic], stamp_ns, data)
        self.count += 1

    def close(self) -> Path:
        self.writer.close()
        old, new = self.partial.name, self.path.name
        for f in self.partial.iterdir():
            if f.name.startswith(old):
                f.rename(self.partial / (new + f.name[len(old):]))
        meta = self.partial / 'metadata.yaml'
        meta.write_text(meta.read_text().replace(old, new))
        self.partial.rename(self.path)
        return self.path

    def abort(self) -> None:
        try:
            self.writer.close()
        except Exception:  # noqa: BLE001 - the bag is being thrown away
            pass
        shutil.rmtree(self.partial, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_bag(path: Path, imu: ImuSeries, truth: GroundTruth | None = None, *,
              imu_topic: str = '/imu/data_raw', truth_topic: str = '/ground_truth/odom',
              accel_var: float = 0.0, gyro_var: float = 0.0, storage: str = 'mcap',
              compress: bool = True) -> Path:
    """Write an IMU series (and ground truth) as a bag; messages in time order."""
    with BagWriter(Path(path), storage, compress) as bag:
        bag.add_topic(imu_topic, IMU_TYPE)
        events: list[tuple[float, int, int]] = [(float(s), 0, i) for i, s in enumerate(imu.t)]
        if truth is not None:
            bag.add_topic(truth_topic, ODOM_TYPE)
            events += [(float(s), 1, i) for i, s in enumerate(truth.t)]
        events.sort()
        for stamp, kind, i in events:
            if kind == 0:
                bag.write(imu_topic, stamp, imu_message(stamp, imu.accel[i], imu.gyro[i], imu.frame_id,
                                                        accel_var, gyro_var))
            else:
                yaw = float(truth.yaw[i]) if truth.yaw is not None else 0.0
                speed = float(truth.speed[i]) if truth.speed is not None else 0.0
                bag.write(truth_topic, stamp, odometry_message(stamp, *truth.xy[i], yaw, speed))
    return Path(path)


def write_odometry_bag(path: Path, paths: Iterable[PlanarPath], frame_id: str = 'odom',
                       child_frame_id: str = 'base_link') -> Path:
    """Each method's path as nav_msgs/Odometry on ``/<method>/odom`` (pose in its own ``odom`` frame,
    forward speed in ``base_link``), for RViz or Foxglove; messages in time order."""
    paths = list(paths)
    with BagWriter(Path(path)) as bag:
        events: list[tuple[float, int, int]] = []
        for k, p in enumerate(paths):
            bag.add_topic(f'/{p.method}/odom', ODOM_TYPE)
            events += [(float(s), k, i) for i, s in enumerate(p.t)]
        events.sort()
        for stamp, k, i in events:
            p = paths[k]
            speed = float(np.hypot(*p.velocity[i]))
            bag.write(f'/{p.method}/odom', stamp, odometry_message(stamp, *p.xy[i], float(p.heading[i]), speed,
                                                                   frame_id, child_frame_id))
    return Path(path)
