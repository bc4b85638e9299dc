"""The fields a filter needs out of sensor_msgs/Imu messages' CDR bytes, gathered by a compiled loop (numba).

A message is little-endian CDR: a 4-byte encapsulation header, the header's stamp (int32 sec, uint32
nanosec), the frame_id string (uint32 length with its NUL, the characters), then 37 doubles 8-aligned:
orientation (4), its covariance (9), angular velocity (3), its covariance (9), linear acceleration (3),
its covariance (9). :func:`gather_imu` reads each message where it lies in a buffer (a bag's decompressed
chunk) and copies out only the stamp and the six doubles of rate and acceleration, so an hour of messages
never exists as Python objects. What the fields mean is :mod:`imu_velocity.cdr_columns`'. ROS-free.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ['IMU_DOUBLES', 'gather_imu']

IMU_DOUBLES = 37
_RATE_AT, _ACCEL_AT = 13, 25
"""where the angular velocity and the linear acceleration start, in doubles"""
_HEAD = 16
"""encapsulation (4), sec (4), nanosec (4), the frame_id's length (4)"""


@njit(cache=True)
def _u32(buf: np.ndarray, at: int) -> np.int64:
    return (np.int64(buf[at]) | (np.int64(buf[at + 1]) << 8) | (np.int64(buf[at + 2]) << 16)
            | (np.int64(buf[at + 3]) << 24))


@njit(cache=True)
def gather_imu(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray, log_times: np.ndarray, row: int,
               stamp_ns: np.ndarray, rate: np.ndarray, accel: np.ndarray, kept_log_times: np.ndarray) -> tuple[int, int]:
    """Each message ``buf[starts[i]:ends[i]]`` that is a little-endian CDR Imu long enough for its layout:
    its stamp (ns) into ``stamp_ns``, the bytes of its angular velocity and linear acceleration into the
    (n, 24) byte rows ``rate`` and ``accel`` (viewed as doubles by the caller), its log time into
    ``kept_log_times``, at ``row`` onwards. Returns (messages kept, index of the first one kept or -1)."""
    kept, first = 0, -1
    for i in range(starts.size):
        s, e = starts[i], ends[i]
        if e - s < _HEAD or buf[s] != 0 or buf[s + 1] != 1:
            continue
        sec = _u32(buf, s + 4)
        if sec >= 2 ** 31:
            sec -= 2 ** 32
        nanosec = _u32(buf, s + 8)
        doubles_at = 4 + ((12 + _u32(buf, s + 12) + 7) // 8) * 8
        if e - s < doubles_at + 8 * IMU_DOUBLES:
            continue
        out = row + kept
        stamp_ns[out] = sec * 1_000_000_000 + nanosec
        at_rate, at_accel = s + doubles_at + 8 * _RATE_AT, s + doubles_at + 8 * _ACCEL_AT
        for k in range(24):
            rate[out, k] = buf[at_rate + k]
            accel[out, k] = buf[at_accel + k]
        kept_log_times[out] = log_times[i]
        if first < 0:
            first = i
        kept += 1
    return kept, first
