"""Reading recordings: rosbag2 (sqlite3, MCAP) and ROS 1 bags, the thesis logger's text files, CSV.

Any topic name is read. The messages of MCAP and sqlite3 files are read by :mod:`rawbag` (what is
readable of a damaged file), IMU and Odometry messages straight into columns (:mod:`cdr_columns`). Other bags are read by
rosbags (imported when one is). Writing is :mod:`bagwriter`.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import rawbag
from .errors import BagError, InputFormatError
from .mpu6050 import with_pinned_ranges
from .cdr_columns import ImuColumns, ImuColumnsBuilder, decode_odometry
from .rawbag import MessageKeeper, NotHandled, RawMessages
from .rotation import yaw_from_quaternion
from .types import GroundTruth, ImuSeries, check_timestamps

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys.store import Typestore

__all__ = [
    'IMU_TYPE',
    'ODOM_TYPE',
    'TopicInfo',
    'iter_imu_messages',
    'list_topics',
    'read_imu',
    'read_imu_and_truth',
    'read_truth',
]

IMU_TYPE = 'sensor_msgs/msg/Imu'
ODOM_TYPE = 'nav_msgs/msg/Odometry'


@functools.cache
def typestore() -> Typestore:
    """rosbags' ROS 2 Jazzy message types (imported on first use: a compare of MCAP or sqlite3 bags never needs
    them)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)

BAG_SUFFIXES = ('.mcap', '.db3', '.bag')


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int


def _split_files(folder: Path) -> list[Path]:
    """A rosbag2 folder's storage files in split order (name_0, name_1, … name_10), for a folder whose
    metadata.yaml is missing: what a recorder killed before it wrote one leaves."""
    return sorted((f for f in folder.iterdir() if f.suffix in ('.mcap', '.db3') and f.is_file()),
                  key=lambda f: (len(f.stem), f.stem))


def _open(path: Path) -> AnyReader:
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    if path.is_file() and path.suffix not in BAG_SUFFIXES:
        raise BagError(f'{path}: not a bag (expected a rosbag2 folder, .mcap, .db3 or ROS 1 .bag)')
    paths = [path]
    if path.is_dir() and not (path / 'metadata.yaml').exists():
        # a recorder killed before it wrote metadata.yaml: its storage files, read one by one
        paths = _split_files(path) or paths
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader(paths, default_typestore=typestore())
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


def _storage_files(path: Path) -> tuple[list[Path], dict[str, int]]:
    """The files of a bag the fast reader (:mod:`rawbag`) can read, in order, and the message count per
    topic its metadata.yaml states (none for a bare file); NotHandled otherwise."""
    if path.is_file():
        return [path], {}
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        files = _split_files(path)
        if not files:
            raise NotHandled('no metadata.yaml')
        return files, {}
    import yaml

    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get('rosbag2_bagfile_information') or {}
        files = [path / str(f) for f in info.get('relative_file_paths') or []]
        stated = {str(t['topic_metadata']['name']): int(t['message_count'])
                  for t in info.get('topics_with_message_count') or []}
    except Exception as exc:  # noqa: BLE001 - whatever is wrong with it, rosbags reports it better
        raise NotHandled(f'metadata.yaml: {exc}') from exc
    if info.get('compression_format') or not files or not all(f.is_file() for f in files):
        raise NotHandled('compressed or incomplete rosbag2 folder')
    return files, stated


@dataclass(frozen=True)
class _Wanted:
    """One topic to read: named, or the bag's only one of ``msgtype``; whether the bag must have it."""

    topic: str | None
    msgtype: str
    required: bool

    def matches(self, name: str, kind: str) -> bool:
        return name in _topic_names(self.topic) if self.topic else kind == self.msgtype


