"""sensor_msgs/Imu and nav_msgs/Odometry messages (little-endian CDR bytes, as :mod:`imu_velocity.rawbag`
gives them) decoded into numpy columns at once, not one Python object per message: each message's doubles
sit at a fixed layout after its frame_id string(s). ROS-free.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .imu_cdr_kernel import gather_imu
from .rawbag import NotHandled

__all__ = ['ImuColumns', 'ImuColumnsBuilder', 'OdometryColumns', 'decode_imu', 'decode_odometry', 'stamp_seconds']

_CDR_LE = b'\x00\x01'
_STAMP_BLOCK = 1 << 16
_ODOMETRY_DOUBLES = 85
"""pose (position 3, orientation 4), its covariance (36), twist (linear 3, angular 3), its covariance (36)"""


def stamp_seconds(stamp_ns: np.ndarray) -> np.ndarray:
    """Header stamps (integer ns) in seconds, as ``sec + nanosec * 1e-9`` (what rosbags' messages give)."""
    out = np.empty(stamp_ns.shape)
    for a in range(0, stamp_ns.size, _STAMP_BLOCK):  # a block at a time: the temporaries of an hour at 1 kHz
        sec, nanosec = np.divmod(stamp_ns[a:a + _STAMP_BLOCK], 1_000_000_000)
        out[a:a + _STAMP_BLOCK] = sec.astype(np.float64) + nanosec.astype(np.float64) * 1e-9
    return out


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


class ImuColumnsBuilder:
    """sensor_msgs/Imu messages (little-endian CDR) decoded into columns as a bag's reader finds them, a
    batch at a time (:class:`~imu_velocity.rawbag.MessageKeeper`): only the stamp and the six doubles of
    each are kept (:func:`~imu_velocity.imu_cdr_kernel.gather_imu`), in arrays sized by what the bag states
    (:meth:`reserve`) or grown. A message that is not little-endian CDR or too short for its layout (a
    damaged record's bytes) is left out and counted."""

    def __init__(self) -> None:
        self.added = 0
        """messages given, decodable or not"""
        self._kept = 0
        self._reserved = 0
        self._stamp_ns = np.empty(0, np.int64)
        self._rate = np.empty((0, 24), np.uint8)
        self._accel = np.empty((0, 24), np.uint8)
        self._log_times = np.empty(0, np.uint64)
        self._frame: tuple[int, str] | None = None
        """(log time, frame_id) of the earliest message kept"""

    def __len__(self) -> int:
        return self.added

    def reserve(self, more: int) -> None:
        """Room for ``more`` messages beyond those reserved so far (a channel's stated count)."""
        self._reserved += more
        self._grow(max(self._reserved, self._kept))

    def _grow(self, size: int) -> None:
        if size <= self._stamp_ns.size:
            return
        arrays = []
        for old in (self._stamp_ns, self._rate, self._accel, self._log_times):
            new = np.empty((size, *old.shape[1:]), old.dtype)
            new[:self._kept] = old[:self._kept]
            arrays.append(new)
        self._stamp_ns, self._rate, self._accel, self._log_times = arrays

    def add(self, buf: memoryview | bytes, starts: np.ndarray, ends: np.ndarray, log_times: np.ndarray) -> None:
        """The messages ``buf[starts[i]:ends[i]]``, logged at ``log_times``."""
        self.added += len(starts)
        if self._kept + len(starts) > self._stamp_ns.size:
            self._grow(max(self._kept + len(starts), 2 * self._stamp_ns.size))
        data = np.frombuffer(buf, dtype=np.uint8)
        kept, first = gather_imu(data, starts, ends, log_times, self._kept, self._stamp_ns, self._rate,
                                 self._accel, self._log_times)
        if first >= 0 and (self._frame is None or int(log_times[first]) < self._frame[0]):
            at = int(starts[first])
            (name_len,) = struct.unpack_from('<I', data, at + 12)
            self._frame = (int(log_times[first]), bytes(data[at + 16:at + 16 + max(name_len - 1, 0)]).decode(
                errors='replace'))
        self._kept += kept

    def columns(self) -> ImuColumns:
        """What was added, in log-time order; NotHandled when no message is a little-endian CDR Imu."""
        if self.added == 0:
            raise NotHandled('no messages')
        if self._kept == 0:
            raise NotHandled('no message is a little-endian CDR Imu')
        n = self._kept
        stamp_ns, log_times = self._stamp_ns[:n], self._log_times[:n]
        rate, accel = self._rate[:n].view(np.float64), self._accel[:n].view(np.float64)
        order = None if np.all(log_times[1:] >= log_times[:-1]) else np.argsort(log_times, kind='stable')
        if order is not None or n < 0.9 * self._stamp_ns.size:  # out of order, or a grown array's spare room
            order = np.arange(n) if order is None else order
            stamp_ns, rate, accel = stamp_ns[order], rate[order], accel[order]
        return ImuColumns(stamp_ns, accel, rate, self._frame[1] if self._frame else '', undecodable=self.added - n)


def decode_imu(messages: list[bytes]) -> ImuColumns:
    """sensor_msgs/Imu messages (little-endian CDR) as columns (:class:`ImuColumnsBuilder`, in the given
    order); NotHandled when none is one (big-endian CDR, say)."""
    builder = ImuColumnsBuilder()
    builder.reserve(len(messages))
    lengths = np.fromiter(map(len, messages), dtype=np.int64, count=len(messages))
    ends = np.cumsum(lengths)
    builder.add(b''.join(messages), ends - lengths, ends, np.arange(len(messages), dtype=np.uint64))
    return builder.columns()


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
