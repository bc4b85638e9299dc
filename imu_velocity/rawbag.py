"""Raw message bytes from a bag file, read the fast way.

rosbags builds one Python object per message; a drive is hundreds of thousands of IMU messages, an hour at
1 kHz millions. Here the messages of the wanted topics come out of the file a chunk at a time (:func:`scan`),
to each topic's keeper: an IMU topic's decoded into numpy columns as they come
(:class:`~imu_velocity.cdr_columns.ImuColumnsBuilder`), another's kept as bytes.

An MCAP file is read record by record from the start, not through its summary at the end: a file
a killed recorder left (no summary, a cut last chunk) gives every message before the cut, and the
scan says where and why it stopped (:attr:`RawTopics.problem`). A chunk whose records fail their
CRC is left out whole, and said. The file is mapped, and the pages of the chunks read are let go. A sqlite3
(``.db3``) file is :mod:`imu_velocity.rawbag_sqlite`'s. Each wanted topic's messages go, as they are found, to
its keeper (:mod:`imu_velocity.raw_topics`). Anything this reader does not handle
(file-compressed bags, big-endian CDR, unknown compression) raises :class:`NotHandled`, and the caller
reads with rosbags instead.
ROS-free: no rclpy, no rosbags.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from pathlib import Path

import numpy as np

from .mcap_records import (LOG_TIME_END, MESSAGE_HEAD, OP_MESSAGE, RECORD_HEADER, STOP_NO_RECORD, STOP_PAST_END,
                           STOP_STRAY_BYTES, RecordTable, record_table)
from .raw_topics import Keep, MessageKeeper, NotHandled, RawMessages, RawTopics, keep_raw
from .rawbag_sqlite import scan_sqlite

__all__ = ['Keep', 'MessageKeeper', 'NotHandled', 'RawMessages', 'RawTopics', 'keep_raw', 'scan', 'scan_mcap',
           'scan_sqlite']

MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_SCHEMA, _OP_CHANNEL, _OP_CHUNK, _OP_DATA_END, _OP_FOOTER = 0x03, 0x04, 0x06, 0x0F, 0x02
_OP_STATISTICS = 0x0B
_FOOTER_RECORD = RECORD_HEADER + 20
"""the footer: summary start (8), summary offset start (8), summary CRC (4)"""


def _zstd():
    try:
        from compression import zstd  # type: ignore[import-not-found]
    except ImportError:
        from backports import zstd  # type: ignore[import-not-found,no-redef]
    return zstd


def _decompress(name: str, data: bytes) -> bytes:
    """A chunk's records (the codec's error when its data is damaged)."""
    if name == '':
        return data
    if name == 'zstd':
        return _zstd().decompress(data)
    if name == 'lz4':
        import lz4.frame  # type: ignore[import-untyped]
        return lz4.frame.decompress(data)
    raise NotHandled(f'MCAP chunk compression {name!r}')


def _decompressed_prefix(name: str, data: bytes, piece: int = 4096) -> bytes:
    """As much of a chunk's records as its compressed data gives, up to a cut or to damage: the data is
    fed a piece at a time, and the output of the pieces before one that fails is kept (a codec's error
    loses the output of the call that raised it). Nothing for an unknown compression."""
    if name == '':
        return data
    if name == 'zstd':
        decompressor = _zstd().ZstdDecompressor()
    elif name == 'lz4':
        import lz4.frame  # type: ignore[import-untyped]
        decompressor = lz4.frame.LZ4FrameDecompressor()
    else:
        return b''
    out = []
    for start in range(0, len(data), piece):
        try:
            out.append(decompressor.decompress(data[start:start + piece]))
        except Exception:  # noqa: BLE001 - each codec raises its own error type
            break
    return b''.join(out)


class _McapScan:
    """One pass over the records of an MCAP file (and of the chunks in it)."""

    def __init__(self, keep: Keep, release: Callable[[int], None] = lambda _upto: None) -> None:
        self.keep_of = keep
        self.release = release
        """called with a file offset all before which is read (an mmap'd file's pages let go)"""
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, str]] = {}
        self.keepers: dict[str, MessageKeeper] = {}
        self.keep: dict[int, MessageKeeper] = {}
        self.kept: dict[int, int] = {}
        self.counts: dict[int, int] = {}
        self.damaged: list[str] = []
        """chunks that could not be read to their end (the file's records go on after them)"""
        self.stated_counts: dict[int, int] = {}
        """messages per channel as the file's Statistics record (in its summary) states them"""

    @staticmethod
    def _string(buf: memoryview, at: int) -> tuple[str, int]:
        (n,) = struct.unpack_from('<I', buf, at)
        end = at + 4 + n
        if end > len(buf):
            raise ValueError('a string runs past its record')
        return bytes(buf[at + 4:end]).decode(), end

    def records(self, buf: memoryview, start: int, in_chunk: bool,
                messages: bool = True) -> tuple[int, str | None]:
        """Read records from ``start`` (``messages``: keep the messages too, not only the channels);
        returns where reading stopped and why (None: a clean end). The records are found by a compiled walk
        (:func:`~imu_velocity.mcap_records.record_table`); runs of message records are taken at once."""
        table = record_table(buf, start)
        prev = 0
        for k in [*np.flatnonzero(table.ops != OP_MESSAGE).tolist(), table.ops.size]:
            if k > prev:
                stopped = self._messages(buf, table, prev, k, messages)
                if stopped is not None:
                    return stopped
                if not in_chunk:
                    self.release(int(table.bodies[k - 1] + table.lengths[k - 1]))
            if k == table.ops.size:
                break
            prev = k + 1
            op, body, length = int(table.ops[k]), int(table.bodies[k]), int(table.lengths[k])
            content = buf[body:body + length]
            try:
                if op == _OP_CHUNK and not in_chunk:
                    try:
                        self._chunk(content)
                    except (ValueError, struct.error, UnicodeDecodeError) as exc:
                        self.damaged.append(f'the chunk at byte {body - RECORD_HEADER} is damaged: {exc}')
                    self.release(body + length)
                elif op == _OP_CHANNEL:
                    self._channel(content)
                elif op == _OP_SCHEMA:
                    (schema,) = struct.unpack_from('<H', content, 0)
                    self.schemas[schema], _ = self._string(content, 2)
                elif op == _OP_DATA_END and not in_chunk:
                    self._read_statistics(buf, body + length)
                    return body + length, None
                elif op == _OP_FOOTER and not in_chunk:
                    return body + length, None
            except (ValueError, struct.error, UnicodeDecodeError) as exc:
                return body - RECORD_HEADER, f'a damaged record (opcode {op:#04x}): {exc}'
        return self._stop(buf, table, in_chunk)

    def _messages(self, buf: memoryview, table: RecordTable, first: int, end: int,
                  messages: bool) -> tuple[int, str] | None:
        """The message records ``first`` to ``end`` of the table: counted, and the kept channels' kept. One
        too short for its header is read alone, as it always was: where its log time is wanted it is a
        damaged record, and reading stops there (returned: where, and why)."""
        while first < end:
            short = np.flatnonzero(table.lengths[first:end] < LOG_TIME_END)
            upto = first + int(short[0]) if short.size else end
            self._whole_messages(buf, table, first, upto, messages)
            if upto == end:
                return None
            body = int(table.bodies[upto])
            content = buf[body:body + int(table.lengths[upto])]
            try:
                (channel,) = struct.unpack_from('<H', content, 0)
                self.counts[channel] = self.counts.get(channel, 0) + 1
                if channel in self.keep and messages:
                    self._keep(channel, buf, np.array([body + MESSAGE_HEAD]), np.array([body + len(content)]),
                               np.array([struct.unpack_from('<Q', content, 6)[0]], dtype=np.uint64))
            except struct.error as exc:
                return body - RECORD_HEADER, f'a damaged record (opcode {OP_MESSAGE:#04x}): {exc}'
            first = upto + 1
        return None

    def _whole_messages(self, buf: memoryview, table: RecordTable, first: int, end: int, messages: bool) -> None:
        channels = table.channels[first:end]
        found, counts = np.unique(channels, return_counts=True)
        for channel, n in zip(found.tolist(), counts.tolist()):
            self.counts[channel] = self.counts.get(channel, 0) + n
            if messages and channel in self.keep:
                rows = first + np.flatnonzero(channels == channel)
                self._keep(channel, buf, table.bodies[rows] + MESSAGE_HEAD, table.bodies[rows] + table.lengths[rows],
                           table.log_times[rows])

    def _keep(self, channel: int, buf: memoryview, starts: np.ndarray, ends: np.ndarray,
              log_times: np.ndarray) -> None:
        self.keep[channel].add(buf, starts, ends, log_times)
        self.kept[channel] = self.kept.get(channel, 0) + len(starts)

    def _stop(self, buf: memoryview, table: RecordTable, in_chunk: bool) -> tuple[int, str | None]:
        """Where and why the walk stopped (what is left of a chunk the file's end cut off is read first)."""
        at, end = table.stop, len(buf)
        if table.why == STOP_STRAY_BYTES:
            return at, f'{end - at} stray bytes where a record should start'
        if table.why == STOP_NO_RECORD:
            return at, f'no MCAP record starts here (opcode {buf[at]:#04x})'
        if table.why == STOP_PAST_END:
            (length,) = struct.unpack_from('<Q', buf, at + 1)
            if buf[at] == _OP_CHUNK and not in_chunk:
                self._cut_chunk(buf[at + RECORD_HEADER:end])
            return at, f'a record of {length} bytes runs past the end of the {"chunk" if in_chunk else "file"}'
        return at, None

    def _read_statistics(self, buf: memoryview, at: int) -> None:
        """The message count per channel from the summary's Statistics record, if the file has one: a
        damaged message record (its opcode or channel changed) is otherwise lost without a trace. The
        summary is not needed for anything else, so damage in it only means no counts."""
        end = len(buf)
        while at + RECORD_HEADER <= end:
            op = buf[at]
            (length,) = struct.unpack_from('<Q', buf, at + 1)
            body = at + RECORD_HEADER
            if op == _OP_FOOTER or body + length > end:
                return
            if op == _OP_STATISTICS and length >= 46:
                (size,) = struct.unpack_from('<I', buf, body + 42)
                if 46 + size <= length and size % 10 == 0:
                    self.stated_counts = dict(struct.iter_unpack('<HQ', bytes(buf[body + 46:body + 46 + size])))
                return
            at = body + length

    def _channel(self, content: memoryview) -> None:
        channel, schema = struct.unpack_from('<HH', content, 0)
        topic, at = self._string(content, 4)
        encoding, _ = self._string(content, at)
        msgtype = self.schemas.get(schema, '')
        self.channels[channel] = (topic, msgtype)
        if encoding != 'cdr' or channel in self.keep:
            return
        keeper = self.keepers[topic] if topic in self.keepers else self.keep_of(topic, msgtype)
        if keeper is not None:
            self.keepers[topic] = self.keep[channel] = keeper
            keeper.reserve(self.stated_counts.get(channel, 0))

    def _chunk(self, content: memoryview) -> None:
        compression, at = self._string(content, 28)
        (n,) = struct.unpack_from('<Q', content, at)
        if at + 8 + n > len(content):
            raise ValueError('the chunk is cut short')
        payload = bytes(content[at + 8:at + 8 + n])
        try:
            records = _decompress(compression, payload)
        except NotHandled:
            raise
        except Exception as exc:  # noqa: BLE001 - each codec raises its own error type
            before = sum(self.counts.values())
            self.records(memoryview(_decompressed_prefix(compression, payload)), 0, in_chunk=True)
            raise ValueError(f'cannot decompress its {compression} data ({exc}); the '
                             f'{sum(self.counts.values()) - before} messages before the damage are read') from exc
        (crc,) = struct.unpack_from('<I', content, 24)
        if crc and zlib.crc32(records) != crc:
            # a changed byte may sit in a reading: a plausible wrong value would bias the result unseen,
            # so only its channel definitions are taken
            self.records(memoryview(records), 0, in_chunk=True, messages=False)
            raise ValueError('its records fail their CRC, so none of its messages is used')
        stopped, problem = self.records(memoryview(records), 0, in_chunk=True)
        if problem is not None:
            raise ValueError(f'at its byte {stopped}, {problem}; its later messages are lost')

    def _cut_chunk(self, content: memoryview) -> None:
        """The whole records in what is left of a chunk the file's end cut off."""
        try:
            compression, at = self._string(content, 28)
            records = _decompressed_prefix(compression, bytes(content[at + 8:]))
        except Exception:  # noqa: BLE001 - what cannot be read of a cut chunk is lost with the cut
            return
        self.records(memoryview(records), 0, in_chunk=True)


def _stated_counts(buf: memoryview) -> dict[int, int]:
    """The message count per channel the summary of a whole file states (read before its records, so what
    keeps them can be sized); none for a file without a footer or Statistics record."""
    end = len(buf) - len(MCAP_MAGIC)
    at = end - _FOOTER_RECORD
    if at < len(MCAP_MAGIC) or bytes(buf[end:]) != MCAP_MAGIC or buf[at] != _OP_FOOTER:
        return {}
    (summary,) = struct.unpack_from('<Q', buf, at + RECORD_HEADER)
    scan = _McapScan(lambda _topic, _msgtype: None)
    if len(MCAP_MAGIC) < summary < at:
        scan._read_statistics(buf, summary)
    return scan.stated_counts


class _MappedFile:
    """A file's bytes, mapped read-only; pages read are let go (:meth:`release`), so a file of gigabytes is not
    held in memory while its messages are decoded."""

    def __init__(self, path: Path) -> None:
        with open(path, 'rb') as f:
            size = os.fstat(f.fileno()).st_size
            self.map = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else None
        self.released = 0

    def view(self) -> memoryview:
        return memoryview(self.map if self.map is not None else b'')

    def release(self, upto: int) -> None:
        upto -= upto % mmap.PAGESIZE
        if self.map is not None and upto > self.released and hasattr(self.map, 'madvise'):
            self.map.madvise(mmap.MADV_DONTNEED, self.released, upto - self.released)
            self.released = upto


def scan_mcap(path: Path, keep: Keep) -> RawTopics:
    """Every channel's type, and the messages of the channels ``keep(topic, msgtype)`` gives a keeper."""
    mapped = _MappedFile(path)
    data = mapped.view()
    if bytes(data[:len(MCAP_MAGIC)]) != MCAP_MAGIC:
        raise NotHandled('not an MCAP file')
    scan = _McapScan(keep, mapped.release)
    scan.stated_counts = _stated_counts(data)
    stopped, problem = scan.records(data, len(MCAP_MAGIC), in_chunk=False)
    if problem is None and stopped >= len(data):
        problem = 'the file ends without an MCAP footer (a recording that was cut off)'
    if problem is not None:
        problem = f'stopped at byte {stopped} of {len(data)}: {problem}'
    missing = [f'{stated - scan.counts.get(channel, 0)} of the {stated} messages the file states on '
               f'{scan.channels[channel][0]} are unreadable (damaged records)'
               for channel, stated in scan.stated_counts.items()
               if channel in scan.keep and scan.counts.get(channel, 0) < stated]
    problem = '; '.join(scan.damaged + missing + ([problem] if problem else [])) or None
    types = {topic: msgtype for topic, msgtype in scan.channels.values()}
    counts = dict.fromkeys(types, 0)
    for channel, n in scan.counts.items():
        if channel in scan.channels:
            counts[scan.channels[channel][0]] += n
    kept: dict[str, int] = {}
    for channel, n in scan.kept.items():
        kept[scan.channels[channel][0]] = kept.get(scan.channels[channel][0], 0) + n
    return RawTopics(types, counts, scan.keepers, kept, problem)


def scan(path: Path, keep: Keep) -> RawTopics:
    """:func:`scan_mcap` or :func:`scan_sqlite` by the file's suffix; :class:`NotHandled` for any other."""
    suffix = Path(path).suffix.lower()
    if suffix == '.mcap':
        return scan_mcap(path, keep)
    if suffix == '.db3':
        return scan_sqlite(path, keep)
    raise NotHandled(f'file type {suffix!r}')
