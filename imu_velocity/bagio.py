"""Bag input and output with rosbags: rosbag2 (sqlite3, MCAP) and ROS 1 bags.

Reading takes any topic name; writing goes to a temporary folder first and
is renamed into place when complete, so an interrupted write never leaves a
bag that looks whole.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.typesys import Stores, get_typestore

from .errors import BagError
from .rotation import yaw_from_quaternion
from .types import GroundTruth, ImuSeries, PlanarPath, check_timestamps, split_stamp

__all__ = [
    'IMU_TYPE',
    'ODOM_TYPE',
    'BagWriter',
    'TopicInfo',
    'iter_imu_messages',
    'list_topics',
    'read_imu',
    'read_truth',
    'write_bag',
]

IMU_TYPE = 'sensor_msgs/msg/Imu'
ODOM_TYPE = 'nav_msgs/msg/Odometry'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
BAG_SUFFIXES = ('.mcap', '.db3', '.bag')


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


def _open(path: Path) -> AnyReader:
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    if path.is_file() and path.suffix not in BAG_SUFFIXES:
        raise BagError(f'{path}: not a bag (expected a rosbag2 folder, .mcap, .db3 or ROS 1 .bag)')
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except Exception as exc:  # rosbags raises several unrelated error types for unreadable files
        raise BagError(f'{path}: cannot read bag: {exc}') from exc
    return reader


def list_topics(path: Path) -> list[TopicInfo]:
    reader = _open(path)
    try:
        counts: dict[tuple[str, str], int] = {}
        for c in reader.connections:
            counts[(c.topic, c.msgtype)] = counts.get((c.topic, c.msgtype), 0) + (c.msgcount or 0)
        return [TopicInfo(t, m, n) for (t, m), n in sorted(counts.items())]
    finally:
        reader.close()


def _describe(topics: Iterable[TopicInfo]) -> str:
    listed = ', '.join(f'{t.name} ({t.msgtype}, {t.count})' for t in topics)
    return listed or 'none'


def _pick_topic(path: Path, reader: AnyReader, topic: str | None, msgtype: str,
                required: bool) -> list:
    topics = [TopicInfo(c.topic, c.msgtype, c.msgcount or 0) for c in reader.connections]
    if topic:
        wanted = topic if topic.startswith('/') else f'/{topic}'
        conns = [c for c in reader.connections if c.topic in (topic, wanted)]
        if not conns:
            raise BagError(f'{path}: no topic {topic}; topics in the bag: {_describe(topics)}')
        wrong = [c for c in conns if c.msgtype != msgtype]
        if wrong:
            raise BagError(f'{path}: topic {topic} is {wrong[0].msgtype}, expected {msgtype}')
        return conns
    conns = [c for c in reader.connections if c.msgtype == msgtype]
    names = sorted({c.topic for c in conns})
    if len(names) > 1:
        raise BagError(f'{path}: several {msgtype} topics ({", ".join(names)}); choose one with a topic option')
    if not conns and required:
        raise BagError(f'{path}: no {msgtype} topic; topics in the bag: {_describe(topics)}')
    return conns


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def iter_imu_messages(path: Path, topic: str | None = None) -> Iterator[tuple[float, object]]:
    """(header stamp in s, rosbags Imu message) for each IMU message in bag order."""
    reader = _open(path)
    try:
        conns = _pick_topic(path, reader, topic, IMU_TYPE, required=True)
        for conn, _, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise BagError(f'{path}: {conn.topic}: cannot decode a {conn.msgtype} message: {exc}') from exc
            yield _stamp(msg.header), msg
    finally:
        reader.close()


def read_imu(path: Path, topic: str | None = None) -> ImuSeries:
    """All IMU samples of a bag, stamped by ``header.stamp``; raises BagError / TimestampError."""
    path = Path(path)
    t, acc, gyr = [], [], []
    frame = 'imu_link'
    for stamp, msg in iter_imu_messages(path, topic):
        t.append(stamp)
        a, g = msg.linear_acceleration, msg.angular_velocity
        acc.append((a.x, a.y, a.z))
        gyr.append((g.x, g.y, g.z))
        frame = msg.header.frame_id or frame
    if not t:
        raise BagError(f'{path}: the IMU topic has no messages')
    t, acc, gyr = np.array(t), np.array(acc), np.array(gyr)
    bad = ~np.all(np.isfinite(acc), axis=1) | ~np.all(np.isfinite(gyr), axis=1)
    skipped: tuple[str, ...] = ()
    if bad.all():
        raise BagError(f'{path}: every IMU message has a NaN or infinite reading')
    if bad.any():
        # one bad reading is one lost sample, as the estimator node skips it live; not a lost recording
        first = int(np.flatnonzero(bad)[0])
        skipped = (f'{int(bad.sum())} IMU message(s) with a NaN or infinite reading skipped (the first: '
                   f'message {first})',)
        t, acc, gyr = t[~bad], acc[~bad], gyr[~bad]
    series = ImuSeries(t, acc, gyr, frame_id=frame, source=str(path), skipped=skipped)
    series.validate()
    return series


def read_truth(path: Path, topic: str | None = None) -> GroundTruth | None:
    """Ground truth from a nav_msgs/Odometry topic, or None when the bag has none."""
    path = Path(path)
    reader = _open(path)
    try:
        conns = _pick_topic(path, reader, topic, ODOM_TYPE, required=bool(topic))
        if not conns:
            return None
        t, xy, speed, yaw = [], [], [], []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            t.append(_stamp(msg.header))
            p = msg.pose.pose.position
            q = msg.pose.pose.orientation
            xy.append((p.x, p.y))
            v = msg.twist.twist.linear
            speed.append(float(np.hypot(v.x, v.y)))
            yaw.append(yaw_from_quaternion(q.x, q.y, q.z, q.w))
    finally:
        reader.close()
    if not t:
        return None
    t_arr = np.array(t)
    check_timestamps(t_arr, f'{path}: ground truth')
    return GroundTruth(t_arr, np.array(xy), np.array(speed), np.array(yaw))


# ---------------------------------------------------------------- writing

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


# ---------------------------------------------------------------- any recording

TEXT_SUFFIXES = ('.txt', '.csv')


def read_recording_imu(path: Path, topic: str | None = None) -> ImuSeries:
    """IMU samples of a bag, a thesis logger ``.txt`` or a ``.csv``."""
    from .importers import read_csv, read_thesis_txt

    path = Path(path)
    if path.suffix.lower() == '.txt':
        return read_thesis_txt(path)
    if path.suffix.lower() == '.csv':
        return read_csv(path)
    return read_imu(path, topic)


def read_recording_truth(path: Path, topic: str | None = None) -> GroundTruth | None:
    """Ground truth of a bag; for text logs the route length of a ``<stem>.truth.yaml`` sidecar, if any."""
    import yaml

    path = Path(path)
    if path.suffix.lower() in TEXT_SUFFIXES:
        sidecar = path.with_name(path.stem + '.truth.yaml')
        if not sidecar.exists():
            return None
        data = yaml.safe_load(sidecar.read_text()) or {}
        distance = data.get('truth_distance_m')
        if isinstance(distance, dict):
            distance = distance.get('speed_integral', distance.get('position_path'))
        if not isinstance(distance, (int, float)):
            raise BagError(f'{sidecar}: truth_distance_m must be a number or have speed_integral')
        return GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=float(distance))
    return read_truth(path, topic)


__all__ += ['read_recording_imu', 'read_recording_truth', 'write_odometry_bag']
