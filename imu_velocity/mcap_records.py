"""The records of an MCAP buffer (a file, or a chunk's records), found by a compiled walk (numba).

An MCAP record is an opcode (1 byte), a length (8 bytes, little-endian) and that many bytes of content;
a drive's file is hundreds of thousands of them, and one Python step per record was most of the time a
bag took to read. :func:`record_table` walks the buffer once, compiled, and gives each record's opcode,
where its content starts and how long it is, and for a message record its channel and log time; it
stops at the first place where no whole record starts, and says why (``STOP_*``). What the records mean
is :mod:`imu_velocity.rawbag`'s. ROS-free.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ['LOG_TIME_END', 'MESSAGE_HEAD', 'OP_MESSAGE', 'RECORD_HEADER', 'RecordTable', 'STOP_CLEAN', 'STOP_NO_RECORD',
           'STOP_PAST_END', 'STOP_STRAY_BYTES', 'record_table']

STOP_CLEAN, STOP_STRAY_BYTES, STOP_NO_RECORD, STOP_PAST_END = range(4)
"""why a walk stopped: at the buffer's end; fewer bytes left than a record's header; an opcode no record
has; a record whose length runs past the buffer's end"""
RECORD_HEADER = 9
"""a record's opcode (1) and content length (8)"""
OP_MESSAGE = 0x05
_MAX_OPCODE = 0x0F
"""the highest opcode the format defines (0x80 and above are private records)"""
MESSAGE_HEAD = 22
"""a message record's content before its data: channel (2), sequence (4), log time (8), publish time (8)"""
LOG_TIME_END = 14
"""where a message record's log time ends in its content: a shorter one has none"""


class RecordTable(NamedTuple):
    ops: np.ndarray
    """opcode of each whole record, in the buffer's order"""
    bodies: np.ndarray
    """where each record's content starts"""
    lengths: np.ndarray
    """its content's length"""
    channels: np.ndarray
    """a message record's channel id; -1 for other records and for a message too short to have one"""
    log_times: np.ndarray
    """a message record's log time (ns, uint64); 0 where it is too short to have one"""
    stop: int
    """where the walk stopped (the buffer's length at a clean end)"""
    why: int
    """``STOP_*``"""


@njit(cache=True)
def _u64(buf: np.ndarray, at: int) -> np.uint64:
    value = np.uint64(0)
    for k in range(8):
        value |= np.uint64(buf[at + k]) << np.uint64(8 * k)
    return value


@njit(cache=True)
def _walk(buf: np.ndarray, start: int, ops: np.ndarray, bodies: np.ndarray, lengths: np.ndarray,
          channels: np.ndarray, log_times: np.ndarray) -> tuple[int, int, int]:
    """(records, stop, why); the records go into the arrays unless they are empty (a count only)."""
    fill = ops.size > 0
    at, end, count = start, buf.size, 0
    while at < end:
        if end - at < RECORD_HEADER:
            return count, at, STOP_STRAY_BYTES
        op = buf[at]
        if op == 0 or (op > _MAX_OPCODE and op < 0x80):
            return count, at, STOP_NO_RECORD
        body = at + RECORD_HEADER
        length = _u64(buf, at + 1)
        if length > np.uint64(end - body):
            return count, at, STOP_PAST_END
        n = np.int64(length)
        if fill:
            ops[count] = op
            bodies[count] = body
            lengths[count] = n
            channels[count] = -1
            log_times[count] = 0
            if op == OP_MESSAGE:
                if n >= 2:
                    channels[count] = np.int64(buf[body]) | (np.int64(buf[body + 1]) << 8)
                if n >= LOG_TIME_END:
                    log_times[count] = _u64(buf, body + 6)
        count += 1
        at = body + n
    return count, at, STOP_CLEAN


def record_table(buf: memoryview | bytes, start: int) -> RecordTable:
    """Every whole record of ``buf`` from ``start`` up to where the walk stops."""
    data = np.frombuffer(buf, dtype=np.uint8)
    empty_u8, empty_i64, empty_u64 = np.empty(0, np.uint8), np.empty(0, np.int64), np.empty(0, np.uint64)
    count, _, _ = _walk(data, start, empty_u8, empty_i64, empty_i64, empty_i64, empty_u64)
    ops, bodies, lengths = np.empty(count, np.uint8), np.empty(count, np.int64), np.empty(count, np.int64)
    channels, log_times = np.empty(count, np.int64), np.empty(count, np.uint64)
    _, stop, why = _walk(data, start, ops, bodies, lengths, channels, log_times)
    return RecordTable(ops, bodies, lengths, channels, log_times, int(stop), int(why))
