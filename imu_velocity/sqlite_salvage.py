"""The messages of a damaged rosbag2 sqlite3 file, read page by page without SQLite.

SQLite refuses a file cut short ("database disk image is malformed") although most of its pages are
whole: a table's rows live in its leaf pages, and the interior pages that lead to them are often the
ones at the end. Here every page is looked at on its own: a table leaf page's cells are rosbag2's rows,
``messages (id, topic_id, timestamp, data)`` and ``topics (id, name, type, serialization_format, …)``,
told apart by their columns. A cell that does not parse is counted, not guessed at.
ROS-free: no rclpy, no rosbags (the file format is SQLite's, https://www.sqlite.org/fileformat.html).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

__all__ = ['SalvagedBag', 'salvage']

_HEADER = b'SQLite format 3\x00'
_TABLE_LEAF = 0x0D


@dataclass
class SalvagedBag:
    """What the whole pages of a damaged file hold."""

    topics: dict[int, tuple[str, str, str]] = field(default_factory=dict)
    """topic id → (name, type, serialization format)"""
    messages: dict[int, list[tuple[int, int, bytes]]] = field(default_factory=dict)
    """topic id → (timestamp, row id, data) of each message found"""
    pages: int = 0
    """whole pages in the file"""
    stated_pages: int = 0
    """pages the file's header says it has (more than ``pages``: the file was cut short)"""
    damaged_pages: int = 0
    """table leaf pages whose cell list does not parse"""
    lost_rows: int = 0
    """cells that do not parse as a row, or whose overflow pages are missing or damaged"""


def _varint(buf: bytes, at: int) -> tuple[int, int]:
    value = 0
    for i in range(8):
        byte = buf[at + i]
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, at + i + 1
    return (value << 8) | buf[at + 8], at + 9


def _values(record: bytes) -> list[object]:
    """A record's columns (ints, floats, bytes for blobs and texts; None for NULL)."""
    size, at = _varint(record, 0)
    types = []
    while at < size:
        kind, at = _varint(record, at)
        types.append(kind)
    if at != size:
        raise ValueError('record header overruns')
    out: list[object] = []
    at = size
    for kind in types:
        if kind == 0:
            out.append(None)
        elif 1 <= kind <= 6:
            width = (1, 2, 3, 4, 6, 8)[kind - 1]
            out.append(int.from_bytes(record[at:at + width], 'big', signed=True))
            at += width
        elif kind == 7:
            out.append(struct.unpack_from('>d', record, at)[0])
            at += 8
        elif kind in (8, 9):
            out.append(kind - 8)
        elif kind >= 12:
            width = (kind - 12) // 2
            out.append(bytes(record[at:at + width]))
            at += width
        else:
            raise ValueError(f'serial type {kind}')
        if at > len(record):
            raise ValueError('record runs past its cell')
    return out


class _Pages:
    def __init__(self, data: bytes) -> None:
        if not data.startswith(_HEADER) or len(data) < 100:
            raise ValueError('not an SQLite file')
        size = int.from_bytes(data[16:18], 'big')
        self.size = 65536 if size == 1 else size
        if self.size < 512 or self.size & (self.size - 1):
            raise ValueError(f'page size {self.size}')
        self.usable = self.size - data[20]
        self.data = data
        self.count = len(data) // self.size
        self.stated = int.from_bytes(data[28:32], 'big')

    def page(self, number: int) -> bytes:
        if not 1 <= number <= self.count:
            raise ValueError(f'page {number} is not in the file')
        return self.data[(number - 1) * self.size:number * self.size]

    def payload(self, page: bytes, at: int) -> tuple[int, bytes]:
        """A table leaf cell's row id and its whole payload (overflow pages followed)."""
        length, at = _varint(page, at)
        rowid, at = _varint(page, at)
        if length > len(self.data):
            raise ValueError('a cell longer than the file')
        local_max = self.usable - 35
        if length <= local_max:
            if at + length > self.usable:
                raise ValueError('cell runs past its page')
            return rowid, page[at:at + length]
        least = (self.usable - 12) * 32 // 255 - 23
        local = least + (length - least) % (self.usable - 4)
        local = local if local <= local_max else least
        parts = [page[at:at + local]]
        (nxt,) = struct.unpack_from('>I', page, at + local)
        got = local
        while got < length:
            overflow = self.page(nxt)
            take = min(self.usable - 4, length - got)
            parts.append(overflow[4:4 + take])
            got += take
            (nxt,) = struct.unpack_from('>I', overflow, 0)
        return rowid, b''.join(parts)


def salvage(data: bytes) -> SalvagedBag:
    """Every rosbag2 row in the whole table leaf pages of ``data`` (a db3 file's bytes); ValueError when
    it is not an SQLite file at all."""
    pages = _Pages(data)
    out = SalvagedBag(pages=pages.count, stated_pages=pages.stated)
    for number in range(1, pages.count + 1):
        page = pages.page(number)
        start = 100 if number == 1 else 0
        if page[start] != _TABLE_LEAF:
            continue
        try:
            (cells,) = struct.unpack_from('>H', page, start + 3)
            pointers = struct.unpack_from(f'>{cells}H', page, start + 8)
        except struct.error:
            out.damaged_pages += 1
            continue
        for pointer in pointers:
            try:
                rowid, payload = pages.payload(page, pointer)
                values = _values(payload)
            except (ValueError, IndexError, struct.error):
                out.lost_rows += 1
                continue
            _take(out, rowid, values)
    return out


def _take(out: SalvagedBag, rowid: int, values: list[object]) -> None:
    """A row as a message or a topic, by its columns; anything else (metadata, schema) is not needed."""
    if (len(values) == 4 and values[0] is None and isinstance(values[1], int) and isinstance(values[2], int)
            and isinstance(values[3], bytes)):
        out.messages.setdefault(values[1], []).append((values[2], rowid, values[3]))
    elif (len(values) >= 5 and values[0] is None and all(isinstance(v, bytes) for v in values[1:4])
            and values[1].startswith(b'/') and values[3] in (b'cdr', b'cdr2', b'ros1')):
        try:
            name, msgtype, encoding = (v.decode() for v in values[1:4])
        except UnicodeDecodeError:
            return
        out.topics[rowid] = (name, msgtype, encoding)
