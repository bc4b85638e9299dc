"""Reading recordings: rosbag2 (sqlite3, MCAP) and ROS 1 bags, the thesis logger's text files, CSV.

Any topic name is read. IMU messages of MCAP and sqlite3 files go straight into columns
(:mod:`rawbag`); everything else, and truth, through rosbags. Writing is :mod:`bagwriter`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from . import rawbag
from .errors import BagError, InputFormatError
from .mpu6050 import with_pinned_ranges
from .rawbag import ImuColumns, NotHandled
from .rotation import yaw_from_quaternion
from .types import GroundTruth, ImuSeries, check_timestamps

__all__ = [
    'IMU_TYPE',
    'ODOM_TYPE',
    'TopicInfo',
    'iter_imu_messages',
    'list_topics',
    'read_imu',
    'read_truth',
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


def _topic_names(topic: str) -> tuple[str, str]:
    return topic, topic if topic.startswith('/') else f'/{topic}'


def _choose_topic(path: Path, topics: list[TopicInfo], topic: str | None, msgtype: str,
                  required: bool) -> list[TopicInfo]:
    """The topic to read: ``topic`` (checked to be ``msgtype``), or the bag's only ``msgtype`` topic."""
    if topic:
        chosen = [t for t in topics if t.name in _topic_names(topic)]
        if not chosen:
            raise BagError(f'{path}: no topic {topic}; topics in the bag: {_describe(topics)}')
        wrong = [t for t in chosen if t.msgtype != msgtype]
        if wrong:
            raise BagError(f'{path}: topic {topic} is {wrong[0].msgtype}, expected {msgtype}')
        return chosen
    chosen = [t for t in topics if t.msgtype == msgtype]
    names = sorted({t.name for t in chosen})
    if len(names) > 1:
        raise BagError(f'{path}: several {msgtype} topics ({", ".join(names)}); choose one with a topic option')
    if not chosen and required:
        raise BagError(f'{path}: no {msgtype} topic; topics in the bag: {_describe(topics)}')
    return chosen


def _pick_topic(path: Path, reader: AnyReader, topic: str | None, msgtype: str,
                required: bool) -> list:
    topics = [TopicInfo(c.topic, c.msgtype, c.msgcount or 0) for c in reader.connections]
    names = {t.name for t in _choose_topic(path, topics, topic, msgtype, required)}
    return [c for c in reader.connections if c.topic in names]


def _messages(path: Path, reader: AnyReader, conns: list) -> Iterator[object]:
    """The deserialised messages of ``conns``; a file or message rosbags cannot read is a BagError."""
    topics = ', '.join(sorted({c.topic for c in conns}))
    messages = reader.messages(connections=conns)
    while True:
        try:
            conn, _, raw = next(messages)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - rosbags and its codecs raise many unrelated types
            raise BagError(f'{path}: {topics}: cannot read further ({type(exc).__name__}: {exc})') from exc
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:  # noqa: BLE001
            raise BagError(f'{path}: {conn.topic}: cannot decode a {conn.msgtype} message: {exc}') from exc
        yield msg


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def iter_imu_messages(path: Path, topic: str | None = None) -> Iterator[tuple[float, object]]:
    """(header stamp in s, rosbags Imu message) for each IMU message in bag order."""
    reader = _open(path)
    try:
        conns = _pick_topic(path, reader, topic, IMU_TYPE, required=True)
        yield from ((_stamp(msg.header), msg) for msg in _messages(path, reader, conns))
    finally:
        reader.close()


def _storage_files(path: Path) -> list[Path]:
    """The files of a bag the fast reader (:mod:`rawbag`) can read, in order; NotHandled otherwise."""
    if path.is_file():
        return [path]
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        raise NotHandled('no metadata.yaml')
    import yaml

    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information') or {}
        files = [path / str(f) for f in info.get('relative_file_paths') or []]
    except Exception as exc:  # noqa: BLE001 - whatever is wrong with it, rosbags reports it better
        raise NotHandled(f'metadata.yaml: {exc}') from exc
    if info.get('compression_format') or not files or not all(f.is_file() for f in files):
        raise NotHandled('compressed or incomplete rosbag2 folder')
    return files