def _raw_messages(path: Path, wants: list[_Wanted]) -> list[tuple[list[MessageKeeper], list[str]]]:
    """The fast path's messages, every wanted topic in one pass over the files: for each of ``wants``
    the keepers of its topic's messages (:func:`_choose_topic`; an IMU topic's decoded into columns as they
    are found, :class:`ImuColumnsBuilder`, another's bytes) and what was lost (a file cut off: what comes
    before the cut is read). NotHandled for what :mod:`rawbag` does not read."""
    files, stated = _storage_files(path)
    keepers: dict[str, MessageKeeper] = {}

    def keep(name: str, kind: str) -> MessageKeeper | None:
        if not any(w.matches(name, kind) for w in wants):
            return None
        return keepers.setdefault(name, ImuColumnsBuilder() if kind == IMU_TYPE else RawMessages())

    scans = [(file, rawbag.scan(file, keep)) for file in files]
    types: dict[str, str] = {}
    counts: dict[str, int] = {}
    for _, raw in scans:
        types.update(raw.types)
        for name, n in raw.counts.items():
            counts[name] = counts.get(name, 0) + n
    topics = [TopicInfo(name, kind, counts.get(name, 0)) for name, kind in types.items()]
    out = []
    for want in wants:
        what = 'IMU' if want.msgtype == IMU_TYPE else want.msgtype
        notes = []
        for file, raw in scans:
            if raw.problem is not None:
                n = sum(kept for name, kept in raw.kept.items() if want.matches(name, types.get(name, '')))
                notes.append(f'{file.name}: {raw.problem}; {n} {what} messages read from it')
        try:
            chosen = [t for t in _choose_topic(path, topics, want.topic, want.msgtype, want.required)
                      if t.name in keepers]
        except BagError as exc:
            raise BagError(f'{exc}' + (f' ({"; ".join(notes)})' if notes else '')) from None
        notes += [f'{stated[t.name] - len(keepers[t.name])} of the {stated[t.name]} messages metadata.yaml '
                  f'states on {t.name} are not in the file' for t in chosen
                  if len(keepers[t.name]) < stated.get(t.name, 0)]
        out.append(([keepers[t.name] for t in chosen], notes))
    return out


def _imu_columns(path: Path, kept: list[MessageKeeper], notes: list[str]) -> ImuColumns:
    """The fast path of :func:`read_imu`: the IMU topic's messages as columns (what was lost added to
    ``notes``); NotHandled when none is a little-endian CDR Imu."""
    total = sum(map(len, kept))
    if not total:
        raise BagError(f'{path}: the IMU topic has no messages' + (f' ({"; ".join(notes)})' if notes else ''))
    parts = [k.columns() for k in kept if len(k)]
    columns = parts[0] if len(parts) == 1 else ImuColumns(
        np.concatenate([p.stamp_ns for p in parts]), np.concatenate([p.accel for p in parts]),
        np.concatenate([p.gyro for p in parts]), parts[0].frame_id, sum(p.undecodable for p in parts))
    if columns.undecodable:
        notes.append(f'{columns.undecodable} of {total} IMU messages are not sensor_msgs/Imu CDR (damaged), '
                     'left out')
    return columns


def _read_imu_columns(path: Path, topic: str | None) -> tuple[ImuColumns, list[str]]:
    """The fast path of :func:`read_imu`: the columns and what was lost; NotHandled for what
    :mod:`rawbag` does not read."""
    [(kept, notes)] = _raw_messages(path, [_Wanted(topic, IMU_TYPE, True)])
    return _imu_columns(path, kept, notes), notes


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


def _existing(path: Path) -> Path:
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    return path


def read_imu(path: Path, topic: str | None = None) -> ImuSeries:
    """All IMU samples of a bag, stamped by ``header.stamp``; raises BagError / TimestampError.

    MCAP and sqlite3 files are read by :mod:`rawbag` (columns, and the readable part of a file that
    was cut off); anything else, or anything unusual in them, by rosbags."""
    path = _existing(path)
    try:
        columns, notes = _read_imu_columns(path, topic)
    except NotHandled:
        columns, notes = _read_imu_objects(path, topic), []
    return _imu_series(path, columns, notes)


def _imu_series(path: Path, columns: ImuColumns, notes: list[str]) -> ImuSeries:
    # one bad reading is one lost sample, as the estimator node skips it live; not a lost recording
    raw = ImuSeries(columns.stamp, columns.accel, columns.gyro, frame_id=columns.frame_id or 'imu_link',
                    source=str(path), skipped=tuple(notes), stamp_ns=columns.stamp_ns)
    try:
        return with_pinned_ranges(raw.usable())
    except InputFormatError as exc:
        raise BagError(str(exc)) from None


