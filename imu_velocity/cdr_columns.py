"""sensor_msgs/Imu and nav_msgs/Odometry messages (little-endian CDR bytes, as :mod:`imu_velocity.rawbag`
gives them) decoded into numpy columns at once, not one Python object per message: each message's doubles
sit at a fixed layout after its frame_id string(s). ROS-free.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .rawbag import NotHandled

__all__ = ['ImuColumns', 'OdometryColumns', 'decode_imu', 'decode_odometry', 'stamp_seconds']

_IMU_DOUBLES = 37
"""orientation (4), its covariance (9), angular velocity (3), its covariance (9), linear acceleration (3),
its covariance (9)"""
_RATE_AT, _ACCEL_END = 13, 28
"""where the angular velocity starts and the linear acceleration ends, in doubles"""
_CDR_LE = b'\x00\x01'
_ODOMETRY_DOUBLES = 85
"""pose (position 3, orientation 4), its covariance (36), twist (linear 3, angular 3), its covariance (36)"""


def stamp_seconds(stamp_ns: np.ndarray) -> np.ndarray:
    """Header stamps (integer ns) in seconds, as ``sec + nanosec * 1e-9`` (what rosbags' messages give)."""
    sec, nanosec = np.divmod(stamp_ns, 1_000_000_000)
    return sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9


@dataclass(frozen=True)
class ImuColumns:
    stamp_ns: np.ndarray
    """header stamps exactly, integer ns"""
    accel: np.ndarray
    gyro: np.ndarray
    frame_id: str
    undecodable: int = 0
    """messages left out as no Imu's bytes (not little-endian CDR, or too short for the layout)"""

    @property
    def stamp(self) -> np.ndarray:
        return stamp_seconds(self.stamp_ns)


def decode_imu(messages: list[bytes]) -> ImuColumns:
    """sensor_msgs/Imu messages (little-endian CDR) as columns. The doubles start after the frame_id
    string, 8-aligned; messages are grouped by that offset, each group decoded in one numpy view. A
    message that is not little-endian CDR or too short for its layout (a damaged record's bytes) is left
    out and counted (:attr:`ImuColumns.undecodable`); NotHandled when none is (big-endian CDR, say)."""
    n = len(messages)
    if n == 0:
        raise NotHandled('no messages')
    head = np.frombuffer(b''.join(m[:16].ljust(16, b'\xff') for m in messages), dtype=np.uint8).reshape(n, 16)
    sec = head[:, 4:8].copy().view('<i4').ravel()
    nanosec = head[:, 8:12].copy().view('<u4').ravel()
    name_len = head[:, 12:16].copy().view('<u4').ravel().astype(np.int64)
    # offsets count from after the 4-byte encapsulation header
    doubles_at = 4 + ((12 + name_len + 7) // 8) * 8
    lengths = np.fromiter(map(len, messages), dtype=np.int64, count=n)
    good = np.all(head[:, :2] == np.frombuffer(_CDR_LE, dtype=np.uint8), axis=1) & (
        lengths >= doubles_at + 8 * _IMU_DOUBLES)
    if not good.any():
        raise NotHandled('no message is a little-endian CDR Imu')
    # only angular velocity .. linear acceleration are taken out of the messages (an hour at 1 kHz is
    # 3.6 M messages: all 37 doubles of each, twice over, were 2 GB)
    span = _ACCEL_END - _RATE_AT
    rate_accel = np.empty((n, 6))
    for offset in np.unique(doubles_at[good]):
        rows = np.flatnonzero(good & (doubles_at == offset))
        start = int(offset) + 8 * _RATE_AT
        block = np.frombuffer(b''.join(messages[i][start:start + 8 * span] for i in rows),
                              dtype='<f8').reshape(rows.size, span)
        rate_accel[rows, 0:3] = block[:, 0:3]
        rate_accel[rows, 3:6] = block[:, span - 3:span]
    first = int(np.argmax(good))
    frame_id = bytes(messages[first][16:16 + max(int(name_len[first]) - 1, 0)]).decode(errors='replace')
    stamp_ns = sec.astype(np.int64) * 1_000_000_000 + nanosec.astype(np.int64)
    return ImuColumns(stamp_ns[good], rate_accel[good, 3:6], rate_accel[good, 0:3], frame_id,
                      undecodable=int(n - good.sum()))


@dataclass(frozen=True)
class OdometryColumns:
    stamp_ns: np.ndarray
    position: np.ndarray
    """(N, 3) pose position"""
    orientation: np.ndarray
    """(N, 4) pose orientation, x y z w"""
    linear: np.ndarray
    """(N, 3) twist linear velocity"""
    undecodable: int = 0
    """messages left out as no Odometry's bytes (not little-endian CDR, or too short for the layout)"""

    @property
    def stamp(self) -> np.ndarray:
        return stamp_seconds(self.stamp_ns)


def _string_end(message: bytes, at: int) -> int:
    """Where a CDR string that starts (its uint32 length) at ``at`` of the payload ends."""
    (length,) = struct.unpack_from('<I', message, 4 + at)
    return at + 4 + length


def decode_odometry(messages: list[bytes]) -> OdometryColumns:
    """nav_msgs/Odometry messages (little-endian CDR) as columns: the doubles start after the frame_id and
    child_frame_id strings, 8-aligned. A message that is not little-endian CDR or too short for its layout is
    left out and counted; NotHandled when none is."""
    if not messages:
        raise NotHandled('no messages')
    stamps, values = [], []
    for message in messages:
        try:
            if message[:2] != _CDR_LE:
                raise ValueError('not little-endian CDR')
            sec, nanosec = struct.unpack_from('<iI', message, 4)
            child_at = (_string_end(message, 8) + 3) // 4 * 4
            doubles_at = 4 + (_string_end(message, child_at) + 7) // 8 * 8
            if len(message) < doubles_at + 8 * _ODOMETRY_DOUBLES:
                raise ValueError('too short')
        except (ValueError, struct.error):
            continue
        stamps.append(sec * 1_000_000_000 + nanosec)
        values.append(message[doubles_at:doubles_at + 8 * _ODOMETRY_DOUBLES])
    if not stamps:
        raise NotHandled('no message is a little-endian CDR Odometry')
    v = np.frombuffer(b''.join(values), dtype='<f8').reshape(len(stamps), _ODOMETRY_DOUBLES)
    return OdometryColumns(np.array(stamps, dtype=np.int64), v[:, 0:3].copy(), v[:, 3:7].copy(),
                           v[:, 43:46].copy(), undecodable=len(messages) - len(stamps))