def _read_imu_columns(path: Path, topic: str | None) -> tuple[ImuColumns, list[str]]:
    """The fast path of :func:`read_imu`: the IMU topic's raw messages decoded as columns, and what
    was lost (a file cut off: what comes before the cut is read)."""
    files = _storage_files(path)

    def wanted(name: str, msgtype: str) -> bool:
        return name in _topic_names(topic) if topic else msgtype == IMU_TYPE

    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    messages: dict[str, list[bytes]] = {}
    notes = []
    for file in files:
        raw = rawbag.scan(file, wanted)
        types.update(raw.types)
        for name, n in raw.counts.items():
            counts[name] = counts.get(name, 0) + n
        for name, kept in raw.messages.items():
            messages.setdefault(name, []).extend(kept)
        if raw.problem is not None:
            notes.append(f'{file.name}: {raw.problem}; {sum(map(len, raw.messages.values()))} IMU messages read '
                         'from it')
    topics = [TopicInfo(name, msgtype, counts.get(name, 0)) for name, msgtype in types.items()]
    try:
        chosen = _choose_topic(path, topics, topic, IMU_TYPE, required=True)
        kept = [m for t in chosen for m in messages.get(t.name, [])]
        if not kept:
            raise BagError(f'{path}: the IMU topic has no messages')
    except BagError as exc:
        raise BagError(f'{exc}' + (f' ({"; ".join(notes)})' if notes else '')) from None
    columns = rawbag.decode_imu(kept)
    if columns.undecodable:
        notes.append(f'{columns.undecodable} of {len(kept)} IMU messages are not sensor_msgs/Imu CDR (damaged), '
                     'left out')
    return columns, notes


def _read_imu_objects(path: Path, topic: str | None) -> ImuColumns:
    """The rosbags path of :func:`read_imu`: one deserialised message at a time."""
    ns, acc, gyr = [], [], []
    frame = ''
    for _, msg in iter_imu_messages(path, topic):
        ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        a, g = msg.linear_acceleration, msg.angular_velocity
        acc.append((a.x, a.y, a.z))
        gyr.append((g.x, g.y, g.z))
        frame = frame or msg.header.frame_id
    if not ns:
        raise BagError(f'{path}: the IMU topic has no messages')
    return ImuColumns(np.array(ns, dtype=np.int64), np.array(acc), np.array(gyr), frame)


def read_imu(path: Path, topic: str | None = None) -> ImuSeries:
    """All IMU samples of a bag, stamped by ``header.stamp``; raises BagError / TimestampError.

    MCAP and sqlite3 files are read by :mod:`rawbag` (columns, and the readable part of a file that
    was cut off); anything else, or anything unusual in them, by rosbags."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    try:
        columns, notes = _read_imu_columns(path, topic)
    except NotHandled:
        columns, notes = _read_imu_objects(path, topic), []
    # one bad reading is one lost sample, as the estimator node skips it live; not a lost recording
    raw = ImuSeries(columns.stamp, columns.accel, columns.gyro, frame_id=columns.frame_id or 'imu_link',
                    source=str(path), skipped=tuple(notes), stamp_ns=columns.stamp_ns)
    try:
        return with_pinned_ranges(raw.usable())
    except InputFormatError as exc:
        raise BagError(str(exc)) from None


def read_truth(path: Path, topic: str | None = None) -> GroundTruth | None:
    """Ground truth from a nav_msgs/Odometry topic, or None when the bag has none."""
    path = Path(path)
    reader = _open(path)
    try:
        conns = _pick_topic(path, reader, topic, ODOM_TYPE, required=bool(topic))
        if not conns:
            return None
        t, xy, speed, yaw = [], [], [], []
        for msg in _messages(path, reader, conns):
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
        try:
            data = yaml.safe_load(sidecar.read_text(encoding='utf-8')) or {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise BagError(f'{sidecar}: cannot read the truth sidecar: {" ".join(str(exc).split())}') from None
        if not isinstance(data, dict):
            raise BagError(f'{sidecar}: expected a mapping with truth_distance_m, got a {type(data).__name__}')
        distance = data.get('truth_distance_m')
        if isinstance(distance, dict):
            distance = distance.get('speed_integral', distance.get('position_path'))
        if not isinstance(distance, (int, float)) or isinstance(distance, bool):
            raise BagError(f'{sidecar}: truth_distance_m must be a number or have speed_integral')
        try:
            return GroundTruth(np.zeros(0), np.zeros((0, 2)), distance_m=float(distance))
        except InputFormatError as exc:
            raise BagError(f'{sidecar}: {exc}') from None
    return read_truth(path, topic)


__all__ += ['read_recording_imu', 'read_recording_truth']