def read_truth(path: Path, topic: str | None = None) -> GroundTruth | None:
    """Ground truth from a nav_msgs/Odometry topic, or None when the bag has none. MCAP and sqlite3 files
    are read as :func:`read_imu` reads them (the readable part of a damaged file, what was lost warned
    of); anything else by rosbags."""
    path = _existing(path)
    try:
        [(raw, notes)] = _raw_messages(path, [_Wanted(topic, ODOM_TYPE, bool(topic))])
    except NotHandled:
        return _truth_of(path, _truth_objects(path, topic))
    return _truth_of_raw(path, _bytes_of(raw), notes)


def read_imu_and_truth(path: Path, imu_topic: str | None = None,
                       truth_topic: str | None = None) -> tuple[ImuSeries, GroundTruth | None]:
    """:func:`read_imu` and :func:`read_truth` of one bag, from one pass over its files."""
    path = _existing(path)
    try:
        (kept, imu_notes), (raw, truth_notes) = _raw_messages(
            path, [_Wanted(imu_topic, IMU_TYPE, True), _Wanted(truth_topic, ODOM_TYPE, bool(truth_topic))])
    except NotHandled:
        return read_imu(path, imu_topic), read_truth(path, truth_topic)
    return (_imu_series(path, _imu_columns(path, kept, imu_notes), imu_notes),
            _truth_of_raw(path, _bytes_of(raw), truth_notes))


def _bytes_of(kept: list[MessageKeeper]) -> list[bytes]:
    return [m for keeper in kept for m in keeper.messages]


def _truth_of_raw(path: Path, raw: list[bytes], notes: list[str]) -> GroundTruth | None:
    try:
        columns = decode_odometry(raw)
    except NotHandled:  # none (or none in the layout the columns read: big-endian CDR, say): rosbags', one by one
        return _truth_of_messages(path, raw, notes)
    if columns.undecodable:
        notes.append(f'{columns.undecodable} of {len(raw)} messages do not decode (damaged), left out')
    t = columns.stamp
    yaw = np.array([yaw_from_quaternion(*row) for row in columns.orientation.tolist()])
    check_timestamps(t, f'{path}: ground truth')
    return GroundTruth(t, columns.position[:, 0:2].copy(), np.hypot(columns.linear[:, 0], columns.linear[:, 1]), yaw,
                       notes=tuple(f'ground truth: {note}' for note in notes))


def _truth_of_messages(path: Path, raw: list[bytes], notes: list[str]) -> GroundTruth | None:
    messages, undecodable = [], 0
    for data in raw:
        try:
            messages.append(typestore().deserialize_cdr(data, ODOM_TYPE))
        except Exception:  # noqa: BLE001 - a damaged message: rosbags' codecs raise many unrelated types
            undecodable += 1
    if undecodable:
        notes.append(f'{undecodable} of {len(raw)} messages do not decode (damaged), left out')
    if not messages and notes:
        raise BagError(f'{path}: no ground truth message is readable ({"; ".join(notes)}); --truth-distance '
                       'compares without it')
    return _truth_of(path, messages, tuple(f'ground truth: {note}' for note in notes))


def _truth_objects(path: Path, topic: str | None) -> list:
    reader = _open(path)
    try:
        conns = _pick_topic(path, reader, topic, ODOM_TYPE, required=bool(topic))
        return list(_messages(path, reader, conns)) if conns else []
    finally:
        reader.close()


def _truth_of(path: Path, messages: list, notes: tuple[str, ...] = ()) -> GroundTruth | None:
    if not messages:
        return None
    t, xy, speed, yaw = [], [], [], []
    for msg in messages:
        t.append(_stamp(msg.header))
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        xy.append((p.x, p.y))
        v = msg.twist.twist.linear
        speed.append(float(np.hypot(v.x, v.y)))
        yaw.append(yaw_from_quaternion(q.x, q.y, q.z, q.w))
    t_arr = np.array(t)
    check_timestamps(t_arr, f'{path}: ground truth')
    return GroundTruth(t_arr, np.array(xy), np.array(speed), np.array(yaw), notes=notes)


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


def read_recording(path: Path, imu_topic: str | None = None,
                   truth_topic: str | None = None) -> tuple[ImuSeries, GroundTruth | None]:
    """:func:`read_recording_imu` and :func:`read_recording_truth` (a bag's read in one pass)."""
    if Path(path).suffix.lower() in TEXT_SUFFIXES:
        return read_recording_imu(path, imu_topic), read_recording_truth(path, truth_topic)
    return read_imu_and_truth(path, imu_topic, truth_topic)


__all__ += ['read_recording', 'read_recording_imu', 'read_recording_truth']
