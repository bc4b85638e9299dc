"""The messages of a rosbag2 sqlite3 file (:mod:`imu_velocity.rawbag`'s), fetched a batch at a time; a file
SQLite refuses as damaged is read page by page (:mod:`imu_velocity.sqlite_salvage`) and what that could not
read is said. ROS-free.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from .raw_topics import Keep, MessageKeeper, NotHandled, RawTopics
from .sqlite_salvage import salvage

__all__ = ['scan_sqlite']

_SQLITE_BATCH = 65536
"""messages fetched at a time"""


def _add_in_order(keeper: MessageKeeper, messages: list[bytes], before: int) -> None:
    """``messages`` as one batch, in their order after the ``before`` messages the keeper has (no log times:
    a sqlite3 file gives its messages in order)."""
    lengths = np.fromiter(map(len, messages), dtype=np.int64, count=len(messages))
    ends = np.cumsum(lengths)
    keeper.add(b''.join(messages), ends - lengths, ends, np.arange(before, before + len(messages), dtype=np.uint64))


def _keeper(keepers: dict[str, MessageKeeper], keep: Keep, name: str, msgtype: str,
            encoding: str) -> MessageKeeper | None:
    """The keeper of a topic's CDR messages (one per name, however many topic rows share it; kept in
    ``keepers``), None for a topic not wanted or not CDR."""
    if encoding != 'cdr':
        return None
    keeper = keepers[name] if name in keepers else keep(name, msgtype)
    if keeper is not None:
        keepers[name] = keeper
    return keeper


def scan_sqlite(path: Path, keep: Keep) -> RawTopics:
    """The same from a rosbag2 sqlite3 file (messages in timestamp order, fetched a batch at a time)."""
    try:
        db = sqlite3.connect(f'file:{Path(path)}?mode=ro', uri=True)
        try:
            rows = db.execute('SELECT id, name, type, serialization_format FROM topics ORDER BY id').fetchall()
            types = {name: msgtype for _, name, msgtype, _ in rows}
            counts = {name: n for name, n in db.execute(
                'SELECT name, COUNT(messages.id) FROM topics LEFT JOIN messages ON messages.topic_id = topics.id '
                'GROUP BY topics.id')}
            keepers: dict[str, MessageKeeper] = {}
            kept: dict[str, int] = {}
            for topic_id, name, msgtype, encoding in rows:
                keeper = _keeper(keepers, keep, name, msgtype, encoding)
                if keeper is None:
                    continue
                keeper.reserve(counts.get(name, 0))
                cursor = db.execute('SELECT data FROM messages WHERE topic_id = ? ORDER BY timestamp, id',
                                    (topic_id,))
                while batch := cursor.fetchmany(_SQLITE_BATCH):
                    _add_in_order(keeper, [bytes(data) for (data,) in batch], len(keeper))
                    kept[name] = kept.get(name, 0) + len(batch)
        finally:
            db.close()
    except sqlite3.OperationalError as exc:  # not a rosbag2 file (no such table, say)
        raise NotHandled(f'sqlite3: {exc}') from exc
    except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:
        # damaged: "database disk image is malformed", a file cut short, a topic name no longer text
        return _salvaged(Path(path), keep, exc)
    return RawTopics(types, counts, keepers, kept)


def _salvaged(path: Path, keep: Keep, exc: Exception) -> RawTopics:
    """A damaged sqlite3 file read page by page (:mod:`sqlite_salvage`), and what that could not read."""
    try:
        found = salvage(path.read_bytes())
    except ValueError as not_sqlite:
        raise NotHandled(f'sqlite3: {exc} ({not_sqlite})') from exc
    types = {name: msgtype for name, msgtype, _ in found.topics.values()}
    counts = {name: len(found.messages.get(topic_id, [])) for topic_id, (name, _, _) in found.topics.items()}
    keepers: dict[str, MessageKeeper] = {}
    kept: dict[str, int] = {}
    for topic_id, (name, msgtype, encoding) in found.topics.items():
        keeper = _keeper(keepers, keep, name, msgtype, encoding)
        if keeper is None:
            continue
        rows = sorted(found.messages.get(topic_id, []))
        _add_in_order(keeper, [data for _, _, data in rows], len(keeper))
        kept[name] = kept.get(name, 0) + len(rows)
    rowids = [rowid for rows in found.messages.values() for _, rowid, _ in rows]
    unknown = sum(len(rows) for topic_id, rows in found.messages.items() if topic_id not in found.topics)
    problem = [f'SQLite cannot read it ({exc}), so it was read page by page: {len(rowids)} messages in its whole pages']
    if found.stated_pages > found.pages:
        problem.append(f'the file is cut short at page {found.pages} of {found.stated_pages}')
    if rowids and max(rowids) > len(rowids):
        problem.append(f'{max(rowids) - len(rowids)} message rows before the last one found are lost (damaged pages)')
    if found.lost_rows or found.damaged_pages:
        problem.append(f'{found.lost_rows} rows and {found.damaged_pages} pages do not parse')
    if unknown:
        problem.append(f'{unknown} messages of topics whose definition is lost')
    return RawTopics(types, counts, keepers, kept, '; '.join(problem))
